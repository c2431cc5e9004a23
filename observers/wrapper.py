"""The documented path of the estimator-in-the-loop wrappers (they live in
:mod:`observers.rotor.wrapper`): ``from observers.wrapper import ObserverWrapper``."""

from __future__ import annotations

from observers.rotor.wrapper import (
    ESTIMATE_BOUND,
    OBSERVED_ENV_ID,
    EstimatorObservation,
    ObservedRotorEnv,
    ObserverWrapper,
)

__all__ = [
    "ESTIMATE_BOUND",
    "OBSERVED_ENV_ID",
    "EstimatorObservation",
    "ObservedRotorEnv",
    "ObserverWrapper",
]
