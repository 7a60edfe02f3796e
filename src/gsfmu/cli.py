"""The ``gsfmu`` command line.  Bad arguments exit with status 2 and a message naming them."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .conventions import INPUT_NAMES
from .trim import TABLE_I_POINTS, Trim, TrimError, trim_helix


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _format_trim(tr: Trim) -> str:
    e = tr.eta
    lines = [f"Trim of the helix V = {e.speed:g} m/s, yaw rate = {math.degrees(e.yaw_rate):g} deg/s, "
             f"gamma = {math.degrees(e.gamma):g} deg   (scaled residual {tr.residual:.1e})"]
    names = ("u", "v", "w")
    lines += [f"  {n:<8}{x:12.5f}  m/s" for n, x in zip(names, tr.v)]
    lines += [f"  {n:<8}{math.degrees(x):12.5f}  deg/s" for n, x in zip(("p", "q", "r"), tr.omega)]
    lines += [f"  {'phi':<8}{math.degrees(tr.phi):12.5f}  deg",
              f"  {'theta':<8}{math.degrees(tr.theta):12.5f}  deg",
              f"  {'alpha':<8}{math.degrees(tr.alpha):12.5f}  deg",
              f"  {'beta':<8}{math.degrees(tr.beta):12.5f}  deg"]
    for name, x in zip(INPUT_NAMES, tr.inputs):
        lines.append(f"  {name:<8}{x:12.3f}  rpm" if name == "n" else
                     f"  {name:<8}{math.degrees(x):12.5f}  deg")
    return "\n".join(lines)


def _cmd_trim(args, parser) -> int:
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


GRIDS = {
    # The paper's six design points (section 7.1).
    "paper": ((2.0,), (-4.6, 0.0, 4.6), (0.0, 19.5)),
    # A 45-point envelope: 3 speeds x 5 yaw rates x 3 flight-path angles.
    "wide": ((1.5, 2.0, 2.5), (-4.6, -2.3, 0.0, 2.3, 4.6), (-19.5, 0.0, 19.5)),
}


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"repeated value in {text!r}")
    return values


def design_table_text(table) -> str:
    """The per-point table ``gsfmu design`` prints: the posterior checks, h_max per coupling
    and the implemented loop's command bandwidths (min over x, y, z; roll) and peak (max).

    Parameters
    ----------
    table : GainTable
        A designed table (with h_max and command responses).

    Returns
    -------
    str
    """
    head = [f"{'V':>5} {'yaw rate':>9} {'gamma':>7} {'gamma_LMI':>10} {'||T||inf':>9} {'min zeta':>9} "
            f"{'slowest':>8} {'fastest':>8} {'cond K3':>9} {'h_max':>6} {'h_max':>6} {'bw p':>6} {'bw phi':>6} "
            f"{'peak':>5} {'solve s':>8}",
            f"{'m/s':>5} {'deg/s':>9} {'deg':>7} {'':>10} {'':>9} {'':>9} {'rad/s':>8} {'rad/s':>8} {'':>9} "
            f"{'held':>6} {'extrap':>6} {'rad/s':>6} {'rad/s':>6} {'':>5} {'':>8}",
            f"{'':>5} {'':>9} {'':>7} {'':>10} {'':>9} {'':>9} {'':>8} {'':>8} {'':>9} {'s':>6} {'s':>6}"]
    rows = []
    for rec in table.points:
        V, yr, g = rec["eta"]
        hm = rec.get("h_max", {})
        cr = rec.get("command_response", {}).get("implemented")
        bw_p, bw_phi, peak = ((min(cr["bandwidth"][:3]), cr["bandwidth"][3], max(cr["peak"])) if cr
                              else (math.nan,) * 3)
        rows.append(f"{V:5.2f} {math.degrees(yr):9.2f} {math.degrees(g):7.2f} {rec['gamma_bound']:10.4f} "
                    f"{rec['hinf_norm']:9.4f} {rec['min_damping']:9.3f} {rec['slowest_pole']:8.3f} "
                    f"{rec['fastest_pole']:8.3f} {rec['cond_K3']:9.3g} {hm.get('held', math.nan):6.3f} "
                    f"{hm.get('extrapolated', math.nan):6.3f} {bw_p:6.2f} {bw_phi:6.2f} {peak:5.2f} "
                    f"{rec['solve_time']:8.1f}")
    return "\n".join(head + rows)


def _cmd_design(args, parser) -> int:
    import os
    import time

    speeds, yaw_rates, gammas = GRIDS[args.grid]
    speeds = args.speed or speeds
    yaw_rates = args.yaw_rate or yaw_rates
    gammas = args.gamma or gammas
    if min(speeds) <= 0:
        parser.error(f"argument --speed: every speed must be > 0 m/s, got {min(speeds):g}")
    if max(abs(g) for g in gammas) >= 90:
        parser.error("argument --gamma: every |gamma| must be < 90 deg")
    if args.workers is not None and args.workers < 1:
        parser.error(f"argument --workers: must be >= 1, got {args.workers}")
    workers = args.workers or min(os.cpu_count() or 1, 2)
    from .design import design_table
    from .synthesis import DesignSpec, SynthesisError     # after the checks: cvxpy takes seconds
    n = len(speeds) * len(yaw_rates) * len(gammas)
    print(f"designing {n} operating points ({len(speeds)} speeds x {len(yaw_rates)} yaw rates x "
          f"{len(gammas)} gammas) with {workers} worker(s)", file=sys.stderr)
    t0 = time.perf_counter()

    def progress(i, total, eta, rec):
        width = 30
        bar = "#" * round(width * i / total) + "." * (width - round(width * i / total))
        print(f"\r[{bar}] {i}/{total}  {time.perf_counter() - t0:6.1f} s", end="", file=sys.stderr, flush=True)

    try:
        table = design_table([float(v) for v in speeds], [math.radians(v) for v in yaw_rates],
                             [math.radians(v) for v in gammas], DesignSpec(), progress=progress,
                             workers=workers)
    except (SynthesisError, TrimError) as exc:
        print(f"\ngsfmu design: error: {exc}; no gain table written", file=sys.stderr)
        return 1
    print(file=sys.stderr)
    table.save(args.output)
    print(design_table_text(table))
    if args.plots:
        from .report import design_figures
        for path in design_figures(table, args.plots):
            print(f"wrote {path}")
    print(f"wrote {args.output} ({n} points, {table.meta['design_time_s']:.1f} s)")
    return 0


def _cmd_build(args, parser) -> int:
    from .fmu.build import build_all, variables_markdown
    out = Path(args.output)
    table = Path(args.gain_table) if args.gain_table else out / "gain_table.json"
    if args.gain_table and not table.exists():
        parser.error(f"argument --gain-table: no such file: {table}")
    if not table.exists():
        print(f"no gain table at {table}: designing the paper's six points first", file=sys.stderr)
        rc = main(["design", "--grid", "paper", "-o", str(table)])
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


def _stale(target: Path, sources) -> bool:
    return not target.exists() or any(p.stat().st_mtime > target.stat().st_mtime for p in sources)


def _package_files(*names):
    here = Path(__file__).resolve().parent
    if not names:
        return [p for p in here.rglob("*") if p.suffix in (".py", ".c")]
    return [here / n for n in names]


def ensure_artifacts(scenario_path, fmu_dir, command: str = "run"):
    """Load a scenario, design the gain table and build the FMUs when missing or stale.

    Returns ``(scenario, table, fmus, rc)``: ``rc`` is 0 on success, 2 for a bad scenario
    (message printed, prefixed by ``gsfmu COMMAND``) and a design/build failure's code.

    Parameters
    ----------
    scenario_path : str or path-like
        The scenario file.
    fmu_dir : str or path-like
        Where the FMUs (and an automatic gain table) live.
    command : str
        Subcommand name for messages.

    Returns
    -------
    scenario : Scenario or None
    table : GainTable or None
    fmus : dict of str to Path or None
        FMU files by model name.
    rc : int
        Exit code (0: success).
    """
    from .envelope import check_envelope, load_gain_table
    from .scenario import ScenarioError, load_scenario
    from .schedule import GainTable
    try:
        scenario = load_scenario(scenario_path)
        table = load_gain_table(scenario)
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return None, None, None, 2
    fmu_dir = Path(fmu_dir)
    auto_table = fmu_dir / "gain_table.json"
    if table is None:
        core = _package_files("vehicle.py", "params.py", "trim.py", "linearize.py", "synthesis.py",
                              "design.py", "analysis.py")
        if _stale(auto_table, core):
            print(f"designing the gain table ({auto_table} is missing or older than the core)", file=sys.stderr)
            rc = main(["design", "--grid", "paper", "-o", str(auto_table)])
            if rc:
                return scenario, None, None, rc
        table = GainTable.load(auto_table)
    try:
        check_envelope(scenario, table)
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return scenario, table, None, 2
    from .cosim import MODELS
    fmus = {n: fmu_dir / f"{n}.fmu" for n in MODELS.values()}
    sources = _package_files() + [auto_table]
    if any(_stale(f, sources) for f in fmus.values()):
        print(f"building the FMUs into {fmu_dir}", file=sys.stderr)
        rc = main(["build", "-o", str(fmu_dir), "--gain-table", str(auto_table if auto_table.exists() else
                                                                          scenario.gain_table)])
        if rc:
            return scenario, table, None, rc
    return scenario, table, fmus, 0


def _cmd_run(args, parser) -> int:
    import dataclasses

    from . import report
    scenario, table, fmus, rc = ensure_artifacts(args.scenario, args.fmus, "run")
    if rc:
        return rc
    master = scenario.master
    if args.fixed_step is not None:
        master = dataclasses.replace(master, mode="fixed", step=args.fixed_step)
    if args.rtol is not None:
        master = dataclasses.replace(master, mode="variable", rtol=args.rtol)
    out = Path(args.output or Path("results") / scenario.name)
    from .results_io import results_path, run_streamed
    summary, result = run_streamed(scenario, fmus, out, master, progress=not args.quiet)
    report.figures(results_path(out), out / "figures")
    from .report_html import write_report
    write_report(out)
    print(f"{'segment end':>12} {'|p - p_R|':>10}   (m)")
    for seg in summary["segments"]:
        e = seg["position_error_end"]
        print(f"{seg['t_end']:12.1f} {e:10.4f}" if e is not None else f"{seg['t_end']:12.1f} {'-':>10}")
    st = summary["steps"]
    print(f"max |p - p_R| = {summary['max_position_error']:.4f} m at t = {summary['max_position_error_time']:.1f} s, "
          f"rms {summary['rms_position_error']:.4f} m")
    print(f"master {master.mode}: {st['accepted']} accepted, {st['rejected']} rejected steps, h "
          f"{st['h_min']:.4g}..{st['h_max']:.4g} s (mean {st['h_mean']:.4g}); doStep calls {st['dostep_calls']}; "
          f"wall {summary['wall_time_s']:.1f} s ({summary['realtime_factor']:.0f}x real time)")
    print(f"wrote {out}/{summary['results_file']}, summary.json, steps.csv, figures/, report.html")
    if result.error is not None:
        print(f"gsfmu run: error: {result.error}; results up to t = {summary['t_reached'] or 0:.3f} s written",
              file=sys.stderr)
        return 1
    return 0


def _cmd_campaign(args, parser) -> int:
    import os

    from . import campaign as cp
    from .scenario import ScenarioError
    if args.workers is not None and args.workers < 1:
        parser.error(f"argument --workers: must be >= 1, got {args.workers}")
    if args.scheduler and args.workers is not None:
        parser.error("argument --workers: not allowed with --scheduler (the cluster has its own workers)")
    try:
        camp = cp.load_campaign(args.file)
    except ScenarioError as exc:
        print(f"gsfmu campaign: error: {exc}", file=sys.stderr)
        return 2
    _, _, fmus, rc = ensure_artifacts(camp.scenario_path, args.fmus, "campaign")
    if rc:
        return rc
    out = Path(args.output or Path("results") / camp.name)
    n = camp.n_runs()
    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else \
        f"a local Dask cluster of {args.workers or min(os.cpu_count() or 1, 2)} worker process(es)"
    print(f"campaign {camp.name}: {n} runs of {camp.scenario.name} on {where}", file=sys.stderr)
    try:
        rows, engine = cp.execute(camp, fmus, scheduler=args.scheduler, workers=args.workers,
                                  progress=not args.quiet)
    except OSError as exc:            # e.g. no scheduler at that address
        print(f"gsfmu campaign: error: cannot reach the Dask scheduler {args.scheduler}: {exc}", file=sys.stderr)
        return 1
    agg = cp.write_results(out, camp, rows, engine)
    from .report_html import write_report
    write_report(out)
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
    return 0


def _cmd_report(args, parser) -> int:
    from .report_html import ReportError, write_report
    try:
        path = write_report(args.results)
    except ReportError as exc:
        print(f"gsfmu report: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _cmd_export(args, parser) -> int:
    from .export import ExportError, export
    if args.step is not None and not args.step > 0:
        parser.error(f"argument --step: must be > 0 s, got {args.step:g}")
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
    """The ``gsfmu`` argument parser with its subcommands.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(prog="gsfmu", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("trim", help="trim the vehicle on a helix eta = [V, yaw rate, gamma]",
                       description="Trim on a helix with roll = 0 and bow planes = 0 (paper section 3.2). "
                                   "Paper units: m/s, deg/s, deg; gamma > 0 climbs.")
    p.add_argument("--speed", type=_finite_float, help="total speed V, m/s (> 0)")
    p.add_argument("--yaw-rate", type=_finite_float, help="yaw rate, deg/s")
    p.add_argument("--gamma", type=_finite_float, help="flight-path angle, deg (|gamma| < 90, > 0 climbs)")
    p.add_argument("--table-i", action="store_true",
                   help="trim the six design points of the paper (V = 2 m/s; yaw rate -4.6, 0, 4.6 deg/s; "
                        "gamma 0, 19.5 deg)")
    p.add_argument("--json", action="store_true", help="print SI values as JSON")
    p.add_argument("-o", "--output", help="also write the JSON to this file")
    p.set_defaults(func=_cmd_trim, parser=p)

    d = sub.add_parser("design", help="synthesize the H-infinity gain table over an eta grid",
                       description="Trim, linearize and synthesize (LMIs, cvxpy + Clarabel) at every node of "
                                   "a rectangular grid V x yaw rate x gamma; write one gain-table file. "
                                   "Lists override the chosen --grid axis (paper units).")
    d.add_argument("--grid", choices=sorted(GRIDS), default="paper",
                   help="paper: the six design points of section 7.1 (default); wide: 45 points")
    d.add_argument("--speed", type=_float_list, help="comma-separated speeds, m/s")
    d.add_argument("--yaw-rate", type=_float_list, help="comma-separated yaw rates, deg/s")
    d.add_argument("--gamma", type=_float_list, help="comma-separated flight-path angles, deg")
    d.add_argument("--workers", type=int, help="processes to design points in (default: up to 2)")
    d.add_argument("-o", "--output", default="gain_table.json", help="gain-table file (default %(default)s)")
    d.add_argument("--plots", metavar="DIR", help="also write the command responses of every design point "
                                                  "(the paper's Figure 10) as PNGs into DIR")
    d.set_defaults(func=_cmd_design, parser=d)

    b = sub.add_parser("build", help="build AuvPlant.fmu, GainScheduledController.fmu, TrajectoryReference.fmu",
                       description="Build the three FMI 2.0 co-simulation FMUs (pythonfmu). By default "
                                   "they are self-contained: each carries its code and a CPython runtime "
                                   "with numpy, and runs on Linux x86_64 in C hosts without Python "
                                   "installed, and in Python hosts (CPython 3.10-3.13 with numpy) on "
                                   "the host's interpreter.")
    b.add_argument("-o", "--output", default="fmus", help="output folder (default %(default)s)")
    b.add_argument("--gain-table", help="gain table to embed in the controller "
                                        "(default: OUTPUT/gain_table.json, designed if missing)")
    b.add_argument("--docs", help="also write the variable tables (e.g. docs/fmus.md)")
    b.add_argument("--runtime", choices=("bundled", "host"), default="bundled",
                   help="bundled (default): self-contained FMUs (about 20 MB each); host: lean FMUs "
                        "(about 0.5 MB) that need a Python host with numpy, or a shared libpython "
                        "3.10-3.13 that the process can find")
    b.set_defaults(func=_cmd_build, parser=b)

    r = sub.add_parser("run", help="co-simulate a scenario (FMUs + fmpy master), write results, figures, report",
                       description="Co-simulate a scenario file with the three FMUs and the fmpy master. "
                                   "Designs the gain table and builds the FMUs when missing or stale.")
    r.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    step = r.add_mutually_exclusive_group()
    step.add_argument("--fixed-step", type=_finite_float, help="fixed communication step, s (overrides the file)")
    step.add_argument("--rtol", type=_finite_float, help="variable step with this relative tolerance")
    r.add_argument("-o", "--output", help="results folder (default results/<scenario name>)")
    r.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table (default %(default)s)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run, parser=r)

    rp = sub.add_parser("report", help="(re)write report.html of a run's or a campaign's results folder",
                        description="Write RESULTS/report.html, one self-contained HTML page (works offline: "
                                    "plotly.js is embedded, nothing is fetched), from the files `gsfmu run` "
                                    "(summary.json, results.csv, steps.csv) or `gsfmu campaign` (campaign.json, "
                                    "runs.csv) wrote there.")
    rp.add_argument("results", help="results folder, e.g. results/s_manoeuvre")
    rp.set_defaults(func=_cmd_report, parser=rp)

    x = sub.add_parser("export", help="write SSP, OSP and FMI cross-check files for third-party tools",
                       description="For a scenario, write OUT/NAME.ssp (SSP 1.0: SystemStructure.ssd with the "
                                   "scenario's connections and parameter bindings, the FMUs under resources/), "
                                   "OUT/fmus/, OUT/osp/fixed/ and OUT/osp/ecco/OspSystemStructure.xml (libcosim "
                                   "fixed step and ECCO) and OUT/cross-check/ (FMI cross-check layout). "
                                   "Designs the gain table and builds the FMUs when missing or stale.")
    x.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    x.add_argument("-o", "--output", help="output folder (default dist/<scenario name>)")
    x.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table (default %(default)s)")
    x.add_argument("--step", type=_finite_float,
                   help="fixed communication step of the SSD and the fixed-step OSP file, s (default 0.01)")
    x.set_defaults(func=_cmd_export, parser=x)

    c = sub.add_parser("campaign", help="run a robustness campaign (many co-simulations) on Dask",
                       description="Run the co-simulations of a campaign file (varied currents, plant "
                                   "perturbations, initial offsets, master settings) in parallel on Dask "
                                   "distributed: a local cluster of worker processes by default, a running "
                                   "scheduler with --scheduler.  Writes runs.csv, campaign.json, figures/, report.html.")
    c.add_argument("file", help="campaign file (TOML), e.g. scenarios/currents.toml")
    c.add_argument("-o", "--output", help="results folder (default results/<campaign name>)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://10.0.0.1:8786 "
                                       "(default: start a LocalCluster on this machine)")
    c.add_argument("--workers", type=int, help="local worker processes, one run at a time each (default: up to 2)")
    c.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table (default %(default)s)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_campaign, parser=c)
    return parser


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
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args, args.parser)


if __name__ == "__main__":
    sys.exit(main())
