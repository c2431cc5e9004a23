"""The estimator in the loop: Gymnasium wrappers that observe an estimate ``x^`` instead of ``y``.

:class:`EstimatorObservation` puts any :class:`~observers.rotor.estimator.Estimator` in
the loop of ``RotorFriction-v0``: the estimator is fed the applied input ``u`` and the
measurement it names, at the control rate, and the wrapped env observes its estimate
``x^ = (x1^, x2^, x3^)``. :class:`ObserverWrapper` is its specialisation to the paper's
SPR observer (5) on ``y = x1`` (or the encoder observer on both disc angles): it designs
or certifies the gains and flags saturated ``y``. :class:`ObservedRotorEnv` is the latter
as one unwrapped env (``RotorFrictionObserved-v0``). This is the only module of
:mod:`observers` that touches the environment.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from observers.discrete import Interpolation, Method, SPRObserver
from observers.lmi import InfeasibleDesignError, SolverAccuracyError, SPRDesign
from observers.rotor.encoders import EncoderObserver
from observers.rotor.estimator import Estimator, check_x0_hat
from observers.rotor.model import rotor_certificate, rotor_design
from observers.rotor.spr_estimator import SPREstimator
from rotor_gym.envs.episode_spec import EpisodeSpec
from rotor_gym.envs.rotor_friction import Y_MAX, RotorFrictionEnv
from rotor_gym.params import RotorParams
from rotor_gym.task import check_option_keys, option_keys

__all__ = [
    "ENCODERS_ENV_ID",
    "ESTIMATE_BOUND",
    "OBSERVED_ENV_ID",
    "EstimatorObservation",
    "ObservedRotorEnv",
    "ObserverWrapper",
    "encoder_observed_env",
]

#: Gymnasium id of :class:`ObservedRotorEnv` (registered by ``import rotor_gym``).
OBSERVED_ENV_ID = "RotorFrictionObserved-v0"

#: Bound of the observation space of the estimate (wide: a sane estimate is far inside).
ESTIMATE_BOUND = 1e6


def _certify(L: ArrayLike, K: ArrayLike, params: RotorParams) -> SPRDesign:
    """Certificate of user gains, with the way out named in the error."""
    try:
        return rotor_certificate(L, K, params)
    except InfeasibleDesignError as exc:
        raise InfeasibleDesignError(
            f"gains (L, K) are not SPR for the observer's model: {exc}. The observer's "
            "convergence would not be guaranteed; pass certify=False to use them anyway"
        ) from None
    except SolverAccuracyError as exc:
        raise SolverAccuracyError(
            f"gains (L, K) could not be certified: {exc}; pass certify=False to use them unchecked"
        ) from None


class EstimatorObservation(gym.Wrapper[NDArray[np.float64], Any, Any, Any]):
    """Observe the estimate ``x^`` of any :class:`~observers.rotor.estimator.Estimator`.

    The estimator gets the measurement it names (``estimator.measurement``): ``y`` (the
    first observation entry), the encoder triple ``(y, theta_u, theta_l)`` of an env made
    with ``observe_encoders=True``, or the true state ``info["state"]`` (the oracle); and
    the input ``info["u"]`` (the voltage actually applied, after clipping) when
    available, else ``u_max * clip(action, -1, 1)``. The estimators of
    :data:`observers.rotor.factory.ESTIMATORS` (SPR, Luenberger, encoder
    differentiation, EKF, encoder observer, oracle) all go in the loop this way.

    Parameters
    ----------
    env : gymnasium.Env
        ``RotorFriction-v0`` (possibly wrapped; with ``observe_encoders=True`` for an
        ``"encoders"`` estimator).
    estimator : Estimator
        Batch shape ``()`` (one env).
    x0_hat : array_like, shape (3,)
        Initial estimate at every reset; overridable per reset via
        ``options={"x0_hat": [...]}``.

    Attributes
    ----------
    estimator : Estimator
        The estimator in the loop.
    x0_hat : ndarray, shape (3,)
        The initial estimate of every reset.

    Notes
    -----
    ``info`` gains ``"x_hat"`` (the estimate, also the observation), the keys of
    :meth:`_extra_info` (none here) and, when the environment reports ``info["state"]``,
    ``"estimation_error" = state - x_hat`` (for evaluation only; no estimator but the
    oracle sees the state).

    Raises
    ------
    ValueError
        On a bad ``x0_hat``, or an ``"encoders"`` estimator on an env without the
        encoder observation.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        estimator: Estimator,
        x0_hat: Sequence[float] | ArrayLike = (3.0, 3.0, 3.0),
    ) -> None:
        gym.Wrapper.__init__(self, env)
        self.estimator = estimator
        self.x0_hat = check_x0_hat(x0_hat, "x0_hat")
        inner = option_keys(env)
        #: The names ``reset(options=...)`` accepts: ``"x0_hat"`` and the env's (None for an
        #: env that declares none: then its options are passed on unchecked).
        self.reset_option_keys: tuple[str, ...] | None = (
            None if inner is None else ("x0_hat", *(k for k in inner if k != "x0_hat"))
        )
        if estimator.measurement == "encoders" and env.observation_space.shape != (3,):
            raise ValueError(
                "an 'encoders' estimator needs RotorFriction-v0(observe_encoders=True)"
            )
        base = env.unwrapped
        u_max = getattr(base, "u_max", getattr(getattr(base, "params", None), "u_max", None))
        self._u_max = None if u_max is None else float(u_max)
        self.observation_space = spaces.Box(
            -ESTIMATE_BOUND, ESTIMATE_BOUND, shape=(3,), dtype=np.float64
        )

    def _measurement(self, obs: Any, info: dict[str, Any]) -> NDArray[np.float64]:
        """What the estimator is fed from an env observation ``obs`` and its ``info``."""
        if self.estimator.measurement == "state":
            return np.asarray(info["state"], dtype=np.float64)
        m = np.asarray(obs, dtype=np.float64).reshape(-1)
        return m[:3].copy() if self.estimator.measurement == "encoders" else m[:1].copy()

    def _extra_info(self, info: dict[str, Any], obs: Any, *, reset: bool) -> None:
        """Add estimator-specific ``info`` keys (``reset``: at a reset); none here."""

    def _info(
        self, info: dict[str, Any], x_hat: NDArray[np.float64], obs: Any, *, reset: bool
    ) -> dict[str, Any]:
        info = dict(info)
        info["x_hat"] = x_hat.copy()
        self._extra_info(info, obs, reset=reset)
        if "state" in info:
            info["estimation_error"] = np.asarray(info["state"], dtype=np.float64) - x_hat
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Reset the environment and restart the estimator at ``x0_hat``.

        ``options["x0_hat"]`` overrides the initial estimate for this episode; the other
        options go to the environment. An unknown name raises ``ValueError`` before
        anything changes (:attr:`reset_option_keys`).
        """
        if self.reset_option_keys is not None:
            check_option_keys(options, self.reset_option_keys, type(self).__name__)
        env_options = None if options is None else dict(options)
        x0 = self.x0_hat
        if env_options is not None and "x0_hat" in env_options:
            x0 = check_x0_hat(env_options.pop("x0_hat"), 'options["x0_hat"]')
        obs, info = self.env.reset(seed=seed, options=env_options)
        x_hat = np.asarray(
            self.estimator.reset(x0, self._measurement(obs, info)), dtype=np.float64
        )
        return x_hat.copy(), self._info(info, x_hat, obs, reset=True)

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float64], SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment, then advance the estimator with the applied ``u`` and the
        new measurement. An invalid action raises in the environment before either the
        plant or the estimator changes."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "u" in info:
            u = float(info["u"])
        elif self._u_max is not None:
            a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
            u = self._u_max * a
        else:
            raise ValueError("the env reports no info['u'] and its unwrapped env no u_max")
        x_hat = np.asarray(
            self.estimator.update(np.array([u]), self._measurement(obs, info)),
            dtype=np.float64,
        )
        info = self._info(info, x_hat, obs, reset=False)
        return x_hat.copy(), reward, terminated, truncated, info


class ObserverWrapper(EstimatorObservation, gym.utils.RecordConstructorArgs):
    """Observe the SPR-observer estimate ``x^`` instead of ``y``.

    :class:`EstimatorObservation` with the paper's observer
    (:class:`~observers.rotor.spr_estimator.SPREstimator`, or the encoder observer),
    configured here: its gains designed by the LMI (6) or, for user gains, certified by
    it; and the saturated samples of ``y`` flagged in ``info``.

    Parameters
    ----------
    env : gymnasium.Env
        A ``RotorFriction-v0`` environment (possibly wrapped); ``env.unwrapped`` must
        have ``params`` and ``dt``. Its observation's first entry is taken as ``y``.
    gains : tuple (L, K), optional
        Observer gains; default: the LMI design (6) for ``nominal_params``
        (:func:`observers.rotor.model.rotor_design`, cached per parameter set).
    certify : bool
        Certify user ``gains`` by the LMI (6) in ``P`` before use
        (:func:`observers.rotor.model.rotor_certificate`, cached): gains that are not SPR
        for ``nominal_params`` raise :class:`~observers.lmi.InfeasibleDesignError`.
        ``certify=False`` uses them unchecked (no convergence guarantee); it must be given
        explicitly. The default gains are certified by construction.
    nominal_params : RotorParams, optional
        Model used by the observer; default: the environment's parameters. A different
        value simulates model mismatch.
    x0_hat : array_like, shape (3,)
        Initial estimate at every reset (the paper's ``(3, 3, 3)``); overridable per reset
        via ``options={"x0_hat": [...]}``.
    substeps : int
        Implicit steps per control period.
    method : {"midpoint", "euler"}
        Implicit rule (:class:`~observers.discrete.SPRObserver`).
    y_interp : {"linear", "quadratic", "cubic"}
        Interpolation of ``y`` between samples.
    decay_rate : float, optional
        Certified rate for the default design (``None``: maximised).
    measurement : {"y", "encoders"}
        ``"y"`` (default): the SPR observer on ``y = x1``, the paper's. ``"encoders"``: the
        encoder observer (:class:`observers.rotor.encoders.EncoderObserver`) on both disc
        angles, with unknown constant torques on both discs; needs an env made with
        ``observe_encoders=True`` and the default gains. It puts ``"theta_l_hat"`` and
        ``"torques_hat"`` (``(d_u, d_l)`` [N m]) into ``info``.

    Attributes
    ----------
    estimator : SPREstimator or EncoderObserver
        The estimator in the loop.
    observer : SPRObserver
        The discrete observer (of the estimator).
    design : SPRDesign or None
        The LMI design of the default gains, or the certificate of user gains;
        ``None`` for user gains with ``certify=False`` and for the encoder observer
        (whose design is ``encoder_observer.design``).
    encoder_observer : EncoderObserver or None
        The estimator, for ``measurement="encoders"``.
    y_saturated_steps : int
        Samples of ``y`` at the sensor limit ``+-Y_MAX`` since the last reset.

    Notes
    -----
    ``info`` gains the keys of :class:`EstimatorObservation` (``"x_hat"``,
    ``"estimation_error"``) and the saturation flags: the sensor clips ``y`` at
    ``+-Y_MAX`` (50 rad); such a sample is not the twist, and the observer is fed it
    anyway (it has nothing better), so ``info["y_saturated"]`` flags it and
    ``info["y_saturated_steps"]`` counts the flagged samples of the episode (the
    estimate is not to be trusted while they grow). An invalid action raises in the
    environment before either the plant or the observer changes.

    Raises
    ------
    InfeasibleDesignError
        If user ``gains`` are not SPR (with ``certify=True``).
    SolverAccuracyError
        If user ``gains`` cannot be certified because the solver fails.
    ValueError
        On invalid gains, parameters or options.
    """

    estimator: SPREstimator | EncoderObserver

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        gains: tuple[ArrayLike, ArrayLike] | None = None,
        certify: bool = True,
        nominal_params: RotorParams | None = None,
        x0_hat: Sequence[float] | ArrayLike = (3.0, 3.0, 3.0),
        substeps: int = 10,
        method: Method = "midpoint",
        y_interp: Interpolation = "cubic",
        decay_rate: float | None = None,
        measurement: str = "y",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            gains=gains,
            certify=certify,
            nominal_params=nominal_params,
            x0_hat=x0_hat,
            substeps=substeps,
            method=method,
            y_interp=y_interp,
            decay_rate=decay_rate,
            measurement=measurement,
        )
        base = env.unwrapped
        params = getattr(base, "params", None)
        dt = getattr(base, "dt", None)
        if not isinstance(params, RotorParams) or dt is None:
            raise ValueError("env.unwrapped must provide `params` (RotorParams) and `dt`")
        if nominal_params is None:
            nominal_params = params
        if not isinstance(nominal_params, RotorParams):
            raise ValueError(
                f"nominal_params must be RotorParams, got {type(nominal_params).__name__}"
            )
        self.nominal_params = nominal_params
        x0 = check_x0_hat(x0_hat, "x0_hat")
        self.measurement = measurement
        if measurement not in ("y", "encoders"):
            raise ValueError(f"measurement must be 'y' or 'encoders', got {measurement!r}")
        if measurement == "encoders":
            if not getattr(base, "observe_encoders", False):
                raise ValueError(
                    'measurement="encoders" needs an env made with observe_encoders=True'
                )
            if gains is not None or decay_rate is not None:
                raise ValueError(
                    'measurement="encoders" uses its own LMI design: gains and decay_rate '
                    "apply to the SPR observer on y only"
                )
        if not isinstance(certify, (bool, np.bool_)):
            raise ValueError(f"certify must be True or False, got {certify!r}")
        self.design: SPRDesign | None = None
        self.encoder_observer: EncoderObserver | None = None
        estimator: SPREstimator | EncoderObserver
        if measurement == "encoders":  # six states (x1, x2, x3, theta_l, d_u, d_l)
            estimator = self.encoder_observer = EncoderObserver(
                nominal_params, float(dt), substeps=substeps, method=method, y_interp=y_interp
            )
        else:  # the SPR observer on y: the LMI design, or the user's gains certified
            estimator = self._spr_estimator(
                gains, certify, decay_rate, substeps, method, y_interp, float(dt)
            )
        self.observer: SPRObserver = estimator.observer
        self.y_saturated_steps = 0
        EstimatorObservation.__init__(self, env, estimator, x0)
        self._u_max = float(getattr(base, "u_max", params.u_max))

    def _spr_estimator(
        self,
        gains: tuple[ArrayLike, ArrayLike] | None,
        certify: bool,
        decay_rate: float | None,
        substeps: int,
        method: Method,
        y_interp: Interpolation,
        dt: float,
    ) -> SPREstimator:
        """The SPR observer on ``y`` for ``nominal_params``; sets :attr:`design`."""
        options: dict[str, Any] = {"substeps": substeps, "method": method, "y_interp": y_interp}
        if gains is None:
            self.design = rotor_design(self.nominal_params, decay_rate=decay_rate)
            return SPREstimator(self.nominal_params, dt, design=self.design, **options)
        if decay_rate is not None:
            raise ValueError("decay_rate sets the default design: do not pass it with gains")
        # SPRObserver checks the gains' shapes and values before they are certified
        estimator = SPREstimator(self.nominal_params, dt, gains=gains, **options)
        if certify:
            self.design = _certify(estimator.observer.L, estimator.observer.K, self.nominal_params)
        return estimator

    def _extra_info(self, info: dict[str, Any], obs: Any, *, reset: bool) -> None:
        """``"y_saturated"``, ``"y_saturated_steps"`` (and the encoder observer's
        ``"theta_l_hat"``, ``"torques_hat"``)."""
        if reset:
            self.y_saturated_steps = 0
        y = float(np.asarray(obs, dtype=np.float64).reshape(-1)[0])
        saturated = bool(abs(y) >= Y_MAX)
        self.y_saturated_steps += saturated
        info["y_saturated"] = saturated
        info["y_saturated_steps"] = self.y_saturated_steps
        if self.encoder_observer is not None:
            info["theta_l_hat"] = float(self.encoder_observer.theta_l)
            info["torques_hat"] = self.encoder_observer.disturbance


class ObservedRotorEnv(EpisodeSpec, gym.Env[NDArray[np.float64], NDArray[np.float32]]):
    """``RotorFriction-v0`` with the SPR observer in the loop, as one unwrapped env.

    Registered as ``RotorFrictionObserved-v0`` by ``import rotor_gym``. It is exactly
    ``ObserverWrapper(RotorFrictionEnv(**env_kwargs), **observer_kwargs)`` behind a plain
    ``gymnasium.Env`` (``env.unwrapped is env``), so Gymnasium's and SB3's env checkers
    run on it without the "this is a wrapper" notice and ``gym.make`` can build it from
    an id.

    Parameters
    ----------
    observer_kwargs : dict, optional
        Keyword arguments of :class:`ObserverWrapper` (``gains``, ``certify``, ``nominal_params``,
        ``x0_hat``, ``substeps``, ``method``, ``y_interp``, ``decay_rate``).
    **env_kwargs
        Keyword arguments of ``RotorFriction-v0`` (``params``, ``dt``, ``omega_ref``, ...,
        ``param_ranges``, ``disturbance``, ``render_mode``). The observer is designed once,
        on ``params`` (or ``nominal_params``), never on an episode's drawn parameters.
    """

    metadata: dict[str, Any] = RotorFrictionEnv.metadata
    max_steps = property(lambda self: self.plant.max_steps, doc="Episode length in steps.")

    def __init__(self, observer_kwargs: dict[str, Any] | None = None, **env_kwargs: Any):
        self.plant = RotorFrictionEnv(**env_kwargs)
        self.wrapper = ObserverWrapper(self.plant, **(observer_kwargs or {}))
        self.reset_option_keys = self.wrapper.reset_option_keys
        self.observation_space = self.wrapper.observation_space
        self.action_space = self.plant.action_space
        self.render_mode = self.plant.render_mode

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        out = self.wrapper.reset(seed=seed, options=options)  # raises before any change
        super().reset(seed=seed)  # mirrors the seed; the plant's RNG drives noise and starts
        return out

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float64], SupportsFloat, bool, bool, dict[str, Any]]:
        return self.wrapper.step(action)

    def render(self) -> Any:
        return self.plant.render()

    def close(self) -> None:
        self.plant.close()


# ----------------------------------------------------------------- the encoder observer
#: Gymnasium id of :func:`encoder_observed_env` (registered by ``import rotor_gym``).
ENCODERS_ENV_ID = "RotorFrictionObservedEncoders-v0"


def encoder_observed_env(
    observer_kwargs: dict[str, Any] | None = None, **env_kwargs: Any
) -> ObservedRotorEnv:
    """``RotorFrictionObservedEncoders-v0``: the encoder observer in the loop.

    :class:`ObservedRotorEnv` with ``observe_encoders=True`` and
    ``measurement="encoders"`` (both forced; the other keyword arguments as there).

    Raises
    ------
    ValueError
        If ``observe_encoders=False`` or another ``measurement`` is asked for.
    """
    okw = dict(observer_kwargs or {})
    if okw.setdefault("measurement", "encoders") != "encoders":
        raise ValueError(f"{ENCODERS_ENV_ID} observes the encoders, got measurement={okw!r}")
    if not env_kwargs.setdefault("observe_encoders", True):
        raise ValueError(f"{ENCODERS_ENV_ID} needs observe_encoders=True")
    return ObservedRotorEnv(okw, **env_kwargs)
