#!/usr/bin/env python
"""Single-env throughput beside Pendulum-v1 and the simulator's accuracy: ``rotor-gym bench env``.

Logic and options in :mod:`agents.cli.bench_env` (see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym bench env`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["bench", "env", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
