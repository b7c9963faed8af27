"""OpenSim functions (splines, polynomials, ...) read from XML agree with OpenSim itself."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from knee_ocp.errors import InputError, UnsupportedError
from knee_ocp.model.functions import (
    FUNCTION_TAGS,
    Constant,
    LinearFunction,
    MultiplierFunction,
    PolynomialFunction,
    SimmSpline,
    parse_function,
)
from tests import osim_reference_functions as ref

RTOL_VALUE = 1e-12
RTOL_DERIVATIVE = 1e-9

MODELS_WITH_CUSTOM_JOINTS = [
    "opensim-models/Models/Gait2392_Simbody/gait2392_thelen2003muscle.osim",  # 4.x SimmSpline knee
    "gc5-ps/2_make_knee_weaker/GC5.osim",  # 3.x <function> wrappers
    "opensim-models/Models/Rajagopal/RajagopalLaiUhlrich2023.osim",  # PolynomialFunction
    "opensim-models/Pipelines/Gait2392_Simbody/OutputReference/subject01_simbody_adjusted.osim",  # scaled
]


def _evaluate(function, x):
    """(n, 3) value, first and second derivative."""
    return np.stack([function(x), function.derivative(x, 1), function.derivative(x, 2)], axis=1)


def _assert_matches_opensim(ours, theirs, what):
    """Values to 1e-12 and derivatives to 1e-9, relative to the largest magnitude in each column."""
    for column, rtol, name in ((0, RTOL_VALUE, "value"), (1, RTOL_DERIVATIVE, "d/dx"), (2, RTOL_DERIVATIVE, "d2/dx2")):
        scale = max(np.max(np.abs(theirs[:, column])), 1e-300)
        np.testing.assert_allclose(ours[:, column], theirs[:, column], rtol=rtol, atol=rtol * scale,
                                   err_msg=f"{what}: {name}")


def _probe_points(knots=None, rng=None):
    """Points that exercise a function: a grid past both ends, the knots, and points a hair off them."""
    lo, hi = (-3.0, 3.0) if knots is None else (min(knots), max(knots))
    width = max(hi - lo, 1.0)
    points = [np.linspace(lo - 0.5 * width, hi + 0.5 * width, 41)]
    if knots is not None:
        knots = np.asarray(knots)
        points += [knots, knots + 1e-9, knots - 1e-9, [lo - 1e-14, lo + 1e-14, hi - 1e-14, hi + 1e-14]]
        points += [[lo - 1e-12, lo + 1e-12, hi - 1e-12, hi + 1e-12]]
    if rng is not None:
        points.append(rng.uniform(lo, hi, 20))
    return np.concatenate([np.asarray(p, dtype=float) for p in points])


def _random_spline_spec(rng, n):
    gaps = rng.choice([1e-3, 0.1, 1.0, 3.0], size=n - 1) * rng.uniform(0.2, 1.0, size=n - 1)
    if n > 3 and rng.random() < 0.2:
        gaps[rng.integers(n - 1)] = 0.0  # a repeated knot
    x = rng.uniform(-2, 2) + np.concatenate([[0.0], np.cumsum(gaps)])
    y = rng.normal(scale=rng.choice([1e-2, 1.0, 100.0]), size=n)
    return ("SimmSpline", x.tolist(), y.tolist())


def _knee_from_spec(spec):
    kind = spec[0]
    if kind == "SimmSpline":
        return SimmSpline(spec[1], spec[2])
    if kind == "PolynomialFunction":
        return PolynomialFunction(spec[1])
    if kind == "LinearFunction":
        return LinearFunction(spec[1], spec[2])
    if kind == "Constant":
        return Constant(spec[1])
    return MultiplierFunction(_knee_from_spec(spec[1]), spec[2])


def _function_element(parent):
    """The function of a TransformAxis or MovingPathPoint coordinate: 4.x inline, 3.x in <function>."""
    wrapper = parent.find("function")
    if wrapper is not None:
        return wrapper
    return next(child for child in parent if child.tag in FUNCTION_TAGS)


@pytest.mark.opensim
def test_simm_spline_matches_opensim_on_random_knots(osim):
    rng = np.random.default_rng(20240611)
    specs = [_random_spline_spec(rng, n) for n in [2, 2, 3, 3, 4, 4, 5] + list(rng.integers(2, 16, 60))]
    xs = [_probe_points(spec[1], rng) for spec in specs]
    theirs = osim.run(ref.function_values, specs, xs)
    for spec, x, expected in zip(specs, xs, theirs):
        _assert_matches_opensim(_evaluate(_knee_from_spec(spec), x), expected, f"{len(spec[1])}-knot spline")


@pytest.mark.opensim
def test_polynomial_linear_constant_and_multiplier_match_opensim(osim):
    rng = np.random.default_rng(7)
    specs = [("PolynomialFunction", rng.normal(size=n).tolist()) for n in (1, 2, 3, 5, 8)]
    specs += [("LinearFunction", -0.3, 1.7), ("Constant", 0.25)]
    specs += [("MultiplierFunction", inner, 1.0987) for inner in (specs[3], specs[5], specs[6])]
    specs += [("MultiplierFunction", _random_spline_spec(rng, 9), 0.9885)]
    xs = [_probe_points(spec[1][1] if spec[0] == "MultiplierFunction" and spec[1][0] == "SimmSpline" else None)
          for spec in specs]
    theirs = osim.run(ref.function_values, specs, xs)
    for spec, x, expected in zip(specs, xs, theirs):
        _assert_matches_opensim(_evaluate(_knee_from_spec(spec), x), expected, spec[0])


@pytest.mark.opensim
@pytest.mark.shared_data
@pytest.mark.parametrize("relative_path", MODELS_WITH_CUSTOM_JOINTS, ids=lambda p: p.rsplit("/", 1)[-1])
def test_every_joint_function_of_a_model_matches_opensim(osim, shared_data, relative_path):
    path = shared_data / relative_path
    functions, xs = {}, {}
    for joint in ET.parse(path).getroot().iter("CustomJoint"):
        for axis in joint.iter("TransformAxis"):
            key = joint.get("name"), axis.get("name")
            functions[key] = parse_function(_function_element(axis), path)
            xs[key] = _probe_points(getattr(_innermost(functions[key]), "x", None))
    assert any(isinstance(_innermost(f), SimmSpline) for f in functions.values())
    theirs = osim.run(ref.transform_axis_values, str(path), xs)
    for key, function in functions.items():
        _assert_matches_opensim(_evaluate(function, xs[key]), theirs[key], f"{relative_path} {key}")


@pytest.mark.opensim
@pytest.mark.shared_data
def test_moving_path_point_functions_match_opensim(osim, shared_data):
    path = shared_data / MODELS_WITH_CUSTOM_JOINTS[-1]
    functions, xs = {}, {}
    for force in ET.parse(path).getroot().find(".//ForceSet/objects"):
        for point in force.iter("MovingPathPoint"):
            for which in ("x_location", "y_location", "z_location"):
                key = force.get("name"), point.get("name"), which
                functions[key] = parse_function(point.find(which), path)
                xs[key] = _probe_points(_innermost(functions[key]).x)
    assert len(functions) == 24
    theirs = osim.run(ref.moving_path_point_values, str(path), xs)
    for key, function in functions.items():
        _assert_matches_opensim(_evaluate(function, xs[key]), theirs[key], f"{key}")


@pytest.mark.opensim
@pytest.mark.shared_data
def test_natural_cubic_spline_reads_as_opensim_reads_it(osim, shared_data):
    # OpenSim 4 maps NaturalCubicSpline to SimmSpline; the gait2392 force-set files hold such curves.
    path = shared_data / "opensim-models/Pipelines/Gait2392_Simbody/gait2392_SO_Residual_Actuators.xml"
    splines = [parse_function(e, path) for e in ET.parse(path).getroot().iter("NaturalCubicSpline")]
    assert splines and all(isinstance(s, SimmSpline) for s in splines)
    specs = [("SimmSpline", s.x, s.y) for s in splines]
    xs = [_probe_points(s.x) for s in splines]
    theirs = osim.run(ref.function_values, specs, xs)
    for spline, x, expected in zip(splines, xs, theirs):
        _assert_matches_opensim(_evaluate(spline, x), expected, "NaturalCubicSpline")


@pytest.mark.shared_data
def test_every_function_in_the_reference_data_is_read(shared_data):
    files = sorted(shared_data.rglob("*.osim")) + sorted(shared_data.rglob("*.xml"))
    count = 0
    for path in files:
        root = ET.parse(path).getroot()
        multipliers = root.iter("MultiplierFunction")
        nested = {id(inner) for outer in multipliers for inner in outer.iter() if inner is not outer}
        for element in root.iter():
            if element.tag in FUNCTION_TAGS and id(element) not in nested:
                function = parse_function(element, path)
                assert np.all(np.isfinite(function(np.linspace(-3, 3, 7)))), f"{path}: <{element.tag}>"
                count += 1
    assert count > 1000


def test_derivatives_agree_with_central_differences():
    rng = np.random.default_rng(3)
    h = 1e-5
    for n in (2, 3, 4, 7, 12):
        spline = _knee_from_spec(_random_spline_spec(rng, n))
        knots = np.array(spline.x)
        x = np.concatenate([rng.uniform(knots[0], knots[-1], 30), knots[0] - [1.0, 0.1], knots[-1] + [0.1, 1.0]])
        x = x[np.min(np.abs(x[:, None] - knots[None, :]), axis=1) > 10 * h]  # away from the knots
        for function in (spline, MultiplierFunction(spline, 1.3), PolynomialFunction(rng.normal(size=n))):
            for order in (1, 2):
                central = (function.derivative(x + h, order - 1) - function.derivative(x - h, order - 1)) / (2 * h)
                scale = np.max(np.abs(central)) + 1e-12
                np.testing.assert_allclose(function.derivative(x, order), central, rtol=1e-5, atol=1e-6 * scale)


def test_spline_continues_as_the_tangent_line_beyond_its_knots():
    spline = SimmSpline((0.0, 0.5, 1.0, 2.0, 2.5), (0.0, 0.3, -0.2, 0.4, 0.1))
    for end, outward in ((0.0, -1.0), (2.5, 1.0)):
        far = end + outward * np.array([0.1, 1.0, 10.0])
        np.testing.assert_allclose(spline(far), spline(end) + (far - end) * spline.derivative(end), rtol=1e-14)
        assert np.all(spline.derivative(far, 2) == 0.0)


def test_three_knot_spline_is_the_parabola_through_them():
    x = (-1.0, 0.5, 2.0)
    y = tuple(3.0 * v**2 - v + 2.0 for v in x)
    probe = np.linspace(-1, 2, 13)
    np.testing.assert_allclose(SimmSpline(x, y)(probe), 3.0 * probe**2 - probe + 2.0, rtol=1e-13)


def test_spline_through_samples_of_a_cubic_reproduces_it():
    # Forsythe-Malcolm-Moler end conditions are exact for cubics (a natural spline is not).
    x = np.array([0.0, 0.3, 1.0, 1.1, 2.0, 3.5])
    cubic = np.poly1d([0.5, -2.0, 1.0, 3.0])
    probe = np.linspace(0.0, 3.5, 29)
    np.testing.assert_allclose(SimmSpline(x, cubic(x))(probe), cubic(probe), rtol=1e-12, atol=1e-12)


def test_scalars_give_floats_and_arrays_keep_their_shape():
    spline = SimmSpline((0.0, 1.0, 2.0, 3.0), (1.0, 2.0, 0.0, 1.0))
    assert type(spline(0.5)) is float and type(spline.derivative(0.5, 2)) is float
    grid = np.linspace(-1, 4, 12).reshape(3, 4)
    for function in (spline, Constant(2.0), LinearFunction(2.0, 1.0), PolynomialFunction((1.0, 0.0, 2.0))):
        assert function(grid).shape == (3, 4)
        assert function.derivative(grid, 1).shape == (3, 4)
        np.testing.assert_array_equal(function(grid)[1, 2], function(grid[1, 2]))


def test_functions_are_immutable_values():
    spline = SimmSpline((0.0, 1.0, 2.0), (1.0, 2.0, 0.0))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spline.y = (0.0, 0.0, 0.0)
    assert spline == SimmSpline([0, 1, 2], [1, 2, 0])
    assert len({spline, SimmSpline((0.0, 1.0, 2.0), (1.0, 2.0, 0.0))}) == 1


def test_parse_reads_opensim_3_and_4_forms():
    four = ET.fromstring('<SimmSpline name="function"><x> 0 1 2</x><y>0 1 0 </y></SimmSpline>')
    three = ET.fromstring("<function><SimmSpline><x>0 1 2</x><y>0 1 0</y></SimmSpline></function>")
    wrapped = ET.fromstring(
        "<coupled_coordinates_function><MultiplierFunction><function><LinearFunction>"
        "<coefficients>2 0.5</coefficients></LinearFunction></function><scale>3</scale>"
        "</MultiplierFunction></coupled_coordinates_function>"
    )
    assert parse_function(four) == parse_function(three) == SimmSpline((0, 1, 2), (0, 1, 0))
    assert parse_function(wrapped) == MultiplierFunction(LinearFunction(2.0, 0.5), 3.0)
    assert parse_function(wrapped)(1.0) == 7.5


def test_parse_fills_in_opensim_defaults_for_omitted_properties():
    assert parse_function(ET.fromstring("<Constant/>")) == Constant(0.0)
    assert parse_function(ET.fromstring("<LinearFunction/>")) == LinearFunction(1.0, 0.0)
    assert parse_function(ET.fromstring("<PolynomialFunction/>")) == PolynomialFunction((1.0,))
    assert parse_function(ET.fromstring("<MultiplierFunction><function><Constant><value>2</value></Constant>"
                                        "</function></MultiplierFunction>")) == MultiplierFunction(Constant(2.0), 1.0)


class _LinedElement(ET.Element):
    """An Element that remembers its source line, as a line-recording parser would provide."""


@pytest.mark.parametrize(
    "xml, error, words",
    [
        ("<function><Spline3><x>0 1</x></Spline3></function>", InputError, "<Spline3> is not"),
        ("<function></function>", InputError, "holds no OpenSim function"),
        ("<function><GCVSpline><x>0 1</x></GCVSpline></function>", UnsupportedError, "GCVSpline"),
        ("<SimmSpline><x>0 1 2</x><y>0 1</y></SimmSpline>", InputError, "as many y"),
        ("<SimmSpline><x>0</x><y>0</y></SimmSpline>", InputError, "at least 2"),
        ("<SimmSpline><x>0 2 1</x><y>0 1 2</y></SimmSpline>", InputError, "non-decreasing"),
        ("<SimmSpline><x>0 a</x><y>0 1</y></SimmSpline>", InputError, "not numbers"),
        ("<LinearFunction><coefficients>1 2 3</coefficients></LinearFunction>", InputError, "slope and intercept"),
        ("<Constant><value>1 2</value></Constant>", InputError, "one number"),
    ],
)
def test_bad_functions_raise_input_errors_naming_the_file(xml, error, words):
    with pytest.raises(error, match=words) as caught:
        parse_function(ET.fromstring(xml), "model.osim")
    assert caught.value.path.name == "model.osim" and caught.value.fix


def test_errors_give_the_line_when_the_parser_recorded_it():
    element = _LinedElement("Spline3")
    element.sourceline = 42
    with pytest.raises(InputError) as caught:
        parse_function(element, "model.osim")
    assert caught.value.line == 42 and "line 42" in str(caught.value)


def _innermost(function):
    while isinstance(function, MultiplierFunction):
        function = function.function
    return function
