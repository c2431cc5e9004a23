"""State estimation for Lur'e systems with maximal monotone nonlinearities (SPR observers).

Implements the observer of Juloski et al., *Observer Design for an Experimental Rotor
System with Discontinuous Friction*, in two layers:

* the generic library, which depends on no plant (``import observers`` imports neither
  :mod:`rotor_gym` nor cvxpy): the Lur'e class (4) (:mod:`observers.lure`), monotone maps
  and resolvents (:mod:`observers.monotone`), the SPR conditions (3)/(6)
  (:mod:`observers.spr`), their LMI design (:mod:`observers.lmi`), python-control
  systems in and out of it (:mod:`observers.statespace`), the error bound of
  Theorem III.4 / (8) (:mod:`observers.bound`), the chattering-free implicit
  discretisation (10) (:mod:`observers.discrete`) and the observer with several outputs
  and constant-disturbance states (:mod:`observers.disturbance`);
* the rotor of the paper, :mod:`observers.rotor`: the rotor instance and the paper's
  gains, the :class:`Estimator` protocol with the SPR and comparison estimators, the
  table of estimator types (``ESTIMATORS``, ``build_estimator``) and the Gymnasium
  wrappers that put an estimator in the loop. Its names are re-exported here and
  imported on first use, e.g. ``from observers import rotor_lure_system, ObserverWrapper``.

Environment ids (``RotorFrictionObserved-v0`` included) are registered by
``import rotor_gym``, not here.
"""

# ruff: noqa: F401  (the rotor names are exported by __all__ = [..., *_ROTOR_NAMES])
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from observers.bound import certified_rates, error_bound, printed_bound_8
from observers.discrete import ImplicitLureStep, SPRObserver, lagrange_weights
from observers.lmi import (
    InfeasibleDesignError,
    SolverAccuracyError,
    SPRDesign,
    certify_spr_gains,
    default_rate_cap,
    design_spr_observer,
)
from observers.lure import LureSystem
from observers.monotone import DryFriction, LinearMap, MonotoneMap
from observers.spr import SPRReport, verify_spr
from observers.statespace import lure_from_statespace, observer_statespace

if TYPE_CHECKING:  # for type checkers; at run time __getattr__ imports them
    from observers.rotor import (
        ESTIMATORS,
        MEASUREMENTS,
        PAPER_K,
        PAPER_L,
        PAPER_M,
        PAPER_P,
        PAPER_Q,
        EncoderObserver,
        Estimator,
        EstimatorObservation,
        LuenbergerObserver,
        NumDiffEstimator,
        ObservedRotorEnv,
        ObserverWrapper,
        OracleEstimator,
        PaperConsistency,
        RotorFriction,
        SmoothedFrictionEKF,
        SPREstimator,
        build_estimator,
        encoder_design,
        measurement_width,
        paper_consistency,
        rotor_certificate,
        rotor_design,
        rotor_encoder_system,
        rotor_lure_system,
    )

#: The names of :mod:`observers.rotor` (its ``__all__`` is this tuple), re-exported here and
#: imported on first use.
_ROTOR_NAMES: tuple[str, ...] = (
    "ESTIMATORS",
    "MEASUREMENTS",
    "PAPER_K",
    "PAPER_L",
    "PAPER_M",
    "PAPER_P",
    "PAPER_Q",
    "EncoderObserver",
    "Estimator",
    "EstimatorObservation",
    "LuenbergerObserver",
    "NumDiffEstimator",
    "ObservedRotorEnv",
    "ObserverWrapper",
    "OracleEstimator",
    "PaperConsistency",
    "RotorFriction",
    "SPREstimator",
    "SmoothedFrictionEKF",
    "build_estimator",
    "encoder_design",
    "measurement_width",
    "paper_consistency",
    "rotor_certificate",
    "rotor_design",
    "rotor_encoder_system",
    "rotor_lure_system",
)

__all__ = [  # the generic library, then the rotor names
    "DryFriction",
    "ImplicitLureStep",
    "InfeasibleDesignError",
    "LinearMap",
    "LureSystem",
    "MonotoneMap",
    "SPRDesign",
    "SPRObserver",
    "SPRReport",
    "SolverAccuracyError",
    "certified_rates",
    "certify_spr_gains",
    "default_rate_cap",
    "design_spr_observer",
    "error_bound",
    "lagrange_weights",
    "lure_from_statespace",
    "observer_statespace",
    "printed_bound_8",
    "verify_spr",
    *_ROTOR_NAMES,
]


def __getattr__(name: str) -> Any:
    """Import the rotor names from :mod:`observers.rotor` on first use (PEP 562)."""
    if name in _ROTOR_NAMES:
        value = getattr(importlib.import_module("observers.rotor"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
