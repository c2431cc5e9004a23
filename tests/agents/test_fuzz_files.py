"""Fuzzing the files the package reads back.

Damaged or edited ``model.zip``, ``agent.json`` and checkpoint state: loading either
succeeds with a working agent or raises a ``ValueError`` (``CorruptFileError``) or
``FileNotFoundError``; never another exception. The ``slow`` variants run many more
examples (``pytest -m slow tests/agents/test_fuzz_files.py``).
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.checkpoints import rng_state, set_rng_state
from agents.training import load_agent

SHIPPED = Path(__file__).resolve().parents[2] / "agents" / "pretrained" / "ppo-observer"
ZIP = (SHIPPED / "model.zip").read_bytes()
META = json.loads((SHIPPED / "agent.json").read_text())
with zipfile.ZipFile(io.BytesIO(ZIP)) as _zf:
    MEMBERS = {n: _zf.read(n) for n in _zf.namelist()}
DATA = json.loads(MEMBERS["data"])
ALLOWED = (ValueError, FileNotFoundError)  # CorruptFileError is a ValueError
QUICK = settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
LONG = settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=False)
    | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)  # fmt: skip


def _load(model: bytes, meta: Any) -> None:
    """Load from files holding ``model`` and ``meta``; check the outcome."""
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        (folder / "model.zip").write_bytes(model)
        (folder / "agent.json").write_text(json.dumps(meta))
        try:
            agent = load_agent(folder)
        except ALLOWED:
            return
        d_obs = agent.model.observation_space.shape[0]
        action = agent(np.zeros(d_obs, dtype=np.float32))
        assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    return buf.getvalue()


byte_damage = st.one_of(
    st.integers(0, len(ZIP)).map(lambda n: ("cut", n, 0)),
    st.tuples(st.just("flip"), st.integers(0, len(ZIP) - 1), st.integers(1, 255)),
)


def _damage_bytes(edits: list[tuple[str, int, int]]) -> bytes:
    raw = bytearray(ZIP)
    for kind, pos, val in edits:
        if kind == "cut":
            del raw[pos:]
        elif pos < len(raw):
            raw[pos] ^= val
    return bytes(raw)


def _edit_data(key: str, value: Any, delete: bool) -> bytes:
    data = dict(DATA)
    if delete:
        data.pop(key, None)
    else:
        data[key] = value
    return _zip({**MEMBERS, "data": json.dumps(data).encode()})


def _edit_meta(key: str, value: Any, delete: bool) -> dict[str, Any]:
    meta = dict(META)
    if delete:
        meta.pop(key, None)
    else:
        meta[key] = value
    return meta


meta_keys = st.sampled_from(["algo", "env_id", "n_frames", "config"])
data_keys = st.sampled_from([*sorted(DATA), "not_an_entry"])


@QUICK
@given(st.lists(byte_damage, min_size=1, max_size=4))
def test_byte_damage_to_model_zip(edits: list[tuple[str, int, int]]) -> None:
    _load(_damage_bytes(edits), META)


@QUICK
@given(data_keys, json_values, st.booleans())
def test_edited_data_entries(key: str, value: Any, delete: bool) -> None:
    _load(_edit_data(key, value, delete), META)


@QUICK
@given(meta_keys, json_values, st.booleans())
def test_edited_agent_json(key: str, value: Any, delete: bool) -> None:
    _load(ZIP, _edit_meta(key, value, delete))


def _edit_rng(state: dict[str, Any], path: list[str], value: Any) -> Any:
    out = json.loads(json.dumps(state))
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


rng_paths = st.sampled_from(
    [["python"], ["python", "state"], ["python", "gauss_next"], ["python", "version"],
     ["numpy", "key"], ["numpy", "pos"], ["numpy", "has_gauss"], ["numpy", "gauss"],
     ["numpy", "bit_generator"], ["torch"]]
)  # fmt: skip


@QUICK
@given(rng_paths, json_values)
def test_edited_rng_state(path: list[str], value: Any) -> None:
    state = rng_state()
    try:
        set_rng_state(_edit_rng(state, path, value), source="state.json")
    except ValueError as exc:
        assert "state.json" in str(exc)
    finally:
        set_rng_state(state)


@pytest.mark.slow
@LONG
@given(st.lists(byte_damage, min_size=1, max_size=6))
def test_byte_damage_to_model_zip_long(edits: list[tuple[str, int, int]]) -> None:
    _load(_damage_bytes(edits), META)


@pytest.mark.slow
@LONG
@given(data_keys, json_values, st.booleans())
def test_edited_data_entries_long(key: str, value: Any, delete: bool) -> None:
    _load(_edit_data(key, value, delete), META)


@pytest.mark.slow
@LONG
@given(meta_keys, json_values, st.booleans())
def test_edited_agent_json_long(key: str, value: Any, delete: bool) -> None:
    _load(ZIP, _edit_meta(key, value, delete))
