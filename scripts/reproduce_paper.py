#!/usr/bin/env python
"""Reproduce the simulation of Juloski et al. (section V): ``rotor-gym reproduce-paper``.

Figures 4, 5, 6 and ``summary.json``; logic and options in :mod:`agents.cli.paper`
(see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym reproduce-paper`` with ``argv`` (default: the command line)."""
    return rotor_gym_main(["reproduce-paper", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
