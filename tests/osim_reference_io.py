"""OpenSim reference computations for the knee_ocp.io tests (run in the spawned OpenSim process).

Each function takes and returns plain Python / NumPy so that it pickles across the process
boundary. Nothing here imports knee_ocp.
"""

from __future__ import annotations

import numpy as np


def _osim():
    from tests.osim_reference import opensim_module

    return opensim_module()


# ------------------------------------------------------------------- tables
def read_table(path: str) -> dict:
    """A storage file as OpenSim 4's TimeSeriesTable reads it."""
    osim = _osim()
    table = osim.TimeSeriesTable(path)
    keys = list(table.getTableMetaDataKeys())
    return {
        "time": np.array(table.getIndependentColumn()),
        "labels": list(table.getColumnLabels()),
        "data": table.getMatrix().to_numpy().copy(),
        "in_degrees": table.getTableMetaDataAsString("inDegrees") if "inDegrees" in keys else None,
    }


def read_storage(path: str) -> dict:
    """A storage file as the tools' reader (``opensim.Storage``) reads it."""
    osim = _osim()
    store = osim.Storage(path)
    n = store.getSize()
    labels = [store.getColumnLabels().get(i) for i in range(store.getColumnLabels().getSize())]
    time = np.array([store.getStateVector(i).getTime() for i in range(n)])
    data = np.array(
        [[store.getStateVector(i).getData().get(j) for j in range(len(labels) - 1)] for i in range(n)]
    )
    return {"time": time, "labels": labels[1:], "data": data, "in_degrees": store.isInDegrees()}


def read_markers(path: str) -> dict:
    """A ``.trc`` file as OpenSim's TRC reader reads it: positions (n, m, 3) in file units."""
    osim = _osim()
    table = osim.TimeSeriesTableVec3(path)
    flattened = table.flatten()  # keep the table alive while its matrix is read
    flat = flattened.getMatrix().to_numpy().copy()
    n, m = table.getNumRows(), table.getNumColumns()
    return {
        "time": np.array(table.getIndependentColumn()),
        "names": list(table.getColumnLabels()),
        "positions": flat.reshape(n, m, 3),
        "units": table.getTableMetaDataAsString("Units"),
    }


# ---------------------------------------------------------------- filtering
def storage_padded_filtered(path: str, cutoff_hz: float, pad: bool = True) -> dict:
    """``Storage.pad(n/2)`` then ``Storage.lowpassIIR(cutoff)``, as the tools do."""
    osim = _osim()
    store = osim.Storage(path)
    if pad:
        store.pad(store.getSize() // 2)
    if cutoff_hz is not None:
        store.lowpassIIR(cutoff_hz)
    return _storage_arrays(store)


def _storage_arrays(store) -> dict:
    n = store.getSize()
    m = store.getColumnLabels().getSize() - 1
    time = np.array([store.getStateVector(i).getTime() for i in range(n)])
    data = np.array([[store.getStateVector(i).getData().get(j) for j in range(m)] for i in range(n)])
    return {"time": time, "data": data}


def gcvspline_evaluate(path: str, cutoff_hz, times, columns, max_deriv: int = 2) -> dict:
    """OpenSim's coordinate splines: pad + lowpassIIR (if cutoff >= 0), GCVSplineSet(5, storage).

    Returns ``values[d]`` of shape (len(times), len(columns)) for derivative orders 0..max_deriv,
    with the storage's own row times (``grid``) for reference.
    """
    osim = _osim()
    store = osim.Storage(path)
    if cutoff_hz is not None and cutoff_hz >= 0:
        store.pad(store.getSize() // 2)
        store.lowpassIIR(cutoff_hz)
    splines = osim.GCVSplineSet(5, store)
    labels = [store.getColumnLabels().get(i) for i in range(1, store.getColumnLabels().getSize())]
    index = [labels.index(c) for c in columns]
    out = {}
    for d in range(max_deriv + 1):
        out[d] = np.array([[splines.evaluate(j, d, float(t)) for j in index] for t in times])
    out["grid"] = _storage_arrays(store)["time"]
    return out


def gcvspline_fit(time, values, degree: int, times, max_deriv: int) -> dict:
    """A single GCVSpline of ``degree`` (error variance 0) through (time, values), built by
    ``GCVSplineSet(degree, storage)`` from a storage file written here."""
    import tempfile
    from pathlib import Path

    osim = _osim()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "xy.sto"
        rows = "".join(f"{float(t)!r}\t{float(v)!r}\n" for t, v in zip(time, values))
        path.write_text(f"xy\nversion=1\nnRows={len(time)}\nnColumns=2\ninDegrees=no\nendheader\ntime\ty\n{rows}")
        store = osim.Storage(str(path))
    splines = osim.GCVSplineSet(degree, store)
    return {d: np.array([splines.evaluate(0, d, float(t)) for t in times]) for d in range(max_deriv + 1)}


def analyze_tool_speeds(path: str, cutoff_hz, columns, times) -> dict:
    """AnalyzeTool's kinematics: u from the q splines at the storage rows, then d/dt of a spline
    fitted to those u samples (what StaticOptimization uses as accelerations)."""
    osim = _osim()
    store = osim.Storage(path)
    if cutoff_hz is not None and cutoff_hz >= 0:
        store.pad(store.getSize() // 2)
        store.lowpassIIR(cutoff_hz)
    q_splines = osim.GCVSplineSet(5, store)
    u_store = q_splines.constructStorage(1)
    u_splines = osim.GCVSplineSet(5, u_store)
    labels = [store.getColumnLabels().get(i) for i in range(1, store.getColumnLabels().getSize())]
    index = [labels.index(c) for c in columns]
    return {
        "u": np.array([[q_splines.evaluate(j, 1, float(t)) for j in index] for t in times]),
        "udot": np.array([[u_splines.evaluate(j, 1, float(t)) for j in index] for t in times]),
    }


# ----------------------------------------------------------- external loads
def external_force_values(loads_path: str, bodies, times) -> dict:
    """Force, point and torque of each ExternalForce at ``times``, in their own frames.

    The loads are added to a minimal model holding one free body per name in ``bodies`` (the
    values asked for do not depend on the model's kinematics).
    """
    osim = _osim()
    model = osim.Model()
    for name in bodies:
        body = osim.Body(name, 1.0, osim.Vec3(0), osim.Inertia(1, 1, 1))
        model.addBody(body)
        model.addJoint(osim.FreeJoint(name + "_free", model.getGround(), body))
    loads = osim.ExternalLoads(loads_path, True)
    names = [loads.get(i).getName() for i in range(loads.getSize())]
    model.addModelComponent(loads)
    model.initSystem()
    out = {}
    for i, name in enumerate(names):
        ext = loads.get(i)
        rows = {"force": [], "point": [], "torque": []}
        for t in times:
            t = float(t)
            rows["force"].append(_vec3(ext.getForceAtTime(t)) if ext.appliesForce() else [0.0] * 3)
            rows["point"].append(_vec3(ext.getPointAtTime(t)) if ext.specifiesPoint() else [0.0] * 3)
            rows["torque"].append(_vec3(ext.getTorqueAtTime(t)) if ext.appliesTorque() else [0.0] * 3)
        out[name] = {k: np.array(v) for k, v in rows.items()}
    return out


def _vec3(v) -> list:
    return [v.get(0), v.get(1), v.get(2)]


# ------------------------------------------------------------------- setups
def setup_values(path: str) -> dict:
    """What OpenSim's own tool classes read from a setup file."""
    osim = _osim()
    text = open(path, encoding="utf-8", errors="replace").read()
    if "<InverseDynamicsTool" in text:
        tool = osim.InverseDynamicsTool(path)
        excluded = tool.getPropertyByName("forces_to_exclude").toString().strip("()").split()
        return {
            "tool": "InverseDynamicsTool",
            "name": tool.getName(),
            "model_file": tool.getModelFileName(),
            "coordinates_file": tool.getCoordinatesFileName(),
            "external_loads_file": tool.getExternalLoadsFileName(),
            "lowpass": tool.getLowpassCutoffFrequency(),
            "time_range": (tool.getStartTime(), tool.getEndTime()),
            "forces_to_exclude": excluded,
            "results_directory": tool.getResultsDir(),
            "output_gen_force_file": tool.getOutputGenForceFileName(),
        }
    tool = osim.AnalyzeTool(path, False)
    analyses = tool.getAnalysisSet()
    return {
        "tool": "AnalyzeTool",
        "name": tool.getName(),
        "model_file": tool.getModelFilename(),
        "coordinates_file": tool.getCoordinatesFileName(),
        "external_loads_file": tool.getExternalLoadsFileName(),
        "lowpass": tool.getLowpassCutoffFrequency(),
        "time_range": (tool.getInitialTime(), tool.getFinalTime()),
        "results_directory": tool.getResultsDir(),
        "replace_force_set": tool.getReplaceForceSet(),
        "force_set_files": [tool.getForceSetFiles().get(i) for i in range(tool.getForceSetFiles().getSize())],
        "analyses": [
            (analyses.get(i).getConcreteClassName(), analyses.get(i).getName(), analyses.get(i).getOn(),
             analyses.get(i).getStartTime(), analyses.get(i).getEndTime())
            for i in range(analyses.getSize())
        ],
    }


def inverse_dynamics_times(model_path: str, coordinates_path: str, cutoff_hz: float, t0: float, t1: float,
                           results_dir: str) -> np.ndarray:
    """Row times of the generalized forces InverseDynamicsTool writes (muscles excluded)."""
    osim = _osim()
    tool = osim.InverseDynamicsTool()
    model = osim.Model(model_path)  # the tool keeps a raw pointer: keep the model alive
    tool.setModel(model)
    tool.setCoordinatesFileName(coordinates_path)
    tool.setLowpassCutoffFrequency(cutoff_hz)
    tool.setStartTime(t0)
    tool.setEndTime(t1)
    tool.setResultsDir(results_dir)
    tool.setOutputGenForceFileName("id.sto")
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.run()
    times = np.array(osim.TimeSeriesTable(results_dir + "/id.sto").getIndependentColumn())
    del tool, model
    return times
