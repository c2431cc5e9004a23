"""Kill-safe, resumable checkpoints of a training run, in files that load without running code.

A checkpoint at env step ``n`` is, in ``<run>/checkpoints/``::

    model_<n>.zip     the SB3 model (read back by :func:`agents.safe_load.load_sb3_model`)
    replay_<n>.npz    SAC/TD3 replay buffer: plain arrays (``.npy`` members, each header
                      checked against the model's buffer before its data is read)
    state_<n>.json    step, elapsed time, the python/numpy/torch RNG states and SB3's
                      episode statistics, as plain JSON
    latest.json       pointer to the newest complete checkpoint (written last)

Every file is written atomically (:mod:`agents.io`), so a kill at any moment leaves the
previous checkpoint intact; the two newest are kept. On resume, the temporary files of an
interrupted write are removed, and a damaged newest checkpoint is skipped with a warning
in favour of the one before it.
"""

from __future__ import annotations

import base64
import math
import random
import re
import warnings
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from agents.io import (
    CorruptFileError,
    atomic_path,
    atomic_write_json,
    open_zip,
    read_json,
    remove_stale_temporaries,
)

__all__ = [
    "Checkpoint",
    "Checkpointer",
    "load_replay_buffer",
    "restore_episode_stats",
    "rng_state",
    "save_replay_buffer",
    "set_rng_state",
]

_KEEP = 2
_STATE_FORMAT = "rotor-gym/checkpoint-state-v1"
_NAME = re.compile(r"model_(\d+)\.zip")
_REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
#: Largest ``.npy`` header accepted in a replay ``.npz`` (numpy writes 128 bytes).
_NPY_HEADER_BYTES = 4096
T = TypeVar("T")


# ------------------------------------------------------------------------ RNG state
def rng_state() -> dict[str, Any]:
    """The global RNG states SB3 draws from, as plain JSON data.

    ``python``: :func:`random.getstate`; ``numpy``: the legacy global ``RandomState``
    (SB3 seeds it) as its ``bit_generator`` state; ``torch``: the CPU generator's state
    bytes, base64-encoded.
    """
    import torch

    version, internal, gauss_next = random.getstate()
    np_state = np.random.get_state(legacy=False)  # noqa: NPY002  (SB3 seeds the legacy global RNG)
    assert isinstance(np_state, dict)
    return {
        "python": {"version": version, "state": list(internal), "gauss_next": gauss_next},
        "numpy": {
            "bit_generator": np_state["bit_generator"],
            "key": [int(k) for k in np_state["state"]["key"]],
            "pos": int(np_state["state"]["pos"]),
            "has_gauss": int(np_state["has_gauss"]),
            "gauss": float(np_state["gauss"]),
        },
        "torch": base64.b64encode(torch.get_rng_state().numpy().tobytes()).decode("ascii"),
    }


def _ints(value: Any, n: int, bits: int) -> list[int]:
    if not (isinstance(value, list) and len(value) == n):
        raise ValueError(f"expected a list of {n} integers")
    if not all(type(v) is int and 0 <= v < 2**bits for v in value):
        raise ValueError(f"expected {n} integers in [0, 2**{bits})")
    return value


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number, got {value!r}")
    return float(value)


def set_rng_state(state: Any, source: str = "RNG state") -> None:
    """Restore :func:`rng_state`'s output. Validated in full before anything is set.

    Raises
    ------
    CorruptFileError
        If ``state`` is not such a dict (``source`` names the file in the message).
    """
    import torch

    try:
        py, npy, tch = state["python"], state["numpy"], state["torch"]
        internal = tuple(_ints(py["state"], 625, 32))
        gauss_next = py["gauss_next"]
        if py["version"] != 3 or not (gauss_next is None or isinstance(gauss_next, float)):
            raise ValueError("unsupported python RNG state")
        if npy["bit_generator"] != "MT19937" or npy["has_gauss"] not in (0, 1):
            raise ValueError("unsupported numpy RNG state")
        pos = npy["pos"]
        if type(pos) is not int or not 0 <= pos <= 624:
            raise ValueError(f"numpy RNG pos {pos!r} is not in [0, 624]")
        np_state = {
            "bit_generator": "MT19937",
            "state": {"key": np.asarray(_ints(npy["key"], 624, 32), np.uint32), "pos": pos},
            "has_gauss": npy["has_gauss"],
            "gauss": _number(npy["gauss"]),
        }
        raw = base64.b64decode(str(tch).encode("ascii"), validate=True)
        if len(raw) != torch.get_rng_state().numel():
            raise ValueError(f"torch RNG state has {len(raw)} bytes")
        torch_state = torch.frombuffer(bytearray(raw), dtype=torch.uint8)
    except (KeyError, TypeError, ValueError, UnicodeEncodeError) as exc:
        raise CorruptFileError(f"{source} is not a valid RNG state: {exc}") from None
    random.setstate((3, internal, gauss_next))
    np.random.set_state(np_state)  # noqa: NPY002
    torch.set_rng_state(torch_state)


# --------------------------------------------------------------------- replay buffer
def save_replay_buffer(model: Any, path: Path) -> None:
    """Write the replay buffer of an off-policy ``model`` as plain arrays (``.npz``)."""
    from stable_baselines3.common.buffers import ReplayBuffer

    buf = model.replay_buffer
    if type(buf) is not ReplayBuffer:
        raise TypeError(f"only a plain ReplayBuffer can be checkpointed, not {type(buf).__name__}")
    arrays = {k: getattr(buf, k) for k in _REPLAY_ARRAYS if getattr(buf, k, None) is not None}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, pos=np.int64(buf.pos), full=np.bool_(buf.full), **arrays)


def _read_npy(z: Any, name: str, shape: tuple[int, ...], dtype: np.dtype[Any]) -> Any:
    """The array ``name`` of the checked archive ``z``; its header must give ``shape`` and
    ``dtype`` (checked before the data is read)."""
    where = f"{z.where}: {name}"
    with z.open(f"{name}.npy") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                header = np.lib.format.read_array_header_1_0(fh, _NPY_HEADER_BYTES)
            elif version == (2, 0):
                header = np.lib.format.read_array_header_2_0(fh, _NPY_HEADER_BYTES)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except (ValueError, EOFError, SyntaxError) as exc:
            raise CorruptFileError(f"{where} is not a .npy array: {exc}") from None
        got_shape, fortran, got_dtype = header
        if got_shape != shape or got_dtype != dtype:
            raise CorruptFileError(
                f"{where} is {got_dtype}{list(got_shape)}, the model's buffer {dtype}{list(shape)}"
            )
        nbytes = math.prod(shape) * dtype.itemsize
        raw = fh.read(nbytes + 1)
    if len(raw) != nbytes:
        raise CorruptFileError(f"{where} holds {len(raw)} bytes of data, not {nbytes}")
    return np.frombuffer(raw, dtype).reshape(shape, order="F" if fortran else "C")


def load_replay_buffer(model: Any, path: Path) -> Callable[[], None]:
    """Check ``path`` against ``model``'s replay buffer; return the function that fills it.

    The archive's directory and every ``.npy`` header are checked against the model's
    buffer (names, shapes, dtypes, sizes) before any array data is read, so a file can
    make this read no more than the buffer holds. Nothing is changed until the returned
    function is called, so a damaged file leaves the model as it was.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If it is not an ``.npz`` of arrays with the buffer's names, shapes and dtypes.
    """
    buf = model.replay_buffer
    if not path.is_file():
        raise FileNotFoundError(f"no replay buffer {path}")
    want: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {
        k: (tuple(getattr(buf, k).shape), getattr(buf, k).dtype)
        for k in _REPLAY_ARRAYS
        if getattr(buf, k, None) is not None
    }
    want["pos"] = ((), np.dtype(np.int64))
    want["full"] = ((), np.dtype(np.bool_))
    limits = {
        f"{k}.npy": _NPY_HEADER_BYTES + math.prod(shape) * dtype.itemsize
        for k, (shape, dtype) in want.items()
    }
    with open_zip(
        path, limits=limits, max_member=max(limits.values()), max_total=sum(limits.values())
    ) as z:
        if sorted(z.names) != sorted(limits):
            raise CorruptFileError(f"{path} holds {sorted(z.names)}, expected {sorted(limits)}")
        loaded = {k: _read_npy(z, k, shape, dtype) for k, (shape, dtype) in want.items()}
    pos, full = loaded.pop("pos"), loaded.pop("full")
    if not 0 <= int(pos) < buf.buffer_size:
        raise CorruptFileError(f"{path}: pos/full {pos!r}/{full!r} are not a buffer position")

    def fill() -> None:
        for k, array in loaded.items():
            getattr(buf, k)[...] = array
        buf.pos, buf.full = int(pos), bool(full)

    return fill


# ----------------------------------------------------------------------- checkpoints
@dataclass(frozen=True)
class Checkpoint:
    """One complete checkpoint: its step, the elapsed training time and its files."""

    step: int
    elapsed: float
    model: Path
    state: Path
    replay_buffer: Path | None

    def entry(self) -> dict[str, Any]:
        """The ``latest.json`` record (file names relative to the folder)."""
        d: dict[str, Any] = {
            "step": self.step,
            "elapsed": self.elapsed,
            "model": self.model.name,
            "state": self.state.name,
        }
        if self.replay_buffer is not None:
            d["replay_buffer"] = self.replay_buffer.name
        return d


def _plain(obj: Any) -> Any:
    """numpy scalars in SB3's episode records -> Python numbers (for JSON)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


class Checkpointer:
    """Writes, prunes and finds the checkpoints in ``<out_dir>/checkpoints``.

    Parameters
    ----------
    out_dir : path
        The run folder.
    off_policy : bool
        Whether the model has a replay buffer to save (SAC, TD3).
    """

    def __init__(self, out_dir: str | Path, off_policy: bool) -> None:
        self.dir = Path(out_dir) / "checkpoints"
        self.off_policy = off_policy

    def remove_stale_temporaries(self) -> list[Path]:
        """Delete what a write killed half-way left (``.model_<n>.zip.*.tmp``, ...)."""
        return remove_stale_temporaries(self.dir)

    def _files(self, n: int) -> Checkpoint:
        return Checkpoint(
            n,
            0.0,
            self.dir / f"model_{n}.zip",
            self.dir / f"state_{n}.json",
            self.dir / f"replay_{n}.npz" if self.off_policy else None,
        )

    def save(self, model: Any, elapsed: float) -> Checkpoint:
        """Write a checkpoint of ``model`` at its current step; prune old ones."""
        self.dir.mkdir(parents=True, exist_ok=True)
        n = int(model.num_timesteps)
        files = self._files(n)
        with atomic_path(files.model) as tmp:
            model.save(tmp)
        if files.replay_buffer is not None:
            save_replay_buffer(model, files.replay_buffer)
        atomic_write_json(
            files.state,
            {
                "format": _STATE_FORMAT,
                "step": n,
                "elapsed": float(elapsed),
                "rng": rng_state(),
                "ep_info_buffer": _plain(list(model.ep_info_buffer or [])),
                "ep_success_buffer": _plain(list(model.ep_success_buffer or [])),
            },
        )
        ckpt = Checkpoint(n, float(elapsed), files.model, files.state, files.replay_buffer)
        atomic_write_json(self.dir / "latest.json", ckpt.entry())  # the commit point
        self._prune(n)
        return ckpt

    def _steps(self) -> list[int]:
        return sorted(
            int(m.group(1)) for p in self.dir.glob("model_*.zip") if (m := _NAME.fullmatch(p.name))
        )

    def _prune(self, newest: int) -> None:
        """Keep ``newest`` and the newest checkpoint before it; steps after ``newest`` are
        leftovers of a run that fell back past a damaged checkpoint."""
        steps = self._steps()
        keep = {newest, *[s for s in steps if s < newest][-(_KEEP - 1) :]}
        for s in steps:
            if s in keep:
                continue
            for name in (
                f"model_{s}.zip", f"state_{s}.json", f"replay_{s}.npz",
                f"rng_{s}.pkl", f"replay_{s}.pkl",  # the format before state_<n>.json
            ):  # fmt: skip
                (self.dir / name).unlink(missing_ok=True)

    def candidates(self) -> list[int]:
        """Steps to try on resume, best first: the one ``latest.json`` names, then every
        other ``model_<n>.zip``, newest first."""
        steps = self._steps()
        ptr = self.dir / "latest.json"
        first: list[int] = []
        if ptr.is_file():
            try:
                entry = read_json(ptr)
                step = entry["step"] if isinstance(entry, dict) else None
            except CorruptFileError as exc:
                warnings.warn(f"{exc}; looking for checkpoints in {self.dir}", stacklevel=3)
                step = None
            if type(step) is int:
                first = [step]
        return first + [s for s in reversed(steps) if s not in first]

    def read_state(self, n: int) -> tuple[Checkpoint, dict[str, Any]]:
        """The files of checkpoint ``n`` and its validated ``state_<n>.json``.

        Raises
        ------
        FileNotFoundError
            If a file of the checkpoint is missing.
        CorruptFileError
            If the state file is damaged, or only pickled RNG files (``rng_<n>.pkl``)
            are there.
        """
        files = self._files(n)
        if not files.state.is_file():
            pickled = self.dir / f"rng_{n}.pkl"
            if pickled.exists():
                raise CorruptFileError(
                    f"{pickled} is a pickle, not a state_<n>.json file; it is not loaded, "
                    "because unpickling a file can run code. Start a new run."
                )
            raise FileNotFoundError(f"no state file {files.state}")
        state = read_json(files.state)
        if not isinstance(state, dict) or state.get("format") != _STATE_FORMAT:
            raise CorruptFileError(f"{files.state} is not a {_STATE_FORMAT} file")
        if state.get("step") != n:
            raise CorruptFileError(f"{files.state} is for step {state.get('step')!r}, not {n}")
        try:
            elapsed = _number(state.get("elapsed"))
            if not (np.isfinite(elapsed) and elapsed >= 0):
                raise ValueError(f"elapsed {elapsed} is not a time")
            for key in ("ep_info_buffer", "ep_success_buffer"):
                if not isinstance(state.get(key), list):
                    raise ValueError(f"{key} is not a list")
        except ValueError as exc:
            raise CorruptFileError(f"{files.state}: {exc}") from None
        if files.replay_buffer is not None and not files.replay_buffer.is_file():
            raise FileNotFoundError(f"no replay buffer {files.replay_buffer}")
        return Checkpoint(n, elapsed, files.model, files.state, files.replay_buffer), state

    def resume(
        self, load: Callable[[Checkpoint, dict[str, Any]], T]
    ) -> tuple[Checkpoint, T] | None:
        """Load the newest usable checkpoint with ``load(checkpoint, state)``.

        A candidate whose files are missing or damaged (``load`` raising
        ``CorruptFileError`` or ``FileNotFoundError``) is skipped with a warning naming
        the file, and the one before it is tried; ``load`` must change nothing when it
        raises. Returns None if the folder holds no checkpoint at all.

        Raises
        ------
        CorruptFileError
            If there are checkpoints but none is usable (the message lists why).
        """
        errors: list[str] = []
        for n in self.candidates():
            try:
                ckpt, state = self.read_state(n)
                result = load(ckpt, state)
            except (CorruptFileError, FileNotFoundError) as exc:
                errors.append(str(exc))
                warnings.warn(
                    f"checkpoint at step {n} is unusable ({exc}); trying an older one",
                    stacklevel=2,
                )
                continue
            return ckpt, result
        if errors:
            raise CorruptFileError(f"no usable checkpoint in {self.dir}: " + "; ".join(errors))
        return None


def restore_episode_stats(model: Any, state: Mapping[str, Any]) -> None:
    """Put SB3's episode statistics (``rollout/ep_*`` logs) of a checkpoint back."""
    window = int(getattr(model, "_stats_window_size", 100))
    model.ep_info_buffer = deque(state.get("ep_info_buffer", []), maxlen=window)
    model.ep_success_buffer = deque(state.get("ep_success_buffer", []), maxlen=window)
