"""One cell, computed: a pure, seeded function of its specification.

The record :func:`run_cell` returns is what ``<out>/cells/<key>.json`` holds::

    {"schema": 2, "key": "<16 hex>", "spec": {...},
     "open_loop": {"seeds": [...], "aggregate": {...}, "trace": {"t": [...], "error_norm": [...]}},
     "closed_loop": {"seeds": [...], "aggregate": {...}} or null,
     "wall_time": <s>, "checksum": "<sha256 of the rest>"}
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping
from typing import Any

from agents.ablation.closed_loop import run_closed_loop
from agents.ablation.grid import cell_key
from agents.ablation.open_loop import run_open_loop
from agents.ablation.versions import SCHEMA_VERSION, cell_versions
from observers.rotor.factory import build_estimator
from rotor_gym import DEFAULT_PARAMS

__all__ = ["VersionMismatchError", "record_checksum", "run_cell"]


class VersionMismatchError(RuntimeError):
    """A worker runs other code or physics than the driver that specified the cell."""


def record_checksum(record: Mapping[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a cell record without its ``checksum`` entry."""
    body = {k: v for k, v in record.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def run_cell(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Compute one cell.

    Parameters
    ----------
    spec : mapping
        ``Cell.spec`` (versions, observer, condition, run).

    Returns
    -------
    dict
        The cell record (see the module docstring), JSON.

    Raises
    ------
    VersionMismatchError
        If this process's code or physics (:func:`~agents.ablation.versions.cell_versions`)
        differ from the ones in ``spec``: a Ray worker with another rotor-gym installed.
    """
    mine = cell_versions()
    if spec["versions"] != mine:
        raise VersionMismatchError(
            f"this worker has versions {mine}, the cell was specified with "
            f"{spec['versions']}: install the same rotor-gym on every node (or pass a "
            "runtime_env with the working directory)"
        )
    start = time.perf_counter()
    observer = spec["observer"]  # estimators are built on the nominal model (Table I)
    est = build_estimator(observer["type"], observer["options"], DEFAULT_PARAMS, spec["run"]["dt"])
    open_loop = run_open_loop(spec, est)
    closed = run_closed_loop(spec, est) if spec["run"]["closed_loop"] is not None else None
    record: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "key": cell_key(spec),
        "spec": dict(spec),
        "open_loop": open_loop,
        "closed_loop": closed,
        "wall_time": time.perf_counter() - start,
    }
    record["checksum"] = record_checksum(record)
    return record
