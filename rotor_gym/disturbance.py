"""Disturbance torques on the discs: constant or filtered noise, held over each control period.

``disturbance={"upper": {...}, "lower": {...}}`` (an argument of every env of the project,
:class:`rotor_gym.task.RotorTask`) adds an external torque ``tu`` [N m] on the upper and
``tl`` on the lower disc to the equations of motion (12)::

    x2' = (km u + tu - k_theta x1 - bup x2) / Ju
    x3' in (k_theta x1 + tl - Tfl(x3)) / Jl     (stick while |k_theta x1 + tl| <= Tsl)

Each torque is held constant over a control period, like the input, so the stepper stays
exact (:func:`rotor_gym.stepper.step_torques`). Either disc may be left out. A disc's
torque is one of

``{"kind": "constant", "value": c}``
    ``c`` [N m] throughout;
``{"kind": "constant", "range": [low, high]}``
    a constant drawn ``U(low, high)`` at every reset (an unknown load, fixed per episode);
``{"kind": "noise", "std": s, "tau": T, "mean": m}``
    first-order low-pass filtered white noise (an Ornstein-Uhlenbeck process) of mean
    ``m`` (default 0), stationary standard deviation ``s`` and time constant ``T`` [s],
    sampled exactly at the control instants and held over each period:
    ``d[k+1] = m + a (d[k] - m) + s sqrt(1 - a^2) n[k]`` with ``a = exp(-dt/T)`` and
    ``n[k]`` standard normal; ``d[0] = m + s n`` (stationary from the reset on).
    ``T = 0`` gives independent values per period.

The random parts come from a generator of the disturbance's own, seeded at every reset
by one integer drawn from the env's generator (``np_random``; a sub-env's own in the
vector env): a seeded env reproduces its disturbance, and sub-env ``i`` of the vector env
has the disturbance of the single env seeded ``seed + i``. Without random parts nothing
is drawn. :class:`Disturbance` is the validated argument, :class:`DisturbanceProcess`
the torques of ``N`` envs over time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rotor_gym.validation import real_number

__all__ = [
    "DISCS",
    "KINDS",
    "Disturbance",
    "DisturbanceProcess",
    "TorqueSpec",
    "check_disturbance",
]

#: The discs a torque acts on, in the order of the torque rows (upper, lower).
DISCS: tuple[str, str] = ("upper", "lower")
#: Kinds of torque and their keys (besides ``"kind"``).
KINDS: dict[str, tuple[str, ...]] = {
    "constant": ("value", "range"),
    "noise": ("std", "tau", "mean"),
}
_BLOCK_DOUBLES = 1 << 21  # pre-drawn normals of all envs together (16 MiB, twice)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TorqueSpec:
    """The torque on one disc (see the module docstring).

    Attributes
    ----------
    kind : {"constant", "noise"}
    value : float
        The constant [N m] (``kind="constant"`` without ``range``).
    low, high : float or None
        The range of a constant drawn per reset [N m] (``None``: ``value`` is used).
    mean, std, tau : float
        Mean [N m], stationary standard deviation [N m] and time constant [s] of the
        noise.
    """

    kind: str
    value: float = 0.0
    low: float | None = None
    high: float | None = None
    mean: float = 0.0
    std: float = 0.0
    tau: float = 0.0

    @classmethod
    def from_mapping(cls, data: Any, where: str) -> TorqueSpec:
        """The torque of a mapping such as ``{"kind": "noise", "std": 0.05, "tau": 0.5}``.

        Raises
        ------
        ValueError
            Naming ``where`` and the key: not a mapping, an unknown kind or key, a
            missing ``value``/``range``/``std``/``tau``, a non-finite number, ``std < 0``,
            ``tau < 0`` or a range with ``low > high``.
        """
        if not isinstance(data, Mapping):
            raise ValueError(
                f"{where} must be a mapping such as {{'kind': 'constant', 'value': 0.1}}, "
                f"got {data!r}"
            )
        kind = data.get("kind")
        if kind not in KINDS:
            raise ValueError(f"{where}['kind'] must be one of {list(KINDS)}, got {kind!r}")
        unknown = sorted(set(data) - {"kind", *KINDS[kind]})
        if unknown:
            raise ValueError(
                f"{where}: unknown key(s) {unknown} for kind {kind!r}; allowed: "
                f"{['kind', *KINDS[kind]]}"
            )
        if kind == "constant":
            if ("value" in data) == ("range" in data):
                raise ValueError(f"{where}: a constant torque needs either 'value' or 'range'")
            if "value" in data:
                return cls("constant", value=real_number(f"{where}['value']", data["value"]))
            rng = data["range"]
            if not isinstance(rng, (list, tuple)) or len(rng) != 2:
                raise ValueError(f"{where}['range'] must be a pair [low, high], got {rng!r}")
            lo = real_number(f"{where}['range'] low", rng[0])
            hi = real_number(f"{where}['range'] high", rng[1])
            if lo > hi:
                raise ValueError(f"{where}['range']: low = {lo!r} must be <= high = {hi!r}")
            return cls("constant", low=lo, high=hi)
        for key in ("std", "tau"):
            if key not in data:
                raise ValueError(f"{where}: noise needs {key!r}")
        return cls(
            "noise",
            mean=real_number(f"{where}['mean']", data.get("mean", 0.0)),
            std=real_number(f"{where}['std']", data["std"], nonneg=True),
            tau=real_number(f"{where}['tau']", data["tau"], nonneg=True),
        )

    @property
    def random(self) -> bool:
        """Whether the torque draws random numbers (noise, or a constant's range)."""
        return (self.kind == "noise" and self.std > 0.0) or (
            self.low is not None and self.high is not None and self.low < self.high
        )

    @property
    def magnitude(self) -> float:
        """The largest parameter magnitude [N m] (for the task's bound)."""
        if self.kind == "noise":
            return max(abs(self.mean), self.std)
        if self.low is not None and self.high is not None:
            return max(abs(self.low), abs(self.high))
        return abs(self.value)

    def as_dict(self) -> dict[str, Any]:
        """The mapping form (JSON friendly), accepted by :meth:`from_mapping`."""
        if self.kind == "noise":
            return {"kind": "noise", "std": self.std, "tau": self.tau, "mean": self.mean}
        if self.low is not None and self.high is not None:
            return {"kind": "constant", "range": [self.low, self.high]}
        return {"kind": "constant", "value": self.value}


@dataclass(frozen=True)
class Disturbance:
    """Validated ``disturbance``: the torque on each disc, or ``None`` (frozen, hashable)."""

    upper: TorqueSpec | None = None
    lower: TorqueSpec | None = None

    @classmethod
    def from_mapping(cls, data: Any) -> Disturbance:
        """The disturbance of a mapping ``{"upper": {...}, "lower": {...}}`` (either key
        may be left out, or be ``None``).

        Raises
        ------
        ValueError
            For a value that is not a mapping, a key other than ``"upper"``/``"lower"``,
            no torque at all, or a bad torque (:meth:`TorqueSpec.from_mapping`).
        """
        if not isinstance(data, Mapping):
            raise ValueError(
                "disturbance must be a mapping {'upper': {...}, 'lower': {...}}, got "
                f"{type(data).__name__}"
            )
        unknown = sorted(set(data) - set(DISCS))
        if unknown:
            raise ValueError(f"disturbance: unknown key(s) {unknown}; the discs are {list(DISCS)}")
        specs = [
            None
            if data.get(d) is None
            else TorqueSpec.from_mapping(data[d], f"disturbance[{d!r}]")
            for d in DISCS
        ]
        if specs[0] is None and specs[1] is None:
            raise ValueError("disturbance must give a torque on 'upper' or 'lower' (or be None)")
        return cls(*specs)

    @property
    def specs(self) -> tuple[TorqueSpec | None, TorqueSpec | None]:
        """``(upper, lower)``."""
        return (self.upper, self.lower)

    @property
    def random(self) -> bool:
        """Whether any part draws random numbers (then each reset draws a seed)."""
        return any(s is not None and s.random for s in self.specs)

    def as_dict(self) -> dict[str, Any]:
        """The mapping form (JSON friendly), accepted by :meth:`from_mapping`."""
        return {d: s.as_dict() for d, s in zip(DISCS, self.specs, strict=True) if s is not None}


def check_disturbance(value: Any) -> Disturbance | None:
    """``disturbance`` as :class:`Disturbance` (``None`` stays ``None``).

    Raises
    ------
    ValueError
        See :meth:`Disturbance.from_mapping`.
    """
    if value is None or isinstance(value, Disturbance):
        return value
    return Disturbance.from_mapping(value)


class DisturbanceProcess:
    """The torques of ``n`` envs under one :class:`Disturbance` at control period ``dt``.

    :attr:`torques` ``(2, n)`` holds the torques (rows upper, lower) over the coming
    period; :meth:`reset` starts envs' episodes, :meth:`advance` moves all envs to the
    next period. Env ``j`` of a process of any ``n`` gets the numbers of a process of one
    env reset with the same generator (the single env and sub-env ``j`` of the vector env
    run the same arithmetic on the same streams).
    """

    def __init__(self, disturbance: Disturbance, dt: float, n: int = 1) -> None:
        self.disturbance = disturbance
        self.n = n
        self.torques = np.zeros((2, n))
        specs = disturbance.specs
        self._noise = [
            i for i, s in enumerate(specs) if s is not None and s.random and s.kind == "noise"
        ]
        m = len(self._noise)
        self._a = np.zeros((m, 1))
        self._b = np.zeros((m, 1))
        self._mean = np.zeros((m, 1))
        for j, i in enumerate(self._noise):
            s = specs[i]
            assert s is not None
            a = math.exp(-dt / s.tau) if s.tau > 0.0 else 0.0
            self._a[j] = a
            self._b[j] = s.std * math.sqrt(1.0 - a * a)
            self._mean[j] = s.mean
        # (mean, a, b) of each noise row as Python floats, for the one-env path
        self._coef = [
            (float(self._mean[j, 0]), float(self._a[j, 0]), float(self._b[j, 0])) for j in range(m)
        ]
        self._rows0: list[list[float]] = []
        for i, s in enumerate(specs):  # the torques that never change
            if s is not None and not s.random:
                fixed = s.value if s.low is None else s.low  # (a range of one point)
                self.torques[i] = s.mean if s.kind == "noise" else fixed
        self._gens: list[np.random.Generator | None] = [None] * n
        self._block = max(1, min(4096, _BLOCK_DOUBLES // max(1, n * m))) if m else 0
        # each env's block is drawn into its contiguous row of _stage (env, period, noise
        # row), then copied to _buf (period, env, noise row), where a period's draws of
        # all envs lie together
        self._stage = np.zeros((n, self._block, m))
        self._buf = np.zeros((self._block, n, m))
        self._pos = np.zeros(n, dtype=np.int64)  # next unused entry of each env's block
        self._envs = np.arange(n)

    def reset(self, idx: Sequence[int], rngs: Sequence[np.random.Generator]) -> None:
        """Start the episodes of envs ``idx``: a seed from each env's generator (when the
        disturbance is random), then the initial torques (upper first) from the
        disturbance's generator seeded with it."""
        if not self.disturbance.random:
            return
        specs = self.disturbance.specs
        for i, rng in zip(idx, rngs, strict=True):
            gen = np.random.Generator(np.random.PCG64(int(rng.integers(0, 2**63 - 1))))
            self._gens[i] = gen
            for row, s in enumerate(specs):
                if s is None or not s.random:
                    continue
                if s.kind == "noise":
                    self.torques[row, i] = s.mean + s.std * float(gen.standard_normal())
                else:
                    assert s.low is not None and s.high is not None
                    self.torques[row, i] = float(gen.uniform(s.low, s.high))
            self._pos[i] = self._block  # the next step draws a fresh block

    def advance(self) -> None:
        """Move every env's noise torques to the next period (constants stay)."""
        if not self._noise:
            return
        pos = self._pos
        if self.n == 1:  # the single env: the same arithmetic on Python floats (faster)
            if pos[0] >= self._block:
                self._refill([0])
                self._rows0 = self._stage[0].tolist()
            normal0 = self._rows0[int(pos[0])]
            pos[0] += 1
            t = self.torques
            for j, row in enumerate(self._noise):
                m, a, b = self._coef[j]
                t[row, 0] = m + (a * (float(t[row, 0]) - m) + b * normal0[j])
            return
        empty = np.flatnonzero(pos >= self._block).tolist()
        if empty:
            self._refill(empty)
        p0 = int(pos[0])
        if bool((pos == p0).all()):  # (the envs reset together: one contiguous row)
            normal = self._buf[p0].T
        else:
            normal = self._buf[pos, self._envs].T  # (m, n): this period's draws
        pos += 1
        rows = self._noise
        e = self.torques[rows] - self._mean
        self.torques[rows] = self._mean + (self._a * e + self._b * normal)

    def _refill(self, envs: list[int]) -> None:
        """The next blocks of standard normals of ``envs`` (rows: periods)."""
        for i in envs:
            gen = self._gens[i]
            if gen is None:  # pragma: no cover - reset() comes first
                raise RuntimeError("DisturbanceProcess.advance before reset")
            gen.standard_normal(out=self._stage[i])
        if len(envs) == self.n:  # all at once: one transposing copy
            np.copyto(self._buf, self._stage.transpose(1, 0, 2))
        else:
            for i in envs:
                self._buf[:, i] = self._stage[i]
        self._pos[envs] = 0
