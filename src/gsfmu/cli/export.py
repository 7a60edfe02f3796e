"""``gsfmu export``: SSP, OSP and FMI cross-check files of a scenario for third-party tools
(:func:`gsfmu.export.export`)."""
from __future__ import annotations

from pathlib import Path

from gsfmu.cli.args import add_command, add_fmus_options, check_fmu_folder, check_output_dir, positive_float
from gsfmu.cli.output import CommandError

MARKERS = ("osp/fixed/OspSystemStructure.xml",)     # a folder `gsfmu export` wrote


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
    x.add_argument("-o", "--output", help="output folder; an existing one is written into only if it is empty or "
                                          "holds an earlier export (osp/fixed/OspSystemStructure.xml) "
                                          "(default: dist/NAME)")
    add_fmus_options(x)
    x.add_argument("--step", type=positive_float("s"),
                   help="fixed communication step of the SSD and the fixed-step OSP file, s, at most the "
                        "gain table's smallest h_max (the controller's max_step) (default: 0.01)")


def _artifacts(args, scenario, step: float):
    """The FMUs made where needed, a --step above the gain table's h_max refused first."""
    from gsfmu.cosim import artifacts
    from gsfmu.cosim.scenario_run import StepError, check_step_h_max, coupling

    def check(sc, table):
        try:
            check_step_h_max(step, table, coupling(sc.master))
        except StepError as exc:
            args.parser.error(f"argument --step: {exc}")
    return artifacts.ensure_artifacts(scenario, args.fmus, check=check)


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
    from gsfmu.export import export
    from gsfmu.export.values import FIXED_STEP, ExportError
    from gsfmu.scenario.scenario import load_scenario
    check_fmu_folder(args.parser, args.fmus, args.build)
    check_output_dir(args.parser, args.output, MARKERS)
    scenario = load_scenario(args.scenario)
    out = Path(args.output or Path("dist") / scenario.name)
    if not args.output:
        check_output_dir(args.parser, out, MARKERS)
    step = FIXED_STEP if args.step is None else args.step
    made = _artifacts(args, scenario, step)
    scenario = made.scenario or scenario
    try:
        written = export(scenario, made.fmus, out, step=step)
    except (ExportError, OSError) as exc:
        raise CommandError(str(exc)) from None
    for key in ("ssp", "osp_fixed", "osp_ecco"):
        print(f"wrote {written[key]}")
    for d in written.get("cross_check_models", []):
        print(f"wrote {d}/")
    return 0
