"""Adaptive mode: the Kriging surrogate where it is sure, the elastic foundation where it is not.

:class:`AdaptiveSurrogate` evaluates a batch with the Kriging mean and predictive standard deviation;
rows whose largest force/moment standard deviation exceeds ``threshold`` (in N for the forces; the
moments' are compared against ``threshold`` times ``moment_arm`` m) or that lie outside the fitted
ranges are evaluated by the elastic-foundation model instead and queued as new training samples.
:meth:`refit` conditions the Kriging model on the queued samples (same hyperparameters), so the next
evaluation near them is sure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from knee_ocp.contact.surrogate.kriging import KrigingSurrogate
from knee_ocp.contact.surrogate.local_kriging import LocalKrigingSurrogate
from knee_ocp.contact.surrogate.problem import N_LOADS, evaluate_poses
from knee_ocp.errors import InputError

__all__ = ["AdaptiveSurrogate", "AdaptiveResult"]


@dataclass
class AdaptiveResult:
    """``outputs`` (n, n_outputs); ``used_ef`` (n,) bool rows the elastic foundation answered;
    ``std`` (n, n_outputs) the Kriging standard deviation seen for each row."""

    outputs: np.ndarray
    used_ef: np.ndarray
    std: np.ndarray


class AdaptiveSurrogate:
    """Kriging with an elastic-foundation fallback (see the module docstring).

    Parameters
    ----------
    kriging : KrigingSurrogate or LocalKrigingSurrogate; problem : its ContactProblem (checked against the fingerprint)
    threshold : N, largest force standard deviation accepted; moment_arm : m, moments' threshold is
        threshold * moment_arm N m
    """

    def __init__(self, kriging: KrigingSurrogate | LocalKrigingSurrogate, problem, threshold: float = 10.0, moment_arm: float = 0.03):
        kriging.check_problem(problem)
        if not isinstance(kriging, (KrigingSurrogate, LocalKrigingSurrogate)):
            raise InputError(f"adaptive mode needs a Kriging surrogate (its variance), got a {kriging.kind} one",
                             fix="fit one with knee-ocp surrogate fit SAMPLES --kind kriging")
        if kriging.info.get("uninformative"):
            from knee_ocp.contact.surrogate.kriging import uninformative_message

            why = (uninformative_message(kriging) if isinstance(kriging, KrigingSurrogate) else
                   f"its cells correlate no sample with its neighbours (median correlation "
                   f"{kriging.info['sample_correlation']:.3g})")
            raise InputError(f"adaptive mode needs an informative variance: {why}",
                             fix="fit the Kriging model on more samples, or on the loads rather than an MLP's residual")
        self.kriging, self.problem = kriging, problem
        self.threshold, self.moment_arm = float(threshold), float(moment_arm)
        self.pending_x = np.zeros((0, 6))
        self.pending_y = np.zeros((0, kriging.alpha.shape[1]))
        self.n_ef = 0

    def evaluate(self, x) -> AdaptiveResult:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        mean, std = self.kriging.predict_std(x, check_range=False)
        limit = np.r_[np.full(3, self.threshold), np.full(3, self.threshold * self.moment_arm),
                      np.full(N_LOADS - 6, self.threshold)]
        unsure = np.any(std[:, :N_LOADS] > limit, axis=1) | ~self.kriging.in_range(x)
        if unsure.any():
            result = evaluate_poses(self.problem, self.problem.poses(x[unsure]))
            keep = ~result["too_deep"]
            mean[unsure] = result["outputs"]
            self.pending_x = np.vstack([self.pending_x, x[unsure][keep]])
            self.pending_y = np.vstack([self.pending_y, result["outputs"][keep]])
            self.n_ef += int(unsure.sum())
        return AdaptiveResult(mean, unsure, std)

    def refit(self) -> int:
        """Add the queued elastic-foundation samples to the Kriging model; returns how many."""
        n = len(self.pending_x)
        if n:
            self.kriging = self.kriging.condition(self.pending_x, self.pending_y)
            self.pending_x = np.zeros((0, 6))
            self.pending_y = np.zeros((0, self.pending_y.shape[1]))
        return n
