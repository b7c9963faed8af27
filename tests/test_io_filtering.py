"""Coordinate filtering and splines, checked against OpenSim's Storage, Signal and GCVSplineSet.

Tolerances (relative to each column's peak magnitude): filtered samples and spline values 1e-12,
first derivatives 1e-10, second derivatives 1e-9. Measured on the files below: about 1e-14, 1e-12
and 1e-11.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter

from knee_ocp.errors import InputError
from knee_ocp.io import NaturalSpline, read_sto, smooth_coordinates, write_sto
from knee_ocp.io.filtering import butterworth3, lowpass_iir, pad
from tests import osim_reference_io as ref

IK_2392 = "opensim-models/Pipelines/Gait2392_Simbody/subject01_walk1_ik.mot"
IK_GC5 = "gc5-ps/4_run_simulations/Common_inputs/IK/PS_ngait_og_ss1_kinematics.mot"
COLUMNS = ["pelvis_tx", "pelvis_tilt", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
TOL = {0: 1e-12, 1: 1e-10, 2: 1e-9}


def assert_close_to_peak(ours, theirs, tol, what=""):
    peak = np.maximum(np.abs(theirs).max(axis=0), 1e-300)
    err = (np.abs(ours - theirs).max(axis=0) / peak).max()
    assert err < tol, f"{what}: max error {err:.2e} of peak (tolerance {tol:.0e})"


@pytest.fixture
def jittered(tmp_path):
    """A coordinates file with uneven time steps, so that OpenSim resamples before filtering."""
    rng = np.random.default_rng(11)
    time = np.cumsum(rng.uniform(0.008, 0.012, 120))
    data = np.column_stack([np.sin(2 * np.pi * 1.3 * time) * 40, np.cos(2 * np.pi * 0.7 * time),
                            rng.normal(size=time.size) * 0.01])
    path = write_sto(tmp_path / "jitter.mot", time=time, labels=["a", "b", "noise"], data=data,
                     in_degrees=False)
    return path


@pytest.mark.shared_data
@pytest.mark.opensim
@pytest.mark.parametrize("name", [IK_2392, IK_GC5])
def test_pad_and_lowpass_match_opensim_storage(shared_data, osim, name):
    path = shared_data / name
    table = read_sto(path)
    time, values = pad(table.time, table.data, table.n_rows // 2)
    theirs = osim.run(ref.storage_padded_filtered, str(path), None)
    np.testing.assert_array_equal(time, theirs["time"])
    np.testing.assert_array_equal(values, theirs["data"])
    time, values = lowpass_iir(time, values, 6.0)
    theirs = osim.run(ref.storage_padded_filtered, str(path), 6.0)
    np.testing.assert_allclose(time, theirs["time"], rtol=0, atol=1e-12)
    assert_close_to_peak(values, theirs["data"], TOL[0], "filtered samples")


@pytest.mark.opensim
def test_uneven_time_is_resampled_then_filtered_as_opensim_does(jittered, osim):
    table = read_sto(jittered)
    time, values = lowpass_iir(*pad(table.time, table.data, table.n_rows // 2), 6.0)
    theirs = osim.run(ref.storage_padded_filtered, str(jittered), 6.0)
    assert time.size != 2 * (table.n_rows // 2) + table.n_rows  # resampled on a new grid
    np.testing.assert_allclose(time, theirs["time"], rtol=0, atol=1e-12)
    assert_close_to_peak(values, theirs["data"], TOL[0], "resampled and filtered")


@pytest.mark.shared_data
@pytest.mark.opensim
@pytest.mark.parametrize(("name", "cutoff"), [(IK_2392, 6.0), (IK_2392, -1.0), (IK_GC5, 6.0), (IK_GC5, None)])
def test_coordinate_splines_and_derivatives_match_gcvsplineset(shared_data, osim, name, cutoff):
    path = shared_data / name
    table = read_sto(path)
    smooth = smooth_coordinates(table.time, table.columns(COLUMNS), cutoff)
    times = np.concatenate([table.time, np.random.default_rng(0).uniform(table.time[0], table.time[-1], 40)])
    theirs = osim.run(ref.gcvspline_evaluate, str(path), cutoff, times, COLUMNS, 2)
    np.testing.assert_allclose(smooth.time, theirs["grid"], rtol=0, atol=1e-12)
    for d, ours in enumerate([smooth.q(times), smooth.qdot(times), smooth.qddot(times)]):
        assert_close_to_peak(ours, theirs[d], TOL[d], f"derivative {d}")


@pytest.mark.opensim
def test_analyze_tool_accelerations_come_from_a_spline_of_the_speeds(jittered, osim):
    table = read_sto(jittered)
    smooth = smooth_coordinates(table.time, table.data, 6.0, tool="analyze")
    times = smooth.frame_times(table.time[5], table.time[-5])
    theirs = osim.run(ref.analyze_tool_speeds, str(jittered), 6.0, list(table.labels), times)
    assert_close_to_peak(smooth.qdot(times), theirs["u"], TOL[1], "speeds")
    assert_close_to_peak(smooth.qddot(times), theirs["udot"], TOL[2], "accelerations")
    # and it differs from the inverse-dynamics acceleration q'' (not just a relabelling)
    direct = smooth_coordinates(table.time, table.data, 6.0).qddot(times)
    assert not np.allclose(direct, theirs["udot"], rtol=1e-6, atol=0)


@pytest.mark.opensim
@pytest.mark.parametrize("degree", [3, 5])
def test_natural_spline_matches_a_single_gcvspline(osim, degree):
    rng = np.random.default_rng(degree)
    time = np.cumsum(rng.uniform(0.5, 1.5, 30))
    values = rng.normal(size=30)
    times = np.linspace(time[0], time[-1], 97)
    theirs = osim.run(ref.gcvspline_fit, time, values, degree, times, 2)
    spline = NaturalSpline(time, values, degree)
    for d in range(3):
        assert_close_to_peak(spline(times, d), theirs[d], TOL[d], f"degree {degree}, derivative {d}")


@pytest.mark.shared_data
@pytest.mark.opensim
@pytest.mark.parametrize("cutoff", [6.0, -1.0])
def test_frame_times_are_the_rows_inverse_dynamics_tool_reports(shared_data, osim, tmp_path, cutoff):
    gait = shared_data / "opensim-models/Pipelines/Gait2392_Simbody"
    table = read_sto(gait / IK_2392.split("/")[-1])
    smooth = smooth_coordinates(table.time, table.data, cutoff)
    theirs = osim.run(ref.inverse_dynamics_times, str(gait / "OutputReference/subject01_simbody.osim"),
                      str(gait / "subject01_walk1_ik.mot"), cutoff, 0.4, 1.6, str(tmp_path))
    np.testing.assert_allclose(smooth.frame_times(0.4, 1.6), theirs, rtol=0, atol=1e-12)


# ----------------------------------------------------------------- analytic cases
def test_filter_is_the_standard_digital_butterworth():
    dt, fc = 0.01, 6.0
    b, a = butterworth3(dt, fc)
    b_ref, a_ref = butter(3, fc / (0.5 / dt))
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-15)


def test_forward_backward_pass_halves_a_sine_at_the_cutoff():
    dt, fc = 0.002, 6.0
    time = np.arange(5000) * dt
    _, out = lowpass_iir(time, np.sin(2 * np.pi * fc * time), fc)
    middle = out[1000:-1000, 0]
    assert abs(np.abs(middle).max() - 0.5) < 5e-3  # |H|^2 = 1/2 at the cutoff, zero phase


def test_natural_quintic_reproduces_a_quadratic_and_its_derivatives():
    time = np.sort(np.random.default_rng(1).uniform(0, 2, 25))
    spline = NaturalSpline(time, 3 * time**2 - time + 0.5)
    t = np.linspace(time[0], time[-1], 50)
    np.testing.assert_allclose(spline(t), 3 * t**2 - t + 0.5, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(spline(t, 1), 6 * t - 1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(spline(t, 2), 6.0, rtol=1e-7)


def test_frame_times_follow_opensim_find_index():
    time = np.arange(11) * 0.1
    smooth = smooth_coordinates(time, np.sin(time))
    np.testing.assert_allclose(smooth.frame_times(0.25, 0.71), [0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    np.testing.assert_allclose(smooth.frame_times(-5.0, 0.1), [0.0, 0.1])
    assert smooth.frame_times(-np.inf, np.inf).size == 11


def test_padding_extends_the_rows_beyond_the_data():
    time = np.arange(40) * 0.01
    smooth = smooth_coordinates(time, np.cos(time), 6.0)
    assert smooth.time[0] < time[0] and smooth.time[-1] > time[-1]
    assert smooth.lowpass_hz == 6.0


# ----------------------------------------------------------------- errors
def test_bad_requests_raise_input_error():
    time = np.arange(20) * 0.01
    with pytest.raises(InputError, match="cutoff 0"):
        smooth_coordinates(time, time, 0.0)
    smooth = smooth_coordinates(time, time)
    with pytest.raises(InputError, match="outside the data"):
        smooth.q([0.5])
    with pytest.raises(InputError, match="NaN"):
        smooth_coordinates(time, np.where(time > 0.1, np.nan, time))
    with pytest.raises(InputError, match="increase strictly"):
        smooth_coordinates(time[::-1], time)
    with pytest.raises(InputError, match="too few"):
        lowpass_iir(time[:3], time[:3], 6.0)


def test_cutoff_above_nyquist_is_lowered_with_a_warning():
    time = np.arange(50) * 0.01
    with pytest.warns(UserWarning, match="using 49 Hz"):
        smooth = smooth_coordinates(time, np.sin(time), 80.0)
    assert smooth.lowpass_hz == pytest.approx(49.0)
