"""Identify the friction law (13) from a recorded staircase experiment.

A "real" rig is simulated with hidden parameters (Table I with the friction fields
changed): a staircase of constant voltages runs on it, its 2000-count encoders are
recorded to a CSV file, and ``fit_params`` recovers the law from the file alone. Prints
the fitted table and the curve error, writes the friction-curve plot (if matplotlib is
installed). Runs in a few seconds::

    python examples/identify_from_csv.py [OUTPUT_FOLDER]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from rotor_gym import RotorParams
from rotor_gym.identify import (
    fit_params,
    read_csv,
    record_experiment,
    staircase,
    stick_slip_period,
    write_csv,
)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    # the rig: its friction differs from Table I by up to 20 % (the fit never sees this)
    hidden = RotorParams().replace(Tsl=0.19, T1=0.05, T2=-0.25, w1=6.5, w2=0.25, bl=0.012)

    # 1. the experiment: the documented staircase (4 s per level), recorded to CSV
    steps = staircase(hold=4.0)
    rec = record_experiment(steps.u, hidden, counts=2000)
    csv = write_csv(out / "staircase.csv", rec.t, rec.u, rec.theta_u, rec.theta_l,
                    comment="simulated rig, 2000-count encoders")  # fmt: skip
    print(f"recorded {rec.t.size} samples ({rec.t[-1]:.0f} s) to {csv}")

    # 2. identification from the file alone (Table I is the start)
    t0 = time.perf_counter()
    result = fit_params(*read_csv(csv))
    print(f"fitted in {time.perf_counter() - t0:.1f} s: {result.message}")
    print(result.table())

    # 3. checks: the curve against the hidden one, and a held-out stick-slip run at 2 V
    err = result.friction_error(hidden)
    true_period = stick_slip_period(hidden, 2.0).period
    fit_period = stick_slip_period(result.params, 2.0).period
    print(f"max |Tfl_fit - Tfl_true| on [0.01, 10] rad/s: {100 * err:.3f} % of Tsl")
    print(f"stick-slip period at 2 V: fitted {fit_period:.3f} s, true {true_period:.3f} s")

    try:
        from rotor_gym.identify import save_friction_plot

        print(f"plot: {save_friction_plot(result, out / 'friction.png', true=hidden)}")
    except ImportError as exc:  # the [plots] extra is not installed
        print(f"no plot ({exc})")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="identify-")))
