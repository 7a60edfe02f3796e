"""The ``gsfmu`` command line: trim, design, build, run, report, export, campaign and mission
(each subcommand a module of gsfmu.cli with its options, defaults and help)."""
from __future__ import annotations

import argparse

from gsfmu import __version__
from gsfmu.cli import build, campaign, design, export, mission, report, run, trim
from gsfmu.cli.args import Parser

COMMANDS = (trim, design, build, run, report, export, campaign, mission)   # in the order of --help


def build_parser() -> argparse.ArgumentParser:
    """The ``gsfmu`` argument parser with its subcommands; each sets ``args.run`` (what to call
    with the arguments) and ``args.parser`` (its own parser, for one-line mistakes).

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = Parser(prog="gsfmu", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gsfmu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser
