"""The feature wrappers: what an RL policy's observation is made of, scaled to order one.

Every policy observation ends with the set-point features ``(omega_ref, s - omega_ref)``
(``s`` = estimated/true lower-disc speed; for :class:`FrameStackFeatures` only
``omega_ref``), and all entries are scaled to order one by :class:`ObservationScale`,
whose scales are computed from :class:`~rotor_gym.RotorParams` (breakaway twist
``Tsl/k_theta`` and top steady speed at ``u_max``), not hand-picked.
:class:`TrackingShaping` is the training-only dense reward term. Which wrappers make
which policy env: :data:`agents.envs.ids.POLICY_ENVS` and
:func:`agents.envs.factory.make_policy_env`.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from scipy.optimize import brentq

from rotor_gym import RotorParams, friction_torque

__all__ = [
    "INTEGRAL_BAND",
    "INTEGRAL_CLIP",
    "WINDUP_MODES",
    "FrameStackFeatures",
    "IntegralErrorFeature",
    "ObservationScale",
    "SetpointFeatures",
    "SetpointFeedforward",
    "TorqueFeatures",
    "TrackingShaping",
    "TrueStateObservation",
    "check_torque_estimator",
    "feedforward_action",
    "frame_stack_features",
    "integrate_speed_error",
    "push_frame",
    "setpoint_features",
    "shaped_reward",
    "slip_input",
    "slip_state",
    "torque_features",
    "torque_feedforward_action",
    "torque_input_shift",
]


def _base(env: gym.Env[Any, Any]) -> Any:
    """The unwrapped ``RotorFrictionEnv`` (typed ``Any``: its attributes are not on ``Env``)."""
    return env.unwrapped


class ObservationScale:
    """Scales that make the observation entries of order one, computed from the model.

    Attributes
    ----------
    twist : float
        ``Tsl / k_theta`` [rad]: the string twist at which the lower disc breaks away.
    speed : float
        The steady slip speed at ``u = u_max`` [rad/s] (root of
        ``km u_max = bup w + Tfl(w)``), the largest speed a constant input sustains.
    torque : float
        ``Tsl`` [N m]: the break-away torque (``k_theta twist``), the scale of the
        estimated disc torques (:class:`TorqueFeatures`).
    """

    def __init__(self, params: RotorParams) -> None:
        p = params
        self.twist = p.Tsl / p.k_theta if p.Tsl > 0.0 else 1.0
        self.torque = p.Tsl if p.Tsl > 0.0 else 1.0

        def residual(w: float) -> float:
            return p.bup * w + float(friction_torque(w, p)) - p.km * p.u_max

        hi = 1.0
        while residual(hi) < 0.0 and hi < 1e6:
            hi *= 2.0
        self.speed = float(brentq(residual, 1e-9, hi)) if residual(1e-9) < 0.0 else 1.0

    def state(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scale a state-like vector ``(x1, x2, x3)``."""
        return np.array((x[0] / self.twist, x[1] / self.speed, x[2] / self.speed))


def slip_input(params: RotorParams, omega_ref: Any) -> Any:
    """Voltage of the slip equilibrium at ``omega_ref`` [V], scalar or array.

    Both discs at ``omega_ref`` with a constant twist: ``k_theta x1 = Tfl(omega_ref)``
    (lower disc) and ``km u = k_theta x1 + bup omega_ref`` (upper disc), so
    ``u* = (bup omega_ref + Tfl(omega_ref)) / km`` (the LQI's equilibrium,
    :func:`agents.baselines.slip_equilibrium`).
    """
    return (params.bup * omega_ref + friction_torque(omega_ref, params)) / params.km


def slip_state(params: RotorParams, omega_ref: Any) -> NDArray[np.float64]:
    """State of the slip equilibrium at ``omega_ref`` (:func:`slip_input` holds it):
    ``x = (Tfl(omega_ref) / k_theta, omega_ref, omega_ref)``, shape ``(3,)``, or
    ``(N, 3)`` for an array of set-points."""
    w = np.asarray(omega_ref, dtype=np.float64)
    return np.stack(
        [np.asarray(friction_torque(w, params)) / params.k_theta, w, w], axis=-1
    ).astype(np.float64)


def feedforward_action(params: RotorParams, omega_ref: Any) -> Any:
    """Normalised steady-state input ``u*(omega_ref) / u_max`` (:func:`slip_input`), the
    LQI's feed-forward as an action. Scalar or array ``omega_ref``."""
    out = np.asarray(slip_input(params, np.asarray(omega_ref, dtype=np.float64))) / params.u_max
    return float(out) if out.ndim == 0 else out


class SetpointFeedforward(gym.ActionWrapper[Any, Any, Any]):
    """The policy's action is a correction around the set-point's steady-state input.

    The env receives ``clip(a + u*(omega_ref) / u_max, -1, 1)``
    (:func:`feedforward_action` on the nominal model, the set-point of the running
    episode): the action 0 holds the slip equilibrium of ``omega_ref`` in open loop (which
    stick-slips at low set-points; the feedback is the policy's to learn), as the LQI's
    feed-forward does. Without it a policy must first find the operating point from rest,
    and a clipped Gaussian policy that overshoots to the bound gets no gradient back.

    With ``torques=True`` the feed-forward also undoes the estimated disc torques, as the
    LQI's does (:class:`agents.baselines.LQIController` with ``torques``): the estimator
    in the loop (its ``disturbance`` ``(d_u, d_l)``, the estimate the policy's observation
    came from) shifts the input by :func:`torque_feedforward_action`.
    """

    def __init__(
        self, env: gym.Env[Any, Any], params: RotorParams, *, torques: bool = False
    ) -> None:
        super().__init__(env)
        self.params = params
        self._w = math.nan  # the set-point the cached feed-forward belongs to
        self._ff = 0.0
        self.estimator = _torque_estimator(env) if torques else None

    def action(self, action: Any) -> Any:
        w = float(_base(self.env).omega_ref)
        if w != self._w:  # a new set-point (reset): the law (13) once, not every step
            self._w, self._ff = w, feedforward_action(self.params, w)
        ff = self._ff
        if self.estimator is not None:
            ff = ff + float(torque_feedforward_action(self.params, self.estimator.disturbance))
        a = np.asarray(action, dtype=np.float64)
        return np.clip(a + ff, -1.0, 1.0).astype(np.float32)


def torque_input_shift(params: RotorParams, torques: Any) -> Any:
    """The input shift [V] that undoes disc torques ``torques = (d_u, d_l)`` (shape
    ``(2,)`` or ``(N, 2)``): ``-(d_u + d_l) / km``. A torque ``d_l`` on the lower disc
    moves the slip equilibrium's twist to ``x1* - d_l / k_theta`` and, with ``d_u``, its
    input to ``u* - (d_u + d_l) / km`` (12); the LQI's torque feed-forward
    (:class:`agents.baselines.LQIController`) and :func:`torque_feedforward_action`."""
    d = np.asarray(torques, dtype=np.float64)
    return -(d[..., 0] + d[..., 1]) / params.km


def torque_feedforward_action(params: RotorParams, torques: Any) -> Any:
    """:func:`torque_input_shift` as a normalised action (divided by ``u_max``)."""
    return torque_input_shift(params, torques) / params.u_max


def check_torque_estimator(estimator: Any, where: str) -> Any:
    """``estimator`` if it estimates the disc torques (a ``disturbance`` attribute);
    otherwise ``ValueError`` naming what ``where`` (an env) has in the loop."""
    if estimator is None or not hasattr(estimator, "disturbance"):
        name = "no estimator" if estimator is None else type(estimator).__name__
        raise ValueError(
            "torque features need an estimator of the disc torques in the loop, such "
            f"as observer_kwargs={{'estimator': 'encoder'}}; {where} has {name}"
        )
    return estimator


def _torque_estimator(env: gym.Env[Any, Any]) -> Any:
    """The estimator of the disc torques in the loop of ``env`` (its ``disturbance``)."""
    try:
        estimator = env.get_wrapper_attr("estimator")
    except AttributeError:
        estimator = None
    return check_torque_estimator(estimator, "the env")


class TrackingShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Training-only dense reward: ``r_env - weight * |x3 - omega_ref| / speed_scale``.

    The env's Gaussian tracking reward is nearly flat far from the set-point (a stuck
    disc earns about 0 whatever the voltage), which starves exploration from rest. The
    shaping term gives a gradient everywhere; it is zero on target, so the optimum is
    unchanged. Evaluation always reports the env's own reward.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams, weight: float) -> None:
        super().__init__(env)
        if not (math.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"shaping weight must be finite and >= 0, got {weight!r}")
        self.weight = float(weight)
        self.speed = ObservationScale(params).speed

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        x3, w = float(info["state"][2]), float(_base(self.env).omega_ref)
        info["env_reward"] = float(reward)
        shaped = shaped_reward(float(reward), x3, w, self.weight, self.speed)
        return obs, float(shaped), terminated, truncated, info


def shaped_reward(reward: Any, x3: Any, omega_ref: Any, weight: float, speed: float) -> Any:
    """The training reward of :class:`TrackingShaping`,
    ``reward - weight |x3 - omega_ref| / speed``; scalars or arrays (the batched envs)."""
    return reward - weight * np.abs(x3 - omega_ref) / speed


class TrueStateObservation(gym.ObservationWrapper[NDArray[np.float64], Any, Any]):
    """Observation = the true state (the upper bound ``RotorFrictionState-v0`` only)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)

    def observation(self, observation: Any) -> NDArray[np.float64]:
        return np.asarray(_base(self.env).state, dtype=np.float64)


class SetpointFeatures(gym.ObservationWrapper[NDArray[np.float32], Any, Any]):
    """Scaled ``(x1, x2, x3)``-like observation plus ``(omega_ref, x3 - omega_ref)``.

    The features of ``RotorFrictionObservedTracking-v0`` and ``RotorFrictionState-v0``:
    the inner observation is a 3-vector ``(x1, x2, x3)`` (estimate or true), output is 5
    float32 entries, all scaled by :class:`ObservationScale`.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams) -> None:
        super().__init__(env)
        self.scale = ObservationScale(params)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float32)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        x = np.asarray(observation, dtype=np.float64).reshape(-1)
        return setpoint_features(x, float(_base(self.env).omega_ref), self.scale)


def setpoint_features(x: Any, omega_ref: Any, scale: ObservationScale) -> NDArray[np.float32]:
    """The features of :class:`SetpointFeatures`, ``(x1/twist, x2/speed, x3/speed,
    omega_ref/speed, (x3 - omega_ref)/speed)`` as float32, for ``x`` of shape ``(3,)`` or
    ``(N, 3)`` and a scalar or ``(N,)`` ``omega_ref`` (the single and the batched envs)."""
    x = np.asarray(x, dtype=np.float64)
    w = np.asarray(omega_ref, dtype=np.float64)
    f = np.empty((*x.shape[:-1], 5), dtype=np.float32)
    f[..., 0] = x[..., 0] / scale.twist
    f[..., 1] = x[..., 1] / scale.speed
    f[..., 2] = x[..., 2] / scale.speed
    f[..., 3] = w / scale.speed
    f[..., 4] = (x[..., 2] - w) / scale.speed
    return f


#: Defaults of the integral feature (:class:`IntegralErrorFeature`, the batched envs): the
#: band of ``windup="band"`` as a fraction of the speed scale, and the bound of ``z`` in
#: break-away twists.
INTEGRAL_BAND: float = 0.05
INTEGRAL_CLIP: float = 5.0

#: Anti-windup of the integral feature (:attr:`agents.envs.ids.PolicyEnvSpec.windup`):
#: ``"band"`` integrates only near the set-point, ``"saturation"`` unless the applied
#: voltage saturates (:func:`integrate_speed_error`).
WINDUP_MODES: tuple[str, str] = ("band", "saturation")


def integrate_speed_error(
    z: Any, err: Any, u: Any, *, dt: float, z_max: float, windup: str, band: float, u_max: float
) -> Any:
    """One step of the integral feature, ``z[k+1] = clip(z[k] + dt e[k], +-z_max)``,
    held where the anti-windup says so; scalars or arrays of one shape.

    ``e[k] = x_hat3[k] - omega_ref`` is the error of the observation the action ``k`` was
    computed from and ``u[k]`` the voltage the plant received for it. Anti-windup
    ``windup``:

    ``"band"``
        hold while ``|e[k]| > band`` (a stuck or accelerating disc does not wind ``z``
        up). A policy whose steady offset lies outside the band keeps a frozen ``z``.
    ``"saturation"``
        hold while ``|u[k]| >= u_max`` (conditional integration, as the LQI's
        integrator, :class:`agents.baselines.LQIController`): ``z`` keeps integrating at
        any offset the policy can still act on.
    """
    if windup == "band":
        hold = np.abs(err) > band
    elif windup == "saturation":
        hold = np.abs(u) >= u_max
    else:
        raise ValueError(f"windup must be one of {WINDUP_MODES}, got {windup!r}")
    return np.where(hold, z, np.clip(z + dt * err, -z_max, z_max))


class IntegralErrorFeature(gym.Wrapper[NDArray[np.float32], Any, Any, Any]):
    """Append the scaled, clipped integral of the speed tracking error to the features.

    Wraps :class:`SetpointFeatures` (whose last entry is ``(s - omega_ref)/speed``, ``s``
    the estimated speed ``x_hat3``). Like the LQI's integrator (:mod:`agents.baselines`),
    ``z[k+1] = z[k] + dt e[k]`` with ``e[k] = s[k] - omega_ref`` the error of the
    observation the action was computed from, and ``z = 0`` at every reset, with the
    anti-windup ``windup`` of :func:`integrate_speed_error`, and clipped to
    ``|z| <= clip * twist``. The appended entry is ``z / twist``: ``z`` is an angle
    [rad], scaled like ``x1`` by the break-away twist ``Tsl/k_theta``
    (:class:`ObservationScale`), so it lies in ``[-clip, clip]``.

    Parameters
    ----------
    env : gym.Env
        An env whose observation is the 5-vector of :class:`SetpointFeatures`.
    params : RotorParams
        Nominal model (the scales).
    band : float
        Integration band of ``windup="band"`` as a fraction of the speed scale (default
        0.05, i.e. 0.45 rad/s for the default model).
    clip : float
        Bound of the appended (scaled) entry.
    windup : {"band", "saturation"}
        The anti-windup (:data:`WINDUP_MODES`).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        params: RotorParams,
        band: float = INTEGRAL_BAND,
        clip: float = INTEGRAL_CLIP,
        windup: str = "band",
    ) -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        if shape != (5,):
            raise ValueError(f"IntegralErrorFeature needs the 5 setpoint features, got {shape}")
        for name, v in (("band", band), ("clip", clip)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if windup not in WINDUP_MODES:
            raise ValueError(f"windup must be one of {WINDUP_MODES}, got {windup!r}")
        self.scale = ObservationScale(params)
        self.band = float(band) * self.scale.speed
        self.clip = float(clip)
        self.windup = windup
        self.z = 0.0
        self._err = 0.0
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32)

    def _obs(self, obs: Any) -> NDArray[np.float32]:
        feats = np.asarray(obs, dtype=np.float32).reshape(-1)
        self._err = float(feats[4]) * self.scale.speed
        return np.append(feats, np.float32(self.z / self.scale.twist))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.z = 0.0
        return self._obs(obs), info

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = _base(self.env)
        self.z = float(
            integrate_speed_error(
                self.z, self._err, float(info["u"]), dt=float(base.dt),
                z_max=self.clip * self.scale.twist, windup=self.windup, band=self.band,
                u_max=float(base.params.u_max),
            )
        )  # fmt: skip
        return self._obs(obs), reward, terminated, truncated, info


def torque_features(torques: Any, scale: ObservationScale) -> NDArray[np.float32]:
    """The entries of :class:`TorqueFeatures`, ``(d_u, d_l) / Tsl`` as float32, for
    ``torques`` of shape ``(2,)`` or ``(N, 2)`` (the single and the batched envs)."""
    return (np.asarray(torques, dtype=np.float64) / scale.torque).astype(np.float32)


class TorqueFeatures(gym.ObservationWrapper[NDArray[np.float32], Any, Any]):
    """Append the estimated disturbance torques ``(d_u, d_l) / Tsl`` to the features.

    The torques come from the estimator in the loop (its ``disturbance``, ``(2,)``
    [N m]: the encoder observer's :attr:`~observers.rotor.encoders.EncoderObserver.disturbance`),
    read after it has taken the step's measurement, so they belong to the same instant
    as ``x_hat``. ``d_l`` shifts the twist of the slip equilibrium by ``-d_l / k_theta``
    (12) and ``d_u + d_l`` its input by ``-(d_u + d_l) / km``: what a policy must undo
    to reject a load before the integral has learnt it. Scaled by the break-away torque
    (:attr:`ObservationScale.torque`), as the twist is by the break-away twist.

    Raises
    ------
    ValueError
        If the env has no estimator in the loop or its estimator estimates no torques.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams) -> None:
        super().__init__(env)
        self.estimator = _torque_estimator(env)
        self.scale = ObservationScale(params)
        n = int(np.prod(env.observation_space.shape or (0,)))
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n + 2,), dtype=np.float32)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        feats = np.asarray(observation, dtype=np.float32).reshape(-1)
        return np.concatenate((feats, torque_features(self.estimator.disturbance, self.scale)))


def push_frame(frames: NDArray[np.float64], y: Any, a: Any) -> None:
    """Shift the history ``frames`` (``(..., n_frames, 2)``, oldest first) by one and
    write the newest pair ``(y, a)`` last, in place (:class:`FrameStackFeatures`, one
    history or a batch of them)."""
    frames[..., :-1, :] = frames[..., 1:, :].copy()
    frames[..., -1, 0] = y
    frames[..., -1, 1] = a


def frame_stack_features(
    frames: NDArray[np.float64], omega_ref: Any, scale: ObservationScale
) -> NDArray[np.float32]:
    """The features of :class:`FrameStackFeatures`: the history ``frames`` flattened,
    then ``omega_ref/speed``, as float32 (``(2 n_frames + 1,)``, or a row per history)."""
    flat = frames.reshape((*frames.shape[:-2], -1))
    w = np.asarray(omega_ref, dtype=np.float64) / scale.speed
    return np.concatenate((flat, w[..., None]), axis=-1).astype(np.float32)


class FrameStackFeatures(gym.Wrapper[NDArray[np.float32], Any, Any, Any]):
    """Last ``n_frames`` pairs ``(y/twist, previous action)`` plus ``omega_ref/speed``.

    Output: ``2 n_frames + 1`` float32 entries, oldest first; at reset the history is
    filled with the first measurement and zero actions.
    """

    def __init__(self, env: gym.Env[Any, Any], params: RotorParams, n_frames: int = 8) -> None:
        super().__init__(env)
        if int(n_frames) != n_frames or n_frames < 1:
            raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
        self.n_frames = int(n_frames)
        self.scale = ObservationScale(params)
        self._frames = np.zeros((self.n_frames, 2))
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(2 * self.n_frames + 1,), dtype=np.float32
        )

    def _obs(self) -> NDArray[np.float32]:
        return frame_stack_features(self._frames, float(_base(self.env).omega_ref), self.scale)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._frames[:, 0] = float(np.asarray(obs).reshape(-1)[0]) / self.scale.twist
        self._frames[:, 1] = 0.0
        return self._obs(), info

    def step(self, action: Any) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        push_frame(self._frames, float(np.asarray(obs).reshape(-1)[0]) / self.scale.twist, a)
        return self._obs(), reward, terminated, truncated, info
