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
from numpy.typing import NDArray

from observers.rotor.encoders import EncoderObserver
from observers.rotor.vector_base import ObservedVectorEnvBase
from observers.rotor.wrapper import ObserverWrapper
from rotor_gym.envs.rotor_friction import RotorFrictionEnv
from rotor_gym.envs.vector import RotorFrictionVectorEnv

__all__ = ["EncoderObservedVectorEnv"]

F64 = NDArray[np.float64]


class EncoderObservedVectorEnv(ObservedVectorEnvBase):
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
        self._init_shell()

    def _measurement(self, obs: NDArray[Any]) -> F64:
        """The encoder sample: the whole plant observation (both angles)."""
        return np.asarray(obs, dtype=np.float64)

    def _restart(self, idx: NDArray[np.intp], x0: F64, meas: F64) -> None:
        for j, i in enumerate(idx.tolist()):
            self._x_hat[i] = self.observers[i].reset(x0[j], meas[j])

    def _update(self, u: F64, meas: F64, idx: NDArray[np.intp]) -> None:
        for i in idx.tolist():
            self._x_hat[i] = self.observers[i].update([float(u[i])], meas[i])

    def _extra_info(self, info: dict[str, Any], mask: NDArray[np.bool_]) -> None:
        """``"theta_l_hat"`` ``(N,)`` and ``"torques_hat"`` ``(N, 2)``."""
        info["theta_l_hat"] = np.array([float(ob.theta_l) for ob in self.observers])
        info["_theta_l_hat"] = mask
        info["torques_hat"] = np.stack([ob.disturbance for ob in self.observers])
        info["_torques_hat"] = mask
