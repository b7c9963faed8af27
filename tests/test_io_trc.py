"""Reading and writing .trc marker files, checked against OpenSim's TRC reader."""

from __future__ import annotations

import string

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from knee_ocp.errors import InputError
from knee_ocp.io import read_trc, write_trc
from tests import osim_reference_io as ref

SCALE = {"mm": 1e-3, "m": 1.0}


@pytest.mark.shared_data
@pytest.mark.opensim
def test_every_reference_trc_matches_opensim_in_metres(shared_data, osim):
    files = sorted(shared_data.rglob("*.trc"))
    assert len(files) >= 9
    for path in files:
        ours = read_trc(path)
        theirs = osim.run(ref.read_markers, str(path))
        assert list(ours.names) == theirs["names"], path
        assert ours.units == theirs["units"]
        np.testing.assert_allclose(ours.time, theirs["time"], rtol=0, atol=1e-12)
        expected = theirs["positions"] * SCALE[theirs["units"]]
        np.testing.assert_array_equal(np.isnan(ours.positions), np.isnan(expected), err_msg=str(path))
        np.testing.assert_allclose(ours.positions, expected, rtol=1e-15, atol=0, err_msg=str(path))


@pytest.mark.shared_data
def test_missing_markers_are_nan_and_named(shared_data):
    trial = read_trc(shared_data / "gc5-ps/4_run_simulations/Common_inputs/trc/PS_ngait_og_ss1.trc")
    assert trial.rate == 120.0 and trial.positions.shape == (132, 36, 3)
    missing = np.isnan(trial.positions).any(axis=2)
    # a missing marker loses all three coordinates together
    assert (np.isnan(trial.positions).all(axis=2) == missing).all()
    assert 0 < missing.sum() < missing.size
    first = trial.names[np.flatnonzero(missing.any(axis=0))[0]]
    assert np.isnan(trial.marker(first)).any()
    with pytest.raises(InputError, match="no marker"):
        trial.marker("NotAMarker")


@pytest.mark.opensim
def test_written_trc_reads_back_here_and_in_opensim(tmp_path, osim):
    rng = np.random.default_rng(7)
    time = np.arange(20) / 100.0
    positions = rng.normal(size=(20, 3, 3))
    positions[4, 1] = np.nan
    path = write_trc(tmp_path / "m.trc", time, ["A", "B.knee", "C_3"], positions)
    back = read_trc(path)
    np.testing.assert_array_equal(back.time, time)
    np.testing.assert_allclose(back.positions, positions, rtol=1e-15, atol=1e-18)
    assert back.rate == pytest.approx(100.0)
    theirs = osim.run(ref.read_markers, str(path))
    assert theirs["names"] == ["A", "B.knee", "C_3"]
    np.testing.assert_allclose(theirs["positions"] * 1e-3, positions, rtol=1e-15, atol=1e-18)


def _trc_text(rows, names=("M1", "M2"), units="mm", frames=None):
    n = len(rows)
    head = [
        "PathFileType\t4\t(X/Y/Z)\tx.trc",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
        f"100\t100\t{n if frames is None else frames}\t{len(names)}\t{units}",
        "Frame#\tTime\t" + "\t\t\t".join(names),
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2",
        "",
    ]
    return "\n".join(head + rows) + "\n"


@pytest.mark.parametrize(
    ("rows", "kwargs", "match", "line"),
    [
        (["1\t0\t1\t2\t3\t4\t5\t6", "2\t0\t1\t2\t3\t4\t5\t6"], {}, "increase strictly", 8),
        (["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.01\t1\tq\t3\t4\t5\t6"], {}, "'q' is not a number", 8),
        (["1\t0\t1\t2\t3\t4\t5\t6\t7"], {}, "fields, expected at most", 7),
        (["1\t0\t1\t2\t3\t4\t5\t6"], {"units": "inch"}, "unknown Units", 3),
        (["1\t0\t1\t2\t3\t4\t5\t6"], {"frames": 5}, "truncated", None),
        (["1\t\t1\t2\t3\t4\t5\t6"], {}, "empty frame number or time", 7),
    ],
)
def test_bad_trc_raise_input_error_with_line(tmp_path, rows, kwargs, match, line):
    path = tmp_path / "bad.trc"
    path.write_text(_trc_text(rows, **kwargs))
    with pytest.raises(InputError, match=match) as err:
        read_trc(path)
    assert err.value.path == path and err.value.line == line


def test_metres_file_is_not_rescaled(tmp_path):
    path = tmp_path / "m.trc"
    path.write_text(_trc_text(["1\t0\t1\t2\t3\t\t\t"], units="m"))
    table = read_trc(path)
    np.testing.assert_array_equal(table.positions[0, 0], [1.0, 2.0, 3.0])
    assert np.isnan(table.positions[0, 1]).all()


# ---------------------------------------------------------------- fuzzing
names = st.text(alphabet=string.ascii_letters + string.digits + "._-", min_size=1, max_size=10)
coord = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.just(np.nan))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    marker_names=st.lists(names, min_size=1, max_size=4, unique=True),
    n=st.integers(1, 8),
    data=st.data(),
    units=st.sampled_from(["mm", "m"]),
)
def test_random_marker_sets_read_back_equal(tmp_path, marker_names, n, data, units):
    m = len(marker_names)
    values = np.array(data.draw(st.lists(coord, min_size=n * m * 3, max_size=n * m * 3))).reshape(n, m, 3)
    time = np.cumsum(data.draw(st.lists(st.floats(1e-4, 1.0), min_size=n, max_size=n)))
    assume((np.diff(time) > 0).all())
    path = write_trc(tmp_path / "f.trc", time, marker_names, values, units=units)
    back = read_trc(path)
    assert back.names == tuple(marker_names)
    np.testing.assert_array_equal(back.time, time)
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(values))
    np.testing.assert_allclose(back.positions, values, rtol=1e-15, atol=1e-300)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    text=st.one_of(
        st.text(max_size=300),
        st.lists(
            st.sampled_from(["PathFileType\t4", "DataRate\tUnits\tNumFrames", "100\tmm\t2", "120\tm\tx",
                             "Frame#\tTime\tA\t\t", "\t\tX1\tY1\tZ1", "1\t0\t1\t2\t3", "2\t0.1\t\t\t",
                             "2\t0.1\tnan\t1\t1", "3\tinf\t1\t2\t3", "", "x\ty"]),
            max_size=10,
        ).map("\n".join),
    )
)
def test_garbage_trc_reads_or_raises_input_error(tmp_path, text):
    path = tmp_path / "g.trc"
    path.write_text(text)
    try:
        table = read_trc(path)
    except InputError as err:
        assert err.path == path
    else:
        assert table.positions.shape == (table.n_frames, table.n_markers, 3)
        assert (np.diff(table.time) > 0).all()
