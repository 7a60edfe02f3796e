"""``gsfmu mission``: a mission scenario file written from a survey pattern
(:func:`gsfmu.guidance.mission.lawnmower`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gsfmu.cli.args import Formatter, add_command


def add_parser(subparsers):
    """Add ``gsfmu mission`` and its pattern, ``lawnmower``, with their options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    m = subparsers.add_parser("mission", help="write a mission scenario file (a lawnmower survey)",
                              description="Write a mission scenario file.", formatter_class=Formatter)
    kinds = m.add_subparsers(dest="kind", required=True, metavar="PATTERN")
    lm = add_command(kinds, "lawnmower", run, help="a lawnmower survey (gsfmu.guidance.mission.lawnmower)",
                     description="Write a lawnmower survey: straight legs joined by 180 deg turns of radius "
                                 "SPACING / 2, alternately to starboard and to port, every joint ramped "
                                 "(gsfmu.guidance.mission.lawnmower).")
    lm.add_argument("--legs", type=int, default=40, help="number of straight legs")
    lm.add_argument("--leg-length", type=float, default=1000.0, help="m")
    lm.add_argument("--spacing", type=float, default=50.0, help="m between legs (turn diameter)")
    lm.add_argument("--speed", type=float, default=2.0, help="m/s")
    lm.add_argument("--depth", type=float, default=10.0, help="m")
    lm.add_argument("--transition", type=float, default=6.0, help="s, ramps at the joints")
    lm.add_argument("--current-speed", type=float, default=0.0, help="m/s (default: 0, no current)")
    lm.add_argument("--current-direction", type=float, default=0.0,
                    help="deg, where the current flows to (default: 0, north)")
    lm.add_argument("--interval", type=float, default=0.5, help="s between results rows (0: every point)")
    lm.add_argument("--format", choices=("csv", "binary"), default="binary", help="results file format")
    lm.add_argument("--name", default="survey_lawnmower", help="the scenario's name")
    lm.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")


def run(args: argparse.Namespace) -> int:
    """``gsfmu mission lawnmower``: the scenario's text to stdout or to -o (an argument out of
    range ends it, status 2).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    from gsfmu.guidance.mission import lawnmower
    try:
        text = lawnmower(args.legs, args.leg_length, args.spacing, args.speed, args.depth, 0.0, args.transition,
                         args.current_speed, args.current_direction, args.interval, args.format, args.name)
    except ValueError as exc:
        args.parser.error(str(exc))
    if args.output:
        args.output.write_text(text)
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
