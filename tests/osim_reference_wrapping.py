"""OpenSim's own muscle-path wrapping, for tests/test_wrapping.py (run in the spawned OpenSim process).

Nothing here imports knee_ocp: each function builds or loads a model with OpenSim 4.x, evaluates
paths, and returns plain NumPy results.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from tests.osim_reference import opensim_module


def _vec3(osim, x):
    return osim.Vec3(float(x[0]), float(x[1]), float(x[2]))


def _make_wrap(osim, spec):
    kind = spec["type"]
    if kind == "cylinder":
        w = osim.WrapCylinder()
        w.set_radius(spec["radius"])
        w.set_length(spec["length"])
    elif kind == "sphere":
        w = osim.WrapSphere()
        w.set_radius(spec["radius"])
    elif kind == "ellipsoid":
        w = osim.WrapEllipsoid()
        w.set_dimensions(_vec3(osim, spec["dimensions"]))
    elif kind == "torus":
        w = osim.WrapTorus()
        w.set_inner_radius(spec["inner_radius"])
        w.set_outer_radius(spec["outer_radius"])
    else:
        raise ValueError(kind)
    w.setName(spec["name"])
    w.set_quadrant(spec.get("quadrant", "all"))
    w.set_xyz_body_rotation(_vec3(osim, spec.get("xyz_body_rotation", (0.0, 0.0, 0.0))))
    w.set_translation(_vec3(osim, spec.get("translation", (0.0, 0.0, 0.0))))
    w.set_active(bool(spec.get("active", True)))
    return w


def _transform_arrays(X):
    R = X.R()
    rot = np.array([[R.get(i, j) for j in range(3)] for i in range(3)])
    p = X.p()
    return rot, np.array([p.get(i) for i in range(3)])


def _current_path(osim, path, state):
    """Ground positions of the current path (points and wrap tangent points) and, per entry, the
    name of the wrap object for wrap points ("" otherwise)."""
    current = path.getCurrentPath(state)
    xyz, wrap_of, surface = [], [], []
    for i in range(current.getSize()):
        point = current.get(i)
        loc = point.getLocationInGround(state)
        xyz.append([loc.get(0), loc.get(1), loc.get(2)])
        wrap = point.getWrapObject()
        wrap_of.append("" if wrap is None else wrap.getName())
        wrap_point = osim.PathWrapPoint.safeDownCast(point)
        if wrap_point is not None and i > 0 and wrap_of[i - 1] == wrap_of[i]:
            surface.append(wrap_point.getWrapLength(state))
    return np.array(xyz), wrap_of, np.array(surface)


def wrapped_path_lengths(spec: dict, poses: np.ndarray) -> dict:
    """A two-body model (each body on a FreeJoint from ground) with one PathActuator.

    Parameters
    ----------
    spec : dict
        ``wraps``: list of wrap specs (``type``, ``name``, ``body`` 0 or 1, geometry, ``quadrant``,
        ``xyz_body_rotation``, ``translation``, ``active``); ``points``: list of (frame, (3,)) with
        frame -1 for ground, 0 or 1 for the bodies; ``path_wraps``: list of (wrap name, (start,
        end), method).
    poses : (m, 12) float
        FreeJoint coordinates of body 0 then body 1 per case.

    Returns
    -------
    dict with ``length`` (m,), ``body_R`` (m, 2, 3, 3), ``body_p`` (m, 2, 3), ``points`` (m, n, 3)
    in ground, ``placements`` (list of (R, p) of each wrap in its body), ``current`` (list of
    (k, 3) ground positions of the current path), ``current_wrap`` (list of lists of wrap names), ``surface_lengths`` (list of (n_pairs,)),
    ``xml`` (the model file as OpenSim 4 writes it).
    """
    osim = opensim_module()
    model = osim.Model()
    model.setName("wrap_test")
    bodies = []
    for b in range(2):
        body = osim.Body(f"body{b}", 1.0, osim.Vec3(0.0), osim.Inertia(0.01, 0.01, 0.01))
        model.addBody(body)
        model.addJoint(osim.FreeJoint(f"free{b}", model.getGround(), body))
        bodies.append(body)
    wraps = {}
    for w_spec in spec["wraps"]:
        w = _make_wrap(osim, w_spec)
        bodies[w_spec["body"]].addWrapObject(w)
        wraps[w_spec["name"]] = w
    actuator = osim.PathActuator()
    actuator.setName("actuator")
    for i, (frame, loc) in enumerate(spec["points"]):
        parent = model.getGround() if frame < 0 else bodies[frame]
        actuator.addNewPathPoint(f"p{i}", parent, _vec3(osim, loc))
    model.addForce(actuator)
    path = actuator.updGeometryPath()
    for name, (start, end), method in spec["path_wraps"]:
        path.addPathWrap(wraps[name])
        pw = path.updWrapSet().get(path.getWrapSet().getSize() - 1)
        pw.set_range(0, int(start))
        pw.set_range(1, int(end))
        pw.setMethod({"hybrid": osim.PathWrap.hybrid, "midpoint": osim.PathWrap.midpoint,
                      "axial": osim.PathWrap.axial}[method])  # fmt: skip
    state = model.initSystem()
    path = osim.GeometryPath.safeDownCast(actuator.getPath())

    coords = model.getCoordinateSet()
    out = {"length": [], "body_R": [], "body_p": [], "points": [], "current": [], "current_wrap": [], "surface_lengths": []}
    for q in np.asarray(poses, dtype=float):
        for i in range(12):
            coords.get(i).setValue(state, float(q[i]), False)
        model.realizePosition(state)
        out["length"].append(path.getLength(state))
        Rs, ps = zip(*(_transform_arrays(b.getTransformInGround(state)) for b in bodies), strict=True)
        out["body_R"].append(Rs)
        out["body_p"].append(ps)
        pps = path.getPathPointSet()
        pts = []
        for i in range(pps.getSize()):
            loc = pps.get(i).getLocationInGround(state)
            pts.append([loc.get(0), loc.get(1), loc.get(2)])
        out["points"].append(pts)
        xyz, names, surface = _current_path(osim, path, state)
        out["current"].append(xyz)
        out["current_wrap"].append(names)
        out["surface_lengths"].append(surface)
    out = {k: (np.array(v) if k in ("length", "body_R", "body_p", "points") else v) for k, v in out.items()}
    out["placements"] = [_transform_arrays(wraps[w["name"]].getTransform()) for w in spec["wraps"]]
    with tempfile.TemporaryDirectory() as tmp:
        file = Path(tmp) / "wrap_test.osim"
        model.printToXML(str(file))
        out["xml"] = file.read_text()
    return out


def _without_unregistered_components(osim, model_file, tmp):
    """A copy of ``model_file`` (in ``tmp``) without components of types this OpenSim build does
    not know (e.g. the JAM plugin's Smith2018ArticularContactForce), which do not affect paths."""
    from xml.etree import ElementTree as ET

    names = osim.ArrayStr()
    osim.OpenSimObject.getRegisteredTypenames(names)
    known = {names.get(i) for i in range(names.getSize())}
    tree = ET.parse(model_file)
    removed = False
    for objects in tree.getroot().iter("objects"):
        for child in list(objects):
            if child.tag not in known:
                objects.remove(child)
                removed = True
    if not removed:
        return str(model_file)
    out = Path(tmp) / Path(model_file).name
    tree.write(out)
    return str(out)


def model_wrapped_paths(model_file: str, poses: np.ndarray, max_muscles: int | None = None) -> dict:
    """Lengths of every wrapped muscle path of an .osim model at several poses.

    Parameters
    ----------
    model_file : str
        The .osim file.
    poses : (m, n_coords) float
        Values of the model's coordinates (in CoordinateSet order, SI units), one row per pose;
        locked coordinates are unlocked first.

    Returns
    -------
    dict with ``muscles`` (names of the owners of every GeometryPath with at least one PathWrap:
    muscles, ligaments, path actuators), ``coordinate_names``,
    ``ranges`` (n_coords, 2) and per muscle ``name -> dict`` holding ``length`` (m,),
    ``points`` (m, n_set, 3) ground positions of every path point, ``active`` (m, n_set) bool,
    ``wrap_body`` (names of each PathWrap's body), ``body_R`` (m, n_wraps, 3, 3), ``body_p`` (m,
    n_wraps, 3) of those bodies, ``current`` list of (k, 3).
    """
    osim = opensim_module()
    with tempfile.TemporaryDirectory() as tmp:
        model = osim.Model(_without_unregistered_components(osim, model_file, tmp))
        state = model.initSystem()
    coords = model.getCoordinateSet()
    for i in range(coords.getSize()):
        coords.get(i).setLocked(state, False)
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    ranges = np.array([[coords.get(i).getRangeMin(), coords.get(i).getRangeMax()] for i in range(coords.getSize())])

    muscles = []
    for component in model.getComponentsList():
        if component.getConcreteClassName() != "GeometryPath":
            continue
        path = osim.GeometryPath.safeDownCast(component)
        if path.getWrapSet().getSize() > 0:
            muscles.append((path.getOwner().getName(), path))
    if max_muscles is not None:
        muscles = muscles[:max_muscles]

    out = {"muscles": [m for m, _ in muscles], "coordinate_names": names, "ranges": ranges}
    per = {m: {"length": [], "points": [], "active": [], "body_R": [], "body_p": [], "current": []} for m, _ in muscles}
    for q in np.asarray(poses, dtype=float):
        for i in range(coords.getSize()):
            coords.get(i).setValue(state, float(q[i]), False)
        model.realizePosition(state)
        for name, path in muscles:
            rec = per[name]
            rec["length"].append(path.getLength(state))
            pps = path.getPathPointSet()
            pts, act = [], []
            for j in range(pps.getSize()):
                loc = pps.get(j).getLocationInGround(state)
                pts.append([loc.get(0), loc.get(1), loc.get(2)])
                act.append(bool(pps.get(j).isActive(state)))
            rec["points"].append(pts)
            rec["active"].append(act)
            wset = path.getWrapSet()
            Rs, ps = [], []
            for k in range(wset.getSize()):
                frame = wset.get(k).getWrapObject().getFrame()
                R, p = _transform_arrays(frame.getTransformInGround(state))
                Rs.append(R)
                ps.append(p)
            rec["body_R"].append(Rs)
            rec["body_p"].append(ps)
            rec["current"].append(_current_path(osim, path, state)[0])
    for name, path in muscles:
        rec = per[name]
        wset = path.getWrapSet()
        rec["wrap_body"] = [wset.get(k).getWrapObject().getFrame().getName() for k in range(wset.getSize())]
        rec["wrap_name"] = [wset.get(k).getWrapObject().getName() for k in range(wset.getSize())]
        for key in ("length", "points", "active", "body_R", "body_p"):
            rec[key] = np.array(rec[key])
        out[name] = rec
    return out


def body_fixed_xyz(angles: np.ndarray) -> np.ndarray:
    """Simbody's rotation matrix for body-fixed X-Y-Z angles (rad), (m, 3) -> (m, 3, 3)."""
    osim = opensim_module()
    out = []
    for a in np.asarray(angles, dtype=float):
        rot = osim.Rotation()
        rot.setRotationToBodyFixedXYZ(_vec3(osim, a))
        out.append([[rot.get(i, j) for j in range(3)] for i in range(3)])
    return np.array(out)
