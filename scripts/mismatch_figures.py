"""Estimation under model mismatch: the SPR observer on ``y`` against the encoder observer.

Usage::

    python scripts/mismatch_figures.py [--out results/mismatch] [--no-closed-loop]

Open loop, the paper's experiment (u = 2 V from x(0) = 0, x^(0) = (3, 3, 3), 20 s,
``dt = 0.01`` s), for the nominal plant and for friction +10 % (``Tsl``, ``T1``, ``T2``):
both observers are built on Table I. Figures in the style of the paper's Fig. 5
(``states_<case>.png``: true and estimated states, SPR left, encoder observer right) and
Fig. 6 (``error.png``: ``|e(t)|`` on a log scale). Closed loop: the LQI baseline of
:mod:`agents.baselines` on either estimate, set-point 3.5 rad/s from rest, under the
plant mismatches (friction +-10 %, ``Jl`` +10 %, ``km`` -5 % and
combinations, with and without 2000-count encoders), through the evaluation harness
``agents.evaluation.run_scenario`` (tracking RMS and stuck fraction over t >= 10 s).
Writes ``summary.json`` and ``closed_loop.md`` beside the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from numpy.typing import NDArray

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from observers.rotor.encoders import EncoderObserver
from observers.rotor.spr_estimator import SPREstimator
from rotor_gym import RotorParams
from rotor_gym.envs.rotor_friction import RotorFrictionEnv

TABLE_I = RotorParams()
Q2000 = 2.0 * math.pi / 2000.0
FRICTION = ("Tsl", "T1", "T2")

#: Open-loop cases: name -> multiplicative factors of the plant parameters.
OPEN_LOOP: dict[str, dict[str, float]] = {
    "nominal": {},
    "friction+10%": dict.fromkeys(FRICTION, 1.1),
}

#: Closed-loop mismatch scenarios (none of them is in default-v1) -> (plant_scale, q).
CLOSED_LOOP: dict[str, tuple[dict[str, float], float]] = {
    "friction+10%": (dict.fromkeys(FRICTION, 1.1), 0.0),
    "friction-10%": (dict.fromkeys(FRICTION, 0.9), 0.0),
    "Jl+10%": ({"Jl": 1.1}, 0.0),
    "km-5%": ({"km": 0.95}, 0.0),
    "friction+10%,km-5%": ({**dict.fromkeys(FRICTION, 1.1), "km": 0.95}, 0.0),
    "friction-10%,Jl+10%,km-5%": ({**dict.fromkeys(FRICTION, 0.9), "Jl": 1.1, "km": 0.95}, 0.0),
    "friction+10%,Jl+10%,km-5%": ({**dict.fromkeys(FRICTION, 1.1), "Jl": 1.1, "km": 0.95}, 0.0),
    "friction+10%,quant-2000": (dict.fromkeys(FRICTION, 1.1), Q2000),
    "friction-10%,Jl+10%,km-5%,quant-2000": (
        {**dict.fromkeys(FRICTION, 0.9), "Jl": 1.1, "km": 0.95},
        Q2000,
    ),
}


def scaled(scale: dict[str, float]) -> RotorParams:
    """Table I with the given parameters multiplied by their factors."""
    return replace(TABLE_I, **{k: v * getattr(TABLE_I, k) for k, v in scale.items()})


def open_loop(plant: RotorParams, t_final: float = 20.0, dt: float = 0.01) -> dict[str, Any]:
    """The paper's experiment with both observers fed from one plant run."""
    env = RotorFrictionEnv(params=plant, dt=dt, horizon=t_final, observe_encoders=True)
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0]})
    spr, enc = SPREstimator(TABLE_I, dt), EncoderObserver(TABLE_I, dt)
    x0h = [3.0, 3.0, 3.0]
    X, S, E = [info["state"]], [spr.reset(x0h, obs[:1])], [enc.reset(x0h, obs)]
    D = [enc.disturbance]
    action = np.array([0.4], dtype=np.float32)  # u = 2 V
    for _ in range(round(t_final / dt)):
        obs, _, _, _, info = env.step(action)
        X.append(info["state"])
        S.append(spr.update(info["u"], obs[:1]))
        E.append(enc.update(info["u"], obs))
        D.append(enc.disturbance)
    t = np.arange(len(X)) * dt
    return {"t": t, "X": np.array(X), "spr": np.array(S), "enc": np.array(E), "d": np.array(D)}


def residual(t: NDArray[np.float64], X: NDArray[np.float64], Xh: NDArray[np.float64]) -> float:
    """Median of ``|e|`` over the last half (the ablation's steady residual)."""
    err = np.linalg.norm(X - Xh, axis=1)
    return float(np.median(err[t >= 0.5 * t[-1]]))


def plot_states(run: dict[str, Any], title: str, path: Path) -> None:
    """Fig. 5 style: true (solid) and estimated (dashed) states, SPR left, encoders right."""
    fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    labels = ("x1 [rad]", "x2 [rad/s]", "x3 [rad/s]")
    for col, (key, name) in enumerate((("spr", "SPR observer (y)"), ("enc", "encoder observer"))):
        for i in range(3):
            ax = axes[i, col]
            ax.plot(run["t"], run["X"][:, i], "k", lw=1.2, label="true")
            ax.plot(run["t"], run[key][:, i], "r--", lw=1.0, label="estimate")
            ax.set_ylabel(labels[i])
            ax.grid(alpha=0.3)
        axes[0, col].set_title(name)
        axes[2, col].set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_errors(runs: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 6 style: ``|e(t)|`` of both observers, log scale, one panel per case."""
    fig, axes = plt.subplots(1, len(runs), figsize=(11, 4), sharey=True)
    for ax, (case, run) in zip(np.atleast_1d(axes), runs.items(), strict=True):
        for key, name, style in (("spr", "SPR (y)", "b"), ("enc", "encoders", "r")):
            err = np.linalg.norm(run["X"] - run[key], axis=1)
            ax.semilogy(run["t"], np.maximum(err, 1e-12), style, lw=1.0, label=name)
        ax.set_title(case)
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3, which="both")
    np.atleast_1d(axes)[0].set_ylabel("|x - x^|")
    np.atleast_1d(axes)[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def closed_loop(name: str, scale: dict[str, float], quantization: float) -> dict[str, Any]:
    """LQI on the SPR estimate and on the encoder estimate for one mismatch scenario."""
    from agents.baselines import LQIController
    from agents.evaluation import run_scenario
    from agents.scenarios import Scenario

    sc = Scenario(name=name, omega_ref=3.5, plant_scale=scale, quantization=quantization)
    out: dict[str, Any] = {"plant_scale": scale, "quantization": quantization}
    for key, env_kw, obs_kw in (
        ("spr", {}, {}),
        ("encoders", {"observe_encoders": True}, {"measurement": "encoders"}),
    ):
        res = run_scenario(
            LQIController(), sc, observation="x_hat", env_kwargs=env_kw, observer_kwargs=obs_kw
        )
        out[key] = {
            "tracking_rms": res.metrics["tracking_rms"],
            "stuck_fraction": res.metrics["stuck_fraction"],
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/mismatch"))
    ap.add_argument("--no-closed-loop", action="store_true", help="open-loop figures only")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runs = {case: open_loop(scaled(scale)) for case, scale in OPEN_LOOP.items()}
    summary: dict[str, Any] = {"open_loop": {}, "closed_loop": {}}
    for case, run in runs.items():
        plot_states(
            run, f"u = 2 V, plant: {case}, observers on Table I", args.out / f"states_{case}.png"
        )
        summary["open_loop"][case] = {
            "residual_spr": residual(run["t"], run["X"], run["spr"]),
            "residual_encoders": residual(run["t"], run["X"], run["enc"]),
            "torques_final": run["d"][-1].tolist(),
        }
    plot_errors(runs, args.out / "error.png")
    lines = [
        "| plant mismatch | LQI on SPR: RMS [rad/s] | stuck [%] "
        "| LQI on encoders: RMS [rad/s] | stuck [%] |",
        "|---|---:|---:|---:|---:|",
    ]
    if not args.no_closed_loop:
        for name, (scale, q) in CLOSED_LOOP.items():
            r = closed_loop(name, scale, q)
            summary["closed_loop"][name] = r
            s, e = r["spr"], r["encoders"]
            lines.append(
                f"| {name} | {s['tracking_rms']:.3g} | {100 * s['stuck_fraction']:.1f} "
                f"| {e['tracking_rms']:.3g} | {100 * e['stuck_fraction']:.1f} |"
            )
        (args.out / "closed_loop.md").write_text("\n".join(lines) + "\n")
    summary["wall_s"] = time.perf_counter() - t0
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary["open_loop"], indent=2))
    if not args.no_closed_loop:
        print("\n".join(lines))
    print(f"wrote {args.out} in {summary['wall_s']:.1f} s")


if __name__ == "__main__":
    main()
