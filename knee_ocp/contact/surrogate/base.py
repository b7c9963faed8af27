"""What the Kriging and MLP contact surrogates share: scaling, range checks, NumPy and CasADi
evaluation, and the versioned file.

A surrogate maps the six inputs of its :class:`ContactProblem` (joint coordinates, rad and m) to the
:data:`OUTPUT_NAMES` (N, N m, m^2, Pa, count). The model inside sees the inputs' ``features``
(:class:`InputFeatures`: the coordinates themselves, the mesh pose or three condyle points in the insert
frame), scaled to [-1, 1] over the box the training samples span there (``z_lower``, ``z_upper``);
``lower``, ``upper`` is the box of the inputs themselves, which the range checks use. Outputs are
standardised (mean, scale). With ``split``, the total force is not fitted but returned as the sum of the
medial and lateral compartment forces (each a smoother function of the pose than their sum). ``predict`` works on
batches (n, 6) in NumPy; ``casadi_function`` returns the same map as a ``ca.Function`` whose
derivatives CasADi takes exactly (casadi is imported only there). A pose outside the box triggers a
:class:`SurrogateRangeWarning` (never silent extrapolation).

The file (``save``/:func:`load_surrogate`) is an ``.npz`` without pickles: a JSON header (format,
version, kind, the problem's fingerprint, ranges, names, input space, fit settings and sample counts)
and the arrays of the fitted model and of its input features. Version 2 added the input spaces and the
compartment split, version 3 the trend (a Kriging of an MLP's residual: the trend's header and its arrays
prefixed ``trend_``), version 4 the local Kriging (kind ``local-kriging``); older files still load. Loading it against a problem with another fingerprint is an error.
"""

from __future__ import annotations

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from knee_ocp.contact.surrogate.features import InputFeatures
from knee_ocp.contact.surrogate.problem import OUTPUT_NAMES
from knee_ocp.contact.surrogate.store import _check_fingerprint, atomic_write
from knee_ocp.errors import InputError

__all__ = ["Surrogate", "SurrogateRangeWarning", "load_surrogate", "SURROGATE_FORMAT", "SURROGATE_VERSION"]

SURROGATE_FORMAT = "knee_ocp.contact.surrogate"
SURROGATE_VERSION = 4
_READABLE_VERSIONS = (1, 2, 3, 4)


class SurrogateRangeWarning(UserWarning):
    """Inputs outside the ranges a surrogate was fitted on: its answer there is an extrapolation."""


class Surrogate:
    """Base class; see :class:`KrigingSurrogate` and :class:`MLPSurrogate`.

    Attributes: ``kind``; ``lower``, ``upper`` (6,) the fitted ranges; ``input_names``,
    ``output_names``; ``problem`` (the JSON description with its ``fingerprint``); ``info`` (fit
    settings, sample counts, timings).
    """

    kind = "base"

    def __init__(self, lower, upper, y_mean, y_scale, problem: dict, input_names, info: dict | None = None,
                 features: InputFeatures | None = None, z_lower=None, z_upper=None, split: bool = False):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.features = features or InputFeatures("joint")
        self.z_lower = self.lower if z_lower is None else np.asarray(z_lower, dtype=float)
        self.z_upper = self.upper if z_upper is None else np.asarray(z_upper, dtype=float)
        self.split = bool(split)
        self.y_mean = np.asarray(y_mean, dtype=float)
        self.y_scale = np.asarray(y_scale, dtype=float)
        self.problem = problem
        self.input_names = tuple(input_names)
        self.output_names = OUTPUT_NAMES
        self.info = dict(info or {})

    # -- scaling ---------------------------------------------------------------------------------
    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.lower + self.upper)

    @property
    def half_width(self) -> np.ndarray:
        return 0.5 * (self.upper - self.lower)

    def to_unit(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.centre) / self.half_width

    def to_model(self, x, z=None) -> np.ndarray:
        """The inputs x (n, 6) as the fitted model sees them: features (``z``, computed when not given)
        scaled to [-1, 1]."""
        z = self.features(x) if z is None else z
        return (z - 0.5 * (self.z_lower + self.z_upper)) / (0.5 * (self.z_upper - self.z_lower))

    trend = None   # a surrogate whose outputs this one's model corrects (see KrigingSurrogate)

    def _finish(self, y, x=None, z=None, single=False):
        """Standardised model outputs at inputs x (features z) -> output units (plus the trend's, if
        any); with ``split``, total force = medial + lateral."""
        y = y * self.y_scale + self.y_mean
        if self.trend is not None:
            if z is not None and self.trend.features is self.features:
                y += self.trend._finish(self.trend._predict_unit(self.trend.to_model(x, z), single), x, z)
            else:
                y += self.trend.predict(x, check_range=False, precision="single" if single else "double")
        if self.split:
            y[:, 0:3] = y[:, 6:9] + y[:, 9:12]
        return y

    def in_range(self, x, margin: float = 0.0) -> np.ndarray:
        """(n,) bool: each input row inside the fitted box (widened by ``margin`` of its half-width)."""
        u = self.to_unit(np.atleast_2d(x))
        return np.all(np.abs(u) <= 1.0 + margin, axis=1)

    def _check(self, x) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.ndim != 2 or x.shape[1] != 6:
            raise InputError(f"surrogate inputs must have shape (n, 6), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise InputError("surrogate inputs hold NaN or infinite values")
        return x

    def warn_range(self, x) -> np.ndarray:
        inside = self.in_range(x)
        if not inside.all():
            u = self.to_unit(np.atleast_2d(x))
            worst = np.unravel_index(np.argmax(np.abs(u)), u.shape)
            warnings.warn(f"{int((~inside).sum())} of {len(inside)} inputs lie outside the ranges the "
                          f"{self.kind} surrogate was fitted on (worst: row {worst[0] + 1}, "
                          f"{self.input_names[worst[1]]} = {np.atleast_2d(x)[worst]:.6g}, range "
                          f"{self.lower[worst[1]]:.6g} to {self.upper[worst[1]]:.6g}): extrapolated",
                          SurrogateRangeWarning, stacklevel=3)
        return inside

    # -- evaluation ------------------------------------------------------------------------------
    def predict(self, x, check_range: bool = True, precision: str = "double") -> np.ndarray:
        """Outputs (n, len(OUTPUT_NAMES)) for inputs x (n, 6), batched NumPy.

        ``precision="single"`` runs an MLP's hidden layers in float32 (input features, the output
        layer, scaling and outputs stay float64; a Kriging model stays float64, its trend MLP follows):
        the MLP part about 2.5x faster on large batches, within 0.02 N of ``"double"`` on the fitted
        DM model (``tests/test_surrogate.py`` holds it to 0.1 N and 0.003 N m against the CasADi
        function), against accuracy goals of 10 N and 0.3 N m."""
        if precision not in ("double", "single"):
            raise InputError(f"unknown precision {precision!r}", fix="use 'double' or 'single'")
        x, z, u = self.model_inputs(x, check_range)
        single = precision == "single"
        return self._finish(self._predict_unit(u, single), x, z, single)

    def model_inputs(self, x, check_range: bool = True):
        """Checked inputs x (n, 6) (range warning with ``check_range``), their features z and the scaled
        model inputs u."""
        x = self._check(x)
        if check_range:
            self.warn_range(x)
        z = self.features(x)
        return x, z, self.to_model(x, z)

    def casadi_function(self, name: str | None = None, jacobian: bool = False):
        """``ca.Function(name, [x (6,)], [y (n_outputs,)])``, or ``[y, dy/dx (n_outputs, 6)]`` with
        ``jacobian``; exact derivatives by CasADi's algorithmic differentiation. No range check."""
        import casadi as ca

        x = ca.MX.sym("x", 6)
        zc, zh = 0.5 * (self.z_lower + self.z_upper), 0.5 * (self.z_upper - self.z_lower)
        u = (self.features.casadi(x) - ca.DM(zc)) / ca.DM(zh)
        y = self._casadi_unit(u) * ca.DM(self.y_scale) + ca.DM(self.y_mean)
        if self.trend is not None:
            y = y + self.trend.casadi_function()(x)
        if self.split:
            y = ca.vertcat(y[6:9] + y[9:12], y[3:])
        name = name or f"{self.kind.replace('-', '_')}_contact"
        outs = [y, ca.jacobian(y, x)] if jacobian else [y]
        names = ["loads", "dloads_dx"] if jacobian else ["loads"]
        return ca.Function(name, [x], outs, ["x"], names)

    def _predict_unit(self, u, single=False):
        raise NotImplementedError

    def _casadi_unit(self, u):
        raise NotImplementedError

    # -- file ------------------------------------------------------------------------------------
    def _arrays(self) -> dict:
        raise NotImplementedError

    def save(self, path) -> Path:
        """Write the versioned ``.npz`` file atomically."""
        path = Path(path)
        if not path.parent.is_dir():
            raise InputError("output folder does not exist", path=path.parent, fix="create it first")
        header, arrays = self._header_arrays()
        if self.trend is not None:
            trend_header, trend_arrays = self.trend._header_arrays()
            header["trend"] = {k: v for k, v in trend_header.items() if k not in ("format", "version", "problem")}
            arrays.update({f"trend_{k}": v for k, v in trend_arrays.items()})
        atomic_write(path, lambda fh: np.savez(fh, header=json.dumps(header), **arrays))
        return path

    def _header_arrays(self) -> tuple[dict, dict]:
        header = {"format": SURROGATE_FORMAT, "version": SURROGATE_VERSION, "kind": self.kind,
                  "problem": self.problem, "input_names": list(self.input_names),
                  "output_names": list(self.output_names), "lower": self.lower.tolist(),
                  "upper": self.upper.tolist(), "info": self.info, "features": self.features.header(),
                  "z_lower": self.z_lower.tolist(), "z_upper": self.z_upper.tolist(), "split": self.split}
        return header, {"y_mean": self.y_mean, "y_scale": self.y_scale, **self._arrays(), **self.features.arrays()}

    def check_problem(self, problem, path=None) -> None:
        """Raise InputError unless ``problem`` has the fingerprint this surrogate was fitted on."""
        _check_fingerprint(self.problem["fingerprint"], problem.fingerprint(), path or "surrogate")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.info.get('n_train', '?')} samples, {self.problem.get('name')})"


def load_surrogate(path, problem=None) -> Surrogate:
    """Read a surrogate file; with ``problem``, check that it was fitted on that problem.

    Raises InputError for a missing, corrupted, foreign or newer file and for a problem mismatch.
    """
    from knee_ocp.contact.surrogate.kriging import KrigingSurrogate
    from knee_ocp.contact.surrogate.local_kriging import LocalKrigingSurrogate
    from knee_ocp.contact.surrogate.mlp import MLPSurrogate

    path = Path(path)
    if not path.is_file():
        raise InputError("surrogate file not found", path=path, fix="check the path")
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["header"]))
            arrays = {k: z[k] for k in z.files if k != "header"}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"corrupted or not a surrogate file ({type(exc).__name__}: {exc})", path=path,
                         fix="fit it again with knee-ocp surrogate fit") from None
    if not isinstance(header, dict) or header.get("format") != SURROGATE_FORMAT:
        raise InputError("not a knee_ocp contact surrogate file", path=path, fix="give a file written by "
                         "knee-ocp surrogate fit")
    if header.get("version") not in _READABLE_VERSIONS:
        raise InputError(f"surrogate file version {header.get('version')}, this knee_ocp reads version "
                         f"{SURROGATE_VERSION}", path=path, fix="fit it again with this knee_ocp")
    kinds = {"kriging": KrigingSurrogate, "local-kriging": LocalKrigingSurrogate, "mlp": MLPSurrogate}
    if header.get("kind") not in kinds:
        raise InputError(f"unknown surrogate kind {header.get('kind')!r}", path=path, fix="fit it again")
    try:
        trend = None
        if header.get("trend"):   # version 3: a Kriging of another surrogate's residual
            th = dict(header["trend"], problem=header["problem"])
            trend = kinds[th["kind"]].from_file(th, {k[6:]: v for k, v in arrays.items() if k.startswith("trend_")})
            arrays = {k: v for k, v in arrays.items() if not k.startswith("trend_")}
        surrogate = kinds[header["kind"]].from_file(header, arrays)
        if trend is not None and _same_features(trend.features, surrogate.features):
            trend.features = surrogate.features   # the same map: computed once per prediction
        surrogate.trend = trend
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"corrupted surrogate file ({type(exc).__name__}: {exc})", path=path,
                         fix="fit it again with knee-ocp surrogate fit") from None
    if problem is not None:
        surrogate.check_problem(problem, path)
    return surrogate


def _same_features(a: InputFeatures, b: InputFeatures) -> bool:
    arrays_a, arrays_b = a.arrays(), b.arrays()
    return a.header() == b.header() and arrays_a.keys() == arrays_b.keys() and all(
        np.array_equal(arrays_a[k], arrays_b[k]) for k in arrays_a)


def standardise(y) -> tuple[np.ndarray, np.ndarray]:
    """Column means and scales (standard deviations, 1 where a column is constant)."""
    mean = y.mean(axis=0)
    scale = y.std(axis=0)
    return mean, np.where(scale > 0, scale, 1.0)


def prepare(samples, problem: dict, input_names, features: InputFeatures | None, split: bool):
    """Scaled model inputs u (n, k) and standardised targets (n, n_outputs) of usable ``samples``, and
    the keyword arguments of :class:`Surrogate` that describe the scaling."""
    features = features or InputFeatures("joint")
    lower, upper = fitted_box(samples.inputs)
    z = features(samples.inputs)
    z_lower, z_upper = fitted_box(z)
    y_mean, y_scale = standardise(samples.outputs)
    if split:   # the total force is the compartments' sum: not fitted
        y_mean[0:3], y_scale[0:3] = 0.0, 1.0
    kwargs = {"features": features, "z_lower": z_lower, "z_upper": z_upper, "split": bool(split)}
    tmp = Surrogate(lower, upper, y_mean, y_scale, problem, input_names, **kwargs)
    ys = (samples.outputs - y_mean) / y_scale
    if split:
        ys[:, 0:3] = 0.0
    return tmp.to_model(samples.inputs), ys, (lower, upper, y_mean, y_scale), kwargs


def common(header, arrays) -> dict:
    """The keyword arguments of :class:`Surrogate` a file's header and arrays hold (both versions)."""
    return {"features": InputFeatures.from_file(header.get("features"), arrays), "z_lower": header.get("z_lower"),
            "z_upper": header.get("z_upper"), "split": bool(header.get("split", False))}


def fitted_box(x, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The box the inputs span, each side widened by ``pad`` of its width."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    w = np.where(hi > lo, hi - lo, 1e-6)
    return lo - pad * w, hi + pad * w


def check_training_set(samples, path=None) -> None:
    """Refuse an empty set or one where the surfaces never touch."""
    if samples.n == 0:
        raise InputError("no usable samples (all too deep?)", path=path, fix="sample a design that reaches "
                         "contact without penetrating the whole layer")
    if samples.apart.all():
        raise InputError(f"all {samples.n} samples have the surfaces apart: nothing to fit", path=path,
                         fix="sample closer to contact (seat the reference trajectory, narrow the ranges)")
