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
