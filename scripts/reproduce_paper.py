"""Reproduce the simulation of Juloski et al. (section V): Figures 4, 5, 6 and a JSON summary.

Usage::

    python scripts/reproduce_paper.py [--out results/paper] [--substeps 10]

The plant is ``RotorFriction-v0`` (exact event-driven simulation) at ``dt = 0.01`` s with
``u = 2`` V (action 0.4) from ``x(0) = 0``; the observer is ``ObserverWrapper`` with the
LMI gains for Table I, started at ``x^(0) = (3, 3, 3)``, and sees only ``u`` and ``y = x1``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import matplotlib
import numpy as np
from numpy.typing import NDArray

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from observers import ObserverWrapper, error_bound, paper_consistency, printed_bound_8
from rotor_gym import (
    RotorParams,
    friction_torque,
    loop_transform,
    stribeck_min_slope,
)


def run(substeps: int, method: str, t_final: float, dt: float) -> dict[str, Any]:
    """Run the paper's experiment through the wrapper; return times, states, estimates."""
    env = ObserverWrapper(
        gym.make("RotorFriction-v0", dt=dt, horizon=t_final),
        x0_hat=(3.0, 3.0, 3.0),
        substeps=substeps,
        method=method,  # type: ignore[arg-type]
    )
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0]})
    X, Xh = [info["state"]], [obs]
    action = np.array([2.0 / env.unwrapped.u_max], dtype=np.float32)  # u = 2 V
    n = round(t_final / dt)
    t0 = time.perf_counter()
    for _ in range(n):
        obs, _, _, _, info = env.step(action)
        X.append(info["state"])
        Xh.append(obs)
    wall = time.perf_counter() - t0
    assert env.design is not None
    return {
        "t": np.arange(n + 1) * dt,
        "X": np.array(X),
        "Xh": np.array(Xh),
        "design": env.design,
        "wall_s": wall,
    }


def figure4(params: RotorParams, m: float, path: Path) -> None:
    w = np.linspace(-15.0, 15.0, 3001)
    w = w[w != 0.0]
    fig, ax = plt.subplots(figsize=(6, 4))
    for sign in (-1, 1):
        ws = w[np.sign(w) == sign]
        ax.plot(ws, friction_torque(ws, params), "k", label="$T_{fl}$ (13)" if sign > 0 else None)
        ax.plot(
            ws,
            np.asarray(friction_torque(ws, params)) - m * ws,
            "C0--",
            label=f"$\\tilde T_{{fl}} = T_{{fl}} - m\\omega$, m = {m:.5f}" if sign > 0 else None,
        )
    ax.plot([0, 0], [-params.Tsl, params.Tsl], "k", lw=2)
    s = stribeck_min_slope(params)
    ax.plot([s.omega], [friction_torque(s.omega, params)], "C3o", label=f"min slope {s.slope:.5f}")
    ax.set_xlabel(r"$\omega = \dot\theta_l$ [rad/s]")
    ax.set_ylabel("friction torque [Nm]")
    ax.set_title("Fig. 4: friction at the lower disc (set-valued at 0)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def figure5(t: NDArray, X: NDArray, Xh: NDArray, path: Path) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = [r"$x_1$ [rad]", r"$x_2$ [rad/s]", r"$x_3$ [rad/s]"]
    for i, ax in enumerate(axes):
        ax.plot(t, X[:, i], "k", lw=1.2, label="system")
        ax.plot(t, Xh[:, i], "C1--", lw=1.2, label="observer")
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Fig. 5: simulated responses, u = 2 V, x(0) = 0, x^(0) = (3, 3, 3)")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def figure6(t: NDArray, err: NDArray, bounds: dict[str, NDArray], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(t, err, "k", lw=1.0, label=r"$\|e(t)\|$")
    styles = {"eigenvalue": "C0--", "generalized": "C2:", "printed (8)": "C3-."}
    for name, b in bounds.items():
        ax.semilogy(t, b, styles[name], lw=1.2, label=f"bound: {name}")
    ax.set_ylim(max(1e-12, 0.1 * err[err > 0].min()), 10 * max(b[0] for b in bounds.values()))
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|e\|$")
    ax.set_title("Fig. 6: estimation error and the bound of Theorem III.4")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def _first_violation(t: NDArray, err: NDArray, bound: NDArray) -> float | None:
    bad = err > bound
    return float(t[np.argmax(bad)]) if np.any(bad) else None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/paper"))
    ap.add_argument("--substeps", type=int, default=10)
    ap.add_argument("--method", choices=["midpoint", "euler"], default="midpoint")
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=0.01)
    args = ap.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    params = RotorParams()
    m = loop_transform(params)
    r = run(args.substeps, args.method, args.t_final, args.dt)
    t, X, Xh, d = r["t"], r["X"], r["Xh"], r["design"]
    err = np.linalg.norm(X - Xh, axis=1)
    e0 = X[0] - Xh[0]
    bounds = {
        "eigenvalue": np.asarray(error_bound(t, e0, d.P, d.Q, rate="eigenvalue")),
        "generalized": np.asarray(error_bound(t, e0, d.P, d.Q, rate="generalized")),
        "printed (8)": np.asarray(printed_bound_8(t, e0, d.P, d.Q)),
    }
    figure4(params, m, out / "fig4_friction.png")
    figure5(t, X, Xh, out / "fig5_states.png")
    figure6(t, err, bounds, out / "fig6_error.png")

    late = (t >= 10.0) & (t <= 20.0)
    pc = paper_consistency(params)
    summary: dict[str, Any] = {
        "setup": {
            "dt": args.dt,
            "t_final": args.t_final,
            "u_V": 2.0,
            "x0": X[0].tolist(),
            "x0_hat": Xh[0].tolist(),
            "substeps": args.substeps,
            "method": args.method,
            "y_interp": "cubic",
            "observer_inputs": "u and y = x1 samples only",
        },
        "m": {
            "computed": m,
            "paper": pc.m_paper,
            "min_slope_at_rad_s": stribeck_min_slope().omega,
        },
        "lmi_design": {
            "L": d.L.ravel().tolist(),
            "K": float(d.K[0, 0]),
            "P": d.P.tolist(),
            "Q": d.Q.tolist(),
            "decay_rate_norm_e": d.decay_rate,
            "max_rate": d.max_rate,
            "target_rate": d.target_rate,
            "eigenvalue_rate_norm_e_squared": d.eigenvalue_rate,
            "condition_number_P": d.condition_number,
            "equality_residual": d.report.equality_residual,
            "solver": d.solver,
        },
        "paper": {
            "decay_rate_norm_e_printed_PQ": pc.paper_rate_rounded,
            "eigenvalue_rate_printed_PQ": pc.paper_eigenvalue_rate_rounded,
            "decay_rate_paper_gains_resolved_P": None
            if pc.resolved is None
            else pc.resolved.decay_rate,
            "GtP_printed": pc.GtP.tolist(),
            "H_minus_KC_printed": pc.H_minus_KC.tolist(),
            "equality_residual_printed": pc.rounded.equality_residual,
            "eig_P_printed": pc.rounded.eig_P.tolist(),
            "eig_Q_recomputed": pc.rounded.eig_Q.tolist(),
            "Q_printed_vs_recomputed_frobenius": pc.rounded.lyapunov_residual,
            "lyapunov_P_equality_residual_m_paper": pc.lyapunov_equality_residual,
            "lyapunov_P_equality_residual_m_computed": pc.lyapunov_equality_residual_computed_m,
        },
        "result": {
            "median_err_10_20s": float(np.median(err[late])),
            "max_err_10_20s": float(np.max(err[late])),
            "stick_fraction": float(np.mean(X[:, 2] == 0.0)),
            "bound_eigenvalue_held_every_sample": bool(np.all(err <= bounds["eigenvalue"])),
            "bound_generalized_first_violation_s": _first_violation(t, err, bounds["generalized"]),
            "printed_8_first_violation_s": _first_violation(t, err, bounds["printed (8)"]),
            "observer_wall_s": r["wall_s"],
        },
        "figures": ["fig4_friction.png", "fig5_states.png", "fig6_error.png"],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    res = summary["result"]
    print(
        f"median |e| (10-20 s) = {res['median_err_10_20s']:.3e}, "
        f"max = {res['max_err_10_20s']:.3e}, "
        f"bound held at every sample: {res['bound_eigenvalue_held_every_sample']}; "
        f"wrote {out}"
    )
    return summary


if __name__ == "__main__":
    main()
