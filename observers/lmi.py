"""LMI design of SPR observer gains, the matrix inequality (6) of the paper, with cvxpy.

With ``Lbar = P L`` the conditions (6) are linear in ``(P, Lbar, K)``::

    P >= eps I,
    A^T P + P A - C^T Lbar^T - Lbar C + 2 alpha P <= -eps I,                    (6a)
    G^T P = H - K C.                                                            (6b)

(6a) says ``Q := -((A-LC)^T P + P(A-LC)) >= 2 alpha P + eps I``, hence
``V' <= -e^T Q e <= -2 alpha V`` along the error dynamics (7) and
``|e(t)| <= sqrt(e(0)^T P e(0)/lambda_min(P)) exp(-alpha t)`` (see :mod:`observers.bound`).
The largest such ``alpha`` is a generalized-eigenvalue problem: quasi-convex, solved by
bisection over LMI feasibility problems.

Design procedure of :func:`design_spr_observer` (the *balanced* default):

1. feasibility at ``alpha = 0`` (are there SPR gains at all?);
2. unless a rate is given, the design rate is
   ``alpha_d = min((1 - backoff) alpha_max, rate_cap)``. ``alpha_max`` is the supremum of
   certified rates (bisection); at the supremum the feasible set degenerates (gains and
   the condition number of ``P`` blow up), hence the back-off. ``rate_cap`` defaults to
   ``2 ||A||_2``: twice the fastest rate at which the free linear part moves
   (``|x'| <= ||A|| |x|``). Without it, systems whose rate is unbounded (most 2-state
   examples: any rate is certifiable with large enough ``L``) would get gains that grow
   with the rate (``||L|| ~ alpha^2``, ``cond(P) ~ alpha^2``) up to where the solver
   loses accuracy;
3. at ``alpha_d``, bisection on the condition number ``kappa`` of ``P``
   (``t I <= P <= kappa t I``): the result is the best-conditioned certificate for that
   rate (the smallest transient peaking ``sqrt(cond P)`` of the bound
   ``|e(t)| <= sqrt(cond P) |e(0)| exp(-alpha t)``), not an arbitrary feasible point.
   (The equality (6b) fixes the scale of ``P``: for the rotor it forces
   ``P[2, 2] = Jl`` and ``P[2, 0] = -K Jl``, ``P[2, 1] = 0``.)

So the default optimises, in this order: the certified rate up to ``rate_cap`` (backed off
from the supremum), then the conditioning of the certificate. For the rotor the supremum
(4.67 1/s) is below the cap (9.56 1/s), so the cap does not act there.

Exact feasibility. Solvers satisfy (6b) only to their tolerance. Every solver point is
post-processed: ``L = P^-1 Lbar`` and ``K`` are kept as the gains, and ``P`` is replaced by
the nearest symmetric matrix (minimum Frobenius-norm correction
``Delta = G+^T R + R^T G+ - G+^T (R G) G+``, ``R = (H - KC) - G^T P``, ``G+`` the
pseudo-inverse) that satisfies ``G^T P = H - KC`` up to round-off. ``Q`` is then recomputed
from ``(L, P)`` and the triple is checked by :func:`observers.spr.verify_spr`, whatever
the solver status said: a point is accepted only if ``lambda_min(P) >= eps/2`` and
``lambda_min(Q - 2 alpha P) >= eps/2`` hold for the recomputed matrices (half the
strictness margin it was asked for). A verified point is accepted even when the solver
reported ``optimal_inaccurate`` (the certificate is what counts), and an unverifiable
point is rejected even when it reported ``optimal``. Solver warnings (cvxpy's "Solution
may be inaccurate") never reach the user: they are recorded in the point's status, and a
point that cannot be verified raises :class:`SolverAccuracyError`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.lure import LureSystem
from observers.spr import SPRReport, observer_matrices, verify_spr
from observers.validation import real_number

__all__ = [
    "RATE_CAP_FACTOR",
    "InfeasibleDesignError",
    "SPRDesign",
    "SolverAccuracyError",
    "certify_spr_gains",
    "default_rate_cap",
    "design_spr_observer",
]

#: Default cap of the designed rate, in units of ``||A||_2`` (see :func:`default_rate_cap`).
RATE_CAP_FACTOR = 2.0


class InfeasibleDesignError(ValueError):
    """The LMI (6) has no solution: no SPR observer gains (or not at the requested rate)."""


class SolverAccuracyError(RuntimeError):
    """The SDP solver failed or returned a point that does not pass :func:`verify_spr`."""


@dataclass(frozen=True, eq=False)
class SPRDesign:
    """Observer gains with their verified SPR certificate.

    Unpacks like python-control's ``L, P, E = lqe(...)`` (gain, certificate matrix,
    eigenvalues); the observer (5) has two gains, so the first item is the pair::

        (L, K), P, E = design_spr_observer(system)

    with ``E = eig(A - L C)``, the poles of the linear part of the error dynamics (7).
    :class:`agents.baselines.LQIDesign` unpacks the same way, ``(K, Ki), P, E``.

    Attributes
    ----------
    L : ndarray, shape (n, p)
        Output-injection gain of (5).
    K : ndarray, shape (l, p)
        Gain inside the nonlinearity of (5).
    P : ndarray, shape (n, n)
        Certificate, satisfying ``G^T P = H - KC`` up to round-off.
    Q : ndarray, shape (n, n)
        ``-((A-LC)^T P + P(A-LC))``, positive definite.
    decay_rate : float
        Certified exponential rate ``alpha = lambda_min(Q, P)/2`` of ``|e(t)|``:
        ``|e(t)| <= sqrt(e(0)^T P e(0)/lambda_min(P)) exp(-alpha t)``.
        It is the rate of :func:`observers.bound.error_bound` (default
        ``rate="generalized"``).
    eigenvalue_rate : float
        ``lambda_min(Q)/lambda_max(P)``, the (more conservative) rate of ``|e|^2``, used by
        :func:`observers.bound.error_bound` with ``rate="eigenvalue"`` (``|e|`` then decays
        at half of it).
    target_rate : float
        The ``alpha`` imposed in the LMI (6a) (``decay_rate >= target_rate``).
    max_rate : float or None
        Bisection estimate of the supremum of certified rates (``None`` when a rate was
        requested); a lower bound of it when ``rate_capped``.
    rate_capped : bool
        ``True`` when the design rate is ``rate_cap`` rather than the backed-off supremum.
    poles : ndarray of complex, shape (n,)
        ``eig(A - L C)``.
    condition_number : float
        ``lambda_max(P)/lambda_min(P)``.
    solver : str
        cvxpy solver used.
    status : str
        Solver status of the returned point.
    n_solves : int
        Number of SDPs solved.
    report : SPRReport
        Independent verification of the returned gains.
    system : LureSystem or None
        The system the gains were designed (or certified) for; ``None`` only for an
        ``SPRDesign`` built by hand.
    """

    L: NDArray[np.float64]
    K: NDArray[np.float64]
    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    decay_rate: float
    eigenvalue_rate: float
    target_rate: float
    max_rate: float | None
    rate_capped: bool
    poles: NDArray[np.complex128]
    condition_number: float
    solver: str
    status: str
    n_solves: int
    report: SPRReport
    system: LureSystem | None = None

    def __iter__(self) -> Iterator[Any]:
        """Unpack as ``(L, K), P, E`` (python-control style, see the class docstring)."""
        return iter(((self.L, self.K), self.P, self.poles))

    def to_statespace(self, *, name: str | None = None) -> Any:
        """The linear part of the observer (5) as a ``control.StateSpace``: inputs
        ``[u, y, w]``, outputs ``[x_hat, z]``, matrices ``A - L C``, ``[B, L, -G]``,
        ``[[I], [H - K C]]``, ``[[0, 0, 0], [0, K, 0]]``; the loop ``w in rho(z)`` is left
        open (:func:`observers.statespace.observer_statespace`). Needs the extra
        ``[control]``.

        Raises
        ------
        ValueError
            If the design has no ``system`` (built by hand).
        """
        if self.system is None:
            raise ValueError(
                "this SPRDesign has no system (built by hand); use "
                "observers.statespace.observer_statespace(system, design.L, design.K)"
            )
        from observers.statespace import observer_statespace

        return observer_statespace(self.system, self.L, self.K, name=name)


@dataclass
class _Outcome:
    """Result of one SDP: ``kind`` in {"ok", "infeasible", "inaccurate"}."""

    kind: str
    status: str
    report: SPRReport | None = None
    L: NDArray[np.float64] | None = None
    K: NDArray[np.float64] | None = None


def _project_equality(
    P: NDArray[np.float64], G: NDArray[np.float64], M: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Minimum-norm symmetric correction of ``P`` so that ``G^T P = M`` (exact for l = 1)."""
    P = 0.5 * (P + P.T)
    Gp = np.linalg.solve(G.T @ G, G.T)  # (l, n) pseudo-inverse
    R = M - G.T @ P
    S = R @ G
    S = 0.5 * (S + S.T)
    D = Gp.T @ R + R.T @ Gp - Gp.T @ S @ Gp
    return P + 0.5 * (D + D.T)


def cvxpy_with(solver: str) -> Any:
    """The cvxpy module, imported on first use (only designs need it), after checking that
    ``solver`` is installed (``ValueError`` naming the installed ones otherwise)."""
    import cvxpy as cp

    if solver not in cp.installed_solvers():
        raise ValueError(
            f"solver {solver!r} is not installed; available: {cp.installed_solvers()}"
        )
    return cp


class _Problem:
    """The LMIs (6) of one system, solved at given ``alpha`` (and ``kappa``)."""

    def __init__(
        self,
        system: LureSystem,
        *,
        gains: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
        eps: float,
        solver: str,
        solver_options: Mapping[str, Any] | None,
        verify_tol: float,
    ) -> None:
        self.cp = cvxpy_with(solver)
        self.sys = system
        self.gains = gains
        self.eps = eps
        self.solver = solver
        self.solver_options = dict(solver_options or {})
        self.verify_tol = verify_tol
        self.n_solves = 0

    def solve(self, alpha: float, kappa: float | None = None) -> _Outcome:
        cp = self.cp
        s = self.sys
        A, C, G, H = s.A, s.C, s.G, s.H
        n, p, l = s.n, s.n_outputs, s.n_nonlinear
        eye = np.eye(n)
        P = cp.Variable((n, n), symmetric=True)
        cons = []
        if self.gains is None:
            Lb = cp.Variable((n, p))
            K = cp.Variable((l, p))
            lin = A.T @ P + P @ A - C.T @ Lb.T - Lb @ C
            cons.append(G.T @ P == H - K @ C)
        else:
            Lg, Kg = self.gains
            F = A - Lg @ C
            lin = F.T @ P + P @ F
            cons.append(G.T @ P == H - Kg @ C)
        M = lin + 2.0 * alpha * P
        cons.append(0.5 * (M + M.T) << -self.eps * eye)
        if kappa is None:
            cons.append(P >> self.eps * eye)
            objective = cp.Minimize(0)
        else:
            t = cp.Variable()
            cons += [P >> t * eye, P << kappa * t * eye, t >= self.eps]
            objective = cp.Maximize(t)
        prob = cp.Problem(objective, cons)
        self.n_solves += 1
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # kept here, reported in the status
            try:
                prob.solve(solver=self.solver, **self.solver_options)
            except cp.error.SolverError as exc:
                return _Outcome("inaccurate", f"solver_error: {exc}")
        status = str(prob.status)
        if status == "infeasible":
            return _Outcome("infeasible", status)
        if caught:
            status += " (solver warning: " + "; ".join(str(w.message) for w in caught) + ")"
        if P.value is None:
            return _Outcome("inaccurate", status)
        if self.gains is None:
            Pv = np.asarray(P.value)
            try:
                Lv = np.linalg.solve(Pv, np.asarray(Lb.value))
            except np.linalg.LinAlgError:
                return _Outcome("inaccurate", status)
            Kv = np.asarray(K.value).reshape(l, p)
        else:
            Lv, Kv = self.gains
        Lv, Kv, _, Mv = observer_matrices(A, Lv, C, H, Kv)
        if not np.all(np.isfinite(np.asarray(P.value))):
            return _Outcome("inaccurate", status)
        P_exact = _project_equality(np.asarray(P.value, dtype=np.float64), G, Mv)
        report = verify_spr(A, Lv, C, G, H, Kv, P_exact, tol=self.verify_tol)
        # The point counts only if it satisfies the LMIs it was asked to, with at least half
        # of the strictness margin, *as recomputed here* (whatever the solver status says).
        half = 0.5 * self.eps
        ok = report.is_spr and report.margin_P >= half
        if ok:
            slack = np.linalg.eigvalsh(report.Q - 2.0 * alpha * report.P)[0]
            ok = bool(slack >= half)
        if ok:
            return _Outcome("ok", status, report, Lv, Kv)
        return _Outcome("inaccurate", f"{status} (verification failed)", report, Lv, Kv)


def _first_solve(prob: _Problem, alpha: float, what: str, meaning: str) -> _Outcome:
    out = prob.solve(alpha)
    if out.kind == "infeasible":
        raise InfeasibleDesignError(
            f"LMI (6) is infeasible {what}: {meaning} (solver {prob.solver} status 'infeasible')"
        )
    if out.kind != "ok":
        detail = ""
        if out.report is not None:
            r = out.report
            detail = (
                f"; verification: lambda_min(P) = {r.margin_P:.3g}, lambda_min(Q) = "
                f"{r.margin_Q:.3g}, relative equality residual = {r.relative_residual:.3g}, "
                f"certified rate = {r.decay_rate:.4g}"
            )
        raise SolverAccuracyError(
            f"solver {prob.solver} returned status '{out.status}' {what}{detail}"
        )
    return out


def _max_rate(
    prob: _Problem, base: _Outcome, rate_tol: float, limit: float
) -> tuple[float, float, _Outcome]:
    """Bisection for the supremum of certified rates up to ``limit``.

    Returns ``(alpha_lo, alpha_hi, best)``: ``alpha_lo`` certified (by ``best``),
    ``alpha_hi`` not; ``alpha_hi = inf`` when a rate ``>= limit`` is certified.
    """
    assert base.report is not None
    best = base
    lo = max(0.0, base.report.decay_rate)
    if lo >= limit:
        return lo, math.inf, best
    hi = max(1.0, 2.0 * lo)
    while True:  # doubling, the last try clamped to the limit
        clamped = hi >= limit
        if clamped:
            hi = limit
        out = prob.solve(hi)
        if out.kind != "ok":
            break
        assert out.report is not None
        best, lo = out, max(hi, out.report.decay_rate)
        if clamped or lo >= limit:
            return lo, math.inf, best
        hi = 2.0 * lo
    for _ in range(200):
        if hi - lo <= rate_tol * hi:
            break
        mid = 0.5 * (lo + hi)
        out = prob.solve(mid)
        if out.kind == "ok":
            assert out.report is not None
            best, lo = out, max(mid, min(out.report.decay_rate, hi))
        else:
            hi = mid
    return lo, hi, best


def _design(
    out: _Outcome,
    prob: _Problem,
    target: float,
    max_rate: float | None,
    rate_capped: bool = False,
) -> SPRDesign:
    assert out.report is not None and out.L is not None and out.K is not None
    r = out.report
    arrays = [np.array(a, dtype=np.float64) for a in (out.L, out.K, r.P, r.Q)]
    s = prob.sys
    poles = np.linalg.eigvals(s.A - arrays[0] @ s.C).astype(np.complex128)
    for a in (*arrays, poles):
        a.setflags(write=False)
    return SPRDesign(
        L=arrays[0],
        K=arrays[1],
        P=arrays[2],
        Q=arrays[3],
        decay_rate=r.decay_rate,
        eigenvalue_rate=r.eigenvalue_rate,
        target_rate=target,
        max_rate=max_rate,
        rate_capped=rate_capped,
        poles=poles,
        condition_number=float(r.eig_P[-1] / r.eig_P[0]),
        solver=prob.solver,
        status=out.status,
        n_solves=prob.n_solves,
        report=r,
        system=s,
    )


def default_rate_cap(system: LureSystem) -> float:
    """``RATE_CAP_FACTOR * ||A||_2`` [1/s] (``RATE_CAP_FACTOR`` 1/s if ``A = 0``).

    The default cap of the rate that :func:`design_spr_observer` maximises: twice the
    fastest rate at which the free linear part moves (``|x'| <= ||A||_2 |x|``).

    Parameters
    ----------
    system : LureSystem
        The (loop-transformed) system.

    Returns
    -------
    float
        The cap [1/s], ``> 0``.
    """
    if not isinstance(system, LureSystem):
        raise ValueError(f"system must be a LureSystem, got {type(system).__name__}")
    scale = float(np.linalg.norm(system.A, 2))
    return RATE_CAP_FACTOR * (scale if scale > 0.0 else 1.0)


def design_spr_observer(
    system: LureSystem | Any,
    *,
    G: ArrayLike | None = None,
    H: ArrayLike | None = None,
    rho: Any = None,
    slope: float = 0.0,
    decay_rate: float | None = None,
    backoff: float = 0.1,
    rate_cap: float | None = None,
    minimize_condition: bool = True,
    eps: float = 1e-7,
    rate_tol: float = 1e-3,
    kappa_tol: float = 0.02,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    verify_tol: float = 1e-8,
) -> SPRDesign:
    """Design SPR observer gains ``L, K`` for the Lur'e system (4) by the LMI (6).

    The default is a balanced design (module docstring): the certified rate
    ``alpha = min((1 - backoff) alpha_max, rate_cap)``, then at that rate the certificate
    ``P`` of smallest condition number.

    Parameters
    ----------
    system : LureSystem or control.StateSpace
        The (loop-transformed) system; ``system.A`` plays the role of ``A~`` of (14). A
        continuous-time ``control.StateSpace`` is its linear part ``(A, B, C, 0)``, with
        the nonlinearity given by ``G``, ``H``, ``rho`` (and ``slope``):
        :meth:`LureSystem.from_statespace` builds the system (extra ``[control]``).
    G, H : array_like, optional
        With a ``control.StateSpace`` only (and then required): the nonlinearity's input
        matrix ``G`` (n x l) and argument matrix ``H`` (l x n) of (4).
    rho : MonotoneMap, optional
        With a ``control.StateSpace`` only (and then required): the maximal monotone map
        of (4). The LMI (6) does not depend on it (the gains hold for every maximal
        monotone ``rho``), the design's ``system`` (for :class:`observers.SPRObserver`
        and :meth:`SPRDesign.to_statespace`) does.
    slope : float
        With a ``control.StateSpace`` only: ``m`` of the loop transformation (14), the
        system matrix taken as ``A - m G H``.
    decay_rate : float, optional
        Certified rate ``alpha >= 0`` of ``|e(t)|`` to impose. ``None`` (default): the
        balanced rate ``min((1 - backoff) alpha_max, rate_cap)``, ``alpha_max`` the
        supremum of certified rates found by bisection.
    backoff : float
        Relative back-off from the supremum, in ``[0, 1)`` (only with ``decay_rate=None``).
    rate_cap : float, optional
        Largest rate the default design aims for [1/s] (only with ``decay_rate=None``);
        ``None``: :func:`default_rate_cap`, ``2 ||A||_2``. Pass a larger value for a
        faster observer with larger gains.
    minimize_condition : bool
        Minimise the condition number of ``P`` at the design rate (bisection); otherwise
        return the first feasible point.
    eps : float
        Strictness margin of ``P >= eps I`` and of (6a).
    rate_tol : float
        Relative tolerance of the rate bisection.
    kappa_tol : float
        Relative tolerance of the condition-number bisection.
    solver : str
        A cvxpy SDP solver (``"CLARABEL"``, ``"SCS"``, ...).
    solver_options : mapping, optional
        Keyword options passed to ``Problem.solve``.
    verify_tol : float
        Relative tolerance of the independent check of ``G^T P = H - KC``.

    Returns
    -------
    SPRDesign
        Gains, certificate and certified rates; unpacks as ``(L, K), P, E``.

    Raises
    ------
    InfeasibleDesignError
        If no SPR gains exist (the LMI is infeasible at ``alpha = 0``) or the requested
        ``decay_rate`` is not achievable.
    SolverAccuracyError
        If the solver fails or its point does not pass :func:`observers.spr.verify_spr`
        (whatever status it reported) on a problem not proven infeasible.
    ValueError
        On invalid arguments or an unknown solver; for a ``control.StateSpace`` that is
        discrete-time, has ``D != 0`` or lacks ``G``, ``H`` or ``rho``, or wrong shapes.
    """
    system = _as_lure_system(system, G, H, rho, slope)
    if decay_rate is not None:
        decay_rate = real_number("decay_rate", decay_rate, nonneg=True)
    backoff = real_number("backoff", backoff)
    if not (0.0 <= backoff < 1.0):
        raise ValueError(f"backoff must be in [0, 1), got {backoff!r}")
    for name, value in (("eps", eps), ("rate_tol", rate_tol), ("kappa_tol", kappa_tol)):
        real_number(name, value, positive=True)
    cap = (
        default_rate_cap(system)
        if rate_cap is None
        else real_number("rate_cap", rate_cap, positive=True)
    )
    real_number("verify_tol", verify_tol, nonneg=True)
    prob = _Problem(
        system,
        gains=None,
        eps=eps,
        solver=solver,
        solver_options=solver_options,
        verify_tol=verify_tol,
    )
    base = _first_solve(prob, 0.0, "at decay rate 0", "no SPR observer gains exist")
    alpha_max: float | None = None
    capped = False
    if decay_rate is None:
        # the supremum is needed only up to where the back-off reaches the cap
        lo, hi, _ = _max_rate(prob, base, rate_tol, cap / (1.0 - backoff))
        alpha_max = lo if math.isinf(hi) else 0.5 * (lo + hi)
        capped = (1.0 - backoff) * lo >= cap
        target = cap if capped else (1.0 - backoff) * lo
    else:
        target = decay_rate
    out = (
        base
        if target == 0.0
        else _first_solve(
            prob, target, f"at decay rate {target:.6g}", "the rate is not achievable"
        )
    )
    if minimize_condition:
        out = _min_condition(prob, out, target, kappa_tol)
    return _design(out, prob, target, alpha_max, capped)


def _as_lure_system(system: Any, G: Any, H: Any, rho: Any, slope: float) -> LureSystem:
    """``system`` itself, or the :class:`LureSystem` of a python-control model with the
    nonlinearity ``G``, ``H``, ``rho`` (loop-transformed by ``slope``)."""
    if isinstance(system, LureSystem):
        given = [k for k, v in (("G", G), ("H", H), ("rho", rho)) if v is not None]
        if given or slope != 0.0:
            raise ValueError(
                f"{', '.join(given) or 'slope'} given with a LureSystem, which has its own "
                "G, H and rho: they are for a control.StateSpace only"
            )
        return system
    from observers.statespace import is_control_system, lure_from_statespace

    if is_control_system(system):
        return lure_from_statespace(system, G, H, rho, slope=slope)
    raise ValueError(
        f"system must be a LureSystem or a control.StateSpace, got {type(system).__name__}"
    )


def _min_condition(prob: _Problem, out: _Outcome, alpha: float, kappa_tol: float) -> _Outcome:
    """Bisection on ``kappa`` in ``t I <= P <= kappa t I`` at fixed ``alpha``."""
    assert out.report is not None
    hi = float(out.report.eig_P[-1] / out.report.eig_P[0])
    lo = 1.0
    best = out
    first = prob.solve(alpha, kappa=hi * (1.0 + kappa_tol))
    if first.kind == "ok":
        best = first
        assert first.report is not None
        hi = min(hi, float(first.report.eig_P[-1] / first.report.eig_P[0]))
    for _ in range(100):
        if hi <= lo * (1.0 + kappa_tol):
            break
        mid = math.sqrt(lo * hi)
        res = prob.solve(alpha, kappa=mid)
        if res.kind == "ok":
            assert res.report is not None
            best = res
            hi = min(mid, float(res.report.eig_P[-1] / res.report.eig_P[0]))
        else:
            lo = mid
    return best


def certify_spr_gains(
    system: LureSystem,
    L: ArrayLike,
    K: ArrayLike,
    *,
    eps: float = 1e-7,
    rate_tol: float = 1e-3,
    rate_cap: float = 1e6,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    verify_tol: float = 1e-8,
) -> SPRDesign:
    """Find the best SPR certificate ``P`` for *given* gains ``L, K`` (LMI (6) in ``P``).

    Maximises the certified rate by bisection (as :func:`design_spr_observer`, without
    back-off: the returned ``P`` is the verified point of largest rate found).

    Parameters
    ----------
    system : LureSystem
        The (loop-transformed) system.
    L : array_like, shape (n, p)
        Output-injection gain.
    K : array_like, shape (l, p)
        Gain inside the nonlinearity.
    rate_cap : float
        Largest rate tried; if it is certified the search stops there.
    eps, rate_tol, solver, solver_options, verify_tol
        As in :func:`design_spr_observer`.

    Returns
    -------
    SPRDesign
        With ``L``, ``K`` as given and ``max_rate`` the supremum estimate.

    Raises
    ------
    InfeasibleDesignError
        If ``(A - LC, G, H - KC)`` is not SPR for any ``P`` (``G^T P = H - KC`` fixes part
        of ``P``; the LMI in the rest is infeasible).
    SolverAccuracyError
        If the solver fails or returns an unverifiable point.
    ValueError
        On invalid arguments.
    """
    if not isinstance(system, LureSystem):
        raise ValueError(f"system must be a LureSystem, got {type(system).__name__}")
    for name, value in (("eps", eps), ("rate_tol", rate_tol), ("rate_cap", rate_cap)):
        real_number(name, value, positive=True)
    L_, K_, _, _ = observer_matrices(system.A, L, system.C, system.H, K)
    prob = _Problem(
        system,
        gains=(L_, K_),
        eps=eps,
        solver=solver,
        solver_options=solver_options,
        verify_tol=verify_tol,
    )
    base = _first_solve(
        prob, 0.0, "for the given gains", "(A - LC, G, H - KC) is not SPR for any P"
    )
    lo, hi, best = _max_rate(prob, base, rate_tol, rate_cap)
    assert best.report is not None
    return _design(
        best, prob, lo, lo if math.isinf(hi) else 0.5 * (lo + hi), rate_capped=math.isinf(hi)
    )
