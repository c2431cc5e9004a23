"""Atomic writes keep the old file when writing fails; corrupt files give clear errors."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import pytest

from agents.io import (
    CorruptFileError,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    check_zip,
    read_json,
    remove_stale_temporaries,
)


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_roundtrip(tmp_path: Path) -> None:
    p = atomic_write_json(tmp_path / "sub" / "a.json", {"x": [1, 2.5]})
    assert read_json(p) == {"x": [1, 2.5]}
    assert _leftovers(p.parent) == []


def test_failed_serialisation_leaves_old_file(tmp_path: Path) -> None:
    p = atomic_write_json(tmp_path / "a.json", {"old": True})
    with pytest.raises(ValueError):
        atomic_write_json(p, {"bad": float("nan")})
    with pytest.raises(TypeError):
        atomic_write_json(p, {"bad": object()})
    assert read_json(p) == {"old": True}
    assert _leftovers(tmp_path) == []


def test_crash_inside_writer_leaves_old_file(tmp_path: Path) -> None:
    p = atomic_write_text(tmp_path / "a.txt", "old")
    with pytest.raises(RuntimeError, match="boom"), atomic_path(p) as tmp:
        tmp.write_text("half-writ")
        raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_failed_replace_leaves_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = atomic_write_text(tmp_path / "a.txt", "old")

    def fail(src: str, dst: str) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write_text(p, "new")
    monkeypatch.undo()
    assert p.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_corrupt_json_and_zip_are_reported(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"truncated": [1, 2')
    with pytest.raises(CorruptFileError, match=r"bad\.json"):
        read_json(bad)
    z = tmp_path / "model.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("data", "x" * 1000)
    assert check_zip(z) == z
    z.write_bytes(z.read_bytes()[:50])
    with pytest.raises(CorruptFileError, match=r"model\.zip"):
        check_zip(z)
    with pytest.raises(FileNotFoundError):
        check_zip(tmp_path / "missing.zip")


def test_written_files_get_the_usual_permissions(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    try:
        p = atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o644


def test_truncated_sb3_zip_is_caught_by_its_members(tmp_path: Path) -> None:
    """Cut to half, an SB3 model still parses as a zip: the end record found is that of
    an intact inner ``.pth`` (torch saves zips); the member check catches it."""
    inner = tmp_path / "inner.zip"
    with zipfile.ZipFile(inner, "w") as zf:
        zf.writestr("archive/data.pkl", b"w" * 2000)
    outer = tmp_path / "model.zip"
    with zipfile.ZipFile(outer, "w") as zf:  # stored, like SB3's .pth members
        zf.writestr("data", "{}")
        zf.writestr("policy.pth", inner.read_bytes())
        zf.writestr("system_info.txt", "x" * 4000)
    raw = outer.read_bytes()
    cut = raw.index(b"system_info.txt")  # just before the last local header's name
    outer.write_bytes(raw[: cut - 30])
    assert check_zip(outer) == outer  # looks fine without the member check
    with pytest.raises(CorruptFileError, match=r"model\.zip.*lacks.*data"):
        check_zip(outer, members=("data", "policy.pth"))


def test_remove_stale_temporaries_only_removes_atomic_leftovers(tmp_path: Path) -> None:
    stale = [tmp_path / ".model_128.zip.ab12cd.tmp", tmp_path / ".latest.json.x9.tmp"]
    keep = [tmp_path / "model_128.zip", tmp_path / "notes.tmp", tmp_path / ".hidden"]
    for p in stale + keep:
        p.write_text("x")
    assert sorted(remove_stale_temporaries(tmp_path)) == sorted(stale)
    assert all(p.exists() for p in keep) and not any(p.exists() for p in stale)
    assert remove_stale_temporaries(tmp_path / "missing") == []
