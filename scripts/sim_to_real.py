#!/usr/bin/env python
"""From a rig to a deployed controller, end to end, on a simulated "real" rotor.

Records the identification staircase on a plant with hidden friction parameters (Table I
with each field of (13) scaled by a factor in 1 +- spread), identifies the friction law,
builds the LQI, the SPR observer and the encoder observer on the fitted model, evaluates
them on the hidden plant, and compares with the same loop built on Table I. Agents given
with --load run the same way (their observer and feed-forward on the model). See
docs/sim_to_real.md.

Usage::

    python scripts/sim_to_real.py [--seed 0] [--spread 0.2] [--noise 0.0]
        [--policy lqi --policy lqi-encoders] [--load ppo-robust] [--jobs 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the loop; the exit status (2 for bad arguments)."""
    from agents.baselines import BUILTIN_POLICIES

    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="draws the hidden plant and noise")
    ap.add_argument("--spread", type=float, default=0.2, help="friction factors in 1 +- this")
    ap.add_argument("--noise", type=float, default=0.0, help="noise std on each angle [rad]")
    ap.add_argument("--policy", action="append", default=None, choices=BUILTIN_POLICIES,
                    help="built-in policies (default: lqi and lqi-encoders)")  # fmt: skip
    ap.add_argument("--load", action="append", default=[], metavar="AGENT",
                    help="a trained agent (shipped name or run folder); repeatable")  # fmt: skip
    ap.add_argument("--jobs", type=int, default=1, help="worker processes of the evaluation")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    from agents.sim_to_real import hidden_plant, sim_to_real

    try:
        hidden = hidden_plant(args.seed, args.spread)
    except ValueError as exc:
        print(f"sim_to_real: error: {exc}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    res = sim_to_real(
        hidden,
        policies=args.policy or ("lqi", "lqi-encoders"),
        agents=args.load,
        seed=args.seed,
        noise_std=args.noise,
        jobs=args.jobs,
        progress=None,
    )
    print(
        f"real plant: Table I with its friction fields scaled within +-{100 * args.spread:g} "
        f"% (seed {args.seed}); staircase record, 2000-count encoders, noise {args.noise} rad\n"
    )
    print(res.parameter_table())
    print(
        f"\nfriction curve Tfl(w), w in [0.01, 10] rad/s, largest error in % of the real "
        f"Tsl: fitted {100 * res.curve_error_fitted:.3f} %, Table I "
        f"{100 * res.curve_error_nominal:.3f} % (fit {res.fit_seconds:.0f} s)\n"
    )
    print(res.results_table())
    print(f"\n{time.perf_counter() - start:.0f} s in all")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res.as_dict(), indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
