#!/usr/bin/env python
"""Run the observer ablation grid: ``rotor-gym ablation`` (see ``--help``).

Logic in :mod:`agents.ablation`, options in :mod:`agents.cli.ablation`.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym ablation`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["ablation", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
