"""Estimation metrics of one run and their aggregate over seeds.

``e = x - x_hat``: ``rms_e{1,2,3}`` and ``peak_e{1,2,3}`` per state for
``t >= t_transient``; ``convergence_time``, the first sample time after which ``|e|``
stays below ``tolerance`` (``None``: never); ``residual``, the median ``|e|`` over the
last half of the run. Seed aggregates are means, except ``peak_*``, ``max_abs_u`` and
``convergence_time`` (worst seed; ``None`` if a seed never converges); ``converged`` and
``settled`` become fractions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rotor_gym.validation import real_number

__all__ = ["CLOSED_LOOP_METRICS", "ESTIMATION_METRICS", "aggregate", "estimation_metrics"]

#: Estimation metrics (open and closed loop).
ESTIMATION_METRICS: tuple[str, ...] = (
    "rms_e1",
    "rms_e2",
    "rms_e3",
    "peak_e1",
    "peak_e2",
    "peak_e3",
    "convergence_time",
    "converged",
    "residual",
)
#: Closed-loop metrics of the evaluation harness (plus ``settled``).
CLOSED_LOOP_METRICS: tuple[str, ...] = (
    "stuck_fraction",
    "tracking_rms",
    "peak_to_peak",
    "effort_rms",
    "max_abs_u",
    "episode_return",
    "settled",
)
#: Metrics aggregated over seeds by their worst (largest) value instead of the mean.
WORST_SEED_METRICS = frozenset({"peak_e1", "peak_e2", "peak_e3", "max_abs_u"})


def estimation_metrics(
    t: ArrayLike, x: ArrayLike, x_hat: ArrayLike, t_transient: float, tolerance: float
) -> dict[str, float | None]:
    """Estimation metrics of one run (see the module docstring).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    x, x_hat : array_like, shape (n, 3)
        True state and estimate.
    t_transient : float
        Start of the window of the RMS and peak metrics [s].
    tolerance : float
        Threshold of ``|e|`` for the convergence time.

    Returns
    -------
    dict
        ``rms_e1..3``, ``peak_e1..3`` (window ``t >= t_transient``), ``convergence_time``
        (``None`` if ``|e|`` ends above ``tolerance``), ``converged`` (1.0/0.0) and
        ``residual`` (median ``|e|`` over the last half, the samples with
        ``t >= (t[0] + t[-1])/2``).

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite values, or an empty window.
    """
    tt = np.asarray(t, dtype=np.float64)
    X = np.asarray(x, dtype=np.float64)
    Xh = np.asarray(x_hat, dtype=np.float64)
    if tt.ndim != 1 or tt.size < 2:
        raise ValueError(f"t must be 1-D with >= 2 samples, got shape {tt.shape}")
    if X.shape != (tt.size, 3) or Xh.shape != X.shape:
        raise ValueError(
            f"x and x_hat must have shape ({tt.size}, 3), got {X.shape} and {Xh.shape}"
        )
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(X)) and np.all(np.isfinite(Xh))):
        raise ValueError("t, x and x_hat must be finite (an estimator diverged?)")
    if np.any(np.diff(tt) < 0.0):
        raise ValueError("t must be non-decreasing")
    tol = real_number("tolerance", tolerance, positive=True)
    E = X - Xh
    norm = np.linalg.norm(E, axis=1)
    win = tt >= float(t_transient)
    if not np.any(win):
        raise ValueError(f"no samples with t >= t_transient = {t_transient}")
    out: dict[str, float | None] = {}
    for i in range(3):
        out[f"rms_e{i + 1}"] = float(np.sqrt(np.mean(E[win, i] ** 2)))
    for i in range(3):
        out[f"peak_e{i + 1}"] = float(np.max(np.abs(E[win, i])))
    above = np.nonzero(norm >= tol)[0]
    if above.size == 0:
        ct: float | None = float(tt[0])
    elif above[-1] == tt.size - 1:
        ct = None
    else:
        ct = float(tt[above[-1] + 1])
    out["convergence_time"] = ct
    out["converged"] = 0.0 if ct is None else 1.0
    out["residual"] = float(np.median(norm[tt >= 0.5 * (tt[0] + tt[-1])]))
    return out


def aggregate(per_seed: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """Seed aggregate of per-seed metric dicts (see the module docstring)."""
    keys = [k for k in (*ESTIMATION_METRICS, *CLOSED_LOOP_METRICS) if k in per_seed[0]]
    out: dict[str, float | None] = {}
    for k in keys:
        vals = [m[k] for m in per_seed]
        if k == "convergence_time":
            out[k] = None if any(v is None for v in vals) else float(max(vals))
        elif k in WORST_SEED_METRICS:
            out[k] = float(max(vals))
        else:
            out[k] = float(np.mean(np.asarray(vals, dtype=np.float64)))
    return out
