"""The friction-curve figure of an identification: fitted law (13) against the initial
(Table I) one and the steady-state points (needs the ``[plots]`` extra)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rotor_gym.extras import requires_extra
from rotor_gym.friction import friction_torque
from rotor_gym.identify.fit import IdentificationResult
from rotor_gym.params import RotorParams

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["friction_figure", "save_friction_plot"]

#: Speed range of the figure [rad/s] (the range the identification is specified on).
SPEED_RANGE = (0.01, 10.0)


def friction_figure(result: IdentificationResult, true: RotorParams | None = None) -> Figure:
    """``Tfl(w)`` of the fit, of ``result.initial`` and (for a simulated experiment) of the
    ``true`` parameters, with the steady-state points, on a linear and a log speed axis."""
    with requires_extra("the friction-curve plot"):
        from matplotlib.figure import Figure

    w = np.geomspace(*SPEED_RANGE, 400)
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    curves = [
        (result.params, "fitted", "C0", "-"),
        (result.initial, "initial (Table I)", "C7", "--"),
    ]
    if true is not None:
        curves.append((true, "true", "k", ":"))
    pts = result.points
    for ax, scale in zip(axes, ("linear", "log"), strict=True):
        for params, label, color, style in curves:
            ax.plot(w, friction_torque(w, params), style, color=color, label=label, lw=1.6)
        if len(pts):
            ax.plot(np.abs(pts.speed), np.abs(pts.torque), "o", color="C3", ms=4,
                    label="steady-state points")  # fmt: skip
        ax.set_xscale(scale)
        ax.set_xlabel("lower-disc speed w [rad/s]")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("friction torque Tfl(w) [Nm]")
    axes[0].legend(loc="best", fontsize=8)
    err = result.friction_error(true) if true is not None else None
    title = f"Identified friction law (13): rms {result.rms:.2e} rad"
    if err is not None:
        title += f", max |fit - true| = {100 * err:.3g} % of Tsl on [0.01, 10] rad/s"
    fig.suptitle(title, fontsize=10)
    return fig


def save_friction_plot(
    result: IdentificationResult, path: str | os.PathLike[str], true: RotorParams | None = None
) -> Path:
    """Write :func:`friction_figure` as PNG to ``path`` (written whole or not at all)."""
    with requires_extra("the friction-curve plot"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = friction_figure(result, true)
    FigureCanvasAgg(fig)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
