"""The rotor of the paper on top of the generic observer library (imports :mod:`rotor_gym`).

One concern per module:

* :mod:`observers.rotor.model`: the rotor (12)-(14) as a :class:`~observers.lure.LureSystem`
  (``RotorFriction`` = the loop-transformed friction ``T~fl``, ``rotor_lure_system``) and
  its cached LMI design ``rotor_design``;
* :mod:`observers.rotor.paper`: the paper's printed ``P, Q, L, K, m`` and their
  consistency check ``paper_consistency``;
* :mod:`observers.rotor.estimator`: the :class:`Estimator` protocol every estimator of the
  rotor follows, and the measurement kinds;
* :mod:`observers.rotor.spr_estimator`: the paper's observer behind it (``SPREstimator``);
* :mod:`observers.rotor.encoders`: the encoder observer (both disc angles measured,
  unknown torques on both discs; ``EncoderObserver``, ``encoder_design``,
  ``rotor_encoder_system``);
* comparison estimators: :mod:`observers.rotor.luenberger` (frictionless linear),
  :mod:`observers.rotor.numdiff` (differentiated encoders), :mod:`observers.rotor.kalman`
  (EKF on a smoothed friction model), :mod:`observers.rotor.oracle` (the true state);
* :mod:`observers.rotor.factory`: the estimators by name, one table (``ESTIMATORS``,
  ``build_estimator``);
* :mod:`observers.rotor.wrapper`: the only module that joins env and estimator
  (``EstimatorObservation`` for any estimator, ``ObserverWrapper`` for the SPR and
  encoder observers, ``ObservedRotorEnv`` = ``RotorFrictionObserved-v0``), imported on
  first use so that the model and the estimators load without the environment;
* the vector entry points :mod:`observers.rotor.observed_vector` (SPR observers) and
  :mod:`observers.rotor.encoders_vector` (encoder observers), on the shared shell
  :mod:`observers.rotor.vector_base`; imported by the Gymnasium registry, not here.
"""

# ruff: noqa: F401  (the imports are re-exported: __all__ is observers._ROTOR_NAMES)
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from observers import _ROTOR_NAMES
from observers.rotor.encoders import EncoderObserver, encoder_design, rotor_encoder_system
from observers.rotor.estimator import MEASUREMENTS, Estimator, measurement_width
from observers.rotor.factory import ESTIMATORS, build_estimator
from observers.rotor.kalman import SmoothedFrictionEKF
from observers.rotor.luenberger import LuenbergerObserver
from observers.rotor.model import (
    RotorFriction,
    rotor_certificate,
    rotor_design,
    rotor_lure_system,
)
from observers.rotor.numdiff import NumDiffEstimator
from observers.rotor.oracle import OracleEstimator
from observers.rotor.paper import (
    PAPER_K,
    PAPER_L,
    PAPER_M,
    PAPER_P,
    PAPER_Q,
    PaperConsistency,
    paper_consistency,
)
from observers.rotor.spr_estimator import SPREstimator

if TYPE_CHECKING:
    from observers.rotor.wrapper import EstimatorObservation, ObservedRotorEnv, ObserverWrapper

__all__ = list(_ROTOR_NAMES)  # written once, in observers/__init__.py

_LAZY = {
    "EstimatorObservation": "observers.rotor.wrapper",
    "ObservedRotorEnv": "observers.rotor.wrapper",
    "ObserverWrapper": "observers.rotor.wrapper",
}


def __getattr__(name: str) -> Any:
    """Import the wrapper names on first use (PEP 562)."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
