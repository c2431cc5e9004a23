"""``python -m agents.cli``: the ``rotor-gym`` command."""

from agents.cli import main

raise SystemExit(main())
