"""Crash-safe file output: every file is written to a temporary file in the same folder,
flushed and ``fsync``-ed, then moved over the target with :func:`os.replace` (atomic on
POSIX and Windows). A crash or ``kill -9`` at any moment leaves either the old file or
the new one, never a truncated mix.

Reading: every JSON file goes through :func:`read_json`/:func:`parse_json` and every zip
(SB3 models, the torch ``.pth`` files inside them, replay ``.npz``) through
:func:`open_zip`. Both check sizes before reading (:data:`MAX_JSON_BYTES`,
:data:`MAX_ZIP_MEMBER_BYTES`, :data:`MAX_ZIP_TOTAL_BYTES`,
:data:`MAX_COMPRESSION_RATIO`) and structure (:data:`MAX_JSON_DEPTH`; encrypted members
and other compression methods than :data:`ZIP_METHODS`), and give a clear
:class:`CorruptFileError` (a ``ValueError``) naming the file for anything damaged or
hostile instead of a parser traceback, a ``RecursionError`` or a ``MemoryError``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

__all__ = [
    "MAX_COMPRESSION_RATIO",
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "MAX_ZIP_MEMBER_BYTES",
    "MAX_ZIP_TOTAL_BYTES",
    "ZIP_METHODS",
    "CheckedZip",
    "CorruptFileError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "check_zip",
    "open_zip",
    "parse_json",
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


# ------------------------------------------------------------------------ limits
#: Largest JSON text read (a file, or the ``data`` member of a model zip), in bytes. The
#: largest file the package writes (an SB3 model's ``data``) is about 15 kB.
MAX_JSON_BYTES = 8 * 2**20
#: Deepest nesting of arrays/objects in a JSON text (the files written have at most 6).
MAX_JSON_DEPTH = 100
#: Largest uncompressed zip member, in bytes (a model's weights or optimizer state;
#: this package's models are about 100 kB).
MAX_ZIP_MEMBER_BYTES = 256 * 2**20
#: Largest sum of the uncompressed members of one zip, in bytes.
MAX_ZIP_TOTAL_BYTES = 2**30
#: Largest ratio of the uncompressed members to the size of the archive (SB3 and numpy
#: store their members uncompressed; deflate reaches about 3 on weights, 10 on JSON).
MAX_COMPRESSION_RATIO = 100
#: Compression methods a member may use (what ``zipfile`` reads without extra modules).
ZIP_METHODS = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
#: What reading a damaged member can raise: CRC and header errors, truncated streams,
#: bad deflate data, unsupported features.
_ZIP_ERRORS = (
    zipfile.BadZipFile, zlib.error, EOFError, OSError, RuntimeError, NotImplementedError,
    ValueError, struct.error,
)  # fmt: skip


def _mib(n: int) -> str:
    return f"{n // 2**20} MiB" if n >= 2**20 and n % 2**20 == 0 else f"{n} bytes"


# -------------------------------------------------------------------------- JSON
def _depth_exceeds(obj: Any, limit: int) -> bool:
    """Whether arrays/objects nest deeper than ``limit`` in ``obj`` (iterative)."""
    if not isinstance(obj, (dict, list)):
        return False
    stack: list[tuple[Any, int]] = [(obj, 1)]
    while stack:
        node, depth = stack.pop()
        children = node.values() if isinstance(node, dict) else node
        if depth > limit:
            return True
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))
    return False


def parse_json(text: str | bytes, where: str, *, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Parse JSON read from a file: the one JSON reader of the package's files.

    Parameters
    ----------
    text : str or bytes
        The text (bytes are decoded as UTF-8).
    where : str
        What it was read from (named in the error).
    max_bytes : int
        Largest accepted text (:data:`MAX_JSON_BYTES`).

    Returns
    -------
    The parsed value, nested at most :data:`MAX_JSON_DEPTH` deep.

    Raises
    ------
    CorruptFileError
        If the text is larger than ``max_bytes``, not UTF-8, not JSON, or nested deeper
        than :data:`MAX_JSON_DEPTH`; the message names ``where``.
    """
    if len(text) > max_bytes:
        raise CorruptFileError(
            f"{where} holds {len(text)} bytes of JSON, more than the {_mib(max_bytes)} "
            "accepted (corrupt or not this package's file?)"
        )
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        value = json.loads(text)
    except UnicodeDecodeError as exc:
        raise CorruptFileError(f"{where} is not a UTF-8 text file (corrupt?): {exc}") from None
    except json.JSONDecodeError as exc:
        raise CorruptFileError(
            f"{where} is not valid JSON (corrupt or truncated?): {exc.msg} at line {exc.lineno} "
            f"column {exc.colno}"
        ) from None
    except RecursionError:
        value = None
        deep = True
    else:
        deep = _depth_exceeds(value, MAX_JSON_DEPTH)
    if deep:
        raise CorruptFileError(
            f"{where} nests JSON arrays/objects more than {MAX_JSON_DEPTH} deep "
            "(corrupt or not this package's file?)"
        )
    return value


def read_json(path: str | os.PathLike[str], *, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Read a JSON file written by :func:`atomic_write_json` (see :func:`parse_json`).

    The size is checked before anything is read.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    CorruptFileError
        If it is larger than ``max_bytes``, not valid UTF-8 JSON (the message names the
        file and the position) or nested too deep.
    """
    p = Path(path)
    with open(p, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > max_bytes:
            raise CorruptFileError(
                f"{p} is {size} bytes, more than the {_mib(max_bytes)} a JSON file of this "
                "package may have (corrupt or not this package's file?)"
            )
        raw = fh.read(size)
    return parse_json(raw, str(p), max_bytes=max_bytes)


# --------------------------------------------------------------------------- zip
class CheckedZip:
    """A zip archive whose directory passed :func:`open_zip`'s checks; its members are
    read only through :meth:`read` and :meth:`open`, which turn every failure into
    :class:`CorruptFileError`."""

    def __init__(self, zf: zipfile.ZipFile, where: str) -> None:
        self._zf = zf
        self.where = where
        self.infos = {i.filename: i for i in zf.infolist()}

    @property
    def names(self) -> list[str]:
        """The member names, in archive order."""
        return list(self.infos)

    def size(self, name: str) -> int:
        """The uncompressed size the directory declares for ``name``."""
        return self._info(name).file_size

    def _info(self, name: str) -> zipfile.ZipInfo:
        try:
            return self.infos[name]
        except KeyError:
            raise CorruptFileError(f"{self.where} has no member {name!r}") from None

    def read(self, name: str) -> bytes:
        """The bytes of ``name`` (at most its declared size; CRC checked)."""
        info = self._info(name)
        try:
            return self._zf.read(info)
        except CorruptFileError:
            raise
        except _ZIP_ERRORS as exc:
            raise CorruptFileError(
                f"{self.where}: the member {name!r} cannot be read (corrupt?): {exc}"
            ) from None

    @contextlib.contextmanager
    def open(self, name: str) -> Iterator[IO[bytes]]:
        """A stream of ``name``; a read error inside the block is a
        :class:`CorruptFileError`."""
        info = self._info(name)
        try:
            with self._zf.open(info) as fh:
                yield fh
        except CorruptFileError:
            raise  # the caller's verdict on the content
        except _ZIP_ERRORS as exc:
            raise CorruptFileError(
                f"{self.where}: the member {name!r} cannot be read (corrupt?): {exc}"
            ) from None

    def testzip(self) -> None:
        """Read every member and check its CRC (nothing is kept)."""
        for name in self.infos:
            with self.open(name) as fh:
                while fh.read(2**20):
                    pass


def _check_directory(
    zf: zipfile.ZipFile,
    where: str,
    archive_bytes: int,
    limits: Mapping[str, int],
    max_member: int,
    max_total: int,
    methods: Iterable[int],
) -> None:
    allowed = tuple(methods)
    total = 0
    for info in zf.infolist():
        name = info.filename
        if info.flag_bits & 0x1:
            raise CorruptFileError(
                f"{where}: the member {name!r} is encrypted; this package writes no "
                "encrypted files (corrupt or not this package's file?)"
            )
        if info.compress_type not in allowed:
            raise CorruptFileError(
                f"{where}: the member {name!r} uses compression method "
                f"{info.compress_type}; only {list(allowed)} (stored, deflated) are read"
            )
        limit = limits.get(name, max_member)
        if info.file_size > limit:
            raise CorruptFileError(
                f"{where}: the member {name!r} is {info.file_size} bytes uncompressed, more "
                f"than the {_mib(limit)} accepted (corrupt or not this package's file?)"
            )
        total += info.file_size
    if total > max_total:
        raise CorruptFileError(
            f"{where}: its members are {total} bytes uncompressed, more than the "
            f"{_mib(max_total)} accepted"
        )
    if total > max(2**20, MAX_COMPRESSION_RATIO * archive_bytes):
        raise CorruptFileError(
            f"{where}: {archive_bytes} bytes that unpack to {total} bytes (a compression "
            f"ratio above {MAX_COMPRESSION_RATIO}): not this package's file"
        )


@contextlib.contextmanager
def open_zip(
    source: str | os.PathLike[str] | bytes,
    where: str | None = None,
    *,
    limits: Mapping[str, int] | None = None,
    max_member: int = MAX_ZIP_MEMBER_BYTES,
    max_total: int = MAX_ZIP_TOTAL_BYTES,
    methods: Iterable[int] = ZIP_METHODS,
) -> Iterator[CheckedZip]:
    """Open a zip archive after checking its directory: the one zip reader of the
    package's files (model zips, the ``.pth`` weights inside them, replay ``.npz``).

    Before any member is read, every member must be unencrypted, use one of
    ``methods`` and declare at most ``limits.get(name, max_member)`` uncompressed
    bytes; all together at most ``max_total`` and at most
    :data:`MAX_COMPRESSION_RATIO` times the archive's size.

    Parameters
    ----------
    source : path-like or bytes
        The archive, as a file or its bytes.
    where : str, optional
        Its name in error messages (default: the path).

    Yields
    ------
    CheckedZip

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    CorruptFileError
        If it is not a zip archive or fails a check.
    """
    name = where if where is not None else str(source)
    if isinstance(source, bytes):
        size, opened = len(source), lambda: zipfile.ZipFile(io.BytesIO(source))
    else:
        p = Path(source)
        if not p.is_file():
            raise FileNotFoundError(f"no such model/checkpoint file: {p}")
        size, opened = p.stat().st_size, lambda: zipfile.ZipFile(p)
    try:
        zf = opened()
    except _ZIP_ERRORS as exc:
        raise CorruptFileError(f"{name} is not a valid zip archive (corrupt?): {exc}") from None
    with zf:
        _check_directory(zf, name, size, limits or {}, max_member, max_total, methods)
        yield CheckedZip(zf, name)


def check_zip(path: str | os.PathLike[str], members: Iterable[str] = (), **limits: Any) -> Path:
    """Check that ``path`` is an intact zip archive (SB3 models are zips).

    Parameters
    ----------
    path : path-like
        The archive.
    members : iterable of str, optional
        Names the archive must hold. A truncated SB3 model can still look like a valid
        zip: its ``.pth`` members are zips themselves, and the reader finds the end
        record of the last intact one; checking for ``data`` catches that.
    **limits
        Passed to :func:`open_zip` (``limits``, ``max_member``, ``max_total``).

    Raises
    ------
    FileNotFoundError
        If it does not exist.
    CorruptFileError
        If it is not a zip, fails :func:`open_zip`'s checks, a member fails its CRC check
        or a required member is missing.
    """
    p = Path(path)
    with open_zip(p, **limits) as z:
        missing = sorted(set(members) - set(z.names))
        if missing:
            raise CorruptFileError(
                f"{p} is corrupt or truncated: it lacks the member(s) {missing} "
                f"(holds {sorted(z.names)})"
            )
        z.testzip()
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
