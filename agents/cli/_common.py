"""What every ``rotor-gym`` subcommand shares: help layout, tables, errors."""

from __future__ import annotations

import argparse
import math
import re
import sys
from typing import Any

__all__ = [
    "BENCH_RANDOMISED",
    "CommandError",
    "HelpFormatter",
    "describe",
    "names",
    "positive_float",
    "positive_int",
    "print_table",
]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows the options' defaults and keeps the description and examples as written.

    A default is shown unless the help already says it or there is none to show (a flag
    that is off, ``None``, an empty list, a required option).
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or action.required
            or default is None
            or default is False
            or default == []
            or default is argparse.SUPPRESS
        ):
            return text
        return super()._get_help_string(action)


#: The randomised case of both benchmarks (``gym.make`` keyword arguments): every field
#: that can be randomised x U(0.9, 1.1), drawn per reset, and filtered noise torques on
#: both discs (the vector env's rotors then run on coefficient columns of their own).
BENCH_RANDOMISED: dict[str, Any] = {
    "param_ranges": {
        f: (0.9, 1.1)
        for f in ("Ju", "km", "bup", "k_theta", "Jl", "Tsl", "T1", "T2", "w1", "w2", "bl")
    },
    "disturbance": {
        "upper": {"kind": "noise", "std": 0.05, "tau": 0.5},
        "lower": {"kind": "noise", "std": 0.01, "tau": 0.5},
    },
}


class CommandError(Exception):
    """A user error of a subcommand: printed as ``error: ...``, exit status 2."""


def names(text: str | None) -> list[str] | None:
    """Split a comma-separated list (``"spr,ekf"``); ``None`` or empty gives ``None``."""
    if text is None:
        return None
    items = [s.strip() for s in text.split(",") if s.strip()]
    return items or None


def print_table(markdown: str, rich_table: Any = None) -> None:
    """Print a table in full: rich on a terminal, the markdown text otherwise.

    A pipe or a file gets the markdown (rich would fit it to 80 columns and cut names
    such as ``paper-w3.5`` to ``paper-…``).
    """
    if rich_table is not None and sys.stdout.isatty():
        from rich.console import Console

        Console().print(rich_table)
    else:
        print(markdown, flush=True)


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {value}")
    return value


def describe(doc: str | None, extra: str = "") -> str:
    """A subcommand's ``--help`` description from its module docstring.

    Drops the leading ``rotor-gym NAME``: and the reST markup (````x````, ``:mod:`x```).
    """
    text = (doc or "").strip()
    text = re.sub(r"^``rotor-gym [a-z -]+``:\s*", "", text)
    text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text).replace("``", "")
    text = text[:1].upper() + text[1:]
    return f"{text}\n\n{extra.strip()}" if extra.strip() else text
