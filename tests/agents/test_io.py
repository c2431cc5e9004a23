"""Atomic writes keep the old file when writing fails; corrupt files give clear errors."""

from __future__ import annotations

import json
import os
import time
import tracemalloc
import zipfile
from collections.abc import Callable
from pathlib import Path

import hostile
import pytest

from agents.io import (
    MAX_COMPRESSION_RATIO,
    MAX_JSON_BYTES,
    MAX_JSON_DEPTH,
    MAX_ZIP_TOTAL_BYTES,
    CorruptFileError,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    check_zip,
    open_zip,
    parse_json,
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


# ------------------------------------------------------------- limits on what is read
def _quick(load: Callable[[], object], match: str) -> None:
    """``load()`` raises CorruptFileError matching ``match`` within a second, having
    allocated less than 8 MB."""
    tracemalloc.start()
    try:
        start = time.perf_counter()
        with pytest.raises(CorruptFileError, match=match):
            load()
        elapsed, peak = time.perf_counter() - start, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert elapsed < 1.0 and peak < 8 * 2**20, (elapsed, peak)


@pytest.mark.parametrize("depth", [MAX_JSON_DEPTH + 1, 150, 990, 100_000])
def test_deeply_nested_json_is_a_corrupt_file(tmp_path: Path, depth: int) -> None:
    p = tmp_path / "deep.json"
    p.write_text(hostile.deep_json(depth))
    _quick(
        lambda: read_json(p), rf"deep\.json nests JSON arrays/objects more than {MAX_JSON_DEPTH}"
    )
    p.write_text(json.dumps({"a": json.loads(hostile.deep_json(MAX_JSON_DEPTH - 1))}))
    assert read_json(p)["a"] == json.loads(hostile.deep_json(MAX_JSON_DEPTH - 1))
    with pytest.raises(CorruptFileError, match=r"in memory nests"):
        parse_json(hostile.deep_json(depth).encode(), "in memory")


def test_oversized_json_file_is_refused_before_reading(tmp_path: Path) -> None:
    p = tmp_path / "big.json"
    with open(p, "wb") as fh:  # 1 GiB, sparse: nothing of it is on the disk
        fh.truncate(2**30)
    _quick(lambda: read_json(p), rf"big\.json is {2**30} bytes, more than the 8 MiB")
    with pytest.raises(CorruptFileError, match="more than the 8 MiB"):
        parse_json(b" " * (MAX_JSON_BYTES + 1), "text")
    assert parse_json(b" " * (MAX_JSON_BYTES - 2) + b"[]", "text") == []


def _zip_with(tmp_path: Path, **fields: int) -> Path:
    z = tmp_path / "model.zip"
    raw = hostile.write_zip([hostile.Member.stored("data", b"{}"),
                             hostile.Member.stored("policy.pth", b"w" * 100)])  # fmt: skip
    z.write_bytes(hostile.patch_member(raw, "policy.pth", **fields) if fields else raw)
    return z


@pytest.mark.parametrize(
    ("fields", "match"),
    [({"flags": 0x1}, "'policy.pth' is encrypted"), ({"flags": 0x41}, "is encrypted"),
     ({"method": 99}, "compression method 99"), ({"method": 12}, "compression method 12"),
     ({"method": 14}, "compression method 14")],
)  # fmt: skip
def test_encrypted_or_unreadable_members_are_corrupt_files(
    tmp_path: Path, fields: dict[str, int], match: str
) -> None:
    assert check_zip(_zip_with(tmp_path)) == tmp_path / "model.zip"
    z = _zip_with(tmp_path, **fields)
    with pytest.raises(CorruptFileError, match=rf"model\.zip: the member .*{match}"):
        check_zip(z)
    with pytest.raises(CorruptFileError, match=match):
        with open_zip(z.read_bytes(), "bytes"):
            pass


def test_zip_sizes_are_checked_before_reading(tmp_path: Path) -> None:
    big = hostile.repeated_member("data", b"", bytes(2**20), 300)  # 300 MiB in 300 kB
    z = tmp_path / "bomb.zip"
    z.write_bytes(hostile.write_zip([big]))
    _quick(lambda: check_zip(z), r"'data' is 314572800 bytes uncompressed, more than the 256 MiB")
    # within the per-member limit, but 64 MiB from 64 kB: the ratio is refused
    z.write_bytes(hostile.write_zip([hostile.repeated_member("data", b"", bytes(2**20), 64)]))
    _quick(lambda: check_zip(z), f"compression ratio above {MAX_COMPRESSION_RATIO}")
    # several members: the total counts
    members = [hostile.repeated_member(f"m{i}", b"", bytes(2**20), 200) for i in range(6)]
    z.write_bytes(hostile.write_zip(members))
    _quick(lambda: check_zip(z, max_total=MAX_ZIP_TOTAL_BYTES), "more than the 1024 MiB accepted")
    # per-name limits, and a member shorter than it declares
    z.write_bytes(hostile.write_zip([hostile.Member.stored("data", b"x" * 100)]))
    with pytest.raises(CorruptFileError, match="'data' is 100 bytes uncompressed, more than"):
        check_zip(z, limits={"data": 99})
    m = hostile.Member.stored("data", b"x" * 100)
    z.write_bytes(hostile.write_zip([hostile.Member(m.name, m.payload[:50], m.crc, 100)]))
    with pytest.raises(CorruptFileError, match=r"bomb\.zip.*'data' cannot be read"):
        check_zip(z)
