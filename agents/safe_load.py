"""Load a Stable-Baselines3 ``model.zip`` without running code from the file.

An SB3 zip holds ``data`` (JSON) and the torch weights (``*.pth``). Some ``data`` entries
(the policy class, the spaces, the schedules, ...) are cloudpickle blobs, and SB3's own
``load`` unpickles them: a crafted file runs arbitrary code. :func:`load_sb3_model`
never unpickles. It

1. reads the archive once, through :func:`agents.io.open_zip`: the directory is checked
   before any member is read (no encryption, stored or deflated, uncompressed sizes
   within :data:`~agents.io.MAX_ZIP_MEMBER_BYTES` per member, ``data`` within
   :data:`~agents.io.MAX_JSON_BYTES`, the small members within 1 MiB, all within
   :data:`~agents.io.MAX_ZIP_TOTAL_BYTES`), then the members (``data`` and ``policy.pth``
   present; nothing but ``data``, SB3's two text files and the ``.pth`` files SB3 saves
   for the algorithm, :data:`STATE_DICTS`); the ``.pth`` files are torch zips whose
   records must be stored and fit in the member;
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
   schedules are constant or linear from their recorded repr or fields (RL-Zoo's
   ``ConstantSchedule`` and ``lin_<x>`` schedules included), ``policy_kwargs`` classes
   are torch activations/optimizers or SB3 extractors named in the zip, ``train_freq``
   comes from the run's configuration; buffers of the last rollout are dropped
   (SB3 resets the env before training anyway); anything else is refused;
5. bounds what SB3 will build by the bytes present, before it builds anything: every
   space has at most one element per 4 bytes of weights in ``policy.pth``, the
   architecture (``net_arch``, ``n_critics``) needs no more float32 parameters than
   ``policy.pth`` holds (so a width of 12,000 in a 100 kB file is refused, not built),
   the features extractor is SB3's ``FlattenExtractor``, the rollout or replay buffer
   stays within :data:`MAX_BUFFER_BYTES`, and ``pytorch_variables.pth`` (read with
   ``torch.load(weights_only=True)``) holds only the variables SB3 saves for the
   algorithm (:data:`TORCH_VARIABLES`; SB3 sets them by name with ``setattr``);
6. hands SB3 the rebuilt entries as ``custom_objects`` (so SB3 unpickles nothing) and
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
import math
import pickle  # only for its exception class: nothing is unpickled here
import pickletools
import re
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.io import (
    MAX_JSON_BYTES,
    MAX_ZIP_TOTAL_BYTES,
    CorruptFileError,
    open_zip,
    parse_json,
)
from agents.zoo import ALGOS, algo_class, resolve_policy_kwargs
from rotor_gym.extras import require

# torch and SB3 are imported where used (slow imports); check up front that they exist
require("agents.safe_load (loading SB3 agents)", "torch", "stable_baselines3")

__all__ = [
    "ALGOS",
    "MAX_BUFFER_BYTES",
    "STATE_DICTS",
    "TORCH_VARIABLES",
    "SB3ZipInfo",
    "algo_class",
    "describe_sb3_zip",
    "load_sb3_model",
    "pickle_globals",
    "resolve_policy_kwargs",
]

#: Policies that can be rebuilt (the observations are flat vectors).
_POLICIES = ("MlpPolicy",)
#: Members of an SB3 zip besides ``*.pth``.
_TEXT_MEMBERS = ("data", "_stable_baselines3_version", "system_info.txt")
#: The state dicts SB3 saves for each algorithm, one ``<name>.pth`` each (the first list
#: of ``_get_torch_save_params()``; SAC's ``ent_coef_optimizer`` only with a learned
#: entropy coefficient).
STATE_DICTS: dict[str, tuple[str, ...]] = {
    "ppo": ("policy", "policy.optimizer"),
    "a2c": ("policy", "policy.optimizer"),
    "sac": ("policy", "actor.optimizer", "critic.optimizer", "ent_coef_optimizer"),
    "td3": ("policy", "actor.optimizer", "critic.optimizer"),
}
#: The variables SB3 saves in ``pytorch_variables.pth`` for each algorithm (the second
#: list of ``_get_torch_save_params()``): SAC's entropy coefficient, ``log_ent_coef``
#: when learned, ``ent_coef_tensor`` when fixed; none for the others. SB3 sets every
#: name it finds there on the model with ``setattr``, so no other name is accepted.
TORCH_VARIABLES: dict[str, tuple[str, ...]] = {
    "ppo": (),
    "a2c": (),
    "sac": ("log_ent_coef", "ent_coef_tensor"),
    "td3": (),
}
#: Largest uncompressed size of the small members (``pytorch_variables.pth``, SB3's
#: text files), in bytes.
_SMALL_MEMBER_BYTES = 2**20
_MEMBER_LIMITS = {
    "data": MAX_JSON_BYTES,
    "pytorch_variables.pth": _SMALL_MEMBER_BYTES,
    "_stable_baselines3_version": _SMALL_MEMBER_BYTES,
    "system_info.txt": _SMALL_MEMBER_BYTES,
}
#: Largest rollout/replay buffer a loaded model may allocate, in bytes (SB3 allocates it
#: on load; numpy commits the memory only as it fills). A SAC buffer of 10^6
#: transitions of 1,000 float64 observations is 16 GiB.
MAX_BUFFER_BYTES = 16 * 2**30
#: Bytes of a float32 parameter: the weights bound the parameters by their bytes.
_PARAM_BYTES = 4
#: Longest Python literal read from ``policy_kwargs`` (``{'alpha': 0.99, ...}``).
_MAX_LITERAL = 1000
#: Most opcodes in one pickle blob of ``data`` (an SB3 Box is about 100, a full episode
#: buffer about 2,000); parsing more costs seconds.
_MAX_PICKLE_OPS = 100_000
#: SB3's default ``net_arch`` of each algorithm's ``MlpPolicy``.
_DEFAULT_NET_ARCH = {"ppo": [64, 64], "a2c": [64, 64], "sac": [256, 256], "td3": [400, 300]}
_STORAGE_RECORD = re.compile(r"[^/]+/data/\d+")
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
_SIMPLE_LINEAR = re.compile(
    rf"(?:FloatSchedule\()?SimpleLinearSchedule\(initial_value={_FLOAT}\)\)?"
)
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
#: Single classes allowed in a blob besides :data:`_BLOB_MODULES`: RL-Zoo's linear
#: schedule (its ``lin_<x>`` hyperparameters), rebuilt as SB3's ``LinearSchedule``.
_BLOB_NAMES = ("rl_zoo3.utils.SimpleLinearSchedule",)
_STRING_OPS = frozenset(
    {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "SHORT_BINSTRING",
     "BINSTRING", "STRING"}
)  # fmt: skip


def pickle_globals(blob: bytes, max_ops: int = _MAX_PICKLE_OPS) -> list[str]:
    """Every ``module.name`` a pickle would import, found by parsing it with
    :func:`pickletools.genops` (nothing is executed). A name built at load time, which
    static parsing cannot tell, is returned as ``"?"``.

    Raises
    ------
    ValueError
        If ``blob`` is not a well-formed pickle or has more than ``max_ops`` opcodes.
    """
    found: list[str] = []
    pushed: list[str | None] = []  # strings pushed so far (None: a non-string value)
    memo: dict[int, str | None] = {}
    for count, (op, arg, _) in enumerate(pickletools.genops(blob)):
        if count >= max_ops:
            raise ValueError(f"more than {max_ops} opcodes")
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
        bad = [
            n
            for n in names
            if n not in _BLOB_NAMES
            and not any(n == m or n.startswith(m + ".") for m in _BLOB_MODULES)
        ]
        if bad:
            raise _fail(
                path,
                f"entry {key!r} is a pickle that would call {sorted(set(bad))}: the file "
                "was made to run code when loaded, and is refused (nothing was executed)",
            )


# ---------------------------------------------------------------------- decoders
def _fail(where: Path, msg: str) -> CorruptFileError:
    return CorruptFileError(f"{where}: {msg}")


def _box(where: Path, key: str, item: Mapping[str, Any], max_elements: int) -> spaces.Box:
    """The Box recorded in ``item``, refused before it is allocated if it has more than
    ``max_elements`` elements."""
    if item.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        raise _fail(where, f"{key} is a {item.get(':type:')!r}; only Box spaces can be loaded")
    recorded = item.get("_shape")
    try:
        shape = (
            parse_json(recorded, f"{where}: {key}._shape")
            if isinstance(recorded, str)
            else recorded
        )
        if not isinstance(shape, list) or not shape:
            raise ValueError
        if any(type(s) is not int or s < 1 for s in shape):
            raise ValueError
        dims = tuple(shape)
        if math.prod(dims) > max_elements:
            raise _fail(
                where,
                f"{key} has the shape {list(dims)} ({math.prod(dims)} elements), more than "
                f"the weights in policy.pth could use (at most {max_elements}, one per "
                f"{_PARAM_BYTES} bytes): refused before allocating it",
            )
        dtype = np.dtype(str(item.get("dtype")))
        if dtype not in (np.float32, np.float64):
            raise ValueError
        low, high = (_bounds(item, name, dims, dtype) for name in ("low", "high"))
        if not np.all(low <= high):
            raise ValueError
    except CorruptFileError:
        raise
    except (TypeError, ValueError):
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


def _numbers(item: Mapping[str, Any], *names: str) -> list[float] | None:
    """The recorded fields ``names`` of ``item`` if all are plain numbers, else None."""
    values = [item.get(n) for n in names]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values]  # type: ignore[arg-type]
    return None


def _schedule(where: Path, key: str, item: Any) -> Any:
    """Constant/linear SB3 schedule (or a plain number) from its recorded repr or fields.

    Besides SB3's ``FloatSchedule`` (recorded with the repr of what it wraps), a
    ``ConstantSchedule`` or ``LinearSchedule`` given as the hyperparameter itself (RL-Zoo
    passes ``ConstantSchedule(x)`` for a number) is rebuilt from its recorded fields, and
    RL-Zoo's ``SimpleLinearSchedule(x)`` (``lin_<x>``, ``progress_remaining * x``) as
    ``LinearSchedule(x, 0, 1)``, the same function.
    """
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    if isinstance(item, (int, float)) and not isinstance(item, bool):
        return FloatSchedule(float(item))
    kind = item.get(":type:") if isinstance(item, Mapping) else None
    fields = {
        "<class 'stable_baselines3.common.utils.ConstantSchedule'>": ("val",),
        "<class 'stable_baselines3.common.utils.LinearSchedule'>": (
            "start",
            "end",
            "end_fraction",
        ),
        "<class 'rl_zoo3.utils.SimpleLinearSchedule'>": ("initial_value",),
    }.get(str(kind))
    if fields is not None and isinstance(item, Mapping):
        values = _numbers(item, *fields)
        if values is not None and all(math.isfinite(v) for v in values):
            if len(values) == 1 and "SimpleLinear" in str(kind):
                return LinearSchedule(values[0], 0.0, 1.0)
            if len(values) == 1:
                return ConstantSchedule(values[0])
            if values[2] > 0.0:
                return LinearSchedule(*values)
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
        if m := _SIMPLE_LINEAR.fullmatch(text):  # RL-Zoo's lin_<x>: p * x
            return FloatSchedule(LinearSchedule(float(m.group(1)), 0.0, 1.0))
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
            if len(value) > _MAX_LITERAL:
                raise ValueError(f"longer than {_MAX_LITERAL} characters")
            return ast.literal_eval(value)
        except (ValueError, SyntaxError, TypeError, RecursionError, MemoryError):
            raise _fail(where, f"policy_kwargs.{key} = {value[:80]!r} is not plain data") from None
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
def _storage_bytes(where: Path, name: str, blob: bytes) -> int:
    """Bytes of tensor data in the torch zip ``blob`` (the member ``name``): the sum of
    its storage records, each stored (torch writes them so) within the blob's bytes."""
    with open_zip(
        blob, f"{where}: {name}", max_total=len(blob), methods=(zipfile.ZIP_STORED,)
    ) as inner:
        return sum(inner.size(n) for n in inner.names if _STORAGE_RECORD.fullmatch(n))


def _read_archive(path: Path) -> tuple[bytes, dict[str, Any], dict[str, bytes]]:
    """The archive's bytes (read once: what is checked is what is loaded), its data and
    its ``.pth`` members."""
    if not path.is_file():
        raise FileNotFoundError(f"no such model/checkpoint file: {path}")
    if path.stat().st_size > MAX_ZIP_TOTAL_BYTES:
        raise _fail(
            path, f"{path.stat().st_size} bytes is larger than any model this package loads"
        )
    raw = path.read_bytes()
    with open_zip(raw, str(path), limits=_MEMBER_LIMITS) as z:
        names = z.names
        missing = sorted({"data", "policy.pth"} - set(names))
        if missing:
            raise _fail(
                path,
                f"corrupt or truncated: it lacks the member(s) {missing} (holds {sorted(names)})",
            )
        odd = [n for n in names if n not in _TEXT_MEMBERS and not n.endswith(".pth")]
        if odd or any("/" in n for n in names):
            raise _fail(path, f"unexpected members {odd or names} in an SB3 model zip")
        members = {n: z.read(n) for n in names}  # every CRC checked
    data = parse_json(members["data"], f"{path}: the member 'data'")
    if not isinstance(data, dict):
        raise _fail(path, f"the member 'data' is a JSON {type(data).__name__}, not an object")
    _check_blobs(path, data)
    return raw, data, {n: b for n, b in members.items() if n.endswith(".pth")}


def _custom_objects(
    path: Path,
    algo: str,
    data: Mapping[str, Any],
    algo_kwargs: Mapping[str, Any],
    max_elements: int,
) -> dict[str, Any]:
    """Every pickled entry of ``data`` rebuilt from plain data (see the module docstring);
    a space with more than ``max_elements`` elements is refused before it is built."""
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
        objects[key] = _box(path, key, value, max_elements)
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


def _positive_int(where: Path, what: str, value: Any) -> int:
    if type(value) is not int or value < 1:
        raise _fail(where, f"{what} is {value!r}, not a positive integer")
    return value


def _chains(where: Path, algo: str, net_arch: Any) -> tuple[list[int], list[int]]:
    """The hidden widths of the actor and of one critic/value network."""
    arch = _DEFAULT_NET_ARCH[algo] if net_arch is None else net_arch
    if isinstance(arch, list) and arch and isinstance(arch[0], Mapping):
        arch = arch[0]  # the format of SB3 < 1.8, converted by SB3's load
    critic = "vf" if algo in ("ppo", "a2c") else "qf"
    if isinstance(arch, list):
        actor, value = arch, arch
    elif isinstance(arch, Mapping) and set(arch) <= {"pi", critic}:
        actor, value = arch.get("pi", []), arch.get(critic, [])
    else:
        raise _fail(
            where, f"policy_kwargs net_arch {net_arch!r} is not an SB3 {algo.upper()} net_arch"
        )
    if not (isinstance(actor, list) and isinstance(value, list)):
        raise _fail(where, f"policy_kwargs net_arch {net_arch!r} is not a list of widths")
    for w in (*actor, *value):
        _positive_int(where, "a width in policy_kwargs net_arch", w)
    return actor, value


def _mlp_parameters(n_in: int, widths: list[int]) -> int:
    """Weights and biases of the hidden layers ``n_in -> widths[0] -> ...``."""
    total = 0
    for w in widths:
        total += n_in * w + w
        n_in = w
    return total


def _check_build(
    path: Path,
    algo: str,
    data: Mapping[str, Any],
    objects: Mapping[str, Any],
    weights: Mapping[str, bytes],
    stored: int,
) -> None:
    """Refuse, before SB3 builds anything, what the bytes present cannot back (see the
    module docstring, step 5)."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    allowed = {"pytorch_variables.pth", *(f"{n}.pth" for n in STATE_DICTS[algo])}
    odd = sorted(set(weights) - allowed)
    if odd:
        raise _fail(
            path,
            f"unexpected members {odd}: SB3 saves only {sorted(allowed)} for {algo.upper()}",
        )
    n_obs = math.prod(objects["observation_space"].shape)
    n_act = math.prod(objects["action_space"].shape)
    kwargs = objects.get("policy_kwargs", data.get("policy_kwargs")) or {}
    if not isinstance(kwargs, Mapping):
        raise _fail(path, f"policy_kwargs is {type(kwargs).__name__}, not a mapping")
    extractor = kwargs.get("features_extractor_class", FlattenExtractor)
    if extractor is not FlattenExtractor:
        raise _fail(
            path,
            f"features_extractor_class {extractor!r}: only FlattenExtractor (MlpPolicy on "
            "flat observations) can be loaded",
        )
    actor, value = _chains(path, algo, kwargs.get("net_arch"))
    if algo in ("ppo", "a2c"):
        needed = _mlp_parameters(n_obs, actor) + _mlp_parameters(n_obs, value)
    else:
        critics = _positive_int(path, "policy_kwargs n_critics", kwargs.get("n_critics", 2))
        needed = _mlp_parameters(n_obs, actor) + critics * _mlp_parameters(n_obs + n_act, value)
    if needed * _PARAM_BYTES > stored:
        raise _fail(
            path,
            f"its architecture (net_arch {kwargs.get('net_arch')!r} on {n_obs} observations) "
            f"has at least {needed} parameters ({needed * _PARAM_BYTES} bytes), but policy.pth "
            f"holds {stored} bytes of weights: the architecture does not match the stored "
            "weights (refused before building the policy)",
        )
    if algo in ("ppo", "a2c"):
        steps = _positive_int(path, "n_steps", data.get("n_steps"))
        transitions, per = (
            steps * _positive_int(path, "n_envs", data.get("n_envs")),
            n_obs + n_act + 6,
        )
    else:
        transitions, per = (
            _positive_int(path, "buffer_size", data.get("buffer_size")),
            2 * n_obs + n_act + 3,
        )
    if transitions * per * 8 > MAX_BUFFER_BYTES:
        raise _fail(
            path,
            f"its {'rollout' if algo in ('ppo', 'a2c') else 'replay'} buffer of {transitions} "
            f"transitions would take up to {transitions * per * 8} bytes, more than the "
            f"{MAX_BUFFER_BYTES // 2**30} GiB a loaded model may allocate",
        )
    if "pytorch_variables.pth" in weights:
        _check_torch_variables(path, algo, data, weights["pytorch_variables.pth"])


def _check_torch_variables(path: Path, algo: str, data: Mapping[str, Any], blob: bytes) -> None:
    """``pytorch_variables.pth`` must map the names SB3 saves for ``algo`` to scalars."""
    import torch

    where = f"{path}: pytorch_variables.pth"
    try:
        variables = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CorruptFileError(
            f"{where} cannot be read by torch.load(weights_only=True): {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(variables, dict):
        raise CorruptFileError(f"{where} holds a {type(variables).__name__}, not a dict")
    ent_coef = data.get("ent_coef")
    learned = isinstance(ent_coef, str) and ent_coef.startswith("auto")
    allowed = [v for v in TORCH_VARIABLES[algo] if (v == "log_ent_coef") == learned]
    odd = sorted(str(k) for k in variables if k not in allowed)
    if odd:
        raise CorruptFileError(
            f"{where} sets {odd} on the model; SB3 saves only {allowed} there for "
            f"{algo.upper()}{' with this ent_coef' if algo == 'sac' else ''}"
        )
    for name, tensor in variables.items():
        if tensor is not None and not (
            isinstance(tensor, torch.Tensor) and tensor.is_floating_point() and tensor.numel() == 1
        ):
            raise CorruptFileError(f"{where}: {name} is not a float scalar tensor")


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


class SB3ZipInfo(NamedTuple):
    """What :func:`describe_sb3_zip` reads from an SB3 zip without building anything."""

    #: The algorithm whose policy class and entries the zip holds (one of :data:`ALGOS`).
    algo: str
    #: The shape of the recorded observation space.
    observation_shape: tuple[int, ...]


def describe_sb3_zip(path: str | Path) -> SB3ZipInfo:
    """The algorithm and the observation shape of an SB3 zip, read as :func:`load_sb3_model`
    reads it (bounded, nothing unpickled, nothing built), for a zip that comes without
    the run's metadata.

    The algorithm is the one of :data:`ALGOS` whose ``MlpPolicy`` class the zip records
    and whose attributes are exactly the zip's entries (PPO and A2C share the policy
    class; their entries differ).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If the file is damaged, made to run code, or holds no model of :data:`ALGOS`.
    """
    p = Path(path)
    _, data, weights = _read_archive(p)
    item = data.get("policy_class")
    recorded = _recorded_class_name(item) if isinstance(item, Mapping) else None
    matches = []
    for algo in ALGOS:
        policy = algo_class(algo).policy_aliases["MlpPolicy"]
        if recorded != f"{policy.__module__}.{policy.__name__}":
            continue
        attrs, own = _algo_attributes(algo)
        if set(data) <= set(attrs) and own <= set(data):
            matches.append(algo)
    if len(matches) != 1:
        raise _fail(
            p,
            f"it holds no model of {', '.join(a.upper() for a in ALGOS)} with an MlpPolicy "
            f"(policy class {recorded or 'not recorded'})"
            if not matches
            else f"its entries fit several algorithms ({matches})",
        )
    space = data.get("observation_space")
    if not isinstance(space, Mapping):
        raise _fail(p, "observation_space is missing")
    stored = _storage_bytes(p, "policy.pth", weights["policy.pth"])
    box = _box(p, "observation_space", space, stored // _PARAM_BYTES)
    return SB3ZipInfo(matches[0], tuple(int(d) for d in box.shape))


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
    raw, data, weights = _read_archive(p)
    # every .pth is a torch zip (torch inflates deflated records, to any size): its
    # records must be stored and fit in its bytes
    storage = {name: _storage_bytes(p, name, blob) for name, blob in weights.items()}
    stored = storage["policy.pth"]
    objects = _custom_objects(p, algo, data, config_kwargs, stored // _PARAM_BYTES)
    _check_against_config(p, objects, data, config_kwargs)
    _check_build(p, algo, data, objects, weights, stored)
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
