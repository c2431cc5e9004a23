"""The estimators an ablation grid can name: one table, :data:`OBSERVERS`.

Each entry maps a grid observer type to its builder ``(params, dt, **options) ->
Estimator``, the option names the grid may set (the class's keyword-only arguments) and
the class. Every model-based estimator is built on the *nominal* model (Table I); only
the plant changes with a condition. To add an estimator, add one row here.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple

from observers.rotor import (
    LuenbergerObserver,
    NumDiffEstimator,
    OracleEstimator,
    SmoothedFrictionEKF,
    SPREstimator,
)
from observers.rotor.encoders import EncoderObserver
from observers.rotor.estimator import Estimator
from rotor_gym import DEFAULT_PARAMS, RotorParams

__all__ = ["OBSERVERS", "ObserverEntry", "build_estimator"]


class ObserverEntry(NamedTuple):
    """One row of :data:`OBSERVERS`."""

    build: Callable[..., Estimator]
    options: frozenset[str]
    cls: type


def _keyword_options(cls: type, exclude: Iterable[str] = ()) -> frozenset[str]:
    sig = inspect.signature(cls.__init__)  # type: ignore[misc]
    return frozenset(
        n
        for n, p in sig.parameters.items()
        if p.kind == inspect.Parameter.KEYWORD_ONLY and n not in set(exclude)
    )


def _spr(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return SPREstimator(params, dt, **options)


def _luenberger(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return LuenbergerObserver(params, dt, **options)


def _numdiff(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return NumDiffEstimator(dt, **options)


def _ekf(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return SmoothedFrictionEKF(params, dt, **options)


def _oracle(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return OracleEstimator(dt, **options)


def _encoder(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return EncoderObserver(params, dt, **options)


#: Observer type -> (builder(params, dt, **options), allowed option names, class).
OBSERVERS: dict[str, ObserverEntry] = {
    "spr": ObserverEntry(_spr, SPREstimator.observer_options, SPREstimator),
    "luenberger": ObserverEntry(
        _luenberger, _keyword_options(LuenbergerObserver), LuenbergerObserver
    ),
    "numdiff": ObserverEntry(_numdiff, _keyword_options(NumDiffEstimator), NumDiffEstimator),
    "ekf": ObserverEntry(_ekf, _keyword_options(SmoothedFrictionEKF), SmoothedFrictionEKF),
    "oracle": ObserverEntry(_oracle, _keyword_options(OracleEstimator), OracleEstimator),
    "encoder": ObserverEntry(_encoder, EncoderObserver.observer_options, EncoderObserver),
}


def build_estimator(entry: Mapping[str, Any], dt: float) -> Estimator:
    """The estimator of a resolved grid entry ``{"type": ..., "options": {...}}``,
    on the nominal model."""
    return OBSERVERS[entry["type"]].build(DEFAULT_PARAMS, dt, **entry["options"])
