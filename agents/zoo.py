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

The names of the files resolve to classes here too: an algorithm name (:data:`ALGOS`,
the file names) to its SB3 class (:func:`algo_class`), a ``policy_kwargs`` activation
name to its ``torch.nn`` class (:func:`resolve_policy_kwargs`). Both import SB3/torch on
first use; importing this module imports neither.
"""

from __future__ import annotations

import ast
import copy
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from agents.envs import policy_env_id

__all__ = [
    "ALGOS",
    "TRAINER_KEYS",
    "TRAINER_SECTION",
    "ZOO_KEYS",
    "algo_class",
    "load_hyperparams",
    "parse_policy_kwargs",
    "read_hyperparams_file",
    "resolve_policy_kwargs",
]

#: Top-level section of the files read by :mod:`agents.training` only.
TRAINER_SECTION = "agents.training"
#: Keys of :data:`TRAINER_SECTION` (an env entry may override them).
TRAINER_KEYS = ("eval_freq", "checkpoint_freq", "eval_suite")
#: Keys of an env entry that RL-Zoo consumes itself (not algorithm arguments).
ZOO_KEYS = (
    "n_timesteps", "n_envs", "policy", "env_kwargs", "normalize", "frame_stack",
    "env_wrapper", "vec_env_wrapper", "callback", "monitor_kwargs",
)  # fmt: skip
#: Algorithms with a hyperparameter file (lower case, the file names).
ALGOS = ("ppo", "sac", "td3", "a2c")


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
