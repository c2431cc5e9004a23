"""The cell cache: finished cell records on disk, validated against a schema on load.

A record (layout in :mod:`agents.ablation.cell`) is reused only if it passes
:func:`validate_record`: the exact key set at every level, types, finiteness and ranges
of every metric, the seeds the cell must have run, the aggregate recomputed from the
per-seed values, the stored specification equal to the cell's (which includes the code
and physics versions) and the content checksum. Anything else is a damaged or stale
file: :func:`load_record` warns, naming the file, and the cell is recomputed.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.ablation.cell import record_checksum
from agents.ablation.grid import Cell, effective_seeds
from agents.ablation.metrics import CLOSED_LOOP_METRICS, ESTIMATION_METRICS, aggregate
from agents.ablation.open_loop import TRACE_EVERY
from agents.ablation.versions import SCHEMA_VERSION
from agents.io import MAX_JSON_BYTES, CorruptFileError, atomic_write_json, read_json

__all__ = ["load_record", "store_record", "validate_record"]

_RECORD_KEYS = {"schema", "key", "spec", "open_loop", "closed_loop", "wall_time", "checksum"}
_FRACTIONS = {"converged", "stuck_fraction", "settled"}
_ANY_SIGN = {"episode_return"}
#: Bytes a record may take per trace point beyond :data:`~agents.io.MAX_JSON_BYTES` (two
#: numbers of at most 26 characters each, with indentation).
_TRACE_POINT_BYTES = 128


def _fail(where: str, what: str) -> CorruptFileError:
    return CorruptFileError(f"{where}: {what}")


def _object(where: str, value: Any, keys: set[str]) -> Mapping[str, Any]:
    if not isinstance(value, dict):
        raise _fail(where, f"must be an object, got {type(value).__name__}")
    if set(value) != keys:
        missing, extra = sorted(keys - set(value)), sorted(set(value) - keys)
        raise _fail(where, f"wrong keys (missing {missing}, unexpected {extra})")
    return value


def _number(where: str, value: Any, lo: float | None = 0.0, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(where, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise _fail(where, f"{value!r} is not finite and within [{lo}, {hi}]")
    return v


def _metric(where: str, key: str, value: Any, horizon: float, per_seed: bool) -> None:
    if key == "convergence_time":
        if value is not None:
            _number(where, value, 0.0, horizon)
    elif key in _FRACTIONS:
        v = _number(where, value, 0.0, 1.0)
        if per_seed and key != "stuck_fraction" and v not in (0.0, 1.0):
            raise _fail(where, f"must be 0 or 1 per seed, got {value!r}")
    else:
        _number(where, value, None if key in _ANY_SIGN else 0.0)


def _trace_points(run: Mapping[str, Any]) -> int:
    return len(range(0, round(run["horizon"] / run["dt"]) + 1, TRACE_EVERY))


def _loop(
    where: str,
    part: Any,
    metrics: tuple[str, ...],
    seeds: list[int],
    run: Mapping[str, Any],
    trace: bool,
) -> None:
    keys = {"seeds", "aggregate", "trace"} if trace else {"seeds", "aggregate"}
    part = _object(where, part, keys)
    per_seed = part["seeds"]
    if not isinstance(per_seed, list) or len(per_seed) != len(seeds):
        raise _fail(f"{where}.seeds", f"must be a list of {len(seeds)} seed records")
    for i, (rec, seed) in enumerate(zip(per_seed, seeds, strict=True)):
        w = f"{where}.seeds[{i}]"
        _object(w, rec, {"seed", *metrics})
        if rec["seed"] != seed or isinstance(rec["seed"], bool):
            raise _fail(f"{w}.seed", f"must be {seed}, got {rec['seed']!r}")
        for k in metrics:
            _metric(f"{w}.{k}", k, rec[k], run["horizon"], per_seed=True)
    agg = _object(f"{where}.aggregate", part["aggregate"], set(metrics))
    for k in metrics:
        _metric(f"{where}.aggregate.{k}", k, agg[k], run["horizon"], per_seed=False)
    if agg != aggregate(per_seed):
        raise _fail(f"{where}.aggregate", "differs from the aggregate of the seed records")
    if trace:
        tr = _object(f"{where}.trace", part["trace"], {"t", "error_norm"})
        n = _trace_points(run)
        for k in ("t", "error_norm"):
            if not isinstance(tr[k], list) or len(tr[k]) != n:
                raise _fail(f"{where}.trace.{k}", f"must be a list of {n} numbers")
            for j, v in enumerate(tr[k]):
                _number(f"{where}.trace.{k}[{j}]", v)


def validate_record(data: Any, cell: Cell, where: str = "cell record") -> dict[str, Any]:
    """``data`` if it is a valid, intact record of ``cell``, else :class:`CorruptFileError`.

    Checks, in order: the key set; ``schema``, ``key`` and ``spec`` against the cell
    (the spec holds the code and physics versions); every metric of the open and closed
    loop (types, finite, ranges, the cell's seeds, the aggregate recomputed); the trace;
    ``wall_time``; the content checksum, which catches edited but plausible values.
    """
    rec = _object(where, data, _RECORD_KEYS)
    if rec["schema"] != SCHEMA_VERSION:
        raise _fail(where, f"schema {rec['schema']!r}, expected {SCHEMA_VERSION}")
    if rec["key"] != cell.key:
        raise _fail(where, f"belongs to cell {rec['key']!r}, not {cell.key!r}")
    if json.dumps(rec["spec"], sort_keys=True) != json.dumps(cell.spec, sort_keys=True):
        raise _fail(where, "stored spec differs from the cell's (other code or physics?)")
    run = cell.spec["run"]
    _loop(f"{where}.open_loop", rec["open_loop"], ESTIMATION_METRICS,
          effective_seeds(cell.spec, "open"), run, trace=True)  # fmt: skip
    if run["closed_loop"] is None:
        if rec["closed_loop"] is not None:
            raise _fail(f"{where}.closed_loop", "must be null (the grid has no closed loop)")
    else:
        _loop(f"{where}.closed_loop", rec["closed_loop"],
              (*ESTIMATION_METRICS, *CLOSED_LOOP_METRICS),
              effective_seeds(cell.spec, "closed"), run, trace=False)  # fmt: skip
    _number(f"{where}.wall_time", rec["wall_time"])
    if rec["checksum"] != record_checksum(rec):
        raise _fail(where, "checksum mismatch (the file was edited or damaged)")
    return dict(rec)


def load_record(path: Path, cell: Cell) -> dict[str, Any] | None:
    """The finished record of ``cell`` at ``path``; ``None`` if absent, and a
    ``RuntimeWarning`` naming the file plus ``None`` if it is unusable (also if it is
    larger than :data:`~agents.io.MAX_JSON_BYTES` plus what the cell's trace needs, or
    nested deeper than :data:`~agents.io.MAX_JSON_DEPTH`: it is not read then)."""
    if not path.exists():
        return None
    limit = MAX_JSON_BYTES + _TRACE_POINT_BYTES * _trace_points(cell.spec["run"])
    try:
        return validate_record(read_json(path, max_bytes=limit), cell, str(path))
    except (CorruptFileError, OSError) as exc:
        warnings.warn(
            f"ablation cell {cell.observer}/{cell.condition}: unusable result file {path} "
            f"({exc}); recomputing it",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def store_record(path: Path, record: Mapping[str, Any], cell: Cell) -> None:
    """Validate a freshly computed record and write it atomically."""
    validate_record(record, cell, f"computed record of {cell.observer}/{cell.condition}")
    atomic_write_json(path, record)
