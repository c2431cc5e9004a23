"""``RotorFrictionObservedEncoders-v0`` as a native vector env: N plants, N encoder observers.

``gym.make_vec("RotorFrictionObservedEncoders-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` creates :class:`EncoderObservedVectorEnv`: the
plants are one :class:`rotor_gym.envs.vector.RotorFrictionVectorEnv` with
``observe_encoders=True`` (public API only), the observers one
:class:`~observers.rotor.encoders.EncoderObserver` per sub-env (a six-state observer with
two outputs has no compiled kernel; one per sub-env also lets each restart with its
episode). Sub-env ``i`` equals ``gym.make("RotorFrictionObservedEncoders-v0", ...)``
reset with seed ``s + i``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from observers.rotor.encoders import EncoderObserver
from observers.rotor.wrapper import ESTIMATE_BOUND, ObserverWrapper
from rotor_gym.envs.rotor_friction import Y_MAX, RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv

__all__ = ["EncoderObservedVectorEnv"]

F64 = NDArray[np.float64]


class EncoderObservedVectorEnv(VectorEnv[F64, NDArray[np.float32], NDArray[Any]]):
    """N copies of ``RotorFrictionObservedEncoders-v0`` stepped together.

    Each sub-env is the rotor with both encoder angles observed and the encoder observer
    in the loop; the observation is its estimate ``x^ = (x1^, x2^, x3^)``, ``(N, 3)``.
    Spaces, rewards, starts, episode ends, autoreset (``NEXT_STEP`` default, ``SAME_STEP``,
    ``DISABLED``), ``reset(seed=s)`` (sub-env ``i`` seeded ``s + i``) and the options
    ``"x0_hat"``, ``"state"``, ``"reset_mask"`` are those of
    :class:`observers.rotor.observed_vector.ObservedRotorVectorEnv`.

    Parameters
    ----------
    num_envs : int
        N >= 1.
    observer_kwargs : dict, optional
        Keyword arguments of :class:`~observers.rotor.wrapper.ObserverWrapper`
        (``nominal_params``, ``x0_hat``, ``substeps``, ``method``, ``y_interp``);
        ``measurement`` is ``"encoders"``.
    **env_kwargs
        Of :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv` (``observe_encoders``
        is forced to ``True``).

    Notes
    -----
    ``info`` as the SPR vector env (``"x_hat"``, ``"estimation_error"``,
    ``"y_saturated"``, ``"y_saturated_steps"``, with their ``"_key"`` masks) plus
    ``"theta_l_hat"`` ``(N,)`` and ``"torques_hat"`` ``(N, 2)``.

    Raises
    ------
    ValueError
        On ``observe_encoders=False``, another ``measurement`` or invalid arguments.
    """

    def __init__(
        self,
        num_envs: int = 1,
        observer_kwargs: dict[str, Any] | None = None,
        **env_kwargs: Any,
    ) -> None:
        okw = dict(observer_kwargs or {})
        if okw.setdefault("measurement", "encoders") != "encoders":
            raise ValueError(
                f"observer_kwargs['measurement'] must be 'encoders', got {okw['measurement']!r}"
            )
        if not env_kwargs.setdefault("observe_encoders", True):
            raise ValueError("RotorFrictionObservedEncoders-v0 needs observe_encoders=True")
        self.plant = RotorFrictionVectorEnv(num_envs, **env_kwargs)
        n = self.plant.num_envs
        self.num_envs = n
        # the single env's observer set-up (design, defaults, checks), once
        template = ObserverWrapper(
            RotorFrictionEnv(params=self.plant.params, dt=self.plant.dt, observe_encoders=True),
            **okw,
        )
        proto = template.encoder_observer
        assert proto is not None
        self.design = proto.design
        self.x0_hat: F64 = template.x0_hat.copy()
        self.observers = [
            EncoderObserver(proto.params, proto.dt, design=proto.design, **proto.options)
            for _ in range(n)
        ]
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

    @property
    def x_hat(self) -> F64:
        """Current estimates ``(N, 3)`` (a copy)."""
        return self._x_hat.copy()

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """Seeds of the sub-envs' generators (the plant vector env's)."""
        return self.plant.np_random_seed

    def reset(
        self,
        *,
        seed: int | list[int | None] | tuple[int | None, ...] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[F64, dict[str, Any]]:
        """Reset all sub-envs (or those of ``options["reset_mask"]``) and their observers.

        Raises
        ------
        ValueError
            On bad seeds or options (nothing is reset then).
        """
        n = self.num_envs
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
        opts = dict(options or {})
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
        self._restart(idx, x0[idx], obs[idx])
        self._sat_steps[idx] = 0
        self._done[idx] = False
        return self._x_hat.copy(), self._augment(info, obs[:, 0], idx)

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[F64, F64, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step the plants, then advance every observer with its applied ``u`` and new
        encoder sample (autoreset sub-envs restart their observer instead)."""
        obs, reward, terminated, truncated, info = self.plant.step(actions)
        mode = self.autoreset_mode
        u = np.asarray(info["u"], dtype=np.float64)
        resetting: NDArray[np.intp] | None = None
        if mode is AutoresetMode.NEXT_STEP and self._done.any():
            resetting = np.flatnonzero(self._done)  # the plant reset them in this step
        done = terminated | truncated
        if mode is AutoresetMode.SAME_STEP and bool(done.any()):
            fin = np.flatnonzero(done)
            meas_end = obs.copy()
            u_end = u.copy()
            for i in fin:
                meas_end[i] = info["final_obs"][i]
                u_end[i] = np.asarray(info["final_info"]["u"])[i]
            self._update(u_end, meas_end, self._all)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in fin:
                final_obs[i] = self._x_hat[i].copy()
            info["final_info"] = self._augment(info["final_info"], meas_end[:, 0], fin)
            info["final_obs"] = final_obs
            self._restart(fin, np.broadcast_to(self.x0_hat, (fin.size, 3)), obs[fin])
            self._sat_steps[fin] = 0
        else:
            keep = self._all if resetting is None else np.flatnonzero(~self._done)
            self._update(u, obs, keep)
        if resetting is not None:
            self._restart(
                resetting, np.broadcast_to(self.x0_hat, (resetting.size, 3)), obs[resetting]
            )
            self._sat_steps[resetting] = 0
        self._done = done if mode is not AutoresetMode.SAME_STEP else np.zeros_like(done)
        return (
            self._x_hat.copy(),
            reward,
            terminated,
            truncated,
            self._augment(info, obs[:, 0], None),
        )

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """The plant vector env's frame of sub-env 0 (``render_mode="rgb_array"``)."""
        return self.plant.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.plant.close()

    def _restart(self, idx: NDArray[np.intp], x0: F64, meas: F64) -> None:
        for j, i in enumerate(idx.tolist()):
            self._x_hat[i] = self.observers[i].reset(x0[j], meas[j])

    def _update(self, u: F64, meas: F64, idx: NDArray[np.intp]) -> None:
        for i in idx.tolist():
            self._x_hat[i] = self.observers[i].update([float(u[i])], meas[i])

    def _augment(
        self, info: dict[str, Any], y: F64, idx: NDArray[np.intp] | None
    ) -> dict[str, Any]:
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
        info["theta_l_hat"] = np.array([float(ob.theta_l) for ob in self.observers])
        info["_theta_l_hat"] = mask
        info["torques_hat"] = np.stack([ob.disturbance for ob in self.observers])
        info["_torques_hat"] = mask
        if "state" in info:
            err = np.asarray(info["state"], dtype=np.float64) - self._x_hat
            if idx is not None:
                err[~mask] = 0.0
            info["estimation_error"] = err
            info["_estimation_error"] = mask
        return info
