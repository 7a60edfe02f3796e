"""``gsfmu run``: one scenario co-simulated with the FMUs
(:func:`gsfmu.cosim.scenario_run.run_scenario`), its results folder and what it measured."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from gsfmu.cli.args import (
    add_command,
    add_fmus_options,
    check_fmu_folder,
    check_output_dir,
    open_unit_float,
    positive_float,
)
from gsfmu.cli.output import CommandError, default_run_folder
from gsfmu.cli.text import grid_text, master_line, segment_end_lines
from gsfmu.control.design import DEFAULT_GRID
from gsfmu.formats import formatted
from gsfmu.results.targets import missed, segment_ends

TARGET_MISSED = 3        # the exit status of `gsfmu run --check` when a segment end misses its target


def add_parser(subparsers):
    """Add ``gsfmu run`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    r = add_command(subparsers, "run", run,
                    help="co-simulate a scenario (FMUs + fmpy master), write results, figures, report",
                    description="Co-simulate a scenario file with the three FMUs and the fmpy master. "
                                "Takes the shipped reference gain table (or designs one where none matches) "
                                "and builds the FMUs when missing or stale; FMUs "
                                "given with --fmus that were built from another table run with theirs. "
                                "The results folder is written atomically: an interrupted run (Ctrl-C, "
                                "SIGTERM, SIGHUP: status 130, 143, 129) leaves the previous one as it was; a run whose FMU failed "
                                "writes the results up to then, with completed false and why in summary.json "
                                "(status 1). After the run each segment end is printed against its target "
                                "([targets] end_error_m): a line per missed target and the count of met ones.")
    req = r.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    step = r.add_mutually_exclusive_group()
    step.add_argument("--fixed-step", type=positive_float("s"),
                      help="fixed communication step, s, > 0, at most the gain table's smallest h_max (the "
                           "controller's max_step) and at most 1,000,000 steps over the scenario "
                           "(default: the file's master settings)")
    step.add_argument("--rtol", type=open_unit_float,
                      help="variable step with this relative tolerance, 0 < rtol < 1 (default: the file's "
                           "master settings)")
    r.add_argument("--gain-table", help="gain-table file for the controller, overriding the scenario's "
                                        "controller.gain_table (default: the scenario's; \"auto\": the table "
                                        "embedded in up-to-date FMUs in --fmus, else FMUS/gain_table.json, "
                                        f"the shipped reference table of the {grid_text(DEFAULT_GRID)} "
                                        "(designed afresh only where no shipped table matches the code); with "
                                        "[plant.actuators], the paper grid designed for those actuators)")
    r.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "summary.json (default: results/NAME, with -fixed-STEP, -rtol-RTOL, "
                                          "-table-STEM appended for --fixed-step, --rtol, --gain-table)")
    r.add_argument("--check", action="store_true",
                   help="exit with status 3 when a segment end misses its target ([targets] end_error_m in the "
                        "scenario), after writing the results; a run whose FMU failed still exits with status 1 "
                        "(default: the targets are reported, the status is 0)")
    add_fmus_options(r)


def load_scenario_with_table(scenario_path, gain_table=None):
    """The scenario file loaded, with ``gain_table`` (a ``--gain-table`` path) replacing its
    ``controller.gain_table``.

    Parameters
    ----------
    scenario_path : str or path-like
        The scenario file.
    gain_table : str or path-like, optional
        A --gain-table file.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        The file is not a valid scenario.
    """
    from gsfmu.scenario.scenario import load_scenario
    scenario = load_scenario(scenario_path)
    if gain_table is not None:
        scenario = dataclasses.replace(scenario, controller=dataclasses.replace(
            scenario.controller, gain_table=Path(gain_table).resolve()))
    return scenario


def _check_arguments(args) -> None:
    from gsfmu.cosim.artifacts import load_table_file
    parser = args.parser
    if args.gain_table is not None:
        _, problem = load_table_file(args.gain_table)
        if problem:
            parser.error(f"argument --gain-table: {problem}")
    check_fmu_folder(parser, args.fmus, args.build)
    check_output_dir(parser, args.output, ("summary.json",))


def _print_targets(summary) -> None:
    """A line per segment end that misses its target, then how many met theirs."""
    ends = segment_ends(summary)
    for end in missed(summary):
        span = f"segment {end.index} ({formatted(end.t_start, '.1f')} to {end.t_end:.1f} s)"
        if not end.reached:
            print(f"target missed: {span}: not reached, target {formatted(end.target, '.4f')} m")
        else:
            print(f"target missed: {span}: |p - p_R| = {end.error:.4f} m at its end, target {end.target:.4f} m")
    print(f"targets met: {sum(end.met for end in ends)} of {len(ends)} segment ends")


def _print_summary(outcome) -> None:
    summary = outcome.summary
    print("\n".join(segment_end_lines(summary["segments"])))
    _print_targets(summary)
    print(f"max |p - p_R| = {formatted(summary['max_position_error_m'], '.4f')} m at t = "
          f"{formatted(summary['max_position_error_time_s'], '.1f')} s, rms {formatted(summary['rms_position_error_m'], '.4f')} m")
    print(master_line(outcome.master.mode, summary["steps"], summary["wall_time_s"], summary["realtime_factor"]))
    print(f"wrote {outcome.folder}/{summary['results_file']}, summary.json, steps.csv, figures/, report.html")


def _run(args, scenario, out):
    """:func:`gsfmu.cosim.scenario_run.run_scenario`, a step it refuses named by where it came
    from (--fixed-step or the scenario's master.step_s)."""
    from gsfmu.cosim.scenario_run import StepError, run_scenario
    try:
        return run_scenario(scenario, out, args.fmus, fixed_step=args.fixed_step, rtol=args.rtol,
                            progress=args.verbosity >= 0)
    except StepError as exc:
        if args.fixed_step is not None:
            args.parser.error(f"argument --fixed-step: {exc}")
        raise StepError(f"{args.scenario}: master.step_s: {exc}") from None


def run(args) -> int:
    """``gsfmu run``: the checks, :func:`gsfmu.cosim.scenario_run.run_scenario`, what it measured.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status: 0, or with ``--check`` 3 when a segment end misses its target (a run
        whose FMU failed: its results printed, then CommandError).
    """
    _check_arguments(args)
    scenario = load_scenario_with_table(args.scenario, args.gain_table)
    out = Path(args.output) if args.output else default_run_folder(scenario.name, args.fixed_step, args.rtol,
                                                                   args.gain_table)
    if not args.output:
        check_output_dir(args.parser, out, ("summary.json",))
    outcome = _run(args, scenario, out)
    _print_summary(outcome)
    if outcome.result.error is not None:
        raise CommandError(f"{outcome.result.error}; results up to t = {outcome.summary['t_reached_s'] or 0:.3f} s "
                           "written (summary.json: completed false)")
    return TARGET_MISSED if args.check and missed(outcome.summary) else 0
