"""Independent high-accuracy reference for the rotor (12)-(13), written for the tests.

Deliberately shares no code with ``rotor_gym``: the friction law is written in the
paper's exponential form, the model from the raw Table I numbers, and the integration is
scipy's DOP853 with terminal events at every stick/slip switch (tolerance 1e-12).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

TABLE_I = {
    "Ju": 0.4765, "km": 3.9950, "bup": 2.2247, "k_theta": 0.0727, "Jl": 0.0326,
    "Tsl": 0.1642, "T1": 0.0603, "T2": -0.2267, "w1": 5.7468, "w2": 0.2941, "bl": 0.0109,
}  # fmt: skip


def tfl_slip(v: float, direction: float, p: dict[str, float]) -> float:
    """(13) on the branch sign(x3) = direction, exponential form as printed."""
    a = direction * v  # = |v| on this branch
    # (exp capped at e^700: beyond it 2/(1+e^z) < 1e-304 is zero in double precision)
    hump = (
        p["Tsl"]
        + p["T1"] * (1.0 - 2.0 / (1.0 + math.exp(min(p["w1"] * a, 700.0))))
        + p["T2"] * (1.0 - 2.0 / (1.0 + math.exp(min(p["w2"] * a, 700.0))))
    )
    return hump * direction + p["bl"] * v


def reference_run(
    x0: np.ndarray,
    u: np.ndarray,
    dt: float,
    p: dict[str, float] | None = None,
    tol: float = 1e-12,
    torques: np.ndarray | None = None,
) -> np.ndarray:
    """States at the control instants for inputs ``u[k]`` held over each period.

    ``torques[k] = (T_upper, T_lower)`` [N m]: external torques on the two discs, held
    over period ``k`` (written into the equations of motion directly: the drive torque
    ``km u + T_upper`` and the torque ``k_theta x1 + T_lower`` that the lower disc's
    friction has to hold)."""
    p = dict(TABLE_I if p is None else p)
    x = np.array(x0, dtype=float)
    ext = np.zeros((len(u), 2)) if torques is None else np.asarray(torques, dtype=float)
    out = [x.copy()]
    for k, uk in enumerate(u):
        t, t_end = k * dt, (k + 1) * dt
        tq_u, tq_l = float(ext[k][0]), float(ext[k][1])
        # mode: 0 stick, +-1 slip direction; switching inside the period is explicit
        if x[2] != 0.0:
            mode = math.copysign(1.0, x[2])
        elif abs(p["k_theta"] * x[0] + tq_l) <= p["Tsl"]:
            mode = 0.0
        else:
            mode = math.copysign(1.0, p["k_theta"] * x[0] + tq_l)
        fresh = x[2] == 0.0 and mode != 0.0
        while t < t_end:
            if mode == 0.0:

                def f_stick(_t, z, uk=uk, tq_u=tq_u):
                    return [
                        z[1],
                        (p["km"] * uk + tq_u - p["k_theta"] * z[0] - p["bup"] * z[1]) / p["Ju"],
                        0.0,
                    ]

                def breakaway(_t, z, tq_l=tq_l):
                    return abs(p["k_theta"] * z[0] + tq_l) - p["Tsl"]

                breakaway.terminal, breakaway.direction = True, 1.0
                sol = solve_ivp(
                    f_stick, (t, t_end), x, "DOP853", rtol=tol, atol=tol, events=breakaway
                )
                if sol.t_events[0].size:
                    t, x = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
                    mode, fresh = math.copysign(1.0, p["k_theta"] * x[0] + tq_l), True
                else:
                    t, x = t_end, sol.y[:, -1].copy()
                x[2] = 0.0
                continue
            d = mode

            def f_slip(_t, z, d=d, uk=uk, tq_u=tq_u, tq_l=tq_l):
                return [
                    z[1] - z[2],
                    (p["km"] * uk + tq_u - p["k_theta"] * z[0] - p["bup"] * z[1]) / p["Ju"],
                    (p["k_theta"] * z[0] + tq_l - tfl_slip(z[2], d, p)) / p["Jl"],
                ]

            if fresh:  # leave zero speed without events (x3 ~ t^2 cannot return in 1 us)
                t_next = min(t + 1e-6, t_end)
                sol = solve_ivp(f_slip, (t, t_next), x, "DOP853", rtol=tol, atol=tol)
                t, x, fresh = t_next, sol.y[:, -1].copy(), False
                if d * x[2] <= 0.0:
                    x[2], mode = 0.0, 0.0
                continue

            def stop(_t, z):
                return z[2]

            stop.terminal, stop.direction = True, -d
            sol = solve_ivp(f_slip, (t, t_end), x, "DOP853", rtol=tol, atol=tol, events=stop)
            if sol.t_events[0].size:
                t, x = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
                x[2] = 0.0
                if abs(p["k_theta"] * x[0] + tq_l) <= p["Tsl"]:
                    mode = 0.0
                else:
                    mode, fresh = math.copysign(1.0, p["k_theta"] * x[0] + tq_l), True
            else:
                t, x = t_end, sol.y[:, -1].copy()
        out.append(x.copy())
    return np.array(out)
