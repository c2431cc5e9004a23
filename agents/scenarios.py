"""Fixed, versioned scenario suites for evaluating stick-slip controllers.

A suite is a JSON file in ``agents/data/scenarios/<name>.json`` (shipped as package data) with
a ``defaults`` block and a list of ``scenarios``; each scenario overrides any default.
Names carry a version suffix (``default-v1``): a suite is never edited once results are
published, a changed suite gets a new version.

Scenario fields
---------------
name : str
    Unique within the suite.
omega_ref : float
    Set-point [rad/s].
dt, horizon, t_transient : float
    Control period, episode length, start of the metric window [s].
seed : int
    Seed of the env reset (random initial state, noise).
x0 : [x1, x2, x3] or null
    True initial state; ``null`` draws the env's random pre-twisted rest from ``seed``.
x0_hat : [x1, x2, x3]
    Initial observer estimate.
noise_std, quantization : float
    Std of the measurement noise on ``y`` [rad] (the env's ``noise_std``) and encoder
    resolution [rad] (0: off).
plant_scale : {field: factor}
    Plant parameters = nominal (Table I) with these :class:`RotorParams` fields multiplied
    (parameter mismatch; the controller and observer keep the nominal model).
disturbance : {"upper": {...}, "lower": {...}} or null
    Torques on the discs (the env's ``disturbance``, :mod:`rotor_gym.disturbance`:
    ``{"kind": "constant", "value": c}``, ``{"kind": "constant", "range": [lo, hi]}`` or
    ``{"kind": "noise", "std": s, "tau": T, "mean": m}``), drawn from ``seed``; unknown to
    the controller and observer.
settle_tol : float
    Tracking RMS [rad/s] below which the speed counts as settled at the set-point.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from agents.io import parse_json, read_json
from rotor_gym import DEFAULT_PARAMS, RotorParams
from rotor_gym.disturbance import Disturbance, check_disturbance
from rotor_gym.validation import real_number

__all__ = ["Scenario", "Suite", "list_suites", "load_suite", "make_suite", "selection_label"]

_FIELDS = (
    "name", "omega_ref", "dt", "horizon", "t_transient", "seed", "x0", "x0_hat",
    "noise_std", "quantization", "plant_scale", "settle_tol", "disturbance",
)  # fmt: skip
_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(RotorParams))


def _real(
    where: str, key: str, value: Any, *, positive: bool = False, nonneg: bool = False
) -> float:
    return real_number(f"{where}: {key}", value, positive=positive, nonneg=nonneg)


def _vec3(where: str, key: str, value: Any) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ValueError(f"{where}: {key} must be a list of 3 numbers or null, got {value!r}")
    a, b, c = (_real(where, key, v) for v in value)
    return (a, b, c)


@dataclass(frozen=True)
class Scenario:
    """One evaluation episode (see the module docstring for the fields)."""

    name: str
    omega_ref: float
    dt: float = 0.01
    horizon: float = 20.0
    t_transient: float = 10.0
    seed: int = 0
    x0: tuple[float, float, float] | None = (0.0, 0.0, 0.0)
    x0_hat: tuple[float, float, float] | None = (3.0, 3.0, 3.0)
    noise_std: float = 0.0
    quantization: float = 0.0
    plant_scale: Mapping[str, float] = field(default_factory=dict)
    settle_tol: float = 0.1
    disturbance: Disturbance | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "disturbance", check_disturbance(self.disturbance))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "scenario") -> Scenario:
        """Validated scenario from a mapping (unknown keys are errors)."""
        unknown = set(data) - set(_FIELDS)
        if unknown:
            raise ValueError(
                f"{where}: unknown scenario keys {sorted(unknown)}; allowed: {list(_FIELDS)}"
            )
        if "name" not in data or not isinstance(data["name"], str) or not data["name"]:
            raise ValueError(f"{where}: every scenario needs a non-empty string 'name'")
        where = f"{where} {data['name']!r}"
        if "omega_ref" not in data:
            raise ValueError(f"{where}: missing 'omega_ref'")
        seed = data.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"{where}: seed must be a non-negative integer, got {seed!r}")
        scale = data.get("plant_scale", {}) or {}
        if not isinstance(scale, Mapping):
            raise ValueError(f"{where}: plant_scale must be a mapping, got {scale!r}")
        for k, v in scale.items():
            if k not in _PARAM_FIELDS:
                raise ValueError(
                    f"{where}: plant_scale key {k!r} is not a RotorParams field "
                    f"({list(_PARAM_FIELDS)})"
                )
            _real(where, f"plant_scale[{k!r}]", v, nonneg=True)
        try:
            dist = check_disturbance(data.get("disturbance"))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        sc = cls(
            name=data["name"],
            omega_ref=_real(where, "omega_ref", data["omega_ref"]),
            dt=_real(where, "dt", data.get("dt", 0.01), positive=True),
            horizon=_real(where, "horizon", data.get("horizon", 20.0), positive=True),
            t_transient=_real(where, "t_transient", data.get("t_transient", 10.0), nonneg=True),
            seed=seed,
            x0=_vec3(where, "x0", data.get("x0", (0.0, 0.0, 0.0))),
            x0_hat=_vec3(where, "x0_hat", data.get("x0_hat", (3.0, 3.0, 3.0))),
            noise_std=_real(where, "noise_std", data.get("noise_std", 0.0), nonneg=True),
            quantization=_real(where, "quantization", data.get("quantization", 0.0), nonneg=True),
            plant_scale={k: float(v) for k, v in scale.items()},
            settle_tol=_real(where, "settle_tol", data.get("settle_tol", 0.1), positive=True),
            disturbance=dist,
        )
        if sc.t_transient >= sc.horizon:
            raise ValueError(
                f"{where}: t_transient ({sc.t_transient}) must be < horizon ({sc.horizon})"
            )
        return sc

    def plant_params(self, nominal: RotorParams = DEFAULT_PARAMS) -> RotorParams:
        """Plant parameters: ``nominal`` with the ``plant_scale`` factors applied."""
        if not self.plant_scale:
            return nominal
        return nominal.replace(**{k: getattr(nominal, k) * v for k, v in self.plant_scale.items()})

    def env_kwargs(self, nominal: RotorParams = DEFAULT_PARAMS) -> dict[str, Any]:
        """Keyword arguments of ``gym.make("RotorFriction-v0", ...)`` for this scenario."""
        kwargs: dict[str, Any] = {
            "params": self.plant_params(nominal),
            "dt": self.dt,
            "omega_ref": self.omega_ref,
            "horizon": self.horizon,
            "noise_std": self.noise_std,
            "quantization": self.quantization,
        }
        if self.disturbance is not None:
            kwargs["disturbance"] = self.disturbance
        return kwargs

    def reset_options(self) -> dict[str, Any]:
        """``options`` of ``env.reset`` (the initial state, unless random)."""
        return {} if self.x0 is None else {"state": list(self.x0)}

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict of the fields."""
        d = dataclasses.asdict(self)
        d["plant_scale"] = dict(self.plant_scale)
        d["disturbance"] = None if self.disturbance is None else self.disturbance.as_dict()
        d["x0"] = None if self.x0 is None else list(self.x0)
        d["x0_hat"] = None if self.x0_hat is None else list(self.x0_hat)
        return d


@dataclass(frozen=True)
class Suite:
    """A named, versioned tuple of :class:`Scenario`."""

    name: str
    scenarios: tuple[Scenario, ...]
    version: int = 1
    description: str = ""

    def __post_init__(self) -> None:
        names = [s.name for s in self.scenarios]
        if not names:
            raise ValueError(f"suite {self.name!r} has no scenarios")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"suite {self.name!r} has duplicate scenario names {dup}")

    @property
    def names(self) -> list[str]:
        """Scenario names in order."""
        return [s.name for s in self.scenarios]

    def __getitem__(self, name: str) -> Scenario:
        for s in self.scenarios:
            if s.name == name:
                return s
        raise ValueError(
            f"unknown scenario {name!r} in suite {self.name!r}; available: {self.names}"
        )

    def select(self, names: Iterable[str]) -> Suite:
        """Sub-suite with the given scenario names (unknown names raise ``ValueError``)."""
        chosen = tuple(self[n] for n in names)
        return Suite(self.name, chosen, self.version, self.description)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "suite") -> Suite:
        """Build from the JSON layout (``name``, ``version``, ``defaults``, ``scenarios``)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: a suite must be a JSON object")
        unknown = set(data) - {"name", "version", "description", "defaults", "scenarios"}
        if unknown:
            raise ValueError(f"{where}: unknown suite keys {sorted(unknown)}")
        defaults = dict(data.get("defaults", {}) or {})
        raw = data.get("scenarios")
        if not isinstance(raw, list):
            raise ValueError(f"{where}: 'scenarios' must be a list")
        scenarios = []
        for i, item in enumerate(raw):
            if not isinstance(item, Mapping):
                raise ValueError(f"{where}: scenario #{i} must be an object")
            scenarios.append(Scenario.from_dict({**defaults, **item}, f"{where} scenario #{i}"))
        version = data.get("version", 1)
        if isinstance(version, bool) or not isinstance(version, int):
            raise ValueError(f"{where}: version must be an integer, got {version!r}")
        return cls(
            str(data.get("name", where)),
            tuple(scenarios),
            version,
            str(data.get("description", "")),
        )


def _suites_folder() -> Any:
    return resources.files("agents") / "data" / "scenarios"


def list_suites() -> list[str]:
    """Names of the suites shipped in ``agents/data/scenarios/``."""
    folder = _suites_folder()
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


def selection_label(suite: str, names: Sequence[str]) -> str:
    """What ran, for titles and tables: the suite and which of its scenarios.

    ``"default-v1 (11 scenarios)"``; ``"default-v1 (5 paper-* scenarios)"`` when more
    than three share the first word of their names; up to three are named:
    ``"default-v1 (paper-w3.5)"``.

    Raises
    ------
    TypeError
        If ``suite`` is not a string or ``names`` not a sequence of strings.
    """
    if not isinstance(suite, str):
        raise TypeError(f"suite must be a string, got {suite!r}")
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise TypeError(f"names must be a sequence of strings, got {names!r}")
    if not all(isinstance(n, str) for n in names):
        raise TypeError(f"names must be a sequence of strings, got {names!r}")
    if not names:
        return suite
    if len(names) <= 3:
        return f"{suite} ({', '.join(names)})"
    heads = {n.split("-", 1)[0] for n in names}
    if len(heads) == 1 and all("-" in n for n in names):
        return f"{suite} ({len(names)} {heads.pop()}-* scenarios)"
    return f"{suite} ({len(names)} scenarios)"


def load_suite(suite: str | Path | Suite) -> Suite:
    """Load a shipped suite by name (``"default-v1"``), or a JSON file by path.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the shipped suites) or an invalid file.
    """
    if isinstance(suite, Suite):
        return suite
    if isinstance(suite, Path) or str(suite).endswith(".json"):
        path = Path(suite)
        if not path.is_file():
            raise ValueError(f"no suite file {path}")
        data: Any = read_json(path)
        where = str(path)
    else:
        name = str(suite)
        if name not in list_suites():
            raise ValueError(f"unknown suite {name!r}; available: {list_suites()}")
        where = f"suite {name!r}"
        data = parse_json((_suites_folder() / f"{name}.json").read_bytes(), where)
    return Suite.from_dict(data, where)


def make_suite(
    name: str, scenarios: Iterable[Scenario | Mapping[str, Any]], description: str = ""
) -> Suite:
    """An ad-hoc suite (e.g. for a parameter sweep) from scenarios or mappings."""
    items = tuple(
        s if isinstance(s, Scenario) else Scenario.from_dict(s, f"suite {name!r}")
        for s in scenarios
    )
    return Suite(name, items, 0, description)
