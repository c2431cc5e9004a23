"""Fuzzing the files the package reads back.

Damaged or edited ``model.zip``, ``agent.json``, checkpoint state and replay buffers,
and hostile ones (zip headers with any flags, compression method and declared size,
JSON nested to any depth, any architecture and space shape, any names in
``pytorch_variables.pth``): loading either succeeds with a working agent or raises a
``ValueError`` (``CorruptFileError``) or ``FileNotFoundError``, never another exception,
and within a few seconds. The ``slow`` variants run many more examples
(``pytest -m slow tests/agents/test_fuzz_files.py``).
"""

from __future__ import annotations

import functools
import io
import json
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import hostile
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agents.checkpoints import _REPLAY_ARRAYS, rng_state, set_rng_state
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


#: Longest a load may take, warm (hostile files are refused in milliseconds).
SECONDS = 5.0


@functools.cache
def _warm() -> None:
    """Import what loading needs (SB3, torch) once, so that loads are timed alone."""
    load_agent(SHIPPED)


def _load(model: bytes, meta: Any) -> None:
    """Load from files holding ``model`` and ``meta`` (a string is written as is); check
    the outcome and that nothing was set on SB3's classes."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        (folder / "model.zip").write_bytes(model)
        (folder / "agent.json").write_text(meta if isinstance(meta, str) else json.dumps(meta))
        _warm()
        start = time.perf_counter()
        try:
            agent = load_agent(folder)
        except ALLOWED:
            return
        finally:
            assert time.perf_counter() - start < SECONDS
            assert "data" not in vars(ActorCriticPolicy)
        d_obs = agent.model.observation_space.shape[0]
        action = agent(np.zeros(d_obs, dtype=np.float32))
        assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)
        assert agent.model.policy.log_std.shape == (1,)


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


# ------------------------------------------------------------------- hostile files
header_edits = st.tuples(
    st.sampled_from(sorted(MEMBERS)),
    st.sampled_from(["flags", "method", "file_size"]),
    st.one_of(st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1)),
)


def _edit_headers(edits: list[tuple[str, str, int]]) -> bytes:
    raw = ZIP
    for name, field, value in edits:
        if field != "file_size":
            value &= 0xFFFF
        raw = hostile.patch_member(raw, name, **{field: value})
    return raw


def _nested(place: str, depth: int) -> tuple[bytes, Any]:
    deep = hostile.deep_json(depth)
    if place == "agent.json":
        return ZIP, deep
    if place == "agent.json config":
        return ZIP, json.dumps(META)[:-1] + f', "config2": {deep}}}'
    if place == "data":
        return _zip({**MEMBERS, "data": deep.encode()}), META
    text = json.dumps(DATA)[:-1] + f', "{place}": {deep}}}'
    return _zip({**MEMBERS, "data": text.encode()}), META


places = st.sampled_from(["agent.json", "agent.json config", "data", "policy_kwargs", "n_steps"])
depths = st.one_of(st.integers(90, 1100), st.integers(1100, 200_000))


def _with_arch(net_arch: Any, shape: Any) -> tuple[bytes, Any]:
    data = json.loads(json.dumps(DATA))
    meta = json.loads(json.dumps(META))
    if net_arch is not None:
        data["policy_kwargs"]["net_arch"] = net_arch
        meta["config"]["algo_kwargs"]["policy_kwargs"]["net_arch"] = net_arch
    if shape is not None:
        data["observation_space"].update(_shape=shape, low_repr="-inf", high_repr="inf")
    return _zip({**MEMBERS, "data": json.dumps(data).encode()}), meta


widths = st.integers(-2, 60_000)
net_archs = st.one_of(
    st.none(),
    st.lists(widths, max_size=4),
    st.fixed_dictionaries(
        {"pi": st.lists(widths, max_size=3), "vf": st.lists(widths, max_size=3)}
    ),
)
shapes = st.one_of(st.none(), st.lists(st.integers(-1, 10**7), min_size=1, max_size=3))


def _with_variables(names: list[str], shape: tuple[int, ...]) -> bytes:
    buf = io.BytesIO()
    torch.save({n: torch.zeros(shape) for n in names}, buf)
    return _zip({**MEMBERS, "pytorch_variables.pth": buf.getvalue()})


variable_names = st.lists(
    st.sampled_from(["policy.__class__", "policy.log_std", "log_ent_coef", "ent_coef_tensor",
                     "policy", "__class__", "num_timesteps", "policy.optimizer"])
    | st.text(max_size=12),
    min_size=1,
    max_size=3,
)  # fmt: skip
variable_shapes = st.sampled_from([(), (1,), (3,), (2, 2)])


@QUICK
@given(st.lists(header_edits, min_size=1, max_size=3))
def test_hostile_zip_headers(edits: list[tuple[str, str, int]]) -> None:
    _load(_edit_headers(edits), META)


@QUICK
@given(places, depths)
def test_deeply_nested_json(place: str, depth: int) -> None:
    _load(*_nested(place, depth))


@QUICK
@given(net_archs, shapes)
def test_any_architecture_and_space_shape(net_arch: Any, shape: Any) -> None:
    _load(*_with_arch(net_arch, shape))


@QUICK
@given(variable_names, variable_shapes)
def test_any_pytorch_variables(names: list[str], shape: tuple[int, ...]) -> None:
    _load(_with_variables(names, shape), META)


class _Env(gym.Env[Any, Any]):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)


@functools.cache
def _replay_files() -> tuple[Any, bytes]:
    """A SAC model with a buffer of 8 and its replay ``.npz``."""
    from stable_baselines3 import SAC

    from agents.checkpoints import save_replay_buffer

    model = SAC("MlpPolicy", _Env(), buffer_size=8, device="cpu")
    with tempfile.TemporaryDirectory() as d:
        save_replay_buffer(model, Path(d) / "replay.npz")
        raw = (Path(d) / "replay.npz").read_bytes()
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        assert sorted(zf.namelist()) == REPLAY_MEMBERS
    return model, raw


REPLAY_MEMBERS = sorted(f"{k}.npy" for k in (*_REPLAY_ARRAYS, "pos", "full"))


def _npy_header(shape: tuple[int, ...], descr: str) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        out, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return out.getvalue()


replay_edits = st.one_of(
    st.tuples(st.sampled_from(REPLAY_MEMBERS),
              st.sampled_from(["flags", "method", "file_size"]),
              st.integers(0, 2**32 - 1)),
    st.tuples(st.sampled_from(REPLAY_MEMBERS), st.just("header"),
              st.tuples(st.lists(st.integers(0, 2**40), max_size=3).map(tuple),
                        st.sampled_from(["<f4", "<f8", "|b1", "<i8", "|O", "<U3"]))),
    st.tuples(st.sampled_from(REPLAY_MEMBERS), st.just("cut"), st.integers(0, 200)),
)  # fmt: skip


def _edit_replay(edits: list[tuple[str, str, Any]]) -> bytes:
    raw = _replay_files()[1]
    for name, kind, value in edits:
        if kind in ("flags", "method"):
            raw = hostile.patch_member(raw, name, **{kind: value & 0xFFFF})
        elif kind == "file_size":
            raw = hostile.patch_member(raw, name, file_size=value)
        else:
            members = {m.name: m.payload for m in hostile.members_of(raw)}
            body = members[name]
            members[name] = _npy_header(*value) + body[128:] if kind == "header" else body[:value]
            raw = _zip(members)
    return raw


def _load_replay(raw: bytes) -> None:
    from agents.checkpoints import load_replay_buffer

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "replay.npz"
        path.write_bytes(raw)
        start = time.perf_counter()
        try:
            fill = load_replay_buffer(_replay_files()[0], path)
        except ALLOWED:
            return
        finally:
            assert time.perf_counter() - start < SECONDS
        fill()


@QUICK
@given(st.lists(replay_edits, min_size=1, max_size=3))
def test_hostile_replay_buffer(edits: list[tuple[str, str, Any]]) -> None:
    _load_replay(_edit_replay(edits))


def _read_state(text: str | bytes) -> None:
    from agents.io import read_json

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "state_8.json"
        path.write_bytes(text.encode() if isinstance(text, str) else text)
        try:
            read_json(path)
        except ValueError as exc:
            assert "state_8.json" in str(exc)


json_texts = st.one_of(
    st.binary(max_size=64),
    st.text(alphabet='[]{}":,0 ', max_size=64),
    st.tuples(st.sampled_from(["[", '{"a":', "[1,"]), st.integers(1, 100_000)).map(
        lambda t: t[0] * t[1]
    ),
    depths.map(hostile.deep_json),
)


@QUICK
@given(json_texts)
def test_hostile_json_files(text: str | bytes) -> None:
    _read_state(text)


# --------------------------------------------------------------------------- slow
@pytest.mark.slow
@LONG
@given(st.lists(header_edits, min_size=1, max_size=4))
def test_hostile_zip_headers_long(edits: list[tuple[str, str, int]]) -> None:
    _load(_edit_headers(edits), META)


@pytest.mark.slow
@LONG
@given(places, depths)
def test_deeply_nested_json_long(place: str, depth: int) -> None:
    _load(*_nested(place, depth))


@pytest.mark.slow
@LONG
@given(net_archs, shapes)
def test_any_architecture_and_space_shape_long(net_arch: Any, shape: Any) -> None:
    _load(*_with_arch(net_arch, shape))


@pytest.mark.slow
@LONG
@given(variable_names, variable_shapes)
def test_any_pytorch_variables_long(names: list[str], shape: tuple[int, ...]) -> None:
    _load(_with_variables(names, shape), META)


@pytest.mark.slow
@LONG
@given(st.lists(replay_edits, min_size=1, max_size=4))
def test_hostile_replay_buffer_long(edits: list[tuple[str, str, Any]]) -> None:
    _load_replay(_edit_replay(edits))


@pytest.mark.slow
@LONG
@given(json_texts)
def test_hostile_json_files_long(text: str | bytes) -> None:
    _read_state(text)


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
