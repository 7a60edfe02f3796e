"""The ``gsfmu`` command line.

Exit status: 0 success; 1 the work failed (a trim, design, build or co-simulation error, or,
for ``campaign``, at least one failed run); 2 bad arguments or input files (one line on stderr
naming the argument, checked before any work starts); 130 interrupted (Ctrl-C); 141 the
reader of stdout went away (e.g. ``| head``)."""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

from gsfmu.cli.args import _check_output_dir, _check_output_file, _join_negative_values
from gsfmu.cli.output import default_run_folder, scheduler_problem
from gsfmu.cli.text import _fmt, _format_trim, _point_text, design_table_text, master_line, reference_comparison_text
from gsfmu.control.design import DEFAULT_GRID, GRIDS
from gsfmu.cosim.artifacts import load_table_file as _load_table_file
from gsfmu.model.trim import TABLE_I_POINTS, TrimError, trim_helix

VERBOSITY = 0          # -1 with -q/--quiet, 1 with -v/--verbose (set by main)


def note(message: str, level: int = 0) -> None:
    """An informational line on stderr: shown unless -q (level 0), or only with -v (level 1).

    Parameters
    ----------
    message : str
        The line.
    level : int
        0: shown unless -q; 1: only with -v.
    """
    if VERBOSITY >= level:
        print(message, file=sys.stderr, flush=True)


def _stderr_is_terminal() -> bool:
    return bool(getattr(sys.stderr, "isatty", None) and sys.stderr.isatty())


def _cmd_trim(args, parser) -> int:
    _check_output_file(parser, args.output)
    if args.table_i:
        points = TABLE_I_POINTS
    else:
        missing = [f"--{n}" for n in ("speed", "yaw-rate", "gamma")
                   if getattr(args, n.replace("-", "_")) is None]
        if missing:
            parser.error(f"the following arguments are required: {', '.join(missing)} (or --table-i)")
        if args.speed <= 0:
            parser.error(f"argument --speed: must be > 0 m/s, got {args.speed:g}")
        if abs(args.gamma) >= 90:
            parser.error(f"argument --gamma: must satisfy |gamma| < 90 deg, got {args.gamma:g}")
        points = ((args.speed, args.yaw_rate, args.gamma),)
    trims = []
    for V, yr, g in points:
        try:
            trims.append(trim_helix(V, math.radians(yr), math.radians(g)))
        except TrimError as exc:
            print(f"gsfmu trim: error: {exc}", file=sys.stderr)
            return 1
    data = [t.to_dict() for t in trims]
    payload = data[0] if len(data) == 1 and not args.table_i else data
    if args.output:
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(payload, indent=2) + "\n")
    if args.json:
        print(json.dumps(payload, indent=2))
    else:
        print("\n\n".join(_format_trim(t) for t in trims))
        if args.output:
            print(f"\nwrote {args.output}")
    return 0


def _design_actuators(parser, scenario_file):
    """The ActuatorParams of ``gsfmu design --actuators SCENARIO`` (None without the option)."""
    if scenario_file is None:
        return None
    from gsfmu.scenario.scenario import ScenarioError, load_scenario
    try:
        servos = load_scenario(scenario_file).actuators
    except ScenarioError as exc:
        parser.error(f"argument --actuators: {exc}")
    if servos is None:
        parser.error(f"argument --actuators: {scenario_file} has no [plant.actuators] with enabled = true")
    return servos


def _cmd_design(args, parser) -> int:
    import os
    import time

    _check_output_file(parser, args.output)
    speeds, yaw_rates, gammas = GRIDS[args.grid]
    speeds = args.speed or speeds
    yaw_rates = args.yaw_rate or yaw_rates
    gammas = args.gamma or gammas
    if min(speeds) <= 0:
        parser.error(f"argument --speed: every speed must be > 0 m/s, got {min(speeds):g}")
    if max(abs(g) for g in gammas) >= 90:
        parser.error("argument --gamma: every |gamma| must be < 90 deg")
    workers = args.workers or min(os.cpu_count() or 1, 2)
    servos = _design_actuators(parser, args.actuators)
    n = len(speeds) * len(yaw_rates) * len(gammas)
    # Every trim first (milliseconds each): an untrimmable point fails before any synthesis.
    for V in sorted(speeds):
        for yr in sorted(yaw_rates):
            for g in sorted(gammas):
                try:
                    trim_helix(float(V), math.radians(yr), math.radians(g))
                except TrimError as exc:
                    print(f"gsfmu design: error: cannot trim {_point_text(V, yr, g)}: {exc}; "
                          f"no gain table written", file=sys.stderr)
                    return 1
    from gsfmu.control.design import design_table
    from gsfmu.control.spec import DesignSpec  # after the checks: cvxpy takes seconds
    from gsfmu.control.synthesis import SynthesisError
    note(f"designing {n} operating points ({len(speeds)} speeds x {len(yaw_rates)} yaw rates x "
         f"{len(gammas)} gammas) with {workers} worker(s)")
    t0 = time.perf_counter()
    bar = _stderr_is_terminal() and VERBOSITY >= 0

    def progress(i, total, eta, rec):
        if bar:
            width = 30
            done = "#" * round(width * i / total) + "." * (width - round(width * i / total))
            print(f"\r[{done}] {i}/{total}  {time.perf_counter() - t0:6.1f} s", end="", file=sys.stderr, flush=True)
        else:
            note(f"{i}/{total}: {_point_text(eta.speed, math.degrees(eta.yaw_rate), math.degrees(eta.gamma))} "
                 f"({time.perf_counter() - t0:.1f} s)")

    try:
        table = design_table([float(v) for v in speeds], [math.radians(v) for v in yaw_rates],
                             [math.radians(v) for v in gammas], DesignSpec(), progress=progress,
                             workers=workers, servos=servos)
    except (SynthesisError, TrimError) as exc:
        print(f"{chr(10) if bar else ''}gsfmu design: error: {exc}; no gain table written", file=sys.stderr)
        return 1
    if bar:
        print(file=sys.stderr)
    table.save(args.output)
    print(design_table_text(table))
    if args.plots:
        from gsfmu.report.figures import design_figures
        for path in design_figures(table, args.plots):
            print(f"wrote {path}")
    print(f"wrote {args.output} ({n} points, {table.meta['design_time_s']:.1f} s)")
    print(reference_comparison_text(table))
    return 0


def _cmd_build(args, parser) -> int:
    from gsfmu.fmu.build.build import build_all, variables_markdown
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        parser.error(f"argument -o/--output: {out} is a file, not a folder")
    _check_output_file(parser, args.docs, "--docs")
    table = Path(args.gain_table) if args.gain_table else out / "gain_table.json"
    if args.gain_table and not table.is_file():
        parser.error(f"argument --gain-table: no such file: {table}")
    if not table.exists():
        from gsfmu.cosim.artifacts import default_reference
        reference = default_reference()
        if reference is not None:
            note(f"no gain table at {table}: taking the shipped reference {reference.name} of the {DEFAULT_GRID} grid")
            out.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(reference, table)
        else:
            note(f"no gain table at {table}: designing the {DEFAULT_GRID} grid first")
            rc = main(["design", "--grid", DEFAULT_GRID, "-o", str(table)] + _verbosity_args())
            if rc:
                return rc
    try:
        fmus = build_all(out, table, runtime=args.runtime)
    except Exception as exc:          # a build tool failed (pythonfmu, gcc): say which, no traceback
        print(f"gsfmu build: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    for f in fmus:
        print(f"wrote {f}")
    if args.docs:
        Path(args.docs).write_text(variables_markdown(fmus))
        print(f"wrote {args.docs}")
    return 0


def _verbosity_args() -> list[str]:
    return ["-q"] if VERBOSITY < 0 else ["-v"] if VERBOSITY > 0 else []


def load_scenario_for(scenario_path, command: str = "run", gain_table=None):
    """The scenario file loaded (``gain_table``, a ``--gain-table`` path, replaces its
    ``controller.gain_table``), or (None, 2) after a one-line message.

    Parameters
    ----------
    scenario_path : str or path-like
        The scenario file.
    command : str
        Subcommand name for messages.
    gain_table : str or path-like, optional
        A --gain-table file.

    Returns
    -------
    scenario : Scenario or None
    rc : int
        0, or 2 after the message.
    """
    import dataclasses

    from gsfmu.scenario.scenario import ScenarioError, load_scenario
    try:
        scenario = load_scenario(scenario_path)
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return None, 2
    if gain_table is not None:
        scenario = dataclasses.replace(scenario, controller=dataclasses.replace(
            scenario.controller, gain_table=Path(gain_table).resolve()))
    return scenario, 0


def ensure_artifacts(scenario_path, fmu_dir, command: str = "run", scenario=None):
    """:func:`gsfmu.cosim.artifacts.ensure_artifacts` for the command line: the scenario loaded,
    ``gsfmu design`` and ``gsfmu build`` run where the table or the FMUs are missing or
    stale, and every error turned into one line on stderr and an exit status.

    Parameters
    ----------
    scenario_path : str or path-like
        The scenario file.
    fmu_dir : str or path-like
        Where the FMUs (and an automatic gain table) live.
    command : str
        Subcommand name for messages.
    scenario : Scenario, optional
        The scenario, already loaded (``scenario_path`` is then not read).

    Returns
    -------
    scenario : Scenario or None
    table : GainTable or None
    fmus : dict of str to Path or None
        FMU files by model name.
    rc : int
        Exit code: 0 on success, 2 for a bad scenario, a design or build failure's code.
    """
    from gsfmu.cosim.artifacts import ArtifactError
    from gsfmu.cosim.artifacts import ensure_artifacts as ensure
    from gsfmu.scenario.scenario import ScenarioError
    if scenario is None:
        scenario, rc = load_scenario_for(scenario_path, command)
        if rc:
            return None, None, None, rc

    def run_command(argv):
        rc = main(argv + _verbosity_args())
        if rc:
            raise ArtifactError(f"gsfmu {argv[0]} failed", rc)

    try:
        made = ensure(scenario, fmu_dir,
                      design=lambda out: run_command(["design", "--grid", DEFAULT_GRID, "-o", str(out)]),
                      build=lambda d, table: run_command(["build", "-o", str(d), "--gain-table", str(table)]),
                      log=lambda message, level=0: note(message, level),
                      design_actuators=lambda out, sc: run_command(["design", "--grid", "paper", "--actuators",
                                                                    str(sc.source), "-o", str(out)]))
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return scenario, None, None, 2
    except ArtifactError as exc:
        return scenario, None, None, exc.status
    return made.scenario or scenario, made.table, made.fmus, 0


def _cmd_run(args, parser) -> int:
    import dataclasses

    import gsfmu.report.figures as report
    from gsfmu.cli.output import AtomicFolder, DeferredInterrupt, InterruptCheck, Interrupted
    if args.gain_table is not None:
        _, problem = _load_table_file(args.gain_table)
        if problem:
            parser.error(f"argument --gain-table: {problem}")
    if Path(args.fmus).exists() and not Path(args.fmus).is_dir():
        parser.error(f"argument --fmus: {args.fmus} is a file, not a folder")
    _check_output_dir(parser, args.output, ("summary.json",))
    scenario, rc = load_scenario_for(args.scenario, "run", args.gain_table)
    if rc:
        return rc
    out = Path(args.output) if args.output else default_run_folder(scenario.name, args.fixed_step, args.rtol,
                                                                   args.gain_table)
    if not args.output:
        _check_output_dir(parser, out, ("summary.json",))
    scenario, table, fmus, rc = ensure_artifacts(args.scenario, args.fmus, "run", scenario=scenario)
    if rc:
        return rc
    master = scenario.master
    if args.fixed_step is not None:
        master = dataclasses.replace(master, mode="fixed", step=args.fixed_step)
    if args.rtol is not None:
        master = dataclasses.replace(master, mode="variable", rtol=args.rtol)
    from gsfmu.report.html import write_report
    from gsfmu.results.files import results_path
    from gsfmu.results.summary import run_streamed
    try:
        # The results stream into a folder beside the target, moved into place at the end:
        # an interrupted or failed run leaves the previous results as they were.
        with AtomicFolder(out) as folder:
            with DeferredInterrupt(swallow=True) as guard:
                check = InterruptCheck(guard)      # FMUs running: Ctrl-C stops at the next point
                note(f"co-simulating {scenario.name} ({master.mode} step) with the FMUs in {args.fmus}", 1)
                try:
                    summary, result = run_streamed(scenario, fmus, folder.path, master, progress=VERBOSITY >= 0,
                                                   observers=[check])
                except Interrupted as exc:
                    print(f"gsfmu run: {exc}; nothing written ({out} left as it was)", file=sys.stderr)
                    return 130
            if guard.requested:
                print(f"gsfmu run: {Interrupted(check.t)}; nothing written ({out} left as it was)", file=sys.stderr)
                return 130
            note(f"writing the results into {folder.path}, then moving it to {out}", 1)
            report.figures(results_path(folder.path), folder.path / "figures")
            write_report(folder.path, folder=out)
            folder.commit()
    except KeyboardInterrupt:
        print(f"gsfmu run: interrupted while writing the results; {out} left as it was", file=sys.stderr)
        return 130
    print(f"{'segment end':>12} {'|p - p_R|':>10}   (m)")
    for seg in summary["segments"]:
        e = seg["position_error_end"]
        print(f"{seg['t_end']:12.1f} {e:10.4f}" if e is not None else f"{seg['t_end']:12.1f} {'-':>10}")
    print(f"max |p - p_R| = {_fmt(summary['max_position_error'], '.4f')} m at t = "
          f"{_fmt(summary['max_position_error_time'], '.1f')} s, rms {_fmt(summary['rms_position_error'], '.4f')} m")
    print(master_line(master.mode, summary["steps"], summary["wall_time_s"], summary["realtime_factor"]))
    print(f"wrote {out}/{summary['results_file']}, summary.json, steps.csv, figures/, report.html")
    if result.error is not None:
        print(f"gsfmu run: error: {result.error}; results up to t = {summary['t_reached'] or 0:.3f} s written "
              f"(summary.json: completed false)", file=sys.stderr)
        return 1
    return 0


def _cmd_campaign(args, parser) -> int:
    import os

    import gsfmu.campaign as cp
    from gsfmu.cli.output import AtomicFolder
    from gsfmu.scenario.scenario import ScenarioError
    if args.scheduler and args.workers is not None:
        parser.error("argument --workers: not allowed with --scheduler (the cluster has its own workers)")
    if Path(args.fmus).exists() and not Path(args.fmus).is_dir():
        parser.error(f"argument --fmus: {args.fmus} is a file, not a folder")
    _check_output_dir(parser, args.output, ("campaign.json",))
    try:
        camp = cp.load_campaign(args.file)
    except ScenarioError as exc:
        print(f"gsfmu campaign: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.output or Path("results") / camp.name)
    if not args.output:
        _check_output_dir(parser, out, ("campaign.json",))
    if args.scheduler:
        problem = scheduler_problem(args.scheduler)
        if problem:
            parser.error(f"argument --scheduler: {problem}")
    _, _, fmus, rc = ensure_artifacts(camp.scenario_path, args.fmus, "campaign")
    if rc:
        return rc
    n = camp.n_runs()
    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else \
        f"a local Dask cluster of {args.workers or min(os.cpu_count() or 1, 2)} worker process(es)"
    note(f"campaign {camp.name}: {n} runs of {camp.scenario.name} on {where}")
    try:
        rows, engine = cp.execute(camp, fmus, scheduler=args.scheduler, workers=args.workers,
                                  progress=VERBOSITY >= 0 and _stderr_is_terminal())
    except OSError as exc:            # e.g. the scheduler went away
        print(f"gsfmu campaign: error: cannot reach the Dask scheduler {args.scheduler}: {exc}", file=sys.stderr)
        return 1
    try:
        with AtomicFolder(out) as folder:
            agg = cp.write_results(folder.path, camp, rows, engine)
            from gsfmu.report.html import write_report
            write_report(folder.path)
            folder.commit()
    except KeyboardInterrupt:
        print(f"gsfmu campaign: interrupted while writing the results; {out} left as it was", file=sys.stderr)
        return 130
    e = agg["errors_over_completed_runs"]

    def pct(d):
        return "-" if d is None else f"p50 {d['p50']:.3f}  p90 {d['p90']:.3f}  p99 {d['p99']:.3f}  max {d['max']:.3f}"
    print(f"{agg['runs']} runs: {agg['ok']} ok, {agg['failed']} failed; "
          f"{engine['wall_s']:.1f} s ({agg['engine']['runs_per_minute']:.1f} runs/min)")
    print(f"max |p - p_R| (m):            {pct(e['max_position_error_m'])}")
    print(f"worst end of segment (m):     {pct(e['end_error_max_m'])}")
    for f in agg["failures"][:10]:
        print(f"  run {f['index']} failed: {f['reason']}")
    if agg["warnings"]:
        print(f"{agg['warnings']} runs with a command at an actuator limit (column 'warning' of runs.csv)")
    print(f"wrote {out}/runs.csv, campaign.json, figures/, report.html")
    if agg["failed"]:
        print(f"gsfmu campaign: {agg['failed']} of {agg['runs']} runs failed (status 1; causes in "
              f"{out}/campaign.json)", file=sys.stderr)
        return 1
    return 0


def _cmd_report(args, parser) -> int:
    from gsfmu.report.html import ReportError, write_report
    try:
        path = write_report(args.results)
    except ReportError as exc:
        print(f"gsfmu report: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _cmd_export(args, parser) -> int:
    from gsfmu.export import export
    from gsfmu.export.values import ExportError
    if args.output and Path(args.output).exists() and not Path(args.output).is_dir():
        parser.error(f"argument -o/--output: {args.output} is a file, not a folder")
    scenario, _, fmus, rc = ensure_artifacts(args.scenario, args.fmus, "export")
    if rc:
        return rc
    out = Path(args.output or Path("dist") / scenario.name)
    try:
        written = export(scenario, fmus, out, **({"step": args.step} if args.step is not None else {}))
    except (ExportError, OSError) as exc:
        print(f"gsfmu export: error: {exc}", file=sys.stderr)
        return 1
    for key in ("ssp", "osp_fixed", "osp_ecco"):
        print(f"wrote {written[key]}")
    for d in written.get("cross_check_models", []):
        print(f"wrote {d}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``gsfmu`` argument parser (:func:`gsfmu.cli.parser.build_parser`) wired to this
    module's subcommands.

    Returns
    -------
    argparse.ArgumentParser
    """
    from gsfmu.cli.parser import build_parser as parser_for
    return parser_for({"trim": _cmd_trim, "design": _cmd_design, "build": _cmd_build, "run": _cmd_run,
                       "report": _cmd_report, "export": _cmd_export, "campaign": _cmd_campaign})


def main(argv=None) -> int:
    """Run the ``gsfmu`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code.
    """
    global VERBOSITY
    from gsfmu.cli.output import Interrupted
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    args = parser.parse_args(argv)
    outer, VERBOSITY = VERBOSITY, args.verbosity
    prog = f"gsfmu {args.command}"
    try:
        rc = args.func(args, args.parser)
        sys.stdout.flush()
        return rc
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly, and keep Python from
        # complaining again when it flushes stdout at exit.
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Interrupted as exc:
        print(f"\n{prog}: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return 130
    finally:
        VERBOSITY = outer


if __name__ == "__main__":
    sys.exit(main())
