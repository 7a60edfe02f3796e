"""``gsfmu mission``: a mission scenario file written from a survey pattern
(:func:`gsfmu.guidance.mission.lawnmower`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gsfmu.cli.args import Formatter, add_command

DEFAULT_NAME = "survey_lawnmower"      # the shipped scenarios/survey_lawnmower.toml's name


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
    lm.add_argument("--name", help="the scenario's name, which names its results folder (default: the stem of "
                                   f"-o, e.g. my_survey for -o my_survey.toml; {DEFAULT_NAME} on stdout)")
    lm.add_argument("-o", "--output", type=Path, help="file to write (default: stdout)")


def scenario_name(name: str | None, output: Path | None) -> str:
    """The scenario's name: ``name`` (--name) if given, else the stem of ``output`` (-o), so
    that the file's run writes ``results/STEM`` and not the shipped survey's folder, else
    :data:`DEFAULT_NAME`.

    Parameters
    ----------
    name : str or None
        --name.
    output : Path or None
        -o.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        The name is not a valid scenario name (gsfmu.scenario.scenario.NAME_RE).
    """
    from gsfmu.scenario.scenario import NAME_RE
    if name is not None:
        chosen, what, hint = name, f"argument --name: {name!r}", ""
    elif output is not None:
        chosen = output.stem
        what, hint = f"argument -o/--output: the file's stem {chosen!r} (the default --name)", "; give --name"
    else:
        return DEFAULT_NAME
    if not NAME_RE.fullmatch(chosen):
        raise ValueError(f"{what} is not a scenario name: 1..64 letters, digits, '_', '.' or '-', starting "
                         f"with a letter or digit{hint}")
    return chosen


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
        name = scenario_name(args.name, args.output)
    except ValueError as exc:
        args.parser.error(str(exc))
    try:
        text = lawnmower(args.legs, args.leg_length, args.spacing, args.speed, args.depth, 0.0, args.transition,
                         args.current_speed, args.current_direction, args.interval, args.format, name)
    except ValueError as exc:
        args.parser.error(str(exc))
    if args.output:
        args.output.write_text(text)
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0
