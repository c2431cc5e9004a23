"""The estimators of the rotor by name: one table, :data:`ESTIMATORS`, and :func:`build_estimator`.

Each entry maps an estimator type to its builder ``(params, dt, **options) ->
Estimator``, the option names it accepts (the class's keyword-only arguments) and the
class. Every model-based estimator is built on the model it is given, the *nominal*
model; the plant may differ. The observer ablation's grids (:mod:`agents.ablation`, whose
``"type"`` names a row) and the policy envs' ``observer_kwargs={"estimator": ...}``
(:mod:`agents.envs`) build their estimators here. To add an estimator, add one row.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple

from observers.rotor.encoders import EncoderObserver
from observers.rotor.estimator import Estimator
from observers.rotor.kalman import SmoothedFrictionEKF
from observers.rotor.luenberger import LuenbergerObserver
from observers.rotor.numdiff import NumDiffEstimator
from observers.rotor.oracle import OracleEstimator
from observers.rotor.spr_estimator import SPREstimator
from rotor_gym.params import RotorParams

__all__ = ["ESTIMATORS", "EstimatorEntry", "build_estimator"]


class EstimatorEntry(NamedTuple):
    """One row of :data:`ESTIMATORS`."""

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


#: Estimator type -> (builder(params, dt, **options), allowed option names, class).
ESTIMATORS: dict[str, EstimatorEntry] = {
    "spr": EstimatorEntry(_spr, SPREstimator.observer_options, SPREstimator),
    "luenberger": EstimatorEntry(
        _luenberger, _keyword_options(LuenbergerObserver), LuenbergerObserver
    ),
    "numdiff": EstimatorEntry(_numdiff, _keyword_options(NumDiffEstimator), NumDiffEstimator),
    "ekf": EstimatorEntry(_ekf, _keyword_options(SmoothedFrictionEKF), SmoothedFrictionEKF),
    "oracle": EstimatorEntry(_oracle, _keyword_options(OracleEstimator), OracleEstimator),
    "encoder": EstimatorEntry(_encoder, EncoderObserver.observer_options, EncoderObserver),
}


def build_estimator(
    name: str, options: Mapping[str, Any] | None, nominal: RotorParams, dt: float
) -> Estimator:
    """The estimator of type ``name`` of :data:`ESTIMATORS`, on the ``nominal`` model.

    Parameters
    ----------
    name : str
        A key of :data:`ESTIMATORS` (``"spr"``, ``"luenberger"``, ``"numdiff"``,
        ``"ekf"``, ``"oracle"``, ``"encoder"``).
    options : mapping, optional
        Keyword options of the estimator (names of the entry's ``options``).
    nominal : RotorParams
        The estimator's model.
    dt : float
        Sampling period [s].

    Raises
    ------
    ValueError
        Unknown name or option (or a bad option value, from the estimator).
    """
    if name not in ESTIMATORS:
        raise ValueError(f"unknown estimator {name!r}; choose one of {sorted(ESTIMATORS)}")
    entry = ESTIMATORS[name]
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(entry.options))
    if unknown:
        raise ValueError(
            f"estimator {name!r} has no options {unknown}; allowed: {sorted(entry.options)}"
        )
    return entry.build(nominal, dt, **opts)
