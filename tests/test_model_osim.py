"""OpenSim models imported into Pinocchio agree with OpenSim itself.

Body origins and orientations, and marker positions, at 50 random poses within the coordinate
ranges, for every model the toolkit must import: 1e-9 m and 1e-9 rad.
"""

import numpy as np
import pinocchio as pin
import pytest

from knee_ocp.model import load_osim
from knee_ocp.model.kinematics import marker_positions
from tests import osim_reference as ref
from tests.models import MODELS, random_poses

N_POSES = 50


@pytest.fixture(scope="module", params=sorted(MODELS))
def imported(request, shared_data):
    path = shared_data / MODELS[request.param]
    return path, load_osim(path)


def test_coordinates_match_opensim(imported, osim):
    path, model = imported
    info = osim.run(ref.model_info, path)
    assert list(model.coordinate_names) == [c[0] for c in info["coordinates"]]
    for spec, (name, motion, default, lo, hi, locked, clamped) in zip(model.coordinates, info["coordinates"]):
        assert spec.motion_type == motion, name
        assert spec.default_value == pytest.approx(default, abs=1e-12), name
        assert spec.range == pytest.approx((lo, hi), abs=1e-12), name
        assert spec.locked == locked, name
        assert spec.clamped == clamped, name
    assert sorted(model.body_names) == sorted(b for b in info["bodies"])
    masses = dict(zip(info["bodies"], info["masses"]))
    inertias = model.pinocchio.inertias
    assert sum(i.mass for i in inertias) == pytest.approx(sum(masses.values()), rel=1e-12)
    assert list(model.marker_names) == info["markers"]


def test_body_poses_match_opensim(imported, osim):
    path, model = imported
    poses = random_poses(model, N_POSES, seed=1)
    rot_ref, pos_ref, markers_ref, qerr = osim.run(ref.body_poses, path, list(model.coordinate_names), poses)
    # the couplers' dependent coordinates, set by knee_ocp, satisfy OpenSim's constraints
    assert np.max(qerr) < 1e-9
    data = model.create_data()
    names = [n for n in osim.run(ref.model_info, path)["bodies"]]
    pm, pd = model.pinocchio, data.pinocchio
    err_p = err_r = err_m = 0.0
    for k, qc in enumerate(poses):
        pin.framesForwardKinematics(pm, pd, model.configuration(qc))
        for b, name in enumerate(names):
            x = pd.oMf[model.body_frame[name]]
            err_p = max(err_p, np.abs(x.translation - pos_ref[k, b]).max())
            err_r = max(err_r, np.linalg.norm(pin.log3(x.rotation.T @ rot_ref[k, b])))
        if model.markers:
            markers = marker_positions(model, data, qc)
            err_m = max(err_m, np.abs(markers - markers_ref[k]).max())
    assert err_p < 1e-9, f"body origins differ from OpenSim's by {err_p:.3g} m"
    assert err_r < 1e-9, f"body orientations differ from OpenSim's by {err_r:.3g} rad"
    assert err_m < 1e-9, f"marker positions differ from OpenSim's by {err_m:.3g} m"
