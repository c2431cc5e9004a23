"""Every Python code block of README.md and docs/*.md runs as written.

Each ```python block is one test: it runs in a fresh interpreter in an empty folder (so
files it writes land there), with nothing imported for it. A marker comment on the line
right before the fence changes that:

* ``<!-- docs-test: slow -->`` marks the block slow (deselected by default);
* ``<!-- docs-test: skip REASON -->`` skips it, with the reason shown in the report.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
_MARKER = re.compile(r"<!--\s*docs-test:\s*(slow|skip)\b\s*(.*?)\s*-->\s*$")


@dataclass(frozen=True)
class Block:
    """One ```python block: where it is, its code and its marker (if any)."""

    path: Path
    line: int
    code: str
    marker: str | None
    reason: str

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def python_blocks(path: Path) -> list[Block]:
    """The ```python blocks of a Markdown file, with the marker on the line before each."""
    text = path.read_text(encoding="utf-8")
    blocks = []
    for m in _FENCE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mk = _MARKER.search(before)
        blocks.append(
            Block(path, line, m.group(1), mk.group(1) if mk else None, mk.group(2) if mk else "")
        )
    return blocks


def _params() -> list[object]:
    params = []
    for path in DOCS:
        for b in python_blocks(path):
            marks = []
            if b.marker == "slow":
                marks.append(pytest.mark.slow)
            elif b.marker == "skip":
                marks.append(pytest.mark.skip(reason=b.reason or "marked docs-test: skip"))
            params.append(pytest.param(b, id=b.id, marks=marks))
    return params


def test_docs_have_python_blocks() -> None:
    """The extraction finds the blocks (a broken regex would test nothing)."""
    readme = python_blocks(ROOT / "README.md")
    assert len(readme) >= 1
    blocks = [b for path in DOCS for b in python_blocks(path)]
    assert len(blocks) >= 8
    assert all(b.code.strip() for b in blocks)


def test_marker_and_fence_parsing(tmp_path: Path) -> None:
    md = tmp_path / "x.md"
    md.write_text(
        "text\n<!-- docs-test: skip needs a cluster -->\n```python\nprint(1)\n```\n"
        "\n```python\nx = 2\n```\n<!-- docs-test: slow -->\n```python\ny = 3\n```\n"
        "```bash\nnot python\n```\n",
        encoding="utf-8",
    )
    blocks = python_blocks(md)
    assert [(b.line, b.code, b.marker, b.reason) for b in blocks] == [
        (3, "print(1)\n", "skip", "needs a cluster"),
        (7, "x = 2\n", None, ""),
        (11, "y = 3\n", "slow", ""),
    ]


@pytest.mark.parametrize("block", _params())
def test_code_block_runs(block: Block, tmp_path: Path) -> None:
    """The block runs in a fresh interpreter without error."""
    script = tmp_path / "block.py"
    script.write_text(block.code, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg", "SDL_VIDEODRIVER": "dummy"}
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, (
        f"{block.id} failed (exit {proc.returncode}):\n{block.code}\n--- stderr ---\n"
        f"{proc.stderr[-4000:]}"
    )
