"""``fit_params``: the output-error identification of :class:`~rotor_gym.params.RotorParams`.

Two stages:

1. **initial guess**: the steady-state friction points ``k_theta x1 = Tfl(w)`` of the
   record's slip plateaus, fitted to the law (13) (:mod:`rotor_gym.identify.steady`),
   or ``initial`` where that simulates the record better (few or badly spread plateaus
   can extrapolate the curve far off);
2. **output error**: :func:`scipy.optimize.least_squares` (trust-region reflective) on
   the multiple-shooting residual of the encoder angles, simulated with the env's exact
   stepper (:mod:`rotor_gym.identify.shooting`), over the free parameters and the
   initial state of every segment. First the states alone are fitted at the guess, then
   the parameters with the states eliminated (fitted again at every trial).

The free parameters are searched in scaled coordinates: the non-negative ones as the
logarithm of their ratio to the start value (rates and levels can be off by factors; one
that starts at 0 starts at 1e-3 of a typical magnitude), the signed ``T1``, ``T2``
linearly in units of their magnitude. A
trial parameter set that :class:`~rotor_gym.params.RotorParams` refuses, or that the
stepper cannot simulate, gets a large residual, so the trust region steps back.

Uncertainty: the covariance of the fitted coordinates is ``s^2 (J^T J)^-1`` with ``J``
the projected Jacobian at the optimum (the states eliminated, so it accounts for them) and
``s^2 = 2 cost / (m - n)``, the states counted in ``n``; the standard errors follow by the
chain rule (quantization errors are not white noise, yet on simulated 2000-count
staircases the stated errors match the actual ones: ``docs/identification.md``). A field
is flagged *undetermined* when the data leave it free: it takes part in a direction of the
information matrix whose eigenvalue is below :data:`COND_MIN` of the largest (a change
the residual does not see, whatever the noise, such as scaling every torque and inertia
of (12) by one factor; its standard error is then ``inf``), or its relative standard
error exceeds :data:`REL_STDERR_MAX`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from rotor_gym.friction import friction_torque
from rotor_gym.identify.data import check_experiment
from rotor_gym.identify.shooting import ShootingProblem
from rotor_gym.identify.steady import (
    FRICTION_FIELDS,
    SteadyPoints,
    fit_friction_curve,
    steady_points,
)
from rotor_gym.params import RotorParams, check_params
from rotor_gym.stepper import DEFAULT_MAX_STEP
from rotor_gym.validation import real_array, real_number

__all__ = [
    "COND_MIN",
    "FITTABLE_FIELDS",
    "REL_STDERR_MAX",
    "IdentificationResult",
    "fit_params",
    "friction_curve_error",
]

F64 = NDArray[np.float64]

#: Every field ``free`` may name (``u_max``, the amplifier limit, is not in the data).
FITTABLE_FIELDS = ("Ju", "km", "bup", "k_theta", "Jl", *FRICTION_FIELDS)
#: Relative standard error above which a fitted field counts as undetermined.
REL_STDERR_MAX = 0.5
#: Eigenvalue (relative to the largest) of the information matrix of the scaled
#: coordinates below which its direction counts as unobservable.
COND_MIN = 1e-10
#: Length of the projection of a field's unit vector on the unobservable directions that
#: flags it.
NULL_WEIGHT = 0.1
#: ``ftol`` of ``least_squares``: relative cost decrease that ends the fit (noise-free
#: data keep decreasing by orders of magnitude until round-off).
FTOL = 1e-9
#: Central-difference step of the scaled parameter coordinates.
PARAM_STEP = 1e-6
#: Signed fields (any sign allowed).
_SIGNED = frozenset(("T1", "T2"))
#: Search range of the log coordinates: a factor of 1e4 either way from the start.
_LOG_RANGE = math.log(1e4)
#: Search range of the linear coordinates, in units of their scale.
_LIN_RANGE = 1e3


class _Coordinates:
    """Scaled search coordinates ``z`` of the free fields around a start parameter set."""

    def __init__(self, start: RotorParams, free: tuple[str, ...]) -> None:
        self.start = start
        self.free = free
        torque = max(start.Tsl, abs(start.T1), abs(start.T2), 1e-6)
        typical = {"T1": torque, "T2": torque, "Tsl": torque, "bl": torque}
        small = np.array([1e-3 * typical.get(f, 1.0) for f in free])
        value = np.array([getattr(start, f) for f in free], dtype=np.float64)
        self.log = np.array([f not in _SIGNED for f in free])
        # a field >= 0 that starts at 0 starts a little above it instead: a start on the
        # bound would truncate every step of the trust region to nothing
        self.ref = np.where(self.log, np.maximum(value, small), value)
        self.scale = np.maximum(np.abs(value), small)
        self.lower = np.where(self.log, -_LOG_RANGE, -_LIN_RANGE)
        self.upper = np.where(self.log, _LOG_RANGE, _LIN_RANGE)

    def values(self, z: F64) -> F64:
        """The fields' values at ``z``."""
        return np.where(self.log, self.ref * np.exp(np.where(self.log, z, 0.0)),
                        self.ref + self.scale * z)  # fmt: skip

    def derivative(self, z: F64) -> F64:
        """``d value / d z`` per field."""
        return np.where(self.log, self.values(z), self.scale)

    def params(self, z: F64) -> RotorParams:
        """The parameter set at ``z`` (``ValueError`` if invalid)."""
        return self.start.replace(
            **{f: float(v) for f, v in zip(self.free, self.values(z), strict=True)}
        )


@dataclass(frozen=True)
class IdentificationResult:
    """What :func:`fit_params` found.

    Attributes
    ----------
    params : RotorParams
        The fitted parameters (the fields not in ``free`` are those of ``initial``).
    free : tuple of str
        The fitted fields.
    stderr : dict
        Standard error of each fitted field (its unit).
    undetermined : dict
        ``True`` for each fitted field the data do not determine (module docstring).
    rms : float
        Root mean square of the angle residual at the optimum [rad].
    residual : ndarray
        The residual vector at the optimum (simulated minus measured angles, per
        segment less its mean) [rad]; ``cost = 0.5 * sum(residual**2)``.
    initial : RotorParams
        The ``initial`` argument (Table I by default).
    guess : RotorParams
        The start of the output-error fit: ``initial`` with the friction fields of the
        steady-state curve fit, or ``initial`` itself where that simulates the record
        better.
    points : SteadyPoints
        The steady-state friction points behind ``guess``.
    covariance : ndarray, shape (F, F)
        Covariance of the fitted fields (order of ``free``).
    success : bool
        Whether ``least_squares`` reported convergence.
    message : str
        Its message.
    n_fev, n_jev : int
        Residual and Jacobian evaluations of the output-error fit (both stages).
    n_segments : int
        Shooting segments.
    elapsed_s : float
        Wall time of the fit [s].
    """

    params: RotorParams
    free: tuple[str, ...]
    stderr: dict[str, float]
    undetermined: dict[str, bool]
    rms: float
    residual: F64 = field(repr=False)
    initial: RotorParams = field(repr=False)
    guess: RotorParams = field(repr=False)
    points: SteadyPoints = field(repr=False)
    covariance: F64 = field(repr=False)
    success: bool = True
    message: str = ""
    n_fev: int = 0
    n_jev: int = 0
    n_segments: int = 0
    elapsed_s: float = 0.0

    @property
    def cost(self) -> float:
        """``0.5 * sum(residual**2)`` [rad^2]."""
        return 0.5 * float(self.residual @ self.residual)

    def friction_error(self, reference: RotorParams, speeds: ArrayLike | None = None) -> float:
        """:func:`friction_curve_error` of the fitted parameters against ``reference``."""
        return friction_curve_error(self.params, reference, speeds)

    def table(self) -> str:
        """Markdown table: field, fitted value, standard error, initial value, flag."""
        lines = [
            "| field | fitted | stderr | initial | undetermined |",
            "|---|---:|---:|---:|:---:|",
        ]
        for f in self.free:
            lines.append(
                f"| {f} | {getattr(self.params, f):.6g} | {self.stderr[f]:.3g} | "
                f"{getattr(self.initial, f):.6g} | {'yes' if self.undetermined[f] else ''} |"
            )
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (no arrays but the covariance); an infinite standard
        error (an undetermined field) is ``None``."""
        return {
            "params": self.params.as_dict(),
            "free": list(self.free),
            "stderr": {f: (e if math.isfinite(e) else None) for f, e in self.stderr.items()},
            "undetermined": dict(self.undetermined),
            "rms_rad": self.rms,
            "cost": self.cost,
            "initial": self.initial.as_dict(),
            "guess": self.guess.as_dict(),
            "steady_points": {
                "speed": self.points.speed.tolist(),
                "torque": self.points.torque.tolist(),
            },
            "covariance": self.covariance.tolist(),
            "success": self.success,
            "message": self.message,
            "n_fev": self.n_fev,
            "n_jev": self.n_jev,
            "n_segments": self.n_segments,
            "elapsed_s": self.elapsed_s,
        }


def friction_curve_error(
    params: RotorParams, reference: RotorParams, speeds: ArrayLike | None = None
) -> float:
    """Largest ``|Tfl(w) - Tfl_ref(w)|`` of the law (13) of ``params`` against that of
    ``reference`` over ``speeds`` (default 400 log-spaced speeds in [0.01, 10] rad/s),
    relative to ``reference.Tsl``.

    Raises
    ------
    ValueError
        For invalid parameters or empty or non-finite speeds.
    """
    ref = check_params(reference)
    model = check_params(params)
    w = np.geomspace(0.01, 10.0, 400) if speeds is None else real_array("speeds", speeds)
    if w.size == 0:
        raise ValueError("speeds must not be empty")
    diff = np.asarray(friction_torque(w, model)) - np.asarray(friction_torque(w, ref))
    return float(np.abs(diff).max() / ref.Tsl)


def _free_fields(free: Iterable[str] | str | None) -> tuple[str, ...]:
    if free is None:
        return FRICTION_FIELDS
    if isinstance(free, str):
        free = [s.strip() for s in free.split(",") if s.strip()]
    names = list(free)
    for f in names:
        if not isinstance(f, str):
            raise ValueError(f"free must name fields as strings, got {f!r}")
    unknown = [f for f in names if f not in FITTABLE_FIELDS]
    if unknown:
        why = " (u_max, the amplifier limit, is not in the data)" if "u_max" in unknown else ""
        raise ValueError(
            f"free names unknown or unfittable field(s) {unknown}{why}; "
            f"the fittable fields are {list(FITTABLE_FIELDS)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"free names a field twice: {names}")
    if not names:
        raise ValueError("free must name at least one field")
    return tuple(f for f in FITTABLE_FIELDS if f in names)


class _Objective:
    """The residual over the scaled parameters ``z``, the segments' initial states
    eliminated (fitted at every ``z``, warm started from the best ones so far), and its
    Jacobian: central differences over ``z`` at the fitted states, projected on the
    complement of the state directions (variable projection, Kaufman's form)."""

    def __init__(self, prob: ShootingProblem, coords: _Coordinates, x0: F64) -> None:
        self.prob = prob
        self.coords = coords
        self.best_x = x0
        self.best_cost = math.inf
        self.penalty = 1.0
        self._cache: tuple[F64, F64, F64, F64] | None = None  # z, x, r, js

    def _at(self, z: F64) -> tuple[F64, F64, F64] | None:
        if self._cache is not None and np.array_equal(self._cache[0], z):
            return self._cache[1:]
        try:
            p = self.coords.params(z)
            x, r, js = self.prob.fit_states(p, self.best_x)
        except (ValueError, RuntimeError):
            return None
        if not np.all(np.isfinite(r)):
            return None
        cost = float(r @ r)
        if cost < self.best_cost:
            self.best_cost, self.best_x = cost, x
        self._cache = (z.copy(), x, r, js)
        return x, r, js

    def fun(self, z: F64) -> F64:
        got = self._at(z)
        return np.full(self.prob.n_residuals, self.penalty) if got is None else got[1]

    def states(self, z: F64) -> F64:
        got = self._at(z)
        return self.best_x if got is None else got[0]

    def _plain(self, z: F64, x: F64) -> F64 | None:
        try:
            r = self.prob.residual(self.coords.params(z), x)
        except (ValueError, RuntimeError):
            return None
        return r if np.all(np.isfinite(r)) else None

    def jac(self, z: F64) -> F64:
        got = self._at(z)
        n = z.size
        cols = np.zeros((self.prob.n_residuals, n))
        if got is None:
            return cols
        x, r0, js = got
        for i in range(n):
            dz = np.zeros(n)
            dz[i] = PARAM_STEP
            rp, rm = self._plain(z + dz, x), self._plain(z - dz, x)
            if rp is not None and rm is not None:
                cols[:, i] = (rp - rm) / (2.0 * PARAM_STEP)
            elif rp is not None:
                cols[:, i] = (rp - r0) / PARAM_STEP
            elif rm is not None:
                cols[:, i] = (r0 - rm) / PARAM_STEP
        return self.prob.project(js, cols)


def _uncertainty(jac: F64, residual: F64, n_states: int) -> tuple[F64, NDArray[np.bool_]]:
    """Covariance of the coordinates ``z`` from the projected Jacobian, and the flags of
    the coordinates in an unobservable direction (module docstring).

    The coordinates are relative changes (log or scaled), so the eigenvalues of the
    information matrix ``J^T J`` compare across fields. The covariance is the
    pseudo-inverse on the observable directions."""
    m, n = jac.shape
    info = jac.T @ jac
    info = 0.5 * (info + info.T)
    s2 = float(residual @ residual) / max(m - n - n_states, 1)
    lam, vec = np.linalg.eigh(info)
    top = max(float(lam.max(initial=0.0)), 1e-300)
    null = vec[:, lam <= COND_MIN * top]
    flags = np.sqrt((null**2).sum(axis=1)) > NULL_WEIGHT
    cov = s2 * np.linalg.pinv(info, rcond=COND_MIN, hermitian=True)
    return cov, flags


def fit_params(
    t: ArrayLike,
    u: ArrayLike,
    theta_u: ArrayLike,
    theta_l: ArrayLike,
    *,
    initial: RotorParams | None = None,
    free: Iterable[str] | str | None = None,
    segment: float = 2.0,
    max_nfev: int = 100,
    max_step: float = DEFAULT_MAX_STEP,
) -> IdentificationResult:
    """Fit :class:`RotorParams` to a recorded experiment by output error.

    Parameters
    ----------
    t, u, theta_u, theta_l : array_like, shape (N,)
        The record (:mod:`rotor_gym.identify.data`): uniformly sampled times [s], the
        input voltage held over each period [V], the upper and lower encoder angles
        [rad] (``theta_u - theta_l`` is the twist ``x1``).
    initial : RotorParams, optional
        The known parameters and the start of the search (Table I by default).
    free : iterable of str or str, optional
        The fields to fit (a list or a comma-separated string), any of
        :data:`FITTABLE_FIELDS`; default the friction law (13),
        ``Tsl, T1, T2, w1, w2, bl``. The others keep the values of ``initial``.
    segment : float, optional
        Longest shooting segment [s] (default 2 s; shorter than a stick-slip period).
    max_nfev : int, optional
        Most residual evaluations of the joint output-error stage.
    max_step : float, optional
        Largest sub-step of the stepper [s] (the env's default).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ValueError
        For a bad record (unequal lengths, non-finite values, non-uniform or
        non-increasing time, fewer than ``MIN_SAMPLES`` samples, no slip of the lower
        disc; see :func:`~rotor_gym.identify.data.check_experiment`), an unknown or
        unfittable name in ``free``, or a bad option; nothing is fitted then.
    """
    t_start = time.perf_counter()
    exp = check_experiment(t, u, theta_u, theta_l)
    init = check_params(initial)
    names = _free_fields(free)
    seg = real_number("segment", segment, positive=True)
    if seg < 2 * exp.dt:
        raise ValueError(f"segment must be at least two periods ({2 * exp.dt} s), got {seg}")
    if isinstance(max_nfev, bool) or not isinstance(max_nfev, (int, np.integer)) or max_nfev < 1:
        raise ValueError(f"max_nfev must be an integer >= 1, got {max_nfev!r}")
    prob = ShootingProblem(exp, seg, real_number("max_step", max_step, positive=True))

    points = steady_points(exp, init.k_theta)
    curve = fit_friction_curve(points, init, [f for f in names if f in FRICTION_FIELDS])
    # stage 1: the segments' initial states, from the data's estimates, at the curve fit
    # and at ``initial``; the fit starts from the one with the lower residual (few or
    # poorly spread points can extrapolate the curve far off)
    x_data = prob.initial_states()
    starts = []
    for cand in dict.fromkeys((curve, init)):
        try:
            xs, rs, _ = prob.fit_states(cand, x_data, iterations=40, rtol=1e-10)
        except (ValueError, RuntimeError):
            continue
        if np.all(np.isfinite(rs)):
            starts.append((float(rs @ rs), cand, xs, rs))
    if not starts:
        raise ValueError(
            "neither the steady-state guess nor initial can be simulated on this record"
        )
    _, guess, x1, r1 = min(starts, key=lambda c: c[0])
    coords = _Coordinates(guess, names)
    obj = _Objective(prob, coords, x1)
    obj.best_cost = float(r1 @ r1)
    obj.penalty = 10.0 * max(float(np.abs(r1).max()), 1.0)
    # stage 2: the parameters, the states eliminated
    nz = len(names)
    sol = least_squares(
        obj.fun, np.zeros(nz), jac=obj.jac, bounds=(coords.lower, coords.upper),
        method="trf", x_scale="jac", ftol=FTOL, xtol=1e-12, gtol=1e-12,
        max_nfev=max_nfev,
    )  # fmt: skip
    z = sol.x
    params = coords.params(z)
    residual = obj.fun(z)
    cov_z, flags = _uncertainty(obj.jac(z), residual, 3 * prob.n_segments)
    g = coords.derivative(z)
    cov = cov_z * np.outer(g, g)
    err = np.where(flags, np.inf, np.sqrt(np.maximum(np.diag(cov), 0.0)))
    stderr = {f: float(e) for f, e in zip(names, err, strict=True)}
    und = {}
    for i, f in enumerate(names):
        size = max(abs(getattr(params, f)), 0.0 if coords.log[i] else float(coords.scale[i]))
        und[f] = bool(flags[i] or not (err[i] <= REL_STDERR_MAX * size))
    return IdentificationResult(
        params=params,
        free=names,
        stderr=stderr,
        undetermined=und,
        rms=float(np.sqrt(np.mean(residual**2))),
        residual=residual,
        initial=init,
        guess=guess,
        points=points,
        covariance=cov,
        success=bool(sol.success),
        message=str(sol.message),
        n_fev=int(sol.nfev),
        n_jev=int(sol.njev or 0),
        n_segments=prob.n_segments,
        elapsed_s=time.perf_counter() - t_start,
    )
