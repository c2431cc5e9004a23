"""A recorded identification experiment: the checks a record must pass, and its CSV file.

A record is four equally long, uniformly sampled columns::

    t        time [s]
    u        input voltage [V], held from t[k] to t[k+1] (zero-order hold, as the env applies it)
    theta_u  upper-disc encoder angle at t[k] [rad]
    theta_l  lower-disc encoder angle at t[k] [rad]

The twist of the string is ``x1 = theta_u - theta_l`` (12), so both encoders must be
zeroed with the string relaxed; a common offset of the two angles does not matter.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.validation import real_array

__all__ = [
    "COLUMNS",
    "MAX_CSV_BYTES",
    "MIN_LOWER_TRAVEL",
    "MIN_SAMPLES",
    "TIME_RTOL",
    "Experiment",
    "check_experiment",
    "read_csv",
    "write_csv",
]

F64 = NDArray[np.float64]

#: The columns of a record, in the order :func:`write_csv` writes them.
COLUMNS = ("t", "u", "theta_u", "theta_l")
#: Fewest samples of a record (1 s at the env's 10 ms period).
MIN_SAMPLES = 100
#: Largest deviation of a sampling interval from the mean one, relative to it.
TIME_RTOL = 1e-3
#: Least range of the lower-disc angle [rad] for a record to show slip (16 counts of a
#: 2000-count encoder): a disc that never moves says nothing about its friction.
MIN_LOWER_TRAVEL = 0.05
#: Largest CSV file :func:`read_csv` reads [bytes] (about 4 million rows).
MAX_CSV_BYTES = 256 * 2**20


@dataclass(frozen=True)
class Experiment:
    """A checked record (see :func:`check_experiment`); arrays are read-only copies.

    Attributes
    ----------
    t, u, theta_u, theta_l : ndarray, shape (N,)
        The columns of the module docstring.
    dt : float
        Sampling period [s], ``(t[-1] - t[0]) / (N - 1)``.
    """

    t: F64
    u: F64
    theta_u: F64
    theta_l: F64
    dt: float

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def twist(self) -> F64:
        """Measured twist ``theta_u - theta_l`` [rad] (the state ``x1`` of (12))."""
        return self.theta_u - self.theta_l

    @property
    def resolution(self) -> float:
        """Smallest non-zero step of either encoder angle between two samples [rad]: the
        encoder resolution of quantized data (``2 pi / counts``), 0 for a still record."""
        steps = np.abs(np.concatenate((np.diff(self.theta_u), np.diff(self.theta_l))))
        steps = steps[steps > 1e-12 * (1.0 + np.abs(self.theta_u).max())]
        return float(steps.min()) if steps.size else 0.0

    @property
    def noise(self) -> float:
        """Robust estimate of white noise on the encoder angles [rad]: the median absolute
        deviation of their second differences (``6 sigma^2`` for white noise; motion adds
        only ``acceleration * dt^2``), the larger of the two encoders."""
        out = 0.0
        for th in (self.theta_u, self.theta_l):
            d2 = np.diff(th, 2)
            mad = float(np.median(np.abs(d2 - np.median(d2))))
            out = max(out, 1.4826 * mad / math.sqrt(6.0))
        return out


def _column(name: str, value: ArrayLike) -> F64:
    arr = real_array(name, value, finite=False)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{name} must be finite: {bad.size} non-finite value(s), the first {arr[i]!r} "
            f"at sample {i}"
        )
    return arr


def check_experiment(
    t: ArrayLike,
    u: ArrayLike,
    theta_u: ArrayLike,
    theta_l: ArrayLike,
    *,
    require_slip: bool = True,
) -> Experiment:
    """Check a record and return it as an :class:`Experiment`.

    Parameters
    ----------
    t, u, theta_u, theta_l : array_like, shape (N,)
        Time [s], input [V], upper and lower encoder angles [rad] (module docstring).
    require_slip : bool, optional
        Also require that the lower disc moves (range of ``theta_l`` at least
        :data:`MIN_LOWER_TRAVEL`).

    Returns
    -------
    Experiment

    Raises
    ------
    ValueError
        Naming the column: not a 1-D array of real numbers, a non-finite value (with its
        sample), unequal lengths, fewer than :data:`MIN_SAMPLES` samples, time not strictly
        increasing or not uniform to :data:`TIME_RTOL` of the period, or (``require_slip``)
        a lower disc that never moves.
    """
    cols = {n: _column(n, v) for n, v in zip(COLUMNS, (t, u, theta_u, theta_l), strict=True)}
    sizes = {n: c.size for n, c in cols.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"t, u, theta_u and theta_l must have equal lengths, got {sizes}")
    n = sizes["t"]
    if n < MIN_SAMPLES:
        raise ValueError(f"the record is too short: {n} samples, at least {MIN_SAMPLES} needed")
    tt = cols["t"]
    steps = np.diff(tt)
    if not np.all(steps > 0.0):
        i = int(np.flatnonzero(~(steps > 0.0))[0])
        raise ValueError(
            f"t must be strictly increasing: t[{i + 1}] = {tt[i + 1]!r} <= t[{i}] = {tt[i]!r}"
        )
    dt = float((tt[-1] - tt[0]) / (n - 1))
    dev = np.abs(steps - dt)
    if dev.max() > TIME_RTOL * dt:
        i = int(np.argmax(dev))
        raise ValueError(
            f"t must be uniformly sampled (to {TIME_RTOL:g} of the period): the step "
            f"t[{i + 1}] - t[{i}] = {steps[i]!r} differs from the mean period {dt!r}"
        )
    thl = cols["theta_l"]
    if require_slip and float(thl.max() - thl.min()) < MIN_LOWER_TRAVEL:
        raise ValueError(
            f"no slip in the record: theta_l spans {float(thl.max() - thl.min()):.3g} rad "
            f"(< {MIN_LOWER_TRAVEL} rad), the lower disc never moves, so nothing about its "
            "friction can be identified; apply a larger voltage (see staircase)"
        )
    for c in cols.values():
        c.setflags(write=False)
    return Experiment(cols["t"], cols["u"], cols["theta_u"], cols["theta_l"], dt)


def write_csv(
    path: str | os.PathLike[str],
    t: ArrayLike,
    u: ArrayLike,
    theta_u: ArrayLike,
    theta_l: ArrayLike,
    *,
    comment: str | None = None,
) -> Path:
    """Write a record as CSV: optional ``# comment`` lines, the header ``t,u,theta_u,theta_l``,
    one row per sample at full float precision (``repr``).

    Raises
    ------
    ValueError
        For columns that are not finite 1-D arrays of equal length (nothing is written).
    """
    cols = [_column(n, v) for n, v in zip(COLUMNS, (t, u, theta_u, theta_l), strict=True)]
    if len({c.size for c in cols}) != 1:
        sizes = {n: c.size for n, c in zip(COLUMNS, cols, strict=True)}
        raise ValueError(f"t, u, theta_u and theta_l must have equal lengths, got {sizes}")
    path = Path(path)
    lines = [f"# {line}" for line in (comment or "").splitlines()]
    lines.append(",".join(COLUMNS))
    lines.extend(",".join(map(repr, row)) for row in zip(*(c.tolist() for c in cols), strict=True))
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {text!r} is not finite")
    return value


def read_csv(path: str | os.PathLike[str]) -> tuple[F64, F64, F64, F64]:
    """Read a record written by :func:`write_csv` (or any CSV with those columns).

    Lines starting with ``#`` before the header are comments; the header must name the
    columns ``t``, ``u``, ``theta_u`` and ``theta_l`` (in any order, other columns are
    ignored); every row needs a finite number in each of them.

    Returns
    -------
    t, u, theta_u, theta_l : ndarray
        The columns (not checked as a record; :func:`check_experiment` does that).

    Raises
    ------
    FileNotFoundError
        For a missing file.
    ValueError
        Naming the file and the row: a file over :data:`MAX_CSV_BYTES`, not UTF-8 text,
        no header, a missing or repeated column, a row with the wrong number of cells, a
        cell that is not a finite number, or no data rows.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_CSV_BYTES:
        raise ValueError(f"{path}: {size} bytes, larger than the limit of {MAX_CSV_BYTES}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    lines = text.splitlines()
    first = 0
    while first < len(lines) and (lines[first].startswith("#") or not lines[first].strip()):
        first += 1
    if first == len(lines):
        raise ValueError(f"{path}: no header line (expected {','.join(COLUMNS)})")
    rows = csv.reader(lines[first:])
    header = [h.strip() for h in next(rows)]
    index: dict[str, int] = {}
    for name in COLUMNS:
        hits = [i for i, h in enumerate(header) if h == name]
        if not hits:
            raise ValueError(
                f"{path}: the header {','.join(header)!r} has no column {name!r} "
                f"(a record needs {','.join(COLUMNS)})"
            )
        if len(hits) > 1:
            raise ValueError(f"{path}: the header names column {name!r} {len(hits)} times")
        index[name] = hits[0]
    data: list[list[float]] = [[] for _ in COLUMNS]
    for j, row in enumerate(rows):
        line = first + 2 + j
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != len(header):
            raise ValueError(
                f"{path}, line {line}: {len(row)} cells, the header has {len(header)}"
            )
        for col, name in zip(data, COLUMNS, strict=True):
            col.append(_number(row[index[name]].strip(), f"{path}, line {line}, column {name}"))
    if not data[0]:
        raise ValueError(f"{path}: no data rows after the header")
    out: Any = tuple(np.array(c, dtype=np.float64) for c in data)
    return out
