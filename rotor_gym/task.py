"""The rotor task of ``RotorFriction-v0`` as one validated config and pure functions.

In the style of Gymnasium's ``phys2d`` envs and dm_control's Physics/Task split: the
single env :class:`~rotor_gym.envs.rotor_friction.RotorFrictionEnv` and the vector env
:class:`~rotor_gym.envs.vector.RotorFrictionVectorEnv` are shells over this module (they
own only spaces, random streams, autoreset and rendering). The transition is the exact
event-driven stepper (:mod:`rotor_gym.simulation`, batched in :mod:`rotor_gym.batched`).

* :class:`RotorTask`: every task argument, validated once (coercion policy of
  :mod:`rotor_gym.validation`);
* :func:`initial_state`: the start-state distribution, drawn from a given generator;
* :func:`observation`: the measurement model (encoder quantization, additive noise on
  ``y``, sensor saturation, optional encoder angles);
* :func:`reward`: the tracking reward;
* :func:`action_value` / :func:`action_values`, :func:`reset_options`: the checks of what a
  user passes to ``step`` and ``reset``, raising before anything changes;
  :func:`check_option_keys` / :func:`option_keys`: the reset option names each env layer
  accepts (its own and those of the layers it wraps; any other name is refused).

The functions take plain floats (the single env's hot path: no numpy call per scalar) or
float64 arrays of sub-envs (the vector env) and give bit-identical results for both.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from rotor_gym.disturbance import DISCS, Disturbance, check_disturbance
from rotor_gym.params import DEFAULT_PARAMS, RotorParams, check_params
from rotor_gym.randomization import ParamRanges, check_box, check_param_ranges
from rotor_gym.rewards import exp_in_place, stick_slip_reward
from rotor_gym.stepper import DEFAULT_MAX_STEP, check_substeps, h_max
from rotor_gym.validation import flag, real_array, real_number

__all__ = [
    "DEFAULT_TASK",
    "MAX_EPISODE_STEPS",
    "OMEGA_REF_DEFAULT",
    "RESET_HIGH",
    "RESET_LOW",
    "STATE_MAX",
    "THETA_MAX",
    "Y_MAX",
    "ResetRequest",
    "RotorTask",
    "action_value",
    "action_values",
    "check_finite_state",
    "check_option_keys",
    "initial_state",
    "make_task",
    "observation",
    "option_keys",
    "reset_options",
    "reward",
]

F64 = NDArray[np.float64]

#: Sensor range of the measured twist ``y = x1`` [rad]. Resonant bang-bang inputs at the
#: 5 V limit reach ``|x1| ~ 21`` rad; readings beyond the range saturate.
Y_MAX = 50.0
#: Range of the encoder angles when they are observed [rad] (~16000 turns).
THETA_MAX = 1.0e5
#: Default set-point [rad/s]: the open loop stick-slips for 1.3 <~ omega <~ 8 rad/s.
OMEGA_REF_DEFAULT = 3.5
#: Largest magnitude of a start state given to ``reset(options={"state": ...})`` [rad,
#: rad/s]: far beyond anything the rotor reaches (|x1| ~ 21 rad, speeds ~ 30 rad/s at the
#: 5 V limit), small enough that every step stays finite.
STATE_MAX = 1.0e4
#: Largest episode length in steps, ``horizon / dt``.
MAX_EPISODE_STEPS = 10**12
#: Start-state box of ``(x1, x2)``: ``x1 ~ U(-1, 1)`` rad, ``x2 ~ U(-0.5, 0.5)`` rad/s.
RESET_LOW = np.array((-1.0, -0.5))
RESET_HIGH = np.array((1.0, 0.5))


@dataclass(frozen=True, slots=True)
class RotorTask:
    """Every argument of the rotor task, validated (see ``RotorFrictionEnv``'s docstring).

    Parameters
    ----------
    params : RotorParams or None
        Rotor parameters (``None``: Table I).
    dt : float
        Control period [s], > 0.
    omega_ref : float
        Set-point of the lower-disc speed [rad/s].
    horizon : float
        Episode length [s], > 0.
    noise_std : float
        Standard deviation of additive Gaussian noise on ``y`` [rad], >= 0.
    quantization : float
        Encoder resolution [rad], >= 0 (0: off).
    reward_width, effort_weight : float
        Reward shape (> 0, >= 0).
    max_step : float
        Largest internal sub-step of the stepper [s], > 0.
    observe_encoders : bool
        Also observe both encoder angles.
    param_ranges : mapping or ParamRanges or None
        Randomised physics: ``{field: (low, high)}``, factors ``U(low, high)`` on those
        fields of ``params`` drawn at every reset (:mod:`rotor_gym.randomization`); every
        corner of the box must give valid parameters (checked here). ``None``: ``params``.
    disturbance : mapping or Disturbance or None
        Torques on the discs (:mod:`rotor_gym.disturbance`), each parameter at most the
        motor's torque at full voltage ``km u_max`` in magnitude. ``None``: none.

    Raises
    ------
    ValueError
        Naming the argument, for anything the policy of :mod:`rotor_gym.validation` rejects.
    """

    params: RotorParams = DEFAULT_PARAMS
    dt: float = 0.01
    omega_ref: float = OMEGA_REF_DEFAULT
    horizon: float = 20.0
    noise_std: float = 0.0
    quantization: float = 0.0
    reward_width: float = 1.0
    effort_weight: float = 0.01
    max_step: float = DEFAULT_MAX_STEP
    observe_encoders: bool = False
    param_ranges: ParamRanges | None = None
    disturbance: Disturbance | None = None
    #: derived: episode length in steps, ``max(1, round(horizon / dt))``
    max_steps: int = dataclasses.field(init=False)
    #: derived: the observation is the saturated ``x1`` alone (no noise, encoders)
    plain_y: bool = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "params", check_params(self.params))
        put(self, "dt", real_number("dt", self.dt, positive=True))
        put(self, "omega_ref", real_number("omega_ref", self.omega_ref))
        put(self, "horizon", real_number("horizon", self.horizon, positive=True))
        put(self, "noise_std", real_number("noise_std", self.noise_std, nonneg=True))
        put(self, "quantization", real_number("quantization", self.quantization, nonneg=True))
        put(self, "reward_width", real_number("reward_width", self.reward_width, positive=True))
        put(self, "effort_weight", real_number("effort_weight", self.effort_weight, nonneg=True))
        put(self, "max_step", real_number("max_step", self.max_step, positive=True))
        put(self, "param_ranges", check_param_ranges(self.param_ranges))
        stiffest = self.params
        if self.param_ranges is not None:  # every draw valid: all corners of the box are
            stiffest = check_box(self.params, self.param_ranges)
        # bounded work per step: refuse a period of too many sub-steps here, not in step()
        check_substeps(self.dt, h_max(stiffest, self.max_step))
        put(self, "disturbance", check_disturbance(self.disturbance))
        if self.disturbance is not None:
            bound = self.params.km * self.params.u_max
            for disc, spec in zip(DISCS, self.disturbance.specs, strict=True):
                if spec is not None and spec.magnitude > bound:
                    raise ValueError(
                        f"disturbance[{disc!r}]: {spec.magnitude:.4g} N m exceeds the motor's "
                        f"torque at full voltage, km u_max = {bound:.4g} N m, the largest "
                        "torque parameter allowed"
                    )
        put(self, "observe_encoders", flag("observe_encoders", self.observe_encoders))
        steps = self.horizon / self.dt
        if not steps <= MAX_EPISODE_STEPS:
            raise ValueError(
                f"horizon / dt = {self.horizon!r} / {self.dt!r} = {steps:.3g} steps; at most "
                f"{MAX_EPISODE_STEPS:.0e} per episode are allowed"
            )
        put(self, "max_steps", max(1, round(steps)))
        plain = not (self.observe_encoders or self.noise_std > 0.0 or self.quantization > 0.0)
        put(self, "plain_y", plain)

    @property
    def u_max(self) -> float:
        """Amplifier limit [V]: ``u = u_max * a`` for the normalised action ``a``."""
        return self.params.u_max

    @property
    def obs_dim(self) -> int:
        """Length of one observation: 1 (``y``), or 3 with the encoder angles."""
        return 3 if self.observe_encoders else 1

    @property
    def obs_high(self) -> F64:
        """Upper bound of the observation box (the lower bound is its negative)."""
        return np.array((Y_MAX, THETA_MAX, THETA_MAX) if self.observe_encoders else (Y_MAX,))

    def replace(self, **changes: Any) -> RotorTask:
        """A copy with some arguments changed (validated again)."""
        return dataclasses.replace(self, **changes)


DEFAULT_TASK = RotorTask()
"""The default task (Table I, 10 ms period, 20 s episodes): the envs' argument defaults."""

_FIELDS = tuple(f.name for f in dataclasses.fields(RotorTask) if f.init)


def make_task(task: RotorTask | None = None, **kwargs: Any) -> RotorTask:
    """The task of an env: ``task`` itself, or the :class:`RotorTask` of its arguments
    ``kwargs`` (the defaults for the rest).

    Raises
    ------
    TypeError
        For an argument that is not one of the task's.
    ValueError
        For ``task`` that is not a :class:`RotorTask`, both ``task`` and arguments, or a
        bad value (naming the argument).
    """
    unknown = sorted(set(kwargs) - set(_FIELDS))
    if unknown:
        raise TypeError(f"unexpected argument(s) {unknown}; the task's are {list(_FIELDS)}")
    if task is None:
        return RotorTask(**kwargs)
    if not isinstance(task, RotorTask):
        raise ValueError(f"task must be a RotorTask or None, got {type(task).__name__}")
    if kwargs:
        raise ValueError(f"pass a task or its arguments, not both (got task and {sorted(kwargs)})")
    return task


# --------------------------------------------------------------------- start state
def initial_state(rng: np.random.Generator) -> F64:
    """Draw a start state ``(x1, x2, 0)``: ``x1 ~ U(-1, 1)``, ``x2 ~ U(-0.5, 0.5)``.

    Stuck (``x3 = 0``, ``|k_theta x1| < Tsl`` for Table I). Two uniform draws from ``rng``
    (the env's, or sub-env's, seeded generator)."""
    x12 = rng.uniform(RESET_LOW, RESET_HIGH)
    return np.array((x12[0], x12[1], 0.0))


# --------------------------------------------------------------------- measurement
@overload
def _floor(v: float) -> float: ...
@overload
def _floor(v: F64) -> F64: ...
def _floor(v: Any) -> Any:
    return math.floor(v) if isinstance(v, float) else np.floor(v)


@overload
def _clip(v: float, hi: float) -> float: ...
@overload
def _clip(v: F64, hi: float) -> F64: ...
def _clip(v: Any, hi: float) -> Any:
    if isinstance(v, float):
        return hi if v > hi else (-hi if v < -hi else v)
    return np.maximum(np.minimum(v, hi), -hi)


def observation(
    task: RotorTask, x1: Any, theta_l: Any, normal: Any = 0.0, out: F64 | None = None
) -> F64:
    """The measurement of ``RotorFriction-v0``: ``y``, or ``(y, theta_u, theta_l)``.

    Parameters
    ----------
    task : RotorTask
    x1 : float or ndarray (N,)
        String twist [rad].
    theta_l : float or ndarray (N,)
        Lower-disc angle since the reset [rad] (``theta_u = x1 + theta_l``).
    normal : float or ndarray (N,)
        Standard normal draw(s) for the noise on ``y`` (used when ``noise_std > 0``).
    out : ndarray (N, obs_dim), optional
        Write the batched observation here (and return it) instead of a new array.

    Returns
    -------
    ndarray, shape (obs_dim,) or (N, obs_dim)
        Incremental encoders count whole increments of each disc angle
        (``theta_q = q floor(theta/q)``, ``y = theta_u_q - theta_l_q``), the noise is added
        to ``y``, ``y`` saturates at ``Y_MAX`` and the angles at ``THETA_MAX``.
    """
    scalar = isinstance(x1, float)
    if task.plain_y:
        if scalar:  # the single env's hot path
            return np.array((Y_MAX if x1 > Y_MAX else (-Y_MAX if x1 < -Y_MAX else x1),))
        if out is not None:  # the vector env's hot path: two in-place passes
            col = out[:, 0]
            np.minimum(x1, Y_MAX, out=col)
            np.maximum(col, -Y_MAX, out=col)
            return out
        y = _clip(x1, Y_MAX)
        return np.array((y,)) if scalar else y.reshape(-1, 1)
    q = task.quantization
    enc = task.observe_encoders
    if q > 0.0 or enc:
        th_u = x1 + theta_l
        th_l = theta_l
        if q > 0.0:
            th_u = q * _floor(th_u / q)
            th_l = q * _floor(th_l / q)
        y = th_u - th_l
    else:
        y = x1
    if task.noise_std > 0.0:
        y = y + task.noise_std * normal
    y = _clip(y, Y_MAX)
    if enc:
        parts = (y, _clip(th_u, THETA_MAX), _clip(th_l, THETA_MAX))
        if scalar:
            return np.array(parts)
        return np.stack(parts, axis=-1, out=out)
    if scalar:
        return np.array((y,))
    if out is not None:
        out[:, 0] = y
        return out
    return y.reshape(-1, 1)


# --------------------------------------------------------------------------- reward
@overload
def reward(task: RotorTask, x3: float, action: float) -> float: ...
@overload
def reward(task: RotorTask, x3: F64, action: F64) -> F64: ...
def reward(task: RotorTask, x3: Any, action: Any) -> Any:
    """``exp(-0.5 ((x3 - omega_ref)/reward_width)^2) - effort_weight a^2`` at the end of
    the step, in ``[-effort_weight, 1]``; ``action`` is the clipped normalised action."""
    exp = math.exp if isinstance(x3, float) else exp_in_place
    return stick_slip_reward(
        x3, task.omega_ref, action, task.reward_width, task.effort_weight, exp
    )


# ---------------------------------------------------------------- argument checks
def action_value(action: Any) -> float:
    """The normalised action of one env as a float clipped to ``[-1, 1]``.

    Accepts an array (or list) of one real number, shape ``(1,)`` or ``()``; rejects bool,
    complex and string data, wrong shapes and NaN/inf with a ``ValueError``."""
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
        a = action.item()
        if -1.0 <= a <= 1.0:  # the single env's hot path (NaN fails the comparison)
            return a
    else:
        arr = real_array("action", action, finite=False)
        if arr.shape not in ((1,), ()):
            raise ValueError(
                f"action must have shape (1,) (the normalised voltage), got {arr.shape}"
            )
        a = float(arr.reshape(-1)[0])
    if not math.isfinite(a):
        raise ValueError(f"action must be finite, got {action!r}")
    return 1.0 if a > 1.0 else (-1.0 if a < -1.0 else a)


def action_values(actions: Any, num_envs: int) -> F64:
    """The ``(N,)`` normalised actions of N sub-envs, clipped to ``[-1, 1]`` (new array).

    Accepts shape ``(N, 1)`` or ``(N,)`` of real numbers; rejects bool, complex, string
    data, wrong shapes and NaN/inf (naming the sub-envs) with a ``ValueError``."""
    n = num_envs
    if type(actions) is np.ndarray and actions.shape == (n, 1) and actions.dtype.kind == "f":
        arr = actions.reshape(n).astype(np.float64)
    else:
        arr = real_array("actions", actions, finite=False)
        if arr.shape == (n, 1):
            arr = arr.reshape(n)
        elif arr.shape != (n,):
            raise ValueError(
                f"actions must have shape ({n}, 1) (the normalised voltages), got {arr.shape}"
            )
    # one reduction on the hot path; the sum of finite values can only overflow for
    # |a| > 1e304, then the element-wise check decides
    if not math.isfinite(float(np.add.reduce(arr))) and not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        raise ValueError(f"actions must be finite; non-finite in sub-envs {bad}")
    np.minimum(arr, 1.0, out=arr)
    return np.maximum(arr, -1.0, out=arr)


@dataclass(frozen=True)
class ResetRequest:
    """What a validated ``reset(options=...)`` asks for (nothing applied yet)."""

    #: the task to use from this episode on (a new set-point, or the same task)
    task: RotorTask
    #: start states ``(3,)`` (single env) or ``(N, 3)`` (vector env), or ``None``: draw
    state: F64 | None


def check_option_keys(
    options: Any, allowed: Iterable[str], owner: str = "this env"
) -> dict[str, Any]:
    """``reset`` options as a new dict (``{}`` for ``None``), refusing unknown names.

    Every env layer of the project calls it first in ``reset`` with the names it accepts:
    its own and those of the layers it wraps (:func:`option_keys`), so a misspelt key
    (``"State"``) is refused before anything changes instead of being ignored.

    Raises
    ------
    ValueError
        If ``options`` is not a dict or ``None``, or names a key not in ``allowed`` (the
        message names the key, ``owner`` and the allowed keys).
    """
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    names = tuple(allowed)
    for key in options:
        if key not in names:
            raise ValueError(
                f"options[{key!r}] is not a reset option of {owner}; allowed: "
                + ", ".join(repr(k) for k in names)
            )
    return dict(options)


def option_keys(env: Any) -> tuple[str, ...] | None:
    """The ``reset`` option names ``env`` accepts: the ``reset_option_keys`` attribute of
    the outermost layer that has one (looked up through Gymnasium wrappers), or ``None``
    where no layer declares them (an env from elsewhere: its options are not checked)."""
    try:
        getter = getattr(env, "get_wrapper_attr", None)
        keys = getter("reset_option_keys") if getter is not None else env.reset_option_keys
    except AttributeError:
        return None
    return None if keys is None else tuple(keys)


def reset_options(
    task: RotorTask,
    options: Any,
    num_envs: int | None = None,
    *,
    allowed: tuple[str, ...] = ("omega_ref", "state"),
) -> ResetRequest:
    """Validate ``reset`` options as a whole before anything changes (atomic reset).

    ``"omega_ref"`` (if in ``allowed``) sets the set-point from this episode on;
    ``"state"`` is the start state, ``(3,)``, or for ``num_envs=N`` ``(N, 3)`` or ``(3,)``
    (broadcast). ``None`` values mean "not given". Any other key is refused
    (:func:`check_option_keys`).

    Raises
    ------
    ValueError
        Naming ``options[...]`` on a bad value or an unknown key (nothing is changed by
        this function).
    """
    options = check_option_keys(options, allowed, "RotorFriction-v0")
    new = task
    w = options.get("omega_ref")
    if w is not None:
        new = task.replace(omega_ref=real_number("options['omega_ref']", w))
    x = options.get("state")
    state = None
    if x is not None:
        if num_envs is None:
            state = real_array("options['state']", x, (3,))
        else:
            state = real_array("options['state']", x)
            if state.shape == (3,):
                state = np.broadcast_to(state, (num_envs, 3))
            if state.shape != (num_envs, 3):
                raise ValueError(
                    f"options['state'] must be a finite array of shape ({num_envs}, 3) or "
                    f"(3,), got shape {state.shape}"
                )
        if not np.all(np.abs(state) <= STATE_MAX):
            raise ValueError(
                f"options['state'] must lie within +-{STATE_MAX:g} (rad, rad/s), got "
                f"largest magnitude {float(np.max(np.abs(state))):.3g}"
            )
    return ResetRequest(new, state)


def check_finite_state(x1: float, x2: float, x3: float) -> None:
    """Raise ``FloatingPointError`` if a simulated state is not finite: the env never
    returns an observation computed from a non-finite state."""
    if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)):
        raise FloatingPointError(
            f"the simulated state became non-finite ({x1!r}, {x2!r}, {x3!r}); "
            "reset the environment"
        )
