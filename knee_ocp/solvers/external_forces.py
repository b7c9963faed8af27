"""ExternalLoads (ground reaction forces) as forces on the model's bodies over time."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from knee_ocp.errors import InputError
from knee_ocp.solvers.inverse_dynamics import BodyForce

__all__ = ["body_forces_at"]


def _frame_placement(model, data, name, loads):
    if name == "ground":
        return None
    if name not in model.body_frame:
        raise InputError(f"ExternalForce frame {name!r} is not a body of model {model.name!r}",
                         path=loads.path, fix="use ground or one of the model's bodies")
    return data.pinocchio.oMf[model.body_frame[name]]


def body_forces_at(model, data, loads, values, k) -> list[BodyForce]:
    """Forces of frame ``k`` of ``values = loads.evaluate(times)``, in ground.

    Forces or points expressed in a body frame are carried to ground with the kinematics already in
    ``data.pinocchio`` (frames placed by ``pin.framesForwardKinematics``). A force with no point
    acts at the body's origin.
    """
    out = []
    for name, val in values.items():
        spec = val.spec
        body = spec.applied_to_body
        f, t, p = val.force[k], val.torque[k], val.point[k]
        xf = _frame_placement(model, data, spec.force_expressed_in_body, loads)
        if xf is not None:
            f, t = xf.rotation @ f, xf.rotation @ t
        if spec.specifies_point:
            xp = _frame_placement(model, data, spec.point_expressed_in_body, loads)
            if xp is not None:
                p = xp.act(p)
        else:
            p = _frame_placement(model, data, body, loads)
            p = np.zeros(3) if p is None else p.translation
        out.append(BodyForce(body, f, p, t))
    return out


def frames_ready(model, data, q) -> None:
    """Place the frames for :func:`body_forces_at` at Pinocchio configuration ``q``."""
    pin.framesForwardKinematics(model.pinocchio, data.pinocchio, q)
