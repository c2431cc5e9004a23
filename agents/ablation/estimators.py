"""The estimators an ablation grid can name: the table of :mod:`observers.rotor.factory`.

A grid's observer ``"type"`` is a key of :data:`OBSERVERS` (the factory's
:data:`~observers.rotor.factory.ESTIMATORS`, under the grid's name), its options the
entry's option names; :func:`build_estimator` builds one on the nominal model (Table I):
only the plant changes with a condition. To add an estimator, add one row to the factory.
"""

from __future__ import annotations

from observers.rotor.factory import ESTIMATORS, EstimatorEntry, build_estimator

__all__ = ["OBSERVERS", "ObserverEntry", "build_estimator"]

#: Observer type -> (builder(params, dt, **options), allowed option names, class).
OBSERVERS = ESTIMATORS
#: One row of :data:`OBSERVERS`.
ObserverEntry = EstimatorEntry
