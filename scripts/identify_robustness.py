#!/usr/bin/env python
"""How well and how fast ``fit_params`` identifies the friction law on simulated rigs.

For each seed, a hidden parameter set (Table I with every friction field of (13) scaled by
a factor drawn in ``1 +- spread``) runs the documented staircase (``staircase()``, 156 s
at 10 ms) with 2000-count encoders (and optional Gaussian noise on the angles); the fit
starts from Table I. Printed per seed: the largest error of the fitted curve ``Tfl(w)``
over ``w`` in [0.01, 10] rad/s in % of the true ``Tsl`` (required <= 3 %, goal 1 %), the
error of the stick-slip period of a held-out 60 s record at 2 V (1.5 or 3 V where 2 V does
not stick-slip; required <= 2 %), the residual, the evaluations, the fit's CPU and wall
time, and the fit's time as a multiple of one simulation of the record
(``record_experiment``) measured in the same run (machines and loads differ; the ratio
travels better than seconds).

Usage::

    python scripts/identify_robustness.py [--seeds 8] [--spread 0.25] [--noise 0.0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from rotor_gym import RotorParams
from rotor_gym.identify import (
    FRICTION_FIELDS,
    fit_params,
    record_experiment,
    record_stick_slip_period,
    staircase,
    stick_slip_period,
)


def hidden_params(seed: int, spread: float) -> RotorParams:
    """Table I with each friction field scaled by a factor in ``1 +- spread``."""
    rng = np.random.default_rng(seed)
    p = RotorParams()
    return p.replace(
        **{f: getattr(p, f) * (1.0 + rng.uniform(-spread, spread)) for f in FRICTION_FIELDS}
    )


def held_out_error(hidden: RotorParams, fitted: RotorParams) -> tuple[float, float]:
    """(voltage, relative period error) of the first of 2, 1.5, 3 V at which the hidden
    plant stick-slips, its period measured on its encoder record (nan: it stick-slips at
    none of them; inf: the fitted model does not stick-slip there)."""
    for u in (2.0, 1.5, 3.0):
        try:
            stick_slip_period(hidden, u)  # the plant truly sticks (a slip-only cycle
        except ValueError:  # can look like one on the encoder)
            continue
        rec = record_experiment(np.full(6000, u), hidden)
        true = record_stick_slip_period(rec.t, rec.theta_l, t_transient=20.0).period
        try:
            return u, abs(stick_slip_period(fitted, u).period / true - 1.0)
        except ValueError:  # the fitted model has no limit cycle there
            return u, float("inf")
    return float("nan"), float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--spread", type=float, default=0.25)
    ap.add_argument("--noise", type=float, default=0.0, help="noise std on each angle [rad]")
    args = ap.parse_args()
    u = staircase().u
    record_experiment(u[:100], RotorParams())  # compile / load the stepper first
    print(f"staircase: {u.size} samples ({u.size * 0.01:.0f} s), 2000-count encoders, "
          f"noise {args.noise} rad, friction fields +-{100 * args.spread:.0f} %")  # fmt: skip
    print("| seed | curve err [% Tsl] | held-out period err [%] (u) | rms [rad] | nfev "
          "| CPU [s] | wall [s] | fit / one simulation |")  # fmt: skip
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    rows = []
    for seed in range(args.seeds):
        hidden = hidden_params(seed, args.spread)
        w0 = time.perf_counter()
        rec = record_experiment(u, hidden, noise_std=args.noise, seed=seed)
        sim = time.perf_counter() - w0
        c0, w0 = time.process_time(), time.perf_counter()
        res = fit_params(rec.t, rec.u, rec.theta_u, rec.theta_l)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        volt, per = held_out_error(hidden, res.params)
        err = res.friction_error(hidden)
        rows.append((err, per, cpu, wall, wall / sim))
        line = (
            f"| {seed} | {100 * err:.4f} | {100 * per:.4f} ({volt:g} V) | {res.rms:.2e} "
            f"| {res.n_fev} | {cpu:.1f} | {wall:.1f} | {wall / sim:.0f} |"
        )
        print(line, flush=True)
    errs, pers, cpus, _, ratios = zip(*rows, strict=True)
    checked = [p for p in pers if not np.isnan(p)]
    worst = 100 * max(checked) if checked else float("nan")
    print(
        f"\nworst curve error {100 * max(errs):.4f} % of Tsl; worst held-out period error "
        f"{worst:.4f} % ({len(checked)} of {len(pers)} plants stick-slip); CPU per fit "
        f"median {statistics.median(cpus):.1f} s (max {max(cpus):.1f} s); fit / one "
        f"simulation of the record: median {statistics.median(ratios):.0f}"
    )


if __name__ == "__main__":
    main()
