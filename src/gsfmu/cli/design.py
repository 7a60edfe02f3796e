"""``gsfmu design``: the H-infinity gain table over a grid of operating points, written to one
file, with its posterior checks printed."""
from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import time

from gsfmu.cli.args import add_command, check_output_file, float_list, non_negative_int, positive_int
from gsfmu.cli.output import CommandError, note, scheduler_problem, stderr_is_terminal
from gsfmu.cli.text import design_table_text, grid_text, point_text, reference_comparison_text
from gsfmu.control.design import DEFAULT_GRID, GRIDS
from gsfmu.control.spec import SOLVERS, SPECS
from gsfmu.model.trim import TrimError, trim_helix


def add_parser(subparsers):
    """Add ``gsfmu design`` and its options.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    grids = "; ".join(grid_text(g) for g in sorted(GRIDS))
    d = add_command(subparsers, "design", run, help="synthesize the H-infinity gain table over an eta grid",
                    description="Trim, linearize and synthesize (LMIs, cvxpy + CVXOPT or Clarabel) at every node of "
                                "a rectangular grid V x yaw rate x gamma; write one gain-table file. "
                                "Every point is trimmed before any synthesis starts. "
                                "Lists override the chosen --grid axis (paper units). Grids: " + grids + ".")
    d.add_argument("--grid", choices=sorted(GRIDS), default=DEFAULT_GRID, help=grids)
    d.add_argument("--speed", type=float_list, help="comma-separated speeds, m/s (default: the grid's)")
    d.add_argument("--yaw-rate", type=float_list,
                   help="comma-separated yaw rates, deg/s, e.g. -4.6,0,4.6 (default: the grid's)")
    d.add_argument("--gamma", type=float_list, help="comma-separated flight-path angles, deg (default: the grid's)")
    d.add_argument("--spec", choices=sorted(SPECS), default="project",
                   help="the design specification: project, the project's tuning (docs/design.md, \"Synthesis "
                        "model and weights\"); paper, the paper's printed weights and damping cone (section 7.1) "
                        "(default: project)")
    d.add_argument("--between", type=non_negative_int, default=5, metavar="N",   # between_nodes.SUBDIVISIONS
                   help="check the frozen interpolated loop on a grid N times finer than the design grid and "
                        "record the worst decay, damping and margin in the table (0: no check; default: %(default)s)")
    d.add_argument("--workers", type=positive_int, help="processes to design points in (default: up to 2)")
    d.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://scheduler.example:8786, "
                                       "whose workers (with gsfmu installed) design the points (default: none, "
                                       "local worker processes)")
    d.add_argument("--solver", choices=SOLVERS,
                   help=f"LMI solver (default: the specification's: {SOLVERS[0]} for project, with {SOLVERS[1]} at a "
                        f"point where it fails; {SOLVERS[1]} for paper; the table records which solver made each point)")
    d.add_argument("-o", "--output", default="gain_table.json", help="gain-table file")
    d.add_argument("--actuators", metavar="SCENARIO",
                   help="design for the plant with the actuator dynamics of this scenario's [plant.actuators] "
                        "(must be enabled there); the table records them and the controller accepts it only "
                        "for that plant (default: no actuator dynamics, the paper's plant)")
    d.add_argument("--feedback", choices=("state", "output"), default="state",
                   help="state: the state-feedback gain table (default); output: then the output-feedback table "
                        "of section 5.1 made from it, observer-based controllers for the sensors without body "
                        "velocities, with the sampled loop's h_max per node (docs/design.md, \"Output feedback\"); "
                        "for the plant without actuator dynamics")
    d.add_argument("--plots", metavar="DIR", help="also write the command responses of every design point "
                                                  "(the paper's Figure 10) as PNGs into DIR (default: none)")


def _actuators(parser, scenario_file):
    """The ActuatorParams of ``--actuators SCENARIO`` (None without the option)."""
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


def run(args) -> int:
    """``gsfmu design``: check the grid, then :func:`design_grid`.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    parser = args.parser
    check_output_file(parser, args.output)
    speeds, yaw_rates, gammas = GRIDS[args.grid]
    speeds = args.speed or speeds
    yaw_rates = args.yaw_rate or yaw_rates
    gammas = args.gamma or gammas
    if min(speeds) <= 0:
        parser.error(f"argument --speed: every speed must be > 0 m/s, got {min(speeds):g}")
    if max(abs(g) for g in gammas) >= 90:
        worst = max(gammas, key=abs)
        parser.error(f"argument --gamma: every |gamma| must be < 90 deg, got {worst:g}")
    if args.scheduler:
        if args.workers is not None:
            parser.error("argument --workers: not allowed with --scheduler (the cluster has its own workers)")
        problem = scheduler_problem(args.scheduler)
        if problem:
            parser.error(f"argument --scheduler: {problem}")
    servos = _actuators(parser, args.actuators)
    if args.feedback == "output" and servos is not None:
        parser.error("argument --feedback: output feedback is designed for the plant without actuator dynamics "
                     "(not with --actuators)")
    return design_grid(args.output, speeds, yaw_rates, gammas, workers=args.workers, servos=servos,
                       plots=args.plots, progress_bar=stderr_is_terminal() and args.verbosity >= 0,
                       spec=dataclasses.replace(SPECS[args.spec], solver=args.solver or SPECS[args.spec].solver),
                       between=args.between,
                       scheduler=args.scheduler, feedback=args.feedback)


def _trim_every_point(speeds, yaw_rates, gammas) -> None:
    """Every trim first (milliseconds each): an untrimmable point fails before any synthesis."""
    for V in sorted(speeds):
        for yr in sorted(yaw_rates):
            for g in sorted(gammas):
                try:
                    trim_helix(float(V), math.radians(yr), math.radians(g))
                except TrimError as exc:
                    raise CommandError(f"cannot trim {point_text(V, yr, g)}: {exc}; no gain table written") from None


def _progress(total_time_origin: float, bar: bool):
    def progress(i, total, eta, rec):
        if bar:
            width = 30
            done = "#" * round(width * i / total) + "." * (width - round(width * i / total))
            print(f"\r[{done}] {i}/{total}  {time.perf_counter() - total_time_origin:6.1f} s", end="",
                  file=sys.stderr, flush=True)
        else:
            note(f"{i}/{total}: {point_text(eta.speed, math.degrees(eta.yaw_rate), math.degrees(eta.gamma))} "
                 f"({time.perf_counter() - total_time_origin:.1f} s)")
    return progress


def design_grid(output, speeds, yaw_rates, gammas, *, workers=None, servos=None, plots=None,
                progress_bar: bool = False, spec=None, between: int = 0, scheduler=None,
                feedback: str = "state") -> int:
    """Trim every point, design the table (:func:`gsfmu.control.design.design_table`), write
    it and print its per-point checks and how it compares with the shipped reference.

    Parameters
    ----------
    output : str or path-like
        The gain-table file.
    speeds, yaw_rates, gammas : sequence of float
        The grid's axes, paper units (m/s, deg/s, deg).
    workers : int, optional
        Processes to design points in (default: up to 2).
    servos : ActuatorParams, optional
        Design for the plant with these actuator dynamics.
    plots : str or path-like, optional
        Also write the command responses of every point as PNGs into this folder.
    progress_bar : bool
        A bar on stderr (a terminal) instead of a note per point.
    spec : DesignSpec, optional
        The design specification (default: ``DesignSpec()``).
    between : int
        Subdivisions of the check between the nodes (:mod:`gsfmu.control.between_nodes`);
        0: none.
    scheduler : str, optional
        Address of a Dask scheduler whose workers design the points (default: local processes).
    feedback : {"state", "output"}
        "output": write the observer-based output-feedback table made from the state-feedback
        table (:func:`gsfmu.control.dynamic_design.observer_table`) instead.

    Returns
    -------
    int
        The exit status (0; a failure raises CommandError).
    """
    workers = workers or min(os.cpu_count() or 1, 2)
    n = len(speeds) * len(yaw_rates) * len(gammas)
    _trim_every_point(speeds, yaw_rates, gammas)      # a point without a trim: an error before any work
    from gsfmu.control.design import design_pool, design_table
    # One set of worker processes for the design and the check between the nodes, starting
    # (and importing the solvers) while this process plans the mirrored points.
    with (design_pool(workers) if workers > 1 and not scheduler else contextlib.nullcontext()) as pool:
        from gsfmu.control.spec import DesignSpec
        from gsfmu.control.synthesis import SynthesisError
        note(f"designing {n} operating points ({len(speeds)} speeds x {len(yaw_rates)} yaw rates x "
             f"{len(gammas)} gammas) " + (f"on the Dask scheduler at {scheduler}" if scheduler
                                          else f"with {workers} worker(s)"))
        try:
            table = design_table([float(v) for v in speeds], [math.radians(v) for v in yaw_rates],
                                 [math.radians(v) for v in gammas], spec or DesignSpec(),
                                 progress=_progress(time.perf_counter(), progress_bar), workers=workers,
                                 servos=servos, scheduler=scheduler, pool=pool)
        except (SynthesisError, TrimError) as exc:
            if progress_bar:
                print(file=sys.stderr)                 # end the bar's line
            raise CommandError(f"{exc}; no gain table written") from None
        except OSError as exc:            # the scheduler went away
            raise CommandError(f"cannot reach the Dask scheduler {scheduler}: {exc}; no gain table written") from None
        if progress_bar:
            print(file=sys.stderr)
        check = None
        if between:
            from gsfmu.control.between_nodes import between_nodes_summary, check_between_nodes
            check = check_between_nodes(table, between, workers=workers, pool=pool)
            table.meta["between_nodes"] = between_nodes_summary(check)
    if feedback == "output":
        return _write_output_feedback(output, table)
    table.save(output)
    print(design_table_text(table))
    if check is not None:
        from gsfmu.control.between_nodes import between_nodes_text
        print(between_nodes_text(check))
    if plots:
        from gsfmu.report.figures import design_figures
        for path in design_figures(table, plots):
            print(f"wrote {path}")
    print(f"wrote {output} ({n} points, {table.meta['design_time_s']:.1f} s)")
    print(reference_comparison_text(table))
    return 0


def _write_output_feedback(output, state_table) -> int:
    """Write the output-feedback table made from ``state_table`` and print its nodes' h_max."""
    from gsfmu.control.dynamic_design import observer_table
    t0 = time.perf_counter()
    note("making the output-feedback table (observer-based, no body velocities measured) from the gains")
    table = observer_table(state_table)
    table.meta["design_time_s"] = state_table.meta.get("design_time_s", 0.0) + time.perf_counter() - t0
    table.save(output)
    print(f"output feedback ({table.measurement}, measured: "
          f"{', '.join(table.to_dict()['measured'])}); h_max per node, s (held / ramped):")
    for rec in table.points:
        V, yr, g = rec["eta"]
        print(f"  {point_text(V, math.degrees(yr), math.degrees(g))}: {rec['h_max']['held']:.3f} / "
              f"{rec['h_max']['extrapolated']:.3f} ({rec['design_time_s']:.2f} s)")
    print(f"wrote {output} ({len(table.points)} points, {table.meta['design_time_s']:.1f} s)")
    return 0
