"""Bad model files raise InputError naming the file, the line and the fix."""

import pytest

from knee_ocp.errors import InputError, UnsupportedError
from knee_ocp.model import load_osim
from knee_ocp.demo.leg import write_leg_model


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        load_osim(tmp_path / "nope.osim")


def test_malformed_xml_names_line(tmp_path):
    path = tmp_path / "bad.osim"
    path.write_text('<?xml version="1.0"?>\n<OpenSimDocument Version="40000">\n<Model name="m">\n</OpenSimDocument>\n')
    with pytest.raises(InputError) as err:
        load_osim(path)
    assert str(path) in str(err.value) and "line 4" in str(err.value)


def test_unknown_joint_type_names_line_and_fix(tmp_path):
    path = write_leg_model(tmp_path / "leg.osim")
    text = path.read_text().replace("<PinJoint", "<WobblyJoint").replace("</PinJoint>", "</WobblyJoint>")
    path.write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "<WobblyJoint" in t)
    with pytest.raises(UnsupportedError) as err:
        load_osim(path)
    assert f"line {line}" in str(err.value) and "WobblyJoint" in str(err.value) and "use one of" in str(err.value)


def test_unknown_coordinate_in_transform_axis(tmp_path):
    path = write_leg_model(tmp_path / "leg.osim")
    path.write_text(path.read_text().replace("<coordinates>knee_angle</coordinates><axis>1 0 0</axis>",
                                             "<coordinates>knee_angel</coordinates><axis>1 0 0</axis>"))
    with pytest.raises(InputError, match="knee_angel"):
        load_osim(path)
