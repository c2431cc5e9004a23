"""The grid schema: versioned JSON grids, validated into :class:`AblationGrid` and cells.

A grid is a JSON file in ``agents/data/ablation/<name>.json`` (``default-v1``,
``full-v1``; ``"default"``/``"full"`` name the newest) or any JSON path; the layout is in
the :mod:`agents.ablation` docstring. :func:`load_grid` checks every key and value and
raises ``ValueError`` naming the place.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from agents.ablation.estimators import OBSERVERS
from agents.ablation.versions import cell_versions
from agents.io import parse_json, read_json
from rotor_gym import DEFAULT_PARAMS, RotorParams
from rotor_gym.validation import real_number

__all__ = [
    "CONDITION_FIELDS",
    "AblationGrid",
    "Cell",
    "cell_key",
    "effective_seeds",
    "list_grids",
    "load_grid",
    "plant_params",
]

#: Condition fields and their defaults (``x0_hat: None`` means ``run.x0_hat``).
CONDITION_FIELDS: dict[str, Any] = {
    "encoder_noise_std": 0.0,
    "quantization": 0.0,
    "delay": 0,
    "plant_scale": {},
    "x0_hat": None,
}
_SCALABLE = tuple(f.name for f in dataclasses.fields(RotorParams) if f.name != "u_max")
_RUN_KEYS = ("dt", "horizon", "t_transient", "tolerance", "seeds", "x0_hat")
_RUN_DEFAULTS: dict[str, Any] = {
    "dt": 0.01,
    "horizon": 20.0,
    "t_transient": 10.0,
    "tolerance": 0.05,
    "seeds": [0],
    "x0_hat": [3.0, 3.0, 3.0],
}


def _vec3(where: str, value: Any, allow_none: bool = False) -> list[float] | None:
    if value is None and allow_none:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        extra = " or null" if allow_none else ""
        raise ValueError(f"{where} must be a list of 3 numbers{extra}, got {value!r}")
    return [real_number(f"{where}[{i}]", v) for i, v in enumerate(value)]


def _keys(where: str, data: Any, allowed: Iterable[str], required: Iterable[str] = ()) -> None:
    if not isinstance(data, Mapping):
        raise ValueError(f"{where} must be a JSON object, got {type(data).__name__}")
    allowed = list(allowed)
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {allowed}")
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")


def _jsonable(where: str, value: Any) -> Any:
    """Check that an option value is plain JSON (numbers, strings, bools, lists, dicts)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{where} must be finite, got {value!r}")
        return value
    if isinstance(value, (list, tuple)):
        return [_jsonable(f"{where}[{i}]", v) for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {str(k): _jsonable(f"{where}.{k}", v) for k, v in value.items()}
    raise ValueError(f"{where} must be a JSON value, got {type(value).__name__}")


def _validate_run(data: Any, where: str) -> dict[str, Any]:
    _keys(where, data, [*_RUN_KEYS, "open_loop", "closed_loop"], ["open_loop"])

    def number(key: str, **kind: bool) -> float:
        return real_number(f"{where}.{key}", data.get(key, _RUN_DEFAULTS[key]), **kind)

    run: dict[str, Any] = {
        "dt": number("dt", positive=True),
        "horizon": number("horizon", positive=True),
        "t_transient": number("t_transient", nonneg=True),
    }
    if run["t_transient"] >= run["horizon"]:
        raise ValueError(
            f"{where}: t_transient ({run['t_transient']}) must be < horizon ({run['horizon']})"
        )
    if round(run["horizon"] / run["dt"]) < 2:
        raise ValueError(f"{where}: horizon/dt must give at least 2 steps")
    run["tolerance"] = number("tolerance", positive=True)
    seeds = data.get("seeds", _RUN_DEFAULTS["seeds"])
    if (
        not isinstance(seeds, list)
        or not seeds
        or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds)
    ):
        raise ValueError(f"{where}.seeds must be a non-empty list of integers >= 0, got {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{where}.seeds has duplicates: {seeds!r}")
    run["seeds"] = list(seeds)
    run["x0_hat"] = _vec3(f"{where}.x0_hat", data.get("x0_hat", _RUN_DEFAULTS["x0_hat"]))
    ol = data["open_loop"]
    _keys(f"{where}.open_loop", ol, ["u", "x0"], ["u"])
    u = real_number(f"{where}.open_loop.u", ol["u"])
    if abs(u) > DEFAULT_PARAMS.u_max:
        raise ValueError(
            f"{where}.open_loop.u = {u} V is beyond the hardware limit +-{DEFAULT_PARAMS.u_max} V"
        )
    run["open_loop"] = {"u": u, "x0": _vec3(f"{where}.open_loop.x0", ol.get("x0"), True)}
    cl = data.get("closed_loop")
    if cl is None:
        run["closed_loop"] = None
    else:
        _keys(f"{where}.closed_loop", cl, ["omega_ref", "x0", "settle_tol"], ["omega_ref"])
        w = real_number(f"{where}.closed_loop.omega_ref", cl["omega_ref"])
        if w == 0.0:
            raise ValueError(f"{where}.closed_loop.omega_ref must be non-zero")
        run["closed_loop"] = {
            "omega_ref": w,
            "x0": _vec3(f"{where}.closed_loop.x0", cl.get("x0", [0.0, 0.0, 0.0]), True),
            "settle_tol": real_number(
                f"{where}.closed_loop.settle_tol", cl.get("settle_tol", 0.1), positive=True
            ),
        }
    return run


def _validate_condition(data: Any, where: str, run: Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(data, Mapping) and "noise_std" in data and "encoder_noise_std" not in data:
        warnings.warn(
            f"{where}: 'noise_std' is the deprecated name of 'encoder_noise_std' (noise per "
            "encoder angle; the env's noise_std is noise on y)",
            DeprecationWarning,
            stacklevel=4,
        )
        data = {("encoder_noise_std" if k == "noise_std" else k): v for k, v in data.items()}
    _keys(where, data, CONDITION_FIELDS)
    cond: dict[str, Any] = {
        "encoder_noise_std": real_number(
            f"{where}.encoder_noise_std", data.get("encoder_noise_std", 0.0), nonneg=True
        ),
        "quantization": real_number(
            f"{where}.quantization", data.get("quantization", 0.0), nonneg=True
        ),
    }
    delay = data.get("delay", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ValueError(f"{where}.delay must be an integer >= 0 (samples), got {delay!r}")
    n_steps = round(run["horizon"] / run["dt"])
    if delay >= n_steps:
        raise ValueError(f"{where}.delay = {delay} samples is not shorter than the run")
    cond["delay"] = delay
    scale = data.get("plant_scale", {}) or {}
    if not isinstance(scale, Mapping):
        raise ValueError(f"{where}.plant_scale must be an object, got {scale!r}")
    out_scale: dict[str, float] = {}
    for k in sorted(scale):
        if k not in _SCALABLE:
            raise ValueError(
                f"{where}.plant_scale: {k!r} is not a scalable RotorParams field "
                f"({list(_SCALABLE)})"
            )
        out_scale[k] = real_number(f"{where}.plant_scale.{k}", scale[k], positive=True)
    try:
        plant_params(out_scale)
    except ValueError as exc:
        raise ValueError(f"{where}.plant_scale gives invalid plant parameters: {exc}") from None
    cond["plant_scale"] = out_scale
    x0h = data.get("x0_hat")
    cond["x0_hat"] = list(run["x0_hat"]) if x0h is None else _vec3(f"{where}.x0_hat", x0h)
    return cond


def _validate_observer(name: Any, options: Any, where: str, dt: float) -> dict[str, Any]:
    """``{"type": ..., "options": {...}}`` of one grid observer entry."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}: observer names must be non-empty strings, got {name!r}")
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise ValueError(f"{where}.{name}: options must be an object, got {options!r}")
    options = dict(options)
    kind = options.pop("type", name)
    if kind not in OBSERVERS:
        hint = "" if "type" in options else " (a variant needs a 'type' option)"
        raise ValueError(
            f"{where}: unknown observer {kind!r}{hint}; choose from {sorted(OBSERVERS)}"
        )
    entry = OBSERVERS[kind]
    unknown = sorted(set(options) - entry.options)
    if unknown:
        raise ValueError(
            f"{where}.{name}: unknown option(s) {unknown} for observer type {kind!r}; "
            f"allowed: {sorted(entry.options)}"
        )
    opts = {k: _jsonable(f"{where}.{name}.{k}", options[k]) for k in sorted(options)}
    try:
        entry.build(DEFAULT_PARAMS, dt, **opts)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}.{name}: invalid options {opts}: {exc}") from None
    return {"type": kind, "options": opts}


def plant_params(plant_scale: Mapping[str, float]) -> RotorParams:
    """The plant of a condition: Table I with the ``plant_scale`` factors applied."""
    if not plant_scale:
        return DEFAULT_PARAMS
    return DEFAULT_PARAMS.replace(
        **{k: getattr(DEFAULT_PARAMS, k) * v for k, v in plant_scale.items()}
    )


def effective_seeds(spec: Mapping[str, Any], loop: str) -> list[int]:
    """The seeds a cell runs in ``loop`` (``"open"``/``"closed"``): all of ``run.seeds``
    if the noise or a random start make them differ, else only the first."""
    run = spec["run"]
    x0 = run["open_loop"]["x0"] if loop == "open" else run["closed_loop"]["x0"]
    noisy = spec["condition"]["encoder_noise_std"] > 0.0
    random = noisy and spec["observer"]["type"] != "oracle"
    if random or x0 is None:
        return list(run["seeds"])
    return [run["seeds"][0]]


# ------------------------------------------------------------------ grid and cells
@dataclass(frozen=True)
class Cell:
    """One observer under one condition, with its full specification and stable key."""

    observer: str
    condition: str
    spec: dict[str, Any]
    key: str

    @property
    def filename(self) -> str:
        """Name of the cell's result file (``<key>.json``)."""
        return f"{self.key}.json"


def cell_key(spec: Mapping[str, Any]) -> str:
    """Stable 16-hex-digit hash of a cell specification (canonical JSON, SHA-256)."""
    text = json.dumps(spec, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class AblationGrid:
    """A validated ablation grid (see the :mod:`agents.ablation` docstring for the layout).

    Attributes
    ----------
    name : str
        Grid name with version suffix (``default-v1``).
    version : int
        Grid version.
    description : str
        Free text.
    run : dict
        Resolved run settings.
    observers : dict
        Observer name -> ``{"type": ..., "options": {...}}`` (grid order).
    conditions : dict
        Condition name -> resolved condition (grid order).
    """

    name: str
    version: int
    description: str
    run: dict[str, Any]
    observers: dict[str, dict[str, Any]]
    conditions: dict[str, dict[str, Any]]

    @classmethod
    def from_dict(cls, data: Any, where: str = "grid") -> AblationGrid:
        """Validate the JSON layout; every problem raises ``ValueError`` naming its place."""
        _keys(
            where,
            data,
            ["name", "version", "description", "run", "observers", "conditions"],
            ["run", "observers", "conditions"],
        )
        name = data.get("name", where)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}: name must be a non-empty string, got {name!r}")
        version = data.get("version", 1)
        if isinstance(version, bool) or not isinstance(version, int):
            raise ValueError(f"{where}: version must be an integer, got {version!r}")
        run = _validate_run(data["run"], f"{where}.run")
        obs = data["observers"]
        if isinstance(obs, list):
            obs = {n: {} for n in obs}
        if not isinstance(obs, Mapping) or not obs:
            raise ValueError(f"{where}.observers must be a non-empty object (name -> options)")
        observers = {
            n: _validate_observer(n, o, f"{where}.observers", run["dt"]) for n, o in obs.items()
        }
        conds = data["conditions"]
        if not isinstance(conds, Mapping) or not conds:
            raise ValueError(f"{where}.conditions must be a non-empty object (name -> fields)")
        conditions = {}
        for cname, c in conds.items():
            if not isinstance(cname, str) or not cname:
                raise ValueError(f"{where}.conditions: names must be non-empty strings")
            conditions[cname] = _validate_condition(c, f"{where}.conditions.{cname}", run)
        return cls(name, version, str(data.get("description", "")), run, observers, conditions)

    def to_dict(self) -> dict[str, Any]:
        """The resolved grid as JSON (loads back to an equal grid)."""
        return {
            "name": self.name,
            "version": self.version,
            "description": self.description,
            "run": self.run,
            "observers": {
                n: {"type": e["type"], **e["options"]} for n, e in self.observers.items()
            },
            "conditions": self.conditions,
        }

    def select(
        self, observers: Sequence[str] | None = None, conditions: Sequence[str] | None = None
    ) -> AblationGrid:
        """Sub-grid with only these observers / conditions (unknown names raise)."""
        obs = self.observers
        if observers is not None:
            unknown = [o for o in observers if o not in self.observers]
            if unknown:
                raise ValueError(f"observer(s) {unknown} not in grid {self.name!r}: {list(obs)}")
            obs = {o: self.observers[o] for o in observers}
        conds = self.conditions
        if conditions is not None:
            unknown = [c for c in conditions if c not in self.conditions]
            if unknown:
                raise ValueError(
                    f"condition(s) {unknown} not in grid {self.name!r}: {list(self.conditions)}"
                )
            conds = {c: self.conditions[c] for c in conditions}
        return dataclasses.replace(self, observers=dict(obs), conditions=dict(conds))

    def cells(self) -> list[Cell]:
        """All cells, conditions major, observers minor (grid order)."""
        versions = cell_versions()
        out = []
        for cname, cond in self.conditions.items():
            for oname, opts in self.observers.items():
                spec = {
                    "versions": versions,
                    "observer": {"name": oname, **opts},
                    "condition": cond,
                    "run": self.run,
                }
                out.append(Cell(oname, cname, spec, cell_key(spec)))
        return out


def _grids_folder() -> Any:
    return resources.files("agents") / "data" / "ablation"


def list_grids() -> list[str]:
    """Names of the grids shipped in ``agents/data/ablation/``."""
    return sorted(
        p.name[: -len(".json")] for p in _grids_folder().iterdir() if p.name.endswith(".json")
    )


def load_grid(grid: str | Path | Mapping[str, Any] | AblationGrid) -> AblationGrid:
    """Load and validate a grid.

    Parameters
    ----------
    grid : str, path, mapping or AblationGrid
        A shipped name (``"default-v1"``; ``"default"``/``"full"`` for the newest
        version), a JSON file path, or the JSON content as a mapping.

    Raises
    ------
    ValueError
        Unknown name (the message lists the shipped grids), missing file, invalid JSON or
        an invalid specification.
    """
    if isinstance(grid, AblationGrid):
        return grid
    if isinstance(grid, Mapping):
        return AblationGrid.from_dict(grid, "grid")
    if isinstance(grid, Path) or str(grid).endswith(".json"):
        path = Path(grid)
        if not path.is_file():
            raise ValueError(f"no grid file {path}")
        data: Any = read_json(path)
        where = str(path)
    else:
        names = list_grids()
        name = str(grid)
        if name not in names:
            versions = sorted(
                (n for n in names if n.rsplit("-v", 1)[0] == name),
                key=lambda n: int(n.rsplit("-v", 1)[1]),
            )
            if not versions:
                raise ValueError(f"unknown grid {name!r}; available: {names}")
            name = versions[-1]
        where = f"grid {name!r}"
        data = parse_json((_grids_folder() / f"{name}.json").read_bytes(), where)
    return AblationGrid.from_dict(data, where)
