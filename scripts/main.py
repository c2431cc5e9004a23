#!/usr/bin/env python
"""The main job, the paper's story on the embedded defaults: ``rotor-gym demo``.

Logic in :mod:`agents.demo`, options in :mod:`agents.cli.demo` (see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym demo`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["demo", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
