"""``rotor-gym identify``: fit the rotor's parameters to a recorded experiment.

Reads a CSV record with the columns ``t,u,theta_u,theta_l`` (time [s], input voltage
held over each period [V], upper and lower encoder angles [rad]; a header line is
required), fits the lower-disc friction law (13) (or the fields of ``--free``) by output
error with the exact simulator (rotor_gym.identify.fit_params), prints the fitted table
(value, standard error, initial value, undetermined flag) and writes the friction-curve
plot. The experiment protocol is in docs/identification.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.cli._common import CommandError, describe, positive_float, positive_int

HELP = "fit the friction law (13) to a recorded experiment (CSV t,u,theta_u,theta_l)"
DESCRIPTION = describe(
    __doc__,
    """
The plot needs the [plots] extra (matplotlib); --no-plot runs on the core install.""",
)
EPILOG = """examples:
  rotor-gym identify data.csv              # the table; plot data_friction.png
  rotor-gym identify data.csv --out results/ident --json results/ident/fit.json
  rotor-gym identify data.csv --free Tsl,T1,T2,w1,w2,bl,Jl --initial my_rig.json
  rotor-gym identify data.csv --plot friction.png --segment 1.5
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``identify``."""
    p.add_argument("csv", type=Path, help="the record: CSV with columns t,u,theta_u,theta_l")
    p.add_argument(
        "--free",
        default="Tsl,T1,T2,w1,w2,bl",
        help="comma-separated fields of RotorParams to fit",
    )
    p.add_argument(
        "--initial",
        type=Path,
        default=None,
        help="JSON object of RotorParams fields: the known values and the start (Table I "
        "for the fields it leaves out)",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output folder (default: beside the CSV)"
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        help="friction-curve PNG (default: <out>/<csv stem>_friction.png)",
    )
    p.add_argument("--no-plot", action="store_true", help="write no plot")
    p.add_argument("--json", type=Path, default=None, help="also write the result as JSON here")
    p.add_argument(
        "--segment", type=positive_float, default=2.0, help="longest shooting segment [s]"
    )
    p.add_argument("--max-nfev", type=positive_int, default=100, help="most residual evaluations")


def _initial(path: Path | None) -> object:
    from rotor_gym.params import RotorParams

    if path is None:
        return RotorParams()
    from agents.io import read_json

    data = read_json(path)
    if not isinstance(data, dict):
        raise CommandError(f"{path}: expected a JSON object of RotorParams fields")
    fields = set(RotorParams.__dataclass_fields__)
    unknown = sorted(set(data) - fields)
    if unknown:
        raise CommandError(f"{path}: unknown RotorParams field(s) {unknown}")
    return RotorParams(**data)


def run(args: argparse.Namespace) -> int:
    """Run ``identify``; returns the exit status."""
    from agents.cli._common import names
    from agents.io import atomic_write_json
    from rotor_gym.extras import require
    from rotor_gym.identify import fit_params, read_csv

    if not args.no_plot:
        require("rotor-gym identify (the plot; --no-plot skips it)", "matplotlib")
    if not args.csv.is_file():
        raise FileNotFoundError(f"no such record: {args.csv}")
    free = names(args.free)
    if free is None:
        raise CommandError("--free names no field")
    initial = _initial(args.initial)
    out = args.out if args.out is not None else args.csv.parent
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out is not a folder: {out}")
    t, u, theta_u, theta_l = read_csv(args.csv)
    result = fit_params(
        t, u, theta_u, theta_l, initial=initial, free=free,  # type: ignore[arg-type]
        segment=args.segment, max_nfev=args.max_nfev,
    )  # fmt: skip
    print(f"record: {args.csv} ({t.size} samples, dt = {t[1] - t[0]:.6g} s)")
    print(result.table())
    print(
        f"rms residual {result.rms:.3e} rad over {result.n_segments} segments; "
        f"{result.n_fev} evaluations, {result.elapsed_s:.1f} s; {result.message}"
    )
    flagged = [f for f in result.free if result.undetermined[f]]
    if flagged:
        print(f"undetermined by this record: {', '.join(flagged)}")
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_plot:
        from rotor_gym.identify.plot import save_friction_plot

        path = args.plot if args.plot is not None else out / f"{args.csv.stem}_friction.png"
        save_friction_plot(result, path)
        print(f"friction curve: {path}")
    if args.json is not None:
        atomic_write_json(args.json, result.as_dict())
        print(f"result: {args.json}")
    return 0
