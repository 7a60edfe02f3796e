"""``gsfmu campaign``: the co-simulations of a campaign file on Dask distributed
(:func:`gsfmu.campaign.engine.execute`), their results folder written atomically."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from gsfmu.cli.args import add_command, add_fmus_options, check_fmu_folder, check_output_dir, positive_int
from gsfmu.cli.output import SCHEDULER_TIMEOUT_S, CommandError, note, scheduler_problem, stderr_is_terminal


def add_parser(subparsers):
    """Add ``gsfmu campaign`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    c = add_command(subparsers, "campaign", run, help="run a robustness campaign (many co-simulations) on Dask",
                    description="Run the co-simulations of a campaign file (varied currents, plant "
                                "perturbations, initial offsets, master settings) in parallel on Dask "
                                "distributed: a local cluster of worker processes by default, a running "
                                "scheduler with --scheduler.  Writes runs.csv, campaign.json, figures/, "
                                "report.html (atomically).  Exit status 0 when every run was carried out, "
                                "whether or not it met the failure criteria (runs.csv says which did not); 1 "
                                "when a run could not be (an FMU, run or task error); 3 with --check when a "
                                "run failed the criteria.")
    req = c.add_argument_group("required arguments")
    req.add_argument("file", help="campaign file (TOML), e.g. scenarios/currents.toml")
    c.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "campaign.json (default: results/NAME)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://scheduler.example:8786; "
                                       f"checked first (it must answer within {SCHEDULER_TIMEOUT_S:g} s) "
                                       "(default: start a LocalCluster on this machine)")
    c.add_argument("--workers", type=positive_int,
                   help="local worker processes, one run at a time each (default: up to 2)")
    c.add_argument("--check", action="store_true",
                   help="exit with status 3 when a run fails the campaign's failure criteria (lost track, not "
                        "back on the path at a segment end, too long at a limit), after writing the results; a "
                        "run that could not be carried out still exits with status 1 (default: the failures "
                        "are reported, the status is 0)")
    add_fmus_options(c)


def _campaign_and_folder(args):
    """The campaign file loaded and its results folder, every argument checked."""
    import gsfmu.campaign as cp
    parser = args.parser
    if args.scheduler and args.workers is not None:
        parser.error("argument --workers: not allowed with --scheduler (the cluster has its own workers)")
    check_fmu_folder(parser, args.fmus, args.build)
    check_output_dir(parser, args.output, ("campaign.json",))
    camp = cp.load_campaign(args.file)
    cp.check_steps(camp)                  # the step count; the h_max once the gain table is known
    out = Path(args.output or Path("results") / camp.name)
    if not args.output:
        check_output_dir(parser, out, ("campaign.json",))
    if args.scheduler:
        problem = scheduler_problem(args.scheduler)
        if problem:
            parser.error(f"argument --scheduler: {problem}")
    return camp, out


def _write(out: Path, camp, rows, engine) -> dict:
    """The results folder written atomically; its aggregate figures."""
    import gsfmu.campaign as cp
    from gsfmu.report.html import write_report
    from gsfmu.results.folder import AtomicFolder, Interrupted, signal_of
    try:
        with AtomicFolder(out) as folder:
            agg = cp.write_results(folder.path, camp, rows, engine)
            write_report(folder.path)
            folder.commit()
    except KeyboardInterrupt as exc:
        raise Interrupted(target=out, writing=True, signum=signal_of(exc)) from None
    return agg


def _print_aggregate(agg: dict, engine: dict, out: Path) -> None:
    e = agg["errors_over_completed_runs"]

    def pct(d):
        return "-" if d is None else f"p50 {d['p50']:.3f}  p90 {d['p90']:.3f}  p99 {d['p99']:.3f}  max {d['max']:.3f}"
    errors = f" ({agg['run_errors']} could not be carried out)" if agg["run_errors"] else ""
    print(f"{agg['runs']} runs: {agg['ok']} ok, {agg['failed']} failed{errors}; "
          f"{engine['wall_s']:.1f} s ({agg['engine']['runs_per_minute']:.1f} runs/min)")
    print(f"max |p - p_R| (m):            {pct(e['max_position_error_m'])}")
    print(f"worst end of segment (m):     {pct(e['end_error_max_m'])}")
    for f in agg["failures"][:10]:
        print(f"  run {f['index']} failed: {f['reason']}")
    if agg["warnings"]:
        print(f"{agg['warnings']} runs with a command at an actuator limit (column 'warning' of runs.csv)")
    print(f"wrote {out}/runs.csv, campaign.json, figures/, report.html")


def run(args) -> int:
    """``gsfmu campaign``: the checks, the FMUs made where needed, the runs, the results.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status: 1 when a run could not be carried out, 3 with ``--check`` when a run
        failed the failure criteria, else 0.
    """
    import gsfmu.campaign as cp
    from gsfmu.cosim import artifacts
    from gsfmu.results.folder import FolderLock
    from gsfmu.scenario.scenario import load_scenario
    camp, out = _campaign_and_folder(args)
    with FolderLock(out):
        fmus = artifacts.ensure_artifacts(load_scenario(camp.scenario_path), args.fmus,
                                          check=lambda scenario, table: cp.check_steps(camp, table)).fmus
        n = camp.n_runs()
        where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else \
            f"a local Dask cluster of {args.workers or min(os.cpu_count() or 1, 2)} worker process(es)"
        note(f"campaign {camp.name}: {n} runs of {camp.scenario.name} on {where}")
        try:
            rows, engine = cp.execute(camp, fmus, scheduler=args.scheduler, workers=args.workers,
                                      progress=args.verbosity >= 0 and stderr_is_terminal())
        except OSError as exc:            # e.g. the scheduler went away
            raise CommandError(f"cannot reach the Dask scheduler {args.scheduler}: {exc}") from None
        agg = _write(out, camp, rows, engine)
    _print_aggregate(agg, engine, out)
    return _status(agg, out, args.check)


def _status(agg: dict, out: Path, check: bool) -> int:
    """The exit status (``gsfmu campaign --help``), a line on stderr for 1 and 3."""
    where = f"causes in {out}/campaign.json"
    if agg["run_errors"]:
        print(f"gsfmu campaign: {agg['run_errors']} of {agg['runs']} runs could not be carried out (status 1; "
              f"{where})", file=sys.stderr)
        return 1
    if agg["failed"] and check:
        print(f"gsfmu campaign: {agg['failed']} of {agg['runs']} runs failed the failure criteria (--check: "
              f"status 3; {where})", file=sys.stderr)
        return 3
    return 0

