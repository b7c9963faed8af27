"""Kriging (Gaussian-process) contact surrogate with per-dimension length scales.

One stationary kernel on the scaled model inputs u in [-1, 1]^k (the input features, see
:mod:`~knee_ocp.contact.surrogate.features`), shared by all standardised outputs:
Matern 5/2, ``k(r) = s2 (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)`` with
``r^2 = sum_i ((u_i - u'_i) / l_i)^2`` (or the squared exponential ``s2 exp(-r^2 / 2)``), plus a
white-noise nugget. The hyperparameters (s2, the six length scales l_i, the nugget) maximise the
marginal likelihood with scikit-learn's ``GaussianProcessRegressor`` (a well-kept, exact GP with
analytic likelihood gradients and L-BFGS restarts) on a subset of at most ``n_hyper`` samples; the
model is then conditioned on every training sample with those hyperparameters (one Cholesky
factorisation here), which keeps the fit at O(n^3) once instead of once per optimiser step.

With a ``trend`` (a fitted MLP), the Gaussian process models the trend's residual (universal Kriging
with a learned trend): prediction = trend + ``k(u, U) alpha``, variance the residual's. A Kriging of
the loads themselves needs thousands of samples for 10 N and costs O(n) per pose (1500 samples: 55 N
compression RMSE on the default implant, 170 N on DM, about 190x the elastic foundation's speed;
the error falls as about n^-0.43). The residual of an MLP that meets the goals looks like noise to the
likelihood (DM, 128x128 MLP on 10^4 samples, training / test compression RMSE 8.6 / 9.1 N: the shared
kernel on 64 to 10^4 points, hyperparameters on 400 to 3000, takes length scales at their 1e-3 bound;
a kernel of the medial compression alone on 2000 points puts 87 % of the variance in the noise and
moves its test RMSE from 5.37 to 5.36 N): the mean is then the MLP's and the variance one constant. ``fit_kriging`` measures this
(:func:`sample_correlation`, ``info["uninformative"]``), warns (:class:`UninformativeKrigingWarning`)
and the adaptive mode refuses such a model. ``n_points`` conditions on a random subset of the samples.
For thousands of samples, :mod:`~knee_ocp.contact.surrogate.local_kriging` fits a Gaussian process per
k-means cell of the inputs and blends them (the accuracy of all the samples at the cost of a few hundred
per pose).

Prediction: mean ``k(u, U) alpha`` with ``alpha = (K + nugget I)^-1 Y``; variance
``s2 - k(u, U) (K + nugget I)^-1 k(U, u)`` in standardised units, times each output's scale^2
(the Cholesky factor is rebuilt on first use after loading, not stored).
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from knee_ocp.contact.surrogate.base import Surrogate, check_training_set, common, prepare
from knee_ocp.contact.surrogate.features import InputFeatures
from knee_ocp.contact.surrogate.problem import OUTPUT_NAMES
from knee_ocp.errors import InputError

__all__ = ["KrigingSurrogate", "UninformativeKrigingWarning", "fit_kriging", "sample_correlation"]

_EPS = 1e-30   # keeps sqrt differentiable at r = 0 in CasADi


class KrigingSurrogate(Surrogate):
    """A fitted Gaussian process (see the module docstring). ``train_u`` (n, 6) scaled training inputs,
    ``alpha`` (n, n_outputs), ``length_scales`` (6,), ``signal`` s2, ``nugget``, ``kernel`` name."""

    kind = "kriging"

    def __init__(self, train_u, alpha, length_scales, signal, nugget, kernel, *args, trend=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.trend = trend
        self.train_u = np.ascontiguousarray(train_u, dtype=float)
        self.alpha = np.ascontiguousarray(alpha, dtype=float)
        self.length_scales = np.asarray(length_scales, dtype=float)
        self.signal, self.nugget, self.kernel = float(signal), float(nugget), str(kernel)
        if self.kernel not in ("matern52", "rbf"):
            raise ValueError(f"unknown kernel {self.kernel!r}")
        self._b = self.train_u / self.length_scales
        self._b2 = np.einsum("ij,ij->i", self._b, self._b)
        self._signal_alpha = self.signal * self.alpha   # the prediction's weights, folded once
        self._chol = None

    @property
    def n_train(self) -> int:
        return len(self.train_u)

    def _predict_unit(self, u, single=False):
        # always float64: alpha = (K + nugget I)^-1 Y of a nearly singular K has large terms that cancel
        # (in float32 the DM test fit's compression is off by 200 N); ``single`` reaches the trend only
        return kernel_times(u / self.length_scales, self._b, self._b2, self._signal_alpha, self.kernel)

    def predict_std(self, x, check_range: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Mean and predictive standard deviation, both (n, n_outputs), in output units."""
        x, z, u = self.model_inputs(x, check_range)
        mean = self._finish(self._predict_unit(u), x, z)
        ks = kernel_matrix(u / self.length_scales, self._b, self.signal, self.kernel)
        v = solve_triangular(self.cholesky(), ks.T, lower=True, check_finite=False)
        var = np.maximum(self.signal - np.einsum("ij,ij->j", v, v), 0.0)
        std = np.sqrt(var)[:, None] * self.y_scale
        if self.split:   # total = medial + lateral: at most the sum of their deviations
            std[:, 0:3] = std[:, 6:9] + std[:, 9:12]
        return mean, std

    def cholesky(self) -> np.ndarray:
        """Lower Cholesky factor of K + nugget I (n, n), built on first use."""
        if self._chol is None:
            kmat = kernel_matrix(self._b, None, self.signal, self.kernel)
            kmat[np.diag_indices_from(kmat)] += self.nugget
            self._chol = np.linalg.cholesky(kmat)
        return self._chol

    def _casadi_unit(self, u):
        import casadi as ca

        a = u / ca.DM(self.length_scales)
        d = ca.DM(self._b) - ca.repmat(a.T, self.n_train, 1)
        r2 = ca.sum2(d * d)
        if self.kernel == "rbf":
            k = self.signal * ca.exp(-0.5 * r2)
        else:
            r = ca.sqrt(5.0 * r2 + _EPS)
            k = self.signal * (1.0 + r + r * r / 3.0) * ca.exp(-r)
        return ca.mtimes(ca.DM(self.alpha).T, k)

    def condition(self, x, y) -> KrigingSurrogate:
        """A new surrogate with the samples (x (m, 6), y (m, n_outputs)) added, same hyperparameters and
        scaling (the refit of the adaptive mode: one Cholesky, no likelihood optimisation)."""
        u = np.vstack([self.train_u, self.to_model(np.atleast_2d(x))])
        x = np.atleast_2d(x)
        y = np.atleast_2d(y) if self.trend is None else np.atleast_2d(y) - self.trend.predict(x, check_range=False)
        new_ys = (y - self.y_mean) / self.y_scale
        if self.split:
            new_ys[:, 0:3] = 0.0
        ys = np.vstack([self.alpha_targets(), new_ys])
        alpha, chol = solve_kernel(u, ys, self.length_scales, self.signal, self.nugget, self.kernel)
        info = dict(self.info, n_train=len(u), n_added=self.info.get("n_added", 0) + len(np.atleast_2d(x)))
        new = KrigingSurrogate(u, alpha, self.length_scales, self.signal, self.nugget, self.kernel,
                               self.lower, self.upper, self.y_mean, self.y_scale, self.problem,
                               self.input_names, info, features=self.features, z_lower=self.z_lower,
                               z_upper=self.z_upper, split=self.split, trend=self.trend)
        new._chol = chol
        return new

    def alpha_targets(self) -> np.ndarray:
        """The standardised training targets (n, n_outputs), recovered as (K + nugget I) alpha."""
        chol = self.cholesky()
        return chol @ (chol.T @ self.alpha)

    def _arrays(self) -> dict:
        return {"train_u": self.train_u, "alpha": self.alpha, "length_scales": self.length_scales,
                "hyper": np.array([self.signal, self.nugget])}

    @classmethod
    def from_file(cls, header, arrays) -> KrigingSurrogate:
        kernel = header["info"]["kernel"]
        signal, nugget = arrays["hyper"]
        n_out = len(OUTPUT_NAMES)
        kwargs = common(header, arrays)
        size = kwargs["features"].size
        if (arrays["alpha"].shape != (len(arrays["train_u"]), n_out) or arrays["train_u"].shape[1:] != (size,)
                or arrays["length_scales"].shape != (size,)):
            raise ValueError("array shapes do not match")
        return cls(arrays["train_u"], arrays["alpha"], arrays["length_scales"], signal, nugget, kernel,
                   header["lower"], header["upper"], arrays["y_mean"], arrays["y_scale"], header["problem"],
                   header["input_names"], header["info"], **kwargs)


def _kernel(r2, kernel, out=None):
    """Kernel values of squared scaled distances r2 (modified in place when ``out`` is r2)."""
    if kernel == "rbf":
        return np.exp(-0.5 * r2, out=out)
    r = np.sqrt(5.0 * r2 + _EPS)   # (1 + r + r^2 / 3) exp(-r), r = sqrt(5 r2)
    out = np.multiply(r2, 5.0 / 3.0, out=out)
    out += r
    out += 1.0
    np.negative(r, out=r)
    np.exp(r, out=r)
    out *= r
    return out


def kernel_matrix(a, b=None, signal=1.0, kernel="matern52") -> np.ndarray:
    """Kernel matrix s2 k(a_i, b_j) (n, m) of inputs already divided by the length scales (b = a if None)."""
    b = a if b is None else b
    r2 = np.einsum("ij,ij->i", a, a)[:, None] + np.einsum("ij,ij->i", b, b)[None, :] - 2.0 * (a @ b.T)
    np.maximum(r2, 0.0, out=r2)
    return signal * _kernel(r2, kernel, out=r2)


def kernel_times(a, b, b2, alpha, kernel) -> np.ndarray:
    """k(a, b) @ alpha (n, outputs) for inputs divided by the length scales, ``b2`` = |b_j|^2, in
    cross-kernel blocks of rows that stay in cache (the signal variance folded into alpha)."""
    out = np.empty((len(a), alpha.shape[1]))
    block = max(16, min(2048, 2 ** 17 // max(len(b), 1)))
    bt = -2.0 * b.T
    for s in range(0, len(a), block):
        rows = a[s:s + block]
        r2 = rows @ bt
        r2 += b2
        r2 += np.einsum("ij,ij->i", rows, rows)[:, None]
        np.maximum(r2, 0.0, out=r2)
        np.matmul(_kernel(r2, kernel, out=r2), alpha, out=out[s:s + block])
    return out


def solve_kernel(u, ys, length_scales, signal, nugget, kernel):
    """alpha = (K + nugget I)^-1 ys and the lower Cholesky factor of K + nugget I, at scaled inputs u."""
    kmat = kernel_matrix(u / length_scales, None, signal, kernel)
    kmat[np.diag_indices_from(kmat)] += nugget
    try:
        c, low = cho_factor(kmat, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise InputError("the Kriging covariance matrix is singular (duplicate samples?)",
                         fix="remove duplicate samples or raise the nugget") from None
    chol = np.tril(c)
    return cho_solve((c, low), ys, check_finite=False), chol


def fit_kriging(samples, problem: dict, input_names, kernel: str = "matern52", n_hyper: int = 600,
                restarts: int = 2, seed: int = 0, min_nugget: float = 1e-10,
                features: InputFeatures | None = None, split: bool = False, trend=None,
                n_points: int | None = None) -> KrigingSurrogate:
    """Fit a :class:`KrigingSurrogate` on ``samples`` (a store's :class:`Samples`, too-deep ones dropped).

    ``problem``: the problem description (``ContactProblem.describe()``) recorded with the fit;
    ``n_hyper``: samples (random subset) the hyperparameters are optimised on; ``restarts``: extra
    optimiser starts; ``seed``: the subsets and the starts; ``features``, ``split``: see :func:`fit_mlp`.
    ``trend``: a fitted surrogate (an MLP) whose residual the Kriging models (universal Kriging with a
    learned trend: prediction = trend + Gaussian process of the residual, variance the residual's);
    ``n_points``: condition on a random subset of this many samples (default all; the prediction
    costs O(n_points) per pose), while the ranges and output scales come from all samples.
    """
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

    if kernel not in ("matern52", "rbf"):
        raise InputError(f"unknown Kriging kernel {kernel!r}", fix="use 'matern52' or 'rbf'")
    samples = samples.usable()
    check_training_set(samples)
    t0 = time.perf_counter()
    if trend is not None:
        features = trend.features if features is None else features
        samples = dataclasses.replace(samples, outputs=samples.outputs - trend.predict(samples.inputs,
                                                                                     check_range=False))
    u, ys, (lower, upper, y_mean, y_scale), kwargs = prepare(samples, problem, input_names, features, split)
    dim = u.shape[1]
    rng = np.random.default_rng(seed)
    if n_points is not None and n_points < len(u):
        keep = np.sort(rng.choice(len(u), n_points, replace=False))
        u, ys = u[keep], ys[keep]
    sub = rng.choice(len(u), min(n_hyper, len(u)), replace=False)
    base = (RBF(np.full(dim, 0.5), (1e-3, 1e2)) if kernel == "rbf"
            else Matern(np.full(dim, 0.5), (1e-3, 1e2), nu=2.5))
    k = ConstantKernel(1.0, (1e-3, 1e3)) * base + WhiteKernel(1e-6, (min_nugget, 1e-1))
    gp = GaussianProcessRegressor(k, n_restarts_optimizer=restarts, random_state=seed, normalize_y=False)
    gp.fit(u[sub], ys[sub])
    signal = float(gp.kernel_.k1.k1.constant_value)
    length_scales = np.asarray(gp.kernel_.k1.k2.length_scale, dtype=float)
    nugget = max(float(gp.kernel_.k2.noise_level), min_nugget)
    t1 = time.perf_counter()
    alpha, chol = solve_kernel(u, ys, length_scales, signal, nugget, kernel)
    correlation = sample_correlation(u, length_scales, kernel, rng)
    info = {"kernel": kernel, "sample_correlation": correlation,
            "uninformative": bool(correlation < UNINFORMATIVE_CORRELATION), "n_train": int(len(u)), "n_hyper": int(len(sub)), "restarts": int(restarts),
            "seed": int(seed), "n_apart": int(samples.apart.sum()),
            "log_marginal_likelihood_subset": float(gp.log_marginal_likelihood_value_),
            "seconds_hyper": t1 - t0, "seconds_condition": time.perf_counter() - t1,
            "library": "scikit-learn GaussianProcessRegressor", "input_space": kwargs["features"].space,
            "split": bool(split), "trend": None if trend is None else trend.kind, "n_samples": int(samples.n)}
    s = KrigingSurrogate(u, alpha, length_scales, signal, nugget, kernel, lower, upper, y_mean, y_scale,
                         problem, input_names, info, trend=trend, **kwargs)
    s._chol = chol
    if info["uninformative"]:
        warnings.warn(uninformative_message(s), UninformativeKrigingWarning, stacklevel=2)
    return s


UNINFORMATIVE_CORRELATION = 0.05


class UninformativeKrigingWarning(UserWarning):
    """The fitted Gaussian process correlates no sample with any other (see :func:`sample_correlation`)."""


def sample_correlation(u, length_scales, kernel, rng=None, n: int = 2000) -> float:
    """Median over (at most ``n``) training samples of the kernel correlation with their nearest other
    sample, in [0, 1]. Near 0 the likelihood chose length scales shorter than the samples' spacing: the
    targets looked like noise, the mean away from the samples is the trend's (or 0) and the predictive
    variance is the same constant at every new pose."""
    rng = np.random.default_rng(0) if rng is None else rng
    if len(u) < 2:
        return 0.0
    sub = u if len(u) <= n else u[rng.choice(len(u), n, replace=False)]
    k = kernel_matrix(sub / length_scales, None, 1.0, kernel)
    np.fill_diagonal(k, 0.0)
    return float(np.median(k.max(axis=1)))


def uninformative_message(s: KrigingSurrogate) -> str:
    std = np.sqrt(s.signal) * s.y_scale   # predict_std away from every sample
    if s.split:   # as predict_std: total = medial + lateral
        std[1] = std[7] + std[10]
    base = "the trend's prediction" if s.trend is not None else "the outputs' mean"
    return (f"the Kriging fit correlates no sample with its neighbours (median correlation "
            f"{s.info['sample_correlation']:.3g}; length scales {np.array2string(s.length_scales, precision=3)}): "
            f"the {'residual of the trend' if s.trend is not None else 'loads'} looked like noise at this sample "
            f"density, so away from the samples it predicts {base} with the same standard deviation everywhere "
            f"(compression {std[1]:.3g} N); its variance cannot tell sure poses from unsure ones (more samples, "
            f"or a plain MLP)")
