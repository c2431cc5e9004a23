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

Design procedure of :func:`design_spr_observer`:

1. feasibility at ``alpha = 0`` (are there SPR gains at all?);
2. unless a rate is given, bisection for the supremum ``alpha_max`` of certified rates;
   at the supremum the feasible set degenerates (gains and the condition number of ``P``
   blow up), so the design rate is ``alpha_d = (1 - backoff) alpha_max``;
3. at ``alpha_d``, bisection on the condition number ``kappa`` of ``P``
   (``t I <= P <= kappa t I``): the result is the best-conditioned certificate for that
   rate, not an arbitrary feasible point. (The equality (6b) fixes the scale of ``P``:
   for the rotor it forces ``P[2, 2] = Jl`` and ``P[2, 0] = -K Jl``, ``P[2, 1] = 0``.)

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
point is rejected even when it reported ``optimal``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.lure import LureSystem
from observers.spr import SPRReport, observer_matrices, verify_spr
from observers.validation import real_number

__all__ = [
    "InfeasibleDesignError",
    "SPRDesign",
    "SolverAccuracyError",
    "certify_spr_gains",
    "design_spr_observer",
]


class InfeasibleDesignError(ValueError):
    """The LMI (6) has no solution: no SPR observer gains (or not at the requested rate)."""


class SolverAccuracyError(RuntimeError):
    """The SDP solver failed or returned a point that does not pass :func:`verify_spr`."""


@dataclass(frozen=True, eq=False)
class SPRDesign:
    """Observer gains with their verified SPR certificate.

    Iterating yields ``(L, K, P)``, so ``L, K, P = design_spr_observer(system)`` works
    (in the style of ``python-control``'s ``lqe``).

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
    eigenvalue_rate : float
        ``lambda_min(Q)/lambda_max(P)``, the (more conservative) rate of ``|e|^2`` used by
        :func:`observers.bound.error_bound` by default.
    target_rate : float
        The ``alpha`` imposed in the LMI (6a) (``decay_rate >= target_rate``).
    max_rate : float or None
        Bisection estimate of the supremum of certified rates (``None`` when a rate was
        requested).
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
    """

    L: NDArray[np.float64]
    K: NDArray[np.float64]
    P: NDArray[np.float64]
    Q: NDArray[np.float64]
    decay_rate: float
    eigenvalue_rate: float
    target_rate: float
    max_rate: float | None
    condition_number: float
    solver: str
    status: str
    n_solves: int
    report: SPRReport

    def __iter__(self) -> Iterator[NDArray[np.float64]]:
        return iter((self.L, self.K, self.P))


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
        import cvxpy as cp  # deferred: cvxpy is only needed to design gains

        if solver not in cp.installed_solvers():
            raise ValueError(
                f"solver {solver!r} is not installed; available: {cp.installed_solvers()}"
            )
        self.cp = cp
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
        try:
            prob.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError as exc:
            return _Outcome("inaccurate", f"solver_error: {exc}")
        status = str(prob.status)
        if status == "infeasible":
            return _Outcome("infeasible", status)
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


def _max_rate(prob: _Problem, base: _Outcome, rate_tol: float, rate_cap: float) -> tuple:
    """Bisection for the supremum of certified rates; returns (alpha_lo, alpha_hi, best)."""
    lo, best = 0.0, base
    assert base.report is not None
    lo = max(lo, base.report.decay_rate)
    hi = max(1.0, 2.0 * lo)
    while hi <= rate_cap:
        out = prob.solve(hi)
        if out.kind != "ok":
            break
        assert out.report is not None
        best, lo = out, max(hi, out.report.decay_rate)
        hi = 2.0 * lo
    else:
        return lo, math.inf, best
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
) -> SPRDesign:
    assert out.report is not None and out.L is not None and out.K is not None
    r = out.report
    arrays = [np.array(a, dtype=np.float64) for a in (out.L, out.K, r.P, r.Q)]
    for a in arrays:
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
        condition_number=float(r.eig_P[-1] / r.eig_P[0]),
        solver=prob.solver,
        status=out.status,
        n_solves=prob.n_solves,
        report=r,
    )


def design_spr_observer(
    system: LureSystem,
    *,
    decay_rate: float | None = None,
    backoff: float = 0.1,
    minimize_condition: bool = True,
    eps: float = 1e-7,
    rate_tol: float = 1e-3,
    kappa_tol: float = 0.02,
    rate_cap: float = 1e6,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    verify_tol: float = 1e-8,
) -> SPRDesign:
    """Design SPR observer gains ``L, K`` for the Lur'e system (4) by the LMI (6).

    Parameters
    ----------
    system : LureSystem
        The (loop-transformed) system; ``system.A`` plays the role of ``A~`` of (14).
    decay_rate : float, optional
        Certified rate ``alpha >= 0`` of ``|e(t)|`` to impose. ``None`` (default)
        maximises it: bisection for the supremum ``alpha_max``, then
        ``alpha = (1 - backoff) alpha_max``.
    backoff : float
        Relative back-off from the supremum, in ``[0, 1)`` (only with ``decay_rate=None``).
    minimize_condition : bool
        Minimise the condition number of ``P`` at the design rate (bisection); otherwise
        return the first feasible point.
    eps : float
        Strictness margin of ``P >= eps I`` and of (6a).
    rate_tol : float
        Relative tolerance of the rate bisection.
    kappa_tol : float
        Relative tolerance of the condition-number bisection.
    rate_cap : float
        Largest rate tried; if still feasible the design uses it (rate unbounded).
    solver : str
        A cvxpy SDP solver (``"CLARABEL"``, ``"SCS"``, ...).
    solver_options : mapping, optional
        Keyword options passed to ``Problem.solve``.
    verify_tol : float
        Relative tolerance of the independent check of ``G^T P = H - KC``.

    Returns
    -------
    SPRDesign
        Gains, certificate and certified rates; iterating yields ``(L, K, P)``.

    Raises
    ------
    InfeasibleDesignError
        If no SPR gains exist (the LMI is infeasible at ``alpha = 0``) or the requested
        ``decay_rate`` is not achievable.
    SolverAccuracyError
        If the solver fails or its point does not pass :func:`observers.spr.verify_spr`
        (whatever status it reported) on a problem not proven infeasible.
    ValueError
        On invalid arguments or an unknown solver.
    """
    if not isinstance(system, LureSystem):
        raise ValueError(f"system must be a LureSystem, got {type(system).__name__}")
    if decay_rate is not None:
        decay_rate = real_number("decay_rate", decay_rate, nonneg=True)
    backoff = float(backoff)
    if not (0.0 <= backoff < 1.0):
        raise ValueError(f"backoff must be in [0, 1), got {backoff!r}")
    for name, value in (
        ("eps", eps),
        ("rate_tol", rate_tol),
        ("kappa_tol", kappa_tol),
        ("rate_cap", rate_cap),
    ):
        real_number(name, value, positive=True)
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
    if decay_rate is None:
        lo, hi, _ = _max_rate(prob, base, rate_tol, rate_cap)
        alpha_max = lo if math.isinf(hi) else 0.5 * (lo + hi)
        target = (1.0 - backoff) * lo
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
    return _design(out, prob, target, alpha_max)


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
    eps, rate_tol, rate_cap, solver, solver_options, verify_tol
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
    return _design(best, prob, lo, lo if math.isinf(hi) else 0.5 * (lo + hi))
