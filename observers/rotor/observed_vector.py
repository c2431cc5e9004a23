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
from numpy.typing import NDArray

from observers.discrete import SPRObserver
from observers.lmi import SPRDesign
from observers.rotor.vector_base import ObservedVectorEnvBase
from observers.rotor.wrapper import ObserverWrapper
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv

__all__ = ["ObservedRotorVectorEnv"]

F64 = NDArray[np.float64]


class ObservedRotorVectorEnv(ObservedVectorEnvBase):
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
                 observer_kwargs=None, observer_threads=None, autoreset_mode="NextStep",
                 **env_kwargs)
    ```

    * ``num_envs``: N >= 1.
    * ``observer_kwargs``: as ``RotorFrictionObserved-v0`` (keyword arguments of
      :class:`~observers.rotor.wrapper.ObserverWrapper`: ``gains``, ``certify``,
      ``nominal_params``, ``x0_hat``, ``substeps``, ``method``, ``y_interp``,
      ``decay_rate``), validated there; ``measurement`` must be ``"y"`` (the encoder
      observer has its own vector env, ``RotorFrictionObservedEncoders-v0``:
      :class:`~observers.rotor.encoders_vector.EncoderObservedVectorEnv`).
    * ``observer_threads``: threads that step the observers
      (:class:`~observers.discrete.SPRObserver` ``threads``): ``None`` (default) splits
      the batch into blocks of at least ``observers.threads.MIN_BLOCK`` (2048) observers,
      one per CPU at most, stepped at once; ``1`` keeps everything on the calling thread.
      The estimates are bit-identical either way.
    * ``autoreset_mode``, ``max_episode_steps``: of
      :class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv`.
    * ``**env_kwargs``: of ``RotorFriction-v0`` as the plant vector env takes them
      (``params``, ``dt``, ``omega_ref``, ``horizon``, ``noise_std``, ``quantization``,
      ``reward_width``, ``effort_weight``, ``max_step``, ``param_ranges``,
      ``disturbance``, ``plant_params``, ``render_mode="rgb_array"``). The observers are
      designed on ``params`` (or ``observer_kwargs["nominal_params"]``), never on a
      sub-env's drawn or given plant parameters.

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
        observer_threads: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        t = observer_threads
        if t is not None and (type(t) is bool or not isinstance(t, (int, np.integer)) or t < 1):
            raise ValueError(f"observer_threads must be an int >= 1 or None, got {t!r}")
        okw = dict(observer_kwargs or {})
        if okw.get("measurement", "y") != "y":
            raise ValueError(
                "observer_kwargs['measurement'] must be 'y' for this vector env (the encoder "
                "observer's is RotorFrictionObservedEncoders-v0's, "
                f"observers.rotor.encoders_vector), got {okw['measurement']!r}"
            )
        self.plant = RotorFrictionVectorEnv(num_envs, **env_kwargs)
        n = self.plant.num_envs
        # the single env's observer set-up (gains, certificate, defaults, checks), once
        template = ObserverWrapper(
            RotorFrictionEnv(params=self.plant.params, dt=self.plant.dt), **okw
        )
        self.design: SPRDesign | None = template.design
        self.x0_hat: F64 = template.x0_hat.copy()
        self._template = template.observer
        self._threads = observer_threads
        batch = self._observer(np.tile(self.x0_hat, (n, 1)), observer_threads)
        self.observer: SPRObserver | None = batch if batch.uses_kernel else None
        self._singles = None
        if not batch.uses_kernel:  # no compiled kernel: N single observers in turn
            self._singles = [self._observer(self.x0_hat) for _ in range(n)]

        self._init_shell()

    # ----------------------------------------------------------------- helpers
    def _observer(self, x0: F64, threads: int | None = 1) -> SPRObserver:
        """An observer configured as the single env's (``x0``: its batch of estimates)."""
        t = self._template
        return SPRObserver(
            t.system,
            t.L,
            t.K,
            x0,
            t.dt,
            substeps=t.substeps,
            method=t.method,
            y_interp=t.y_interp,
            threads=threads,
        )

    def _measurement(self, obs: NDArray[Any]) -> F64:
        """The measured ``y``: the first (only) entry of the plant observation."""
        return np.asarray(obs[..., 0], dtype=np.float64)

    def _restart(self, idx: NDArray[np.intp], x0: F64, meas: F64) -> None:
        """Restart the observers ``idx`` at ``x0`` ``(k, 3)`` with the samples ``meas``."""
        if idx.size == 0:
            return
        if self.observer is not None:
            self.observer.restart(idx, x0, meas)
        else:
            assert self._singles is not None
            for j, i in enumerate(idx.tolist()):
                self._singles[i].reset(x0[j], meas[j : j + 1])
        self._x_hat[idx] = x0

    def _update(self, u: F64, meas: F64, idx: NDArray[np.intp]) -> None:
        """Advance the observers one period: the batched observer all of them (those
        outside ``idx`` are restarted right after), the single ones those of ``idx``."""
        if self.observer is not None:
            self._x_hat = self.observer.update(u, meas)
        else:
            assert self._singles is not None
            for i in idx.tolist():
                self._x_hat[i] = self._singles[i].update([float(u[i])], meas[i : i + 1])
