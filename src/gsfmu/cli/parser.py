"""The ``gsfmu`` command line: trim, design, build, run, report, export, campaign and mission
(each subcommand a module of gsfmu.cli with its options, defaults and help)."""
from __future__ import annotations

import argparse

from gsfmu import __version__
from gsfmu.cli import build, campaign, design, export, mission, report, run, trim
from gsfmu.cli.args import Parser, add_global_verbosity

DESCRIPTION = """\
Trajectory tracking of an autonomous underwater vehicle with a gain-scheduled H-infinity
controller (Silvestre, Pascoal & Kaminer 2002), as three FMI 2.0 co-simulation FMUs run by
an fmpy-based master: trim the vehicle, design the gain table, build the FMUs, co-simulate
a scenario or a campaign of them, and write reports and files for other FMI tools.

Start with `gsfmu run scenarios/s_manoeuvre.toml`; `gsfmu COMMAND --help` lists a
command's options and their defaults."""

COMMANDS = (trim, design, build, run, report, export, campaign, mission)   # in the order of --help


def build_parser() -> argparse.ArgumentParser:
    """The ``gsfmu`` argument parser with its subcommands; each sets ``args.run`` (what to call
    with the arguments) and ``args.parser`` (its own parser, for one-line mistakes).

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = Parser(prog="gsfmu", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gsfmu {__version__}")
    add_global_verbosity(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser
