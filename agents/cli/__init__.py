"""The ``rotor-gym`` command (installed with the package; ``python -m agents.cli`` too).

Subcommands, one module each (:mod:`agents.cli.demo`, ...), each with ``HELP``,
``DESCRIPTION``, ``EPILOG``, ``add_arguments(parser)`` and ``run(args) -> exit status``.
Their modules import only what ``--help`` needs; the work imports the rest, so every
``--help`` works on the core install, and a subcommand that needs an extra says which.

``scripts/*.py`` are thin wrappers over these subcommands.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from agents.cli._common import CommandError, HelpFormatter
from rotor_gym.extras import MissingExtraError

__all__ = ["COMMANDS", "build_parser", "main"]

#: Subcommand -> module of :mod:`agents.cli`; ``bench`` has its own subcommands.
COMMANDS: dict[str, str] = {
    "demo": "demo",
    "reproduce-paper": "paper",
    "train": "train",
    "evaluate": "evaluate",
    "ablation": "ablation",
    "identify": "identify",
    "bench env": "bench_env",
    "bench vector": "bench_vector",
    "bench training": "bench_training",
}

_EPILOG = """examples:
  rotor-gym demo                                  # the paper's story, figures
  rotor-gym reproduce-paper --out results/paper   # Figures 4-6 of the paper
  rotor-gym evaluate --policy lqi --out runs/eval # LQI on the default-v1 suite
  rotor-gym train --algo ppo --out runs/ppo-obs   # train PPO (resumable)
  rotor-gym ablation --out results/ablation       # compare state estimators
  rotor-gym bench env --quick                     # speed ratio and accuracy

'rotor-gym COMMAND --help' shows each command's options, defaults and examples. Long
commands show a progress bar on a terminal (on stderr), and none in a pipe.
"""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rotor-gym")
    except PackageNotFoundError:  # run from a source tree that is not installed
        import rotor_gym

        return rotor_gym.__version__


def _add(sub: argparse._SubParsersAction, name: str, module: ModuleType) -> None:
    p = sub.add_parser(
        name,
        help=module.HELP,
        description=module.DESCRIPTION,
        epilog=module.EPILOG,
        formatter_class=HelpFormatter,
    )
    module.add_arguments(p)
    p.set_defaults(_run=module.run)


def build_parser() -> argparse.ArgumentParser:
    """The ``rotor-gym`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="rotor-gym",
        description="A two-disc rotor with set-valued Stribeck friction (Juloski et al.): "
        "Gymnasium envs, the SPR observer, controllers and trained agents.",
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    bench_sub = None
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"agents.cli.{module_name}")
        if name.startswith("bench "):
            if bench_sub is None:
                bench = sub.add_parser(
                    "bench",
                    help="benchmarks: single env (and accuracy), vector env, time to parity",
                    description="Benchmarks. Each prints ratios to a peer measured in the "
                    "same run (absolute rates vary with the machine and its load).",
                    epilog="examples:\n  rotor-gym bench env --quick\n"
                    "  rotor-gym bench vector --quick\n  rotor-gym bench training\n",
                    formatter_class=HelpFormatter,
                )
                bench_sub = bench.add_subparsers(dest="bench", metavar="BENCH", required=True)
            _add(bench_sub, name.split()[1], module)
        else:
            _add(sub, name, module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rotor-gym`` with ``argv`` (default: the command line); returns the exit status.

    User errors (bad values, a missing extra, missing files, an output folder another
    process writes into) print ``error: ...`` on stderr and give status 2; Ctrl-C gives
    130.
    """
    from agents.locks import FolderInUseError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args._run(args)
    except (
        CommandError, MissingExtraError, ValueError, FileNotFoundError, NotADirectoryError,
        FolderInUseError,
    ) as exc:  # fmt: skip
        print(f"rotor-gym {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130
    return status
