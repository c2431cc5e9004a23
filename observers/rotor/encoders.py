"""The encoder observer: both disc angles measured, unknown constant torques on both discs.

Why: at a slip equilibrium ``k_theta x1 = Tfl(x3)`` (12), so with an unknown friction law
``y = x1`` does not determine ``x3``: the SPR observer on ``y`` alone is biased under
friction mismatch whatever its gains. The rotor's incremental encoders measure
``theta_u`` and ``theta_l`` (``y`` is their difference), and ``theta_l' = x3`` makes the
lower-disc speed observable without the friction law.

Model (a :func:`~observers.disturbance.augment_disturbances` instance). State
``z = (x1, x2, x3, theta_l, d_u, d_l)``::

    x1' = x2 - x3
    x2' = (km u - k_theta x1 - bup x2 + d_u) / Ju
    x3' in (k_theta x1 - T~fl(x3) - m x3 + d_l) / Jl              (12), (14)
    theta_l' = x3,   d_u' = 0,   d_l' = 0
    outputs: theta_u = x1 + theta_l,  theta_l

``d_u`` stands for drive mismatch (``km``, ``bup``, ``Ju``: a torque on the upper disc),
``d_l`` for friction-level mismatch (``Tsl``, ``T1``, ``T2``, ``bl``: a torque on the lower
disc). Both are constant in a steady slip, which is what the closed loop needs;
inertia errors act only while accelerating. ``d_l`` enters exactly where the friction
does (matched), so the strict SPR condition is impossible (see
:mod:`observers.disturbance`) and the semi-definite certificate is shipped instead.

Quantization: a floor quantizer offsets both angles by the same mean ``-q/2``; a common
offset of ``theta_u`` and ``theta_l`` is absorbed by ``theta_l^`` alone (``x1 = theta_u -
theta_l`` is unchanged), so it biases none of ``x1, x2, x3``. What remains is the
zero-mean part (``|.| < q``, std ``q/sqrt(12)`` per angle), filtered like noise.
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.discrete import SPRObserver
from observers.disturbance import (
    AugmentedLureSystem,
    DisturbanceObserverDesign,
    augment_disturbances,
    design_disturbance_observer,
)
from observers.lure import LureSystem
from observers.rotor.estimator import check_batch_signal, check_dt, check_params, check_state
from observers.rotor.model import RotorFriction
from observers.validation import real_number
from rotor_gym.friction import loop_transform
from rotor_gym.lure import lure_matrices
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = [
    "ENCODER_TUNING",
    "EncoderObserver",
    "encoder_design",
    "rotor_encoder_system",
]

#: Default tuning of :func:`encoder_design` (see docs/observers.md for the trade-off).
ENCODER_TUNING: dict[str, float] = {
    "torque_drift": 0.1,  # N m / sqrt(s): white-noise intensity of d_u, d_l
    "acceleration_noise": 0.03,  # rad/s^2 / sqrt(Hz) on x2 and x3 (inertia mismatch)
    "encoder_noise": 3e-3,  # rad, std of each encoder angle (the grid spans 1e-3..1e-2)
    "speed_weight": 0.1,  # weight of the state error (x1, x2, x3) in the cost
}

_N = 3
_OPTIONS = frozenset(
    p
    for p in inspect.signature(SPRObserver.__init__).parameters
    if p not in ("self", "system", "L", "K", "x0_hat", "dt", "y0")
)


def rotor_encoder_system(
    params: RotorParams = DEFAULT_PARAMS, m: float | None = None
) -> AugmentedLureSystem:
    """The rotor with encoder outputs and torques ``d_u``, ``d_l`` (module docstring).

    Parameters
    ----------
    params : RotorParams
        Model parameters.
    m : float, optional
        Loop-transformation slope (``None``: computed from the friction law).

    Returns
    -------
    AugmentedLureSystem
        Six states ``(x1, x2, x3, theta_l, d_u, d_l)``, outputs ``(theta_u, theta_l)``,
        ``matched == (1,)`` (``d_l``).

    Raises
    ------
    ValueError
        If ``params`` is not a :class:`RotorParams` or ``m`` does not make the friction
        monotone.
    """
    check_params(params)
    rho = RotorFriction(params, m)
    mats = lure_matrices(params, rho.m)
    A = np.zeros((4, 4))
    A[:3, :3] = mats.A
    A[3, 2] = 1.0  # theta_l' = x3
    B = np.vstack((mats.B, [[0.0]]))
    G = np.vstack((mats.G, [[0.0]]))
    H = np.hstack((mats.H, [[0.0]]))
    C = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])  # theta_u, theta_l
    base = LureSystem(A, B, C, G, H, rho)
    E = np.array([[0.0, 0.0], [1.0 / params.Ju, 0.0], [0.0, 1.0 / params.Jl], [0.0, 0.0]])
    return augment_disturbances(base, E)


@functools.lru_cache(maxsize=32)
def _design_cached(
    params: RotorParams, m: float, tuning: tuple[tuple[str, float], ...], solver: str
) -> DisturbanceObserverDesign:
    t = dict(tuning)
    aug = rotor_encoder_system(params, m)
    acc, drift = t["acceleration_noise"], t["torque_drift"]
    w = t["speed_weight"]
    perf = np.zeros((_N, aug.system.n))
    perf[:, :_N] = w * np.eye(_N)
    return design_disturbance_observer(
        aug,
        process_noise=[0.0, acc, acc, 0.0, drift, drift],
        measurement_noise=[t["encoder_noise"]] * 2,
        performance=perf,
        solver=solver,
    )


def encoder_design(
    params: RotorParams = DEFAULT_PARAMS,
    m: float | None = None,
    *,
    solver: str = "CLARABEL",
    **tuning: Any,
) -> DisturbanceObserverDesign:
    """Cached semi-definite SPR design of the encoder observer for ``params``.

    Parameters
    ----------
    params : RotorParams
        Model parameters.
    m : float, optional
        Loop-transformation slope (``None``: computed).
    solver : str
        cvxpy solver.
    **tuning : float
        Overrides of :data:`ENCODER_TUNING` (``torque_drift``, ``acceleration_noise``,
        ``encoder_noise``, ``speed_weight``; all ``> 0`` except ``acceleration_noise``
        ``>= 0``).

    Returns
    -------
    DisturbanceObserverDesign
        Shared between callers (read-only arrays).

    Raises
    ------
    ValueError
        On an unknown tuning name or a bad value.
    """
    check_params(params)
    unknown = sorted(set(tuning) - set(ENCODER_TUNING))
    if unknown:
        raise ValueError(f"unknown tuning name(s) {unknown}; allowed: {sorted(ENCODER_TUNING)}")
    t = dict(ENCODER_TUNING)
    for name, value in tuning.items():
        t[name] = real_number(
            name, value, nonneg=name == "acceleration_noise", positive=name != "acceleration_noise"
        )
    m_value = loop_transform(params, m)
    return _design_cached(params, m_value, tuple(sorted(t.items())), str(solver))


class EncoderObserver:
    """The encoder observer behind the :class:`~observers.rotor.estimator.Estimator` protocol.

    Consumes the ``observe_encoders=True`` measurement ``(y, theta_u, theta_l)`` and uses
    the two angles (``y`` is their difference; in the env it may carry extra noise).
    Integrated by :class:`observers.SPRObserver` (exact resolvent, implicit midpoint) on
    the six-state model of :func:`rotor_encoder_system`.

    Parameters
    ----------
    params : RotorParams
        The observer's model (the plant may differ: that is what ``d_u``, ``d_l`` absorb).
    dt : float
        Sampling period [s].
    design : DisturbanceObserverDesign, optional
        Gains (default :func:`encoder_design` with ``tuning``).
    tuning : dict, optional
        Overrides of :data:`ENCODER_TUNING` for the default design.
    **options
        Keyword options of :class:`observers.SPRObserver` (``substeps``, ``method``, ...).

    Raises
    ------
    ValueError
        On bad ``params``/``dt``/``tuning``, an unknown option or a bad option value.
    """

    name = "encoder"
    measurement = "encoders"
    observer_options: frozenset[str] = _OPTIONS | {"tuning"}

    def __init__(
        self,
        params: RotorParams = DEFAULT_PARAMS,
        dt: float = 0.01,
        *,
        design: DisturbanceObserverDesign | None = None,
        tuning: dict[str, float] | None = None,
        **options: Any,
    ) -> None:
        self.params = check_params(params)
        self.dt = check_dt(dt)
        unknown = sorted(set(options) - _OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown SPRObserver option(s) {unknown}; allowed: {sorted(_OPTIONS)}"
            )
        if design is not None and not isinstance(design, DisturbanceObserverDesign):
            raise ValueError(
                f"design must be a DisturbanceObserverDesign, got {type(design).__name__}"
            )
        if tuning is not None and not isinstance(tuning, dict):
            raise ValueError(f"tuning must be a dict, got {type(tuning).__name__}")
        self.augmented = rotor_encoder_system(params)
        tune: dict[str, Any] = dict(tuning or {})
        self.design = design if design is not None else encoder_design(params, None, **tune)
        self.options = dict(options)
        self._obs = SPRObserver(
            self.augmented.system,
            self.design.L,
            self.design.K,
            np.zeros(self.augmented.system.n),
            self.dt,
            **options,
        )

    @property
    def observer(self) -> SPRObserver:
        """The wrapped :class:`observers.SPRObserver` (six states)."""
        return self._obs

    @property
    def augmented_state(self) -> NDArray[np.float64]:
        """``(x1, x2, x3, theta_l, d_u, d_l)`` estimate, shape ``(..., 6)`` (a copy)."""
        return self._obs.x_hat

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Estimate of ``(x1, x2, x3)`` (a copy)."""
        return self._obs.x_hat[..., :_N]

    @property
    def disturbance(self) -> NDArray[np.float64]:
        """Estimated torques ``(d_u, d_l)`` [N m], shape ``(..., 2)``."""
        return self._obs.x_hat[..., 4:]

    @property
    def theta_l(self) -> NDArray[np.float64]:
        """Estimated lower-disc angle [rad], shape ``(...)``."""
        return self._obs.x_hat[..., 3]

    @staticmethod
    def _angles(m: NDArray[np.float64]) -> NDArray[np.float64]:
        return m[..., 1:3]

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Restart at ``x0_hat`` (``theta_l^`` from the measurement, ``d^ = 0``).

        Parameters
        ----------
        x0_hat : array_like, shape (..., 3)
            Initial estimate of ``(x1, x2, x3)``.
        first_measurement : array_like, shape (..., 3)
            ``(y, theta_u, theta_l)`` at ``t_0``.

        Returns
        -------
        ndarray, shape (..., 3)
        """
        x = check_state(x0_hat)
        meas = check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 3)
        ang = self._angles(meas)
        z0 = np.zeros((*x.shape[:-1], self.augmented.system.n))
        z0[..., :_N] = x
        z0[..., 3] = ang[..., 1]
        return self._obs.reset(z0, ang)[..., :_N]

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """One period of the implicit scheme (10) with the two angles as outputs.

        Parameters
        ----------
        u : array_like, shape (..., 1) or (...)
            Applied voltage over the period [V].
        measurement : array_like, shape (..., 3)
            ``(y, theta_u, theta_l)`` at the end of the period.

        Returns
        -------
        ndarray, shape (..., 3)
        """
        meas = check_batch_signal(measurement, "measurement", self._obs.batch_shape, 3)
        return self._obs.update(u, self._angles(meas))[..., :_N]
