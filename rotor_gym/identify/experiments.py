"""Experiments on a rotor: the staircase input that identifies the friction law (13), a
recorder that runs an input on a (simulated) plant with incremental encoders, and the
stick-slip period of a constant input (the held-out check of a fit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rotor_gym.friction import friction_torque
from rotor_gym.params import DEFAULT_PARAMS, RotorParams, check_params
from rotor_gym.simulation import RotorStepper
from rotor_gym.stepper import DEFAULT_MAX_STEP, check_substeps
from rotor_gym.task import RotorTask, observation
from rotor_gym.validation import real_array, real_number

__all__ = [
    "BREAKAWAY_HOLD",
    "DEFAULT_SPEEDS",
    "ENCODER_COUNTS",
    "Recording",
    "Staircase",
    "StickSlip",
    "record_experiment",
    "record_stick_slip_period",
    "staircase",
    "steady_voltage",
    "stick_slip_period",
]

F64 = NDArray[np.float64]

#: Counts per revolution of the rig's incremental encoders.
ENCODER_COUNTS = 2000
#: Plateau speeds of the default staircase [rad/s] (Table I), in the order they are run:
#: slow steady slip (the rising branch of (13), where ``T1, w1`` and ``Tsl`` show), the
#: stick-slip band (the falling branch: ``T2, w2``), fast steady slip (``bl``), then back.
DEFAULT_SPEEDS = (
    0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.03, 0.1, 0.3, 0.5,
    1.0, 2.0, 3.5, 5.0, 7.0, 8.0, 8.5,
    7.5, 6.0, 4.0, 2.5, 1.5, 0.7, 0.4, 0.15,
)  # fmt: skip
#: Extra hold of the first level [s]: the string winds up from rest until it breaks away.
BREAKAWAY_HOLD = 6.0


def steady_voltage(speed: float, params: RotorParams = DEFAULT_PARAMS) -> float:
    """The constant input [V] whose slip equilibrium has both discs at ``speed`` [rad/s]:
    ``x2 = x3 = speed`` and ``k_theta x1 = Tfl(speed)`` in (12) give
    ``u = (Tfl(speed) + bup speed) / km``."""
    w = real_number("speed", speed)
    p = check_params(params)
    return float((friction_torque(w, p) + p.bup * w) / p.km)


class Staircase(NamedTuple):
    """A staircase input: ``u[k]`` held over ``[t[k], t[k] + dt)``.

    Attributes
    ----------
    t, u : ndarray, shape (N,)
        Sample times [s] (from 0) and voltages [V].
    speeds, levels : ndarray, shape (L,)
        Plateau speed [rad/s] each level is designed for, and its voltage [V].
    starts : ndarray of int, shape (L,)
        First sample of each level.
    """

    t: F64
    u: F64
    speeds: F64
    levels: F64
    starts: NDArray[np.int64]


def staircase(
    speeds: Sequence[float] | None = None,
    *,
    hold: float = 6.0,
    dt: float = 0.01,
    params: RotorParams | None = None,
    breakaway: float = BREAKAWAY_HOLD,
    negative: bool = False,
) -> Staircase:
    """The identification experiment: a staircase of constant voltages.

    Each level is the :func:`steady_voltage` of a plateau speed under ``params`` (the best
    model known before the experiment), held for ``hold`` seconds; the first level is held
    ``breakaway`` seconds longer (the string winds up from rest). The default speeds
    (:data:`DEFAULT_SPEEDS`) step down from 0.5 to 0.01 rad/s, up to 8.5 rad/s and back:
    steady slip on both sides of the Stribeck hump and stick-slip in between.

    Parameters
    ----------
    speeds : sequence of float, optional
        Plateau speeds [rad/s], non-zero, each needing at most ``u_max`` volts.
    hold : float, optional
        Hold time of a level [s] (> 0, at least 10 samples).
    dt : float, optional
        Sampling and control period [s].
    params : RotorParams, optional
        The model that sets the levels (Table I by default).
    breakaway : float, optional
        Extra hold of the first level [s] (>= 0).
    negative : bool, optional
        Repeat the staircase with negated voltages after the positive one.

    Raises
    ------
    ValueError
        Naming the argument: an empty or non-finite list of speeds, a zero speed, a speed
        beyond the amplifier limit ``u_max``, a hold shorter than 10 samples.
    """
    p = check_params(params)
    w = real_array("speeds", DEFAULT_SPEEDS if speeds is None else speeds).reshape(-1)
    if w.size == 0:
        raise ValueError("speeds must name at least one plateau speed")
    if np.any(w == 0.0):
        raise ValueError("speeds must be non-zero (a zero speed is no slip plateau)")
    dtf = real_number("dt", dt, positive=True)
    holdf = real_number("hold", hold, positive=True)
    extra = real_number("breakaway", breakaway, nonneg=True)
    n_hold = round(holdf / dtf)
    if n_hold < 10:
        raise ValueError(f"hold must be at least 10 samples of dt = {dtf}, got {holdf}")
    if not isinstance(negative, (bool, np.bool_)):
        raise ValueError(f"negative must be a bool, got {negative!r}")
    levels = np.array([steady_voltage(float(v), p) for v in w])
    over = np.flatnonzero(np.abs(levels) > p.u_max)
    if over.size:
        i = int(over[0])
        raise ValueError(
            f"speeds[{i}] = {w[i]} rad/s needs {levels[i]:.3f} V, beyond u_max = {p.u_max} V"
        )
    counts = np.full(w.size, n_hold)
    counts[0] += round(extra / dtf)
    if negative:
        w, levels, counts = np.append(w, -w), np.append(levels, -levels), np.tile(counts, 2)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)
    u = np.repeat(levels, counts)
    t = np.arange(u.size, dtype=np.float64) * dtf
    return Staircase(t, u, w, levels, starts)


class Recording(NamedTuple):
    """A recorded experiment (the columns of :mod:`rotor_gym.identify.data`) and the true
    states of the plant at the samples, ``states`` of shape (N, 3)."""

    t: F64
    u: F64
    theta_u: F64
    theta_l: F64
    states: F64


def record_experiment(
    u: ArrayLike,
    params: RotorParams | None = None,
    *,
    dt: float = 0.01,
    counts: int | None = ENCODER_COUNTS,
    noise_std: float = 0.0,
    x0: ArrayLike = (0.0, 0.0, 0.0),
    seed: int | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Recording:
    """Run the input ``u`` on a plant with parameters ``params`` and record its encoders.

    The plant is the env's: the exact event-driven stepper with ``u[k]`` held over each
    period, and the env's measurement (:func:`rotor_gym.task.observation` with
    ``observe_encoders``): incremental encoders counting whole increments,
    ``theta_q = q floor(theta/q)`` with ``q = 2 pi / counts``. The lower angle starts at 0,
    the upper one at the initial twist ``x0[0]``.

    Parameters
    ----------
    u : array_like, shape (N,)
        Input voltages [V]; the angles are recorded at the N instants ``k dt`` (the last
        voltage acts after the last sample).
    params : RotorParams, optional
        The plant (Table I by default): hidden from the identification.
    dt : float, optional
        Period [s].
    counts : int or None, optional
        Encoder counts per revolution (default :data:`ENCODER_COUNTS`); ``None``: exact
        angles.
    noise_std : float, optional
        Standard deviation of Gaussian noise added to each recorded angle [rad].
    x0 : array_like, shape (3,), optional
        Initial state ``(x1, x2, x3)``.
    seed : int, optional
        Seed of the noise.
    max_step : float, optional
        Largest sub-step of the stepper [s].

    Returns
    -------
    Recording

    Raises
    ------
    ValueError
        Naming the argument, for a bad value.
    RuntimeError
        If the stepper fails (see :class:`~rotor_gym.simulation.RotorStepper`).
    """
    uu = real_array("u", u)
    if uu.ndim != 1 or uu.size == 0:
        raise ValueError(f"u must be a non-empty one-dimensional array, got shape {uu.shape}")
    p = check_params(params)
    if counts is None:
        q = 0.0
    else:
        if isinstance(counts, bool) or not isinstance(counts, (int, np.integer)) or counts < 1:
            raise ValueError(f"counts must be an integer >= 1 or None, got {counts!r}")
        q = 2.0 * math.pi / int(counts)
    sigma = real_number("noise_std", noise_std, nonneg=True)
    x = real_array("x0", x0, (3,))
    task = RotorTask(params=p, dt=dt, quantization=q, observe_encoders=True, max_step=max_step)
    st = RotorStepper(p, task.max_step)
    check_substeps(task.dt, st.h_max)
    n = uu.size
    states = np.empty((n, 3))
    th_l = np.empty(n)
    a, b, c, angle = float(x[0]), float(x[1]), float(x[2]), 0.0
    for k in range(n):
        states[k] = (a, b, c)
        th_l[k] = angle
        if k < n - 1:
            a, b, c, d = st.step(a, b, c, float(uu[k]), task.dt)
            angle += d
    obs = observation(task, states[:, 0], th_l)
    theta_u, theta_l = obs[:, 1].copy(), obs[:, 2].copy()
    if sigma > 0.0:
        rng = np.random.default_rng(seed)
        theta_u += sigma * rng.standard_normal(n)
        theta_l += sigma * rng.standard_normal(n)
    t = np.arange(n, dtype=np.float64) * task.dt
    return Recording(t, uu, theta_u, theta_l, states)


class StickSlip(NamedTuple):
    """The stick-slip limit cycle of a constant input: mean ``period`` [s] between the
    starts of consecutive stick phases after the transient, over ``cycles`` cycles, and
    the stuck fraction of that time."""

    period: float
    cycles: int
    stuck_fraction: float


def stick_slip_period(
    params: RotorParams | None = None,
    u: float = 2.0,
    *,
    t_final: float = 60.0,
    t_transient: float = 20.0,
    dt: float = 1e-3,
) -> StickSlip:
    """The stick-slip period of the open loop with constant ``u`` from rest (the paper's
    experiment at 2 V), measured as the ``rotor-gym demo`` does: the mean time between
    slip-to-stick instants (``x3`` becomes exactly 0) after ``t_transient``, sampled at
    ``dt``.

    Raises
    ------
    ValueError
        Naming the argument for a bad value, or if the run after the transient has fewer
        than two stick phases (no stick-slip limit cycle at this input).
    """
    p = check_params(params)
    uf = real_number("u", u)
    tf = real_number("t_final", t_final, positive=True)
    t0 = real_number("t_transient", t_transient, nonneg=True)
    dtf = real_number("dt", dt, positive=True)
    if t0 >= tf:
        raise ValueError(f"t_transient = {t0} must be below t_final = {tf}")
    n = round(tf / dtf)
    st = RotorStepper(p)
    check_substeps(dtf, st.h_max)
    x3 = np.empty(n + 1)
    a, b, c = 0.0, 0.0, 0.0
    x3[0] = 0.0
    for k in range(n):
        a, b, c, _ = st.step(a, b, c, uf, dtf)
        x3[k + 1] = c
    tail = x3[round(t0 / dtf) :] == 0.0
    starts = np.flatnonzero(np.diff(tail.astype(np.int8)) == 1)
    if starts.size < 3:
        raise ValueError(
            f"no stick-slip limit cycle at u = {uf} V: {max(starts.size - 1, 0)} full cycles "
            f"between {t0} s and {tf} s"
        )
    period = float((starts[-1] - starts[0]) * dtf / (starts.size - 1))
    return StickSlip(period, int(starts.size - 1), float(tail.mean()))


def record_stick_slip_period(
    t: ArrayLike,
    theta_l: ArrayLike,
    *,
    t_transient: float = 0.0,
    min_stick: float = 0.1,
    tol: float = 0.0,
) -> StickSlip:
    """The stick-slip period measured on a record of the lower encoder (a rig's
    held-out run at constant input, to compare with :func:`stick_slip_period` of the
    fitted parameters).

    A stick phase is a run of at least ``min_stick`` seconds in which ``theta_l`` changes
    by at most ``tol`` between samples (0: not one encoder count), runs less than
    ``min_stick / 2`` apart joined (a disc breaking away slowly moves one count and stays
    still again); the period is the mean
    time between the starts of consecutive stick phases after ``t_transient``. A slowing
    disc shows its last count a little before it stops, the same in every cycle, so the
    period is not biased by the encoder resolution. An encoder cannot tell a stop from
    slip slower than one count per ``min_stick``: a limit cycle of slip alone whose
    slowest speed is below that reads as stick-slip too.

    Raises
    ------
    ValueError
        Naming the argument for a bad value, or with fewer than two full cycles.
    """
    tt = real_array("t", t)
    th = real_array("theta_l", theta_l)
    if tt.ndim != 1 or th.shape != tt.shape or tt.size < 3:
        raise ValueError(
            f"t and theta_l must be one-dimensional of equal length >= 3, got shapes "
            f"{tt.shape} and {th.shape}"
        )
    t0 = real_number("t_transient", t_transient, nonneg=True)
    ms = real_number("min_stick", min_stick, positive=True)
    tl = real_number("tol", tol, nonneg=True)
    still = np.abs(np.diff(th)) <= tl
    edges = np.diff(np.concatenate(([0], still.astype(np.int8), [0])))
    begin, end = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    # a count or two between still runs less than min_stick/2 apart is one phase: a disc
    # that breaks away slowly moves one count and stays still again
    gap = tt[begin[1:]] - tt[end[:-1]] < 0.5 * ms
    begin = np.delete(begin, np.flatnonzero(gap) + 1)
    end = np.delete(end, np.flatnonzero(gap))
    long = (tt[np.minimum(end, tt.size - 1)] - tt[begin]) >= ms
    starts = tt[begin[long]]
    starts = starts[starts >= t0]
    if starts.size < 3:
        raise ValueError(
            f"no stick-slip limit cycle in the record: {max(starts.size - 1, 0)} full cycles "
            f"of stick phases of at least {ms} s after {t0} s"
        )
    stuck = np.zeros(tt.size - 1, dtype=bool)
    for a, b in zip(begin[long], end[long], strict=True):
        stuck[a:b] = True
    after = tt[:-1] >= t0
    return StickSlip(
        float((starts[-1] - starts[0]) / (starts.size - 1)),
        int(starts.size - 1),
        float(stuck[after].mean()),
    )
