"""Trained agents as folders: ``model.zip`` (SB3) plus ``agent.json`` (what it observes).

:func:`load_agent` accepts a run folder of :func:`agents.train`, an agent folder, a
``model.zip``, the name of a shipped agent (:func:`list_pretrained`), an RL-Zoo run
folder (:mod:`agents.zoo_runs`) or a bare SB3 zip. Loading runs no code from the files:
the model goes through :func:`agents.safe_load.load_sb3_model` (no unpickling; weights
with ``torch.load(weights_only=True)``), ``agent.json`` is validated JSON and RL-Zoo's
YAML files are read by :func:`agents.zoo_runs.read_zoo_yaml`.

What the agent observes (its policy env id, the *variant*, and ``n_frames``) comes from
``agent.json``, from the RL-Zoo run's ``args.yml``/``config.yml``, or, for a bare zip,
from its file name (RL-Zoo names a model ``<id>.zip``) or its observation shape where one
policy env of fixed size has it (6 entries: ``RotorFrictionObservedIntegral-v0``; 5 fits
two, and a frame stack, ``2 n_frames + 1``, fits every odd size, so it is never guessed).
``variant=`` names it where nothing else does (``n_frames`` of a frame stack then comes
from the shape) and is checked against whatever the files say; the model's observation
shape is checked against the variant in every case. Whether the policy acts around the
set-point's steady-state input (``feedforward``) comes from ``agent.json``, from the
RL-Zoo run's ``env_kwargs``, else (a bare zip, or a run that did not set it) it is the
id's default, what ``gym.make(id)`` trains with. The estimator behind the agent's
``x_hat`` (``observer_kwargs``: ``{"estimator": "encoder"}`` for an agent trained on the
encoder observer) comes from the run's ``observer_kwargs`` in ``agent.json``'s config or
the RL-Zoo run's ``env_kwargs``; none means the SPR observer. :func:`agents.evaluate` puts
it in the loop.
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

from agents.envs import (
    ALIASES,
    POLICY_ENVS,
    alias_of,
    base_observation,
    policy_env_id,
    policy_env_spec,
)
from agents.envs.factory import ESTIMATOR_KEYS, estimator_kwargs, feedforward_of
from agents.io import CorruptFileError, atomic_path, atomic_write_json, read_json
from agents.safe_load import ALGOS, describe_sb3_zip, load_sb3_model

__all__ = ["Agent", "list_pretrained", "load_agent", "observation_size", "pretrained_path"]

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
    #: the estimator behind its ``x_hat`` (``{"estimator": "encoder"}``, ...), what it was
    #: trained with (:func:`agents.envs.factory.estimator_kwargs` of the run's
    #: ``observer_kwargs``); empty: the SPR observer. :func:`agents.evaluate` puts it in
    #: the loop unless told otherwise.
    observer_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Display name: the algorithm, the policy env's alias and the estimator where it
        is not the SPR observer, e.g. ``PPO (observer)``, ``PPO (observer-integral,
        encoder)``."""
        estimator = self.observer_kwargs.get("estimator")
        what = alias_of(self.env_id) + (f", {estimator}" if estimator else "")
        return f"{type(self.model).__name__} ({what})"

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
        # the estimator goes where load_agent reads it: the run's observer_kwargs
        config = dict(self.meta.get("config") or {})
        run_okw = {
            k: v
            for k, v in dict(config.get("observer_kwargs") or {}).items()
            if k not in ESTIMATOR_KEYS
        }
        run_okw.update(self.observer_kwargs)
        if run_okw or "observer_kwargs" in config:
            config["observer_kwargs"] = run_okw
        atomic_write_json(
            folder / "agent.json",
            {
                **self.meta,
                **({"config": config} if config else {}),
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


def observation_size(env_id: str, n_frames: int = 8) -> int:
    """Length of the observation of the policy env ``env_id`` (id or alias,
    :meth:`~agents.envs.ids.PolicyEnvSpec.size`)."""
    return policy_env_spec(env_id).size(n_frames)


def _stack_frames(shape: tuple[int, ...]) -> int | None:
    """``n_frames`` of a frame-stack observation of ``shape`` (``2 n_frames + 1``), or None."""
    if len(shape) == 1 and shape[0] >= 3 and shape[0] % 2 == 1:
        return (shape[0] - 1) // 2
    return None


def _frames_for(env_id: str, shape: tuple[int, ...]) -> int:
    """``n_frames`` of ``env_id`` for a model observing ``shape`` (8 where it does not
    matter or the shape is no frame stack; the shape check then names the mismatch)."""
    if POLICY_ENVS[env_id].features == "framestack":
        return _stack_frames(shape) or 8
    return 8


def _check_variant(where: Path, env_id: str, variant: str | None, source: str) -> None:
    """``variant`` (given) must name the policy env the files say (``env_id``)."""
    if variant is not None and policy_env_id(variant) != env_id:
        raise ValueError(
            f"{where}: variant {variant!r} given, but {source} says the agent observes {env_id!r}"
        )


def _check_shape(where: Path, model: Any, env_id: str, n_frames: int) -> None:
    """The model's observation shape must be the policy env's."""
    shape = tuple(model.observation_space.shape)
    want = (observation_size(env_id, n_frames),)
    if shape != want:
        frames = (
            f" with n_frames = {n_frames}" if POLICY_ENVS[env_id].features == "framestack" else ""
        )
        raise ValueError(
            f"{where}: the model observes {shape[0] if len(shape) == 1 else shape} entries, but "
            f"{env_id}{frames} gives {want[0]}: the variant does not fit the model"
        )


def _estimator_of(where: Path, env_id: str, observer_kwargs: Any) -> dict[str, Any]:
    """The estimator entries of a run's ``observer_kwargs`` (empty: the SPR observer),
    checked: a mapping, a known estimator, options a mapping, on a policy env of x_hat."""
    if observer_kwargs is None:
        return {}
    if not isinstance(observer_kwargs, dict):
        raise ValueError(f"{where}: observer_kwargs {observer_kwargs!r} is not an object")
    found = estimator_kwargs(observer_kwargs)
    name = found.get("estimator")
    if name is None:
        return {}
    from observers.rotor.factory import ESTIMATORS

    if name not in ESTIMATORS:
        raise ValueError(
            f"{where}: observer_kwargs names estimator {name!r}, not one of {list(ESTIMATORS)}"
        )
    if not isinstance(found.get("estimator_options", {}), dict):
        raise ValueError(f"{where}: observer_kwargs.estimator_options is not an object")
    if base_observation(env_id) != "x_hat":
        raise ValueError(f"{where}: estimator {name!r} given, but {env_id} observes no x_hat")
    return found


def _positive_frames(where: Path, value: Any) -> int:
    if type(value) is not int or value < 1:
        raise ValueError(f"{where}: n_frames {value!r} is not a positive integer")
    return value


def _load_project(model_path: Path, meta_path: Path, variant: str | None, device: str) -> Agent:
    meta, algo, env_id, n_frames, kwargs = _validated_meta(meta_path)
    _check_variant(meta_path, env_id, variant, "agent.json")
    feedforward = meta.get("feedforward", False)
    if not isinstance(feedforward, bool):
        raise ValueError(f"{meta_path}: feedforward {feedforward!r} is not true or false")
    config = meta.get("config", {})
    estimator = _estimator_of(meta_path, env_id, config.get("observer_kwargs"))
    model = load_sb3_model(model_path, algo, algo_kwargs=kwargs, device=device)
    _check_shape(model_path, model, env_id, n_frames)
    return Agent(model, env_id, n_frames, dict(meta), feedforward, estimator)


def _load_zoo(run_folder: Path, model_path: Path, variant: str | None, device: str) -> Agent:
    from agents.zoo_runs import read_zoo_run

    run = read_zoo_run(run_folder)
    args_path = run.config_folder / "args.yml"
    try:
        env_id = policy_env_id(run.env_id)
    except ValueError:
        raise ValueError(
            f"{run_folder}: the run trained on {run.env_id!r}, which is not a policy env the "
            f"evaluation harness builds (one of {list(POLICY_ENVS)})"
        ) from None
    _check_variant(args_path, env_id, variant, "the RL-Zoo run's args.yml")
    n_frames = _positive_frames(
        run.config_folder / "config.yml", run.env_kwargs.get("n_frames", 8)
    )
    try:  # the run's env_kwargs, else the id's default (what gym.make(id) trained with)
        feedforward = feedforward_of(env_id, run.env_kwargs.get("feedforward"))
    except ValueError as exc:
        raise ValueError(f"{run.config_folder}: {exc}") from None
    estimator = _estimator_of(
        run.config_folder / "config.yml", env_id, run.env_kwargs.get("observer_kwargs")
    )
    model = load_sb3_model(model_path, run.algo, algo_kwargs=run.algo_kwargs, device=device)
    _check_shape(model_path, model, env_id, n_frames)
    meta = {
        "algo": run.algo,
        "source": "rl-zoo",
        "zoo_run": str(run_folder),
        "model": model_path.name,
        "config": {
            "algo": run.algo,
            "env_id": env_id,
            "env_kwargs": run.env_kwargs,
            "n_timesteps": run.config.get("n_timesteps"),
            "algo_kwargs": {k: v for k, v in run.algo_kwargs.items() if k != "policy"},
            "policy": run.algo_kwargs["policy"],
        },
    }
    return Agent(model, env_id, n_frames, meta, feedforward, estimator)


def _bare_variant(path: Path, shape: tuple[int, ...], variant: str | None) -> tuple[str, int, str]:
    """``(policy env id, n_frames, how it was found)`` of a zip without metadata."""
    if variant is not None:
        env_id = policy_env_id(variant)
        return env_id, _frames_for(env_id, shape), "variant"
    if path.stem in POLICY_ENVS or path.stem in ALIASES:  # RL-Zoo names a model <id>.zip
        env_id = policy_env_id(path.stem)
        return env_id, _frames_for(env_id, shape), "file name"
    # the shape tells only where one variant of fixed size has it: a frame stack fits
    # every odd size, so it is never guessed
    fits = [
        i
        for i, spec in POLICY_ENVS.items()
        if spec.features != "framestack" and shape == (observation_size(i),)
    ]
    if len(fits) == 1:
        return fits[0], 8, "observation shape"
    frames = _stack_frames(shape)
    stacks = [i for i, spec in POLICY_ENVS.items() if spec.features == "framestack"]
    options = fits + ([f"{i} (n_frames={frames})" for i in stacks] if frames else [])
    raise ValueError(
        f"{path}: no agent.json and no RL-Zoo run beside it, and its observation shape "
        f"{shape} does not tell which policy env it observes "
        + (f"(it fits {', '.join(options)})" if options else "(no policy env fits it)")
        + ": name it with variant= (rotor-gym evaluate --variant), one of "
        f"{list(POLICY_ENVS)} or an alias {list(ALIASES)}"
    )


def _load_bare(model_path: Path, variant: str | None, device: str) -> Agent:
    info = describe_sb3_zip(model_path)
    env_id, n_frames, source = _bare_variant(model_path, info.observation_shape, variant)
    model = load_sb3_model(model_path, info.algo, device=device)
    _check_shape(model_path, model, env_id, n_frames)
    meta = {"algo": info.algo, "source": "sb3-zip", "variant_from": source}
    # nothing in a bare zip says it: the id's default, what gym.make(id) trains with
    return Agent(model, env_id, n_frames, meta, feedforward_of(env_id, None))


def load_agent(path: str | Path, device: str = "cpu", *, variant: str | None = None) -> Agent:
    """Load a trained agent: the project's, a shipped one, an RL-Zoo run, or a bare SB3 zip.

    Loading executes no code from the files (see :mod:`agents.safe_load`); the module
    docstring says where the policy env (the variant) comes from.

    Parameters
    ----------
    path : path or str
        A run folder of :func:`agents.train` (loads ``final/``), an agent folder (with
        ``model.zip`` and ``agent.json``), a ``model.zip`` with ``agent.json`` beside it,
        the name of a shipped agent (:func:`list_pretrained`) where no such path exists,
        an RL-Zoo run folder (``logs/<algo>/<id>_<n>``: its final model ``<id>.zip``) or
        its config folder, a zip inside an RL-Zoo run folder (``best_model.zip``, a
        checkpoint), or any other SB3 zip of PPO, SAC, TD3 or A2C with an ``MlpPolicy``.
    device : str
        Torch device.
    variant : str, optional
        The policy env the agent observes (an id of :data:`agents.envs.POLICY_ENVS` or
        its alias), for a zip that does not tell; where the files name one, it must be
        the same.

    Raises
    ------
    FileNotFoundError
        If nothing loadable is there (the message lists the shipped names), or an RL-Zoo
        run has no final model (the message lists its zips).
    CorruptFileError
        If the zip, the JSON or the YAML is damaged, the zip holds another algorithm than
        its metadata says, or it could only be loaded by running code.
    ValueError
        If ``path`` is neither a path nor a name, ``device`` is not a string, ``variant``
        names no policy env or contradicts the files, ``agent.json`` names an unknown
        algorithm or policy env (``env_id``) or a bad ``n_frames``, the variant cannot be
        told (a bare zip whose shape fits several or none), the model's observation shape
        does not fit the variant, or an RL-Zoo run cannot be evaluated here (VecNormalize
        statistics, which are a pickle and never read; another algorithm; an env that is
        not a policy env; a frame stack or wrapper of RL-Zoo's).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(
            f"load_agent: path must be a path or the name of a shipped agent, got {path!r}"
        )
    if not isinstance(device, str):
        raise ValueError(f"load_agent: device must be a string such as 'cpu', got {device!r}")
    if variant is not None:
        if not isinstance(variant, str):
            raise ValueError(
                f"load_agent: variant must be a policy env id or alias, got {variant!r}"
            )
        policy_env_id(variant)  # ValueError listing the ids and aliases
    p = Path(path)
    if not p.exists() and len(p.parts) == 1 and p.name in list_pretrained():
        p = pretrained_path(p.name)
    if p.is_dir() and (p / "final").is_dir() and not (p / "model.zip").exists():
        p = p / "final"
    model_path = p if p.suffix == ".zip" else p / "model.zip"
    meta_path = model_path.parent / "agent.json"
    if model_path.is_file() and meta_path.is_file():
        return _load_project(model_path, meta_path, variant, device)
    from agents.zoo_runs import find_zoo_run

    zoo = find_zoo_run(p)
    if zoo is not None:
        return _load_zoo(zoo[0], zoo[1], variant, device)
    if model_path.is_file():
        return _load_bare(model_path, variant, device)
    raise FileNotFoundError(
        f"no agent at {path!s} (no {model_path}, no RL-Zoo run); shipped agents: "
        f"{list_pretrained()}"
    )
