"""The documented path of the observer-in-the-loop wrapper (it lives in
:mod:`observers.rotor.wrapper`): ``from observers.wrapper import ObserverWrapper``."""

from __future__ import annotations

from observers.rotor.wrapper import (
    ESTIMATE_BOUND,
    OBSERVED_ENV_ID,
    ObservedRotorEnv,
    ObserverWrapper,
)

__all__ = ["ESTIMATE_BOUND", "OBSERVED_ENV_ID", "ObservedRotorEnv", "ObserverWrapper"]
