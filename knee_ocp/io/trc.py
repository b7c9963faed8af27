"""Marker trajectories from ``.trc`` files (PathFileType 4), in metres.

Layout: a ``PathFileType`` line, a line of keys (``DataRate CameraRate NumFrames NumMarkers Units
...``) and one of their values, the marker names (each followed by two empty fields), the ``X1 Y1
Z1 ...`` line, then one row per frame: ``Frame#``, ``Time`` and x, y, z per marker, tab separated.
A marker missing in a frame has empty fields: it reads as NaN (the only NaN this package returns).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from knee_ocp.errors import InputError
from knee_ocp.io.storage import _atomic_write, _read_text

__all__ = ["MarkerTable", "read_trc", "write_trc"]

_UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "meters": 1.0, "millimeters": 1e-3}


@dataclass(frozen=True, eq=False)
class MarkerTable:
    """Marker positions read from a ``.trc`` file.

    Attributes
    ----------
    time : (n,) float
        Frame times, s, strictly increasing.
    frame : (n,) int
        Frame numbers as written.
    names : tuple of str
        Marker names, in file order.
    positions : (n, n_markers, 3) float
        Marker positions, m, in the file's lab frame. NaN where a marker is missing.
    rate : float
        ``DataRate``, Hz.
    units : str
        Units written in the file (``mm``, ``m``, ...); ``positions`` are converted to metres.
    header : dict of str to str
        The key/value header line pairs.
    path : Path or None
    """

    time: np.ndarray
    frame: np.ndarray
    names: tuple[str, ...]
    positions: np.ndarray
    rate: float
    units: str
    header: dict[str, str] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_frames(self) -> int:
        return self.time.size

    @property
    def n_markers(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return (
            f"MarkerTable({self.n_frames} frames x {self.n_markers} markers, {self.rate:g} Hz"
            + (f", path={str(self.path)!r})" if self.path else ")")
        )

    def marker(self, name: str) -> np.ndarray:
        """The (n, 3) trajectory of marker ``name``, m (NaN where missing)."""
        try:
            i = self.names.index(name)
        except ValueError:
            raise InputError(
                f"no marker {name!r}",
                path=self.path,
                column=name,
                fix=f"markers are: {', '.join(self.names)}",
            ) from None
        return self.positions[:, i]


def read_trc(path) -> MarkerTable:
    """Read a ``.trc`` marker file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    MarkerTable
        Positions in metres whatever the file's ``Units``.

    Raises
    ------
    InputError
        Missing file, a malformed header, unknown units, a row too long or with a value that is not
        a number, NaN or non-increasing time, fewer rows than ``NumFrames``.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    if len(lines) < 5 or not lines[0].strip().lower().startswith("pathfiletype"):
        raise InputError(
            "not a TRC file: the first line must start with 'PathFileType'",
            path=path,
            line=1,
        )
    keys = [k.strip() for k in lines[1].split("\t")]
    values = [v.strip() for v in lines[2].split("\t")]
    header = {k: v for k, v in zip(keys, values) if k}
    for key in ("DataRate", "Units"):
        if key not in header or not header[key]:
            raise InputError(f"header has no {key}", path=path, line=3)
    try:
        rate = float(header["DataRate"])
    except ValueError:
        raise InputError(f"DataRate {header['DataRate']!r} is not a number", path=path, line=3) from None
    units = header["Units"]
    scale = _UNIT_SCALE.get(units.lower())
    if scale is None:
        raise InputError(f"unknown Units {units!r}", path=path, line=3, fix="use mm, cm or m")

    label_fields = [f.strip() for f in lines[3].split("\t")]
    if len(label_fields) < 2 or label_fields[0].lower() != "frame#" or label_fields[1].lower() != "time":
        raise InputError("the marker-name line must start with 'Frame#' and 'Time'", path=path, line=4)
    names = tuple(f for f in label_fields[2:] if f)
    n_markers = len(names)
    declared = _int_or_none(header.get("NumMarkers"), "NumMarkers", path)
    if declared is not None and declared != n_markers:
        raise InputError(
            f"NumMarkers says {declared} but the name line has {n_markers} names", path=path, line=4
        )
    if len(set(names)) != n_markers:
        raise InputError("marker names are not unique", path=path, line=4)

    n_fields = 2 + 3 * n_markers
    rows, row_lines = [], []
    for k in range(5, len(lines)):
        line = lines[k]
        if not line.strip():
            continue
        fields = line.split("\t")
        while len(fields) > n_fields and not fields[-1].strip():
            fields.pop()
        if len(fields) > n_fields:
            raise InputError(
                f"{len(fields)} fields, expected at most {n_fields} (frame, time, 3 per marker)",
                path=path,
                line=k + 1,
            )
        fields += [""] * (n_fields - len(fields))
        rows.append(fields)
        row_lines.append(k + 1)
    if not rows:
        raise InputError("no frames", path=path)
    declared_frames = _int_or_none(header.get("NumFrames"), "NumFrames", path)
    if declared_frames is not None and len(rows) < declared_frames:
        raise InputError(
            f"NumFrames says {declared_frames} but the file holds {len(rows)} frames",
            path=path,
            fix="the file looks truncated",
        )

    values = np.empty((len(rows), n_fields))
    for r, (fields, line) in enumerate(zip(rows, row_lines)):
        for c, token in enumerate(fields):
            token = token.strip()
            if not token:
                if c < 2:
                    raise InputError("empty frame number or time", path=path, line=line, column=c + 1)
                values[r, c] = np.nan
                continue
            try:
                values[r, c] = float(token)
            except ValueError:
                raise InputError(f"{token!r} is not a number", path=path, line=line, column=c + 1) from None
    time = values[:, 1]
    if not np.isfinite(time).all():
        r = int(np.flatnonzero(~np.isfinite(time))[0])
        raise InputError("time is not finite", path=path, line=row_lines[r], column="Time")
    bad = np.flatnonzero(np.diff(time) <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        raise InputError(
            f"time {float(time[r])!r} does not follow {float(time[r - 1])!r}: time must increase strictly",
            path=path,
            line=row_lines[r],
            column="Time",
        )
    coords = values[:, 2:]
    if np.isinf(coords).any():
        r = int(np.argwhere(np.isinf(coords))[0][0])
        raise InputError("infinite marker coordinate", path=path, line=row_lines[r])
    frame = values[:, 0]
    if not np.isfinite(frame).all() or (frame != np.round(frame)).any():
        r = int(np.flatnonzero(~np.isfinite(frame) | (frame != np.round(frame)))[0])
        raise InputError("frame number is not an integer", path=path, line=row_lines[r], column="Frame#")
    return MarkerTable(
        time=time.copy(),
        frame=frame.astype(np.int64),
        names=names,
        positions=coords.reshape(len(rows), n_markers, 3) * scale,
        rate=rate,
        units=units,
        header=header,
        path=path,
    )


def _int_or_none(value, key, path):
    if value is None or value == "":
        return None
    try:
        return int(float(value))
    except (ValueError, OverflowError):
        raise InputError(f"{key} {value!r} is not an integer", path=path, line=3) from None


def write_trc(path, time, names, positions, *, units: str = "mm") -> Path:
    """Write marker trajectories as a PathFileType 4 ``.trc`` file, atomically.

    Parameters
    ----------
    path : str or Path
    time : (n,) float
        Strictly increasing frame times, s; ``DataRate`` is taken from their mean step.
    names : sequence of str
        Marker names (no tabs or line breaks).
    positions : (n, n_markers, 3) float
        Positions, m. NaN marks a missing marker (written as empty fields).
    units : str
        Units to write in (``mm`` or ``m``).

    Returns
    -------
    Path
    """
    path = Path(path)
    time = np.asarray(time, dtype=float).reshape(-1)
    names = tuple(str(n) for n in names)
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (time.size, len(names), 3):
        raise InputError(
            f"positions have shape {positions.shape}, expected ({time.size}, {len(names)}, 3)",
            path=path,
        )
    scale = _UNIT_SCALE.get(units.lower())
    if scale is None:
        raise InputError(f"unknown units {units!r}", path=path, fix="use mm, cm or m")
    for name in names:
        if not name.strip() or any(c in name for c in "\t\r\n") or name != name.strip():
            raise InputError(f"marker name {name!r} cannot be written", path=path, column=name)
    if time.size == 0 or not np.isfinite(time).all() or (np.diff(time) <= 0).any():
        raise InputError("time must be finite and increase strictly", path=path, column="Time")
    if np.isinf(positions).any():
        raise InputError("positions hold infinite values", path=path)
    rate = 1.0 / np.mean(np.diff(time)) if time.size > 1 else 1.0
    n, m = time.size, len(names)
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:.17g}\t{rate:.17g}\t{n}\t{m}\t{units}\t{rate:.17g}\t1\t{n}",
        "\t".join(["Frame#", "Time"] + [f"{name}\t\t" for name in names]).rstrip("\t"),
        "\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, m + 1)),
        "",
    ]
    lines = []
    coords = positions.reshape(n, 3 * m) / scale
    for i in range(n):
        fields = [str(i + 1), f"{time[i]:.17g}"]
        fields += ["" if np.isnan(x) else f"{x:.17g}" for x in coords[i]]
        lines.append("\t".join(fields))
    _atomic_write(path, "\n".join(head) + "\n" + "\n".join(lines) + "\n", None)
    return path
