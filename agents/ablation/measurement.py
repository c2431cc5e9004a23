"""The measurement model of a condition: encoder noise and delay on the sensor stream.

The env quantizes the encoder angles (``quantization``); this module adds what the env
does not model: independent Gaussian noise of std ``encoder_noise_std`` [rad] on *each*
encoder angle ``theta_u``, ``theta_l`` (so ``y = theta_u - theta_l`` carries
``sqrt(2) encoder_noise_std``), then a delay line. Not to be confused with the env's
``noise_std``, which is noise on ``y`` alone.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from observers.rotor.estimator import measurement_width

__all__ = ["MeasurementChannel", "noise_streams"]


def noise_streams(seeds: Sequence[int], stream: int) -> list[np.random.Generator]:
    """One noise generator per seed; ``stream`` separates the open (0) and closed (1) loop,
    and every observer of a cell gets the same streams (common random numbers)."""
    return [np.random.default_rng(np.random.SeedSequence([int(s), stream])) for s in seeds]


class MeasurementChannel:
    """What the estimator sees: the selected measurement, with noise and delay applied.

    Fed, every sample, the encoder observation ``(y, theta_u, theta_l)`` (env with
    ``observe_encoders=True``; quantization is done by the env) and the true state, it
    returns the measurement of kind ``kind`` (:data:`observers.rotor.estimator.MEASUREMENTS`):
    independent ``N(0, encoder_noise_std^2)`` noise on each encoder angle (``y``
    recomputed as their difference), then a delay line of ``delay`` samples.
    ``kind="state"`` (the oracle) returns the true state unchanged; the noise is drawn
    anyway so that every observer of a cell sees the same stream.

    Parameters
    ----------
    kind : str
        Measurement kind.
    encoder_noise_std : float
        Noise std per encoder angle [rad].
    delay : int
        Delay [samples].
    rngs : sequence of numpy.random.Generator
        One stream per batch entry.
    """

    def __init__(
        self,
        kind: str,
        encoder_noise_std: float,
        delay: int,
        rngs: Sequence[np.random.Generator],
    ) -> None:
        self.kind = kind
        self.width = measurement_width(kind)
        self.encoder_noise_std = float(encoder_noise_std)
        self.delay = int(delay)
        self.rngs = list(rngs)
        self._buf: deque[NDArray[np.float64]] = deque(maxlen=self.delay + 1)

    def _measure(self, enc: NDArray[np.float64], state: NDArray[np.float64]) -> NDArray:
        enc = np.array(enc, dtype=np.float64).reshape(len(self.rngs), 3)
        if self.encoder_noise_std > 0.0:
            noise = np.stack([g.standard_normal(2) for g in self.rngs]) * self.encoder_noise_std
            enc[:, 1:] += noise
            enc[:, 0] = enc[:, 1] - enc[:, 2]
        if self.kind == "state":
            return np.array(state, dtype=np.float64).reshape(len(self.rngs), 3)
        return enc[:, :1] if self.kind == "y" else enc

    def reset(self, enc: ArrayLike, state: ArrayLike) -> NDArray[np.float64]:
        """First measurement (``t_0``); fills the delay line with it."""
        m = self._measure(np.asarray(enc), np.asarray(state))
        self._buf.clear()
        self._buf.extend([m] * (self.delay + 1))
        return m.copy()

    def __call__(self, enc: ArrayLike, state: ArrayLike) -> NDArray[np.float64]:
        """Measurement delivered at this sample (taken ``delay`` samples ago)."""
        m = self._measure(np.asarray(enc), np.asarray(state))
        if self.kind == "state":
            return m
        self._buf.append(m)
        return self._buf[0].copy()
