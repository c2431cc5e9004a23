"""What a cell's numbers depend on besides its grid entry: the code and the physics.

Every cell specification carries :func:`cell_versions`, so it is part of the cell key
(:func:`agents.ablation.grid.cell_key`): a change to the simulator, the observers, the
controller or the runner gives new keys, and stale cell files are never reused.

* :data:`SCHEMA_VERSION`: layout of the cell record (bump it when the record changes).
* ``code``: SHA-256 over the Python sources a cell runs (:data:`CELL_SOURCES`: all of
  ``rotor_gym`` and ``observers``, and the harness, baseline and ablation modules of
  ``agents``), so any edit of the code that computes a cell, physics included, changes
  it without anyone having to remember a bump.
* ``physics``: the nominal model (Table I, :data:`rotor_gym.DEFAULT_PARAMS`) and the
  env id the plant runs in.

The installed distribution's version is deliberately not part of it: the code
fingerprint already tells versions apart, and a Ray worker that runs the driver's
checkout through ``runtime_env={"working_dir": ...}`` may have another (or no) rotor-gym
installed while computing exactly the same numbers.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
from pathlib import Path
from typing import Any

from rotor_gym import DEFAULT_PARAMS

__all__ = [
    "CELL_SOURCES",
    "ENV_ID",
    "SCHEMA_VERSION",
    "cell_source_files",
    "cell_versions",
    "code_fingerprint",
]

#: Layout version of a cell record (part of every cell key).
SCHEMA_VERSION = 2
#: The plant of every cell.
ENV_ID = "RotorFriction-v0"
#: Package -> source globs (relative to the package folder) that a cell's numbers depend
#: on; ``tests/agents/test_ablation.py`` checks that every module a cell imports is covered.
CELL_SOURCES: dict[str, tuple[str, ...]] = {
    "rotor_gym": ("**/*.py",),
    "observers": ("**/*.py",),
    "agents": (
        "__init__.py",
        "ablation/*.py",
        "baselines.py",
        "envs/*.py",
        "evaluation.py",
        "io.py",
        "metrics.py",
        "policies.py",
        "scenarios.py",
    ),
}


def cell_source_files() -> list[tuple[str, Path]]:
    """``(name, path)`` of every file of :data:`CELL_SOURCES`, sorted by name."""
    files: dict[str, Path] = {}
    for package, patterns in CELL_SOURCES.items():
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:  # pragma: no cover
            raise ImportError(f"package {package!r} not found")
        root = Path(next(iter(spec.submodule_search_locations)))
        for pattern in patterns:
            for path in root.glob(pattern):
                files[f"{package}/{path.relative_to(root).as_posix()}"] = path
    return sorted(files.items())


@functools.cache
def code_fingerprint() -> str:
    """16-hex-digit SHA-256 of :func:`cell_source_files`: names and bytes, in sorted
    order (the same on every machine holding the same code, a Ray worker included)."""
    h = hashlib.sha256()
    for name, path in cell_source_files():
        h.update(f"{name}\0".encode())
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def cell_versions() -> dict[str, Any]:
    """``{"schema", "code", "physics"}`` of this process (JSON)."""
    return {
        "schema": SCHEMA_VERSION,
        "code": code_fingerprint(),
        "physics": {"env": ENV_ID, "nominal": dataclasses.asdict(DEFAULT_PARAMS)},
    }
