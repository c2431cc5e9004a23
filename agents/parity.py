"""Parity with the LQI: the target a learned controller is trained to and judged by.

A controller is *at parity* on a suite when it is stick-slip free in every scenario
(``n_stick_slip_free == n_scenarios``: no scenario with a stuck interval after the
transient) and its mean tracking RMS is at most ``ratio`` times the LQI's
(:class:`agents.baselines.LQIController`) on the same suite, with the same estimator in
the loop (the LQI acts on the SPR estimate by default, on the estimator named by
``observer_kwargs`` otherwise). :func:`parity_target` measures the LQI once per
``(suite, estimator)`` and process; :meth:`ParityTarget.check` judges an aggregate of
:func:`agents.evaluate`. Training stops on it (:class:`agents.callbacks.ParityCallback`)
on the validation suite ``parity-v1``, whose scenarios are of the same kinds as
``default-v1``'s at other set-points and seeds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PARITY_RATIO", "PARITY_SUITE", "ParityTarget", "parity_target"]

#: Mean tracking RMS allowed, relative to the LQI's on the same suite and estimate.
PARITY_RATIO = 1.05
#: The suite of the quick evaluation during training (not the benchmark ``default-v1``).
PARITY_SUITE = "parity-v1"

_CACHE: dict[str, dict[str, float]] = {}


@dataclass(frozen=True)
class ParityTarget:
    """What parity means on one suite: the LQI's mean RMS there and the allowed ratio."""

    suite: str
    lqi_rms: float
    ratio: float = PARITY_RATIO

    @property
    def rms(self) -> float:
        """Largest mean tracking RMS at parity [rad/s]: ``ratio * lqi_rms``."""
        return self.ratio * self.lqi_rms

    def check(self, aggregate: Mapping[str, float]) -> bool:
        """Whether an evaluation aggregate (:attr:`EvaluationResult.aggregate`) is at parity:
        stick-slip free everywhere and mean RMS ``<= ratio * lqi_rms``."""
        free = aggregate["n_stick_slip_free"] == aggregate["n_scenarios"]
        rms = float(aggregate["tracking_rms"])
        return bool(free and math.isfinite(rms) and rms <= self.rms)

    def as_dict(self) -> dict[str, Any]:
        return {"suite": self.suite, "lqi_rms": self.lqi_rms, "ratio": self.ratio}


def parity_target(
    suite: str = PARITY_SUITE,
    *,
    observer_kwargs: Mapping[str, Any] | None = None,
    ratio: float = PARITY_RATIO,
) -> ParityTarget:
    """The :class:`ParityTarget` of ``suite``: the LQI evaluated there on the same estimate.

    Parameters
    ----------
    suite : str
        A suite name or JSON path (:func:`agents.scenarios.load_suite`).
    observer_kwargs : mapping, optional
        The estimator in the loop (``{"estimator": "encoders"}``, ...); ``None``: the SPR
        observer.
    ratio : float
        Allowed ratio of mean tracking RMS to the LQI's (> 0).

    Raises
    ------
    ValueError
        On a ratio that is not a finite number > 0, or an unknown suite.
    """
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float)):
        raise ValueError(f"ratio must be a number > 0, got {ratio!r}")
    if not (math.isfinite(ratio) and ratio > 0.0):
        raise ValueError(f"ratio must be finite and > 0, got {ratio!r}")
    from agents.baselines import LQIController
    from agents.envs.factory import estimator_kwargs
    from agents.evaluation import evaluate

    okw = estimator_kwargs(observer_kwargs)
    key = f"{suite}|{json.dumps(okw, sort_keys=True, default=str)}"
    if key not in _CACHE:
        res = evaluate(LQIController(), suite, observer_kwargs=okw or None, record=False)
        _CACHE[key] = dict(res.aggregate)
    return ParityTarget(str(suite), float(_CACHE[key]["tracking_rms"]), float(ratio))
