#!/usr/bin/env python
"""Vector-env throughput beside Pendulum-v1: ``rotor-gym bench vector``.

Logic and options in :mod:`agents.cli.bench_vector` (see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym bench vector`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["bench", "vector", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
