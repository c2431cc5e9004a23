"""RL-Baselines3-Zoo hyperparameter files: ``agents/hyperparams/<algo>.yml``.

The files are in RL-Zoo's layout, so ``python -m rl_zoo3.train --algo ppo --env
RotorFrictionObservedIntegral-v0 --gym-packages rotor_gym -conf agents/hyperparams/ppo.yml``
trains from them, and :mod:`agents.training` reads the same files through
:func:`load_hyperparams`:

* one top-level entry per registered policy env id (:data:`agents.envs.POLICY_ENVS`);
  its ``env_kwargs`` go to ``gym.make(id, ...)`` (the plant's ``horizon``,
  ``reward_width``, ... and the policy env's ``randomize``, ``shaping``, ``n_frames``,
  ``observer_kwargs``: :func:`agents.envs.policy_env`), the RL-Zoo keys of
  :data:`ZOO_KEYS` configure the run, and every other key goes to the algorithm;
* ``policy_kwargs`` is RL-Zoo's string form ``"dict(net_arch=[64, 64],
  activation_fn=nn.Tanh)"``, which :func:`parse_policy_kwargs` reads without ``eval``
  (RL-Zoo itself ``eval``-s it);
* the top-level section ``agents.training`` holds what only the project's trainer uses
  (:data:`TRAINER_KEYS`: periodic harness evaluation and checkpoints); RL-Zoo reads
  only the entry of the env it trains, so it never sees that section.

RL-Zoo's evaluation env (``--eval-freq``, and every trial of ``--optimize``) is built
from ``--eval-env-kwargs`` only, not from the entry's ``env_kwargs``: without it, from
the id's defaults (its training settings, :data:`agents.envs.ids.TRAINING_DEFAULTS`,
shaping included, whatever a user's file sets). RL-Zoo (2.9) reads no
``eval_env_kwargs`` from a hyperparameter file; an entry key of that name would be passed
to the algorithm (``PPO(eval_env_kwargs=...)``, a ``TypeError``), so the files hold none
and :func:`check_algo_kwargs` refuses one. :func:`eval_env_kwargs` gives the evaluation
arguments that match an entry's training (its ``env_kwargs``, with the training-only
:data:`TRAINING_ONLY_ENV_KWARGS` at their evaluation values: no shaping) and
:func:`zoo_eval_env_args` the same as the ``--eval-env-kwargs`` values of
``rl_zoo3.train``.

The names of the files resolve to classes here too: an algorithm name (:data:`ALGOS`,
the file names) to its SB3 class (:func:`algo_class`), a ``policy_kwargs`` activation
name to its ``torch.nn`` class (:func:`resolve_policy_kwargs`). The algorithm's arguments
are checked against its constructor (:func:`check_algo_kwargs`: names, types, ranges)
before anything is built. These import SB3/torch on first use; importing this module
imports neither.
"""

from __future__ import annotations

import ast
import collections.abc
import copy
import difflib
import inspect
import math
import types
import typing
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from agents.envs import policy_env_id

__all__ = [
    "ALGOS",
    "CONFIGURED_ALGOS",
    "SCHEDULE_KEYS",
    "TRAINER_KEYS",
    "TRAINER_SECTION",
    "TRAINING_ONLY_ENV_KWARGS",
    "ZOO_KEYS",
    "algo_class",
    "check_algo_kwargs",
    "eval_env_kwargs",
    "linear_schedule_start",
    "load_hyperparams",
    "parse_policy_kwargs",
    "read_hyperparams_file",
    "resolve_policy_kwargs",
    "resolve_schedules",
    "zoo_eval_env_args",
]

#: Top-level section of the files read by :mod:`agents.training` only.
TRAINER_SECTION = "agents.training"
#: Keys of :data:`TRAINER_SECTION` (an env entry may override them).
TRAINER_KEYS = (
    "eval_freq", "checkpoint_freq", "eval_suite", "parity_suite", "parity_ratio", "parity_freq",
)  # fmt: skip
#: Keys of an env entry that RL-Zoo consumes itself (not algorithm arguments).
ZOO_KEYS = (
    "n_timesteps", "n_envs", "policy", "env_kwargs", "normalize", "frame_stack",
    "env_wrapper", "vec_env_wrapper", "callback", "monitor_kwargs",
)  # fmt: skip
#: Algorithms the project builds, trains and loads (lower case; the hyperparameter file
#: names). A run needs an entry for its env id in ``agents/hyperparams/<algo>.yml`` or in a
#: file of the user's (``hyperparams_path``).
ALGOS = ("ppo", "sac", "td3", "a2c")
#: The algorithms with a shipped configuration (``agents/hyperparams/<algo>.yml``), the
#: ones ``rotor-gym train --algo`` offers.
CONFIGURED_ALGOS = ("ppo", "sac")
#: ``env_kwargs`` that only training uses, with their evaluation value: the weight of the
#: dense shaping term (:class:`agents.envs.features.TrackingShaping`), 0 in evaluation.
#: An evaluation env takes the rest of an entry's ``env_kwargs`` as they are, so that its
#: episodes (length, set-point draws, observation) and its reward are those of training
#: without the shaping.
TRAINING_ONLY_ENV_KWARGS: dict[str, Any] = {"shaping": 0.0}


def read_hyperparams_file(algo: str, path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The parsed YAML of ``agents/hyperparams/<algo>.yml`` (or ``path``) and its name.

    Raises
    ------
    ValueError
        Unknown algorithm, missing file or invalid YAML.
    """
    import yaml

    algo = str(algo).lower()
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}")
    if path is None:
        res = resources.files("agents") / "hyperparams" / f"{algo}.yml"
        if not res.is_file():
            raise ValueError(f"no hyperparameter file agents/hyperparams/{algo}.yml")
        text, where = res.read_text("utf-8"), f"agents/hyperparams/{algo}.yml"
    else:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"hyperparams path {str(p)!r} is not a file")
        text, where = p.read_text("utf-8"), str(p)
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{where} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where} must map env ids to hyperparameters")
    return data, where


def load_hyperparams(algo: str, env: str, path: str | Path | None = None) -> dict[str, Any]:
    """Hyperparameters of ``algo`` for a policy env, as one flat dict.

    Parameters
    ----------
    algo : str
        ``"ppo"``, ``"sac"``, ... (the file ``agents/hyperparams/<algo>.yml``).
    env : str
        Registered policy env id (``"RotorFrictionObservedIntegral-v0"``) or its alias
        (:func:`agents.envs.policy_env_id`).
    path : path, optional
        Another file in the same layout.

    Returns
    -------
    dict
        The env's entry, ``policy_kwargs`` as :func:`parse_policy_kwargs` gives it, plus
        the :data:`TRAINER_KEYS` of the ``agents.training`` section the entry does not set.

    Raises
    ------
    ValueError
        Unknown algorithm or env, missing file, or no entry for the env.
    """
    data, where = read_hyperparams_file(algo, path)
    env_id = policy_env_id(env)
    if env_id not in data:
        entries = sorted(k for k in data if k != TRAINER_SECTION)
        raise ValueError(f"{where} has no entry {env_id!r}; entries: {entries}")
    entry = data[env_id]
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: entry {env_id!r} must be a mapping, got {entry!r}")
    trainer = data.get(TRAINER_SECTION) or {}
    if not isinstance(trainer, dict) or set(trainer) - set(TRAINER_KEYS):
        raise ValueError(
            f"{where}: section {TRAINER_SECTION!r} may only hold {TRAINER_KEYS}, got {trainer!r}"
        )
    out = copy.deepcopy({**trainer, **entry})
    if "policy_kwargs" in out:
        out["policy_kwargs"] = parse_policy_kwargs(out["policy_kwargs"])
    return out


def eval_env_kwargs(algo: str, env: str, path: str | Path | None = None) -> dict[str, Any]:
    """The keyword arguments of an evaluation env that matches the training of an entry:
    its ``env_kwargs``, the keys of :data:`TRAINING_ONLY_ENV_KWARGS` set to their
    evaluation values (``shaping=0.0``: the benchmark's reward, whatever the id's default).

    Parameters
    ----------
    algo, env, path
        As in :func:`load_hyperparams`.

    Raises
    ------
    ValueError
        As :func:`load_hyperparams`, or if the entry's ``env_kwargs`` is not a mapping.
    """
    ekw = load_hyperparams(algo, env, path).get("env_kwargs") or {}
    if not isinstance(ekw, Mapping):
        raise ValueError(f"env_kwargs of {policy_env_id(env)!r} must be a mapping, got {ekw!r}")
    return {**copy.deepcopy(dict(ekw)), **TRAINING_ONLY_ENV_KWARGS}


def zoo_eval_env_args(algo: str, env: str, path: str | Path | None = None) -> list[str]:
    """:func:`eval_env_kwargs` as the values of ``rl_zoo3.train --eval-env-kwargs``
    (RL-Zoo's ``key:value`` form, each value a Python literal), e.g.
    ``["horizon:10.0", "reward_width:0.15", "randomize:{'low': 1.5, ...}", "shaping:0.0"]``.

    Raises
    ------
    ValueError
        As :func:`eval_env_kwargs`, or for a value that is no Python literal.
    """
    out = []
    for key, value in eval_env_kwargs(algo, env, path).items():
        text = repr(value)
        if ast.literal_eval(text) != value:  # what RL-Zoo will read back
            raise ValueError(f"env_kwargs {key}={value!r} cannot be passed to RL-Zoo")
        out.append(f"{key}:{text}")
    return out


# ------------------------------------------------------------------ policy_kwargs
def _literal(node: ast.AST) -> Any:
    """Value of a literal, ``dict(...)`` call or ``nn.Name`` node (nothing else)."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_literal(e) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):
            raise ValueError("policy_kwargs: ** unpacking is not allowed")
        return {_literal(k): _literal(v) for k, v in zip(node.keys, node.values, strict=True)}  # type: ignore[arg-type]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _literal(node.operand)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ValueError("policy_kwargs: a sign needs a number")
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(k.arg is None for k in node.keywords):
            raise ValueError("policy_kwargs: dict(...) takes keyword arguments only")
        return {k.arg: _literal(k.value) for k in node.keywords}
    if isinstance(node, ast.Attribute):
        return _NnName(_dotted(node))
    raise ValueError(f"policy_kwargs: unsupported expression {ast.unparse(node)!r}")


class _NnName(str):
    """A dotted name met in a ``policy_kwargs`` string (resolved by the caller)."""


def _dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    if isinstance(node, ast.Name):
        return node.id
    raise ValueError(f"policy_kwargs: unsupported expression {ast.unparse(node)!r}")


def parse_policy_kwargs(value: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` of a hyperparameter entry as a JSON-friendly mapping, without
    ``eval`` and without importing torch.

    Parameters
    ----------
    value : str, mapping or None
        RL-Zoo's string ``"dict(net_arch=[64, 64], log_std_init=-0.5,
        activation_fn=nn.Tanh)"`` (literals and ``dict(...)``; a ``torch.nn`` name,
        written ``nn.X``, ``th.nn.X`` or ``torch.nn.X``, only as ``activation_fn``), or a
        mapping (returned as a copy).

    Returns
    -------
    dict
        ``activation_fn`` as the bare ``torch.nn`` name (``"Tanh"``), which
        :func:`resolve_policy_kwargs` turns into the class.

    Raises
    ------
    ValueError
        On any other expression.
    """
    if value is None:
        return {}
    if isinstance(value, Mapping):
        return copy.deepcopy(dict(value))
    if not isinstance(value, str):
        raise ValueError(f"policy_kwargs must be a string or a mapping, got {value!r}")
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"policy_kwargs {value!r} is not an expression: {exc.msg}") from None
    parsed = _literal(tree.body)
    if not isinstance(parsed, dict):
        raise ValueError(f"policy_kwargs must be a dict(...), got {value!r}")
    out: dict[str, Any] = {}
    for key, item in parsed.items():
        if isinstance(item, _NnName):
            bare = next(
                (item[len(p) :] for p in ("nn.", "th.nn.", "torch.nn.") if item.startswith(p)),
                "",
            )
            if key != "activation_fn" or not bare or "." in bare:
                raise ValueError(
                    f"policy_kwargs: {key}={item} is not supported (a torch.nn name is "
                    "allowed only as activation_fn)"
                )
            item = bare
        elif _has_name(item):
            raise ValueError(f"policy_kwargs: a name is allowed only as activation_fn ({key})")
        out[str(key)] = item
    return out


def _has_name(value: Any) -> bool:
    if isinstance(value, _NnName):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_name(v) for v in value)
    if isinstance(value, dict):
        return any(_has_name(v) for v in value.values())
    return False


# ------------------------------------------------------------------ classes
def algo_class(algo: str) -> type[Any]:
    """The SB3 class of ``algo`` (``"ppo"``, ``"sac"``, ``"td3"`` or ``"a2c"``).

    Raises
    ------
    ValueError
        For any other name.
    """
    import stable_baselines3 as sb3

    classes: dict[str, type[Any]] = {
        "ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C,
    }  # fmt: skip
    if not isinstance(algo, str) or algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {ALGOS}")
    return classes[algo]


def resolve_policy_kwargs(raw: Mapping[str, Any] | None) -> dict[str, Any]:
    """YAML-friendly ``policy_kwargs``: ``activation_fn`` given by its ``torch.nn`` name.

    Raises
    ------
    ValueError
        If ``activation_fn`` names no ``torch.nn`` module.
    """
    import torch.nn as nn

    kw = dict(raw or {})
    act = kw.get("activation_fn")
    if isinstance(act, str):
        cls = getattr(nn, act, None)
        if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
            raise ValueError(f"policy_kwargs.activation_fn {act!r} is not a torch.nn module")
        kw["activation_fn"] = cls
    return kw


# ------------------------------------------------------------------ argument checks
#: Constructor arguments the trainer sets itself (never hyperparameters), with the
#: option that controls them.
TRAINER_SET = {
    "env": "the policy env, --env / env_id",
    "seed": "--seed / seed=",
    "device": "the trainer runs on the CPU",
    "verbose": "-v / verbose=",
    "tensorboard_log": "--no-tensorboard / tensorboard=",
    "_init_setup_model": "the trainer builds the model",
}
#: Ranges of numeric arguments: name -> (low, low included, high, high included); None:
#: unbounded. ``_SPECIAL`` values are allowed besides (SB3's "-1 = as many as collected").
_BOUNDS: dict[str, tuple[float | None, bool, float | None, bool]] = {
    "learning_rate": (0.0, False, None, False),
    "n_steps": (1, True, None, False),
    "batch_size": (1, True, None, False),
    "n_epochs": (1, True, None, False),
    "gamma": (0.0, True, 1.0, True),
    "gae_lambda": (0.0, True, 1.0, True),
    "clip_range": (0.0, False, None, False),
    "clip_range_vf": (0.0, False, None, False),
    "max_grad_norm": (0.0, False, None, False),
    "target_kl": (0.0, False, None, False),
    "rms_prop_eps": (0.0, False, None, False),
    "buffer_size": (1, True, None, False),
    "learning_starts": (0, True, None, False),
    "tau": (0.0, True, 1.0, True),
    "train_freq": (1, True, None, False),
    "gradient_steps": (1, True, None, False),
    "target_update_interval": (1, True, None, False),
    "policy_delay": (1, True, None, False),
    "target_policy_noise": (0.0, True, None, False),
    "target_noise_clip": (0.0, True, None, False),
    "stats_window_size": (1, True, None, False),
    "n_critics": (1, True, None, False),
}
_SPECIAL: dict[str, tuple[float, ...]] = {"gradient_steps": (-1,)}


def _accepts(value: Any, ann: Any) -> bool:
    """Whether a value read from YAML can be an argument annotated ``ann``."""
    if ann is inspect.Parameter.empty or ann is Any or isinstance(ann, (str, typing.ForwardRef)):
        return True
    if ann is None or ann is type(None):
        return value is None
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Union or origin is types.UnionType:
        return any(_accepts(value, a) for a in args)
    if ann is bool:
        return isinstance(value, bool)
    if ann is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if ann is float:
        return (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
        )
    if ann is str:
        return isinstance(value, str)
    if ann is type or origin is type or ann is collections.abc.Callable:
        return False  # a class or a function: no value of a hyperparameter file is one
    if origin is collections.abc.Callable:
        return False
    if ann is dict or origin in (dict, collections.abc.Mapping):
        if not isinstance(value, Mapping):
            return False
        return len(args) != 2 or all(
            _accepts(k, args[0]) and _accepts(v, args[1]) for k, v in value.items()
        )
    if ann is list or origin in (list, collections.abc.Sequence):
        if not isinstance(value, (list, tuple)):
            return False
        return not args or all(_accepts(v, args[0]) for v in value)
    if ann is tuple or origin is tuple:
        if not isinstance(value, (list, tuple)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_accepts(v, args[0]) for v in value)
        return not args or (
            len(value) == len(args)
            and all(_accepts(v, a) for v, a in zip(value, args, strict=True))
        )
    if isinstance(ann, type):
        return isinstance(value, ann)
    return True  # an annotation form not known here: the constructor decides


def _describe(ann: Any) -> str | None:
    """What a value of annotation ``ann`` is, in words (None: no hyperparameter can be)."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Union or origin is types.UnionType:
        parts = [d for d in (_describe(a) for a in args) if d is not None]
        return " or ".join(dict.fromkeys(parts)) if parts else None
    if ann is None or ann is type(None):
        return "null"
    words = {bool: "true or false", int: "an integer", float: "a finite number", str: "a string"}
    if ann in words:
        return words[ann]
    if ann is dict or origin in (dict, collections.abc.Mapping):
        return "a mapping"
    if ann is list or origin in (list, collections.abc.Sequence):
        inner = _describe(args[0]) if args else None
        return f"a list of {inner.removeprefix('an ').removeprefix('a ')}s" if inner else "a list"
    if ann is tuple or origin is tuple:
        items = [(_describe(a) or "?").removeprefix("an ").removeprefix("a ") for a in args]
        return f"a list [{', '.join(items)}]"
    return None


def _check_value(where: str, key: str, value: Any, ann: Any) -> None:
    if not _accepts(value, ann):
        what = _describe(ann)
        if what is None:
            raise ValueError(f"{where} {key} cannot be set from a hyperparameter (it takes {ann})")
        raise ValueError(f"{where} {key} must be {what}, got {value!r}")
    numbers = [value] if isinstance(value, (int, float)) else []
    if key == "train_freq" and isinstance(value, (list, tuple)):
        numbers = [value[0]]
        if value[1] not in ("step", "episode"):
            raise ValueError(
                f"{where} {key}: the unit must be 'step' or 'episode', got {value[1]!r}"
            )
    for v in numbers:
        if isinstance(v, bool) or key not in _BOUNDS or v in _SPECIAL.get(key, ()):
            continue
        lo, lo_in, hi, hi_in = _BOUNDS[key]
        if (lo is not None and (v < lo or (v == lo and not lo_in))) or (
            hi is not None and (v > hi or (v == hi and not hi_in))
        ):
            bounds = []
            if lo is not None:
                bounds.append(f"{'>=' if lo_in else '>'} {lo:g}")
            if hi is not None:
                bounds.append(f"{'<=' if hi_in else '<'} {hi:g}")
            special = "".join(f" (or {s:g})" for s in _SPECIAL.get(key, ()))
            raise ValueError(f"{where} {key} must be {' and '.join(bounds)}{special}, got {v!r}")


def _unknown(where: str, key: str, allowed: list[str], extra: str = "") -> ValueError:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ValueError(f"unknown {where} {key!r}{hint}; allowed: {', '.join(allowed)}{extra}")


def _check_policy_kwargs(algo: str, policy_cls: type[Any], raw: Any) -> None:
    where = f"{algo.upper()} policy_kwargs"
    if raw is None:
        return
    if not isinstance(raw, Mapping):
        raise ValueError(f"{where} must be a mapping or a dict(...) string, got {raw!r}")
    params = {
        k: p
        for k, p in inspect.signature(policy_cls.__init__).parameters.items()
        if k not in ("self", "observation_space", "action_space", "lr_schedule")
        and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    }
    for key, value in raw.items():
        if key not in params:
            raise _unknown(f"{where} key", str(key), sorted(params))
        if key == "activation_fn":
            if not isinstance(value, str):
                raise ValueError(
                    f"{where} activation_fn must name a torch.nn module, got {value!r}"
                )
            resolve_policy_kwargs({"activation_fn": value})  # ValueError naming it
        elif key == "net_arch":
            _check_value(where, key, value, params[key].annotation)
            layers = (
                list(value)
                if isinstance(value, (list, tuple))
                else [n for sizes in (value or {}).values() for n in sizes]
            )
            if any(n < 1 for n in layers):
                raise ValueError(f"{where} net_arch needs layer sizes >= 1, got {value!r}")
        else:
            _check_value(where, key, value, params[key].annotation)


def check_algo_kwargs(
    algo: str,
    policy: Any,
    kwargs: Mapping[str, Any],
    *,
    n_envs: int = 1,
    trainer_keys: typing.Iterable[str] = (),
) -> None:
    """Check the algorithm's arguments of a run against its SB3 constructor, before
    anything is built.

    Every key must be an argument of ``algo``'s constructor that the trainer does not set
    itself (:data:`TRAINER_SET`), of the type its annotation says (numbers finite, no
    bools for numbers; a class or a function cannot come from a hyperparameter), in
    range; ``policy`` must be one of the algorithm's policy names; ``policy_kwargs``
    (a mapping, as :func:`parse_policy_kwargs` gives it) may only hold arguments of that
    policy. ``trainer_keys`` are named in the message of an unknown key.

    Raises
    ------
    ValueError
        Naming the first bad argument (one line).
    """
    cls = algo_class(algo)
    name = algo.upper()
    if not isinstance(policy, str) or policy not in cls.policy_aliases:
        raise ValueError(
            f"{name} policy must be one of {sorted(cls.policy_aliases)}, got {policy!r}"
        )
    params = {
        k: p
        for k, p in inspect.signature(cls.__init__).parameters.items()
        if k not in ("self", "policy") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    }
    allowed = sorted(k for k in params if k not in TRAINER_SET)
    where = f"{name} hyperparameter"
    for key, value in kwargs.items():
        if key in TRAINER_SET:
            raise ValueError(
                f"{key} is set by the trainer, not a hyperparameter ({TRAINER_SET[key]})"
            )
        if key in ZOO_KEYS:
            raise ValueError(f"{key!r} is an RL-Zoo setting the trainer does not support")
        if key == "eval_env_kwargs":
            raise ValueError(
                "eval_env_kwargs is not a hyperparameter: RL-Zoo reads the evaluation env's "
                "arguments from --eval-env-kwargs only and passes an entry key of that name to "
                "the algorithm; remove it (agents.zoo.zoo_eval_env_args gives the flag's values)"
            )
        if key not in params:
            own = sorted(trainer_keys)
            raise _unknown(
                where, str(key), allowed, f"; and the trainer's: {', '.join(own)}" if own else ""
            )
        if key == "policy_kwargs":
            _check_policy_kwargs(algo, cls.policy_aliases[policy], value)
        elif key in SCHEDULE_KEYS and isinstance(value, str) and value.startswith("lin_"):
            try:
                start = linear_schedule_start(value)  # RL-Zoo's "lin_<x>"
            except ValueError as exc:
                raise ValueError(f"{where} {key}: {exc}") from None
            _check_value(where, key, start, params[key].annotation)
        else:
            _check_value(where, key, value, params[key].annotation)
            if key in ("ent_coef", "target_entropy") and isinstance(value, str):
                _check_auto(where, key, value)  # SAC's "auto" forms
    if algo == "ppo":
        merged = {k: p.default for k, p in params.items()} | dict(kwargs)
        if merged["normalize_advantage"] and merged["batch_size"] < 2:
            raise ValueError(f"{where} batch_size must be >= 2 with normalize_advantage")
        if merged["normalize_advantage"] and merged["n_steps"] * n_envs < 2:
            raise ValueError(
                f"{where} n_steps times n_envs must be >= 2, got {merged['n_steps']} x {n_envs}"
            )


#: Arguments that may be RL-Zoo's linear schedule ``"lin_<x>"`` (:func:`resolve_schedules`).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")


def linear_schedule_start(text: str) -> float:
    """The start value ``x`` of RL-Zoo's schedule string ``"lin_<x>"`` (the value falls
    linearly from ``x`` at the first step to 0 at the end of the budget).

    Raises
    ------
    ValueError
        If ``text`` is not ``lin_`` followed by a finite number > 0.
    """
    head, _, tail = text.partition("_")
    try:
        start = float(tail) if head == "lin" else math.nan
    except ValueError:
        start = math.nan
    if not (math.isfinite(start) and start > 0.0):
        raise ValueError(f"a schedule must be 'lin_<x>' with a finite x > 0, got {text!r}")
    return start


def resolve_schedules(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` with every ``"lin_<x>"`` of :data:`SCHEDULE_KEYS` replaced by SB3's
    ``LinearSchedule(x, 0, 1)``: ``x`` times the fraction of the budget left, what RL-Zoo
    builds (and what :mod:`agents.safe_load` rebuilds from a saved model)."""
    from stable_baselines3.common.utils import LinearSchedule

    out = dict(kwargs)
    for key in SCHEDULE_KEYS:
        if isinstance(out.get(key), str):
            out[key] = LinearSchedule(linear_schedule_start(out[key]), 0.0, 1.0)
    return out


def _check_auto(where: str, key: str, value: str) -> None:
    """SAC's string forms: ``"auto"``, and for ``ent_coef`` ``"auto_<initial value > 0>"``."""
    if value == "auto":
        return
    if key == "ent_coef" and value.startswith("auto_"):
        try:
            init = float(value[len("auto_") :])
        except ValueError:
            init = math.nan
        if math.isfinite(init) and init > 0.0:
            return
        raise ValueError(f"{where} {key} {value!r}: 'auto_<x>' needs a number x > 0")
    raise ValueError(f"{where} {key} must be a number or 'auto', got {value!r}")
