"""One writer per output folder (agents.locks): real processes, a killed holder, the
ablation folders."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.locks import LOCK_NAME, FolderInUseError, acquire, check_free, folder_lock

ROOT = Path(__file__).resolve().parents[2]

# holds the lock of argv[1]; with argv[2] == "fork" a child (which outlives it) is forked
# first; prints the pids once the lock is held
_HOLDER = """
import os, sys, time
from agents.locks import acquire
lock = acquire(sys.argv[1])
child = 0
if sys.argv[2] == "fork":
    child = os.fork()
    if child == 0:
        time.sleep(120)
        os._exit(0)
print(os.getpid(), child, flush=True)
time.sleep(120)
"""


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{path}" if path else str(ROOT)}


def _holder(folder: Path, mode: str = "plain") -> tuple[subprocess.Popen[str], int]:
    proc = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(folder), mode],
        stdout=subprocess.PIPE, text=True, env=_env(),
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line, "the holder did not start"
    pid, child = (int(v) for v in line.split())
    assert pid == proc.pid
    return proc, child


def _kill9(proc: subprocess.Popen[str]) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL


def test_a_second_process_fails_at_once_naming_folder_and_pid(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    proc, _ = _holder(folder)
    try:
        start = time.perf_counter()
        with pytest.raises(FolderInUseError) as exc:
            acquire(folder)
        assert time.perf_counter() - start < 2.0  # no waiting for the holder
        msg = str(exc.value)
        assert str(folder) in msg and f"pid {proc.pid}" in msg and "\n" not in msg
        assert exc.value.pid == proc.pid
        with pytest.raises(FolderInUseError, match=f"pid {proc.pid}"):
            check_free(folder)
    finally:
        _kill9(proc)
    # kill -9 leaves the lock file with the dead pid; the kernel released the lock
    assert (folder / LOCK_NAME).read_text().strip() == str(proc.pid)
    check_free(folder)
    with folder_lock(folder) as lock:
        assert not lock.created
        assert (folder / LOCK_NAME).read_text().strip() == str(os.getpid())
    assert not (folder / LOCK_NAME).exists()  # removed on release


def test_a_forked_child_does_not_keep_a_killed_holders_lock(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    proc, child = _holder(folder, "fork")
    try:
        with pytest.raises(FolderInUseError):
            acquire(folder)
        _kill9(proc)
        os.kill(child, 0)  # the child still runs
        with folder_lock(folder):
            pass
    finally:
        if proc.poll() is None:
            _kill9(proc)
        os.kill(child, signal.SIGKILL)


def test_lock_in_one_process(tmp_path: Path) -> None:
    folder = tmp_path / "a" / "b"
    with folder_lock(folder) as lock:
        assert lock.created and lock.held and folder.is_dir()
        with pytest.raises(FolderInUseError, match=f"pid {os.getpid()}"):
            acquire(folder)  # a second writer in the same process too
    assert not lock.held and sorted(folder.iterdir()) == []
    lock.release()  # idempotent
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError):
        acquire(tmp_path / "file")
    check_free(tmp_path / "missing")
    assert not (tmp_path / "missing").exists()


def test_the_ablation_folders_have_one_writer(tmp_path: Path) -> None:
    from agents.ablation import run_ablation
    from agents.rl_ablation import run_rl_ablation

    out = tmp_path / "ablation"
    with folder_lock(out):
        with pytest.raises(FolderInUseError, match=str(out)):
            run_ablation("default", out, jobs=1, progress=False, plots=False)
        with pytest.raises(FolderInUseError, match=str(out)):
            run_rl_ablation(out, estimators=["state"], seeds=[0], n_timesteps=64)
    assert sorted(p.name for p in out.iterdir()) == []  # nothing was run


def test_train_refuses_a_folder_another_process_writes(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from agents.training import train

    out = tmp_path / "run"
    proc, _ = _holder(out)
    try:
        for resume in (False, True):
            with pytest.raises(FolderInUseError, match=f"pid {proc.pid}"):
                train("ppo", "state", out, n_timesteps=64, resume=resume)
    finally:
        _kill9(proc)
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written
