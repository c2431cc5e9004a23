"""What an RL policy sees: the policy envs, as wrappers over ``RotorFriction-v0``.

Each policy env is a registered Gymnasium id (:data:`POLICY_ENVS`, registered by
``import rotor_gym`` with string entry points, so ``gym.make(id)`` and RL-Zoo's ``--env
id`` need no other import), and the id is the one name of what a policy observes
(:mod:`agents.envs.ids`; each id has a short alias, :data:`ALIASES`). A registered id
draws a new set-point at every reset (:data:`TRAINING_RANDOMIZE`, the training task over
the whole stick-slip range); its keyword arguments are those of :func:`policy_env`.

One concern per module:

* :mod:`agents.envs.ids`: the policy env ids, their aliases and what each is made of;
* :mod:`agents.envs.setpoints`: the set-point randomisation (:class:`SetpointRandomizer`);
* :mod:`agents.envs.features`: the feature wrappers and their scales
  (:class:`ObservationScale`, :class:`SetpointFeatures`, :class:`IntegralErrorFeature`,
  :class:`FrameStackFeatures`, :class:`TrueStateObservation`) and the training-only
  :class:`TrackingShaping`;
* :mod:`agents.envs.residual`: the residual on the LQI (:class:`LQIResidual`);
* :mod:`agents.envs.factory`: :func:`make_base_env`, :func:`make_policy_env` and
  :func:`policy_env` (the entry point of the registered ids).

Three layers, three names: what an RL policy sees is one of the ids of
:data:`POLICY_ENVS`; what a model-based controller (:mod:`agents.baselines`) consumes is
a base signal of :data:`agents.policies.OBSERVATIONS` (``x_hat`` = the observation of
``RotorFrictionObserved-v0``, ``y`` = that of ``RotorFriction-v0``, ``state`` = its
``info["state"]``; :func:`make_base_env`); what an estimator consumes is a measurement of
:data:`observers.rotor.estimator.MEASUREMENTS` (``y``, ``encoders``, ``state``). The
batched versions of the policy envs (their ``vector_entry_point``) are in
:mod:`agents.vector_envs`.

The estimator in the loop is :mod:`observers`' (:class:`EstimatorObservation`,
:func:`build_estimator`, re-exported here and imported on first use): ``import
agents.envs`` imports the plant only, neither ``observers`` nor torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from agents.envs.factory import (
    make_base_env,
    make_policy_env,
    observer_wrapper_class,
    policy_env,
    split_observer_kwargs,
    training_defaults,
    with_default_estimator,
)
from agents.envs.features import (
    FrameStackFeatures,
    IntegralErrorFeature,
    ObservationScale,
    SetpointFeatures,
    TorqueFeatures,
    TrackingShaping,
    TrueStateObservation,
)
from agents.envs.ids import (
    ALIASES,
    BASE_ENV_ID,
    POLICY_ENVS,
    TORQUE_ESTIMATOR,
    TRAINING_DEFAULTS,
    PolicyEnvSpec,
    alias_of,
    base_observation,
    policy_env_id,
    policy_env_spec,
)
from agents.envs.residual import LQIResidual
from agents.envs.setpoints import (
    TRAINING_RANDOMIZE,
    SetpointRandomizer,
    check_randomize,
    randomize_tuple,
    setpoint_rng,
)

if TYPE_CHECKING:
    from observers.rotor.factory import build_estimator
    from observers.rotor.wrapper import EstimatorObservation

__all__ = [
    "ALIASES",
    "BASE_ENV_ID",
    "POLICY_ENVS",
    "TORQUE_ESTIMATOR",
    "TRAINING_DEFAULTS",
    "TRAINING_RANDOMIZE",
    "EstimatorObservation",
    "FrameStackFeatures",
    "IntegralErrorFeature",
    "LQIResidual",
    "ObservationScale",
    "PolicyEnvSpec",
    "SetpointFeatures",
    "SetpointRandomizer",
    "TorqueFeatures",
    "TrackingShaping",
    "TrueStateObservation",
    "alias_of",
    "base_observation",
    "build_estimator",
    "check_randomize",
    "make_base_env",
    "make_policy_env",
    "observer_wrapper_class",
    "policy_env",
    "policy_env_id",
    "policy_env_spec",
    "randomize_tuple",
    "setpoint_rng",
    "split_observer_kwargs",
    "training_defaults",
    "with_default_estimator",
]

#: Names of :mod:`observers` re-exported here, imported on first use (PEP 562).
_LAZY = {
    "EstimatorObservation": "observers.rotor.wrapper",
    "build_estimator": "observers.rotor.factory",
}


def __getattr__(name: str) -> Any:
    """Import the :mod:`observers` names on first use."""
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
