"""Inverse dynamics with external loads, in OpenSim coordinates or in independent coordinates.

Pinocchio's RNEA gives the joint torques ``tau`` (nq,) of its 1-DOF joints; the generalized forces of
OpenSim's coordinates are ``Jc^T tau`` (what OpenSim's InverseDynamicsTool reports: one value per
coordinate, coupler constraints ignored), and those of the independent coordinates
``K^T Jc^T tau = G^T tau`` (couplers respected: the dependent coordinate's load is carried by its
independent one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from knee_ocp.errors import InputError

__all__ = ["BodyForce", "joint_forces", "inverse_dynamics", "inverse_dynamics_independent"]


@dataclass(frozen=True)
class BodyForce:
    """A force on ``body``, in ground: ``force`` (3,) N through ``point`` (3,) m, plus ``torque`` (3,) N m."""

    body: str
    force: np.ndarray
    point: np.ndarray
    torque: np.ndarray


def joint_forces(model, data, body_forces) -> list:
    """Pinocchio's ``fext``: one spatial force per joint, in the joint's local frame.

    Call after the kinematics of ``data.pinocchio`` are computed for the current ``q``.
    """
    pm, pd = model.pinocchio, data.pinocchio
    fext = [pin.Force.Zero() for _ in range(pm.njoints)]
    for bf in body_forces:
        if bf.body not in model.body_placement:
            raise InputError(f"external force on body {bf.body!r}, which the model {model.name!r} lacks",
                             fix="check applied_to_body in the ExternalLoads file")
        jid, _ = model.body_placement[bf.body]
        f = np.asarray(bf.force, float)
        world = pin.Force(f, np.cross(np.asarray(bf.point, float), f) + np.asarray(bf.torque, float))
        fext[jid] += pd.oMi[jid].actInv(world)
    return fext


def inverse_dynamics(model, data, qc, vc, ac, body_forces=()) -> np.ndarray:
    """Generalized forces of every OpenSim coordinate (as OpenSim's InverseDynamicsTool reports them).

    Parameters
    ----------
    qc, vc, ac : (n_coordinates,) float
        Coordinates (rad or m), speeds and accelerations.
    body_forces : sequence of BodyForce
        External loads in ground.

    Returns
    -------
    (n_coordinates,) float, N m or N
    """
    q, v, a = model.state(qc, vc, ac)
    pm, pd = model.pinocchio, data.pinocchio
    pin.forwardKinematics(pm, pd, q)
    fext = joint_forces(model, data, body_forces)
    tau = pin.rnea(pm, pd, q, v, a, fext)
    data.q[:], data.v[:], data.a[:] = q, v, a
    return model.coordinate_jacobian(qc).T @ tau


def inverse_dynamics_independent(model, data, qi, vi, ai, body_forces=()) -> np.ndarray:
    """Generalized forces of the independent coordinates (couplers respected), (n_independent,)."""
    qc, vc, ac = model.couple(qi, vi, ai)
    tau_c = inverse_dynamics(model, data, qc, vc, ac, body_forces)
    return model.coupling_jacobian(qi).T @ tau_c
