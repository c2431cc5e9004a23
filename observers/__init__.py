"""State estimation for Lur'e systems with maximal monotone nonlinearities (SPR observers).

Implements the observer of Juloski et al., *Observer Design for an Experimental Rotor
System with Discontinuous Friction*: the Lur'e class (4) (:mod:`observers.lure`), monotone
maps and resolvents (:mod:`observers.monotone`), the SPR conditions (3)/(6)
(:mod:`observers.spr`), their LMI design (:mod:`observers.lmi`), the error bound of
Theorem III.4 / (8) (:mod:`observers.bound`), the chattering-free implicit discretisation
(10) (:mod:`observers.discrete`) and the rotor instance (:mod:`observers.rotor`).
The Gymnasium wrapper lives in :mod:`observers.wrapper` (imported on demand).
"""

from __future__ import annotations

from observers.bound import certified_rates, error_bound, printed_bound_8
from observers.discrete import ImplicitLureStep, SPRObserver, lagrange_weights
from observers.estimator import MEASUREMENTS, Estimator, SPREstimator
from observers.kalman import SmoothedFrictionEKF
from observers.lmi import (
    InfeasibleDesignError,
    SolverAccuracyError,
    SPRDesign,
    certify_spr_gains,
    design_spr_observer,
)
from observers.luenberger import LuenbergerObserver
from observers.lure import LureSystem
from observers.monotone import DryFriction, LinearMap, MonotoneMap
from observers.numdiff import NumDiffEstimator
from observers.oracle import OracleEstimator
from observers.rotor import (
    PAPER_K,
    PAPER_L,
    PAPER_M,
    PAPER_P,
    PAPER_Q,
    PaperConsistency,
    RotorFriction,
    paper_consistency,
    rotor_design,
    rotor_lure_system,
)
from observers.spr import SPRReport, verify_spr

__all__ = [
    "MEASUREMENTS",
    "PAPER_K",
    "PAPER_L",
    "PAPER_M",
    "PAPER_P",
    "PAPER_Q",
    "DryFriction",
    "Estimator",
    "ImplicitLureStep",
    "InfeasibleDesignError",
    "LinearMap",
    "LuenbergerObserver",
    "LureSystem",
    "MonotoneMap",
    "NumDiffEstimator",
    "OracleEstimator",
    "PaperConsistency",
    "RotorFriction",
    "SPRDesign",
    "SPREstimator",
    "SPRObserver",
    "SPRReport",
    "SmoothedFrictionEKF",
    "SolverAccuracyError",
    "certified_rates",
    "certify_spr_gains",
    "design_spr_observer",
    "error_bound",
    "lagrange_weights",
    "paper_consistency",
    "printed_bound_8",
    "rotor_design",
    "rotor_lure_system",
    "verify_spr",
]

import rotor_gym  # noqa: F401  (registers every id, RotorFrictionObserved-v0 included)
