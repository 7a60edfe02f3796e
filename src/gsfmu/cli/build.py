"""``gsfmu build``: the three FMI 2.0 co-simulation FMUs (:func:`gsfmu.fmu.build.build.build_all`)."""
from __future__ import annotations

import shutil
from pathlib import Path

from gsfmu.cli.args import add_command, check_output_file
from gsfmu.cli.output import CommandError, note, stderr_is_terminal
from gsfmu.control.design import DEFAULT_GRID, GRIDS


def add_parser(subparsers):
    """Add ``gsfmu build`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    b = add_command(subparsers, "build", run,
                    help="build AuvPlant.fmu, GainScheduledController.fmu, TrajectoryReference.fmu",
                    description="Build the three FMI 2.0 co-simulation FMUs (pythonfmu). By default "
                                "they are self-contained: each carries its code and a CPython runtime "
                                "with numpy, and runs on Linux x86_64 in C hosts without Python "
                                "installed, in Python hosts (CPython 3.10-3.13 with numpy) on the host's "
                                "interpreter, and in Python hosts without numpy on their own runtime in a "
                                "server process.")
    b.add_argument("-o", "--output", default="fmus", help="output folder")
    b.add_argument("--gain-table", help="gain table to embed in the controller "
                                        "(default: OUTPUT/gain_table.json, the shipped reference if missing)")
    b.add_argument("--docs", help="also write the variable tables to this file, e.g. docs/fmus.md (default: none)")
    b.add_argument("--runtime", choices=("bundled", "host"), default="bundled",
                   help="bundled: self-contained FMUs (about 20 MB each); host: lean FMUs "
                        "(about 0.5 MB) that need a Python host with numpy, or a shared libpython "
                        "3.10-3.13 that the process can find")


def _default_table(table: Path, out: Path, verbosity: int) -> None:
    """``table`` (OUTPUT/gain_table.json, missing) made: the shipped reference of the default
    grid, or that grid designed where none ships."""
    from gsfmu.cli.design import design_grid
    from gsfmu.cosim.artifacts import default_reference
    reference = default_reference()
    if reference is not None:
        note(f"no gain table at {table}: taking the shipped reference {reference.name} of the {DEFAULT_GRID} grid")
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(reference, table)
    else:
        note(f"no gain table at {table}: designing the {DEFAULT_GRID} grid first")
        design_grid(table, *GRIDS[DEFAULT_GRID], progress_bar=stderr_is_terminal() and verbosity >= 0)


def run(args) -> int:
    """``gsfmu build``: the FMUs into OUTPUT; a build tool's failure ends it (status 1).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    from gsfmu.fmu.build.build import build_all, variables_markdown
    parser = args.parser
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        parser.error(f"argument -o/--output: {out} is a file, not a folder")
    check_output_file(parser, args.docs, "--docs")
    table = Path(args.gain_table) if args.gain_table else out / "gain_table.json"
    if args.gain_table:
        from gsfmu.cosim.artifacts import load_table_file
        _, problem = load_table_file(table)
        if problem:
            parser.error(f"argument --gain-table: {problem}")
    if not table.exists():
        _default_table(table, out, args.verbosity)
    try:
        fmus = build_all(out, table, runtime=args.runtime)
    except Exception as exc:          # a build tool failed (pythonfmu, gcc): say which, no traceback
        raise CommandError(f"{type(exc).__name__}: {exc}") from None
    for f in fmus:
        print(f"wrote {f}")
    if args.docs:
        Path(args.docs).write_text(variables_markdown(fmus))
        print(f"wrote {args.docs}")
    return 0
