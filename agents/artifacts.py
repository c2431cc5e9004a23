"""Trained agents as folders: ``model.zip`` (SB3) plus ``agent.json`` (what it observes).

:func:`load_agent` accepts a run folder, an agent folder, a ``model.zip`` or the name of
a shipped agent (:func:`list_pretrained`). Loading runs no code from the files: the
model goes through :func:`agents.safe_load.load_sb3_model` (no unpickling; weights with
``torch.load(weights_only=True)``) and ``agent.json`` is validated JSON.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.envs import POLICY_ENVS, alias_of, policy_env_id
from agents.io import CorruptFileError, atomic_path, atomic_write_json, read_json
from agents.safe_load import ALGOS, load_sb3_model

__all__ = ["Agent", "list_pretrained", "load_agent", "pretrained_path"]

#: Folder of the shipped agents inside the ``agents`` package.
PRETRAINED_DIR = "pretrained"


@dataclass
class Agent:
    """A trained SB3 model with what the harness needs to run it.

    Callable ``obs -> action`` (deterministic), with ``env_id`` (the registered policy
    env id, :data:`agents.envs.POLICY_ENVS`) and ``n_frames`` telling
    :func:`agents.evaluate` which observation to build.
    """

    model: Any
    env_id: str
    n_frames: int = 8
    meta: dict[str, Any] = field(default_factory=dict)
    #: whether the policy acts around the set-point's steady-state input
    #: (:class:`agents.envs.features.SetpointFeedforward`); ``agent.json``'s
    #: ``feedforward``, ``False`` where it has none
    feedforward: bool = False

    @property
    def name(self) -> str:
        """Display name: the algorithm and the policy env's alias, e.g. ``PPO (observer)``."""
        return f"{type(self.model).__name__} ({alias_of(self.env_id)})"

    @property
    def __name__(self) -> str:  # used by agents.policies.as_policy for labels
        return self.name

    def predict(
        self,
        observation: NDArray[Any],
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[Any], tuple[NDArray[Any], ...] | None]:
        """The model's action (and next hidden state), with SB3's ``predict`` signature
        and defaults: ``action, state = agent.predict(obs, deterministic=True)``."""
        return self.model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )

    def __call__(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        """Deterministic action of the model."""
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)

    def actor(self) -> Callable[[NDArray[Any]], NDArray[np.float32]]:
        """A fast ``obs -> action`` of the model's current weights (deterministic).

        The numpy actor of :func:`agents.actors.numpy_actor` where the architecture has
        one (checked against ``predict`` when built), else ``self``. Build it again after
        training changes the weights; the harness builds one per evaluation.
        """
        from agents.actors import numpy_actor

        fast = numpy_actor(self.model)
        return fast if fast is not None else self

    def save(self, path: str | Path) -> Path:
        """Save ``model.zip`` and ``agent.json`` to the folder ``path`` (atomically)."""
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_path(folder / "model.zip") as tmp:
            self.model.save(tmp)
        atomic_write_json(
            folder / "agent.json",
            {
                **self.meta,
                "env_id": self.env_id,
                "n_frames": self.n_frames,
                "feedforward": self.feedforward,
            },
        )
        return folder / "model.zip"


def _pretrained_root() -> Path:
    return Path(str(resources.files("agents") / PRETRAINED_DIR))


def list_pretrained() -> list[str]:
    """Names of the shipped agents, for :func:`load_agent` (e.g. ``"ppo-observer-integral"``)."""
    root = _pretrained_root()
    if not root.is_dir():
        return []
    return sorted(
        p.name
        for p in root.iterdir()
        if (p / "model.zip").is_file() and (p / "agent.json").is_file()
    )


def pretrained_path(name: str) -> Path:
    """Folder of the shipped agent ``name``.

    Raises
    ------
    ValueError
        If no shipped agent has that name (the message lists them).
    """
    names = list_pretrained()
    if name not in names:
        raise ValueError(f"no shipped agent {name!r}; shipped: {names}")
    return _pretrained_root() / name


def _validated_meta(meta_path: Path) -> tuple[dict[str, Any], str, str, int, dict[str, Any]]:
    """``agent.json`` as (meta, algo, env_id, n_frames, algo kwargs); errors name the file."""
    meta = read_json(meta_path)
    if not isinstance(meta, dict):
        raise CorruptFileError(f"{meta_path} holds a JSON {type(meta).__name__}, not an object")
    algo = meta.get("algo")
    if not isinstance(algo, str) or algo.lower() not in ALGOS:
        raise ValueError(f"{meta_path}: algo {algo!r} is not one of {ALGOS}")
    raw_id = meta.get("env_id")
    try:
        if not isinstance(raw_id, str):
            raise ValueError(raw_id)
        env_id = policy_env_id(raw_id)
    except ValueError:
        raise ValueError(
            f"{meta_path}: env_id {raw_id!r} is not one of {list(POLICY_ENVS)}"
        ) from None
    n_frames = meta.get("n_frames", 8)
    if type(n_frames) is not int or n_frames < 1:
        raise ValueError(f"{meta_path}: n_frames {n_frames!r} is not a positive integer")
    config = meta.get("config", {})
    if not isinstance(config, dict):
        raise ValueError(f"{meta_path}: config is a {type(config).__name__}, not an object")
    kwargs = config.get("algo_kwargs", {})
    if not isinstance(kwargs, dict):
        raise ValueError(f"{meta_path}: config.algo_kwargs is not an object")
    if "policy" in config:
        kwargs = {**kwargs, "policy": config["policy"]}
    return meta, algo.lower(), env_id, n_frames, kwargs


def load_agent(path: str | Path, device: str = "cpu") -> Agent:
    """Load an agent saved by :func:`agents.train` / :meth:`Agent.save`, or a shipped one.

    Loading executes no code from the files (see :mod:`agents.safe_load`).

    Parameters
    ----------
    path : path or str
        A run folder (loads ``final/``), an agent folder (with ``model.zip`` and
        ``agent.json``), the ``model.zip`` itself (``agent.json`` beside it), or the name
        of a shipped agent (:func:`list_pretrained`) where no such path exists.
    device : str
        Torch device.

    Raises
    ------
    FileNotFoundError
        If nothing loadable is there (the message lists the shipped names).
    CorruptFileError
        If the zip or the JSON is damaged, the zip holds another algorithm than
        ``agent.json`` says, or it could only be loaded by running code.
    ValueError
        If ``path`` is neither a path nor a name, ``device`` is not a string, or
        ``agent.json`` names an unknown algorithm or policy env (``env_id``), or a bad
        ``n_frames``.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(
            f"load_agent: path must be a path or the name of a shipped agent, got {path!r}"
        )
    if not isinstance(device, str):
        raise ValueError(f"load_agent: device must be a string such as 'cpu', got {device!r}")
    p = Path(path)
    if not p.exists() and len(p.parts) == 1 and p.name in list_pretrained():
        p = pretrained_path(p.name)
    if p.is_dir() and (p / "final").is_dir() and not (p / "model.zip").exists():
        p = p / "final"
    model_path = p if p.suffix == ".zip" else p / "model.zip"
    meta_path = model_path.parent / "agent.json"
    if not model_path.is_file():
        raise FileNotFoundError(
            f"no agent at {path!s} (no {model_path}); shipped agents: {list_pretrained()}"
        )
    if not meta_path.is_file():
        raise FileNotFoundError(f"no agent.json beside {model_path}")
    meta, algo, env_id, n_frames, kwargs = _validated_meta(meta_path)
    feedforward = meta.get("feedforward", False)
    if not isinstance(feedforward, bool):
        raise ValueError(f"{meta_path}: feedforward {feedforward!r} is not true or false")
    model = load_sb3_model(model_path, algo, algo_kwargs=kwargs, device=device)
    return Agent(model, env_id, n_frames, dict(meta), feedforward)
