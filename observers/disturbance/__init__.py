"""Lur'e observers with several outputs and augmented constant-disturbance states.

The plant (4) with ``q`` unknown constant inputs ``d`` entering through ``E`` (n x q)::

    x' in A x + B u + E d - G rho(H x),   d' = 0,   y = C x,

is again a Lur'e system (4) in the augmented state ``z = (x, d)``, so the observer (5)
and its implicit discretisation (10) (:class:`observers.discrete.SPRObserver`, generic in
the dimensions) apply unchanged with a multi-output gain pair ``L`` (n+q x p), ``K``
(1 x p). The split follows that of the plain observer (:mod:`observers.lure`,
:mod:`observers.spr`, :mod:`observers.lmi`):

* :mod:`observers.disturbance.system`: the augmented system and its matched directions;
* :mod:`observers.disturbance.certificate`: why the strict SPR condition (6) cannot hold,
  the semi-definite certificate shipped instead and its independent check;
* :mod:`observers.disturbance.design`: the LMI that finds certified gains of least
  H2-type cost.
"""

from __future__ import annotations

from observers.disturbance.certificate import (
    DisturbanceCertificate,
    verify_disturbance_certificate,
)
from observers.disturbance.design import DisturbanceObserverDesign, design_disturbance_observer
from observers.disturbance.system import AugmentedLureSystem, augment_disturbances

__all__ = [
    "AugmentedLureSystem",
    "DisturbanceCertificate",
    "DisturbanceObserverDesign",
    "augment_disturbances",
    "design_disturbance_observer",
    "verify_disturbance_certificate",
]
