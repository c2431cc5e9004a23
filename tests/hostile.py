"""Hostile files for the loading tests: zips written byte by byte (any sizes, flags and
compression methods in the headers), size bombs that are small on disk, deeply nested
JSON.

``tests/conftest.py`` puts this folder on the path, so test modules import it as
``hostile``.
"""

from __future__ import annotations

import io
import struct
import zipfile
import zlib
from dataclasses import dataclass

__all__ = [
    "Member",
    "deep_json",
    "members_of",
    "patch_member",
    "repeated_member",
    "write_zip",
]

_LOCAL = b"PK\x03\x04"
_CENTRAL = b"PK\x01\x02"
_END = b"PK\x05\x06"


@dataclass(frozen=True)
class Member:
    """One zip member as it is written: the stored bytes and the header fields."""

    name: str
    payload: bytes  # the bytes in the archive (compressed with ``method``)
    crc: int
    file_size: int  # the uncompressed size the headers declare
    method: int = zipfile.ZIP_STORED
    flags: int = 0

    @classmethod
    def stored(cls, name: str, data: bytes) -> Member:
        return cls(name, data, zlib.crc32(data), len(data))

    @classmethod
    def deflated(cls, name: str, data: bytes) -> Member:
        c = zlib.compressobj(6, zlib.DEFLATED, -15)
        payload = c.compress(data) + c.flush()
        return cls(name, payload, zlib.crc32(data), len(data), zipfile.ZIP_DEFLATED)


def repeated_member(name: str, head: bytes, chunk: bytes, count: int, tail: bytes = b"") -> Member:
    """A deflated member holding ``head + chunk * count + tail``, built without
    compressing the whole: after a full flush the compressor starts afresh, so every
    copy of ``chunk`` compresses to the same bytes. A GiB of padding costs a few MB on
    disk and about a second (the CRC)."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = c.compress(head) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(chunk) + c.flush(zlib.Z_FULL_FLUSH)
    last = c.compress(tail) + c.flush()
    crc = zlib.crc32(head)
    for _ in range(count):
        crc = zlib.crc32(chunk, crc)
    crc = zlib.crc32(tail, crc)
    payload = first + block * count + last
    size = len(head) + len(chunk) * count + len(tail)
    return Member(name, payload, crc, size, zipfile.ZIP_DEFLATED)


def write_zip(members: list[Member]) -> bytes:
    """A zip archive of ``members``, headers written as given (no zip64)."""
    out = io.BytesIO()
    central = io.BytesIO()
    for m in members:
        name = m.name.encode()
        offset = out.tell()
        fields = (20, m.flags, m.method, 0, 0x21, m.crc, len(m.payload), m.file_size, len(name))
        out.write(_LOCAL + struct.pack("<HHHHHIIIHH", *fields, 0) + name + m.payload)
        central.write(
            _CENTRAL
            + struct.pack("<HHHHHHIIIHHHHHII", 20, *fields, 0, 0, 0, 0, 0o644 << 16, offset)
            + name
        )
    start, body = out.tell(), central.getvalue()
    out.write(body)
    out.write(
        _END + struct.pack("<HHHHIIH", 0, 0, len(members), len(members), len(body), start, 0)
    )
    return out.getvalue()


def members_of(raw: bytes) -> list[Member]:
    """The members of an archive exactly as they are stored (payload, CRC, sizes, method,
    flags; nothing is decompressed), for rewriting with changes."""
    out = []
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        for info in zf.infolist():
            start = info.header_offset
            name_len, extra_len = struct.unpack("<HH", raw[start + 26 : start + 30])
            begin = start + 30 + name_len + extra_len
            payload = raw[begin : begin + info.compress_size]
            out.append(
                Member(info.filename, payload, info.CRC, info.file_size,
                       info.compress_type, info.flag_bits)
            )  # fmt: skip
    return out


def patch_member(
    raw: bytes,
    name: str,
    *,
    flags: int | None = None,
    method: int | None = None,
    file_size: int | None = None,
) -> bytes:
    """``raw`` rewritten with the general-purpose flags, the compression method and/or the
    declared uncompressed size of the member ``name`` replaced in its local and central
    headers (the member's bytes stay as they are)."""
    out = []
    for m in members_of(raw):
        if m.name == name:
            m = Member(
                m.name,
                m.payload,
                m.crc,
                m.file_size if file_size is None else file_size,
                m.method if method is None else method,
                m.flags if flags is None else flags,
            )
        out.append(m)
    return write_zip(out)


def deep_json(depth: int, inner: str = "0") -> str:
    """``depth`` nested lists around ``inner`` (``[[[...0...]]]``)."""
    return "[" * depth + inner + "]" * depth
