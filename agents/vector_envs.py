"""Batched policy envs: the features of :mod:`agents.envs` over a vector env of rotors.

:class:`PolicyVectorEnv` is the ``vector_entry_point`` of every id of
:data:`agents.envs.ids.POLICY_ENVS`::

    envs = gym.make_vec("RotorFrictionObservedIntegral-v0", num_envs=16,
                        vectorization_mode="vector_entry_point", horizon=10.0)

Sub-env ``i`` is the single policy env of the same id (:func:`agents.envs.policy_env`)
reset with seed ``s + i``: the same set-point draws (:func:`agents.envs.setpoint_rng`),
starts, observer estimates, features and rewards, step for step
(``tests/agents/test_sb3_adapter.py`` compares them through the SB3 adapter). The rotors, and
the SPR observers where the policy env has one, are stepped by a native vector env:
``RotorFriction-v0``'s, or ``RotorFrictionObserved-v0``'s (plants and observers together);
an estimator of :data:`observers.rotor.factory.ESTIMATORS`
(``observer_kwargs={"estimator": ...}``, built by the same
:func:`~observers.rotor.factory.build_estimator` as the single env's) runs beside
``RotorFriction-v0``'s: one batch where the estimator restarts single rows, else one
instance per sub-env. The features,
the set-points, the reward at each sub-env's set-point and the training-only shaping are
computed here on ``(N, ...)`` arrays.

Autoreset is Gymnasium's ``NEXT_STEP`` (the default, as the plain vector env) or
``DISABLED``; ``reset(options={"reset_mask": m})`` resets only the sub-envs of ``m``
(which is how :class:`agents.vec_env.SB3VecEnv` gives SB3 its same-step resets).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from agents.envs.factory import (
    _check_x0_hat,
    feedforward_of,
    split_observer_kwargs,
    training_defaults,
    with_default_estimator,
)
from agents.envs.features import (
    INTEGRAL_BAND,
    INTEGRAL_CLIP,
    ObservationScale,
    check_torque_estimator,
    feedforward_action,
    frame_stack_features,
    integrate_speed_error,
    push_frame,
    setpoint_features,
    shaped_reward,
    slip_state,
    torque_features,
    torque_feedforward_action,
)
from agents.envs.ids import BASE_ENV_ID, POLICY_ENVS, policy_env_id
from agents.envs.residual import residual_context, residual_lqi
from agents.envs.setpoints import (
    START_MOVING,
    START_PLANT,
    TRAINING_RANDOMIZE,
    check_randomize,
    randomize_tuple,
    setpoint_rng,
    start_kind,
)
from rotor_gym.envs.episode_spec import EpisodeSpec
from rotor_gym.rewards import exp_in_place, stick_slip_reward
from rotor_gym.task import check_option_keys, option_keys

__all__ = ["OBSERVED_ENV_ID", "PolicyVectorEnv"]

OBSERVED_ENV_ID = "RotorFrictionObserved-v0"
F64 = NDArray[np.float64]


class PolicyVectorEnv(
    EpisodeSpec, VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]
):
    """``num_envs`` policy envs of one id, batched (see the module docstring).

    Parameters
    ----------
    num_envs : int
        Number of sub-envs ``N``.
    env_id : str
        The policy env: a registered id or its alias
        (:func:`agents.envs.ids.policy_env_id`); the registry's ``kwargs`` give it.
    randomize, shaping, n_frames, observer_kwargs, nominal_params
        As :func:`agents.envs.policy_env`.
    autoreset_mode : AutoresetMode or str
        ``"NextStep"`` (default) or ``"Disabled"``.
    **env_kwargs
        Keyword arguments of ``RotorFriction-v0`` (the plant), shared by all sub-envs
        (``param_ranges`` and ``disturbance`` included), and ``plant_params`` (one
        :class:`~rotor_gym.RotorParams` per sub-env) of
        :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`; the observer and the scales
        stay on ``nominal_params`` (default: ``params``).

    Attributes
    ----------
    env_id : str
        The registered id.
    omega_ref : ndarray, shape (N,)
        Set-point of each sub-env [rad/s].
    z : ndarray, shape (N,)
        Integral of the speed error (``RotorFrictionObservedIntegral-v0``;
        :class:`~agents.envs.features.IntegralErrorFeature`).
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    max_steps = property(lambda self: self.inner.max_steps, doc="Episode length in steps.")

    def __init__(
        self,
        num_envs: int = 1,
        *,
        env_id: str | None = None,
        randomize: Mapping[str, float] | Sequence[float] | None = TRAINING_RANDOMIZE,
        shaping: float | None = None,
        n_frames: int = 8,
        observer_kwargs: dict[str, Any] | None = None,
        nominal_params: Any = None,
        feedforward: bool | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **env_kwargs: Any,
    ) -> None:
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if env_id is None:
            raise ValueError("env_id is required: the policy env's registered id or alias")
        self.env_id = policy_env_id(env_id)
        spec = self._spec = POLICY_ENVS[self.env_id]
        # the id's training settings under the given arguments (as the single env's)
        shaping, env_kwargs = training_defaults(self.env_id, shaping, env_kwargs)
        self.feedforward = feedforward_of(self.env_id, feedforward)
        self._ff_w = np.full(int(num_envs), np.nan)  # set-points of the cached feed-forward
        self._ff = np.zeros(int(num_envs))
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be 'NextStep' or 'Disabled', got {autoreset_mode!r}"
            ) from None
        if mode == AutoresetMode.SAME_STEP:
            raise ValueError(
                "autoreset_mode='SameStep' is not supported by the batched policy envs; use "
                "'NextStep' (SB3VecEnv gives SB3 its same-step resets from it)"
            )
        if not (isinstance(shaping, (int, float)) and np.isfinite(shaping) and shaping >= 0.0):
            raise ValueError(f"shaping must be a finite number >= 0, got {shaping!r}")
        if spec.features == "framestack" and (
            isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1
        ):
            raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
        rnd = randomize_tuple(randomize)
        self.randomize = None if rnd is None else check_randomize(*rnd)
        n = self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}

        # the plant's arguments, validated by one single env (also the model's constants;
        # plant_params, one parameter set per sub-env, is the vector env's alone)
        single_kwargs = {k: v for k, v in env_kwargs.items() if k != "plant_params"}
        probe: Any = gym.make(BASE_ENV_ID, **single_kwargs).unwrapped
        self.params, self.dt = probe.params, float(probe.dt)
        self.reward_width, self.effort_weight = (
            float(probe.reward_width),
            float(probe.effort_weight),
        )
        self.render_mode = probe.render_mode
        default_w = float(probe.omega_ref)
        probe.close()
        nominal = nominal_params if nominal_params is not None else self.params
        self.nominal = nominal
        self.scale = ObservationScale(nominal)
        self.shaping = float(shaping)
        self.n_frames = int(n_frames)

        base = spec.base
        name, est_options, okw = split_observer_kwargs(
            with_default_estimator(self.env_id, observer_kwargs)
        )
        if name is not None and base != "x_hat":
            raise ValueError(
                f"observer_kwargs['estimator'] needs a policy env that observes x_hat, "
                f"not {self.env_id!r}"
            )
        self._estimators: list[Any] = []
        self._batched = False
        self.inner: Any
        if name is not None:
            # the estimator of the factory, fed by the native vector env: one batch of N
            # for an estimator that restarts single rows (restart()), else one per sub-env
            from observers.rotor.factory import build_estimator

            first = build_estimator(name, est_options, nominal, self.dt)
            self._measurement = first.measurement
            self._x0 = _check_x0_hat(okw.get("x0_hat", (3.0, 3.0, 3.0)), "x0_hat")
            self._batched = callable(getattr(first, "restart", None))
            if self._batched:
                from observers.rotor.estimator import measurement_width

                width = measurement_width(self._measurement)
                first.reset(np.tile(self._x0, (n, 1)), np.zeros((n, width)))
                self._estimators = [first]
            else:
                self._estimators = [first] + [
                    build_estimator(name, est_options, nominal, self.dt) for _ in range(n - 1)
                ]
            self._xhat = np.zeros((n, 3))
            ekw = dict(env_kwargs)
            if self._measurement == "encoders":
                ekw["observe_encoders"] = True
            self.inner = gym.make_vec(
                BASE_ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                autoreset_mode=mode, **ekw,
            )  # fmt: skip
        elif base == "x_hat":
            # N plants and N SPR observers stepped together (observers.rotor.observed_vector)
            self.inner = gym.make_vec(
                OBSERVED_ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                autoreset_mode=mode, observer_kwargs={"nominal_params": nominal, **okw},
                **env_kwargs,
            )  # fmt: skip
        else:
            self.inner = gym.make_vec(
                BASE_ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                autoreset_mode=mode, **env_kwargs,
            )  # fmt: skip
        inner_keys = option_keys(self.inner) or ()
        own = ("omega_ref", "state", "reset_mask") + (("x0_hat",) if self._estimators else ())
        #: The names ``reset(options=...)`` accepts: the set-point, the inner vector env's
        #: (``x0_hat`` with an observer in the loop).
        self.reset_option_keys: tuple[str, ...] = tuple(dict.fromkeys(own + inner_keys))
        if spec.torques:
            check_torque_estimator(self._estimators[0] if self._estimators else None, self.env_id)
        # a residual on the LQI: one controller per sub-env (the single env's LQIResidual)
        residual = spec.residual and self.feedforward
        self._lqis = [residual_lqi() for _ in range(n)] if residual else []
        if self._lqis and not self._estimators:
            raise ValueError(f"{self.env_id} needs an estimator in the loop for its LQI")
        dim = spec.size(self.n_frames)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

        self.omega_ref = np.full(n, default_w)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._pending = np.zeros(n, dtype=np.bool_)  # finished last step: NEXT_STEP reset
        self.z = np.zeros(n)  # observer-integral
        self._err = np.zeros(n)
        self._band = INTEGRAL_BAND * self.scale.speed  # IntegralErrorFeature's defaults
        self._zlim = INTEGRAL_CLIP * self.scale.twist
        self._frames = np.zeros((n, self.n_frames, 2))  # framestack: (y/twist, a)

    # ------------------------------------------------------------------ gym API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs (or those of ``options["reset_mask"]``).

        ``seed``: ``s`` seeds sub-env ``i`` with ``s + i``, or one seed per sub-env.
        ``options``: ``"omega_ref"`` (scalar or ``(N,)``) instead of the drawn
        set-points, ``"state"`` (initial state, no start at rest), ``"reset_mask"``, and
        whatever the inner vector env accepts (``"x0_hat"`` for the observed ones): the
        names of :attr:`reset_option_keys`; any other raises ``ValueError``, nothing reset.
        """
        n = self.num_envs
        opts = check_option_keys(options, self.reset_option_keys, self.env_id)
        mask = opts.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},)")
        elif not mask.any():
            raise ValueError("options['reset_mask'] must contain at least one True")
        seeds = self._seeds(seed)
        w_opt = opts.pop("omega_ref", None)
        if w_opt is not None:
            w_arr = np.broadcast_to(np.asarray(w_opt, dtype=np.float64), (n,))
            if not np.all(np.isfinite(w_arr)):
                raise ValueError(f"options['omega_ref'] must be finite, got {w_opt!r}")
        x0 = None
        if self._estimators:
            x0 = (
                self._x0
                if "x0_hat" not in opts
                else _check_x0_hat(opts.pop("x0_hat"), 'options["x0_hat"]')
            )
        inner_opts = dict(opts)
        if not mask.all():
            inner_opts["reset_mask"] = mask
        obs, info = self.inner.reset(seed=seeds, options=inner_opts or None)
        rest = self._draw(mask, seeds, given_state="state" in opts)
        if w_opt is not None:
            self.omega_ref[mask] = w_arr[mask]
        obs, info = self._rest(obs, info, rest, opts)
        self._pending[mask] = False
        if x0 is not None:
            obs = self._estimate(obs, info, mask, x0, None)
        self._reset_lqis(mask)
        return self._features(obs, info, mask, None), info

    def step(
        self, actions: Any
    ) -> tuple[NDArray[np.float32], F64, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step all sub-envs; sub-envs that finished last step are reset (NEXT_STEP)."""
        if self._lqis:  # the single env's LQIResidual, row by row
            raw = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
            torques = self._torques() if self._spec.torques else [None] * self.num_envs
            rows = zip(self._lqis, self._xhat, torques, strict=True)
            lqi = np.array([float(c(x, torques=d)[0]) for c, x, d in rows])
            actions = np.clip(raw + lqi, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        elif self.feedforward:  # the single env's SetpointFeedforward, row by row
            if not np.array_equal(self._ff_w, self.omega_ref):  # new set-points only
                self._ff_w = self.omega_ref.copy()
                self._ff = feedforward_action(self.nominal, self._ff_w)
            raw = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
            ff = self._ff
            if self._spec.torques:  # the estimate the observation came from
                ff = ff + torque_feedforward_action(self.nominal, self._torques())
            actions = np.clip(raw + ff, -1.0, 1.0).astype(np.float32).reshape(-1, 1)
        obs, _, terminated, truncated, info = self.inner.step(actions)
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        pend = self._pending.copy()
        if pend.any():
            rest = self._draw(pend, [None] * self.num_envs, given_state=False)
            obs, info = self._rest(obs, info, rest, {})
        if self._estimators:
            obs = self._estimate(
                obs, info, pend, self._x0, np.asarray(info["u"], dtype=np.float64)
            )
        self._reset_lqis(pend)
        x3 = np.asarray(info["state"], dtype=np.float64)[:, 2]
        w = self.omega_ref
        reward: F64 = stick_slip_reward(  # type: ignore[call-overload]
            x3, w, a, self.reward_width, self.effort_weight, exp=exp_in_place
        )
        reward[pend] = 0.0
        if self.shaping > 0.0:
            info["env_reward"] = reward.copy()
            reward = shaped_reward(reward, x3, w, self.shaping, self.scale.speed)
            reward[pend] = 0.0
        feats = self._features(obs, info, pend, a)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending = np.logical_or(terminated, truncated)
        return feats, reward, terminated, truncated, info

    def render(self) -> Any:
        """The inner vector env's frames, one per sub-env."""
        return self.inner.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.inner.close()

    # ------------------------------------------------------------------ internals
    def _seeds(self, seed: Any) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed must be an int, None or {n} seeds, got {seed!r}")
        return [None if s is None else int(s) for s in seeds]

    def _draw(
        self, mask: NDArray[np.bool_], seeds: list[int | None], given_state: bool
    ) -> NDArray[np.int8]:
        """New set-points of the sub-envs of ``mask``; the start kind of each
        (:func:`~agents.envs.setpoints.start_kind`; ``START_PLANT``: the plant's own)."""
        kinds = np.zeros(self.num_envs, dtype=np.int8)
        if self.randomize is None:
            return kinds
        low, high, p_rest, p_slip = self.randomize
        for i in np.flatnonzero(mask).tolist():
            rng = self._rngs[i]
            if seeds[i] is not None or rng is None:
                rng = self._rngs[i] = setpoint_rng(seeds[i])
            self.omega_ref[i] = float(rng.uniform(low, high))
            kind = start_kind(float(rng.uniform()), p_rest, p_slip)
            kinds[i] = START_PLANT if given_state else kind
        return kinds

    def _rest(
        self, obs: Any, info: dict[str, Any], kinds: NDArray[np.int8], opts: dict[str, Any]
    ) -> tuple[Any, dict[str, Any]]:
        """Restart the sub-envs of ``kinds`` other than ``START_PLANT`` at the paper's
        ``x(0) = 0`` or the slip equilibrium of their set-point (with the reset's other
        ``opts``, as :class:`agents.envs.setpoints.SetpointRandomizer`)."""
        restart = kinds != START_PLANT
        if not restart.any():
            return obs, info
        states = np.zeros((self.num_envs, 3))
        for i in np.flatnonzero(kinds == START_MOVING).tolist():  # row by row: the single
            states[i] = slip_state(self.params, float(self.omega_ref[i]))  # env's numbers
        opts = {**opts, "reset_mask": restart, "state": states}
        obs2, info2 = self.inner.reset(options=opts)
        obs = np.array(obs, copy=True)
        obs[restart] = np.asarray(obs2)[restart]
        return obs, _merge_rows(info, info2, restart)

    def _estimate(
        self,
        obs: Any,
        info: dict[str, Any],
        new: NDArray[np.bool_],
        x0: F64,
        u: F64 | None,
    ) -> F64:
        """Restart the estimators of ``new``, advance the others with ``u`` (None: the
        others keep their estimate); ``info`` gains ``x_hat``/``estimation_error``."""
        kind = self._measurement
        m = np.asarray(info["state"] if kind == "state" else obs, dtype=np.float64)
        m = m[:, :3] if kind != "y" else m[:, :1]
        if self._batched:  # one estimator for the batch: advance all, restart the new
            est = self._estimators[0]
            if u is not None:
                self._xhat = est.update(u[:, None], m)
            idx = np.flatnonzero(new)
            if idx.size:
                est.restart(idx, np.tile(x0, (idx.size, 1)), m[idx])
                self._xhat = est.x_hat
        else:
            for i, est in enumerate(self._estimators):
                if new[i]:
                    self._xhat[i] = est.reset(x0, m[i].copy())
                elif u is not None:
                    self._xhat[i] = est.update(u[i : i + 1], m[i].copy())
        info["x_hat"] = self._xhat.copy()
        info["estimation_error"] = np.asarray(info["state"], dtype=np.float64) - self._xhat
        return self._xhat.copy()

    def _features(
        self, obs: Any, info: dict[str, Any], new: NDArray[np.bool_], a: F64 | None
    ) -> NDArray[np.float32]:
        """Scaled policy observation; ``new``: sub-envs (re)started now."""
        s, w = self.scale, self.omega_ref
        if self._spec.features == "framestack":
            y = np.asarray(obs, dtype=np.float64)[:, 0] / s.twist
            fr = self._frames
            if a is not None:
                push_frame(fr, y, a)
            fr[new, :, 0] = y[new, None]
            fr[new, :, 1] = 0.0
            return frame_stack_features(fr, w, s)
        if self._spec.base == "state":
            x = np.asarray(info["state"], dtype=np.float64)
        else:
            x = np.asarray(obs, dtype=np.float64)
        f = setpoint_features(x, w, s)
        if self._spec.features != "integral":
            return f
        if a is not None:  # the step's error: that of the observation the action saw
            self.z = integrate_speed_error(
                self.z, self._err, np.asarray(info["u"], dtype=np.float64), dt=self.dt,
                z_max=self._zlim, windup=self._spec.windup, band=self._band,
                u_max=float(self.params.u_max),
            )  # fmt: skip
        self.z[new] = 0.0
        self._err = f[:, 4].astype(np.float64) * s.speed
        f = np.concatenate((f, (self.z / s.twist).astype(np.float32)[:, None]), axis=1)
        if not self._spec.torques:
            return f
        return np.concatenate((f, torque_features(self._torques(), s)), axis=1)

    def _reset_lqis(self, rows: NDArray[np.bool_]) -> None:
        """Redesign the residual's LQI of the sub-envs of ``rows`` for their set-points."""
        for i in np.flatnonzero(rows).tolist() if self._lqis else ():
            self._lqis[i].reset(residual_context(self.omega_ref[i], self.dt, self.nominal))

    def _torques(self) -> F64:
        """The estimated disc torques ``(N, 2)`` of the estimators in the loop."""
        if self._batched:
            return np.asarray(self._estimators[0].disturbance, dtype=np.float64)
        return np.stack([np.asarray(e.disturbance, dtype=np.float64) for e in self._estimators])


def _merge_rows(
    info: dict[str, Any], new: dict[str, Any], rows: NDArray[np.bool_]
) -> dict[str, Any]:
    """``info`` with the ``rows`` of every key of ``new`` it has (nested dicts, such as
    ``"params"``, key by key); the ``"_key"`` masks stay ``info``'s."""
    for key, value in new.items():
        if key.startswith("_") or key not in info:
            continue
        if isinstance(value, dict):
            info[key] = _merge_rows(dict(info[key]), value, rows)
            continue
        arr = np.array(info[key], copy=True)
        arr[rows] = np.asarray(value)[rows]
        info[key] = arr
    return info
