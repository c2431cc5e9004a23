"""``RotorFrictionObserved-v0`` as a native vector env: N plants and N SPR observers.

``gym.make_vec("RotorFrictionObserved-v0", num_envs=N, vectorization_mode="vector_entry_point")``
creates :class:`ObservedRotorVectorEnv`: the plants are
:class:`rotor_gym.envs.vector.RotorFrictionVectorEnv` (used through its public API only),
the observers one batched :class:`~observers.discrete.SPRObserver` stepped by the compiled
kernel (:mod:`observers.implicit_kernel`). Sub-env ``i`` equals
``ObservedRotorEnv(observer_kwargs, **env_kwargs)`` reset with seed ``s + i``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from observers.discrete import SPRObserver
from observers.lmi import SPRDesign
from observers.rotor.wrapper import ESTIMATE_BOUND, ObserverWrapper
from rotor_gym.envs.rotor_friction import Y_MAX, RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv

__all__ = ["ObservedRotorVectorEnv"]

F64 = NDArray[np.float64]


class ObservedRotorVectorEnv(VectorEnv[F64, NDArray[np.float32], NDArray[Any]]):
    """
    ## Description

    N copies of ``RotorFrictionObserved-v0`` stepped together: each sub-env is the rotor
    of ``RotorFriction-v0`` (exact nonsmooth physics, measured output ``y = x1``) with the
    SPR observer (5) in the loop, whose estimate ``x^ = (x1^, x2^, x3^)`` is the
    observation. Sub-env ``i`` behaves exactly like
    :class:`~observers.rotor.wrapper.ObservedRotorEnv` made with the same arguments
    (same physics and random streams, estimates equal to round-off, same episode ends).

    ## Action Space

    ``single_action_space = Box(-1, 1, (1,), float32)`` (the normalised motor voltage,
    ``u = 5 a`` V), ``action_space = Box(-1, 1, (N, 1), float32)``. Actions ``(N, 1)`` or
    ``(N,)``; values outside ``[-1, 1]`` are clipped; NaN/inf or a wrong shape raise
    ``ValueError`` before anything changes.

    ## Observation Space

    ``single_observation_space = Box(-1e6, 1e6, (3,), float64)``: the estimate ``x^``
    (twist, upper and lower disc speeds); ``observation_space`` its ``(N, 3)`` batch. The
    observer is fed only the applied voltage ``info["u"]`` and the measured ``y`` (with
    the plant's noise and quantization).

    ## Rewards

    The plant's: ``exp(-0.5 ((x3 - omega_ref)/reward_width)^2) - effort_weight a^2``
    (``0`` on the step of a ``NEXT_STEP`` autoreset).

    ## Starting State

    Plants as ``RotorFriction-v0`` (random pre-twist, seeded); every observer starts at
    ``x0_hat`` (default ``(3, 3, 3)``) with the reset sample of ``y``.

    ## Episode End

    As the plant: no termination, truncation after ``horizon`` seconds. Autoreset as the
    plant vector env (``autoreset_mode``: ``NEXT_STEP`` default, ``SAME_STEP``,
    ``DISABLED``); a sub-env's observer restarts with its plant.

    ## Arguments

    ```python
    gym.make_vec("RotorFrictionObserved-v0", num_envs=N,
                 vectorization_mode="vector_entry_point",
                 observer_kwargs=None, autoreset_mode="NextStep", **env_kwargs)
    ```

    * ``num_envs``: N >= 1.
    * ``observer_kwargs``: as ``RotorFrictionObserved-v0`` (keyword arguments of
      :class:`~observers.rotor.wrapper.ObserverWrapper`: ``gains``, ``certify``,
      ``nominal_params``, ``x0_hat``, ``substeps``, ``method``, ``y_interp``,
      ``decay_rate``), validated there; ``measurement`` must be ``"y"`` (the encoder
      observer is single-env only).
    * ``autoreset_mode``, ``max_episode_steps``: of
      :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`.
    * ``**env_kwargs``: of ``RotorFriction-v0`` as the plant vector env takes them
      (``params``, ``dt``, ``omega_ref``, ``horizon``, ``noise_std``, ``quantization``,
      ``reward_width``, ``effort_weight``, ``max_step``, ``render_mode="rgb_array"``).

    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list: one seed each).
    ``reset(options=...)``: ``"x0_hat"`` ``(N, 3)`` or ``(3,)`` initial estimates for this
    episode, ``"state"`` and ``"reset_mask"`` as the plant vector env (a masked reset
    restarts only those observers).

    ``info`` (``reset`` and ``step``; dict of arrays, each with its Gymnasium ``"_key"``
    mask): the plant's ``"state"`` ``(N, 3)``, ``"stuck"``, ``"u"``, ``"time"``, and
    ``"x_hat"`` ``(N, 3)`` (= the observation), ``"estimation_error"`` ``(N, 3)``
    (``state - x_hat``, for evaluation only), ``"y_saturated"`` ``(N,)`` bool (``y`` at the
    sensor limit) and ``"y_saturated_steps"`` ``(N,)`` int (such samples this episode).
    ``SAME_STEP`` adds ``"final_obs"`` (the final estimates) and ``"final_info"`` (the
    same keys for the finished sub-envs).

    Attributes: ``plant`` (the plant vector env), ``observer`` (the batched
    ``SPRObserver``, or ``None`` without the compiled kernel, when N single observers
    are stepped in turn), ``design`` (the LMI design or certificate of the gains),
    ``x0_hat``; ``states``, ``angles``, ``applied_voltage``, ``time``, ``x_hat``.

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        num_envs: int = 1,
        observer_kwargs: dict[str, Any] | None = None,
        **env_kwargs: Any,
    ) -> None:
        okw = dict(observer_kwargs or {})
        if okw.get("measurement", "y") != "y":
            raise ValueError(
                "observer_kwargs['measurement'] must be 'y' for the vector env (the encoder "
                f"observer is single-env only), got {okw['measurement']!r}"
            )
        self.plant = RotorFrictionVectorEnv(num_envs, **env_kwargs)
        n = self.plant.num_envs
        self.num_envs = n
        # the single env's observer set-up (gains, certificate, defaults, checks), once
        template = ObserverWrapper(
            RotorFrictionEnv(params=self.plant.params, dt=self.plant.dt), **okw
        )
        self.design: SPRDesign | None = template.design
        self.x0_hat: F64 = template.x0_hat.copy()
        self._template = template.observer
        batch = self._observer(np.tile(self.x0_hat, (n, 1)))
        self.observer: SPRObserver | None = batch if batch.uses_kernel else None
        self._singles = None
        if not batch.uses_kernel:  # no compiled kernel: N single observers in turn
            self._singles = [self._observer(self.x0_hat) for _ in range(n)]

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
            ``"reset_mask"`` as :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`.

        Returns
        -------
        obs : ndarray, shape (N, 3)
            The estimates.
        info : dict of arrays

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
        y = obs[:, 0]
        self._restart(idx, x0[idx], y[idx])
        self._sat_steps[idx] = 0
        self._done[idx] = False
        return self._x_hat.copy(), self._augment(info, y, idx)

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[F64, F64, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step the plants, then advance every observer with its applied ``u`` and new
        ``y`` (autoreset sub-envs restart their observer instead)."""
        obs, reward, terminated, truncated, info = self.plant.step(actions)
        mode = self.autoreset_mode
        u = info["u"]
        y = obs[:, 0]
        resetting: NDArray[np.intp] | None = None
        if mode is AutoresetMode.NEXT_STEP and self._done.any():
            resetting = np.flatnonzero(self._done)  # the plant reset them in this step
        done = terminated | truncated
        final = mode is AutoresetMode.SAME_STEP and bool(done.any())
        if final:
            # the finished sub-envs: observe their last sample, then restart on the reset one
            fin = np.flatnonzero(done)
            y_end = y.copy()
            y_end[fin] = [info["final_obs"][i][0] for i in fin]
            u_end = np.array(u, dtype=np.float64)  # info["u"] is the reset's 0 there
            u_end[fin] = np.asarray(info["final_info"]["u"])[fin]
            self._update(u_end, y_end)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in fin:
                final_obs[i] = self._x_hat[i].copy()
            final_info = self._augment(info["final_info"], y_end, fin)
            info["final_obs"] = final_obs
            info["final_info"] = final_info
            self._restart(fin, np.broadcast_to(self.x0_hat, (fin.size, 3)), y[fin])
            self._sat_steps[fin] = 0
        else:
            self._update(u, y)
        if resetting is not None:
            self._restart(
                resetting, np.broadcast_to(self.x0_hat, (resetting.size, 3)), y[resetting]
            )
            self._sat_steps[resetting] = 0
        self._done = done if mode is not AutoresetMode.SAME_STEP else np.zeros_like(done)
        return self._x_hat.copy(), reward, terminated, truncated, self._augment(info, y, None)

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """The plant vector env's frame of sub-env 0 (``render_mode="rgb_array"``)."""
        return self.plant.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.plant.close()

    # ----------------------------------------------------------------- helpers
    def _observer(self, x0: F64) -> SPRObserver:
        """An observer configured as the single env's (``x0``: its batch of estimates)."""
        t = self._template
        return SPRObserver(
            t.system, t.L, t.K, x0, t.dt, substeps=t.substeps, method=t.method, y_interp=t.y_interp
        )

    def _restart(self, idx: NDArray[np.intp], x0: F64, y0: F64) -> None:
        """Restart the observers ``idx`` at ``x0`` ``(k, 3)`` with the samples ``y0``."""
        if idx.size == 0:
            return
        if self.observer is not None:
            self.observer.restart(idx, x0, y0)
        else:
            assert self._singles is not None
            for j, i in enumerate(idx.tolist()):
                self._singles[i].reset(x0[j], y0[j : j + 1])
        self._x_hat[idx] = x0

    def _update(self, u: F64, y: F64) -> None:
        """Advance every observer one period."""
        if self.observer is not None:
            self._x_hat = self.observer.update(u, y)
        else:
            assert self._singles is not None
            for i, ob in enumerate(self._singles):
                self._x_hat[i] = ob.update([float(u[i])], y[i : i + 1])

    def _augment(
        self, info: dict[str, Any], y: F64, idx: NDArray[np.intp] | None
    ) -> dict[str, Any]:
        """The observed env's info keys, for all sub-envs (``idx is None``) or ``idx``."""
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
        if "state" in info:
            err = np.asarray(info["state"], dtype=np.float64) - self._x_hat
            if idx is not None:
                err[~mask] = 0.0
            info["estimation_error"] = err
            info["_estimation_error"] = mask
        return info
