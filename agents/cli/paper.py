"""``rotor-gym reproduce-paper``: the simulation of section V of Juloski et al.

The rotor runs open loop at u = 2 V from rest for 20 s (RotorFriction-v0, exact
event-driven simulation, dt = 0.01 s). The SPR observer, designed by the LMI for the
paper's parameters (Table I), starts from the wrong estimate (3, 3, 3) and sees only u
and the twist angle y = x1. Writes Figure 4 (the friction law), Figure 5 (states and
estimates), Figure 6 (estimation error and its bound) and summary.json (the design, its
certificate and the paper's printed values) to --out. Needs the [plots] extra.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agents.cli._common import CommandError, describe, positive_float, positive_int
from rotor_gym import RotorParams, friction_torque, loop_transform, stribeck_min_slope
from rotor_gym.extras import requires_extra

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from agents.progress import ProgressBar

HELP = "Figures 4, 5, 6 of the paper and a JSON summary (observer, LMI design, bounds)"
DESCRIPTION = describe(__doc__)
EPILOG = """examples:
  rotor-gym reproduce-paper                        # into results/paper/
  rotor-gym reproduce-paper --method euler --substeps 2 --out /tmp/paper-euler
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``reproduce-paper``."""
    p.add_argument(
        "--out", type=Path, default=Path("results/paper"), metavar="DIR", help="output folder"
    )
    p.add_argument(
        "--substeps",
        type=positive_int,
        default=10,
        metavar="N",
        help="observer sub-steps per control period",
    )
    p.add_argument(
        "--method",
        choices=["midpoint", "euler"],
        default="midpoint",
        help="implicit rule of the observer: midpoint (the paper's (10)) or euler (implicit "
        "Euler)",
    )
    p.add_argument(
        "--t-final",
        type=positive_float,
        default=20.0,
        metavar="SECONDS",
        help="simulated time, more than 10",
    )
    p.add_argument(
        "--dt", type=positive_float, default=0.01, metavar="SECONDS", help="control period"
    )


def _figure(figsize: tuple[float, float]) -> Figure:
    """A matplotlib figure (Agg, no pyplot state); matplotlib imported on first use."""
    with requires_extra("rotor-gym reproduce-paper"):
        from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _save(fig: Figure, path: Path) -> None:
    from agents.plotting import save_figure

    save_figure(fig, path, dpi=150)


def simulate_paper_run(substeps: int, method: str, t_final: float, dt: float) -> dict[str, Any]:
    """Run the paper's experiment through the wrapper; return times, states, estimates."""
    import gymnasium as gym

    import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
    from observers import ObserverWrapper

    env = ObserverWrapper(
        gym.make("RotorFriction-v0", dt=dt, horizon=t_final),
        x0_hat=(3.0, 3.0, 3.0),
        substeps=substeps,
        method=method,  # type: ignore[arg-type]
    )
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0]})
    X, Xh = [info["state"]], [obs]
    u_max = float(env.unwrapped.u_max)  # type: ignore[attr-defined]
    action = np.array([2.0 / u_max], dtype=np.float32)  # u = 2 V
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
    """Fig. 4: the friction law (13) and its loop transformation by ``m``."""
    w = np.linspace(-15.0, 15.0, 3001)
    w = w[w != 0.0]
    fig = _figure((6, 4))
    ax = fig.subplots()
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
    ax.plot(
        [s.omega],
        [float(friction_torque(s.omega, params))],
        "C3o",
        label=f"min slope {s.slope:.5f}",
    )
    ax.set_xlabel(r"$\omega = \dot\theta_l$ [rad/s]")
    ax.set_ylabel("friction torque [Nm]")
    ax.set_title("Fig. 4: friction at the lower disc (set-valued at 0)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def figure5(t: NDArray, X: NDArray, Xh: NDArray, path: Path) -> None:
    """Fig. 5: states and their estimates."""
    fig = _figure((7, 7))
    axes = fig.subplots(3, 1, sharex=True)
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
    _save(fig, path)


def figure6(t: NDArray, err: NDArray, bounds: dict[str, NDArray], path: Path) -> None:
    """Fig. 6: the estimation error and the bounds of Theorem III.4."""
    fig = _figure((7, 4))
    ax = fig.subplots()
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
    _save(fig, path)


def _first_violation(t: NDArray, err: NDArray, bound: NDArray) -> float | None:
    bad = err > bound
    return float(t[np.argmax(bad)]) if np.any(bad) else None


def run(args: argparse.Namespace) -> int:
    """Run ``reproduce-paper``; returns the exit status."""
    from agents.progress import progress

    if args.t_final < 10.0 + args.dt:  # the summary's window is 10-20 s
        raise CommandError(
            f"--t-final must be more than 10 s (the summary measures the error over "
            f"10-20 s), got {args.t_final:g}"
        )
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    params = RotorParams()
    m = loop_transform(params)
    with progress(4, "reproduce-paper: LMI design and run", unit="stage") as bar:
        r = simulate_paper_run(args.substeps, args.method, args.t_final, args.dt)
        bar.update()
        summary = _figures_and_summary(args, params, m, r, bar)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    res = summary["result"]
    print(
        f"median |e| (10-20 s) = {res['median_err_10_20s']:.3e}, "
        f"max = {res['max_err_10_20s']:.3e}, "
        f"bound held at every sample: {res['bound_eigenvalue_held_every_sample']}; "
        f"wrote {out}"
    )
    return 0


def _figures_and_summary(
    args: argparse.Namespace, params: RotorParams, m: float, r: dict[str, Any], bar: ProgressBar
) -> dict[str, Any]:
    """Figures 4-6 into ``args.out`` (one ``bar`` step each) and the summary of run ``r``."""
    from observers import error_bound, paper_consistency, printed_bound_8

    out: Path = args.out
    t, X, Xh, d = r["t"], r["X"], r["Xh"], r["design"]
    err = np.linalg.norm(X - Xh, axis=1)
    e0 = X[0] - Xh[0]
    bounds = {
        "eigenvalue": np.asarray(error_bound(t, e0, d.P, d.Q, rate="eigenvalue")),
        "generalized": np.asarray(error_bound(t, e0, d.P, d.Q, rate="generalized")),
        "printed (8)": np.asarray(printed_bound_8(t, e0, d.P, d.Q)),
    }
    bar.describe("reproduce-paper: figures")
    figure4(params, m, out / "fig4_friction.png")
    bar.update()
    figure5(t, X, Xh, out / "fig5_states.png")
    bar.update()
    figure6(t, err, bounds, out / "fig6_error.png")
    bar.update()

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
    return summary
