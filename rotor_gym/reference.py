"""The high-accuracy reference integrator of the rotor (12)-(13), scipy DOP853 per mode.

Event driven like the fast stepper, but every smooth phase is integrated by ``solve_ivp``
(DOP853, tolerance 1e-12) with terminal events for stick -> slip (``|k_theta x1 + tl| =
Tsl``, ``tl`` an optional torque on the lower disc, ``tu`` one on the upper disc, both
written into (12)) and slip -> stop (``x3 = 0``). It is slow (milliseconds per control period): the
validation reference of :mod:`rotor_gym.simulation` and the env's ``integrator="accurate"``
mode. ``rotor_gym.simulation.simulate_reference`` and ``reference_step`` re-export it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from rotor_gym.friction import stribeck_coefficients
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = ["reference_step", "simulate_reference"]


def _reference_interval(
    x: NDArray[np.float64],
    u: float,
    t0: float,
    t1: float,
    p: RotorParams,
    rtol: float,
    atol: float,
    tu: float = 0.0,
    tl: float = 0.0,
) -> NDArray[np.float64]:
    """Event-driven high-accuracy integration over ``[t0, t1]`` with constant ``u`` and
    constant torques ``tu`` (upper disc), ``tl`` (lower disc) [N m] added to (12).

    The mode is read off the state once, at ``t0``; inside the interval every switch is
    an explicit transition, so round-off at a switching instant cannot re-trigger it.
    ``x`` is ``(x1, x2, x3, theta_l)``: the lower-disc angle is integrated alongside. The
    lower disc sticks while the torque on it, ``k_theta x1 + tl``, is within ``Tsl``.
    """
    x = x.astype(np.float64).copy()
    t = t0
    kt, tsl = p.k_theta, p.Tsl
    hump = stribeck_coefficients(p).hump
    drive = p.km * u + tu  # torque on the upper disc besides the string and bup
    if x[2] == 0.0 and abs(kt * x[0] + tl) <= tsl:
        mode = 0.0
    elif x[2] != 0.0:
        mode = math.copysign(1.0, x[2])
    else:
        mode = math.copysign(1.0, kt * x[0] + tl)
    lead_in = x[2] == 0.0 and mode != 0.0

    def stick_rhs(_t: float, z: NDArray[np.float64]) -> list[float]:
        return [z[1], (drive - kt * z[0] - p.bup * z[1]) / p.Ju]

    def stick_event(_t: float, z: NDArray[np.float64]) -> float:
        return abs(kt * z[0] + tl) - tsl

    stick_event.terminal = True  # type: ignore[attr-defined]
    stick_event.direction = 1.0  # type: ignore[attr-defined]

    for _ in range(10_000):
        if t >= t1:
            break
        if mode == 0.0:
            sol = solve_ivp(
                stick_rhs,
                (t, t1),
                x[:2],
                method="DOP853",
                rtol=rtol,
                atol=atol,
                events=stick_event,
            )
            if sol.status == 1 and sol.t_events[0].size:
                t = float(sol.t_events[0][0])
                x[:2] = sol.y_events[0][0]
                mode = math.copysign(1.0, kt * x[0] + tl)  # breakaway
                lead_in = True
            else:
                x[:2] = sol.y[:, -1]
                t = t1
            continue

        s = mode

        def slip_rhs(_t: float, z: NDArray[np.float64], s: float = s) -> list[float]:
            tf = hump(s * z[2]) * s  # (13) on the branch sign(x3) = s, less bl x3
            return [
                z[1] - z[2],
                (drive - kt * z[0] - p.bup * z[1]) / p.Ju,
                (kt * z[0] + tl - tf - p.bl * z[2]) / p.Jl,
                z[2],  # theta_l' = x3
            ]

        if lead_in:
            # Leaving x3 = 0: x3 grows like |k_theta x2| t^2 / (2 Jl), it cannot return to
            # zero within 1e-6 s; integrate that lead-in without events so that the
            # round-off of x3'(0) ~ 0 cannot trigger a spurious stop at the start.
            t_in = min(t + 1e-6, t1)
            sol = solve_ivp(slip_rhs, (t, t_in), x, method="DOP853", rtol=rtol, atol=atol)
            x = np.array(sol.y[:, -1], dtype=np.float64)
            t = t_in
            lead_in = False
            if s * x[2] <= 0.0:  # grazing: the static level was touched, not exceeded
                x[2] = 0.0
                mode = 0.0
            continue

        def slip_event(_t: float, z: NDArray[np.float64]) -> float:
            return z[2]

        slip_event.terminal = True  # type: ignore[attr-defined]
        slip_event.direction = -s  # type: ignore[attr-defined]
        sol = solve_ivp(
            slip_rhs, (t, t1), x, method="DOP853", rtol=rtol, atol=atol, events=slip_event
        )
        if sol.status == 1 and sol.t_events[0].size:
            t = float(sol.t_events[0][0])
            x = np.array(sol.y_events[0][0], dtype=np.float64)
            x[2] = 0.0
            if abs(kt * x[0] + tl) <= tsl:
                mode = 0.0  # stick
            else:
                mode = math.copysign(1.0, kt * x[0] + tl)  # reversal through zero speed
                lead_in = True
        else:
            x = np.array(sol.y[:, -1], dtype=np.float64)
            t = t1
    return x


def reference_step(
    state: ArrayLike,
    u: float,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    rtol: float = 1e-12,
    atol: float = 1e-13,
    torques: tuple[float, float] = (0.0, 0.0),
) -> tuple[NDArray[np.float64], float]:
    """One control period of :func:`simulate_reference`: the state after ``dt`` and the
    increment of the lower-disc angle ``theta_l`` (integrated with the state);
    ``torques`` = ``(tu, tl)`` [N m] on the upper and lower disc over the period."""
    x = np.zeros(4)
    x[:3] = np.asarray(state, dtype=np.float64).reshape(3)
    tu, tl = (float(v) for v in torques)
    x = _reference_interval(x, float(u), 0.0, float(dt), params, rtol, atol, tu, tl)
    return x[:3].copy(), float(x[3])


def simulate_reference(
    x0: ArrayLike,
    u: ArrayLike,
    dt: float,
    params: RotorParams = DEFAULT_PARAMS,
    rtol: float = 1e-12,
    atol: float = 1e-13,
    torques: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """High-accuracy event-driven reference: ``solve_ivp`` (DOP853) per mode with terminal
    events for stick -> slip (``|k_theta x1 + tl| = Tsl``) and slip -> stop (``x3 = 0``).

    ``u`` holds one input per control period (zero-order hold), ``torques`` (optional,
    shape ``(len(u), 2)``) the torques ``(tu, tl)`` [N m] on the upper and lower disc per
    period. Returns the states at the control instants, shape ``(len(u) + 1, 3)``. Slow
    (milliseconds per period); for validation, and the env's ``integrator="accurate"``
    mode (:func:`reference_step`).
    """
    x = np.zeros(4)
    x[:3] = np.asarray(x0, dtype=np.float64).reshape(3)
    uu = np.asarray(u, dtype=np.float64).reshape(-1)
    d = np.zeros((uu.size, 2)) if torques is None else np.asarray(torques, dtype=np.float64)
    d = d.reshape(uu.size, 2)
    out = np.empty((uu.size + 1, 3))
    out[0] = x[:3]
    for i, ui in enumerate(uu):
        tu, tl = float(d[i, 0]), float(d[i, 1])
        x = _reference_interval(x, float(ui), i * dt, (i + 1) * dt, params, rtol, atol, tu, tl)
        out[i + 1] = x[:3]
    return out
