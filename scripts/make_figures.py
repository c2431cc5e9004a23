"""The README's figure: the open loop's stick-slip cycle and the LQI on the SPR estimate.

Usage::

    python scripts/make_figures.py [--out docs/figures]

Runs the paper's start (``x(0) = 0``, ``x_hat(0) = (3, 3, 3)``, 20 s, ``dt = 0.01`` s,
scenario ``paper-w3.5`` of ``default-v1``) twice through the evaluation harness, the SPR
observer in the loop both times, seeing only ``y = x1``: once at the paper's constant
``u = 2 V`` (it stick-slips), once under the LQI baseline on the estimate (set-point
3.5 rad/s). Writes ``stick_slip_lqi.png`` (:func:`agents.plotting.plot_stick_slip_suppression`)
to ``--out``; the same inputs give the same figure (no random draws in these scenarios).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from agents import LQIController, evaluate
from agents.plotting import plot_stick_slip_suppression, save_figure
from rotor_gym import DEFAULT_PARAMS

#: The figure's file name inside ``--out`` (the README embeds ``docs/figures/<FIGURE>``).
FIGURE = "stick_slip_lqi.png"
SCENARIO = "paper-w3.5"
PAPER_VOLTAGE = 2.0  # [V], the paper's open-loop experiment
DPI = 100


def paper_voltage(obs: NDArray[np.float64]) -> NDArray[np.float32]:
    """The paper's open-loop input, ``u = 2 V`` (normalised action ``2 / u_max``)."""
    return np.array([PAPER_VOLTAGE / DEFAULT_PARAMS.u_max], dtype=np.float32)


def make_figure(out: Path) -> Path:
    """Run both scenarios and write the figure to ``out``; returns its path."""
    ol = evaluate(paper_voltage, "default-v1", scenarios=[SCENARIO], observation="x_hat",
                  name="open loop u = 2 V")  # fmt: skip
    cl = evaluate(LQIController(), "default-v1", scenarios=[SCENARIO], name="LQI on x_hat")
    fig = plot_stick_slip_suppression(ol[SCENARIO], cl[SCENARIO], controller="LQI on x̂")
    return save_figure(fig, Path(out) / FIGURE, dpi=DPI)


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--out`` (default ``docs/figures``)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("docs/figures"), help="output folder")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    path = make_figure(args.out)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
