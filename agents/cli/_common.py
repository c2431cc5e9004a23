"""What every ``rotor-gym`` subcommand shares: help layout, tables, errors, flags."""

from __future__ import annotations

import argparse
import math
import re
import sys
import textwrap
from typing import Any

__all__ = [
    "BENCH_RANDOMISED",
    "CommandError",
    "HelpFormatter",
    "add_deprecated_alias",
    "describe",
    "names",
    "positive_float",
    "positive_int",
    "print_table",
]


_LIST_ITEM = re.compile(r"(\*|-|\d+\.) ")


def _wrap(text: str, width: int, first: str = "", rest: str = "") -> list[str]:
    return textwrap.wrap(
        text, width, initial_indent=first, subsequent_indent=rest,
        break_on_hyphens=False, break_long_words=False,
    )  # fmt: skip


def _fill(text: str, width: int, first: str, rest: str) -> str:
    return "\n".join(_wrap(text, width, first, rest))


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Wraps the help to the terminal, paragraph by paragraph, and shows the defaults.

    Prose paragraphs (separated by blank lines) are refilled to the terminal's width;
    list items (``* ``, ``- ``, ``1. ``) are refilled with a hanging indent; a paragraph
    with an indented line (the examples, code) is kept as written. An option's default
    is shown unless its help already says it or there is none to show (a flag that is
    off, ``None``, an empty list, a required option).
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for para in re.split(r"\n[ \t]*\n", text.strip("\n")):
            lines = para.splitlines()
            if _LIST_ITEM.match(lines[0]):
                items: list[str] = []
                for line in lines:
                    if _LIST_ITEM.match(line) or not items:
                        items.append(line.strip())
                    else:  # the item's continuation line
                        items[-1] += " " + line.strip()
                filled = []
                for item in items:
                    match = _LIST_ITEM.match(item)
                    hang = " " * (len(match.group(0)) if match else 0)
                    filled.append(_fill(item, width, indent, indent + hang))
                out.append("\n".join(filled))
            elif any(line[:1].isspace() for line in lines):  # preformatted
                out.append("\n".join(indent + line for line in lines))
            else:
                out.append(_fill(" ".join(line.strip() for line in lines), width, indent, indent))
        return "\n\n".join(out)

    def _split_lines(self, text: str, width: int) -> list[str]:
        # as argparse's, but a hyphenated name (ppo-observer-integral) is never split
        return _wrap(" ".join(text.split()), width)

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


class _DeprecatedAlias(argparse.Action):
    """An old spelling of an option: stores into the new one's ``dest``, with a warning."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kw: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(
            f"{parser.prog}: warning: {option_string} is deprecated; use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser, old: str, new: str, dest: str, type: Any = None
) -> None:
    """Accept the option ``old`` as ``new`` (same ``dest``), hidden from ``--help``.

    Using it prints ``warning: OLD is deprecated; use NEW`` on stderr.
    """
    parser.add_argument(
        old, dest=dest, type=type, new=new, action=_DeprecatedAlias,
        default=argparse.SUPPRESS, help=argparse.SUPPRESS,
    )  # fmt: skip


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
