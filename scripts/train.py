#!/usr/bin/env python
"""Train an SB3 agent on a rotor env: ``rotor-gym train``.

Logic in :mod:`agents.training`, options in :mod:`agents.cli.train` (see ``--help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from agents.cli import main as rotor_gym_main


def main(argv: Sequence[str] | None = None) -> int:
    """``rotor-gym train`` with ``argv`` (default: the command line); the exit status."""
    return rotor_gym_main(["train", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
