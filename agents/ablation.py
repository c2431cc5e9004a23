"""Observer ablation: every estimator under every measurement/model condition, in one grid.

>>> from agents.ablation import load_grid, run_ablation
>>> result = run_ablation(load_grid("default"), "runs/ablation", jobs=2)   # doctest: +SKIP
>>> print(result.markdown())                                             # doctest: +SKIP

The command line is ``scripts/ablation.py`` (``--grid``, ``--out``, ``--jobs``,
``--backend local|ray``, ``--ray-address``, ``--force``).

Grid
----
A grid is a versioned JSON file in ``agents/ablation/<name>.json`` (``default-v1``,
``full-v1``; ``"default"``/``"full"`` name the newest) or any JSON path, validated by
:func:`load_grid` (unknown keys, observers or condition fields and bad values raise
``ValueError`` naming the place)::

    {"name": "default-v1", "version": 1, "description": "...",
     "run": {"dt": 0.01, "horizon": 20.0, "t_transient": 10.0, "tolerance": 0.05,
             "seeds": [0, 1, 2], "x0_hat": [3, 3, 3],
             "open_loop": {"u": 2.0, "x0": [0, 0, 0]},
             "closed_loop": {"omega_ref": 3.5, "x0": [0, 0, 0], "settle_tol": 0.1}},
     "observers": {"spr": {}, "luenberger": {}, "numdiff": {"cutoff_hz": 10.0}, ...},
     "conditions": {"nominal": {}, "noise-1e-3": {"noise_std": 0.001}, ...}}

Observers (:data:`OBSERVERS`, options = keyword arguments of the class): ``spr``
(:class:`observers.rotor.SPREstimator`), ``luenberger``
(:class:`observers.rotor.LuenbergerObserver`), ``numdiff``
(:class:`observers.rotor.NumDiffEstimator`), ``ekf``
(:class:`observers.rotor.SmoothedFrictionEKF`), ``oracle``
(:class:`observers.rotor.OracleEstimator`). All are built on the *nominal* model
(Table I); only the plant changes. An entry whose name is not an observer type is a
*variant* and names its type: ``"ekf-r14": {"type": "ekf", "meas_std": 0.014}``.

Condition fields (:data:`CONDITION_FIELDS`):

``noise_std``
    std [rad] of independent Gaussian noise on *each* encoder angle ``theta_u``,
    ``theta_l`` (so ``y = theta_u - theta_l`` has std ``sqrt(2) noise_std``); drawn by the
    runner from a per-seed stream shared by all observers (common random numbers).
``quantization``
    encoder resolution [rad] (the env floors both angles to whole increments).
``delay``
    measurement delay in samples: the estimator at ``t_k`` gets the measurement of
    ``t_{k - delay}`` (the first one repeated at the start), the input is not delayed.
``plant_scale``
    ``{field: factor}``: the plant's :class:`RotorParams` (friction ``Tsl, T1, T2, w1, w2,
    bl``, inertias ``Ju, Jl``, ...) = nominal times factor; observers and controller keep
    the nominal model.
``x0_hat``
    initial estimate (default ``run.x0_hat``).

The oracle is fed the true state under every condition (it is the upper bound, not a
sensor model): measurement conditions do not apply to it.

Cells, seeds, metrics
---------------------
A *cell* is one observer under one condition; it runs every seed of ``run.seeds``
(seeds drive the measurement noise and, with ``x0: null``, the env's random initial
state; a cell with neither is deterministic and runs its first seed only). Per seed:

* **open loop** (the paper's experiment, constant ``u``), all seeds at once in the
  batched vector env ``RotorFriction-v0`` (``vectorization_mode="vector_entry_point"``)
  with a batched estimator: estimation metrics (:func:`estimation_metrics`);
* **closed loop**: the LQI baseline (:class:`agents.baselines.LQIController`) fed by the
  estimator's ``x_hat``, run through the evaluation harness
  (:func:`agents.evaluation.run_scenario`): the harness metrics (stuck fraction, tracking
  RMS, ...) and the estimation metrics along the closed-loop run.

Estimation metrics, ``e = x - x_hat``: ``rms_e{1,2,3}`` and ``peak_e{1,2,3}`` per state for
``t >= t_transient``; ``convergence_time``, the first sample time after which ``|e|`` stays
below ``tolerance`` (``None``: never); ``residual``, the median ``|e|`` over the last half
of the run. Seed aggregates: means, except ``peak_*``, ``max_abs_u`` and
``convergence_time`` (worst seed; ``None`` if a seed never converges); ``converged`` and
``settled`` become fractions.

Results
-------
Every finished cell is written atomically to ``<out>/cells/<key>.json``; ``key`` is a
stable hash of the cell's full specification (observer and options, resolved condition,
run settings, :data:`SCHEMA_VERSION`), so reruns skip finished cells (``force=True``
recomputes), a changed grid recomputes only the changed cells, and a corrupt cell file
gives a warning and is recomputed. Then ``ablation.csv`` (one row per cell and loop),
``ablation_seeds.csv`` (per seed), ``ablation.json`` (rows, grid, run metadata),
``ablation.md`` and the plots ``residual.png``, ``closed_loop.png``, ``traces.png`` are
written. Each cell is a pure function of its specification (seeded), so the local and
the Ray backend give identical files (except the run metadata in ``ablation.json``).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import inspect
import io
import json
import math
import multiprocessing as mp
import os
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

import rotor_gym  # noqa: F401  (registers RotorFriction-v0)
from agents.io import CorruptFileError, atomic_write_json, atomic_write_text, read_json
from agents.policies import ScenarioContext
from agents.scenarios import Scenario
from observers.rotor import (
    Estimator,
    LuenbergerObserver,
    NumDiffEstimator,
    OracleEstimator,
    SmoothedFrictionEKF,
    SPREstimator,
    measurement_width,
)
from rotor_gym import DEFAULT_PARAMS, RotorParams

__all__ = [
    "CLOSED_LOOP_METRICS",
    "CONDITION_FIELDS",
    "ESTIMATION_METRICS",
    "OBSERVERS",
    "SCHEMA_VERSION",
    "AblationGrid",
    "AblationResult",
    "Cell",
    "EstimatorFeedback",
    "MeasurementChannel",
    "estimation_metrics",
    "list_grids",
    "load_grid",
    "run_ablation",
    "run_cell",
]

#: Version of the cell computation; part of every cell key (bump it when the numbers
#: a cell produces change, so stale cell files are recomputed).
SCHEMA_VERSION = 1
ENV_ID = "RotorFriction-v0"
_TRACE_EVERY = 4  # decimation of the stored |e|(t) trace (seed 0, open loop)


def _spr(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return SPREstimator(params, dt, **options)


def _luenberger(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return LuenbergerObserver(params, dt, **options)


def _numdiff(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return NumDiffEstimator(dt, **options)


def _ekf(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return SmoothedFrictionEKF(params, dt, **options)


def _oracle(params: RotorParams, dt: float, **options: Any) -> Estimator:
    return OracleEstimator(dt, **options)


def _keyword_options(cls: type, exclude: Iterable[str] = ()) -> frozenset[str]:
    sig = inspect.signature(cls.__init__)  # type: ignore[misc]
    return frozenset(
        n
        for n, p in sig.parameters.items()
        if p.kind == inspect.Parameter.KEYWORD_ONLY and n not in set(exclude)
    )


#: Observer name -> (builder(params, dt, **options), allowed option names, class).
OBSERVERS: dict[str, tuple[Callable[..., Estimator], frozenset[str], type]] = {
    "spr": (_spr, SPREstimator.observer_options, SPREstimator),
    "luenberger": (_luenberger, _keyword_options(LuenbergerObserver), LuenbergerObserver),
    "numdiff": (_numdiff, _keyword_options(NumDiffEstimator), NumDiffEstimator),
    "ekf": (_ekf, _keyword_options(SmoothedFrictionEKF), SmoothedFrictionEKF),
    "oracle": (_oracle, _keyword_options(OracleEstimator), OracleEstimator),
}

#: Condition fields and their defaults (``x0_hat: None`` means ``run.x0_hat``).
CONDITION_FIELDS: dict[str, Any] = {
    "noise_std": 0.0,
    "quantization": 0.0,
    "delay": 0,
    "plant_scale": {},
    "x0_hat": None,
}
_SCALABLE = tuple(f.name for f in dataclasses.fields(RotorParams) if f.name != "u_max")

#: Estimation metrics (open and closed loop).
ESTIMATION_METRICS: tuple[str, ...] = (
    "rms_e1",
    "rms_e2",
    "rms_e3",
    "peak_e1",
    "peak_e2",
    "peak_e3",
    "convergence_time",
    "converged",
    "residual",
)
#: Closed-loop metrics of the evaluation harness (plus ``settled``).
CLOSED_LOOP_METRICS: tuple[str, ...] = (
    "stuck_fraction",
    "tracking_rms",
    "peak_to_peak",
    "effort_rms",
    "max_abs_u",
    "episode_return",
    "settled",
)
_MAX_AGG = frozenset({"peak_e1", "peak_e2", "peak_e3", "max_abs_u"})
_RUN_KEYS = ("dt", "horizon", "t_transient", "tolerance", "seeds", "x0_hat")
_RUN_DEFAULTS: dict[str, Any] = {
    "dt": 0.01,
    "horizon": 20.0,
    "t_transient": 10.0,
    "tolerance": 0.05,
    "seeds": [0],
    "x0_hat": [3.0, 3.0, 3.0],
}


# ------------------------------------------------------------------ validation helpers
def _real(where: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0):
        cond = " and > 0" if positive else (" and >= 0" if nonneg else "")
        raise ValueError(f"{where} must be finite{cond}, got {value!r}")
    return v


def _vec3(where: str, value: Any, allow_none: bool = False) -> list[float] | None:
    if value is None and allow_none:
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        extra = " or null" if allow_none else ""
        raise ValueError(f"{where} must be a list of 3 numbers{extra}, got {value!r}")
    return [_real(f"{where}[{i}]", v) for i, v in enumerate(value)]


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
    run: dict[str, Any] = {}
    run["dt"] = _real(f"{where}.dt", data.get("dt", _RUN_DEFAULTS["dt"]), positive=True)
    run["horizon"] = _real(
        f"{where}.horizon", data.get("horizon", _RUN_DEFAULTS["horizon"]), positive=True
    )
    run["t_transient"] = _real(
        f"{where}.t_transient", data.get("t_transient", _RUN_DEFAULTS["t_transient"]), nonneg=True
    )
    if run["t_transient"] >= run["horizon"]:
        raise ValueError(
            f"{where}: t_transient ({run['t_transient']}) must be < horizon ({run['horizon']})"
        )
    if round(run["horizon"] / run["dt"]) < 2:
        raise ValueError(f"{where}: horizon/dt must give at least 2 steps")
    run["tolerance"] = _real(
        f"{where}.tolerance", data.get("tolerance", _RUN_DEFAULTS["tolerance"]), positive=True
    )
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
    u = _real(f"{where}.open_loop.u", ol["u"])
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
        w = _real(f"{where}.closed_loop.omega_ref", cl["omega_ref"])
        if w == 0.0:
            raise ValueError(f"{where}.closed_loop.omega_ref must be non-zero")
        run["closed_loop"] = {
            "omega_ref": w,
            "x0": _vec3(f"{where}.closed_loop.x0", cl.get("x0", [0.0, 0.0, 0.0]), True),
            "settle_tol": _real(
                f"{where}.closed_loop.settle_tol", cl.get("settle_tol", 0.1), positive=True
            ),
        }
    return run


def _validate_condition(data: Any, where: str, run: Mapping[str, Any]) -> dict[str, Any]:
    _keys(where, data, CONDITION_FIELDS)
    cond: dict[str, Any] = {}
    cond["noise_std"] = _real(f"{where}.noise_std", data.get("noise_std", 0.0), nonneg=True)
    cond["quantization"] = _real(
        f"{where}.quantization", data.get("quantization", 0.0), nonneg=True
    )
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
        out_scale[k] = _real(f"{where}.plant_scale.{k}", scale[k], positive=True)
    try:
        DEFAULT_PARAMS.replace(**{k: getattr(DEFAULT_PARAMS, k) * v for k, v in out_scale.items()})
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
    builder, allowed, _ = OBSERVERS[kind]
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(
            f"{where}.{name}: unknown option(s) {unknown} for observer type {kind!r}; "
            f"allowed: {sorted(allowed)}"
        )
    opts = {k: _jsonable(f"{where}.{name}.{k}", options[k]) for k in sorted(options)}
    try:
        builder(DEFAULT_PARAMS, dt, **opts)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}.{name}: invalid options {opts}: {exc}") from None
    return {"type": kind, "options": opts}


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
    """A validated ablation grid (see the module docstring for the JSON layout).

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
            bad = [o for o in observers if o not in self.observers]
            if bad:
                raise ValueError(f"observer(s) {bad} not in grid {self.name!r}: {list(obs)}")
            obs = {o: self.observers[o] for o in observers}
        conds = self.conditions
        if conditions is not None:
            bad = [c for c in conditions if c not in self.conditions]
            if bad:
                raise ValueError(
                    f"condition(s) {bad} not in grid {self.name!r}: {list(self.conditions)}"
                )
            conds = {c: self.conditions[c] for c in conditions}
        return dataclasses.replace(self, observers=dict(obs), conditions=dict(conds))

    def cells(self) -> list[Cell]:
        """All cells, conditions major, observers minor (grid order)."""
        out = []
        for cname, cond in self.conditions.items():
            for oname, opts in self.observers.items():
                spec = {
                    "schema": SCHEMA_VERSION,
                    "observer": {"name": oname, **opts},
                    "condition": cond,
                    "run": self.run,
                }
                out.append(Cell(oname, cname, spec, cell_key(spec)))
        return out


def _grids_folder() -> Any:
    return resources.files("agents") / "ablation"


def list_grids() -> list[str]:
    """Names of the grids shipped in ``agents/ablation/``."""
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
    text: str
    if isinstance(grid, Path) or str(grid).endswith(".json"):
        path = Path(grid)
        if not path.is_file():
            raise ValueError(f"no grid file {path}")
        text, where = path.read_text(encoding="utf-8"), str(path)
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
        text = (_grids_folder() / f"{name}.json").read_text("utf-8")
        where = f"grid {name!r}"
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where} is not valid JSON: {exc}") from None
    return AblationGrid.from_dict(data, where)


# ------------------------------------------------------------------ metrics
def estimation_metrics(
    t: ArrayLike, x: ArrayLike, x_hat: ArrayLike, t_transient: float, tolerance: float
) -> dict[str, float | None]:
    """Estimation metrics of one run (see the module docstring).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], non-decreasing.
    x, x_hat : array_like, shape (n, 3)
        True state and estimate.
    t_transient : float
        Start of the window of the RMS and peak metrics [s].
    tolerance : float
        Threshold of ``|e|`` for the convergence time.

    Returns
    -------
    dict
        ``rms_e1..3``, ``peak_e1..3`` (window ``t >= t_transient``), ``convergence_time``
        (``None`` if ``|e|`` ends above ``tolerance``), ``converged`` (1.0/0.0) and
        ``residual`` (median ``|e|`` over the last half, the samples with
        ``t >= (t[0] + t[-1])/2``).

    Raises
    ------
    ValueError
        On inconsistent shapes, non-finite values, or an empty window.
    """
    tt = np.asarray(t, dtype=np.float64)
    X = np.asarray(x, dtype=np.float64)
    Xh = np.asarray(x_hat, dtype=np.float64)
    if tt.ndim != 1 or tt.size < 2:
        raise ValueError(f"t must be 1-D with >= 2 samples, got shape {tt.shape}")
    if X.shape != (tt.size, 3) or Xh.shape != X.shape:
        raise ValueError(
            f"x and x_hat must have shape ({tt.size}, 3), got {X.shape} and {Xh.shape}"
        )
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(X)) and np.all(np.isfinite(Xh))):
        raise ValueError("t, x and x_hat must be finite (an estimator diverged?)")
    if np.any(np.diff(tt) < 0.0):
        raise ValueError("t must be non-decreasing")
    tol = _real("tolerance", tolerance, positive=True)
    E = X - Xh
    norm = np.linalg.norm(E, axis=1)
    win = tt >= float(t_transient)
    if not np.any(win):
        raise ValueError(f"no samples with t >= t_transient = {t_transient}")
    out: dict[str, float | None] = {}
    for i in range(3):
        out[f"rms_e{i + 1}"] = float(np.sqrt(np.mean(E[win, i] ** 2)))
    for i in range(3):
        out[f"peak_e{i + 1}"] = float(np.max(np.abs(E[win, i])))
    above = np.nonzero(norm >= tol)[0]
    if above.size == 0:
        ct: float | None = float(tt[0])
    elif above[-1] == tt.size - 1:
        ct = None
    else:
        ct = float(tt[above[-1] + 1])
    out["convergence_time"] = ct
    out["converged"] = 0.0 if ct is None else 1.0
    out["residual"] = float(np.median(norm[tt >= 0.5 * (tt[0] + tt[-1])]))
    return out


def _aggregate(per_seed: Sequence[Mapping[str, Any]]) -> dict[str, float | None]:
    """Seed aggregate (see the module docstring)."""
    keys = [k for k in (*ESTIMATION_METRICS, *CLOSED_LOOP_METRICS) if k in per_seed[0]]
    out: dict[str, float | None] = {}
    for k in keys:
        vals = [m[k] for m in per_seed]
        if k == "convergence_time":
            out[k] = None if any(v is None for v in vals) else float(max(vals))
        elif k in _MAX_AGG:
            out[k] = float(max(vals))
        else:
            out[k] = float(np.mean(np.asarray(vals, dtype=np.float64)))
    return out


# ------------------------------------------------------------------ measurement stream
class MeasurementChannel:
    """What the estimator sees: the selected measurement, with noise and delay applied.

    Fed, every sample, the encoder observation ``(y, theta_u, theta_l)`` (env with
    ``observe_encoders=True``; quantization is done by the env) and the true state, it
    returns the measurement of kind ``kind`` (:data:`observers.rotor.MEASUREMENTS`):
    independent ``N(0, noise_std^2)`` noise on each encoder angle (``y`` recomputed as
    their difference), then a delay line of ``delay`` samples. ``kind="state"`` (the
    oracle) returns the true state unchanged; the noise is drawn anyway so that every
    observer of a cell sees the same stream.

    Parameters
    ----------
    kind : str
        Measurement kind.
    noise_std : float
        Per-encoder noise std [rad].
    delay : int
        Delay [samples].
    rngs : sequence of numpy.random.Generator
        One stream per batch entry.
    """

    def __init__(
        self, kind: str, noise_std: float, delay: int, rngs: Sequence[np.random.Generator]
    ) -> None:
        self.kind = kind
        self.width = measurement_width(kind)
        self.noise_std = float(noise_std)
        self.delay = int(delay)
        self.rngs = list(rngs)
        self._buf: deque[NDArray[np.float64]] = deque(maxlen=self.delay + 1)

    def _measure(self, enc: NDArray[np.float64], state: NDArray[np.float64]) -> NDArray:
        enc = np.array(enc, dtype=np.float64).reshape(len(self.rngs), 3)
        if self.noise_std > 0.0:
            noise = np.stack([g.standard_normal(2) for g in self.rngs]) * self.noise_std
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


def _noise_rngs(seeds: Sequence[int], stream: int) -> list[np.random.Generator]:
    return [np.random.default_rng(np.random.SeedSequence([int(s), stream])) for s in seeds]


def _plant(condition: Mapping[str, Any]) -> RotorParams:
    scale = condition["plant_scale"]
    if not scale:
        return DEFAULT_PARAMS
    return DEFAULT_PARAMS.replace(**{k: getattr(DEFAULT_PARAMS, k) * v for k, v in scale.items()})


def _effective_seeds(spec: Mapping[str, Any], loop: str) -> list[int]:
    run = spec["run"]
    x0 = run["open_loop"]["x0"] if loop == "open" else run["closed_loop"]["x0"]
    random = spec["condition"]["noise_std"] > 0.0 and spec["observer"]["type"] != "oracle"
    if random or x0 is None:
        return list(run["seeds"])
    return [run["seeds"][0]]


def _build_estimator(spec: Mapping[str, Any]) -> Estimator:
    o = spec["observer"]
    builder = OBSERVERS[o["type"]][0]
    return builder(DEFAULT_PARAMS, spec["run"]["dt"], **o["options"])


# ------------------------------------------------------------------ open loop
class _LoopBatch:
    """Fallback batch of single envs with the vector env's reset/step shapes."""

    def __init__(self, n: int, **kwargs: Any) -> None:
        self.envs = [gym.make(ENV_ID, **kwargs) for _ in range(n)]

    def reset(
        self, seed: list[int], options: dict[str, Any]
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        res = [e.reset(seed=s, options=options) for e, s in zip(self.envs, seed, strict=True)]
        return np.stack([r[0] for r in res]), {"state": np.stack([r[1]["state"] for r in res])}

    def step(self, a: NDArray[np.float32]) -> tuple[Any, ...]:
        res = [e.step(a[i]) for i, e in enumerate(self.envs)]
        info = {
            "state": np.stack([r[4]["state"] for r in res]),
            "u": np.array([r[4]["u"] for r in res]),
        }
        return np.stack([r[0] for r in res]), None, None, None, info

    def close(self) -> None:
        for e in self.envs:
            e.close()


def _batch_env(n: int, **kwargs: Any) -> Any:
    try:
        return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    except (gym.error.Error, ValueError, TypeError, ImportError, AttributeError):
        return _LoopBatch(n, **kwargs)


def _run_open_loop(spec: Mapping[str, Any], est: Estimator) -> dict[str, Any]:
    run, cond = spec["run"], spec["condition"]
    seeds = _effective_seeds(spec, "open")
    S = len(seeds)
    dt = run["dt"]
    n = round(run["horizon"] / dt)
    plant = _plant(cond)
    env = _batch_env(
        S,
        params=plant,
        dt=dt,
        horizon=run["horizon"],
        quantization=cond["quantization"],
        observe_encoders=True,
    )
    x0 = run["open_loop"]["x0"]
    try:
        obs, info = env.reset(seed=list(seeds), options=None if x0 is None else {"state": x0})
        chan = MeasurementChannel(
            est.measurement, cond["noise_std"], cond["delay"], _noise_rngs(seeds, 0)
        )
        X = np.empty((S, n + 1, 3))
        Xh = np.empty((S, n + 1, 3))
        X[:, 0] = info["state"]
        x0_hat = np.broadcast_to(np.asarray(cond["x0_hat"]), (S, 3))
        Xh[:, 0] = est.reset(x0_hat, chan.reset(obs, info["state"]))
        a = np.full((S, 1), run["open_loop"]["u"] / plant.u_max, dtype=np.float32)
        for k in range(n):
            obs, _, _, _, info = env.step(a)
            X[:, k + 1] = info["state"]
            Xh[:, k + 1] = est.update(
                np.asarray(info["u"]).reshape(S, 1), chan(obs, info["state"])
            )
    finally:
        env.close()
    t = np.arange(n + 1) * dt
    per_seed = []
    for i, s in enumerate(seeds):
        m = estimation_metrics(t, X[i], Xh[i], run["t_transient"], run["tolerance"])
        per_seed.append({"seed": s, **m})
    err0 = np.linalg.norm(X[0] - Xh[0], axis=1)[::_TRACE_EVERY]
    trace = {"t": t[::_TRACE_EVERY].tolist(), "error_norm": err0.tolist()}
    return {"seeds": per_seed, "aggregate": _aggregate(per_seed), "trace": trace}


# ------------------------------------------------------------------ closed loop
class EstimatorFeedback:
    """A harness :class:`~agents.policies.Controller`: an estimator feeding a controller.

    At each step the raw env observation (the encoder triple, or the true state for the
    oracle) goes through a :class:`MeasurementChannel` into the estimator, whose
    ``x_hat`` the inner controller (default :class:`agents.baselines.LQIController` on
    the nominal model) turns into the action. The applied voltage is fed back to the
    estimator at the next step. The estimates are recorded in :attr:`estimates`.

    Parameters
    ----------
    estimator : Estimator
        The state estimator.
    controller : Controller
        Consumer of ``x_hat`` (``reset(context)``, ``__call__(x_hat) -> action``).
    x0_hat : array_like, shape (3,)
        Initial estimate.
    noise_std, delay : float, int
        Measurement condition (see :class:`MeasurementChannel`).
    seed : int
        Seed of the noise stream.
    """

    def __init__(
        self,
        estimator: Estimator,
        controller: Any,
        x0_hat: ArrayLike,
        *,
        noise_std: float = 0.0,
        delay: int = 0,
        seed: int = 0,
    ) -> None:
        self.estimator = estimator
        self.controller = controller
        self.x0_hat = np.asarray(x0_hat, dtype=np.float64).reshape(1, 3)
        self.noise_std = float(noise_std)
        self.delay = int(delay)
        self.seed = int(seed)
        self.observation = "state" if estimator.measurement == "state" else "y"
        self.estimates: list[NDArray[np.float64]] = []
        self._u = 0.0
        self._u_max = 5.0
        self._chan: MeasurementChannel | None = None

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Extra env arguments it needs (the encoder observation)."""
        return {} if self.observation == "state" else {"observe_encoders": True}

    def reset(self, context: ScenarioContext) -> None:
        """Reset the controller and the measurement stream; the estimator starts at the
        first observation."""
        self.controller.reset(context)
        self._u_max = context.params.u_max
        self._chan = MeasurementChannel(
            self.estimator.measurement,
            self.noise_std,
            self.delay,
            _noise_rngs([self.seed], 1),
        )
        self.estimates = []

    def __call__(self, obs: NDArray[np.float64]) -> NDArray[np.float32]:
        """Estimate from the observation, then act on the estimate."""
        if self._chan is None:
            raise ValueError("EstimatorFeedback.reset(context) must be called first")
        o = np.asarray(obs, dtype=np.float64).reshape(1, -1)
        enc = o if o.shape[1] == 3 and self.observation == "y" else np.zeros((1, 3))
        state = o if self.observation == "state" else np.zeros((1, 3))
        if not self.estimates:
            x = self.estimator.reset(self.x0_hat, self._chan.reset(enc, state))
        else:
            u = np.array([[self._u]])
            x = self.estimator.update(u, self._chan(enc, state))
        x = np.asarray(x, dtype=np.float64).reshape(3)
        self.estimates.append(x)
        a = np.asarray(self.controller(x), dtype=np.float32).reshape(1)
        v = float(a[0])
        self._u = self._u_max * (1.0 if v > 1.0 else (-1.0 if v < -1.0 else v))
        return a


def _run_closed_loop(spec: Mapping[str, Any], est: Estimator) -> dict[str, Any]:
    from agents.baselines import LQIController
    from agents.evaluation import run_scenario

    run, cond, cl = spec["run"], spec["condition"], spec["run"]["closed_loop"]
    per_seed = []
    for s in _effective_seeds(spec, "closed"):
        fb = EstimatorFeedback(
            est,
            LQIController(),
            cond["x0_hat"],
            noise_std=cond["noise_std"],
            delay=cond["delay"],
            seed=s,
        )
        sc = Scenario(
            name=f"{spec['observer']['name']}-s{s}",
            omega_ref=cl["omega_ref"],
            dt=run["dt"],
            horizon=run["horizon"],
            t_transient=run["t_transient"],
            seed=s,
            x0=None if cl["x0"] is None else tuple(cl["x0"]),
            x0_hat=tuple(cond["x0_hat"]),
            noise_std=0.0,
            quantization=cond["quantization"],
            plant_scale=dict(cond["plant_scale"]),
            settle_tol=cl["settle_tol"],
        )
        res = run_scenario(
            fb,
            sc,
            observation=fb.observation,
            nominal_params=DEFAULT_PARAMS,
            env_kwargs=fb.env_kwargs,
            record=True,
        )
        tr = res.trajectory
        assert tr is not None
        n = len(fb.estimates)
        m_est = estimation_metrics(
            tr.t[:n], tr.x[:n], np.stack(fb.estimates), run["t_transient"], run["tolerance"]
        )
        m = {k: float(res.metrics[k]) for k in CLOSED_LOOP_METRICS if k != "settled"}
        m["settled"] = 1.0 if res.settled else 0.0
        per_seed.append({"seed": s, **m_est, **m})
    return {"seeds": per_seed, "aggregate": _aggregate(per_seed)}


def run_cell(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Compute one cell: a pure, seeded function of its specification.

    Parameters
    ----------
    spec : mapping
        ``Cell.spec`` (schema, observer, condition, run).

    Returns
    -------
    dict
        ``{"schema", "key", "spec", "open_loop", "closed_loop", "wall_time"}`` (JSON).
    """
    start = time.perf_counter()
    est = _build_estimator(spec)
    open_loop = _run_open_loop(spec, est)
    closed = _run_closed_loop(spec, est) if spec["run"]["closed_loop"] is not None else None
    return {
        "schema": SCHEMA_VERSION,
        "key": cell_key(spec),
        "spec": dict(spec),
        "open_loop": open_loop,
        "closed_loop": closed,
        "wall_time": time.perf_counter() - start,
    }


# ------------------------------------------------------------------ execution
def _load_cell(path: Path, cell: Cell) -> dict[str, Any] | None:
    """A finished cell's record, ``None`` if absent; warn and ``None`` if unusable."""
    if not path.exists():
        return None
    try:
        data = read_json(path)
        if not isinstance(data, dict):
            raise CorruptFileError(f"{path} does not hold a JSON object")
        if data.get("schema") != SCHEMA_VERSION or data.get("key") != cell.key:
            raise CorruptFileError(f"{path} belongs to another schema or cell")
        if json.dumps(data.get("spec"), sort_keys=True) != json.dumps(cell.spec, sort_keys=True):
            raise CorruptFileError(f"{path}: stored spec differs from the cell's")
        if "open_loop" not in data or "aggregate" not in data["open_loop"]:
            raise CorruptFileError(f"{path} has no open-loop results")
    except (CorruptFileError, OSError) as exc:
        warnings.warn(
            f"ablation cell {cell.observer}/{cell.condition}: unusable result file ({exc}); "
            "recomputing it",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    return data


def _ray_module() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "backend 'ray' needs the optional dependency ray: pip install 'rotor-gym[ray]' "
            f"({exc})"
        ) from None
    return ray


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not enabled, desc=desc, unit="cell", dynamic_ncols=True)


def _execute_local(
    pending: list[Cell], jobs: int, sink: Callable[[Cell, dict[str, Any]], None], bar: Any
) -> None:
    if jobs == 1 or len(pending) <= 1:
        for cell in pending:
            sink(cell, run_cell(cell.spec))
            bar.update(1)
        return
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(min(jobs, len(pending)), mp_context=mp.get_context(method)) as pool:
        futures = {pool.submit(run_cell, c.spec): c for c in pending}
        todo = set(futures)
        while todo:
            done, todo = wait(todo, return_when=FIRST_COMPLETED)
            for f in done:
                sink(futures[f], f.result())
                bar.update(1)


def _execute_ray(
    pending: list[Cell],
    jobs: int,
    address: str | None,
    sink: Callable[[Cell, dict[str, Any]], None],
    bar: Any,
) -> None:
    ray = _ray_module()
    started = False
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_cell)
        refs = {remote.remote(c.spec): c for c in pending}
        todo = list(refs)
        while todo:
            done, todo = ray.wait(todo, num_returns=1)
            for r in done:
                sink(refs[r], ray.get(r))
                bar.update(1)
    finally:
        if started:
            ray.shutdown()


@dataclass
class AblationResult:
    """Everything an ablation run produced (see :func:`run_ablation`).

    Attributes
    ----------
    grid : AblationGrid
        The grid that was run.
    cells : list of (Cell, dict)
        Each cell with its record (as in ``cells/<key>.json``).
    out_dir : Path
        Output folder.
    computed, reused : int
        Cells computed now / taken from earlier runs.
    wall_time : float
        Seconds for this run.
    backend : str
        ``"local"`` or ``"ray"``.
    """

    grid: AblationGrid
    cells: list[tuple[Cell, dict[str, Any]]]
    out_dir: Path
    computed: int
    reused: int
    wall_time: float
    backend: str
    jobs: int
    files: dict[str, Path] = field(default_factory=dict)

    def rows(self) -> list[dict[str, Any]]:
        """One row per cell and loop (seed aggregates)."""
        out = []
        for cell, rec in self.cells:
            for loop in ("open", "closed"):
                part = rec["open_loop"] if loop == "open" else rec["closed_loop"]
                if part is None:
                    continue
                out.append(
                    {
                        "observer": cell.observer,
                        "condition": cell.condition,
                        "loop": loop,
                        "n_seeds": len(part["seeds"]),
                        **part["aggregate"],
                        "key": cell.key,
                    }
                )
        return out

    def seed_rows(self) -> list[dict[str, Any]]:
        """One row per cell, loop and seed."""
        out = []
        for cell, rec in self.cells:
            for loop in ("open", "closed"):
                part = rec["open_loop"] if loop == "open" else rec["closed_loop"]
                if part is None:
                    continue
                for m in part["seeds"]:
                    out.append(
                        {
                            "observer": cell.observer,
                            "condition": cell.condition,
                            "loop": loop,
                            **m,
                            "key": cell.key,
                        }
                    )
        return out

    def value(self, observer: str, condition: str, loop: str, metric: str) -> float | None:
        """One aggregate metric (``ValueError`` if the row does not exist)."""
        for r in self.rows():
            if (r["observer"], r["condition"], r["loop"]) == (observer, condition, loop):
                if metric not in r:
                    raise ValueError(f"no metric {metric!r} in the {loop}-loop rows")
                v = r[metric]
                return None if v is None else float(v)
        raise ValueError(f"no row ({observer}, {condition}, {loop})")

    def markdown(self) -> str:
        """The result tables (see :func:`markdown_report`)."""
        return markdown_report(self)


_COLUMNS = (
    "observer",
    "condition",
    "loop",
    "n_seeds",
    *ESTIMATION_METRICS,
    *CLOSED_LOOP_METRICS,
    "key",
)


def _csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c, "")
            cells.append("" if v is None else (repr(v) if isinstance(v, float) else v))
        w.writerow(cells)
    return buf.getvalue()


def _fmt(v: float | None, kind: str) -> str:
    if v is None:
        return "never"
    if kind == "pct":
        return f"{100.0 * v:.1f}"
    if kind == "time":
        return f"{v:.2f}"
    if v == 0.0:
        return "0"
    return f"{v:.2e}" if (abs(v) < 1e-2 or abs(v) >= 1e3) else f"{v:.3f}"


def _pivot(result: AblationResult, loop: str, metric: str, kind: str, title: str) -> list[str]:
    obs = list(result.grid.observers)
    lines = [f"**{title}**", "", "| condition | " + " | ".join(obs) + " |"]
    lines.append("|---|" + "|".join("---:" for _ in obs) + "|")
    for c in result.grid.conditions:
        vals = [_fmt(result.value(o, c, loop, metric), kind) for o in obs]
        lines.append(f"| {c} | " + " | ".join(vals) + " |")
    return [*lines, ""]


def markdown_report(result: AblationResult) -> str:
    """Markdown: pivot tables (condition x observer) of the main metrics and the grid.

    Deterministic (no timings), so it is identical for both backends.
    """
    g = result.grid
    run = g.run
    has_cl = run["closed_loop"] is not None
    lines = [
        f"## Observer ablation `{g.name}`",
        "",
        f"dt = {run['dt']} s, horizon {run['horizon']} s, metric window t >= "
        f"{run['t_transient']} s, tolerance |e| < {run['tolerance']}, seeds {run['seeds']} "
        "(deterministic cells run the first seed only). Open loop: u = "
        f"{run['open_loop']['u']} V from x(0) = {run['open_loop']['x0']}, "
        f"x_hat(0) = {run['x0_hat']} unless the condition says otherwise."
        + (
            f" Closed loop: LQI on the estimate, omega_ref = {run['closed_loop']['omega_ref']} "
            f"rad/s from x(0) = {run['closed_loop']['x0']}."
            if has_cl
            else ""
        ),
        "",
    ]
    lines += _pivot(
        result, "open", "residual", "num", "Open loop: steady residual median |e|, last half"
    )
    lines += _pivot(
        result, "open", "convergence_time", "time",
        f"Open loop: convergence time [s] to |e| < {run['tolerance']}",
    )  # fmt: skip
    lines += _pivot(result, "open", "rms_e3", "num", "Open loop: RMS error of x3 [rad/s], window")
    lines += _pivot(
        result, "open", "peak_e3", "num", "Open loop: peak error of x3 [rad/s], window"
    )
    if has_cl:
        lines += _pivot(
            result, "closed", "tracking_rms", "num", "Closed loop (LQI): tracking RMS [rad/s]"
        )
        lines += _pivot(
            result, "closed", "stuck_fraction", "pct", "Closed loop (LQI): stuck fraction [%]"
        )
        lines += _pivot(
            result, "closed", "residual", "num", "Closed loop (LQI): residual median |e|"
        )
    lines += [
        "**Conditions**",
        "",
        "| condition | noise_std | quantization | delay | plant_scale | x0_hat |",
    ]
    lines.append("|---|---:|---:|---:|---|---|")
    for c, d in g.conditions.items():
        scale = ", ".join(f"{k} x{v:g}" for k, v in d["plant_scale"].items()) or "-"
        lines.append(
            f"| {c} | {d['noise_std']:g} | {d['quantization']:.6g} | {d['delay']} | {scale} | "
            f"{d['x0_hat']} |"
        )
    lines += ["", "**Observers**", "", "| observer | type | options |", "|---|---|---|"]
    for o, entry in g.observers.items():
        opts = entry["options"]
        lines.append(f"| {o} | {entry['type']} | {json.dumps(opts) if opts else 'defaults'} |")
    return "\n".join(lines) + "\n"


def _plots(result: AblationResult, out: Path) -> dict[str, Path]:
    from matplotlib.figure import Figure

    from agents.plotting import save_figure

    files: dict[str, Path] = {}
    obs = list(result.grid.observers)
    conds = list(result.grid.conditions)
    panels = [("open", "residual", "open loop: median |e|, last half")]
    if result.grid.run["closed_loop"] is not None:
        panels.append(("closed", "tracking_rms", "closed loop (LQI): tracking RMS [rad/s]"))
    for name, (loop, metric, title) in zip(("residual", "closed_loop"), panels, strict=False):
        M = np.full((len(conds), len(obs)), np.nan)
        for i, c in enumerate(conds):
            for j, o in enumerate(obs):
                v = result.value(o, c, loop, metric)
                M[i, j] = np.nan if v is None else v
        fig = Figure(figsize=(1.3 * len(obs) + 3.0, 0.42 * len(conds) + 1.6), layout="constrained")
        ax = fig.subplots()
        L = np.log10(np.maximum(M, 1e-12))
        im = ax.imshow(L, aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(obs)), obs)
        ax.set_yticks(range(len(conds)), conds)
        lo, hi = float(np.nanmin(L)), float(np.nanmax(L))
        for i in range(len(conds)):
            for j in range(len(obs)):
                bright = hi > lo and (L[i, j] - lo) / (hi - lo) > 0.6
                text = _fmt(None if np.isnan(M[i, j]) else M[i, j], "num")
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="k" if bright else "w")  # fmt: skip
        fig.colorbar(im, ax=ax, label="log10")
        ax.set_title(title, fontsize=9)
        files[name] = save_figure(fig, out / f"{name}.png")
    first = conds[0]
    fig = Figure(figsize=(7.5, 3.8), layout="constrained")
    ax = fig.subplots()
    for cell, rec in result.cells:
        if cell.condition != first:
            continue
        tr = rec["open_loop"]["trace"]
        ax.semilogy(tr["t"], np.maximum(tr["error_norm"], 1e-12), lw=1.0, label=cell.observer)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|x - x_hat| (floored at 1e-12)")
    ax.set_title(f"open loop, condition {first!r}, seed {result.grid.run['seeds'][0]}", fontsize=9)
    ax.legend(fontsize=8)
    files["traces"] = save_figure(fig, out / "traces.png")
    return files


def run_ablation(
    grid: str | Path | Mapping[str, Any] | AblationGrid,
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    force: bool = False,
    progress: bool = True,
    plots: bool = True,
    observers: Sequence[str] | None = None,
    conditions: Sequence[str] | None = None,
) -> AblationResult:
    """Run (or resume) an ablation grid and write its results.

    Parameters
    ----------
    grid : str, path, mapping or AblationGrid
        See :func:`load_grid`.
    out_dir : str or path
        Output folder (created); finished cells go to ``<out_dir>/cells/``.
    jobs : int, optional
        Parallel workers (default: the CPUs this process may use). For Ray with a local
        cluster it is the cluster's CPU count; with ``ray_address`` Ray schedules.
    backend : {"local", "ray"}
        ``ProcessPoolExecutor`` (in-process for ``jobs=1``) or Ray tasks.
    ray_address : str, optional
        Ray cluster address (default: start a local Ray, or use an initialised one).
    force : bool
        Recompute finished cells.
    progress : bool
        Show a tqdm progress bar.
    plots : bool
        Write the PNG figures.
    observers, conditions : sequence of str, optional
        Run only these (names must be in the grid).

    Returns
    -------
    AblationResult

    Raises
    ------
    ValueError
        Invalid grid, names, ``jobs`` or backend.
    ImportError
        ``backend="ray"`` without ray installed.
    """
    g = load_grid(grid)
    if observers is not None or conditions is not None:
        g = g.select(observers, conditions)
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if jobs is None:
        try:
            jobs = len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not on Linux
            jobs = os.cpu_count() or 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address needs backend='ray'")
    if backend == "ray":
        _ray_module()  # fail early, before any work
    start = time.perf_counter()
    out = Path(out_dir)
    cell_dir = out / "cells"
    cell_dir.mkdir(parents=True, exist_ok=True)
    cells = g.cells()
    records: dict[str, dict[str, Any]] = {}
    pending: list[Cell] = []
    seen: set[str] = set()
    for c in cells:
        if c.key in seen:
            continue
        seen.add(c.key)
        rec = None if force else _load_cell(cell_dir / c.filename, c)
        if rec is None:
            pending.append(c)
        else:
            records[c.key] = rec
    reused = len(records)

    def sink(cell: Cell, rec: dict[str, Any]) -> None:
        atomic_write_json(cell_dir / cell.filename, rec)
        records[cell.key] = rec

    bar = _progress(len(pending), progress, f"ablation {g.name} ({backend})")
    try:
        if pending:
            if backend == "local":
                _execute_local(pending, jobs, sink, bar)
            else:
                _execute_ray(pending, jobs, ray_address, sink, bar)
    finally:
        bar.close()
    result = AblationResult(
        grid=g,
        cells=[(c, records[c.key]) for c in cells],
        out_dir=out,
        computed=len(pending),
        reused=reused,
        wall_time=time.perf_counter() - start,
        backend=backend,
        jobs=jobs,
    )
    rows = result.rows()
    files = {
        "csv": atomic_write_text(out / "ablation.csv", _csv(rows, _COLUMNS)),
        "seeds_csv": atomic_write_text(
            out / "ablation_seeds.csv",
            _csv(result.seed_rows(), ["observer", "condition", "loop", "seed", *_COLUMNS[4:]]),
        ),
        "markdown": atomic_write_text(out / "ablation.md", markdown_report(result)),
    }
    if plots:
        files.update(_plots(result, out))
    result.wall_time = time.perf_counter() - start
    meta = {
        "backend": backend,
        "jobs": jobs,
        "computed": result.computed,
        "reused": reused,
        "wall_time": result.wall_time,
        "cell_cpu_time": float(sum(r["wall_time"] for _, r in result.cells)),
    }
    files["json"] = atomic_write_json(
        out / "ablation.json",
        {"schema": SCHEMA_VERSION, "grid": g.to_dict(), "rows": rows, "meta": meta},
    )
    result.files = files
    return result
