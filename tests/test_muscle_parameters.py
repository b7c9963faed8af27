"""Muscle and actuator parameters read from XML equal what OpenSim reads from the same files."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import pytest

from knee_ocp.errors import InputError, UnsupportedError
from knee_ocp.model.functions import SimmSpline
from knee_ocp.muscles.parameters import (
    CoordinateActuator,
    DeGrooteFregly2016Muscle,
    FiberForceLengthCurve,
    Millard2012EquilibriumMuscle,
    Muscle,
    PointActuator,
    Schutte1993Muscle,
    TendonForceLengthCurve,
    Thelen2003Muscle,
    TorqueActuator,
    document_defaults,
    parse_actuator,
    read_force_set,
)
from tests import osim_reference_functions as ref

MODELS = [
    "opensim-models/Models/Gait2392_Simbody/gait2392_thelen2003muscle.osim",
    "opensim-models/Models/Gait2392_Simbody/gait2392_millard2012muscle.osim",
    "opensim-models/Models/Rajagopal/Rajagopal2016.osim",
    "gc5-ps/2_make_knee_weaker/GC5.osim",  # OpenSim 3.x format
]
FORCE_SET_FILES = [
    "opensim-models/Pipelines/Gait2392_Simbody/gait2392_SO_Residual_Actuators.xml",  # 2.x, with <defaults>
    "opensim-models/Pipelines/Gait2392_Simbody/gait2392_CMC_Actuators.xml",
    "jam/gc6-dm/DM_reserve_actuators.xml",
]
KINDS = {
    "Thelen2003Muscle": Thelen2003Muscle,
    "Millard2012EquilibriumMuscle": Millard2012EquilibriumMuscle,
    "DeGrooteFregly2016Muscle": DeGrooteFregly2016Muscle,
    "Schutte1993Muscle_Deprecated": Schutte1993Muscle,
    "CoordinateActuator": CoordinateActuator,
    "PointActuator": PointActuator,
    "TorqueActuator": TorqueActuator,
}
_OPENSIM_NAMES = {
    "applies_force": "appliesForce",
    "fmax_tendon_strain": "FmaxTendonStrain",
    "fmax_muscle_strain": "FmaxMuscleStrain",
    "kshape_active": "KshapeActive",
    "kshape_passive": "KshapePassive",
    "af": "Af",
    "flen": "Flen",
    "body_a": "bodyA",
    "body_b": "bodyB",
    "active_force_length": "ActiveForceLengthCurve",
    "force_velocity": "ForceVelocityCurve",
    "fiber_force_length": "FiberForceLengthCurve",
    "tendon_force_length": "TendonForceLengthCurve",
}


@pytest.fixture
def fresh_osim(osim):
    """A new OpenSim process for one test: no ``<defaults>`` read elsewhere in the session leaks in."""
    from tests.conftest import OpenSimProcess

    process = OpenSimProcess()
    yield process
    process.close()


@pytest.fixture(scope="module")
def pristine_osim(osim):
    """An OpenSim process that reads no file with a ``<defaults>`` section.

    OpenSim replaces its process-wide default objects with those of every ``<defaults>`` section it
    reads, so a process that has read the gait2392 setup files no longer builds OpenSim's defaults.
    """
    from tests.conftest import OpenSimProcess

    process = OpenSimProcess()
    yield process
    process.close()


def _as_opensim(value):
    """Our dataclass as the dict of OpenSim property names that tests/osim_reference_functions gives."""
    if isinstance(value, SimmSpline):
        return ("SimmSpline", list(value.x), list(value.y))
    if not dataclasses.is_dataclass(value):
        return value
    out = {"kind": getattr(value, "kind", type(value).__name__)}
    for field in dataclasses.fields(value):
        out[_OPENSIM_NAMES.get(field.name, field.name)] = _as_opensim(getattr(value, field.name))
    return out


def _assert_same_parameters(ours, theirs, where):
    """Every property OpenSim has, equal (to the last bit) in ours, and nothing more."""
    ours = _as_opensim(ours)
    ours.pop("name")  # compared by the callers
    assert set(ours) == set(theirs), f"{where}: properties differ: {set(ours) ^ set(theirs)}"
    different = {k: (ours[k], theirs[k]) for k in theirs if ours[k] != theirs[k]}
    assert not different, f"{where}: (ours, OpenSim's) {different}"


@pytest.mark.opensim
@pytest.mark.shared_data
@pytest.mark.parametrize("relative_path", MODELS, ids=lambda p: p.rsplit("/", 1)[-1])
def test_every_actuator_of_a_model_matches_opensim(fresh_osim, shared_data, relative_path):
    path = shared_data / relative_path
    ours = read_force_set(path)
    theirs = fresh_osim.run(ref.model_actuator_parameters, str(path))
    assert [a.name for a in ours] == [t.pop("name") for t in theirs]
    assert sum(isinstance(a, Muscle) for a in ours) >= 80
    for actuator, expected in zip(ours, theirs):
        _assert_same_parameters(actuator, expected, f"{relative_path}: {actuator.name}")


@pytest.mark.opensim
@pytest.mark.shared_data
@pytest.mark.parametrize("relative_path", FORCE_SET_FILES, ids=lambda p: p.rsplit("/", 1)[-1])
def test_every_actuator_of_a_force_set_file_matches_opensim(fresh_osim, shared_data, relative_path):
    path = shared_data / relative_path
    ours = read_force_set(path)
    theirs = fresh_osim.run(ref.force_set_file_parameters, str(path))
    assert ours and [a.name for a in ours] == [t.pop("name") for t in theirs]
    for actuator, expected in zip(ours, theirs):
        _assert_same_parameters(actuator, expected, f"{relative_path}: {actuator.name}")


@pytest.mark.opensim
@pytest.mark.parametrize("kind", KINDS)
def test_defaults_are_opensims(pristine_osim, kind):
    expected = pristine_osim.run(ref.default_parameters, kind)
    _assert_same_parameters(KINDS[kind](name=""), expected, f"default {kind}")
    tag = "Schutte1993Muscle" if kind == "Schutte1993Muscle_Deprecated" else kind
    _assert_same_parameters(parse_actuator(ET.fromstring(f'<{tag} name=""/>')), expected, f"empty <{tag}>")


@pytest.mark.opensim
@pytest.mark.parametrize(
    "kind, set_optional",
    [(kind, True) for kind in KINDS] + [("Millard2012EquilibriumMuscle", False)],
    ids=[*KINDS, "Millard2012EquilibriumMuscle-fitted-curves"],
)
def test_every_property_opensim_writes_is_read(pristine_osim, tmp_path, kind, set_optional):
    path = tmp_path / f"{kind}.xml"
    expected = pristine_osim.run(ref.write_perturbed_object, kind, 11, str(path), set_optional)
    element = ET.parse(path).getroot()[0]
    _assert_same_parameters(parse_actuator(element, path), expected, f"perturbed {kind}")


@pytest.mark.shared_data
def test_every_force_set_in_the_reference_data_is_read(shared_data):
    files = sorted(shared_data.rglob("*.osim")) + sorted(shared_data.rglob("*_Actuators.xml"))
    counts = {}
    for path in files:
        for actuator in read_force_set(path):
            counts[actuator.kind] = counts.get(actuator.kind, 0) + 1
            assert math.isfinite(actuator.optimal_force), f"{path}: {actuator.name}"
    assert counts["Thelen2003Muscle"] >= 400 and counts["Millard2012EquilibriumMuscle"] >= 400
    assert counts["PointActuator"] >= 3 and counts["TorqueActuator"] >= 3


def test_document_defaults_fill_in_what_an_object_omits(tmp_path):
    path = tmp_path / "reserves.xml"
    path.write_text(
        '<OpenSimDocument Version="20302"><ForceSet name="r">'
        '<defaults><CoordinateActuator name="default"><optimal_force>250</optimal_force>'
        "<min_control>-7</min_control></CoordinateActuator></defaults>"
        '<objects><CoordinateActuator name="a"><coordinate>knee_angle_r</coordinate></CoordinateActuator>'
        '<CoordinateActuator name="b"><isDisabled>true</isDisabled><optimal_force>5</optimal_force>'
        "</CoordinateActuator><Blankevoort1991Ligament name=\"ACL\"/></objects></ForceSet></OpenSimDocument>"
    )
    a, b = read_force_set(path)
    assert (a.coordinate, a.optimal_force, a.min_control, a.max_control, a.applies_force) == (
        "knee_angle_r", 250.0, -7.0, math.inf, True)
    assert (b.optimal_force, b.min_control, b.applies_force) == (5.0, -7.0, False)
    assert set(document_defaults(ET.parse(path).getroot())) == {"CoordinateActuator"}


@pytest.mark.opensim
def test_omitted_and_empty_names_are_told_apart_as_in_opensim(pristine_osim, tmp_path):
    path = tmp_path / "actuators.xml"
    path.write_text(
        '<OpenSimDocument Version="40000"><ForceSet name="r"><objects>'
        '<CoordinateActuator name="empty"><coordinate>  </coordinate></CoordinateActuator>'
        '<CoordinateActuator name="omitted"/><TorqueActuator name="t"><bodyA></bodyA></TorqueActuator>'
        "</objects></ForceSet></OpenSimDocument>"
    )
    theirs = pristine_osim.run(ref.force_set_file_parameters, str(path))
    for actuator, expected in zip(read_force_set(path), theirs, strict=True):
        assert actuator.name == expected.pop("name")
        _assert_same_parameters(actuator, expected, actuator.name)


def test_fitted_curve_values_follow_the_strains():
    element = ET.fromstring(
        '<Millard2012EquilibriumMuscle name="m"><FiberForceLengthCurve><strain_at_zero_force>0.1'
        "</strain_at_zero_force><strain_at_one_norm_force>0.6</strain_at_one_norm_force></FiberForceLengthCurve>"
        "<TendonForceLengthCurve><strain_at_one_norm_force>0.04</strain_at_one_norm_force>"
        "</TendonForceLengthCurve></Millard2012EquilibriumMuscle>"
    )
    muscle = parse_actuator(element)
    assert muscle.fiber_force_length == FiberForceLengthCurve(
        strain_at_zero_force=0.1, strain_at_one_norm_force=0.6, stiffness_at_one_norm_force=2.0 / 0.5)
    assert muscle.tendon_force_length == TendonForceLengthCurve(
        strain_at_one_norm_force=0.04, stiffness_at_one_norm_force=1.375 / 0.04)


def test_parameters_are_immutable_values():
    muscle = Thelen2003Muscle(name="vasint_r", max_isometric_force=5000.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        muscle.max_isometric_force = 1.0
    assert muscle == dataclasses.replace(Thelen2003Muscle(name="vasint_r"), max_isometric_force=5000.0)
    assert muscle.kind == "Thelen2003Muscle"


@pytest.mark.parametrize(
    "xml, error, words",
    [
        ('<RigidTendonMuscle name="m"/>', UnsupportedError, "RigidTendonMuscle"),
        ('<Thelen2003Muscle name="m"><Af>fast</Af></Thelen2003Muscle>', InputError, "not a number"),
        ('<Thelen2003Muscle name="m"><appliesForce>yes</appliesForce></Thelen2003Muscle>', InputError, "true or false"),
        ('<PointActuator name="p"><point>0 1</point></PointActuator>', InputError, "3 numbers"),
        ('<Millard2012EquilibriumMuscle name="m"><TendonForceLengthCurve><curviness>0.5</curviness>'
         "</TendonForceLengthCurve></Millard2012EquilibriumMuscle>", InputError, "all of"),
        ('<DeGrooteFregly2016Muscle name="m"><tendon_compliance_dynamics_mode>fast'
         "</tendon_compliance_dynamics_mode></DeGrooteFregly2016Muscle>", InputError, "implicit"),
    ],
)
def test_bad_actuators_raise_input_errors_naming_the_file(xml, error, words):
    with pytest.raises(error, match=words) as caught:
        parse_actuator(ET.fromstring(xml), "model.osim")
    assert caught.value.path.name == "model.osim" and caught.value.fix


def test_read_force_set_reports_files_it_cannot_use(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_force_set(tmp_path / "missing.xml")
    (tmp_path / "broken.xml").write_text("<ForceSet><objects>")
    with pytest.raises(InputError, match="XML"):
        read_force_set(tmp_path / "broken.xml")
    (tmp_path / "setup.xml").write_text("<OpenSimDocument><AnalyzeTool/></OpenSimDocument>")
    with pytest.raises(InputError, match="no <ForceSet>"):
        read_force_set(tmp_path / "setup.xml")
