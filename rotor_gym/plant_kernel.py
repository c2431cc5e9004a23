"""How the stepper runs: :mod:`rotor_gym.stepper` compiled by numba, or as plain Python.

:func:`kernel` gives the stepper's two entry points, :func:`~rotor_gym.stepper.step` (one
rotor, one period) and :func:`~rotor_gym.stepper.advance` (N rotors), from one of two
executors of the same text:

* **compiled** (the default): numba (``nogil``, ``error_model="numpy"``) compiles copies
  of the module's functions whose globals name each other's compiled versions, so they
  call each other compiled; the small ones that sit in the vectorised loops are inlined
  there (a call inside a loop keeps LLVM from vectorising it). Compilation happens on the
  first call (about 15 s) and is cached on disk (later processes load it in well under a
  second). Where no cache directory is writable (a read-only install without a writable
  ``NUMBA_CACHE_DIR``) it compiles without the cache, with one warning;
* **python**: the functions as they are, on plain floats. Without numba, or with
  ``ROTOR_GYM_JIT=0`` in the environment, this is what :func:`kernel` gives. The same
  IEEE arithmetic in the same order, so the same numbers as the compiled executor
  (``tests/rotor_gym/test_stepper.py``), at interpreter speed.
"""

from __future__ import annotations

import os
import types
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from rotor_gym import rewards, stepper
from rotor_gym.params import DEFAULT_PARAMS, RotorParams, check_params
from rotor_gym.validation import real_number

__all__ = ["BoundStepper", "Kernel", "jit_enabled", "kernel"]

#: The stepper's functions in the compiled namespace; the ``_INLINE`` ones are inlined
#: into their callers.
_FUNCS = (
    "fast_tanh", "hermite_root", "stuck", "mode", "_rk4", "_rk4_inline", "_slip_fast",
    "_pieces", "_slip", "_stick_eval", "_stick_root", "_extremum_clear", "_stick",
    "_period_events", "_period", "step", "_slip_rows", "_stick_end", "_gather_slip",
    "_stick_rows", "advance", "step_torques", "period_columns",
)  # fmt: skip
_INLINE = frozenset(("fast_tanh", "stuck", "_rk4_inline", "_slip_fast", "_stick_end"))


class Kernel(NamedTuple):
    """The stepper's entry points on one executor.

    ``step(c, x1, x2, x3, u, dt) -> (x1, x2, x3, dtheta_l, ok)``,
    ``step_torques(c, x1, x2, x3, u, tu, tl, dt) -> (x1, x2, x3, dtheta_l, ok)``,
    ``period_columns(C, dt, P)`` and ``advance(C, P, X, u, D, dt, fast, W) -> int``
    (see :mod:`rotor_gym.stepper`), and ``exp_rows(x) -> x`` (the batched rewards' exp,
    :func:`rotor_gym.rewards.exp_rows`), with
    ``c = coefficients(stepper_coefficients(...))``: the vector as this executor reads it
    fastest (an array compiled, a list of floats in Python); ``C`` such an array, or a
    read-only ``(N_COEF, N)`` array of them as columns (compiled executor only: in Python
    the shells loop over ``step_torques``).
    """

    step: Callable[..., tuple[float, float, float, float, bool]]
    advance: Callable[..., int]
    coefficients: Callable[[np.ndarray], Any]
    compiled: bool
    step_torques: Callable[..., tuple[float, float, float, float, bool]]
    period_columns: Callable[..., None]
    exp_rows: Callable[..., Any]


_PYTHON = Kernel(
    stepper.step,
    stepper.advance,
    lambda c: c.tolist(),
    False,
    stepper.step_torques,
    stepper.period_columns,
    rewards.exp_rows,
)
_COMPILED: Kernel | None = None
_JIT: bool | None = None  # None: not decided yet


def _disabled() -> bool:
    return os.environ.get("ROTOR_GYM_JIT", "1").strip().lower() in ("0", "false", "no", "off")


_LAYOUTS: list[bool] = []  # set once the overloads below are registered


def _register_layouts(numba: Any) -> None:
    """Compile-time versions of :func:`rotor_gym.stepper._column`,
    :func:`rotor_gym.stepper._entry` and :func:`rotor_gym.stepper._take`: the layout of
    the coefficients (one vector shared by all rotors, or one column each) is known from
    the argument's type, so each layout gets its own machine code from the one source,
    without a test per rotor."""
    if _LAYOUTS:
        return
    from numba.extending import overload

    # (the implementations repeat the typing functions' signatures: numba compares them)
    def shared(C: Any, i: Any) -> Any:
        return C

    def column(C: Any, i: Any) -> Any:
        return C[:, i]

    def take(C: Any, i: Any) -> Any:
        return C[:, i]

    def shared_entry(C: Any, k: Any, i: Any) -> Any:
        return C[k]

    def entry(C: Any, k: Any, i: Any) -> Any:
        return C[k, i]

    @overload(stepper._column, inline="always")
    def _column(C: Any, i: Any) -> Any:
        return shared if C.ndim == 1 else column

    @overload(stepper._entry, inline="always")
    def _entry(C: Any, k: Any, i: Any) -> Any:
        return shared_entry if C.ndim == 1 else entry

    @overload(stepper._take, inline="always")
    def _take(C: Any, i: Any) -> Any:
        return shared if C.ndim == 1 else take

    _LAYOUTS.append(True)


def _compile() -> Kernel | None:
    """The compiled executor, or ``None`` (with a warning) when numba is not importable."""
    try:
        import numba
    except ImportError as exc:  # a broken install: say so once, keep working
        warnings.warn(
            f"numba is not importable ({exc}); the rotor stepper runs as plain Python "
            "(same numbers, slower). Install numba to restore speed.",
            RuntimeWarning,
            stacklevel=4,
        )
        return None
    cache = [True]

    def jit(func: Callable[..., Any], inline: bool) -> Any:
        opts: dict[str, Any] = {"nogil": True, "error_model": "numpy"}
        if inline:
            opts["inline"] = "always"
        try:
            return numba.njit(cache=cache[0], **opts)(func)
        except RuntimeError as exc:  # "cannot cache function ...: no locator available"
            if not cache[0] or "cannot cache" not in str(exc):
                raise
            warnings.warn(
                "no writable cache directory for the compiled rotor stepper (read-only "
                "install; set NUMBA_CACHE_DIR to a writable folder to keep the compiled "
                f"code): it compiles in every process ({exc})",
                RuntimeWarning,
                stacklevel=5,
            )
            cache[0] = False
            return numba.njit(cache=False, **opts)(func)

    _register_layouts(numba)
    ns = dict(vars(stepper))  # the compiled functions' globals: each other, compiled
    for name in _FUNCS:
        f = getattr(stepper, name)
        copy = types.FunctionType(f.__code__, ns, f.__name__, f.__defaults__, f.__closure__)
        copy.__qualname__ = f.__qualname__
        ns[name] = jit(copy, name in _INLINE)
    return Kernel(
        ns["step"],
        ns["advance"],
        lambda c: c,
        True,
        ns["step_torques"],
        ns["period_columns"],
        jit(rewards.exp_rows, False),
    )


def kernel(jit: bool | None = None) -> Kernel:
    """The stepper's executor: ``jit=None`` the compiled one where available (numba
    importable, ``ROTOR_GYM_JIT`` not 0), ``True`` the compiled one, ``False`` plain
    Python.

    Raises
    ------
    RuntimeError
        For ``jit=True`` where the compiled executor is not available.
    """
    global _COMPILED, _JIT
    if jit is False:
        return _PYTHON
    if _JIT is None:
        _COMPILED = None if _disabled() else _compile()
        _JIT = _COMPILED is not None
    if _COMPILED is not None:
        return _COMPILED
    if jit:
        raise RuntimeError(
            "the compiled rotor stepper is not available (numba missing or ROTOR_GYM_JIT=0)"
        )
    return _PYTHON


def jit_enabled() -> bool:
    """Whether the stepper runs compiled by default (numba importable, ``ROTOR_GYM_JIT``
    not 0)."""
    return kernel().compiled


class BoundStepper:
    """The stepper for one parameter set on one executor: what the one-rotor and the
    N-rotor shells (:class:`~rotor_gym.simulation.RotorStepper`,
    :class:`~rotor_gym.batched.BatchedRotorStepper`) share.

    Attributes
    ----------
    params : RotorParams
    max_step : float
        The requested largest sub-step [s].
    h_max : float
        The largest sub-step used: ``max_step``, or less for a stiff parameter set.
    kernel : Kernel
        The executor (:func:`kernel`).
    """

    def __init__(
        self,
        params: RotorParams = DEFAULT_PARAMS,
        max_step: float = stepper.DEFAULT_MAX_STEP,
        jit: bool | None = None,
    ) -> None:
        coef = stepper.stepper_coefficients(params, max_step)  # validates
        self.params = check_params(params)
        self.max_step = real_number("max_step", max_step, positive=True)
        self.h_max = float(coef[stepper._HMAX])
        self._jit = jit
        self.kernel = kernel(jit)
        self._c = self.kernel.coefficients(coef)
        self._kernel_step = self.kernel.step  # (one attribute load on the hot path)
        self._kernel_step_torques = self.kernel.step_torques

    @staticmethod
    def failure(state: Any, where: str = "") -> RuntimeError:
        """The error of a period that failed (``ok`` False) from ``state``: a non-finite
        state, or more than :data:`~rotor_gym.stepper.MAX_EVENTS` switches (Zeno guard)."""
        x = tuple(float(v) for v in state)
        what = (
            "a non-finite state"
            if not all(v - v == 0.0 for v in x)
            else f"more than {stepper.MAX_EVENTS} stick/slip switches in one sub-step"
        )
        return RuntimeError(f"{where}{what}, (x1, x2, x3) = {x}")

    def __reduce__(self) -> tuple[type[BoundStepper], tuple[Any, ...]]:
        """Pickled as its arguments (the executor's compiled functions do not pickle)."""
        return type(self), (self.params, self.max_step, self._jit)
