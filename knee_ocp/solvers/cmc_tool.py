"""OpenSim's CMCTool run by knee_ocp: the same setup, the same output files.

Writes (atomically) into the results directory:

- ``<name>_controls.sto``: excitations and actuator controls in effect (every 0.001 s);
- ``<name>_states.sto``: coordinates and speeds (rad, m), activations and fiber lengths (of the
  muscles with compliant tendons, as OpenSim's states), with
  OpenSim 4's state names (``/jointset/<joint>/<coordinate>/value``, ``/forceset/<muscle>/activation``);
- ``<name>_Actuation_force.sto``: actuator forces (muscles: tendon force);
- ``<name>_Kinematics_q.sto``: coordinates, rotational ones in degrees;
- ``<name>_pErr.sto``: position errors ``q_exp - q`` per task at each window start;
- ``<name>_summary.json``: windows, infeasible windows (time, status, residual, unmet tasks), the
  forward integrator (``integrator``: method, tolerances, multibody evaluations per window),
  ``solve_seconds`` (QPs), ``integrate_seconds`` (forward simulation), ``wall_seconds``,
  ``seconds_per_window``.

With quasi-static 6-DOF knees (CMC6, :mod:`~knee_ocp.solvers.cmc6`), at each window start:

- ``<name>_knee_contact.sto``: per knee ``<joint>_total|medial|lateral|patellofemoral_N`` and ``_BW``,
  the magnitudes of the tibiofemoral contact force on the insert (and its compartments) and of the
  patellofemoral one, at the equilibria;
- ``<name>_knee_secondary.sto``: the secondary coordinates of the equilibria (rotations in degrees),
  and per knee ``<joint>_residual_N``, ``_residual_Nm`` (largest secondary force and moment
  residuals), ``_iterations``, ``_converged`` (1 or 0);
- the summary adds ``knee_model`` ("quasi-static"), and per knee the equilibria that did not
  converge, the largest residuals, iterations and ``equilibrium_seconds``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import replace
from pathlib import Path

import numpy as np

from knee_ocp.errors import InputError
from knee_ocp.io import read_sto, write_sto
from knee_ocp.io.cmc_files import CMCJointTask, read_cmc_tasks, read_control_constraints
from knee_ocp.io.external_loads import read_external_loads
from knee_ocp.muscles.parameters import read_force_set
from knee_ocp.solvers.actuation import ActuatorSet
from knee_ocp.solvers.cmc import CMCTaskSpec, ComputedMuscleControl, DesiredKinematics
from knee_ocp.io.atomic import write_json

__all__ = ["run_cmc", "run_cmc_setup", "write_cmc_results"]

MAX_CONTROL = 10000.0  # what CMC puts in place of an infinite actuator control bound


def tracking_tasks(model, kp: float = 100.0, knees=()) -> list[CMCJointTask]:
    """A task set for a model that comes without one: every free (unlocked, independent) coordinate
    tracked with gain ``kp`` and ``kv = 2 sqrt(kp)`` (critical damping, as OpenSim's gait2392 tasks),
    weight 1; the secondary coordinates of ``knees`` (quasi-static 6-DOF knees) are not tracked."""
    if not (math.isfinite(kp) and kp > 0):
        raise InputError(f"kp {kp!r} must be a positive number", fix="give e.g. --kp 100")
    kv = 2.0 * math.sqrt(kp)
    skip = {int(i) for kn in knees for i in kn.secondary}
    return [CMCJointTask(name=c.name, coordinate=c.name, on=True, weight=1.0, active=True, kp=float(kp), kv=kv,
                         ka=1.0) for i, c in enumerate(model.coordinates)
            if i in set(model.independent) and not c.locked and i not in skip]


def _tasks(model, path):
    specs = []
    for task in (read_cmc_tasks(path) if isinstance(path, (str, Path)) else path):
        if task.coordinate not in model.coordinate_names:
            raise InputError(f"task {task.name!r} tracks coordinate {task.coordinate!r}, which model "
                             f"{model.name!r} lacks", path=path, line=task.line,
                             fix="fix <coordinate> or remove the task")
        if task.on and task.active:
            specs.append(CMCTaskSpec(task.name, model.coordinate_index(task.coordinate), task.weight,
                                     task.kp, task.kv, task.ka, task.limit))
    if not specs:
        raise InputError("no task is on and active", path=path, fix="switch tasks on")
    return specs


def _bounds(actuators, constraints_path):
    """Control bounds (callables of time) from the constraints file, else the actuators' own."""
    lower = actuators.lower.copy()
    upper = actuators.upper.copy()
    lower = np.where(np.isfinite(lower), lower, -MAX_CONTROL)
    upper = np.where(np.isfinite(upper), upper, MAX_CONTROL)
    timed = {}
    if constraints_path is not None:
        cs = read_control_constraints(constraints_path)
        unknown = sorted(set(cs.controls) - set(actuators.names))
        if unknown:
            raise InputError(f"control constraints name actuators the model lacks: {unknown[:5]}",
                             path=constraints_path, line=cs.controls[unknown[0]].line,
                             fix="remove them or add the actuators (force_set_files)")
        for name, b in cs.controls.items():
            k = actuators.names.index(name)
            if b.min_nodes or b.max_nodes:
                timed[k] = b
            lower[k], upper[k] = b.default_min, b.default_max
    lower[:actuators.n_muscles] = np.maximum(lower[:actuators.n_muscles], 0.0)

    def at(bound, t, which):
        out = bound.copy()
        for k, b in timed.items():
            out[k] = b.bounds(t)[which]
        return out

    return (lambda t: at(lower, t, 0)), (lambda t: at(upper, t, 1))


def run_cmc(model, desired_kinematics, tasks_file, constraints_file=None, force_set_files=(),
            replace_force_set=False, external_loads=None, time_range=(0.0, 1.0), window=0.01,
            fast_target=True, lowpass_hz=None, tolerance=1e-5, kinematics_in_degrees=None,
            out_dir=None, name="cmc", progress=False, wall_start=None, knees=(), knee_start=None,
            knee_settings=None, knee_mode="quasi-static"):
    """Computed muscle control over ``time_range``, as OpenSim's CMCTool.

    Parameters
    ----------
    model : Model
    desired_kinematics : path or Table
        Desired coordinates (RRA's ``_Kinematics_q``, or inverse kinematics).
    tasks_file, constraints_file : path
        The CMC task set (or a list of :class:`~knee_ocp.io.cmc_files.CMCJointTask`, e.g.
        :func:`tracking_tasks`) and control constraints.
    force_set_files : paths
        Reserve and residual actuators appended to the model's.
    external_loads : path or ExternalLoads
    time_range : (float, float), s
    window : float, s
        ``cmc_time_window``.
    fast_target : bool
    lowpass_hz : float or None
        Low-pass cut-off of the desired kinematics (None or negative: none).
    tolerance : float
        Relative tolerance of the forward integration.
    kinematics_in_degrees : bool or None
        Override the file's ``inDegrees`` (e.g. for an RRA output whose header says ``no`` but
        holds degrees).
    out_dir : path, optional
    knees : sequence of KneeModel
        6-DOF knees whose secondary coordinates settle in quasi-static equilibrium every window (CMC6,
        :class:`~knee_ocp.solvers.cmc6.QuasiStaticKneeCMC`); the desired kinematics may lack those
        coordinates and no task may track them. Writes ``<name>_knee_contact.sto`` and
        ``<name>_knee_secondary.sto`` besides CMC's files.
    knee_start : (n_coordinates,), optional
        Start of the first equilibrium (the default pose by default).
    knee_settings : EquilibriumSettings, optional
    knee_mode : str
        "quasi-static" (:class:`~knee_ocp.solvers.cmc6.QuasiStaticKneeCMC`) or "forward" (the secondary
        coordinates integrated with their inertia, :class:`~knee_ocp.solvers.cmc6_forward.ForwardDynamicsKneeCMC`).
    """
    wall_start = _time.perf_counter() if wall_start is None else wall_start
    extra = []
    for f in force_set_files:
        if not Path(f).is_file():
            raise InputError("force set file not found", path=f, fix="paths are relative to the setup's folder")
        extra += read_force_set(f)
    actuators = ActuatorSet(model, extra, replace_force_set, use_muscle_physiology=True)
    tasks = _tasks(model, tasks_file)
    lower, upper = _bounds(actuators, constraints_file)
    table = desired_kinematics if hasattr(desired_kinematics, "columns") else read_sto(desired_kinematics)
    if kinematics_in_degrees is not None:
        table = replace(table, in_degrees=bool(kinematics_in_degrees))
    if table.in_degrees is None:
        table = replace(table, in_degrees=False)
    table = table.to_radians([c.name for c in model.coordinates if c.motion_type == "rotational"])
    knees = list(knees)
    secondary = [int(i) for kn in knees for i in kn.secondary]
    tracked = {task.coordinate for task in tasks}
    clash = sorted({model.coordinate_names[i] for i in secondary} & {model.coordinate_names[i] for i in tracked})
    if clash:
        raise InputError(f"tasks track the quasi-static knee coordinates {clash}", path=tasks_file
                         if isinstance(tasks_file, (str, Path)) else None,
                         fix="remove those tasks: the knees' equilibrium sets them")
    desired = DesiredKinematics(model, table, lowpass_hz, optional=secondary)
    t0, t1 = time_range
    if t0 < desired.first - 1e-9 or t1 > desired.last + 1e-9:
        raise InputError(f"the desired kinematics cover {desired.first:g}..{desired.last:g} s, shorter than "
                         f"the time range {t0:g}..{t1:g} s", path=table.path,
                         fix="shorten initial_time/final_time or give a longer file")
    if t1 - t0 < 0.03 + 2 * window - 1e-9:
        raise InputError(f"time range {t0:g}..{t1:g} s is too short for CMC (0.03 s of initialisation "
                         f"and at least one {window:g} s window)", fix="lengthen the time range")
    loads = external_loads
    if loads is not None and not hasattr(loads, "evaluate"):
        loads = read_external_loads(loads)
    if loads is not None:
        lt = loads.data.time
        if t0 < lt[0] - 1e-6 or t1 > lt[-1] + 1e-6:
            raise InputError(f"the external loads cover {lt[0]:g}..{lt[-1]:g} s, the run {t0:g}..{t1:g} s",
                             path=loads.path, fix="give loads that span the run, or shorten it")
    if knee_mode not in ("quasi-static", "forward"):
        raise InputError(f"knee mode {knee_mode!r}", fix='use "quasi-static" or "forward"')
    if knees:
        from knee_ocp.knee.equilibrium import EquilibriumSettings
        from knee_ocp.solvers.cmc6 import QuasiStaticKneeCMC
        from knee_ocp.solvers.cmc6_forward import ForwardDynamicsKneeCMC

        kind = ForwardDynamicsKneeCMC if knee_mode == "forward" else QuasiStaticKneeCMC
        cmc = kind(model, actuators, tasks, lower, upper, desired, knees, loads, window, fast_target, tolerance,
                   start=knee_start, settings=knee_settings or EquilibriumSettings())
    else:
        cmc = ComputedMuscleControl(model, actuators, tasks, lower, upper, desired, loads, window, fast_target,
                                    tolerance)
    result = cmc.run(t0, t1, progress=progress)
    result.wall_seconds = _time.perf_counter() - wall_start
    if out_dir is not None:
        write_cmc_results(result, model, out_dir, name)
        result.wall_seconds = _time.perf_counter() - wall_start
    return result


def _state_labels(model, muscle_names):
    joint_of = {}
    for j in model.spec.joints:
        for c in j.coordinates:
            joint_of[c] = j.name
    labels = []
    for c in model.coordinate_names:
        labels.append(f"/jointset/{joint_of.get(c, 'unknown')}/{c}/value")
    for c in model.coordinate_names:
        labels.append(f"/jointset/{joint_of.get(c, 'unknown')}/{c}/speed")
    labels += [f"/forceset/{m}/activation" for m in muscle_names]
    labels += [f"/forceset/{m}/fiber_length" for m in muscle_names if _fiber_state(model, m)]
    return labels


def _fiber_state(model, muscle_name) -> bool:
    """Whether the muscle has a fibre-length state (a compliant tendon)."""
    return not model.muscles[model.muscle_names.index(muscle_name)].ignore_tendon_compliance


def write_cmc_results(result, model, out_dir, name):
    """Write OpenSim's CMCTool output files and the summary (see the module notes)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = result.files
    files.append(write_sto(out / f"{name}_controls.sto", time=result.time, labels=result.names,
                           data=result.controls, in_degrees=False, name="ControlSet"))
    with_fiber = [k for k, m in enumerate(result.muscle_names) if _fiber_state(model, m)]
    states = np.column_stack([result.qc, result.vc, result.activation, result.fiber_length[:, with_fiber]])
    files.append(write_sto(out / f"{name}_states.sto", time=result.time,
                           labels=_state_labels(model, result.muscle_names), data=states, in_degrees=False,
                           name=name))
    files.append(write_sto(out / f"{name}_Actuation_force.sto", time=result.time, labels=result.names,
                           data=result.force, in_degrees=False, name="ActuatorForces"))
    rot = np.array([c.motion_type == "rotational" for c in model.coordinates])
    q_out = np.where(rot, np.rad2deg(result.qc), result.qc)
    files.append(write_sto(out / f"{name}_Kinematics_q.sto", time=result.time, labels=model.coordinate_names,
                           data=q_out, in_degrees=True, name="Coordinates"))
    files.append(write_sto(out / f"{name}_pErr.sto", time=result.error_time, labels=result.task_names,
                           data=result.position_error, in_degrees=False, name="PositionErrors"))
    summary = {
        "windows": len(result.windows),
        "infeasible_windows": [{"time": w.time, "status": w.status, "constraint_residual": w.constraint_residual,
                                "unmet_tasks": list(w.unmet_tasks)} for w in result.infeasible_windows],
        "max_root_residual_N": max((w.root_residual for w in result.windows), default=0.0),
        "solve_seconds": result.solve_seconds,
        "integrate_seconds": result.integrate_seconds,
        "integrator": getattr(result, "integrator", {}),
        "wall_seconds": result.wall_seconds,
        "seconds_per_window": result.wall_seconds / max(len(result.windows), 1),
    }
    knees = getattr(result, "knees", None)
    if knees:
        files += _write_knees(result, model, out, name)
        summary["knee_model"] = result.knee_model
        summary["secondary_coordinates"] = (
            "integrated with their inertia (forward dynamics); the controls' QP sees the knee linearised about the "
            "state at each window start" if result.knee_model == "forward" else
            "solved every window start from quasi-static equilibrium; prescribed over the window along its tangent, "
            "q_s0 + G_p (q_p - q_p0)")
        summary["knee_seconds"] = result.knee_seconds
        summary["knees"] = [{"joint": k.name, "equilibria": int(k.time.size),
                             "not_converged": [{"time": t, "message": msg} for t, msg in k.messages],
                             "max_residual_N": float(np.max(k.max_force, initial=0.0)),
                             "max_residual_Nm": float(np.max(k.max_moment, initial=0.0)),
                             "mean_iterations": float(np.mean(k.iterations)) if k.time.size else 0.0,
                             "equilibrium_seconds": float(np.sum(k.seconds)),
                             "peak_total_BW": float(np.nanmax(k.tibiofemoral[:, 0]) / result.body_weight)
                             if k.time.size else float("nan")} for k in knees]
    files.append(write_json(out / f"{name}_summary.json", summary))
    return files


def _write_knees(result, model, out, name):
    """The CMC6 knee files (module notes)."""
    knees = result.knees
    time = knees[0].time
    labels, cols = [], []
    for k in knees:
        values = np.column_stack([k.tibiofemoral, k.patellofemoral])
        for unit, scale in (("N", 1.0), ("BW", 1.0 / result.body_weight)):
            labels += [f"{k.name}_{part}_{unit}" for part in ("total", "medial", "lateral", "patellofemoral")]
            cols.append(values * scale)
    files = [write_sto(out / f"{name}_knee_contact.sto", time=time, labels=labels, data=np.hstack(cols),
                       in_degrees=False, name="Knee Contact")]
    labels, cols = [], []
    for k in knees:
        idx = [model.coordinate_index(c) for c in k.secondary_names]
        rot = np.array([model.coordinates[i].motion_type == "rotational" for i in idx])
        labels += list(k.secondary_names)
        cols.append(np.where(rot, np.rad2deg(k.secondary), k.secondary))
        labels += [f"{k.name}_residual_N", f"{k.name}_residual_Nm", f"{k.name}_iterations", f"{k.name}_converged"]
        cols.append(np.column_stack([k.max_force, k.max_moment, k.iterations, k.converged.astype(float)]))
    files.append(write_sto(out / f"{name}_knee_secondary.sto", time=time, labels=labels, data=np.hstack(cols),
                           in_degrees=True, name="Knee Secondary Coordinates"))
    return files


def run_cmc_setup(setup_path, results_directory=None, model_file=None, desired_kinematics_file=None,
                  kinematics_in_degrees=None, time_range=None, progress=False):
    """Run an OpenSim CMCTool setup unchanged (overrides: model, desired kinematics, time range)."""
    from knee_ocp.io.setup import read_cmc_setup
    from knee_ocp.model import load_osim

    wall_start = _time.perf_counter()
    setup = read_cmc_setup(setup_path)
    model_path = Path(model_file) if model_file is not None else setup.model_file
    kin = Path(desired_kinematics_file) if desired_kinematics_file is not None else setup.desired_kinematics_file
    named = {"model_file": model_path, "desired_kinematics_file": kin, "task_set_file": setup.task_set_file}
    for label, f in named.items():
        if f is None:
            raise InputError(f"the setup names no {label}", path=setup.path, fix=f"add <{label}>")
        if not Path(f).is_file():
            hint = {"model_file": "; or give the model with --model",
                    "desired_kinematics_file": "; or give it with --desired-kinematics"}.get(label, "")
            raise InputError(f"{label} {str(f)!r} not found", path=setup.path,
                             fix="paths are relative to the setup file's folder" + hint)
    for label in ("constraints_file", "external_loads_file"):
        f = getattr(setup, label)
        if f is not None and not Path(f).is_file():
            raise InputError(f"{label} {str(f)!r} not found", path=setup.path,
                             fix="paths are relative to the setup file's folder")
    t0, t1 = time_range if time_range is not None else (setup.initial_time, setup.final_time)
    model = load_osim(model_path)
    out_dir = Path(results_directory) if results_directory is not None else Path(setup.results_directory)
    lowpass = setup.lowpass_hz if setup.lowpass_hz >= 0 else None
    if not math.isfinite(t0) or not math.isfinite(t1):
        raise InputError("initial_time and final_time must be finite", path=setup.path)
    return run_cmc(model, kin, setup.task_set_file, setup.constraints_file, setup.force_set_files,
                   setup.replace_force_set, setup.external_loads_file, (t0, t1), setup.cmc_time_window,
                   setup.use_fast_optimization_target, lowpass, setup.integrator_error_tolerance,
                   kinematics_in_degrees, out_dir, setup.name or "cmc", progress, wall_start)
