"""The shell shared by the observed vector envs: plant vector env, N observers, autoreset.

:class:`ObservedVectorEnvBase` holds what ``RotorFrictionObserved-v0``
(:class:`~observers.rotor.observed_vector.ObservedRotorVectorEnv`, SPR observers) and
``RotorFrictionObservedEncoders-v0``
(:class:`~observers.rotor.encoders_vector.EncoderObservedVectorEnv`, encoder observers)
have in common: the spaces, the ``x0_hat``/``reset_mask`` options of ``reset``, the
observer restarts of the three autoreset modes of
:class:`rotor_gym.envs.vector.RotorFrictionVectorEnv` and the observed env's ``info``
keys. A subclass builds ``plant`` and its observers, then calls :meth:`_init_shell`, and
implements :meth:`_measurement`, :meth:`_restart` and :meth:`_update`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from observers.rotor.wrapper import ESTIMATE_BOUND
from rotor_gym.envs.episode_spec import EpisodeSpec
from rotor_gym.envs.rotor_friction import Y_MAX
from rotor_gym.envs.vector import RotorFrictionVectorEnv
from rotor_gym.task import check_option_keys

__all__ = ["ObservedVectorEnvBase"]

F64 = NDArray[np.float64]


class ObservedVectorEnvBase(EpisodeSpec, VectorEnv[F64, NDArray[np.float32], NDArray[Any]]):
    """N plants (one :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`) with N
    observers in the loop; the observation is the estimates ``x^`` ``(N, 3)``.

    Subclasses set ``plant``, ``x0_hat`` (``(3,)``) and their observers, call
    :meth:`_init_shell`, and implement :meth:`_measurement` (what an observer is fed
    from a plant observation), :meth:`_restart` and :meth:`_update` (both writing
    ``_x_hat``). ``info`` gets the keys of :meth:`_augment` and those of
    :meth:`_extra_info`.
    """

    plant: RotorFrictionVectorEnv
    x0_hat: F64
    #: The names ``reset(options=...)`` accepts: ``"x0_hat"`` and the plant's.
    reset_option_keys: tuple[str, ...] = ("x0_hat", *RotorFrictionVectorEnv.reset_option_keys)
    max_steps = property(lambda self: self.plant.max_steps, doc="Episode length in steps.")

    def _init_shell(self) -> None:
        """Spaces, metadata and per-sub-env bookkeeping from ``plant`` and ``x0_hat``."""
        n = self.plant.num_envs
        self.num_envs = n
        self.autoreset_mode = self.plant.autoreset_mode
        self.metadata = {**self.plant.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = self.plant.render_mode
        self.single_action_space = self.plant.single_action_space
        self.action_space = self.plant.action_space
        self.single_observation_space = spaces.Box(
            -ESTIMATE_BOUND, ESTIMATE_BOUND, shape=(3,), dtype=np.float64
        )
        self.observation_space = batch_space(self.single_observation_space, n)
        self._x_hat = np.tile(self.x0_hat, (n, 1))
        self._sat_steps = np.zeros(n, dtype=np.int64)
        self._done = np.zeros(n, dtype=np.bool_)
        self._all = np.arange(n)

    # ----------------------------------------------------------------- subclass hooks
    def _measurement(self, obs: NDArray[Any]) -> F64:
        """What the observers are fed from plant observations ``obs`` (a batch
        ``(N, ...)`` or one sub-env's)."""
        raise NotImplementedError

    def _restart(self, idx: NDArray[np.intp], x0: F64, meas: F64) -> None:
        """Restart the observers ``idx`` at ``x0`` ``(k, 3)`` with their measurements
        ``meas`` (``k`` rows); write their estimates into ``_x_hat``."""
        raise NotImplementedError

    def _update(self, u: F64, meas: F64, idx: NDArray[np.intp]) -> None:
        """Advance the observers ``idx`` one period with the voltages ``u`` ``(N,)`` and
        measurements ``meas`` (``N`` rows) into ``_x_hat`` (a batched observer may advance
        all: the others are restarted right after)."""
        raise NotImplementedError

    def _extra_info(self, info: dict[str, Any], mask: NDArray[np.bool_]) -> None:
        """Add observer-specific ``info`` keys (with their ``mask``); none by default."""

    # ----------------------------------------------------------------- accessors
    @property
    def states(self) -> F64:
        """True states ``(N, 3)`` of the plants (for evaluation)."""
        return self.plant.states

    @property
    def angles(self) -> tuple[F64, F64]:
        """Disc angles ``(theta_u, theta_l)`` of the plants, each ``(N,)``."""
        return self.plant.angles

    @property
    def applied_voltage(self) -> F64:
        """Voltage applied over the last step, ``(N,)``."""
        return self.plant.applied_voltage

    @property
    def time(self) -> F64:
        """Episode time of each sub-env [s], ``(N,)``."""
        return self.plant.time

    @property
    def x_hat(self) -> F64:
        """Current estimates ``(N, 3)`` (a copy)."""
        return self._x_hat.copy()

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """Seeds of the sub-envs' generators (the plant vector env's)."""
        return self.plant.np_random_seed

    # ----------------------------------------------------------------- gym API
    def reset(
        self,
        *,
        seed: int | list[int | None] | tuple[int | None, ...] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[F64, dict[str, Any]]:
        """Reset all sub-envs (or those of ``options["reset_mask"]``) and their observers.

        Parameters
        ----------
        seed : int, list of (int or None), or None
            ``s`` seeds sub-env ``i`` with ``s + i``; a list gives one seed per sub-env.
        options : dict, optional
            ``"x0_hat"``: initial estimates ``(N, 3)`` or ``(3,)``; ``"state"`` and
            ``"reset_mask"`` as :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`;
            no other name.

        Returns
        -------
        obs : ndarray, shape (N, 3)
            The estimates.
        info : dict of arrays

        Raises
        ------
        ValueError
            On bad seeds or options, or an unknown option name (nothing is reset then).
        """
        n = self.num_envs
        opts = check_option_keys(options, self.reset_option_keys, type(self).__name__)
        x0 = np.broadcast_to(self.x0_hat, (n, 3))
        if "x0_hat" in opts:
            raw = opts.pop("x0_hat")
            try:
                x0 = np.array(raw, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"options['x0_hat'] must be numeric, got {raw!r}") from None
            if x0.shape == (3,):
                x0 = np.broadcast_to(x0, (n, 3))
            if x0.shape != (n, 3) or not np.all(np.isfinite(x0)):
                raise ValueError(
                    f"options['x0_hat'] must be a finite array of shape ({n}, 3) or (3,), "
                    f"got {raw!r}"
                )
        obs, info = self.plant.reset(seed=seed, options=opts or None)
        mask = opts.get("reset_mask")
        idx = self._all if mask is None else np.flatnonzero(mask)
        self._restart(idx, x0[idx], self._measurement(obs)[idx])
        self._sat_steps[idx] = 0
        self._done[idx] = False
        return self._x_hat.copy(), self._augment(info, obs[:, 0], idx)

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[F64, F64, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step the plants, then advance every observer with its applied ``u`` and new
        measurement (autoreset sub-envs restart their observer instead)."""
        obs, reward, terminated, truncated, info = self.plant.step(actions)
        mode = self.autoreset_mode
        u = np.asarray(info["u"], dtype=np.float64)
        meas = self._measurement(obs)
        resetting: NDArray[np.intp] | None = None
        if mode is AutoresetMode.NEXT_STEP and self._done.any():
            resetting = np.flatnonzero(self._done)  # the plant reset them in this step
        done = terminated | truncated
        if mode is AutoresetMode.SAME_STEP and bool(done.any()):
            # the finished sub-envs: observe their last sample, then restart on the reset one
            fin = np.flatnonzero(done)
            meas_end = meas.copy()
            u_end = u.copy()  # info["u"] is the reset's 0 there
            final_u = np.asarray(info["final_info"]["u"])
            for i in fin:
                meas_end[i] = self._measurement(np.asarray(info["final_obs"][i]))
                u_end[i] = final_u[i]
            self._update(u_end, meas_end, self._all)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in fin:
                final_obs[i] = self._x_hat[i].copy()
            y_end = meas_end if meas_end.ndim == 1 else meas_end[:, 0]
            info["final_info"] = self._augment(info["final_info"], y_end, fin)
            info["final_obs"] = final_obs
            self._restart(fin, np.broadcast_to(self.x0_hat, (fin.size, 3)), meas[fin])
            self._sat_steps[fin] = 0
        else:
            keep = self._all if resetting is None else np.flatnonzero(~self._done)
            self._update(u, meas, keep)
        if resetting is not None:
            self._restart(
                resetting, np.broadcast_to(self.x0_hat, (resetting.size, 3)), meas[resetting]
            )
            self._sat_steps[resetting] = 0
        self._done = done if mode is not AutoresetMode.SAME_STEP else np.zeros_like(done)
        info = self._augment(info, obs[:, 0], None)
        return self._x_hat.copy(), reward, terminated, truncated, info

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """The plant vector env's frames, one per sub-env (``render_mode="rgb_array"``)."""
        return self.plant.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.plant.close()

    # ----------------------------------------------------------------- info
    def _augment(
        self, info: dict[str, Any], y: F64, idx: NDArray[np.intp] | None
    ) -> dict[str, Any]:
        """The observed env's info keys, for all sub-envs (``idx is None``) or ``idx``:
        ``"x_hat"``, ``"y_saturated"``, ``"y_saturated_steps"``, :meth:`_extra_info`'s,
        and ``"estimation_error"`` where the plant gives ``"state"``."""
        n = self.num_envs
        if idx is None:
            mask = np.ones(n, dtype=np.bool_)
            sat = np.abs(y) >= Y_MAX
            self._sat_steps += sat
        else:
            mask = np.zeros(n, dtype=np.bool_)
            mask[idx] = True
            sat = np.zeros(n, dtype=np.bool_)
            sat[idx] = np.abs(y[idx]) >= Y_MAX
            self._sat_steps[idx] += sat[idx]
        info["x_hat"] = self._x_hat.copy()
        info["_x_hat"] = mask
        info["y_saturated"] = sat
        info["_y_saturated"] = mask
        info["y_saturated_steps"] = self._sat_steps.copy()
        info["_y_saturated_steps"] = mask
        self._extra_info(info, mask)
        if "state" in info:
            err = np.asarray(info["state"], dtype=np.float64) - self._x_hat
            if idx is not None:
                err[~mask] = 0.0
            info["estimation_error"] = err
            info["_estimation_error"] = mask
        return info
