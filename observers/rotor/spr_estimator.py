"""The paper's SPR observer behind the :class:`~observers.rotor.estimator.Estimator` protocol."""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.discrete import SPRObserver
from observers.lmi import SPRDesign
from observers.rotor.estimator import check_batch_signal, check_dt, check_params, check_state
from observers.rotor.model import rotor_design, rotor_lure_system
from rotor_gym.params import DEFAULT_PARAMS, RotorParams

__all__ = ["SPREstimator"]

_N = 3  # state dimension of the rotor

_SPR_OPTIONS = frozenset(
    p
    for p in inspect.signature(SPRObserver.__init__).parameters
    if p not in ("self", "system", "L", "K", "x0_hat", "dt", "y0")
)


class SPREstimator:
    """The paper's SPR nonsmooth observer (5) behind the :class:`Estimator` protocol.

    A thin adapter over :class:`observers.SPRObserver` with the gains of
    :func:`observers.rotor_design` (LMI (6), cached per parameter set) on the
    loop-transformed model (14) of ``params``; it consumes ``y`` only.

    Parameters
    ----------
    params : RotorParams
        The observer's model (the plant may differ: parameter mismatch).
    dt : float
        Sampling period [s].
    design : SPRDesign, optional
        Gains to use (default: ``rotor_design(params)``).
    gains : tuple (L, K), optional
        Gains to use instead of a design (checked for shape and values, not certified:
        :class:`~observers.rotor.wrapper.ObserverWrapper` certifies a user's gains);
        :attr:`design` is then ``None``. Not together with ``design``.
    **options
        Keyword arguments of :class:`observers.SPRObserver` (``substeps``, ``method``,
        ``y_interp``, ...; unknown names raise ``ValueError``).

    Raises
    ------
    ValueError
        On a bad ``params``/``dt``, an unknown option, a bad option value, bad gains or
        both ``design`` and ``gains``.

    Attributes
    ----------
    design : SPRDesign or None
        The design whose gains the observer uses (``None`` with ``gains``).
    """

    name = "spr"
    measurement = "y"
    #: Accepted keyword options (those of :class:`observers.SPRObserver`).
    observer_options: frozenset[str] = _SPR_OPTIONS

    def __init__(
        self,
        params: RotorParams = DEFAULT_PARAMS,
        dt: float = 0.01,
        *,
        design: SPRDesign | None = None,
        gains: tuple[ArrayLike, ArrayLike] | None = None,
        **options: Any,
    ) -> None:
        self.params = check_params(params)
        self.dt = check_dt(dt)
        unknown = sorted(set(options) - _SPR_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown SPRObserver option(s) {unknown}; allowed: {sorted(_SPR_OPTIONS)}"
            )
        if design is not None and not isinstance(design, SPRDesign):
            raise ValueError(f"design must be an SPRDesign, got {type(design).__name__}")
        if design is not None and gains is not None:
            raise ValueError("give design or gains, not both")
        self.system = rotor_lure_system(params)
        self.design: SPRDesign | None = None
        L: ArrayLike
        K: ArrayLike
        if gains is None:
            self.design = design if design is not None else rotor_design(params)
            L, K = self.design.L, self.design.K
        else:
            try:
                L, K = gains
            except (TypeError, ValueError):
                raise ValueError("gains must be a pair (L, K)") from None
        self.options = dict(options)
        self._obs = SPRObserver(self.system, L, K, np.zeros(_N), self.dt, **options)

    @property
    def observer(self) -> SPRObserver:
        """The wrapped :class:`observers.SPRObserver`."""
        return self._obs

    @property
    def x_hat(self) -> NDArray[np.float64]:
        """Current estimate (a copy)."""
        return self._obs.x_hat

    def reset(self, x0_hat: ArrayLike, first_measurement: ArrayLike) -> NDArray[np.float64]:
        """Restart at ``x0_hat`` with the output sample ``y(t_0)``; see :class:`Estimator`."""
        x = check_state(x0_hat)
        y0 = check_batch_signal(first_measurement, "first_measurement", x.shape[:-1], 1)
        return self._obs.reset(x, y0)

    def update(self, u: ArrayLike, measurement: ArrayLike) -> NDArray[np.float64]:
        """One period of the implicit scheme (10); see :class:`Estimator`."""
        return self._obs.update(u, measurement)
