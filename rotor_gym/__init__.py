"""rotor-gym: the two-disc rotor with set-valued Stribeck friction as a Gymnasium env.

``import rotor_gym`` registers ``RotorFriction-v0`` and exposes the model (parameters,
friction law, Lur'e matrices, exact nonsmooth simulator). It never imports torch, cvxpy
or stable-baselines3.
"""

from __future__ import annotations

from rotor_gym.friction import (
    SlipBranch,
    StribeckCoefficients,
    StribeckSlope,
    friction_interval,
    friction_resolvent,
    friction_slope,
    friction_torque,
    loop_transform,
    slip_branch,
    stribeck_coefficients,
    stribeck_magnitude,
    stribeck_magnitude_slope,
    stribeck_min_slope,
    transformed_friction,
)
from rotor_gym.lure import LureMatrices, lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams
from rotor_gym.registration import register_envs

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_PARAMS",
    "LureMatrices",
    "RotorParams",
    "SlipBranch",
    "StribeckCoefficients",
    "StribeckSlope",
    "friction_interval",
    "friction_resolvent",
    "friction_slope",
    "friction_torque",
    "loop_transform",
    "lure_matrices",
    "slip_branch",
    "stribeck_coefficients",
    "stribeck_magnitude",
    "stribeck_magnitude_slope",
    "stribeck_min_slope",
    "transformed_friction",
]

ENV_ID = "RotorFriction-v0"

register_envs()
