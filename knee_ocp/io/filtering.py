"""Coordinate filtering and differentiation exactly as OpenSim's InverseDynamicsTool and AnalyzeTool.

What OpenSim 4.6 does with a coordinates file (``Storage``, ``Signal``, ``GCVSplineSet``), reproduced
here with NumPy/SciPy:

1. **Pad** (only when ``lowpass_cutoff_frequency >= 0``): ``n // 2`` points are prepended and
   appended to every column *and to the time column* by odd (point) reflection about the end
   samples, ``x[-k] = 2 x[0] - x[k]`` and ``x[n-1+k] = 2 x[n-1] - x[n-1-k]``.
2. **Resample** if the padded time step is not uniform (mean step - min step > machine epsilon,
   which 8-digit time columns nearly always trigger): a quintic natural interpolating spline is
   evaluated on ``t0, t0 + dt, t0 + 2 dt, ...`` (each time the previous plus ``dt``, while
   ``<= t_end``), ``dt`` the smallest step (at most 100000 steps).
3. **Low-pass IIR**: a 3rd-order Butterworth filter (bilinear transform with pre-warping,
   ``wa = tan(pi fc dt)``) run forward, then backward over the reversed output (zero phase,
   6th order overall). Each pass copies its first three input samples to the output and runs the
   recursion from the fourth. A cutoff at or above half the sampling rate is lowered to 0.49 of it.
4. **Spline**: ``GCVSplineSet(5, storage)`` with error variance 0, i.e. the natural interpolating
   spline of degree 5 through every row (knots at the rows; 3rd and 4th derivatives vanish at both
   ends). InverseDynamicsTool takes q, q' and q'' from it.
5. AnalyzeTool (static optimization, joint reactions) instead stores ``u = q'`` at the rows and fits
   a second degree-5 spline through those samples: the accelerations it uses are that spline's
   first derivative (``tool="analyze"``).

Degrees to radians (OpenSim converts after filtering) is linear and commutes with all of the above:
convert before or after, e.g. with :meth:`knee_ocp.io.Table.to_radians`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.signal import lfilter, lfiltic

from knee_ocp.errors import InputError

__all__ = [
    "NaturalSpline",
    "SmoothedCoordinates",
    "lowpass_iir",
    "pad",
    "smooth_coordinates",
]

MAX_RESAMPLE_SIZE = 100_000  # Storage::MAX_RESAMPLE_SIZE
_EPS = np.finfo(float).eps  # SimTK::Eps


# --------------------------------------------------------------------- padding
def pad(time, values, n_pad: int):
    """Pad time and values by odd reflection, as ``Storage::pad(n_pad)``.

    Parameters
    ----------
    time : (n,) float
    values : (n, m) float
    n_pad : int
        Points prepended and appended, ``0 <= n_pad < n``.

    Returns
    -------
    time : (n + 2 n_pad,) float
    values : (n + 2 n_pad, m) float
    """
    time = np.asarray(time, dtype=float)
    values = _as_2d(values)
    n = time.size
    if n_pad == 0:
        return time.copy(), values.copy()
    if not 0 < n_pad < n:
        raise InputError(f"pad size {n_pad} must be between 0 and {n - 1} for {n} samples")

    def reflect(x):
        before = 2.0 * x[0] - x[n_pad:0:-1]
        after = 2.0 * x[-1] - x[-2 : -2 - n_pad : -1]
        return np.concatenate([before, x, after])

    return reflect(time), reflect(values)


# --------------------------------------------------------------------- filtering
def butterworth3(dt: float, cutoff_hz: float):
    """OpenSim's 3rd-order low-pass Butterworth coefficients ``(b, a)`` (SciPy convention)."""
    wa = np.tan(2.0 * np.pi * cutoff_hz * dt / 2.0)
    wa2 = wa * wa
    wa3 = wa * wa * wa
    denom = (wa + 1.0) * (wa * wa + wa + 1.0)
    b = np.array([wa3, 3.0 * wa3, 3.0 * wa3, wa3]) / denom
    a = np.array(
        [
            1.0,
            (3.0 * wa3 + 2.0 * wa2 - 2.0 * wa - 3.0) / denom,
            (3.0 * wa3 - 2.0 * wa2 - 2.0 * wa + 3.0) / denom,
            (wa - 1.0) * (wa2 - wa + 1.0) / denom,
        ]
    )
    return b, a


def _one_pass(x, b, a):
    """One pass of OpenSim's IIR: outputs 0..2 copy the input, the recursion runs from sample 3."""
    y = x.copy()
    for j in range(x.shape[1]):
        # state equivalent to past outputs y[0..2] = x[0..2] and past inputs x[0..2]
        zi = lfiltic(b, a, y=x[2::-1, j], x=x[2::-1, j])
        y[3:, j], _ = lfilter(b, a, x[3:, j], zi=zi)
    return y


def lowpass_iir(time, values, cutoff_hz: float):
    """Zero-phase low-pass filter as ``Storage::lowpassIIR(cutoff_hz)`` (no padding here).

    Non-uniform samples are first resampled at the smallest time step with a quintic natural
    spline, as OpenSim does.

    Parameters
    ----------
    time : (n,) float, s
        Strictly increasing, n >= 4.
    values : (n, m) float
    cutoff_hz : float
        Cutoff frequency, Hz, > 0.

    Returns
    -------
    time : (k,) float, s
        ``time`` itself, or the uniform resampling grid.
    values : (k, m) float
        Filtered values.
    """
    time = np.asarray(time, dtype=float)
    values = _as_2d(values)
    if not cutoff_hz > 0:
        raise InputError(
            f"low-pass cutoff {cutoff_hz!r} Hz: a cutoff must be positive",
            fix="use a negative cutoff (OpenSim's -1) or None to skip filtering",
        )
    n = time.size
    dt = float(np.min(np.diff(time))) if n > 1 else 0.0
    if dt < _EPS:
        raise InputError("time step too small to filter", fix="check the time column")
    mean_dt = (time[-1] - time[0]) / (n - 1)
    if mean_dt - dt > _EPS:
        time, values, dt = _resample(time, values, dt)
    if time.size < 4:
        raise InputError(f"{time.size} samples: too few to filter (at least 4)")
    fs = 1.0 / dt
    if cutoff_hz >= 0.5 * fs:
        warnings.warn(
            f"low-pass cutoff {cutoff_hz:g} Hz is not below half the sampling rate {fs:g} Hz; "
            f"using {0.49 * fs:g} Hz as OpenSim does",
            stacklevel=2,
        )
        cutoff_hz = 0.49 * fs
    b, a = butterworth3(dt, cutoff_hz)
    forward = _one_pass(values, b, a)
    both = _one_pass(forward[::-1].copy(), b, a)[::-1]
    return time, np.ascontiguousarray(both)


def _resample(time, values, dt):
    """``Storage::resample(dt, 5)``: quintic natural spline on t0, t0+dt, ... (<= t_end)."""
    span = time[-1] - time[0]
    if span / dt > MAX_RESAMPLE_SIZE:
        dt = span / MAX_RESAMPLE_SIZE
    steps = np.full(int(span / dt) + 2, dt)
    steps[0] = time[0]
    grid = np.cumsum(steps)  # sequential sums, like OpenSim's repeated x += dt
    grid = grid[grid <= time[-1]]
    return grid, NaturalSpline(time, values, degree=5)(grid, check=False), dt


# --------------------------------------------------------------------- splines
class NaturalSpline:
    """The interpolating natural spline of odd degree that OpenSim's GCVSpline fits (variance 0).

    Knots at the samples; derivatives of order ``(degree+1)/2 .. degree-1`` vanish at both ends
    (for degree 5: the 3rd and 4th). Degree 3 is OpenSim's ExternalForce spline.

    Parameters
    ----------
    time : (n,) float
        Strictly increasing.
    values : (n,) or (n, m) float
    degree : int
        1, 3, 5 or 7.
    """

    def __init__(self, time, values, degree: int = 5):
        if degree not in (1, 3, 5, 7):
            raise InputError(f"spline degree {degree}: OpenSim's GCVSpline takes 1, 3, 5 or 7")
        time = np.asarray(time, dtype=float)
        values = np.asarray(values, dtype=float)
        if time.ndim != 1 or values.shape[:1] != time.shape:
            raise InputError(f"time {time.shape} and values {values.shape} do not match")
        if time.size < degree + 1:
            raise InputError(f"{time.size} samples: a degree-{degree} spline needs at least {degree + 1}")
        if not (np.diff(time) > 0).all():
            raise InputError("spline time must increase strictly")
        half = (degree + 1) // 2
        zero = np.zeros(values.shape[1:])
        ends = [(d, zero) for d in range(half, degree)]
        self.degree = degree
        self.time = time
        self._spline: BSpline = make_interp_spline(
            time, values, k=degree, bc_type=(ends, ends) if ends else None
        )

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.time[0]), float(self.time[-1])

    def __call__(self, t, deriv: int = 0, *, check: bool = True) -> np.ndarray:
        """Value (``deriv=0``) or derivative at ``t``; InputError outside :attr:`domain`."""
        t = np.asarray(t, dtype=float)
        if check:
            _check_inside(t, self.domain)
        if deriv > self.degree:
            return np.zeros(t.shape + self._spline.c.shape[1:])
        return self._spline(t, nu=deriv)


def _check_inside(t, domain):
    lo, hi = domain
    tol = 1e-12 * max(1.0, abs(lo), abs(hi))
    bad = (t < lo - tol) | (t > hi + tol) | ~np.isfinite(t)
    if np.any(bad):
        first = float(np.asarray(t)[bad].flat[0])
        raise InputError(
            f"time {first!r} is outside the data ({lo:g} to {hi:g} s)",
            fix="request times inside the coordinates' time range",
        )


# ------------------------------------------------------------ the tools' pipeline
@dataclass(frozen=True, eq=False)
class SmoothedCoordinates:
    """Coordinates processed as an OpenSim tool processes its coordinates file.

    Attributes
    ----------
    time : (k,) float, s
        Rows of the processed storage (padded and resampled when filtered): the frames the tool
        can report (see :meth:`frame_times`).
    values : (k, m) float
        Processed (filtered) samples, in the input's units.
    lowpass_hz : float or None
        Cutoff used (after OpenSim's 0.49 fs clamp), None when not filtered.
    tool : str
        ``"inverse_dynamics"`` (q'' from the q spline) or ``"analyze"`` (acceleration from a
        spline through the q' samples).
    spline : NaturalSpline
        Through ``(time, values)``.
    speed_spline : NaturalSpline or None
        Through ``(time, q'(time))``, for ``tool="analyze"``.
    """

    time: np.ndarray
    values: np.ndarray
    lowpass_hz: float | None
    tool: str
    spline: NaturalSpline
    speed_spline: NaturalSpline | None = None

    @property
    def domain(self) -> tuple[float, float]:
        """Times that may be evaluated, s (the processed storage's range)."""
        return self.spline.domain

    def q(self, t) -> np.ndarray:
        """Coordinates at ``t``: (len(t), m)."""
        return self.spline(t, 0)

    def qdot(self, t) -> np.ndarray:
        """First time derivative at ``t``: (len(t), m), units/s."""
        return self.spline(t, 1)

    def qddot(self, t) -> np.ndarray:
        """Accelerations at ``t`` as the tool computes them: (len(t), m), units/s^2."""
        if self.speed_spline is not None:
            return self.speed_spline(t, 1)
        return self.spline(t, 2)

    def frame_times(self, initial_time: float, final_time: float) -> np.ndarray:
        """The rows an OpenSim tool evaluates for a requested time range.

        ``Storage::findIndex`` semantics: from the last row at or before
        ``max(initial_time, first row)`` to the last row at or before ``min(final_time, last row)``
        (so the first frame may lie slightly before ``initial_time``).
        """
        if final_time < initial_time:
            raise InputError(f"final time {final_time:g} is before initial time {initial_time:g}")
        start = max(self.time[0], initial_time)
        stop = min(self.time[-1], final_time)
        i0 = max(int(np.searchsorted(self.time, start, side="right")) - 1, 0)
        i1 = max(int(np.searchsorted(self.time, stop, side="right")) - 1, 0)
        return self.time[i0 : i1 + 1].copy()


def smooth_coordinates(
    time,
    values,
    lowpass_hz: float | None = None,
    *,
    degree: int = 5,
    tool: str = "inverse_dynamics",
) -> SmoothedCoordinates:
    """Filter and spline coordinates as OpenSim's InverseDynamicsTool or AnalyzeTool.

    Parameters
    ----------
    time : (n,) float, s
        Strictly increasing.
    values : (n, m) float
        Coordinate samples (rad or m, or degrees: the processing is linear).
    lowpass_hz : float or None
        The setup's ``lowpass_cutoff_frequency`` (``..._for_coordinates``). None or negative (OpenSim's
        -1): no padding, no filtering. 0 raises InputError (OpenSim would run a degenerate filter).
    degree : int
        Spline degree (OpenSim's tools use 5).
    tool : {"inverse_dynamics", "analyze"}
        How accelerations are formed (see the module notes).

    Returns
    -------
    SmoothedCoordinates
    """
    if tool not in ("inverse_dynamics", "analyze"):
        raise InputError(f"tool {tool!r}: expected 'inverse_dynamics' or 'analyze'")
    time = np.asarray(time, dtype=float)
    values = _as_2d(values)
    if time.ndim != 1 or values.shape[0] != time.size:
        raise InputError(f"time {time.shape} and values {values.shape} do not match")
    if not np.isfinite(time).all() or not np.isfinite(values).all():
        raise InputError("coordinates hold NaN or infinite values", fix="fill the gaps first")
    if time.size > 1 and not (np.diff(time) > 0).all():
        raise InputError("time must increase strictly", column="time")
    cutoff = None
    if lowpass_hz is not None and lowpass_hz >= 0:
        if lowpass_hz == 0:
            raise InputError(
                "low-pass cutoff 0 Hz",
                fix="use a positive cutoff, or -1 (or None) not to filter",
            )
        time, values = pad(time, values, time.size // 2)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            time, values = lowpass_iir(time, values, lowpass_hz)
        cutoff = float(lowpass_hz)
        for w in caught:
            cutoff = min(cutoff, 0.49 / float(np.min(np.diff(time))))
            warnings.warn(w.message, stacklevel=2)
    spline = NaturalSpline(time, values, degree)
    speed_spline = None
    if tool == "analyze":
        speed_spline = NaturalSpline(time, spline(time, 1, check=False), degree)
    return SmoothedCoordinates(
        time=time,
        values=values,
        lowpass_hz=cutoff,
        tool=tool,
        spline=spline,
        speed_spline=speed_spline,
    )


def _as_2d(values) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2:
        raise InputError(f"values must be (n, m), got shape {values.shape}")
    return values
