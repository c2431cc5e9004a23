"""Model-based baselines for stick-slip suppression, designed from :class:`RotorParams`.

* :class:`OpenLoopController`: the constant voltage whose static equilibrium is the
  set-point, ``km u* = bup w* + Tfl(w*)`` (:func:`slip_equilibrium`). Because the Stribeck
  slope of ``Tfl`` is negative in the stick-slip range, that equilibrium is unstable and
  the open loop stick-slips.
* :class:`LQIController`: output feedback through the SPR observer's estimate ``x_hat``:
  LQR state feedback with integral action on ``x_hat3 - w*``, designed on the model
  linearised at the slip equilibrium and discretised (zero-order hold) at the control
  period (:func:`design_lqi`), with feed-forward ``u*``, saturation at ``+-u_max`` and
  conditional-integration anti-windup.

The linearisation at ``x* = (Tfl(w*)/k_theta, w*, w*)`` is::

    d(dx)/dt = (A - s G H) dx + B du,     s = dTfl/dw (w*)  (friction_slope)

with ``A, B, G, H`` of :func:`rotor_gym.lure_matrices`. For ``s < 0`` (Stribeck branch)
``A - s G H`` has an unstable pair of eigenvalues: negative damping.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray
from scipy.signal import cont2discrete

from agents.envs.features import slip_input, slip_state, torque_input_shift
from agents.policies import ScenarioContext
from rotor_gym import (
    DEFAULT_PARAMS,
    RotorParams,
    friction_slope,
    lure_matrices,
)
from rotor_gym.validation import real_number

__all__ = [
    "BUILTIN_ESTIMATORS",
    "BUILTIN_POLICIES",
    "DEFAULT_LQI_Q",
    "DEFAULT_LQI_R",
    "LQIController",
    "LQIDesign",
    "OpenLoopController",
    "SlipEquilibrium",
    "TorqueFeedforwardLQI",
    "builtin_policy",
    "design_lqi",
    "discretize_zoh",
    "linearize_slip",
    "slip_equilibrium",
]

#: Default LQI weights on ``(x1 [rad], x2 [rad/s], x3 [rad/s], z [rad])`` (``z`` is the
#: integral of ``x3 - w*``) and on ``u`` [V^2]. Tuned on the default suite (see
#: docs/agents.md): a fast, well-damped speed loop that stays inside +-5 V from rest.
DEFAULT_LQI_Q: tuple[float, float, float, float] = (1.0, 0.1, 10.0, 10.0)
DEFAULT_LQI_R: float = 1.0


@dataclass(frozen=True)
class SlipEquilibrium:
    """Steady slip of the rotor at lower-disc speed ``omega`` (both discs turning).

    Attributes
    ----------
    omega : float
        Speed of both discs [rad/s].
    x : ndarray, shape (3,)
        ``(Tfl(omega)/k_theta, omega, omega)``.
    u : float
        Voltage holding it, ``(bup*omega + Tfl(omega))/km`` [V].
    friction_slope : float
        ``dTfl/dw`` at ``omega`` [Nms/rad] (negative on the Stribeck branch).
    """

    omega: float
    x: NDArray[np.float64]
    u: float
    friction_slope: float


def slip_equilibrium(params: RotorParams, omega: float) -> SlipEquilibrium:
    """Slip equilibrium of (12) at speed ``omega``: ``x2 = x3 = omega``,
    ``k_theta x1 = Tfl(omega)``, ``km u = bup omega + Tfl(omega)``.

    Raises
    ------
    ValueError
        If ``omega`` is not finite or zero (at zero speed the friction is set valued and
        there is no slip equilibrium).
    """
    w = real_number("omega", omega)
    if w == 0.0:
        raise ValueError("omega must be non-zero: there is no slip equilibrium at rest")
    x = slip_state(params, w)
    return SlipEquilibrium(w, x, float(slip_input(params, w)), float(friction_slope(w, params)))


def linearize_slip(
    params: RotorParams, omega: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], SlipEquilibrium]:
    """``(A_lin, B, equilibrium)``: the model (12) linearised at the slip equilibrium,
    ``A_lin = A - s G H`` with ``s = friction_slope(omega)``."""
    eq = slip_equilibrium(params, omega)
    A, B, _, G, H, _ = lure_matrices(params)
    return A - eq.friction_slope * (G @ H), B.copy(), eq


def discretize_zoh(
    A: ArrayLike, B: ArrayLike, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact zero-order-hold discretisation ``(Ad, Bd)`` (``scipy.signal.cont2discrete``)."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    C = np.zeros((1, A.shape[0]))
    D = np.zeros((1, B.shape[1]))
    Ad, Bd, _, _, _ = cont2discrete((A, B, C, D), real_number("dt", dt, positive=True))
    return np.asarray(Ad, dtype=np.float64), np.asarray(Bd, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class LQIDesign:
    """Gains of :func:`design_lqi` and the certificate of the design.

    The control law is ``u = sat(u_eq - K (x_hat - x_eq) - Ki z)`` with
    ``z[k+1] = z[k] + dt (x_hat3[k] - omega)``.

    The gains are 2-D, as python-control returns them (``K`` of ``ct.dlqr`` has one row
    per input): ``K`` is ``(1, 3)`` and ``Ki`` is ``(1, 1)``, and ``K_aug = [K, Ki]``,
    ``(1, 4)``, is the gain ``K`` that ``ct.dlqr(Ad, Bd, Q, R)`` returns for the augmented
    system. Scalars of the law: ``K[0] @ dx`` and ``Ki[0, 0]``.

    Attributes
    ----------
    K : ndarray, shape (1, 3)
        State-feedback gain [V per state unit].
    Ki : ndarray, shape (1, 1)
        Integral gain [V/rad].
    x_eq : ndarray, shape (3,)
        Slip equilibrium ``x*``.
    u_eq : float
        Feed-forward voltage ``u*`` [V].
    equilibrium : SlipEquilibrium
        The equilibrium (speed, friction slope).
    dt : float
        Control period the design is discretised at [s].
    Q : ndarray, shape (4, 4)
        State weight used (on ``(x1, x2, x3, z)``).
    R : float
        Input weight used.
    A_lin, B_lin : ndarray
        Continuous linearisation (3x3, 3x1).
    Ad, Bd : ndarray
        Augmented discrete system (4x4, 4x1) the LQR was solved for.
    P : ndarray, shape (4, 4)
        Stabilising solution of the discrete algebraic Riccati equation.
    open_loop_poles : ndarray
        Eigenvalues of ``A_lin`` [1/s] (a positive real part: the equilibrium is unstable).
    closed_loop_poles : ndarray
        Eigenvalues of ``Ad - Bd K_aug`` (discrete, inside the unit circle).
    spectral_radius : float
        ``max |closed_loop_poles|``.
    decay_rate : float
        ``-ln(spectral_radius)/dt`` [1/s]: continuous-time equivalent decay rate.
    riccati_residual : float
        Relative Frobenius residual of the DARE (certificate of the solve).
    stable : bool
        ``spectral_radius < 1`` and ``P`` positive definite.
    """

    K: NDArray[np.float64]
    Ki: NDArray[np.float64]
    x_eq: NDArray[np.float64]
    u_eq: float
    equilibrium: SlipEquilibrium
    dt: float
    Q: NDArray[np.float64]
    R: float
    A_lin: NDArray[np.float64]
    B_lin: NDArray[np.float64]
    Ad: NDArray[np.float64]
    Bd: NDArray[np.float64]
    P: NDArray[np.float64]
    open_loop_poles: NDArray[np.complex128]
    closed_loop_poles: NDArray[np.complex128]
    spectral_radius: float
    decay_rate: float
    riccati_residual: float
    stable: bool

    @property
    def K_aug(self) -> NDArray[np.float64]:
        """``[K, Ki]``, shape (1, 4): the LQR gain of the augmented discrete system on
        ``(x1, x2, x3, z)``, the ``K`` of ``ct.dlqr(Ad, Bd, Q, R)``."""
        return np.hstack((self.K, self.Ki))

    def __iter__(self) -> Iterator[Any]:
        """Unpack as ``(K, Ki), P, E`` like python-control's ``K, S, E = dlqr(...)``
        (gains, Riccati solution, closed-loop eigenvalues), the convention of
        :class:`observers.SPRDesign` too."""
        return iter(((self.K, self.Ki), self.P, self.closed_loop_poles))

    def summary(self) -> dict[str, float | list[float]]:
        """JSON-friendly digest of the design."""
        return {
            "omega_ref": self.equilibrium.omega,
            "u_eq": self.u_eq,
            "x_eq": self.x_eq.tolist(),
            "friction_slope": self.equilibrium.friction_slope,
            "K": self.K.tolist(),
            "Ki": self.Ki.tolist(),
            "open_loop_max_real": float(np.max(self.open_loop_poles.real)),
            "spectral_radius": self.spectral_radius,
            "decay_rate": self.decay_rate,
            "riccati_residual": self.riccati_residual,
        }


def design_lqi(
    params: RotorParams,
    omega_ref: float,
    dt: float,
    Q: ArrayLike = DEFAULT_LQI_Q,
    R: float = DEFAULT_LQI_R,
) -> LQIDesign:
    """Discrete LQR with integral action at the slip equilibrium of ``omega_ref``.

    The model (12) is linearised at ``x*`` (:func:`linearize_slip`), discretised with a
    zero-order hold at ``dt`` and augmented with the integrator
    ``z[k+1] = z[k] + dt (x3[k] - omega_ref)``; the gain minimises
    ``sum(xa^T Q xa + R du^2)`` (``scipy.linalg.solve_discrete_are``).

    Parameters
    ----------
    params : RotorParams
        Nominal model.
    omega_ref : float
        Set-point [rad/s], non-zero.
    dt : float
        Control period [s], > 0.
    Q : array_like, shape (4,) or (4, 4)
        State weight on ``(x1, x2, x3, z)``: a diagonal or a full PSD matrix.
    R : float
        Input weight, > 0.

    Returns
    -------
    LQIDesign
        Gains and certificate; unpacks as ``(K, Ki), P, E`` with 2-D gains ``K`` (1, 3)
        and ``Ki`` (1, 1), python-control's shapes (see :class:`LQIDesign`).

    Raises
    ------
    ValueError
        For a bad ``omega_ref``/``dt``/``Q``/``R``, if the feed-forward ``u*`` exceeds
        ``params.u_max``, or if the Riccati solution does not stabilise.
    """
    dt = real_number("dt", dt)
    if dt <= 0.0:
        raise ValueError(f"dt must be > 0, got {dt}")
    R = real_number("R", R)
    if R <= 0.0:
        raise ValueError(f"R must be > 0, got {R}")
    Qm = np.asarray(Q, dtype=np.float64)
    if Qm.shape == (4,):
        Qm = np.diag(Qm)
    if Qm.shape != (4, 4) or not np.all(np.isfinite(Qm)):
        raise ValueError(f"Q must be a finite (4,) diagonal or (4, 4) matrix, got {Qm.shape}")
    Qm = 0.5 * (Qm + Qm.T)
    if np.min(np.linalg.eigvalsh(Qm)) < -1e-12 * max(1.0, float(np.abs(Qm).max())):
        raise ValueError("Q must be positive semidefinite")
    A_lin, B_lin, eq = linearize_slip(params, omega_ref)
    if abs(eq.u) > params.u_max:
        raise ValueError(
            f"omega_ref = {omega_ref} rad/s needs u* = {eq.u:.4g} V, beyond the limit "
            f"+-{params.u_max} V"
        )
    Ad3, Bd3 = discretize_zoh(A_lin, B_lin, dt)
    Ad = np.zeros((4, 4))
    Ad[:3, :3] = Ad3
    Ad[3, 2] = dt
    Ad[3, 3] = 1.0
    Bd = np.zeros((4, 1))
    Bd[:3] = Bd3
    Rm = np.array([[R]])
    try:
        P = sla.solve_discrete_are(Ad, Bd, Qm, Rm)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"LQI design failed at omega_ref = {omega_ref}: {exc}") from None
    P = 0.5 * (P + P.T)
    S = Rm + Bd.T @ P @ Bd
    Kfull = np.linalg.solve(S, Bd.T @ P @ Ad)  # (1, 4)
    resid = Ad.T @ P @ Ad - P - Ad.T @ P @ Bd @ Kfull + Qm
    rel = float(np.linalg.norm(resid)) / max(float(np.linalg.norm(P)), 1e-300)
    cl = np.linalg.eigvals(Ad - Bd @ Kfull)
    rho = float(np.max(np.abs(cl)))
    stable = bool(rho < 1.0 and np.min(np.linalg.eigvalsh(P)) > 0.0)
    if not stable:
        raise ValueError(
            f"LQI design at omega_ref = {omega_ref} does not stabilise (spectral radius "
            f"{rho:.6g}); check Q (the integrator and x3 need positive weight)"
        )
    return LQIDesign(
        K=Kfull[:, :3].copy(),
        Ki=Kfull[:, 3:].copy(),
        x_eq=eq.x,
        u_eq=eq.u,
        equilibrium=eq,
        dt=dt,
        Q=Qm,
        R=R,
        A_lin=A_lin,
        B_lin=B_lin,
        Ad=Ad,
        Bd=Bd,
        P=P,
        open_loop_poles=np.linalg.eigvals(A_lin).astype(np.complex128),
        closed_loop_poles=cl.astype(np.complex128),
        spectral_radius=rho,
        decay_rate=float(-math.log(rho) / dt) if rho > 0.0 else math.inf,
        riccati_residual=rel,
        stable=stable,
    )


def _check_obs(obs: ArrayLike, size: int, who: str) -> NDArray[np.float64]:
    x = np.asarray(obs, dtype=np.float64).reshape(-1)
    if x.size != size:
        raise ValueError(f"{who} expects an observation of size {size}, got shape {np.shape(obs)}")
    return x


@dataclass
class OpenLoopController:
    """Constant voltage ``u*`` whose static equilibrium is the set-point.

    Ignores the observation (it runs on the cheapest env, ``y``; ``observes`` tells the
    harness's tables that it uses none). ``u*`` is recomputed from the nominal parameters
    at each :meth:`reset` (``km u* = bup w* + Tfl(w*)``).
    """

    #: What the controller uses, for the tables: no measurement at all.
    observes: ClassVar[str] = "nothing (constant u*)"
    observation: str = "y"
    u: float = field(default=0.0, init=False)
    u_max: float = field(default=DEFAULT_PARAMS.u_max, init=False)

    def reset(self, context: ScenarioContext) -> None:
        """Compute ``u*`` for ``context.omega_ref`` (clipped to ``+-u_max``)."""
        eq = slip_equilibrium(context.params, context.omega_ref)
        self.u_max = context.params.u_max
        self.u = min(max(eq.u, -self.u_max), self.u_max)

    def __call__(self, obs: NDArray[np.float64]) -> NDArray[np.float32]:
        """The normalised constant action ``u*/u_max``."""
        return np.array([self.u / self.u_max], dtype=np.float32)


#: Designs an :class:`LQIController` keeps (oldest dropped first): the scenarios of a
#: suite; a training env with a residual on the LQI draws a new set-point at every reset.
_LQI_CACHE_SIZE = 128


class LQIController:
    """LQR + integral output feedback on the observer estimate (see :func:`design_lqi`).

    ``u[k] = sat(u* - K (x_hat[k] - x*) - Ki z[k])``, and the integrator
    ``z[k+1] = z[k] + dt (x_hat3[k] - w*)`` is frozen while the command is saturated in
    the direction the error pushes it (conditional-integration anti-windup).

    Parameters
    ----------
    Q : array_like, optional
        LQI state weight (see :func:`design_lqi`).
    R : float, optional
        LQI input weight.
    observation : str
        ``"x_hat"`` (the observer estimate, default) or ``"state"`` (the true state, for
        an upper bound).
    """

    def __init__(
        self,
        Q: ArrayLike = DEFAULT_LQI_Q,
        R: float = DEFAULT_LQI_R,
        observation: str = "x_hat",
    ) -> None:
        if observation not in ("x_hat", "state"):
            raise ValueError(f"observation must be 'x_hat' or 'state', got {observation!r}")
        self.observation = observation
        self.Q = np.asarray(Q, dtype=np.float64)
        self.R = float(R)
        self.design: LQIDesign | None = None
        self._cache: dict[tuple[float, float, RotorParams], LQIDesign] = {}
        self._z = 0.0
        self._params = DEFAULT_PARAMS

    def reset(self, context: ScenarioContext) -> None:
        """(Re)design for ``context`` (cached) and clear the integrator."""
        key = (context.omega_ref, context.dt, context.params)
        if key not in self._cache:
            if len(self._cache) >= _LQI_CACHE_SIZE:  # training draws a new w* each episode
                del self._cache[next(iter(self._cache))]
            self._cache[key] = design_lqi(
                context.params, context.omega_ref, context.dt, self.Q, self.R
            )
        self.design = self._cache[key]
        self._params = context.params
        self._z = 0.0

    def __call__(
        self, obs: NDArray[np.float64], torques: ArrayLike | None = None
    ) -> NDArray[np.float32]:
        """Normalised saturated action for the estimate ``obs = x_hat``.

        ``torques``: estimated disturbance torques ``(d_u, d_l)`` [N m] on the upper and
        the lower disc (e.g. :attr:`observers.rotor.encoders.EncoderObserver.disturbance`),
        fed forward through the equilibrium they shift: ``k_theta x1* = Tfl(w*) - d_l``
        and ``km u* = k_theta x1* + bup w* - d_u``, i.e. ``x1* - d_l / k_theta`` and
        ``u* - (d_u + d_l) / km``. ``None`` (the harness's call): no feed-forward.
        """
        d = self.design
        if d is None:
            raise ValueError("LQIController.reset(context) must be called before use")
        x = _check_obs(obs, 3, "LQIController")
        x_eq, u_eq = d.x_eq, d.u_eq
        if torques is not None:
            du, dl = _check_obs(torques, 2, "LQIController torques")
            x_eq = x_eq - np.array((dl / self._params.k_theta, 0.0, 0.0))
            u_eq = u_eq + torque_input_shift(self._params, (du, dl))
        u_max = self._params.u_max
        err = x[2] - d.equilibrium.omega
        ki = float(d.Ki[0, 0])
        v = u_eq - float(d.K[0] @ (x - x_eq)) - ki * self._z
        u = min(max(v, -u_max), u_max)
        # integrate unless saturated and the error would drive the command further out
        # (a positive error lowers the command through -Ki z since Ki > 0 for a stable loop)
        pushing_out = (v > u_max and ki * err < 0.0) or (v < -u_max and ki * err > 0.0)
        if not pushing_out:
            self._z += d.dt * err
        return np.array([u / u_max], dtype=np.float32)


class TorqueFeedforwardLQI:
    """The LQI with the estimated disc torques fed forward, on the encoder observer.

    It runs as action 0 of ``RotorFrictionObservedResidual-v0``, whose env applies that
    LQI (:mod:`agents.envs.residual`: :data:`~agents.envs.residual.RESIDUAL_LQI_Q`,
    ``torques=`` from the estimator of :data:`agents.envs.ids.TORQUE_ESTIMATOR`): the
    baseline a residual agent corrects, with the same estimator and the same LQI, written
    once. Its :attr:`feedforward` tells the harness to apply the env's action shift.
    """

    #: What the controller uses, for the tables.
    observes: ClassVar[str] = "x_hat + torques (encoder observer)"
    #: The harness applies the id's action shift (here: the LQI).
    feedforward: ClassVar[bool] = True

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The residual 0: the env's LQI alone."""
        return np.zeros(1, dtype=np.float32)


#: The built-in policies by name (``rotor-gym evaluate --policy``, the leaderboard):
#: the open loop, the LQI on each estimate of the state, and the LQI with the encoder
#: observer's torque estimates fed forward.
BUILTIN_POLICIES = (
    "open-loop", "lqi", "lqi-encoders", "lqi-numdiff", "lqi-state", "lqi-torques",
)  # fmt: skip
#: The estimator behind the ``x_hat`` of a built-in LQI (keyword arguments of
#: :func:`agents.evaluation.evaluate`); the others run on the SPR observer's estimate.
BUILTIN_ESTIMATORS: dict[str, dict[str, Any]] = {
    # the encoder observer on both encoder angles (observers.rotor.encoders)
    "lqi-encoders": {
        "env_kwargs": {"observe_encoders": True},
        "observer_kwargs": {"measurement": "encoders"},
    },
    # differentiated encoder angles, 10 Hz Butterworth (observers.rotor.numdiff)
    "lqi-numdiff": {"observer_kwargs": {"estimator": "numdiff"}},
    # the residual id's action 0 (TorqueFeedforwardLQI): its LQI and its estimator
    "lqi-torques": {"env_id": "RotorFrictionObservedResidual-v0"},
}
_LABELS = {
    "open-loop": "open-loop",
    "lqi": "LQI (x_hat)",
    "lqi-encoders": "LQI (x_hat, encoder observer)",
    "lqi-numdiff": "LQI (x_hat, numerical differentiation)",
    "lqi-state": "LQI (true state)",
    "lqi-torques": "LQI + torque feed-forward (x_hat, encoder observer)",
}


def builtin_policy(name: str) -> tuple[Any, str, dict[str, Any]]:
    """The built-in policy ``name`` (:data:`BUILTIN_POLICIES`): the controller, its label
    and the :func:`agents.evaluation.evaluate` keyword arguments it needs.

    Raises
    ------
    ValueError
        For an unknown name.
    """
    if name not in _LABELS:
        raise ValueError(f"unknown built-in policy {name!r}; choose from {BUILTIN_POLICIES}")
    if name == "open-loop":
        ctrl: Any = OpenLoopController()
    elif name == "lqi-torques":
        ctrl = TorqueFeedforwardLQI()
    else:
        ctrl = LQIController(observation="state" if name == "lqi-state" else "x_hat")
    return ctrl, _LABELS[name], dict(BUILTIN_ESTIMATORS.get(name, {}))
