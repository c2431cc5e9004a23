"""Load a Stable-Baselines3 ``model.zip`` without running code from the file.

An SB3 zip holds ``data`` (JSON) and the torch weights (``*.pth``). Some ``data`` entries
(the policy class, the spaces, the schedules, ...) are cloudpickle blobs, and SB3's own
``load`` unpickles them: a crafted file runs arbitrary code. :func:`load_sb3_model`
never unpickles. It

1. reads the archive once and checks its members (``data`` and ``policy.pth`` present,
   nothing but ``data``, ``*.pth`` and SB3's two text files);
2. parses ``data`` as plain JSON and inspects every pickle blob in it statically
   (:mod:`pickletools` parses and never executes): a blob that names anything outside
   the data types SB3 writes there (numpy arrays and RNGs, gymnasium spaces, deques,
   SB3 and torch classes), e.g. ``os.system``, marks a file made to run code, and the
   file is refused;
3. checks the keys of ``data`` against the algorithm: every key must be an attribute
   of that algorithm, and the algorithm's own hyperparameters must be there (so a PPO
   zip labelled ``a2c`` is refused);
4. rebuilds every pickled entry from plain data, through an allow-list: the policy
   class is the algorithm's ``MlpPolicy`` (checked against the class name the zip
   records), spaces are ``Box`` from the recorded shape, dtype and uniform bounds,
   schedules are constant or linear from their recorded repr, ``policy_kwargs`` classes
   are torch activations/optimizers or SB3 extractors named in the zip, ``train_freq``
   comes from the run's configuration; buffers of the last rollout are dropped
   (SB3 resets the env before training anyway); anything else is refused;
5. hands SB3 the rebuilt entries as ``custom_objects`` (so SB3 unpickles nothing) and
   the weights, which SB3 reads with ``torch.load(weights_only=True)``.

Every failure is a :class:`~agents.io.CorruptFileError` (a ``ValueError``) naming the
file.
"""

from __future__ import annotations

import ast
import base64
import binascii
import functools
import inspect
import io
import json
import math
import pickle  # only for its exception class: nothing is unpickled here
import pickletools
import re
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.io import CorruptFileError, check_zip
from agents.zoo import ALGOS, algo_class, resolve_policy_kwargs
from rotor_gym.extras import require

# torch and SB3 are imported where used (slow imports); check up front that they exist
require("agents.safe_load (loading SB3 agents)", "torch", "stable_baselines3")

__all__ = ["ALGOS", "algo_class", "load_sb3_model", "pickle_globals", "resolve_policy_kwargs"]

#: Policies that can be rebuilt (the observations are flat vectors).
_POLICIES = ("MlpPolicy",)
#: Members of an SB3 zip besides ``*.pth``.
_TEXT_MEMBERS = ("data", "_stable_baselines3_version", "system_info.txt")
#: Entries of the last rollout: not needed to predict, and SB3 resets the env before
#: training a loaded model (``force_reset``), so they are dropped.
_DROPPED = (
    "_last_obs",
    "_last_original_obs",
    "_last_episode_starts",
    "ep_info_buffer",
    "ep_success_buffer",
)
_SCHEDULES = ("learning_rate", "lr_schedule", "clip_range", "clip_range_vf")
_CLASS_REPR = re.compile(r"<class '([A-Za-z_][\w.]*)'>")
_METHOD_REPR = re.compile(r"<function ([A-Za-z_]\w*)\.[A-Za-z_]\w* at 0x[0-9a-fA-F]+>")
_FLOAT = r"([-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?|inf|nan))"
_FLOAT_ONLY = re.compile(_FLOAT)
_CONSTANT = re.compile(rf"(?:FloatSchedule\()?ConstantSchedule\(val={_FLOAT}\)\)?")
_LINEAR = re.compile(
    rf"(?:FloatSchedule\()?LinearSchedule\(start={_FLOAT}, end={_FLOAT}, "
    rf"end_fraction={_FLOAT}\)\)?"
)


# ------------------------------------------------------------------- allow-lists
def _allowed_class(qualified: str) -> type[Any] | None:
    """The class named ``module.Name`` if it is on the allow-list, else None.

    Allowed: torch activation modules, torch optimizers, SB3 feature extractors and the
    SB3 rollout/replay buffers. Names are looked up on those modules (nothing imported
    from the name), and the class must report exactly that module and name.
    """
    import stable_baselines3.common.buffers as buffers
    import stable_baselines3.common.torch_layers as layers
    import torch

    module, _, name = qualified.rpartition(".")
    candidates: list[tuple[Any, type[Any]]] = [
        (torch.nn, torch.nn.Module),
        (torch.optim, torch.optim.Optimizer),
        (layers, layers.BaseFeaturesExtractor),
        (buffers, buffers.BaseBuffer),
    ]
    for namespace, base in candidates:
        cls = getattr(namespace, name, None)
        if (
            isinstance(cls, type)
            and issubclass(cls, base)
            and cls.__module__ == module
            and cls.__name__ == name
            and (namespace is not torch.nn or cls.__module__ == "torch.nn.modules.activation")
        ):
            return cls
    return None


def _recorded_class_name(item: Mapping[str, Any]) -> str | None:
    """``module.Name`` of a pickled class, from the readable fields SB3 writes beside the
    blob (``__module__`` and the method reprs ``<function Name.meth at 0x...>``)."""
    module = item.get("__module__")
    if not isinstance(module, str):
        return None
    names = {
        m.group(1)
        for v in item.values()
        if isinstance(v, str) and (m := _METHOD_REPR.fullmatch(v)) is not None
    }
    if len(names) != 1:
        return None
    return f"{module}.{names.pop()}"


@functools.cache
def _algo_attributes(algo: str) -> tuple[dict[str, Any], frozenset[str]]:
    """(attributes of a model of ``algo`` with their default values, the algorithm's
    own constructor hyperparameters).

    From a fresh model on a 1-d Box env: a ``data`` key must be one of the first, a
    plain value must have the default's kind (bool, number), and every name of the
    second set must be present.
    """

    class _Spaces(gym.Env[Any, Any]):
        observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    cls = algo_class(algo)
    extra = {"buffer_size": 1} if algo in ("sac", "td3") else {"n_steps": 2, "batch_size": 2}
    if algo == "a2c":
        extra.pop("batch_size")
    fresh = cls("MlpPolicy", _Spaces(), device="cpu", **extra)
    attrs = dict(fresh.__dict__)
    params = frozenset(inspect.signature(cls.__init__).parameters)
    return attrs, frozenset(p for p in params & set(attrs) if p not in ("env", "policy", "device"))


def _kind(value: Any) -> str | None:
    """``"bool"``, ``"number"`` or ``"mapping"`` for the values whose kind is checked,
    else None."""
    if isinstance(value, Mapping):
        return "mapping"
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return "number"
    return None


#: Modules whose names may appear in the pickle blobs of an SB3 ``data`` member (the
#: types SB3 writes there). The blobs are never unpickled; a name from anywhere else
#: (``os``, ``builtins``, ``subprocess``, cloudpickle's function rebuilding, ...) marks a
#: file that was made to run code, and it is refused.
_BLOB_MODULES = (
    "numpy",
    "gymnasium.spaces",
    "collections",
    "stable_baselines3",
    "torch.nn.modules.activation",
    "torch.optim",
)
_STRING_OPS = frozenset(
    {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "SHORT_BINSTRING",
     "BINSTRING", "STRING"}
)  # fmt: skip


def pickle_globals(blob: bytes) -> list[str]:
    """Every ``module.name`` a pickle would import, found by parsing it with
    :func:`pickletools.genops` (nothing is executed). A name built at load time, which
    static parsing cannot tell, is returned as ``"?"``.

    Raises
    ------
    ValueError
        If ``blob`` is not a well-formed pickle.
    """
    found: list[str] = []
    pushed: list[str | None] = []  # strings pushed so far (None: a non-string value)
    memo: dict[int, str | None] = {}
    for op, arg, _ in pickletools.genops(blob):
        name, index = op.name, arg if isinstance(arg, int) else -1
        if name in _STRING_OPS:
            pushed.append(arg if isinstance(arg, str) else None)
        elif name == "MEMOIZE":
            memo[len(memo)] = pushed[-1] if pushed else None
        elif name in ("PUT", "BINPUT", "LONG_BINPUT"):
            memo[index] = pushed[-1] if pushed else None
        elif name in ("GET", "BINGET", "LONG_BINGET"):
            pushed.append(memo.get(index))
        elif name == "STACK_GLOBAL":
            module, attr = (pushed[-2], pushed[-1]) if len(pushed) >= 2 else (None, None)
            found.append(f"{module}.{attr}" if module and attr else "?")
        elif name in ("GLOBAL", "INST"):
            module, _, attr = str(arg).partition(" ")
            found.append(f"{module}.{attr}")
        elif name in ("EXT1", "EXT2", "EXT4"):
            found.append("?")  # the copyreg extension registry: not resolvable here
        else:
            pushed.append(None)
    return found


def _check_blobs(path: Path, data: Mapping[str, Any]) -> None:
    """Refuse ``data`` if a pickle blob names anything outside :data:`_BLOB_MODULES`."""
    for key, item in data.items():
        if not (isinstance(item, Mapping) and ":serialized:" in item):
            continue
        try:
            blob = base64.b64decode(str(item[":serialized:"]).encode("ascii"), validate=True)
            names = pickle_globals(blob)
        except (binascii.Error, UnicodeEncodeError, ValueError) as exc:
            raise _fail(path, f"entry {key!r} is not a well-formed pickle blob: {exc}") from None
        bad = [n for n in names if not any(n == m or n.startswith(m + ".") for m in _BLOB_MODULES)]
        if bad:
            raise _fail(
                path,
                f"entry {key!r} is a pickle that would call {sorted(set(bad))}: the file "
                "was made to run code when loaded, and is refused (nothing was executed)",
            )


# ---------------------------------------------------------------------- decoders
def _fail(where: Path, msg: str) -> CorruptFileError:
    return CorruptFileError(f"{where}: {msg}")


def _box(where: Path, key: str, item: Mapping[str, Any]) -> spaces.Box:
    if item.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        raise _fail(where, f"{key} is a {item.get(':type:')!r}; only Box spaces can be loaded")
    recorded = item.get("_shape")
    try:
        shape = json.loads(recorded) if isinstance(recorded, str) else recorded
        if not isinstance(shape, list) or not shape:
            raise ValueError
        dims = tuple(int(d) for d in shape)
        if any(type(s) is not int or s < 1 for s in shape):
            raise ValueError
        dtype = np.dtype(str(item.get("dtype")))
        if dtype not in (np.float32, np.float64):
            raise ValueError
        low, high = (_bounds(item, name, dims, dtype) for name in ("low", "high"))
        if not np.all(low <= high):
            raise ValueError
    except (TypeError, ValueError, json.JSONDecodeError):
        raise _fail(
            where,
            f"{key} is not a Box with a float dtype and readable bounds (recorded: shape "
            f"{item.get('_shape')!r}, dtype {item.get('dtype')!r}, bounds "
            f"{item.get('low')!r}..{item.get('high')!r})",
        ) from None
    return spaces.Box(low, high, dims, dtype)


def _bounds(item: Mapping[str, Any], name: str, dims: tuple[int, ...], dtype: Any) -> Any:
    """``low``/``high`` of a recorded Box: the scalar ``<name>_repr`` if SB3 wrote one,
    else the printed array (numpy's 8 significant digits; exact for the +-inf and +-1
    bounds of this project's spaces). Raises ValueError if unreadable."""
    scalar = item.get(f"{name}_repr")
    if isinstance(scalar, str) and _FLOAT_ONLY.fullmatch(scalar.strip()):
        values = np.full(dims, float(scalar), dtype=dtype)
    else:
        text = item.get(name)
        if not isinstance(text, str) or "..." in text:
            raise ValueError(f"{name} not recorded in full")
        tokens = text.replace("[", " ").replace("]", " ").split()
        if len(tokens) != math.prod(dims) or not all(_FLOAT_ONLY.fullmatch(t) for t in tokens):
            raise ValueError(f"{name} {text!r} does not match the shape {dims}")
        values = np.asarray([float(t) for t in tokens], dtype=dtype).reshape(dims)
    if np.isnan(values).any():
        raise ValueError(f"{name} is NaN")
    return values


def _schedule(where: Path, key: str, item: Any) -> Any:
    """Constant/linear SB3 schedule (or a plain number) from its recorded repr."""
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    if isinstance(item, (int, float)) and not isinstance(item, bool):
        return FloatSchedule(float(item))
    text = None
    if isinstance(item, Mapping) and item.get(":type:") == (
        "<class 'stable_baselines3.common.utils.FloatSchedule'>"
    ):
        text = item.get("value_schedule")
    if isinstance(text, str):
        if m := _CONSTANT.fullmatch(text):
            return FloatSchedule(ConstantSchedule(float(m.group(1))))
        if m := _LINEAR.fullmatch(text):
            start, end, frac = (float(g) for g in m.groups())
            return FloatSchedule(LinearSchedule(start, end, frac))
    what = text or (item.get(":type:") if isinstance(item, Mapping) else item)
    raise _fail(
        where,
        f"{key} is a pickled schedule {what!r}; only constant and linear SB3 schedules "
        "can be loaded without running code",
    )


def _plain_value(where: Path, key: str, value: Any) -> Any:
    """A readable ``policy_kwargs`` value: JSON as is, ``<class '...'>`` through the
    allow-list, a Python literal (``{'alpha': 0.99}``) through :func:`ast.literal_eval`."""
    if not isinstance(value, str):
        return value
    if m := _CLASS_REPR.fullmatch(value):
        cls = _allowed_class(m.group(1))
        if cls is None:
            raise _fail(where, f"policy_kwargs.{key} names {m.group(1)}, which is not allowed")
        return cls
    if value[:1] in "{[(":
        try:
            return ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise _fail(where, f"policy_kwargs.{key} = {value!r} is not plain data") from None
    return value


def _policy_kwargs(where: Path, item: Any) -> dict[str, Any]:
    if not isinstance(item, Mapping):
        raise _fail(where, f"policy_kwargs is {type(item).__name__}, not a mapping")
    if ":serialized:" in item and item.get(":type:") != "<class 'dict'>":
        raise _fail(where, f"policy_kwargs is a pickled {item.get(':type:')!r}")
    return {
        k: _plain_value(where, k, v)
        for k, v in item.items()
        if k not in (":type:", ":serialized:")
    }


# ------------------------------------------------------------------------ reader
def _read_archive(path: Path) -> tuple[bytes, dict[str, Any]]:
    """The archive's bytes (read once: what is checked is what is loaded) and its data."""
    check_zip(path, members=("data", "policy.pth"))
    raw = path.read_bytes()
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            names = zf.namelist()
            odd = [n for n in names if n not in _TEXT_MEMBERS and not n.endswith(".pth")]
            if odd or any("/" in n for n in names):
                raise _fail(path, f"unexpected members {odd or names} in an SB3 model zip")
            text = zf.read("data").decode("utf-8")
    except (zipfile.BadZipFile, UnicodeDecodeError, KeyError, OSError) as exc:
        raise _fail(path, f"not a readable SB3 model zip (corrupt?): {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(path, f"the member 'data' is not valid JSON (corrupt?): {exc.msg}") from None
    if not isinstance(data, dict):
        raise _fail(path, f"the member 'data' is a JSON {type(data).__name__}, not an object")
    _check_blobs(path, data)
    return raw, data


def _custom_objects(
    path: Path, algo: str, data: Mapping[str, Any], algo_kwargs: Mapping[str, Any]
) -> dict[str, Any]:
    """Every pickled entry of ``data`` rebuilt from plain data (see the module docstring)."""
    cls = algo_class(algo)
    policy = str(algo_kwargs.get("policy", "MlpPolicy"))
    if policy not in _POLICIES:
        raise _fail(path, f"policy {policy!r} cannot be loaded safely; choose one of {_POLICIES}")
    policy_class = cls.policy_aliases[policy]
    expected = f"{policy_class.__module__}.{policy_class.__name__}"
    item = data.get("policy_class")
    recorded = _recorded_class_name(item) if isinstance(item, Mapping) else None
    if recorded != expected:
        raise _fail(
            path,
            f"the model's policy class is {recorded or 'not recorded'}, but {algo.upper()} "
            f"uses {expected}: the file does not hold a {algo.upper()} model",
        )
    attrs, own = _algo_attributes(algo)
    unknown = sorted(set(data) - set(attrs))
    missing = sorted(own - set(data))
    if unknown or missing:
        raise _fail(
            path,
            f"its entries do not match {algo.upper()} (unknown: {unknown}, missing: {missing}); "
            "is the algorithm in agent.json right?",
        )
    wrong = sorted(
        k
        for k, v in data.items()
        if not (isinstance(v, Mapping) and ":serialized:" in v)
        and _kind(attrs[k])
        and _kind(v) != _kind(attrs[k])
    )
    if wrong:
        raise _fail(
            path,
            "entries of the wrong kind: "
            + ", ".join(f"{k} = {data[k]!r} (expected a {_kind(attrs[k])})" for k in wrong),
        )
    objects: dict[str, Any] = {"policy_class": policy_class}
    for key in ("observation_space", "action_space"):
        value = data.get(key)
        if not isinstance(value, Mapping):
            raise _fail(path, f"{key} is missing")
        objects[key] = _box(path, key, value)
    for key in _DROPPED:
        objects[key] = None
    for key, value in data.items():
        if key in objects or not (isinstance(value, Mapping) and ":serialized:" in value):
            continue
        if key in _SCHEDULES:
            objects[key] = _schedule(path, key, value)
        elif key == "policy_kwargs":
            objects[key] = _policy_kwargs(path, value)
        elif key in ("rollout_buffer_class", "replay_buffer_class"):
            name = _recorded_class_name(value)
            buffer = _allowed_class(name) if name else None
            if buffer is None:
                raise _fail(path, f"{key} {name or '(not recorded)'} is not an SB3 buffer")
            objects[key] = buffer
        elif key == "train_freq":
            # a namedtuple: nothing readable is recorded; SB3 converts the raw value
            default = inspect.signature(cls.__init__).parameters["train_freq"].default
            raw = algo_kwargs.get("train_freq", default)
            objects[key] = tuple(raw) if isinstance(raw, list) else raw  # JSON has no tuple
        else:
            raise _fail(
                path,
                f"entry {key!r} is a pickled {value.get(':type:')!r}; it is not unpickled "
                "(loading runs no code from files) and cannot be rebuilt from plain data",
            )
    return objects


def _check_against_config(
    path: Path,
    objects: Mapping[str, Any],
    data: Mapping[str, Any],
    config_kwargs: Mapping[str, Any],
) -> None:
    """The zip's ``policy_kwargs`` must agree with the run's recorded ones."""
    if "policy_kwargs" not in config_kwargs:
        return
    stored = objects.get("policy_kwargs", data.get("policy_kwargs")) or {}
    wanted = resolve_policy_kwargs(config_kwargs.get("policy_kwargs"))
    diff = sorted(k for k, v in wanted.items() if stored.get(k) != v)
    if diff:
        raise _fail(
            path,
            f"policy_kwargs {diff} differ from the recorded configuration "
            f"({ {k: stored.get(k) for k in diff} } vs { {k: wanted[k] for k in diff} })",
        )


def load_sb3_model(
    path: str | Path,
    algo: str,
    *,
    algo_kwargs: Mapping[str, Any] | None = None,
    env: Any = None,
    device: str = "cpu",
    **kwargs: Any,
) -> Any:
    """Load an SB3 ``model.zip`` without unpickling anything (see the module docstring).

    Parameters
    ----------
    path : path
        The zip.
    algo : str
        The algorithm the file is expected to hold (checked against it).
    algo_kwargs : mapping, optional
        The run's recorded algorithm kwargs (``TrainConfig.algo_kwargs`` plus
        ``policy``): the source of ``train_freq`` and the reference ``policy_kwargs``.
    env : VecEnv or gym.Env, optional
        Env to continue training on (its spaces must match the model's).
    device : str
        Torch device.
    **kwargs
        Passed to SB3's ``load`` (e.g. ``tensorboard_log``).

    Returns
    -------
    stable_baselines3.common.base_class.BaseAlgorithm

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If the file is damaged, holds another algorithm, or needs code to be loaded.
    ValueError
        For an unknown ``algo``.
    """
    p = Path(path)
    cls = algo_class(algo)
    config_kwargs = dict(algo_kwargs or {})
    raw, data = _read_archive(p)
    objects = _custom_objects(p, algo, data, config_kwargs)
    _check_against_config(p, objects, data, config_kwargs)
    load: Callable[..., Any] = cls.load
    try:
        return load(io.BytesIO(raw), env=env, device=device, custom_objects=objects, **kwargs)
    except CorruptFileError:
        raise
    except (MemoryError, RecursionError):
        raise
    except Exception as exc:
        # whatever SB3/torch raise while building from this file (bad shapes, a member
        # torch.load(weights_only=True) refuses, ...) is a fault of the file
        kind = (
            "refused by torch.load(weights_only=True)"
            if isinstance(exc, pickle.UnpicklingError)
            else "corrupt or mismatched?"
        )
        raise _fail(p, f"cannot load the model ({kind}): {type(exc).__name__}: {exc}") from exc
