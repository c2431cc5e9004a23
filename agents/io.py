"""Crash-safe file output: every file is written to a temporary file in the same folder,
flushed and ``fsync``-ed, then moved over the target with :func:`os.replace` (atomic on
POSIX and Windows). A crash or ``kill -9`` at any moment leaves either the old file or
the new one, never a truncated mix. Readers give a clear :class:`CorruptFileError`
(a ``ValueError``) for a damaged file instead of a cryptic parser traceback.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

__all__ = [
    "CorruptFileError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "check_zip",
    "read_json",
    "remove_stale_temporaries",
]


class CorruptFileError(ValueError):
    """A results/checkpoint file exists but cannot be parsed (truncated, edited, ...)."""


def _default_mode() -> int:
    """``0o666`` minus the process umask: the mode ``open()`` would give a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(folder: Path) -> None:
    """Persist the directory entry of a replaced file (no-op where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it over ``path``.

    Use it for writers that insist on a file name (``model.save``, ``savefig``, ...).
    The temporary file is fsync-ed before the atomic :func:`os.replace`; if the body
    raises, the temporary file is removed and ``path`` is left untouched.

    Parameters
    ----------
    path : path-like
        Final destination. Its folder is created if missing.
    suffix : str, optional
        Suffix for the temporary name (some writers append or check an extension, e.g.
        ``".zip"`` for Stable-Baselines3).

    Yields
    ------
    pathlib.Path
        The temporary path to write to.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=suffix + ".tmp", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"writer produced no file at {tmp}")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _default_mode())  # mkstemp creates 0600 files
        os.replace(tmp, target)
        _fsync_dir(target.parent)
    finally:
        if tmp.exists():
            tmp.unlink()


def _atomic_write(
    path: str | os.PathLike[str], mode: str, write: Callable[[IO[Any]], object]
) -> Path:
    target = Path(path)
    with atomic_path(target) as tmp:
        encoding = None if "b" in mode else "utf-8"
        with open(tmp, mode, encoding=encoding) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Atomically write ``data`` to ``path`` (see module docstring). Returns the path."""
    return _atomic_write(path, "wb", lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Atomically write UTF-8 ``text`` to ``path``. Returns the path."""
    return _atomic_write(path, "w", lambda fh: fh.write(text))


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, indent: int = 2) -> Path:
    """Atomically write ``obj`` as JSON. The object is serialised *before* the file is
    touched, so an unserialisable object raises ``TypeError`` and leaves ``path`` intact.
    NaN/inf are refused (``ValueError``): they are not valid JSON."""
    text = json.dumps(obj, indent=indent, allow_nan=False, sort_keys=False) + "\n"
    return atomic_write_text(path, text)


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file written by :func:`atomic_write_json`.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If it is not valid UTF-8 JSON; the message names the file and the position.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        return json.loads(text)
    except UnicodeDecodeError as exc:
        raise CorruptFileError(f"{p} is not a UTF-8 text file (corrupt?): {exc}") from None
    except json.JSONDecodeError as exc:
        raise CorruptFileError(
            f"{p} is not valid JSON (corrupt or truncated?): {exc.msg} at line {exc.lineno} "
            f"column {exc.colno}"
        ) from None


def check_zip(path: str | os.PathLike[str], members: Iterable[str] = ()) -> Path:
    """Check that ``path`` is an intact zip archive (SB3 models are zips).

    Parameters
    ----------
    path : path-like
        The archive.
    members : iterable of str, optional
        Names the archive must hold. A truncated SB3 model can still look like a valid
        zip: its ``.pth`` members are zips themselves, and the reader finds the end
        record of the last intact one; checking for ``data`` catches that.

    Raises
    ------
    FileNotFoundError
        If it does not exist.
    CorruptFileError
        If it is not a zip, a member fails its CRC check or a required member is missing.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such model/checkpoint file: {p}")
    try:
        with zipfile.ZipFile(p) as zf:
            bad = zf.testzip()
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise CorruptFileError(f"{p} is not a valid zip archive (corrupt?): {exc}") from None
    if bad is not None:
        raise CorruptFileError(f"{p} is corrupt: member {bad!r} fails its CRC check")
    missing = sorted(set(members) - names)
    if missing:
        raise CorruptFileError(
            f"{p} is corrupt or truncated: it lacks the member(s) {missing} "
            f"(holds {sorted(names)})"
        )
    return p


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary files that :func:`atomic_path` leaves when a process is killed
    while writing (``.<name>.<random>[suffix].tmp`` in ``folder``, not recursive).

    Call it only while no other process writes into ``folder``.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    d = Path(folder)
    if not d.is_dir():
        return []
    removed = []
    for tmp in sorted(d.glob(".*.tmp")):
        if tmp.is_file() and not tmp.is_symlink():
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed
