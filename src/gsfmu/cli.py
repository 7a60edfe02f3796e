"""The ``gsfmu`` command line.

Exit status: 0 success; 1 the work failed (a trim, design, build or co-simulation error, or,
for ``campaign``, at least one failed run); 2 bad arguments or input files (one line on stderr
naming the argument, checked before any work starts); 130 interrupted (Ctrl-C); 141 the
reader of stdout went away (e.g. ``| head``)."""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

from . import __version__
from .cli_output import output_dir_problem, output_file_problem
from .conventions import INPUT_NAMES
from .trim import TABLE_I_POINTS, Trim, TrimError, trim_helix

VERBOSITY = 0          # -1 with -q/--quiet, 1 with -v/--verbose (set by main)


def note(message: str, level: int = 0) -> None:
    """An informational line on stderr: shown unless -q (level 0), or only with -v (level 1)."""
    if VERBOSITY >= level:
        print(message, file=sys.stderr, flush=True)


def _stderr_is_terminal() -> bool:
    return bool(getattr(sys.stderr, "isatty", None) and sys.stderr.isatty())


class _Parser(argparse.ArgumentParser):
    """Errors in one line (``gsfmu run: error: argument --rtol: ...``), status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to an option's help unless the help says its default itself or
    there is none to show (a flag, an option that is off unless given)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, True, argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


def _positive_float(unit: str):
    def parse(text: str) -> float:
        value = _finite_float(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0 {unit}, got {text}")
        return value
    return parse


def _open_unit_float(text: str) -> float:
    value = _finite_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must satisfy 0 < rtol < 1, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--yaw-rate -4.6,0,4.6`` -> ``--yaw-rate=-4.6,0,4.6``: argparse takes a token that
    starts with '-' and is not a plain negative number for an option, so a comma list with a
    negative first value would be "expected one argument"."""
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if _NEGATIVE.match(tok) and prev.startswith("--") and "=" not in prev and prev != "--":
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def _check_output_file(parser, text, option="-o/--output"):
    problem = output_file_problem(text) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")


def _check_output_dir(parser, text, markers, option="-o/--output"):
    problem = output_dir_problem(str(text), markers) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")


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


def _point_text(V, yr, g) -> str:
    return f"V={V:g} m/s, yaw rate={yr:g} deg/s, gamma={g:g} deg"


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
    from .synthesis import DesignSpec, SynthesisError, design_table      # after the checks: cvxpy takes seconds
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
                             workers=workers)
    except (SynthesisError, TrimError) as exc:
        print(f"{chr(10) if bar else ''}gsfmu design: error: {exc}; no gain table written", file=sys.stderr)
        return 1
    if bar:
        print(file=sys.stderr)
    table.save(args.output)
    print(f"{'V':>5} {'yaw rate':>9} {'gamma':>7} {'gamma_LMI':>10} {'||T||inf':>9} {'min zeta':>9} "
          f"{'slowest':>8} {'fastest':>8} {'cond K3':>9} {'solve s':>8}")
    print(f"{'m/s':>5} {'deg/s':>9} {'deg':>7} {'':>10} {'':>9} {'':>9} {'rad/s':>8} {'rad/s':>8} {'':>9} {'':>8}")
    for rec in table.points:
        V, yr, g = rec["eta"]
        print(f"{V:5.2f} {math.degrees(yr):9.2f} {math.degrees(g):7.2f} {rec['gamma_bound']:10.4f} "
              f"{rec['hinf_norm']:9.4f} {rec['min_damping']:9.3f} {rec['slowest_pole']:8.3f} "
              f"{rec['fastest_pole']:8.3f} {rec['cond_K3']:9.3g} {rec['solve_time']:8.1f}")
    print(f"wrote {args.output} ({n} points, {table.meta['design_time_s']:.1f} s)")
    return 0


def _cmd_build(args, parser) -> int:
    from .fmu.build import build_all, variables_markdown
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        parser.error(f"argument -o/--output: {out} is a file, not a folder")
    _check_output_file(parser, args.docs, "--docs")
    table = Path(args.gain_table) if args.gain_table else out / "gain_table.json"
    if args.gain_table and not table.is_file():
        parser.error(f"argument --gain-table: no such file: {table}")
    if not table.exists():
        note(f"no gain table at {table}: designing the paper's six points first")
        rc = main(["design", "--grid", "paper", "-o", str(table)] + _verbosity_args())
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


def _stale(target: Path, sources) -> bool:
    return not target.exists() or any(p.stat().st_mtime > target.stat().st_mtime for p in sources)


def _package_files(*names):
    here = Path(__file__).resolve().parent
    if not names:
        return [p for p in here.rglob("*") if p.suffix in (".py", ".c")]
    return [here / n for n in names]


def embedded_gain_table(controller_fmu) -> bytes | None:
    """The gain table a controller FMU carries (``resources/gain_table.json``), or None when
    the file is not such an FMU."""
    import zipfile
    from .fmu.controller import EMBEDDED_TABLE
    try:
        with zipfile.ZipFile(controller_fmu) as z:
            return z.read(f"resources/{EMBEDDED_TABLE}")
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def _load_table_file(path):
    """A gain-table file loaded, or the reason it cannot be."""
    from .schedule import GainTable
    path = Path(path)
    if not path.is_file():
        return None, f"no such file: {path}"
    try:
        return GainTable.load(path), None
    except Exception as exc:          # not JSON, not a gain table, wrong version
        return None, f"{path} is not a gain table: {type(exc).__name__}: {exc}"


def load_scenario_for(scenario_path, command: str = "run", gain_table=None):
    """The scenario file loaded (``gain_table``, a ``--gain-table`` path, replaces its
    ``controller.gain_table``), or (None, 2) after a one-line message."""
    import dataclasses

    from .scenario import ScenarioError, load_scenario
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
    """Load a scenario, design the gain table and build the FMUs when missing or stale.

    With the scenario's gain table "auto", the table is the one the FMUs in ``fmu_dir`` carry
    when they are fresh (newer than the code and than ``fmu_dir/gain_table.json``), e.g. FMUs
    built with ``gsfmu build --gain-table``; else ``fmu_dir/gain_table.json``, designed (the
    paper's grid) when missing or older than the core.  ``scenario``: already loaded.

    Returns ``(scenario, table, fmus, rc)``: ``rc`` is 0 on success, 2 for a bad scenario
    (message printed, prefixed by ``gsfmu COMMAND``) and a design/build failure's code."""
    from .scenario import ScenarioError, check_envelope, load_gain_table
    from .schedule import GainTable
    if scenario is None:
        scenario, rc = load_scenario_for(scenario_path, command)
        if rc:
            return None, None, None, rc
    try:
        table = load_gain_table(scenario)
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return None, None, None, 2
    fmu_dir = Path(fmu_dir)
    auto_table = fmu_dir / "gain_table.json"
    from .cosim import MODELS
    fmus = {n: fmu_dir / f"{n}.fmu" for n in MODELS.values()}
    ctl_fmu = fmus[MODELS["controller"]]
    embedded = None
    if table is None and not _stale(ctl_fmu, _package_files()) and \
            (not auto_table.exists() or auto_table.stat().st_mtime <= ctl_fmu.stat().st_mtime):
        embedded = embedded_gain_table(ctl_fmu)
    if embedded is not None:
        table = GainTable.from_dict(json.loads(embedded))
        note(f"using the gain table embedded in {ctl_fmu}", 1)
    elif table is None:
        core = _package_files("vehicle.py", "params.py", "trim.py", "linearize.py", "synthesis.py")
        if _stale(auto_table, core):
            note(f"designing the gain table ({auto_table} is missing or older than the core)")
            rc = main(["design", "--grid", "paper", "-o", str(auto_table)] + _verbosity_args())
            if rc:
                return scenario, None, None, rc
        table = GainTable.load(auto_table)
        note(f"using the gain table {auto_table}", 1)
    try:
        check_envelope(scenario, table)
    except ScenarioError as exc:
        print(f"gsfmu {command}: error: {exc}", file=sys.stderr)
        return scenario, table, None, 2
    sources = _package_files() + ([auto_table] if auto_table.exists() else [])
    if any(_stale(f, sources) for f in fmus.values()):
        if embedded is not None and not auto_table.exists():
            auto_table.write_bytes(embedded)      # rebuild the others with the table the controller has
        note(f"building the FMUs into {fmu_dir}")
        rc = main(["build", "-o", str(fmu_dir), "--gain-table", str(auto_table if auto_table.exists() else
                                                                          scenario.gain_table)]
                  + _verbosity_args())
        if rc:
            return scenario, table, None, rc
    return scenario, table, fmus, 0


def default_run_folder(scenario_name: str, fixed_step=None, rtol=None, gain_table=None) -> Path:
    """results/NAME, with what the command line changed in the name, so that runs of one
    scenario with other settings do not replace each other: ``-fixed-0.01`` (--fixed-step),
    ``-rtol-1e-05`` (--rtol), ``-table-STEM`` (--gain-table)."""
    name = scenario_name
    if fixed_step is not None:
        name += f"-fixed-{fixed_step:g}"
    if rtol is not None:
        name += f"-rtol-{rtol:g}"
    if gain_table is not None:
        name += f"-table-{Path(gain_table).stem}"
    return Path("results") / name


def _fmt(x, spec: str, none: str = "-") -> str:
    return none if x is None else format(x, spec)


def master_line(mode: str, steps: dict, wall: float, realtime) -> str:
    """The master's statistics in words."""
    calls = ", ".join(f"{k} {v}" for k, v in steps["dostep_calls"].items())
    rt = "" if realtime is None or not math.isfinite(realtime) else f", {realtime:.0f}x real time"
    return (f"master ({'fixed' if mode == 'fixed' else 'variable'} step): {steps['accepted']} steps accepted, "
            f"{steps['rejected']} rejected; step size {steps['h_min']:.4g} to {steps['h_max']:.4g} s "
            f"(mean {steps['h_mean']:.4g} s); doStep calls: {calls}; wall time {wall:.1f} s{rt}")


def _cmd_run(args, parser) -> int:
    import dataclasses

    from . import cosim, report
    from .cli_output import AtomicFolder, DeferredInterrupt, InterruptCheck, Interrupted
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
    master = dataclasses.asdict(scenario.master)
    if args.fixed_step is not None:
        master.update(mode="fixed", step=args.fixed_step)
    if args.rtol is not None:
        master.update(mode="variable", rtol=args.rtol)
    with DeferredInterrupt(swallow=True) as guard:    # FMUs running: Ctrl-C stops at the next point
        check = InterruptCheck(guard)
        note(f"co-simulating {scenario.name} ({master['mode']} step) with the FMUs in {args.fmus}", 1)
        try:
            setup, rec, stats, error = cosim.run(scenario, fmus, master, progress=VERBOSITY >= 0,
                                                 observers=[check])
        except Interrupted as exc:
            print(f"gsfmu run: {exc}; nothing written ({out} left as it was)", file=sys.stderr)
            return 130
    if guard.requested:
        print(f"gsfmu run: {Interrupted(check.t)}; nothing written ({out} left as it was)", file=sys.stderr)
        return 130
    try:
        with AtomicFolder(out) as folder:
            note(f"writing the results into {folder.path}, then moving it to {out}", 1)
            summary = cosim.write_results(folder.path, scenario, setup, rec, stats, master, error)
            report.figures(folder.path / "results.csv", folder.path / "figures")
            from .report_html import write_report
            write_report(folder.path)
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
    print(master_line(master["mode"], summary["steps"], summary["wall_time_s"], summary["realtime_factor"]))
    print(f"wrote {out}/results.csv, summary.json, steps.csv, figures/, report.html")
    if error is not None:
        print(f"gsfmu run: error: {error}; results up to t = {rec.t[-1] if rec.t else 0:.3f} s written "
              f"(summary.json: completed false)", file=sys.stderr)
        return 1
    return 0


SCHEDULER_TIMEOUT_S = 5.0


def scheduler_problem(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> str | None:
    """Why ``address`` does not answer as a Dask scheduler within ``timeout`` seconds (None
    when it does): connect, ask its identity, expect type "Scheduler"."""
    import asyncio

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            await comm.close()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout))
    except (asyncio.TimeoutError, TimeoutError):
        return f"no Dask scheduler answered at {address} within {timeout:g} s"
    except Exception as exc:          # refused, not resolvable, not speaking Dask's protocol
        return f"{address} does not answer as a Dask scheduler ({type(exc).__name__}: {exc})"
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        return f"{address} answers but is not a Dask scheduler"
    return None


def _cmd_campaign(args, parser) -> int:
    import os

    from . import campaign as cp
    from .cli_output import AtomicFolder
    from .scenario import ScenarioError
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
            from .report_html import write_report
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


def _grid_text(name: str) -> str:
    speeds, yaw_rates, gammas = GRIDS[name]
    n = len(speeds) * len(yaw_rates) * len(gammas)
    fmt = ", ".join
    return (f"{name}: {n} points, V {fmt(f'{v:g}' for v in speeds)} m/s x yaw rate "
            f"{fmt(f'{v:g}' for v in yaw_rates)} deg/s x gamma {fmt(f'{v:g}' for v in gammas)} deg")


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    talk = common.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity", default=0,
                      help="no progress bars or notes on stderr, only errors")
    talk.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity",
                      help="also say which files are used (gain table, FMUs) and how far each step got")
    kw = dict(formatter_class=_Formatter, parents=[common])

    parser = _Parser(prog="gsfmu", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gsfmu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("trim", help="trim the vehicle on a helix eta = [V, yaw rate, gamma]",
                       description="Trim on a helix with roll = 0 and bow planes = 0 (paper section 3.2). "
                                   "Paper units: m/s, deg/s, deg; gamma > 0 climbs.", **kw)
    req = p.add_argument_group("required arguments (unless --table-i)")
    req.add_argument("--speed", type=_finite_float, help="total speed V, m/s (> 0)")
    req.add_argument("--yaw-rate", type=_finite_float, help="yaw rate, deg/s")
    req.add_argument("--gamma", type=_finite_float, help="flight-path angle, deg (|gamma| < 90, > 0 climbs)")
    p.add_argument("--table-i", action="store_true",
                   help="trim the six design points of the paper instead (V = 2 m/s; yaw rate -4.6, 0, 4.6 "
                        "deg/s; gamma 0, 19.5 deg)")
    p.add_argument("--json", action="store_true", help="print SI values as JSON (default: a table in paper units)")
    p.add_argument("-o", "--output", help="also write the JSON to this file (default: none)")
    p.set_defaults(func=_cmd_trim, parser=p)

    d = sub.add_parser("design", help="synthesize the H-infinity gain table over an eta grid",
                       description="Trim, linearize and synthesize (LMIs, cvxpy + Clarabel) at every node of "
                                   "a rectangular grid V x yaw rate x gamma; write one gain-table file. "
                                   "Every point is trimmed before any synthesis starts. "
                                   "Lists override the chosen --grid axis (paper units). Grids: "
                                   + "; ".join(_grid_text(g) for g in sorted(GRIDS)) + ".", **kw)
    d.add_argument("--grid", choices=sorted(GRIDS), default="paper",
                   help="; ".join(_grid_text(g) for g in sorted(GRIDS)))
    d.add_argument("--speed", type=_float_list, help="comma-separated speeds, m/s (default: the grid's)")
    d.add_argument("--yaw-rate", type=_float_list,
                   help="comma-separated yaw rates, deg/s, e.g. -4.6,0,4.6 (default: the grid's)")
    d.add_argument("--gamma", type=_float_list, help="comma-separated flight-path angles, deg (default: the grid's)")
    d.add_argument("--workers", type=_positive_int, help="processes to design points in (default: up to 2)")
    d.add_argument("-o", "--output", default="gain_table.json", help="gain-table file")
    d.set_defaults(func=_cmd_design, parser=d)

    b = sub.add_parser("build", help="build AuvPlant.fmu, GainScheduledController.fmu, TrajectoryReference.fmu",
                       description="Build the three FMI 2.0 co-simulation FMUs (pythonfmu). By default "
                                   "they are self-contained: each carries its code and a CPython runtime "
                                   "with numpy, and runs on Linux x86_64 in C hosts without Python "
                                   "installed, and in Python hosts (CPython 3.10-3.13 with numpy) on "
                                   "the host's interpreter.", **kw)
    b.add_argument("-o", "--output", default="fmus", help="output folder")
    b.add_argument("--gain-table", help="gain table to embed in the controller "
                                        "(default: OUTPUT/gain_table.json, designed if missing)")
    b.add_argument("--docs", help="also write the variable tables to this file, e.g. docs/fmus.md (default: none)")
    b.add_argument("--runtime", choices=("bundled", "host"), default="bundled",
                   help="bundled: self-contained FMUs (about 20 MB each); host: lean FMUs "
                        "(about 0.5 MB) that need a Python host with numpy, or a shared libpython "
                        "3.10-3.13 that the process can find")
    b.set_defaults(func=_cmd_build, parser=b)

    r = sub.add_parser("run", help="co-simulate a scenario (FMUs + fmpy master), write results, figures, report",
                       description="Co-simulate a scenario file with the three FMUs and the fmpy master. "
                                   "Designs the gain table and builds the FMUs when missing or stale; FMUs "
                                   "given with --fmus that were built from another table run with theirs. "
                                   "The results folder is written atomically: an interrupted run (Ctrl-C, "
                                   "status 130) leaves the previous one as it was; a run whose FMU failed "
                                   "writes the results up to then, with completed false and why in summary.json "
                                   "(status 1).", **kw)
    req = r.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    step = r.add_mutually_exclusive_group()
    step.add_argument("--fixed-step", type=_positive_float("s"),
                      help="fixed communication step, s, > 0 (default: the file's master settings)")
    step.add_argument("--rtol", type=_open_unit_float,
                      help="variable step with this relative tolerance, 0 < rtol < 1 (default: the file's "
                           "master settings)")
    r.add_argument("--gain-table", help="gain-table file for the controller, overriding the scenario's "
                                        "controller.gain_table (default: the scenario's; \"auto\": the table "
                                        "of the FMUs in --fmus, or the paper's, designed into --fmus)")
    r.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "summary.json (default: results/NAME, with -fixed-STEP, -rtol-RTOL, "
                                          "-table-STEM appended for --fixed-step, --rtol, --gain-table)")
    r.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    r.set_defaults(func=_cmd_run, parser=r)

    rp = sub.add_parser("report", help="(re)write report.html of a run's or a campaign's results folder",
                        description="Write RESULTS/report.html, one self-contained HTML page (works offline: "
                                    "plotly.js is embedded, nothing is fetched), from the files `gsfmu run` "
                                    "(summary.json, results.csv, steps.csv) or `gsfmu campaign` (campaign.json, "
                                    "runs.csv) wrote there.", **kw)
    req = rp.add_argument_group("required arguments")
    req.add_argument("results", help="results folder, e.g. results/s_manoeuvre")
    rp.set_defaults(func=_cmd_report, parser=rp)

    x = sub.add_parser("export", help="write SSP, OSP and FMI cross-check files for third-party tools",
                       description="For a scenario, write OUT/NAME.ssp (SSP 1.0: SystemStructure.ssd with the "
                                   "scenario's connections and parameter bindings, the FMUs under resources/), "
                                   "OUT/fmus/, OUT/osp/fixed/ and OUT/osp/ecco/OspSystemStructure.xml (libcosim "
                                   "fixed step and ECCO) and OUT/cross-check/ (FMI cross-check layout). "
                                   "Designs the gain table and builds the FMUs when missing or stale.", **kw)
    req = x.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    x.add_argument("-o", "--output", help="output folder (default: dist/NAME)")
    x.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    x.add_argument("--step", type=_positive_float("s"),
                   help="fixed communication step of the SSD and the fixed-step OSP file, s (default: 0.01)")
    x.set_defaults(func=_cmd_export, parser=x)

    c = sub.add_parser("campaign", help="run a robustness campaign (many co-simulations) on Dask",
                       description="Run the co-simulations of a campaign file (varied currents, plant "
                                   "perturbations, initial offsets, master settings) in parallel on Dask "
                                   "distributed: a local cluster of worker processes by default, a running "
                                   "scheduler with --scheduler.  Writes runs.csv, campaign.json, figures/, "
                                   "report.html (atomically).  Exit status 1 when any run failed (the count "
                                   "on stderr).", **kw)
    req = c.add_argument_group("required arguments")
    req.add_argument("file", help="campaign file (TOML), e.g. scenarios/currents.toml")
    c.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "campaign.json (default: results/NAME)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://scheduler.example:8786; "
                                       f"checked first (it must answer within {SCHEDULER_TIMEOUT_S:g} s) "
                                       "(default: start a LocalCluster on this machine)")
    c.add_argument("--workers", type=_positive_int,
                   help="local worker processes, one run at a time each (default: up to 2)")
    c.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    c.set_defaults(func=_cmd_campaign, parser=c)
    return parser


def main(argv=None) -> int:
    global VERBOSITY
    from .cli_output import Interrupted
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
