"""``gsfmu trim``: the trim of the vehicle on a helix (paper section 3.2), or of the paper's six
design points."""
from __future__ import annotations

import json
import math
from pathlib import Path

from gsfmu.cli.args import add_command, check_output_file, finite_float
from gsfmu.cli.text import format_trim, paper_points_text
from gsfmu.model.trim import TABLE_I_POINTS, trim_helix


def add_parser(subparsers):
    """Add ``gsfmu trim`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    p = add_command(subparsers, "trim", run, help="trim the vehicle on a helix eta = [V, yaw rate, gamma]",
                    description="Trim on a helix with roll = 0 and bow planes = 0 (paper section 3.2). "
                                "Paper units: m/s, deg/s, deg; gamma > 0 climbs.")
    req = p.add_argument_group("required arguments (unless --table-i)")
    req.add_argument("--speed", type=finite_float, help="total speed V, m/s (> 0)")
    req.add_argument("--yaw-rate", type=finite_float, help="yaw rate, deg/s")
    req.add_argument("--gamma", type=finite_float, help="flight-path angle, deg (|gamma| < 90, > 0 climbs)")
    p.add_argument("--table-i", action="store_true",
                   help=f"trim the six design points of the paper instead ({paper_points_text()})")
    p.add_argument("--json", action="store_true", help="print SI values as JSON (default: a table in paper units)")
    p.add_argument("-o", "--output", help="also write the JSON to this file (default: none)")


def _points(args, parser):
    if args.table_i:
        given = [f"--{n}" for n in ("speed", "yaw-rate", "gamma") if getattr(args, n.replace("-", "_")) is not None]
        if given:
            parser.error(f"argument {given[0]}: not allowed with --table-i (it trims the paper's six points: "
                         f"{paper_points_text()})")
        return TABLE_I_POINTS
    missing = [f"--{n}" for n in ("speed", "yaw-rate", "gamma") if getattr(args, n.replace("-", "_")) is None]
    if missing:
        parser.error(f"the following arguments are required: {', '.join(missing)} (or --table-i)")
    if args.speed <= 0:
        parser.error(f"argument --speed: must be > 0 m/s, got {args.speed:g}")
    if abs(args.gamma) >= 90:
        parser.error(f"argument --gamma: must satisfy |gamma| < 90 deg, got {args.gamma:g}")
    return ((args.speed, args.yaw_rate, args.gamma),)


def run(args) -> int:
    """``gsfmu trim``: print the trims (and write them with -o); a TrimError ends it (status 1).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    check_output_file(args.parser, args.output)
    trims = [trim_helix(V, math.radians(yr), math.radians(g)) for V, yr, g in _points(args, args.parser)]
    data = [t.to_dict() for t in trims]
    payload = data[0] if len(data) == 1 and not args.table_i else data
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(payload, indent=2) + "\n")
    if args.json:
        print(json.dumps(payload, indent=2))
    else:
        print("\n\n".join(format_trim(t) for t in trims))
        if args.output:
            print(f"\nwrote {args.output}")
    return 0
