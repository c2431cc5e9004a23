"""Residual policies: the action is a correction on the LQI's.

A policy env whose :attr:`~agents.envs.ids.PolicyEnvSpec.residual` is set applies

.. math::

    u[k] = \\operatorname{sat}\\big(u_{\\mathrm{LQI}}[k] + u_{\\max} a[k]\\big),

where :math:`u_{\\mathrm{LQI}}` is the LQI (:class:`agents.baselines.LQIController`:
feed-forward ``u*(omega_ref)``, LQR and integral feedback on ``x_hat``, its own
conditional-integration integrator) designed on the nominal model at the episode's
set-point with the weights :data:`RESIDUAL_LQI_Q`, :data:`RESIDUAL_LQI_R`, and, with an
estimator of the disc torques in the loop, their feed-forward ``-(d_u + d_l) / km``
(``torques=``). Action 0 is that LQI exactly: a residual policy starts from the
baseline, never from rest (residual policy learning).

:func:`residual_lqi` builds the controller and :func:`residual_context` the episode it
is reset for; :class:`LQIResidual` is the single env's wrapper, and the batched env
(:class:`agents.vector_envs.PolicyVectorEnv`) runs one controller per sub-env through
the same two functions.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from agents.envs.features import _base, _torque_estimator
from agents.policies import ScenarioContext
from rotor_gym import RotorParams

__all__ = [
    "RESIDUAL_LQI_Q",
    "RESIDUAL_LQI_R",
    "LQIResidual",
    "residual_context",
    "residual_lqi",
]

#: Weights of the residual's LQI on ``(x1, x2, x3, z)`` and on ``u``: heavier on the
#: speed and its integral than :data:`agents.baselines.DEFAULT_LQI_Q`, with a cheaper
#: input, the weights at which the LQI with torque feed-forward on the torque estimate of
#: :data:`agents.envs.ids.TORQUE_ESTIMATOR` rejects the noise torques of ``mismatch-v1``
#: best while staying precise on 2000-count encoders (``scripts/noise_torque_floor.py``).
RESIDUAL_LQI_Q: tuple[float, float, float, float] = (1.0, 0.1, 20.0, 20.0)
RESIDUAL_LQI_R: float = 0.01


def residual_lqi() -> Any:
    """The LQI a residual policy corrects (:data:`RESIDUAL_LQI_Q`, :data:`RESIDUAL_LQI_R`)."""
    from agents.baselines import LQIController  # agents.baselines imports the features

    return LQIController(Q=RESIDUAL_LQI_Q, R=RESIDUAL_LQI_R)


def residual_context(omega_ref: float, dt: float, params: RotorParams) -> ScenarioContext:
    """The episode a residual's LQI is reset (designed) for: the set-point, the control
    period and the nominal model."""
    return ScenarioContext("residual", float(omega_ref), float(dt), params)


class LQIResidual(gym.Wrapper[Any, Any, Any, Any]):
    """The policy's action is a correction on the LQI's (:mod:`agents.envs.residual`).

    The env receives ``clip(a + lqi(x_hat, torques) / u_max, -1, 1)``: the LQI of
    :func:`residual_lqi` on the estimate the policy's observation came from, redesigned
    at every reset for the episode's set-point on ``params`` (what the designer knows),
    with the estimated disc torques fed forward when ``torques`` is set.

    Parameters
    ----------
    env : gym.Env
        An env whose observation is ``x_hat`` (an estimator in the loop).
    params : RotorParams
        Nominal model the LQI is designed on.
    torques : bool
        Feed the estimator's ``disturbance`` ``(d_u, d_l)`` forward (the env's estimator
        must estimate them).

    Raises
    ------
    ValueError
        If ``torques`` is set and the env has no estimator of the disc torques, or the
        observation is not ``x_hat`` (3 entries).
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams, *, torques: bool) -> None:
        super().__init__(env)
        if env.observation_space.shape != (3,):
            raise ValueError(
                "a residual on the LQI needs the x_hat observation (3 entries), got "
                f"{env.observation_space.shape}"
            )
        self.params = params
        self.lqi = residual_lqi()
        self.estimator = _torque_estimator(env) if torques else None
        self._x_hat = np.zeros(3)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        base = _base(self.env)
        self.lqi.reset(residual_context(base.omega_ref, base.dt, self.params))
        self._x_hat = np.asarray(obs, dtype=np.float64)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        torques = None if self.estimator is None else self.estimator.disturbance
        base = float(self.lqi(self._x_hat, torques=torques)[0])
        a = np.clip(np.asarray(action, dtype=np.float64) + base, -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(a.astype(np.float32))
        self._x_hat = np.asarray(obs, dtype=np.float64)
        return obs, reward, terminated, truncated, info
