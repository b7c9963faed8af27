"""OpenSim's own functions and muscle parameters, evaluated in the reference process (conftest.osim).

Each function takes plain Python / NumPy arguments and returns plain NumPy / Python results.
Nothing here imports knee_ocp.
"""

from __future__ import annotations

import numpy as np

from tests.osim_reference import opensim_module


# --------------------------------------------------------------------------------------------------
# Functions
# --------------------------------------------------------------------------------------------------


def _build(osim, spec):
    """An OpenSim Function from a spec tuple: ("Constant", v), ("LinearFunction", slope, intercept),
    ("PolynomialFunction", coefficients), ("SimmSpline", x, y), ("MultiplierFunction", spec, scale)."""
    kind = spec[0]
    if kind == "Constant":
        return osim.Constant(float(spec[1]))
    if kind == "LinearFunction":
        return osim.LinearFunction(float(spec[1]), float(spec[2]))
    if kind == "PolynomialFunction":
        return osim.PolynomialFunction(osim.Vector([float(c) for c in spec[1]]))
    if kind == "SimmSpline":
        spline = osim.SimmSpline()
        for x, y in zip(spec[1], spec[2]):
            spline.addPoint(float(x), float(y))
        return spline
    if kind == "MultiplierFunction":
        inner = _build(osim, spec[1])
        inner.thisown = False  # the MultiplierFunction owns it (else Python frees it under it)
        multiplier = osim.MultiplierFunction()
        multiplier.setFunction(inner)
        multiplier.setScale(float(spec[2]))
        return multiplier
    raise ValueError(kind)


def _value_and_derivatives(osim, function, x):
    """(n, 3) array: value, first and second derivative of an OpenSim Function at each x."""
    first = osim.StdVectorInt([0])
    second = osim.StdVectorInt([0, 0])
    out = np.empty((len(x), 3))
    for i, xi in enumerate(x):
        arg = osim.Vector(1, float(xi))
        out[i] = function.calcValue(arg), function.calcDerivative(first, arg), function.calcDerivative(second, arg)
    return out


def function_values(specs, xs):
    """Value and derivatives of each spec'd function at its own points: list of (n_i, 3) arrays."""
    osim = opensim_module()
    return [_value_and_derivatives(osim, _build(osim, spec), x) for spec, x in zip(specs, xs)]


def transform_axis_values(model_path, xs):
    """Value and derivatives of CustomJoint transform-axis functions of a model as OpenSim loads it.

    Parameters
    ----------
    model_path : str
    xs : dict (joint name, axis name) -> (n,) array

    Returns
    -------
    dict (joint name, axis name) -> (n, 3) array
    """
    osim = opensim_module()
    model = osim.Model(str(model_path))
    out = {}
    joints = model.getJointSet()
    for (joint_name, axis_name), x in xs.items():
        joint = osim.CustomJoint.safeDownCast(joints.get(joint_name))
        transform = joint.getSpatialTransform()
        axes = [transform.getTransformAxis(i) for i in range(6)]
        axis = next(a for a in axes if a.getName() == axis_name)
        out[joint_name, axis_name] = _value_and_derivatives(osim, axis.get_function(), x)
    return out


def moving_path_point_values(model_path, xs):
    """Value and derivatives of MovingPathPoint location functions of a model as OpenSim loads it.

    Parameters
    ----------
    model_path : str
    xs : dict (force name, point name, "x_location" | "y_location" | "z_location") -> (n,) array

    Returns
    -------
    dict, same keys -> (n, 3) array
    """
    osim = opensim_module()
    model = osim.Model(str(model_path))
    forces = model.getForceSet()
    out = {}
    for (force_name, point_name, which), x in xs.items():
        path_points = osim.Muscle.safeDownCast(forces.get(force_name)).getGeometryPath().getPathPointSet()
        point = osim.MovingPathPoint.safeDownCast(path_points.get(point_name))
        function = {"x_location": point.get_x_location, "y_location": point.get_y_location,
                    "z_location": point.get_z_location}[which]()
        out[force_name, point_name, which] = _value_and_derivatives(osim, function, x)
    return out


# --------------------------------------------------------------------------------------------------
# Muscle and actuator parameters
# --------------------------------------------------------------------------------------------------

_SKIPPED_PROPERTIES = {"GeometryPath", "path", "components", "name"}
_CURVES_IN_USE = {
    "FiberForceLengthCurve": {"stiffness_at_low_force": "getStiffnessAtLowForceInUse",
                              "stiffness_at_one_norm_force": "getStiffnessAtOneNormForceInUse",
                              "curviness": "getCurvinessInUse"},
    "TendonForceLengthCurve": {"stiffness_at_one_norm_force": "getStiffnessAtOneNormForceInUse",
                               "norm_force_at_toe_end": "getNormForceAtToeEndInUse",
                               "curviness": "getCurvinessInUse"},
}


def _properties(osim, obj):
    """Every property of an OpenSim object by its OpenSim name, as plain Python values.

    Objects (Millard curves) become dicts; a Millard curve's optional properties hold the values in
    use (OpenSim's fitted ones when the file leaves them empty); a spline becomes ("SimmSpline", x, y).
    """
    helper = osim.PropertyHelper
    concrete = obj.getConcreteClassName()
    if concrete == "SimmSpline":
        spline = osim.SimmSpline.safeDownCast(obj)
        n = spline.getSize()
        return ("SimmSpline", [spline.getX(i) for i in range(n)], [spline.getY(i) for i in range(n)])
    out = {"kind": concrete}
    for i in range(obj.getNumProperties()):
        prop = obj.getPropertyByIndex(i)
        name, kind = prop.getName(), prop.getTypeName()
        if name in _SKIPPED_PROPERTIES:
            continue
        if prop.size() == 0:
            out[name] = None
        elif kind == "double":
            out[name] = helper.getValueDouble(prop)
        elif kind == "bool":
            out[name] = helper.getValueBool(prop)
        elif kind == "string":
            out[name] = helper.getValueString(prop)
        elif kind == "Vec3":
            out[name] = tuple(helper.getValueVec3(prop, j) for j in range(3))
        elif prop.isObjectProperty():
            out[name] = _properties(osim, prop.getValueAsObject(0))
        else:
            out[name] = prop.toString()
    if concrete in _CURVES_IN_USE:
        # A curve read from a file computes its values in use only when next updated: update a copy.
        copy = obj.clone()
        curve = getattr(osim, concrete).safeDownCast(copy)
        if concrete == "FiberForceLengthCurve":
            curve.setCurveStrains(curve.get_strain_at_zero_force(), curve.get_strain_at_one_norm_force())
        else:
            curve.setStrainAtOneNormForce(curve.get_strain_at_one_norm_force())
        for name, getter in _CURVES_IN_USE[concrete].items():
            out[name] = getattr(curve, getter)()
        out["fitted"] = curve.isFittedCurveBeingUsed()
    return out


def model_actuator_parameters(model_path):
    """Properties of every actuator of a model's ForceSet after ``initSystem``: list of dicts, with name."""
    osim = opensim_module()
    model = osim.Model(str(model_path))
    model.initSystem()
    forces = model.getForceSet()
    out = []
    for i in range(forces.getSize()):
        force = forces.get(i)
        if osim.Actuator.safeDownCast(force) is None:
            continue
        concrete = getattr(osim, force.getConcreteClassName(), None)
        typed = concrete.safeDownCast(force) if concrete is not None else force
        out.append({"name": force.getName(), **_properties(osim, typed)})
    return out


def force_set_file_parameters(path):
    """Properties of every actuator of a force-set file as OpenSim reads it: list of dicts, with name."""
    osim = opensim_module()
    forces = osim.ForceSet(str(path))
    return [{"name": forces.get(i).getName(), **_properties(osim, forces.get(i))} for i in range(forces.getSize())]


def _new(osim, kind):
    """A new OpenSim object of a class, from its constructor where Python has it.

    ``newInstanceOfType`` clones the registered default object, which every file read in this process
    with a ``<defaults>`` section has replaced: call it only in a process that has read no such file.
    """
    cls = getattr(osim, kind, None)
    return cls() if cls is not None else osim.OpenSimObject.newInstanceOfType(kind)


def default_parameters(kind):
    """Properties of OpenSim's default object of a class (e.g. "Thelen2003Muscle")."""
    osim = opensim_module()
    return _properties(osim, _new(osim, kind))


def write_perturbed_object(kind, seed, path, set_optional_curve_properties=True):
    """Write OpenSim's default ``kind`` object with every number and flag changed, as OpenSim writes it.

    Numbers are scaled by 1 +- 5 % (zeros become small positives), flags flipped, and (if asked) each
    Millard curve's optional properties all set, so that the file exercises every property. Returns the
    properties of the object OpenSim reads back from ``path``.
    """
    osim = opensim_module()
    rng = np.random.default_rng(seed)
    obj = _new(osim, kind)
    obj.setName(f"perturbed_{kind}")
    _perturb(osim, obj, rng, set_optional_curve_properties)
    obj.printToXML(str(path))
    return _properties(osim, osim.OpenSimObject.makeObjectFromFile(str(path)))


_CURVE_KINDS = {"ActiveForceLengthCurve", "ForceVelocityCurve", "FiberForceLengthCurve", "TendonForceLengthCurve"}
_CURVE_OPTIONALS = {
    "FiberForceLengthCurve": {"stiffness_at_low_force": 0.21, "stiffness_at_one_norm_force": 2.7, "curviness": 0.7},
    "TendonForceLengthCurve": {"stiffness_at_one_norm_force": 29.0, "norm_force_at_toe_end": 0.6, "curviness": 0.55},
}


def _perturb(osim, obj, rng, set_optional):
    helper = osim.PropertyHelper
    concrete = obj.getConcreteClassName()
    for i in range(obj.getNumProperties()):
        prop = obj.getPropertyByIndex(i)
        name, kind = prop.getName(), prop.getTypeName()
        if name in _SKIPPED_PROPERTIES:
            continue
        if prop.isObjectProperty() and kind in _CURVE_KINDS:
            curve = getattr(osim.Millard2012EquilibriumMuscle.safeDownCast(obj), f"upd_{name}")()
            _perturb(osim, curve, rng, set_optional)
        elif kind == "double" and prop.size() > 0:
            value = helper.getValueDouble(prop)
            helper.setValueDouble(value * rng.uniform(0.95, 1.05) if value else 0.01 * rng.uniform(1, 2), prop)
        elif kind == "bool":
            helper.setValueBool(not helper.getValueBool(prop), prop)
        elif kind == "string" and name == "tendon_compliance_dynamics_mode":
            helper.setValueString("implicit", prop)
        elif kind == "string" and prop.size() == 0:
            helper.appendValueString(f"{name}_{rng.integers(100)}", prop)
        elif kind == "string":
            helper.setValueString(f"{name}_{rng.integers(100)}", prop)
        elif kind == "Vec3":
            for j in range(3):
                helper.setValueVec3(rng.normal(), prop, j)
    if concrete in _CURVE_OPTIONALS and set_optional:
        curve = getattr(osim, concrete).safeDownCast(obj)
        curve.setOptionalProperties(*_CURVE_OPTIONALS[concrete].values())
