"""One writer per output folder: an exclusive lock on ``<folder>/.lock``.

:func:`agents.train` takes it on its run folder, :func:`agents.ablation.run_ablation` and
:func:`agents.rl_ablation.run_rl_ablation` on their output folders, for as long as they
write. A second writer fails at once with :class:`FolderInUseError`, naming the folder
and the holder's pid; it never waits.

How: ``fcntl.flock`` (``LOCK_EX | LOCK_NB``) on the file ``.lock`` in the folder, which
holds the holder's pid (for the message). The kernel releases the lock when the holding
process exits or is killed (also ``kill -9``), so a stale ``.lock`` left by a killed
process never blocks: the next writer takes the lock and writes its own pid. The holder
removes the file on release (under the lock; a writer that opened the removed file
notices it and takes the new one). A child forked while the lock is held (a process
pool) closes its copy of the descriptor, so it never keeps a dead parent's lock alive.

The lock is advisory: it keeps out the writers that take it (all of this project's). It
needs ``fcntl`` (Linux, macOS; where the module is missing, e.g. on Windows, no lock is
taken) and a file system with ``flock`` (local disks; some network file systems ignore it).
"""

from __future__ import annotations

import contextlib
import errno
import os
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOCK_NAME", "FolderInUseError", "FolderLock", "acquire", "check_free", "folder_lock"]

#: Name of the lock file inside a locked folder.
LOCK_NAME = ".lock"

_HELD: set[int] = set()  # descriptors of the locks this process holds


def _close_in_child() -> None:
    # the child's copies share the parent's lock; closing them (never LOCK_UN, which would
    # release the parent's lock too) lets the lock end with the parent
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_in_child)


class FolderInUseError(RuntimeError):
    """Another process holds the lock of the folder (it is writing there)."""

    def __init__(self, folder: Path, pid: int | None) -> None:
        self.folder = folder
        self.pid = pid
        who = f"pid {pid}" if pid is not None else "pid unknown"
        super().__init__(
            f"{folder} is in use by another process ({who}, lock {folder / LOCK_NAME}); "
            "wait until it has finished or choose another folder"
        )


def _read_pid(fd: int) -> int | None:
    """The pid written in a lock file (the holder writes it right after locking)."""
    for _ in range(50):
        try:
            text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            return None
        if text:
            try:
                return int(text)
            except ValueError:
                return None
        time.sleep(0.01)
    return None


def _same_file(path: Path, fd: int) -> bool:
    try:
        return os.path.samestat(os.stat(path), os.fstat(fd))
    except FileNotFoundError:
        return False


class FolderLock:
    """A held lock of :func:`folder_lock` (release it with :meth:`release`)."""

    def __init__(self, folder: Path, created: bool, fd: int | None) -> None:
        #: the locked folder
        self.folder = folder
        #: the lock file
        self.path = folder / LOCK_NAME
        #: whether taking the lock created the folder
        self.created = created
        self._fd = fd

    @property
    def held(self) -> bool:
        """Whether this lock is still held."""
        return self._fd is not None

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None or fcntl is None:
            return
        _HELD.discard(fd)
        try:
            if _same_file(self.path, fd):
                self.path.unlink()
        except OSError:
            pass
        finally:
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


def _lock_nowait(fd: int) -> None:
    """``LOCK_EX | LOCK_NB``, tried a few times within ~50 ms (a :func:`check_free` probe
    holds a shared lock for microseconds); ``BlockingIOError`` if the lock stays held."""
    for attempt in range(5):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            if attempt == 4:
                raise BlockingIOError(exc.errno, exc.strerror) from None
        time.sleep(0.01)


def acquire(folder: str | os.PathLike[str]) -> FolderLock:
    """Take the lock of ``folder`` (created with its parents if missing) or fail at once.

    Raises
    ------
    FolderInUseError
        If another process (or another lock of this one) holds it.
    NotADirectoryError
        If ``folder`` exists and is not a folder.
    """
    d = Path(folder)
    created = False
    try:
        d.mkdir(parents=True)
        created = True
    except FileExistsError:
        if not d.is_dir():
            raise NotADirectoryError(f"{d} exists and is not a folder") from None
    if fcntl is None:  # pragma: no cover - Windows
        return FolderLock(d, created, None)
    path = d / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        try:
            _lock_nowait(fd)
        except BlockingIOError:
            pid = _read_pid(fd)
            os.close(fd)
            raise FolderInUseError(d, pid) from None
        except BaseException:
            os.close(fd)
            raise
        if _same_file(path, fd):
            break
        # the holder removed this file on release after we opened it: lock the new one
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
    _HELD.add(fd)
    return FolderLock(d, created, fd)


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike[str]) -> Iterator[FolderLock]:
    """Hold the lock of ``folder`` for the ``with`` block (see :func:`acquire`)."""
    lock = acquire(folder)
    try:
        yield lock
    finally:
        lock.release()


def check_free(folder: str | os.PathLike[str]) -> None:
    """Raise :class:`FolderInUseError` if a process holds the lock of ``folder`` now (a
    stale lock file does not count). Creates nothing; for an early message only (the
    writer's :func:`acquire` decides).
    """
    d = Path(folder)
    path = d / LOCK_NAME
    if fcntl is None or not path.is_file():
        return
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return
    try:
        try:
            # held for microseconds: acquire() retries briefly, so this probe never makes
            # a writer fail
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise FolderInUseError(d, _read_pid(fd)) from None
            return
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
