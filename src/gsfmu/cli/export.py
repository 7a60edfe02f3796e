"""``gsfmu export``: SSP, OSP and FMI cross-check files of a scenario for third-party tools
(:func:`gsfmu.export.export`)."""
from __future__ import annotations

from pathlib import Path

from gsfmu.cli.args import add_command, positive_float
from gsfmu.cli.output import CommandError


def add_parser(subparsers):
    """Add ``gsfmu export`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    x = add_command(subparsers, "export", run, help="write SSP, OSP and FMI cross-check files for third-party tools",
                    description="For a scenario, write OUT/NAME.ssp (SSP 1.0: SystemStructure.ssd with the "
                                "scenario's connections and parameter bindings, the FMUs under resources/), "
                                "OUT/fmus/, OUT/osp/fixed/ and OUT/osp/ecco/OspSystemStructure.xml (libcosim "
                                "fixed step and ECCO) and OUT/cross-check/ (FMI cross-check layout). "
                                "Takes the shipped reference gain table (or designs one where none matches) "
                                "and builds the FMUs when missing or stale.")
    req = x.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    x.add_argument("-o", "--output", help="output folder (default: dist/NAME)")
    x.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    x.add_argument("--step", type=positive_float("s"),
                   help="fixed communication step of the SSD and the fixed-step OSP file, s (default: 0.01)")


def run(args) -> int:
    """``gsfmu export``: the FMUs made where needed, then the files; a failure to write them
    ends it (status 1).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    from gsfmu.cosim import artifacts
    from gsfmu.export import export
    from gsfmu.export.values import ExportError
    from gsfmu.scenario.scenario import load_scenario
    if args.output and Path(args.output).exists() and not Path(args.output).is_dir():
        args.parser.error(f"argument -o/--output: {args.output} is a file, not a folder")
    scenario = load_scenario(args.scenario)
    made = artifacts.ensure_artifacts(scenario, args.fmus)
    scenario = made.scenario or scenario
    out = Path(args.output or Path("dist") / scenario.name)
    try:
        written = export(scenario, made.fmus, out, **({"step": args.step} if args.step is not None else {}))
    except (ExportError, OSError) as exc:
        raise CommandError(str(exc)) from None
    for key in ("ssp", "osp_fixed", "osp_ecco"):
        print(f"wrote {written[key]}")
    for d in written.get("cross_check_models", []):
        print(f"wrote {d}/")
    return 0
