"""python-control systems in and out: the Lur'e system (4) from a ``control.StateSpace``,
the observer (5) as one.

**In.** :func:`lure_from_statespace` (also ``LureSystem.from_statespace``) takes the
linear part ``x' = A x + B u``, ``y = C x`` as a continuous-time ``control.StateSpace``
and the nonlinearity's ``G`` (n x l), ``H`` (l x n) and maximal monotone map ``rho`` of
(4). ``slope`` is the ``m`` of the loop transformation (14) for a nonlinearity ``phi``
that is not monotone but has slope ``>= m``: the system is then ``A~ = A - m G H`` and
``rho`` is the transformed, maximal monotone map ``phi(z) - m z``.

**Out.** :func:`observer_statespace` (also ``SPRDesign.to_statespace()``) gives the
linear part of the observer (5),

.. math::

    \\dot{\\hat x} = (A - L C)\\hat x + B u + L y - G w, \\qquad
    z = (H - K C)\\hat x + K y, \\qquad w \\in \\rho(z),

as a ``control.StateSpace`` with the inputs ``[u, y, w]`` (m + p + l) and the outputs
``[x_hat, z]`` (n + l), signals named ``u[i]``, ``y[i]``, ``w[i]``, ``x_hat[i]``,
``z[i]``. The loop through the nonlinearity, ``w in rho(z)``, is left open: the matrices
are ``A - L C``, ``[B, L, -G]``, ``[[I], [H - K C]]`` and ``[[0, 0, 0], [0, K, 0]]``. A
single-valued ``rho`` can close it in python-control (``ct.nlsys`` and
``ct.interconnect``); a set-valued one (dry friction) cannot be integrated explicitly,
which is what the implicit discretisation :class:`observers.SPRObserver` (10) does.

python-control is the optional extra ``[control]``; it is imported on first use, so the
rest of the library works without it. This module imports nothing from the plant.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.lure import LureSystem
from observers.monotone import MonotoneMap
from observers.spr import observer_matrices
from observers.validation import as_matrix, real_number

if TYPE_CHECKING:
    import control

__all__ = ["is_control_system", "lure_from_statespace", "observer_statespace"]


def _control(purpose: str) -> Any:
    """The ``control`` module; a missing one raises the project's ``MissingExtraError``
    naming the extra ``[control]`` (imported only then, so that the library imports no
    plant package on the normal path)."""
    try:
        import control
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] != "control":
            raise
        from rotor_gym.extras import EXTRAS, MissingExtraError

        raise MissingExtraError("control", EXTRAS["control"], purpose) from exc
    return control


def is_control_system(value: Any) -> bool:
    """Whether ``value`` is an object of python-control (``StateSpace``,
    ``TransferFunction``, ...), told without importing python-control."""
    return type(value).__module__.split(".")[0] == "control"


def lure_from_statespace(
    sys: control.StateSpace,
    G: ArrayLike | None,
    H: ArrayLike | None,
    rho: MonotoneMap | None,
    *,
    slope: float = 0.0,
) -> LureSystem:
    """The Lur'e system (4) ``x' in A x + B u - G rho(H x)``, ``y = C x``, from the
    python-control model of its linear part.

    Parameters
    ----------
    sys : control.StateSpace
        ``(A, B, C, D)`` of the linear part, continuous time (``sys.dt`` 0 or ``None``),
        ``D = 0`` (the output of (4) is ``y = C x``).
    G : array_like, shape (n, l)
        Nonlinearity input matrix (full column rank), in the state basis of ``sys``.
    H : array_like, shape (l, n)
        Nonlinearity argument matrix.
    rho : MonotoneMap
        The maximal monotone map of (4), of dimension ``l`` (after the loop
        transformation when ``slope != 0``).
    slope : float
        ``m`` of the loop transformation (14): the system matrix is ``A - m G H``.

    Returns
    -------
    LureSystem

    Raises
    ------
    ValueError
        If ``sys`` is not a ``control.StateSpace`` (a transfer function: convert it with
        ``control.ss`` and give ``G``, ``H`` in that realisation's basis), is
        discrete-time or has ``D != 0``; if ``G``, ``H`` or ``rho`` is missing, or on
        the shapes and checks of :class:`LureSystem`.
    """
    ct = _control("LureSystem.from_statespace (python-control systems)")
    if not isinstance(sys, ct.StateSpace):
        hint = (
            " (convert it with control.ss(sys), and give G, H in that realisation's basis)"
            if is_control_system(sys)
            else ""
        )
        raise ValueError(f"sys must be a control.StateSpace, got {type(sys).__name__}{hint}")
    if not ct.isctime(sys):
        raise ValueError(
            f"sys is discrete-time (dt = {sys.dt!r}); the Lur'e system (4) and the LMI (6) "
            "are continuous-time: pass the continuous-time model (dt = 0)"
        )
    if G is None or H is None or rho is None:
        missing = [name for name, value in (("G", G), ("H", H), ("rho", rho)) if value is None]
        raise ValueError(
            f"{' and '.join(missing)} missing: a control.StateSpace holds only the linear part "
            "(A, B, C, D); the nonlinearity of (4), x' in A x + B u - G rho(H x), needs G "
            "(n x l), H (l x n) and the maximal monotone map rho"
        )
    A = np.asarray(sys.A, dtype=np.float64)
    D = np.asarray(sys.D, dtype=np.float64)
    if np.any(D != 0.0):
        raise ValueError(f"sys.D must be zero (the output of (4) is y = C x), got {D.tolist()}")
    m = real_number("slope", slope)
    G_ = as_matrix(G, "G", (A.shape[0], None))
    H_ = as_matrix(H, "H", (G_.shape[1], A.shape[0]))
    A_t = A - m * (G_ @ H_) if m != 0.0 else A
    return LureSystem(A_t, np.asarray(sys.B), np.asarray(sys.C), G_, H_, rho)


def _labels(prefix: str, size: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(size)]


def observer_statespace(
    system: LureSystem, L: ArrayLike, K: ArrayLike, *, name: str | None = None
) -> control.StateSpace:
    """The linear part of the observer (5) of ``system`` with gains ``L``, ``K``, as a
    continuous-time ``control.StateSpace`` (see the module docstring).

    Parameters
    ----------
    system : LureSystem
        The (loop-transformed) system the gains are for.
    L : array_like, shape (n, p)
        Output-injection gain.
    K : array_like, shape (l, p)
        Gain inside the nonlinearity.
    name : str, optional
        The python-control system name (python-control's default when ``None``).

    Returns
    -------
    control.StateSpace
        States ``x_hat`` (n), inputs ``[u, y, w]`` (m + p + l), outputs ``[x_hat, z]``
        (n + l): ``A - L C``, ``[B, L, -G]``, ``[[I], [H - K C]]``,
        ``[[0, 0, 0], [0, K, 0]]``.

    Raises
    ------
    ValueError
        If ``system`` is not a :class:`LureSystem` or the gains have the wrong shapes.
    """
    if not isinstance(system, LureSystem):
        raise ValueError(f"system must be a LureSystem, got {type(system).__name__}")
    if name is not None and not isinstance(name, str):
        raise ValueError(f"name must be a string, got {name!r}")
    ct = _control("observer_statespace (python-control systems)")
    L_, K_, F, M = observer_matrices(system.A, L, system.C, system.H, K)
    n, m, p, l = system.n, system.n_inputs, system.n_outputs, system.n_nonlinear
    B_o: NDArray[np.float64] = np.hstack((system.B, L_, -system.G))
    C_o: NDArray[np.float64] = np.vstack((np.eye(n), M))
    D_o = np.zeros((n + l, m + p + l))
    D_o[n:, m : m + p] = K_
    kwargs: dict[str, Any] = {} if name is None else {"name": name}
    return ct.ss(
        F,
        B_o,
        C_o,
        D_o,
        inputs=[*_labels("u", m), *_labels("y", p), *_labels("w", l)],
        outputs=[*_labels("x_hat", n), *_labels("z", l)],
        states=_labels("x_hat", n),
        **kwargs,
    )
