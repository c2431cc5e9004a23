"""RL-Baselines3-Zoo run folders, read without running code.

``python -m rl_zoo3.train --algo ppo --env <id> -f logs`` writes::

    logs/ppo/<id>_<n>/
        <id>.zip                 the final model (SB3)
        best_model.zip           the best model of the periodic evaluation (--eval-freq)
        rl_model_<k>_steps.zip   checkpoints (--save-freq)
        <id>/args.yml            the command line (algo, env, env_kwargs, ...)
        <id>/config.yml          the hyperparameters the run used
        <id>/vecnormalize.pkl    VecNormalize statistics (normalize: true)

:func:`find_zoo_run` tells whether a path is such a folder, its config folder, or a zip
inside it; :func:`read_zoo_run` reads what :func:`agents.load_agent` needs from it: the
algorithm, the policy env id and its ``env_kwargs`` (``n_frames``), ``policy_kwargs``
and ``train_freq``.

The two YAML files are read by :func:`read_zoo_yaml`: at most :data:`MAX_YAML_BYTES`,
PyYAML's safe loader (no Python object is built from a tag), and of the Python tags
RL-Zoo writes only ``!!python/object/apply:collections.OrderedDict`` (``yaml.dump`` of
an ``OrderedDict``, the form of both files; ``yaml.safe_load`` refuses it), rebuilt as a
plain ``dict`` from its list of pairs without calling anything. Any other tag (a class
written by ``-params activation_fn:nn.Tanh``, ...) is refused. The result is plain data
of at most :data:`MAX_YAML_NODES` values (aliases counted each time they are used) and
:data:`~agents.io.MAX_JSON_DEPTH` levels.

``vecnormalize.pkl`` is a pickle and is never read: a run that normalises observations
(the file is there, or ``normalize`` is set in ``config.yml``) is refused, because its
policy acts on normalised observations only and the statistics cannot be loaded without
unpickling. So are the other settings that change what the policy observes in a way the
evaluation harness cannot rebuild (``frame_stack``, ``env_wrapper``, ``vec_env_wrapper``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.io import MAX_JSON_DEPTH, CorruptFileError
from agents.zoo import ALGOS, parse_policy_kwargs
from rotor_gym.extras import require

require("agents.zoo_runs (reading RL-Zoo runs)", "yaml")

__all__ = [
    "MAX_YAML_BYTES",
    "MAX_YAML_NODES",
    "UNSUPPORTED_SETTINGS",
    "ZooRun",
    "find_zoo_run",
    "read_zoo_run",
    "read_zoo_yaml",
]

#: Largest ``args.yml`` / ``config.yml`` read, in bytes (RL-Zoo writes about 2 kB).
MAX_YAML_BYTES = 2**20
#: Most values (scalars and containers, aliases counted at every use) of one file.
MAX_YAML_NODES = 100_000
#: ``config.yml`` settings that change the observation in a way the harness cannot rebuild.
UNSUPPORTED_SETTINGS = ("normalize", "frame_stack", "env_wrapper", "vec_env_wrapper")
_ORDERED_DICT_TAG = "tag:yaml.org,2002:python/object/apply:collections.OrderedDict"
_ARGS, _CONFIG, _VECNORMALIZE = "args.yml", "config.yml", "vecnormalize.pkl"


@dataclass(frozen=True)
class ZooRun:
    """What an RL-Zoo run folder says about its model (see :func:`read_zoo_run`)."""

    #: The run folder (``logs/<algo>/<id>_<n>``).
    folder: Path
    #: The algorithm (``args.yml``'s ``algo``), one of :data:`agents.zoo.ALGOS`.
    algo: str
    #: The env id the run trained on (``args.yml``'s ``env``, a ``module:`` prefix dropped).
    env_id: str
    #: The env's keyword arguments: ``args.yml``'s ``env_kwargs`` if given on the command
    #: line (RL-Zoo then uses them instead of the file's), else ``config.yml``'s.
    env_kwargs: dict[str, Any]
    #: ``policy``, ``policy_kwargs`` (parsed without ``eval``) and ``train_freq`` of
    #: ``config.yml``: what :func:`agents.safe_load.load_sb3_model` checks the zip against.
    algo_kwargs: dict[str, Any]
    #: The whole ``config.yml`` (plain data).
    config: dict[str, Any] = field(repr=False)

    @property
    def final_model(self) -> Path:
        """``<folder>/<id>.zip``, the model RL-Zoo saves at the end of the run."""
        return self.folder / f"{self.config_folder.name}.zip"

    @property
    def config_folder(self) -> Path:
        """``<folder>/<id>``: ``args.yml``, ``config.yml``."""
        found = _config_folder(self.folder)
        assert found is not None  # read_zoo_run checked it
        return found


# ------------------------------------------------------------------ YAML
def _loader() -> type[Any]:
    import yaml

    class _ZooLoader(yaml.SafeLoader):
        """The safe loader, plus RL-Zoo's ``OrderedDict`` tag built as a plain dict."""

    def ordered_dict(loader: Any, node: Any) -> dict[Any, Any]:
        if not isinstance(node, yaml.SequenceNode) or len(node.value) != 1:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                "an OrderedDict must be one list of [key, value] pairs",
                node.start_mark,
            )
        pairs = loader.construct_sequence(node.value[0], deep=True)
        out: dict[Any, Any] = {}
        for pair in pairs:
            if not (isinstance(pair, list) and len(pair) == 2 and isinstance(pair[0], str)):
                raise yaml.constructor.ConstructorError(
                    None, None, f"not a [key, value] pair: {pair!r}", node.start_mark
                )
            out[pair[0]] = pair[1]
        return out

    _ZooLoader.add_constructor(_ORDERED_DICT_TAG, ordered_dict)
    return _ZooLoader


def _check_size(value: Any, where: str) -> None:
    """Refuse more than :data:`MAX_YAML_NODES` values or :data:`MAX_JSON_DEPTH` levels
    (walking aliases at every use, iteratively)."""
    stack: list[tuple[Any, int]] = [(value, 0)]
    count = 0
    while stack:
        item, depth = stack.pop()
        count += 1
        if count > MAX_YAML_NODES:
            raise CorruptFileError(
                f"{where}: more than {MAX_YAML_NODES} values (aliases counted at each use; "
                "not an RL-Zoo file?)"
            )
        if depth > MAX_JSON_DEPTH:
            raise CorruptFileError(
                f"{where}: more than {MAX_JSON_DEPTH} levels of nesting (not an RL-Zoo file?)"
            )
        if isinstance(item, dict):
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            stack.extend((v, depth + 1) for v in item)


def read_zoo_yaml(path: str | os.PathLike[str]) -> Any:
    """One of RL-Zoo's YAML files as plain data (see the module docstring).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If it is larger than :data:`MAX_YAML_BYTES`, not UTF-8 YAML, holds a Python tag
        other than RL-Zoo's ``OrderedDict``, or more than :data:`MAX_YAML_NODES` values.
    """
    import yaml

    p = Path(path)
    with open(p, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > MAX_YAML_BYTES:
            raise CorruptFileError(
                f"{p} is {size} bytes, more than the {MAX_YAML_BYTES // 2**20} MiB an RL-Zoo "
                "YAML file of a run may have (not an RL-Zoo file?)"
            )
        raw = fh.read(size)
    try:
        text = raw.decode("utf-8")
        data = yaml.load(text, Loader=_loader())  # a yaml.SafeLoader subclass
    except UnicodeDecodeError as exc:
        raise CorruptFileError(f"{p} is not UTF-8 text: {exc}") from None
    except yaml.constructor.ConstructorError as exc:
        raise CorruptFileError(
            f"{p} cannot be read without running code (only plain YAML and RL-Zoo's "
            f"OrderedDict are read): {exc.problem}"
        ) from None
    except yaml.YAMLError as exc:
        raise CorruptFileError(f"{p} is not valid YAML: {exc}") from None
    except RecursionError:
        raise CorruptFileError(f"{p}: nested too deep (not an RL-Zoo file?)") from None
    _check_size(data, str(p))
    return data


# ------------------------------------------------------------------ run folders
def _config_folder(run: Path) -> Path | None:
    """The one sub-folder of ``run`` with ``args.yml`` and ``config.yml``, or None."""
    if not run.is_dir():
        return None
    found = sorted(
        d
        for d in run.iterdir()
        if d.is_dir() and (d / _ARGS).is_file() and (d / _CONFIG).is_file()
    )
    if len(found) > 1:
        raise ValueError(
            f"{run} holds several RL-Zoo config folders ({[d.name for d in found]}); "
            "pass the model zip of the one to load"
        )
    return found[0] if found else None


def find_zoo_run(path: str | os.PathLike[str]) -> tuple[Path, Path] | None:
    """``(run folder, model zip)`` if ``path`` is an RL-Zoo run folder (its final model),
    its config folder, or a zip inside a run folder (``best_model.zip``, a checkpoint);
    None otherwise.

    Raises
    ------
    FileNotFoundError
        For a run folder without its final model ``<id>.zip`` (the message lists the
        zips there).
    ValueError
        For a folder with several config folders.
    """
    p = Path(path)
    if p.is_file():
        if p.suffix == ".zip" and _config_folder(p.parent) is not None:
            return p.parent, p
        return None
    if (p / _ARGS).is_file() and (p / _CONFIG).is_file():
        p = p.parent  # the config folder: its run folder
    cfg = _config_folder(p)
    if cfg is None:
        return None
    model = p / f"{cfg.name}.zip"
    if not model.is_file():
        zips = sorted(z.name for z in p.glob("*.zip"))
        raise FileNotFoundError(
            f"the RL-Zoo run {p} has no final model {model.name} (an interrupted run?); "
            f"pass one of its zips instead: {zips or 'none there'}"
        )
    return p, model


def _mapping(where: Path, key: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise CorruptFileError(f"{where}: {key} is {value!r}, not a mapping")
    return value


def read_zoo_run(folder: str | os.PathLike[str]) -> ZooRun:
    """Read the RL-Zoo run folder ``folder`` (see the module docstring).

    Raises
    ------
    FileNotFoundError
        If ``folder`` has no config folder with ``args.yml`` and ``config.yml``.
    CorruptFileError
        If a file is unreadable (size, YAML, tags) or holds the wrong kinds of values.
    ValueError
        For a run the package cannot load: an algorithm outside :data:`agents.zoo.ALGOS`,
        VecNormalize statistics (``vecnormalize.pkl`` is a pickle and is never read) or
        another setting of :data:`UNSUPPORTED_SETTINGS`.
    """
    run = Path(folder)
    cfg = _config_folder(run)
    if cfg is None:
        raise FileNotFoundError(f"{run} is not an RL-Zoo run folder (no <id>/{_ARGS}, {_CONFIG})")
    args = read_zoo_yaml(cfg / _ARGS)
    config = read_zoo_yaml(cfg / _CONFIG)
    for name, value in ((_ARGS, args), (_CONFIG, config)):
        if not isinstance(value, dict):
            raise CorruptFileError(f"{cfg / name} holds a {type(value).__name__}, not a mapping")
    algo, env = args.get("algo"), args.get("env")
    if not isinstance(algo, str) or not isinstance(env, str):
        raise CorruptFileError(f"{cfg / _ARGS}: algo {algo!r} and env {env!r} must be strings")
    if algo.lower() not in ALGOS:
        raise ValueError(
            f"{run}: the run's algorithm {algo!r} cannot be loaded here; this package loads "
            f"{', '.join(ALGOS)}"
        )
    stats = (cfg / _VECNORMALIZE).exists()
    normalize = config.get("normalize")
    if stats or normalize not in (None, False):
        found = f"{_VECNORMALIZE} is there" if stats else f"normalize = {normalize!r}"
        raise ValueError(
            f"{run}: the run normalises with VecNormalize ({found}). Its statistics are a "
            f"pickle ({_VECNORMALIZE}), which this package never unpickles, and the policy "
            "acts on normalised observations: train without normalize to evaluate the run "
            "here"
        )
    odd = {k: config[k] for k in UNSUPPORTED_SETTINGS[1:] if config.get(k) is not None}
    if odd:
        raise ValueError(
            f"{run}: the run changes the observation with {odd}, which the evaluation "
            "harness cannot rebuild"
        )
    # env_kwargs given on the command line replace the file's (RL-Zoo's rule)
    from_args = args.get("env_kwargs")
    where = cfg / (_ARGS if from_args else _CONFIG)
    env_kwargs = _mapping(where, "env_kwargs", from_args or config.get("env_kwargs"))
    try:
        policy_kwargs = parse_policy_kwargs(config.get("policy_kwargs"))
    except ValueError as exc:
        raise CorruptFileError(f"{cfg / _CONFIG}: {exc}") from None
    algo_kwargs: dict[str, Any] = {"policy": config.get("policy", "MlpPolicy")}
    if policy_kwargs:
        algo_kwargs["policy_kwargs"] = policy_kwargs
    if "train_freq" in config:
        algo_kwargs["train_freq"] = config["train_freq"]
    return ZooRun(
        folder=run,
        algo=algo.lower(),
        env_id=env.rpartition(":")[2],
        env_kwargs=dict(env_kwargs),
        algo_kwargs=algo_kwargs,
        config=config,
    )
