"""Kinematics in OpenSim coordinates: body placements and marker positions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["forward_kinematics", "body_placement", "marker_positions"]


def forward_kinematics(model, data, qc) -> None:
    """Place every joint and frame of ``data.pinocchio`` at coordinates ``qc`` (n_coordinates,)."""
    data.q[:] = model.configuration(qc)
    pin.framesForwardKinematics(model.pinocchio, data.pinocchio, data.q)


def body_placement(model, data, body: str) -> pin.SE3:
    """``oMb``: placement of ``body`` in ground after :func:`forward_kinematics`."""
    return data.pinocchio.oMf[model.body_frame[body]]


def marker_positions(model, data, qc) -> np.ndarray:
    """Marker positions (n_markers, 3) m in ground, in ``model.marker_names`` order."""
    forward_kinematics(model, data, qc)
    out = np.empty((len(model.markers), 3))
    for i, m in enumerate(model.markers):
        out[i] = body_placement(model, data, m.body).act(np.asarray(m.location, float))
    return out
