"""Loading a shipped, trained or checkpointed artifact runs no code from the file, and a
damaged or mislabelled one gives a clear error naming the file.
"""

from __future__ import annotations

import base64
import io
import json
import os
import pickle
import re
import shutil
import time
import tracemalloc
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import hostile
import numpy as np
import pytest
import torch

from agents.envs import TORQUE_ESTIMATOR, policy_env_id
from agents.io import CorruptFileError
from agents.training import load_agent, train

PRETRAINED = Path(__file__).resolve().parents[2] / "agents" / "pretrained"
TINY = {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "checkpoint_freq": 128,
        "eval_freq": 10**9, "env_kwargs": {"horizon": 1.0}}  # fmt: skip


class _Payload:
    """Unpickling it runs ``command`` in a shell (the attack a safe loader must refuse)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (os.system, (self.command,))


def _payload(marker: Path) -> bytes:
    return pickle.dumps(_Payload(f"touch {marker}"))


def _agent_copy(tmp_path: Path, name: str = "ppo-observer") -> Path:
    folder = tmp_path / name
    shutil.copytree(PRETRAINED / name, folder)
    return folder


def _rewrite_zip(path: Path, edit: Callable[[dict[str, Any]], Any]) -> None:
    """Rewrite the ``data`` member of an SB3 zip with ``edit(data)`` (in place)."""
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    data = json.loads(members["data"])
    out = edit(data)
    members["data"] = out if isinstance(out, bytes) else json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)


def _set_meta(folder: Path, **changes: Any) -> None:
    meta = json.loads((folder / "agent.json").read_text())
    meta.update(changes)
    (folder / "agent.json").write_text(json.dumps(meta))


# ------------------------------------------------------------------ item 1: no code
@pytest.mark.parametrize(
    "entry", ["policy_class", "observation_space", "clip_range", "ep_info_buffer", "_last_obs"]
)
def test_malicious_blob_in_model_zip_runs_nothing(tmp_path: Path, entry: str) -> None:
    folder = _agent_copy(tmp_path)
    marker = tmp_path / "MARKER"
    blob = base64.b64encode(_payload(marker)).decode()
    _rewrite_zip(folder / "model.zip", lambda d: d[entry].__setitem__(":serialized:", blob))
    with pytest.raises(CorruptFileError, match=r"model\.zip.*run code"):
        load_agent(folder)
    assert not marker.exists()


def test_extra_pickled_entry_is_refused(tmp_path: Path) -> None:
    folder = _agent_copy(tmp_path)
    marker = tmp_path / "MARKER"
    evil = {":type:": "<class 'int'>", ":serialized:": base64.b64encode(_payload(marker)).decode()}
    _rewrite_zip(folder / "model.zip", lambda d: d.__setitem__("verbose_hook", evil))
    with pytest.raises(CorruptFileError, match=r"model\.zip"):
        load_agent(folder)
    assert not marker.exists()
    # a harmless blob under a key the algorithm does not have: refused too
    harmless = {
        ":type:": "<class 'int'>",
        ":serialized:": base64.b64encode(pickle.dumps(3)).decode(),
    }
    _agent = _agent_copy(tmp_path / "b")
    _rewrite_zip(_agent / "model.zip", lambda d: d.__setitem__("verbose_hook", harmless))
    with pytest.raises(CorruptFileError, match="unknown: \\['verbose_hook'\\]"):
        load_agent(_agent)


def _policy_mean_action(zip_path: Path, obs: np.ndarray) -> np.ndarray:
    """Independent reference: the MLP written out with the weights (weights_only)."""
    with zipfile.ZipFile(zip_path) as zf:
        w = torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=True)
    x = torch.as_tensor(obs)
    for i in (0, 2):
        x = torch.tanh(
            torch.nn.functional.linear(
                x,
                w[f"mlp_extractor.policy_net.{i}.weight"],
                w[f"mlp_extractor.policy_net.{i}.bias"],
            )
        )
    mean = torch.nn.functional.linear(x, w["action_net.weight"], w["action_net.bias"])
    return np.clip(mean.detach().numpy(), -1.0, 1.0)


#: The shipped agents: name -> (policy env alias, the estimator in their loop).
SHIPPED = {
    "ppo-observer": ("observer", {}),
    "ppo-observer-integral": ("observer-integral", {}),
    "ppo-encoders-integral": ("observer-cond-integral", {"estimator": "encoder"}),
    "ppo-robust-cond-integral": ("observer-cond-integral", {"estimator": "encoder"}),
    "ppo-robust": ("observer-residual", TORQUE_ESTIMATOR),
}


def test_every_shipped_agent_is_checked_here() -> None:
    from agents import list_pretrained

    assert sorted(SHIPPED) == list_pretrained()


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_agents_load_by_name_and_act_as_their_weights(name: str) -> None:
    from agents import list_pretrained

    assert name in list_pretrained()
    agent = load_agent(name)
    alias, estimator = SHIPPED[name]
    assert agent.env_id == policy_env_id(alias)
    assert agent.observer_kwargs == estimator
    assert agent.meta["env_id"] == agent.env_id and agent.meta["algo"] == "ppo"
    d = agent.model.observation_space.shape[0]
    obs = np.random.default_rng(0).normal(size=(256, d)).astype(np.float32)
    ref = _policy_mean_action(PRETRAINED / name / "model.zip", obs)
    np.testing.assert_allclose(agent(obs), ref, rtol=0, atol=1e-6)
    # SB3's predict signature on the agent itself
    action, state = agent.predict(obs, deterministic=True)
    assert state is None and np.array_equal(action, agent(obs))
    assert agent.predict(obs[0], None, None, True)[0].shape == (1,)
    # same model by path, and by name given as a Path (as the command line passes it)
    for other in (load_agent(PRETRAINED / name), load_agent(Path(name))):
        assert np.array_equal(other(obs), agent(obs))


def test_unknown_name_lists_the_shipped_agents() -> None:
    with pytest.raises(FileNotFoundError, match="ppo-observer-integral"):
        load_agent("ppo-observer-typo")


# ------------------------------------------------------- item 6: the right errors
def _sac_zip(path: Path) -> None:
    from stable_baselines3 import SAC

    class _Env(gym.Env[Any, Any]):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (5,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    SAC("MlpPolicy", _Env(), buffer_size=1, device="cpu").save(path)


def _truncate(folder: Path) -> None:
    raw = (folder / "model.zip").read_bytes()
    (folder / "model.zip").write_bytes(raw[: len(raw) // 2])


def _sac_with_ppo_meta(folder: Path) -> None:
    _sac_zip(folder / "model.zip")


def _other_net_arch(folder: Path) -> None:
    meta = json.loads((folder / "agent.json").read_text())
    meta["config"]["algo_kwargs"]["policy_kwargs"]["net_arch"] = [32, 32]
    (folder / "agent.json").write_text(json.dumps(meta))


def _data_not_json(folder: Path) -> None:
    _rewrite_zip(folder / "model.zip", lambda d: b"{not json")


DAMAGE: dict[str, tuple[Callable[[Path], None], type[Exception], str]] = {
    "truncated zip": (_truncate, CorruptFileError, r"model\.zip"),
    "PPO labelled sac": (lambda f: _set_meta(f, algo="sac"), CorruptFileError, "SAC"),
    "PPO labelled a2c": (lambda f: _set_meta(f, algo="a2c"), CorruptFileError, "n_epochs"),
    "SAC with PPO agent.json": (_sac_with_ppo_meta, CorruptFileError, "SACPolicy"),
    "data not JSON": (_data_not_json, CorruptFileError, r"model\.zip.*not valid JSON"),
    "agent.json net_arch differs": (_other_net_arch, CorruptFileError, r"\['net_arch'\] differ"),
    "n_frames eight": (
        lambda f: _set_meta(f, n_frames="eight"), ValueError, r"agent\.json.*n_frames"
    ),
    "unknown algo": (lambda f: _set_meta(f, algo="dqn"), ValueError, r"agent\.json.*dqn"),
    "unknown env_id": (
        lambda f: _set_meta(f, env_id="pixels"), ValueError, r"agent\.json.*env_id.*pixels"
    ),
    "agent.json a list": (
        lambda f: (f / "agent.json").write_text("[1, 2]"), CorruptFileError, r"agent\.json"
    ),
}  # fmt: skip


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_or_mislabelled_agent_gives_a_clear_error(tmp_path: Path, damage: str) -> None:
    folder = _agent_copy(tmp_path)
    edit, exc, match = DAMAGE[damage]
    edit(folder)
    with pytest.raises(exc, match=match) as info:
        load_agent(folder)
    assert str(folder) in str(info.value)


# ------------------------------------------------------------------- checkpoints
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "ppo"
    train("ppo", "state", out, n_timesteps=256, overrides=TINY,
          evaluate_during_training=False, tensorboard=False)  # fmt: skip
    return out


def _copy_run(run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(run, out)
    return out


def test_malicious_rng_file_runs_nothing(tiny_run: Path, tmp_path: Path) -> None:
    out = _copy_run(tiny_run, tmp_path)
    marker = tmp_path / "MARKER"
    ckpts = out / "checkpoints"
    latest = json.loads((ckpts / "latest.json").read_text())
    for zf in ckpts.glob("model_*.zip"):
        n = zf.stem.split("_")[1]
        (ckpts / f"rng_{n}.pkl").write_bytes(_payload(marker))  # the old format's file
        (ckpts / f"state_{n}.json").write_bytes(_payload(marker))
    (ckpts / "latest.json").write_text(json.dumps({**latest, "rng": f"rng_{latest['step']}.pkl"}))
    with pytest.warns(UserWarning), pytest.raises(CorruptFileError, match=r"state_\d+\.json"):
        train("ppo", "state", out, n_timesteps=512, overrides=TINY, resume=True,
              evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert not marker.exists()
    # only the old pickle is there: refused, with the reason
    for st in ckpts.glob("state_*.json"):
        st.unlink()
    with pytest.warns(UserWarning), pytest.raises(CorruptFileError, match="is a pickle"):
        train("ppo", "state", out, n_timesteps=512, overrides=TINY, resume=True,
              evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert not marker.exists()


def test_malicious_replay_buffer_runs_nothing(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    from agents.checkpoints import load_replay_buffer, save_replay_buffer

    class _Env(gym.Env[Any, Any]):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    model = SAC("MlpPolicy", _Env(), buffer_size=8, device="cpu")
    model.replay_buffer.observations[:] = 1.5
    model.replay_buffer.pos = 3
    good = tmp_path / "replay.npz"
    save_replay_buffer(model, good)
    fresh = SAC("MlpPolicy", _Env(), buffer_size=8, device="cpu")
    load_replay_buffer(fresh, good)()
    assert fresh.replay_buffer.pos == 3 and np.all(fresh.replay_buffer.observations == 1.5)
    marker = tmp_path / "MARKER"
    evil = tmp_path / "evil.npz"
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    obj = np.empty(1, dtype=object)
    obj[0] = _Payload(f"touch {marker}")
    np.savez(evil, **{**arrays, "observations": obj})
    with pytest.raises(CorruptFileError, match=r"evil\.npz"):
        load_replay_buffer(fresh, evil)
    assert not marker.exists()
    np.savez(evil, **{**arrays, "pos": np.int64(99)})
    with pytest.raises(CorruptFileError, match="pos"):
        load_replay_buffer(fresh, evil)
    assert fresh.replay_buffer.pos == 3  # unchanged by the refused files


def test_rng_state_roundtrips_as_json_and_rejects_bad_states() -> None:
    import random

    from agents.checkpoints import rng_state, set_rng_state

    state = json.loads(json.dumps(rng_state()))
    draws = (random.random(), np.random.random(), torch.rand(1).item())  # noqa: NPY002
    set_rng_state(state)
    assert (random.random(), np.random.random(), torch.rand(1).item()) == draws  # noqa: NPY002
    bad = [
        {**state, "python": {**state["python"], "state": state["python"]["state"][:-1]}},
        {**state, "numpy": {**state["numpy"], "key": [True] * 624}},
        {**state, "numpy": {**state["numpy"], "pos": 700}},
        {**state, "torch": "not base64!"},
        {**state, "torch": base64.b64encode(b"\0" * 10).decode()},
        {"python": None},
        [1, 2, 3],
    ]
    before = (random.getstate(), torch.get_rng_state())
    for b in bad:
        with pytest.raises(CorruptFileError, match=r"state\.json"):
            set_rng_state(b, source="state.json")
    assert random.getstate() == before[0] and torch.equal(torch.get_rng_state(), before[1])


def test_stale_temporaries_removed_and_corrupt_pointer_falls_back(
    tiny_run: Path, tmp_path: Path
) -> None:
    out = _copy_run(tiny_run, tmp_path)
    ckpts = out / "checkpoints"
    stale = [ckpts / ".model_384.zip.k2j3h4.tmp", ckpts / ".latest.json.x8d.tmp",
             out / ".config.json.a1b2.tmp"]  # fmt: skip
    for s in stale:
        s.write_bytes(b"half a file")
    (ckpts / "latest.json").write_text('{"step": 2')  # damaged pointer
    with pytest.warns(UserWarning, match=r"latest\.json"):
        res = train("ppo", "state", out, n_timesteps=384, overrides=TINY, resume=True,
                    evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert res.resumed_from == 256 and res.num_timesteps >= 384
    assert not any(s.exists() for s in stale)
    kept = sorted(p.name for p in ckpts.iterdir())
    assert kept == ["latest.json", "model_256.zip", "model_384.zip", "state_256.json",
                    "state_384.json"]  # fmt: skip


# --------------------------------------------------- size limits and hostile structure
def _members(path: Path) -> dict[str, hostile.Member]:
    return {m.name: m for m in hostile.members_of(path.read_bytes())}


def _write_members(path: Path, members: dict[str, hostile.Member]) -> None:
    path.write_bytes(hostile.write_zip(list(members.values())))


def _data(path: Path) -> dict[str, Any]:
    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("data"))


def _set_data(folder: Path, data: dict[str, Any]) -> None:
    members = _members(folder / "model.zip")
    members["data"] = hostile.Member.stored("data", json.dumps(data).encode())
    _write_members(folder / "model.zip", members)


def _padded_data(folder: Path) -> None:
    """A 1 GiB ``data`` member (valid JSON, then spaces) in a zip of about 1.2 MB."""
    members = _members(folder / "model.zip")
    head = members["data"].payload
    members["data"] = hostile.repeated_member("data", head, b" " * 2**20, 1024)
    _write_members(folder / "model.zip", members)


def _net_arch(width: int) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        data = _data(folder / "model.zip")
        data["policy_kwargs"]["net_arch"] = [width, width]
        _set_data(folder, data)
        meta = json.loads((folder / "agent.json").read_text())
        meta["config"]["algo_kwargs"]["policy_kwargs"]["net_arch"] = [width, width]
        (folder / "agent.json").write_text(json.dumps(meta))

    return edit


def _obs_shape(shape: list[int]) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        data = _data(folder / "model.zip")
        data["observation_space"].update(_shape=shape, low_repr="-inf", high_repr="inf")
        _set_data(folder, data)

    return edit


def _data_entry(key: str, value: Any) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        data = _data(folder / "model.zip")
        data[key] = value
        _set_data(folder, data)

    return edit


def _torch_variable(name: str) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        buf = io.BytesIO()
        torch.save({name: torch.zeros(3)}, buf)
        members = _members(folder / "model.zip")
        members["pytorch_variables.pth"] = hostile.Member.stored(
            "pytorch_variables.pth", buf.getvalue()
        )
        _write_members(folder / "model.zip", members)

    return edit


def _deep_data(folder: Path) -> None:
    members = _members(folder / "model.zip")
    members["data"] = hostile.Member.stored("data", hostile.deep_json(100_000).encode())
    _write_members(folder / "model.zip", members)


def _patched(member: str, **fields: int) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        z = folder / "model.zip"
        z.write_bytes(hostile.patch_member(z.read_bytes(), member, **fields))

    return edit


def _extra_state_dict(folder: Path) -> None:
    members = _members(folder / "model.zip")
    policy = members["policy.pth"]
    name = "policy.__class__.pth"
    members[name] = hostile.Member(name, policy.payload, policy.crc, policy.file_size)
    _write_members(folder / "model.zip", members)


def _deflated_inside(folder: Path) -> None:
    """``policy.optimizer.pth`` with its torch records deflated (torch inflates them to
    whatever size they declare)."""
    members = _members(folder / "model.zip")
    inner = [hostile.Member.deflated(m.name, m.payload)
             for m in hostile.members_of(members["policy.optimizer.pth"].payload)]  # fmt: skip
    members["policy.optimizer.pth"] = hostile.Member.stored(
        "policy.optimizer.pth", hostile.write_zip(inner)
    )
    _write_members(folder / "model.zip", members)


def _deep_agent_json(folder: Path) -> None:
    (folder / "agent.json").write_text(hostile.deep_json(100_000))


HOSTILE: dict[str, tuple[Callable[[Path], None], str]] = {
    "data padded to 1 GiB": (_padded_data, r"member 'data' is 1073\d+ bytes uncompressed"),
    "net_arch 12000x12000": (_net_arch(12000), "does not match the stored weights"),
    "net_arch 1000x1000": (_net_arch(1000), "does not match the stored weights"),
    "observations 10^6 x 10^6": (_obs_shape([10**6, 10**6]), "refused before allocating"),
    "observations 200 x 200": (_obs_shape([200, 200]), "refused before allocating"),
    "rollout of 10^11 steps": (_data_entry("n_steps", 10**11), "rollout buffer of"),
    "variable policy.__class__": (_torch_variable("policy.__class__"), r"sets \['policy\.__c"),
    "variable policy.log_std": (_torch_variable("policy.log_std"), r"sets \['policy\.log_std"),
    "state dict policy.__class__": (_extra_state_dict, r"unexpected members \['policy\.__cl"),
    "data nested 10^5 deep": (_deep_data, "member 'data' nests JSON .* more than 100 deep"),
    "agent.json nested 10^5 deep": (_deep_agent_json, r"agent\.json nests JSON"),
    "data encrypted": (_patched("data", flags=0x1), "member 'data' is encrypted"),
    "policy.pth encrypted": (_patched("policy.pth", flags=0x1), "'policy.pth' is encrypted"),
    "optimizer records deflated": (_deflated_inside, r"optimizer\.pth: the member .* method 8"),
    "data method 99": (_patched("data", method=99), "'data' uses compression method 99"),
    "policy.pth method 99": (_patched("policy.pth", method=99), "compression method 99"),
}  # fmt: skip


@pytest.fixture(scope="module")
def warm() -> None:
    """Import everything loading needs (SB3, torch): the timings below are of the load."""
    load_agent(PRETRAINED / "ppo-observer")


def _refused_at_once(load: Callable[[], Any], match: str, seconds: float = 1.0) -> None:
    """``load()`` raises CorruptFileError matching ``match`` within ``seconds``, having
    allocated less than 32 MB (Python and numpy allocations, by tracemalloc)."""
    tracemalloc.start()
    try:
        start = time.perf_counter()
        with pytest.raises(CorruptFileError, match=match):
            load()
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert elapsed < seconds, f"refused after {elapsed:.2f} s"
    assert peak < 32 * 2**20, f"{peak / 2**20:.0f} MiB allocated before refusing"


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_model_files_are_refused_at_once(warm: None, tmp_path: Path, case: str) -> None:
    from stable_baselines3.common.policies import ActorCriticPolicy

    folder = _agent_copy(tmp_path)
    edit, match = HOSTILE[case]
    edit(folder)
    _refused_at_once(lambda: load_agent(folder), rf"{folder}.*{match}")
    assert "data" not in vars(ActorCriticPolicy)  # nothing was set on SB3's classes


def test_sb3_saves_only_the_allowed_members_and_they_load(tmp_path: Path) -> None:
    """:data:`STATE_DICTS` and :data:`TORCH_VARIABLES` are what SB3 saves (every algorithm;
    SAC with a learned and a fixed entropy coefficient), and such files load."""
    from stable_baselines3 import A2C, PPO, SAC, TD3

    from agents.safe_load import STATE_DICTS, TORCH_VARIABLES, load_sb3_model

    class _Env(gym.Env[Any, Any]):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    models = {
        "ppo": PPO("MlpPolicy", _Env(), device="cpu", n_steps=4, batch_size=4),
        "a2c": A2C("MlpPolicy", _Env(), device="cpu", n_steps=4),
        "sac": SAC("MlpPolicy", _Env(), device="cpu", buffer_size=1),
        "sac-fixed": SAC("MlpPolicy", _Env(), device="cpu", buffer_size=1, ent_coef=0.2),
        "td3": TD3("MlpPolicy", _Env(), device="cpu", buffer_size=1),
    }
    obs = np.random.default_rng(1).normal(size=(5, 3)).astype(np.float32)
    for name, model in models.items():
        algo = name.split("-")[0]
        dicts, variables = model._get_torch_save_params()
        assert set(dicts) <= set(STATE_DICTS[algo]) and set(variables) <= set(
            TORCH_VARIABLES[algo]
        )
        model.save(tmp_path / f"{name}.zip")
        loaded = load_sb3_model(tmp_path / f"{name}.zip", algo)
        for v in variables:
            assert torch.equal(getattr(loaded, v), getattr(model, v))
        expected = model.predict(obs, deterministic=True)[0]
        assert np.array_equal(loaded.predict(obs, deterministic=True)[0], expected)


def _sac_buffer_model(buffer_size: int = 8) -> Any:
    from stable_baselines3 import SAC

    class _Env(gym.Env[Any, Any]):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    return SAC("MlpPolicy", _Env(), buffer_size=buffer_size, device="cpu")


def _npy(shape: tuple[int, ...], dtype: str = "<f4") -> bytes:
    out = io.BytesIO()
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(out, header)
    return out.getvalue()


def _replay_bomb(good: Path, evil: Path) -> None:
    """``observations`` declaring 1.1 GB of float32 zeros, in a file of about 1 MB."""
    members = _members(good)
    members["observations.npy"] = hostile.repeated_member(
        "observations.npy", _npy((2**28 + 2**25, 1, 1)), bytes(2**20), 1152
    )
    _write_members(evil, members)


def _replay_patched(member: str, **fields: int) -> Callable[[Path, Path], None]:
    def edit(good: Path, evil: Path) -> None:
        evil.write_bytes(hostile.patch_member(good.read_bytes(), member, **fields))

    return edit


def _replay_other_shape(good: Path, evil: Path) -> None:
    rewards = hostile.Member.stored("rewards.npy", _npy((9, 1)) + bytes(36))
    _write_members(evil, {**_members(good), "rewards.npy": rewards})


REPLAY: dict[str, tuple[Callable[[Path, Path], None], str]] = {
    "1.1 GB observations": (_replay_bomb, r"observations\.npy' is 1207\d+ bytes uncompressed"),
    "encrypted member": (_replay_patched("actions.npy", flags=1), "'actions.npy' is encrypted"),
    "method 99": (_replay_patched("pos.npy", method=99), "'pos.npy' uses compression method 99"),
    "header of another shape": (
        _replay_other_shape,
        r"rewards is float32\[9, 1\], the model's buffer float32\[8, 1\]",
    ),
}


@pytest.mark.parametrize("case", sorted(REPLAY))
def test_hostile_replay_buffers_are_refused_before_reading(
    warm: None, tmp_path: Path, case: str
) -> None:
    from agents.checkpoints import load_replay_buffer, save_replay_buffer

    model = _sac_buffer_model()
    good, evil = tmp_path / "replay.npz", tmp_path / "evil.npz"
    save_replay_buffer(model, good)
    edit, match = REPLAY[case]
    edit(good, evil)
    _refused_at_once(lambda: load_replay_buffer(model, evil), rf"evil\.npz.*{match}")
    load_replay_buffer(model, good)()  # the intact file still loads


def _newest(ckpts: Path) -> int:
    return int(json.loads((ckpts / "latest.json").read_text())["step"])


def _deep_state(ckpts: Path) -> str:
    n = _newest(ckpts)
    (ckpts / f"state_{n}.json").write_text(hostile.deep_json(100_000))
    return f"state_{n}.json"


def _model_member(member: str, **fields: int) -> Callable[[Path], str]:
    def edit(ckpts: Path) -> str:
        z = ckpts / f"model_{_newest(ckpts)}.zip"
        z.write_bytes(hostile.patch_member(z.read_bytes(), member, **fields))
        return z.name

    return edit


def _padded_checkpoint(ckpts: Path) -> str:
    z = ckpts / f"model_{_newest(ckpts)}.zip"
    members = _members(z)
    members["data"] = hostile.repeated_member("data", members["data"].payload, b" " * 2**20, 64)
    _write_members(z, members)
    return z.name


RESUME: dict[str, Callable[[Path], str]] = {
    "state nested 10^5 deep": _deep_state,
    "model data encrypted": _model_member("data", flags=0x1),
    "model policy.pth method 99": _model_member("policy.pth", method=99),
    "model data padded to 64 MiB": _padded_checkpoint,
}


@pytest.mark.parametrize("case", sorted(RESUME))
def test_resume_falls_back_past_a_hostile_checkpoint(
    tiny_run: Path, tmp_path: Path, case: str
) -> None:
    out = _copy_run(tiny_run, tmp_path)
    ckpts = out / "checkpoints"
    newest = _newest(ckpts)
    victim = RESUME[case](ckpts)
    with pytest.warns(UserWarning, match=rf"step {newest} is unusable.*{re.escape(victim)}"):
        res = train("ppo", "state", out, n_timesteps=newest + 128, overrides=TINY, resume=True,
                    evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert res.resumed_from is not None and res.resumed_from < newest


def test_resume_reads_a_deep_latest_json_as_damaged(tiny_run: Path, tmp_path: Path) -> None:
    out = _copy_run(tiny_run, tmp_path)
    ckpts = out / "checkpoints"
    newest = _newest(ckpts)
    (ckpts / "latest.json").write_text(hostile.deep_json(100_000))
    with pytest.warns(UserWarning, match=r"latest\.json nests JSON"):
        res = train("ppo", "state", out, n_timesteps=newest + 128, overrides=TINY, resume=True,
                    evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert res.resumed_from == newest  # the newest model_<n>.zip, found without the pointer


SAC_TINY = {"learning_starts": 64, "batch_size": 32, "train_freq": 4, "gradient_steps": 1,
            "buffer_size": 2000, "checkpoint_freq": 128, "eval_freq": 10**9,
            "env_kwargs": {"horizon": 1.0}}  # fmt: skip


@pytest.fixture(scope="module")
def tiny_sac_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sac") / "sac"
    train("sac", "state", out, n_timesteps=256, overrides=SAC_TINY,
          evaluate_during_training=False, tensorboard=False)  # fmt: skip
    return out


@pytest.mark.parametrize("case", ["1.1 GB observations", "encrypted member"])
def test_sac_resume_falls_back_past_a_hostile_replay_buffer(
    tiny_sac_run: Path, tmp_path: Path, case: str
) -> None:
    out = _copy_run(tiny_sac_run, tmp_path)
    ckpts = out / "checkpoints"
    newest = _newest(ckpts)
    replay = ckpts / f"replay_{newest}.npz"
    shutil.copy(replay, tmp_path / "good.npz")
    REPLAY[case][0](tmp_path / "good.npz", replay)
    with pytest.warns(UserWarning, match=rf"step {newest} is unusable.*replay_{newest}\.npz"):
        res = train("sac", "state", out, n_timesteps=newest + 64, overrides=SAC_TINY,
                    resume=True, evaluate_during_training=False, tensorboard=False)  # fmt: skip
    assert res.resumed_from is not None and res.resumed_from < newest
