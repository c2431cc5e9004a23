#!/usr/bin/env python
"""Evaluate controllers and trained agents on a scenario suite: ``rotor-gym evaluate``.

Logic in :mod:`agents.evaluation`, options in :mod:`agents.cli.evaluate` (see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym evaluate`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["evaluate", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
