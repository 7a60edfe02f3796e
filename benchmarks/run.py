"""Benchmarks of gsfmu, written to docs/benchmarks.md.  Run: ``python benchmarks/run.py [--quick]``.

Each section times one piece in this process on this machine; ratios are meaningful only
within one run (the machines here are shared and noisy).
"""
from __future__ import annotations

import argparse
import math
import platform
import statistics
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))   # thirdparty: the other masters

from gsfmu.model.linearize import error_linearization
from gsfmu.model.trim import trim_helix
from gsfmu.model.vehicle import Vehicle

DOCS = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"


def _median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench_core(quick: bool) -> list[str]:
    """Trim + error linearization per operating point (target <= 0.5 s), and one model call."""
    vehicle = Vehicle()
    speeds = (2.0,) if quick else (1.5, 2.0, 2.5)
    points = [(V, yr, g) for V in speeds for yr in (-4.6, 0.0, 4.6) for g in (0.0, 19.5)]
    repeat = 3 if quick else 7
    rows, totals = [], []
    for V, yr, g in points:
        def one():
            tr = trim_helix(V, math.radians(yr), math.radians(g), vehicle)
            error_linearization(tr, vehicle)
        t_all = _median_time(one, repeat)
        t_trim = _median_time(lambda: trim_helix(V, math.radians(yr), math.radians(g), vehicle), repeat)
        totals.append(t_all)
        t_lin = t_all - t_trim
        rows.append(f"| {V:g} | {yr:g} | {g:g} | {1e3 * t_trim:.1f} | {1e3 * t_lin:.1f} | {1e3 * t_all:.1f} |")
    nu, u = [1.8, 0.05, 0.08, 0.02, 0.03, 0.04], [0.0, 0.05, -0.1, 0.1, 1400.0]
    n = 2000
    t_nu = _median_time(lambda: [vehicle.nu_dot(nu, 0.05, 0.1, 0.3, u) for _ in range(n)], 5) / n
    x = np.array(nu + [0, 0, 0, 0.05, 0.1, 0.3])
    t_f = _median_time(lambda: [vehicle.derivatives(x, u) for _ in range(n)], 5) / n
    return [
        "## Numerical core: trim + linearization per operating point",
        "",
        f"Target: <= 500 ms per operating point. Worst measured: **{1e3 * max(totals):.1f} ms** "
        f"(median over points {1e3 * statistics.median(totals):.1f} ms; median of {repeat} runs each).",
        "",
        "| V (m/s) | yaw rate (deg/s) | gamma (deg) | trim (ms) | linearization (ms) | total (ms) |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"One evaluation of the plant model: `Vehicle.nu_dot` {1e6 * t_nu:.1f} us, "
        f"`Vehicle.derivatives` (12 states, numpy array out) {1e6 * t_f:.1f} us.",
        "",
    ]


def bench_design(quick: bool) -> list[str]:
    """``gsfmu design`` as a whole process, per grid and solver, in one run with the machine's
    load (targets: paper grid <= 10 s, default 12-point grid <= 20 s, 45-point wide grid <= 60 s;
    the 22-state paper grid of scenarios/s_manoeuvre_actuators.toml for the actuator design)."""
    import json
    import os
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parent.parent
    actuators = ["--actuators", str(root / "scenarios" / "s_manoeuvre_actuators.toml")]
    cases = [("paper", [], "cvxopt"), ("paper", [], "clarabel"), ("envelope", [], "cvxopt"),
             ("envelope", [], "clarabel"), ("wide", [], "cvxopt"), ("paper", actuators, "cvxopt"),
             ("paper", actuators, "clarabel"), ("wide", [], "clarabel")]
    if quick:
        cases = cases[:3]
    targets = {("paper", False): 10.0, ("envelope", False): 20.0, ("wide", False): 60.0}
    rows, verdicts = [], []
    for grid, extra, solver in cases:
        with tempfile.TemporaryDirectory(prefix="gsfmu_bench_design_") as tmp:
            out = Path(tmp) / "t.json"
            load0 = os.getloadavg()[0]
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "gsfmu", "design", "-q", "--grid", grid, "--solver", solver,
                                *extra, "-o", str(out)], capture_output=True, text=True)
            wall = time.perf_counter() - t0
            load = (load0 + os.getloadavg()[0]) / 2
            if r.returncode:
                raise RuntimeError(f"gsfmu design --grid {grid} --solver {solver} failed: {r.stderr[-2000:]}")
            points = json.loads(out.read_text())["points"]
        made = sorted({p.get("solver", "clarabel") for p in points})
        solve = [p["solve_time"] for p in points]
        name = grid + (" with actuators" if extra else "")
        target = targets.get((grid, bool(extra))) if solver == "cvxopt" else None
        rows.append(f"| {name} | {len(points)} | {solver} | {wall:.1f} | {min(solve):.2f}-{max(solve):.2f} | "
                    f"{', '.join(made)} | {load:.1f} |" + (f" <= {target:g} s: {'met' if wall <= target else '**not met**'} |"
                                                          if target else " |"))
    return [
        "## Gain-table design (LMIs, cvxpy + CVXOPT / Clarabel)",
        "",
        f"Measured {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, `gsfmu design --grid GRID --solver SOLVER` "
        "as a whole process (start-up, imports, two worker processes, every point's trim, both LMI "
        "stages, posterior checks, h_max search and command responses, the table written), one after "
        "the other in one run.  The machine is shared: the load column is the 1-minute load average "
        "(mean of start and end of the row); compare rows of one run.",
        "",
        "| grid | points | --solver | wall time (s) | solve time per point (s, both stages) | "
        "solvers that made the points | load | target |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "The targets are for an idle machine: a row measured with the load above 2 (the two cores "
        "busy with other work) says how the solvers compare, not whether its target is met.  "
        "A point's solve is the two LMI stages (`solve_time` in its record); two points run at a time.  "
        "With CVXOPT a point factors the 239 x 239 normal equations (364 x 364 with actuators) per "
        "iteration instead of Clarabel's ~2000-row KKT front (docs/design.md \"The solver\").",
        "",
        DESIGN_COST_NOTES,
        "",
    ]


def bench_fresh(quick: bool) -> list[str]:
    """``gsfmu run scenarios/s_manoeuvre_actuators.toml`` in a fresh clone of this repository
    (its committed HEAD: no fmus/ built, no table designed), as a whole process (target <= 3
    minutes)."""
    import os
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory(prefix="gsfmu_bench_fresh_") as tmp:
        clone = Path(tmp) / "gsfmu"
        subprocess.run(["git", "clone", "-q", str(root), str(clone)], check=True)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(clone / "src")] + [
            p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and Path(p).resolve() != root / "src"])}
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "gsfmu", "run", "scenarios/s_manoeuvre_actuators.toml", "-o",
                            str(Path(tmp) / "out")], cwd=clone, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load = (load0 + os.getloadavg()[0]) / 2
        if r.returncode:
            raise RuntimeError(f"gsfmu run failed: {r.stderr[-2000:]}")
    table = "the shipped reference" if "using the reference gain table" in r.stderr else "designed"
    return [
        "## Fresh clone: the actuator S-manoeuvre",
        "",
        f"Measured {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC: `gsfmu run scenarios/s_manoeuvre_actuators.toml` "
        "in a fresh clone (gain tables, three FMUs built, the 200 s co-simulation, figures and report.html), "
        f"**{wall:.1f} s** at load {load:.1f} (target <= 3 minutes: {'met' if wall <= 180 else '**not met**'}); "
        f"its gain table: {table}.",
        "",
    ]


# Where Clarabel's design time goes and what was tried with it, measured by hand on the point
# V = 2 m/s, 4.6 deg/s, 19.5 deg (cvxpy solver_stats, Clarabel's print_timers on the problem
# data cvxpy hands it; the machine was shared, so the ratios carry over, not the seconds).
DESIGN_COST_NOTES = (
    "Clarabel, where the time goes (one point, cvxpy `solver_stats` and Clarabel's `print_timers`): Clarabel's "
    "solve is 95-97 % of a point; cvxpy's compilation (`get_problem_data`) about 3 % and building the "
    "Clarabel object 1.4 %, the h_max search and the command responses about 2 %.  Stage 1 takes 35 "
    "interior-point iterations, stage 2 22.  Inside Clarabel, 80 % is `kkt update` (the refactorization "
    "of the KKT matrix: the PSD blocks of the four LMIs, 1922 cone rows after Clarabel's chordal "
    "decomposition split the H-infinity LMI, are dense and every entry of X and Y is in all of them, so "
    "the factor is nearly dense), 16 % `kkt solve`.  What was measured and not adopted: "
    "`direct_solve_method = \"qdldl\"` 5.5x slower than the default faer; chordal decomposition off "
    "1.2x slower; tolerances 1e-6 / 1e-5 / 1e-4 instead of 1e-7 save 3 / 9 / 17 of the 57 iterations "
    "but move K by 0.6 / 4.9 / 18 % (gamma_1 by 0.007 / 0.17 / 2 %); the Lagrange dual of stage 1 "
    "written out for cvxpy (PSD matrix variables, 239 equality rows) took 28 iterations and 0.75x the "
    "time but ended `AlmostSolved` at 1e-7.  Later, on an idle machine (the same point, 21.3 s, "
    "0.25 s per refactorization of the 2337-row KKT system; a dense Cholesky of that size takes 0.51 s in "
    "numpy there): a copy of X and Y per LMI, so that each block could be eliminated against its own "
    "copy, was slower (11.4 s against 8.3 s for stage 1); chordal decomposition's compact format off "
    "(25 iterations, `AlmostSolved`), its merge methods, complete_dual off, equilibration off, iterative "
    "refinement off (the solution moves 4 %) and two faer threads brought no stage below ~6 s: a point "
    "costs ~57 factorizations of a ~2000-row dense front in Clarabel whatever the settings, which is why "
    "CVXOPT, factoring the normal equations, is the default.")


TRIVIAL = """
from pythonfmu import Fmi2Slave, Fmi2Causality, Real
class GsfmuBenchTrivial(Fmi2Slave):
    def __init__(self, **kw):
        super().__init__(**kw)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
    def do_step(self, t, h):
        self.y = self.u
        return True
"""


_BUILT = {}


def built_fmus() -> dict:
    """The paper table and the three FMUs, designed and built once per benchmark run (the
    build of the self-contained FMUs is timed, for bench_artifacts)."""
    if not _BUILT:
        import tempfile

        from gsfmu.control.design import design_table
        from gsfmu.fmu.build.build import build_all
        tmp = Path(tempfile.mkdtemp(prefix="gsfmu_bench_"))
        t0 = time.perf_counter()
        designed = design_table([2.0], [math.radians(v) for v in (-4.6, 0.0, 4.6)],
                                [math.radians(v) for v in (0.0, 19.5)], workers=2)
        _BUILT["design_time_2_workers"] = time.perf_counter() - t0       # reported by bench_design
        table = designed.save(tmp / "gain_table.json")
        t0 = time.perf_counter()
        _BUILT.update({p.stem: p for p in build_all(tmp, table)})
        _BUILT["build_time"] = time.perf_counter() - t0                  # reported by bench_artifacts
        _BUILT["gain_table"] = table
    return _BUILT


def bench_artifacts(quick: bool) -> list[str]:
    """What a user is handed (targets: each self-contained FMU <= 25 MB, first instantiate in a
    fresh C host <= 1.5 s, ``gsfmu build`` of the three <= 60 s), and the lean FMUs."""
    import shutil
    import subprocess
    import tempfile
    import zipfile

    from fmpy import read_model_description

    from gsfmu.fmu.build.build import build_all
    from gsfmu.fmu.build.hostload import fmi2_headers_dir

    fmus = built_fmus()
    tmp = Path(tempfile.mkdtemp(prefix="gsfmu_bench_art_"))
    t0 = time.perf_counter()
    lean = {p.stem: p for p in build_all(tmp / "lean", fmus["gain_table"], runtime="host")}
    t_lean = time.perf_counter() - t0
    host = tmp / "fmi2_host"
    src = Path(__file__).resolve().parent.parent / "tests" / "support" / "c_host" / "fmi2_host.c"
    subprocess.run([shutil.which("gcc"), "-O2", "-I", str(fmi2_headers_dir()), str(src), "-o", str(host), "-ldl"],
                   check=True)
    repeat = 3 if quick else 7
    rows = []
    for name in ("AuvPlant", "GainScheduledController", "TrajectoryReference"):
        fmu = fmus[name]
        d = tmp / name
        zipfile.ZipFile(fmu).extractall(d)
        md = read_model_description(str(fmu))
        cmd = [str(host), str(d), md.coSimulation.modelIdentifier, md.guid, "0", "0.01"]

        def instantiate():            # a fresh process: load, start Python, import, instantiate, initialize
            subprocess.run(cmd, env={"PATH": "/usr/bin:/bin"}, check=True, capture_output=True)
        t_first = _median_time(instantiate, repeat)
        unpacked = sum(f.stat().st_size for f in d.rglob("*") if f.is_file())
        rows.append(f"| {name} | {fmu.stat().st_size / 1e6:.1f} | {unpacked / 1e6:.1f} | "
                    f"{lean[name].stat().st_size / 1e6:.2f} | {t_first:.2f} |")
    shutil.rmtree(tmp, ignore_errors=True)
    return ["## The FMUs as artifacts", "",
            f"`gsfmu build` of the three self-contained FMUs: **{fmus['build_time']:.1f} s** (target <= 60 s; "
            f"the runtime is collected once for the three); lean FMUs (`--runtime host`): {t_lean:.1f} s.", "",
            "| FMU | self-contained (MB, target <= 25) | unpacked (MB) | lean (MB) | "
            f"first instantiate in a fresh C host (s, median of {repeat}, target <= 1.5) |",
            "|---|---|---|---|---|", *rows, "",
            "First instantiate: a new `tests/support/c_host/fmi2_host` process with an empty environment loads the "
            "shim, starts the bundled CPython (libpython, standard library zip, numpy with its OpenBLAS), "
            "imports the FMU's code, instantiates and initializes it and exits; the FMU is unpacked "
            "beforehand, as a host does once.", ""]


def bench_cosim(quick: bool) -> list[str]:
    """The S-manoeuvre (200 s): the monolithic reference against the fmpy master at fixed
    and variable steps; deviation, doStep calls, wall time (median of 5, 1 in --quick)."""

    import dataclasses

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gsfmu.control.closed_loop import monolithic
    from gsfmu.cosim.run import run as cosim_run
    from gsfmu.cosim.wiring import anchor_problem
    import gsfmu.results.metrics as metrics
    from gsfmu.control.schedule import GainTable
    from gsfmu.scenario.scenario import load_scenario

    fmus = built_fmus()
    table = GainTable.load(fmus["gain_table"])
    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(root / "scenarios" / "s_manoeuvre.toml")
    repeat = 1 if quick else 5
    ts = np.linspace(0.0, sc.stop_time, 2001)
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        monolithic(t_eval=ts, **anchor_problem(sc, table))
        walls.append(time.perf_counter() - t0)
    t_mono = statistics.median(walls)
    base = sc.master

    def doubling(a):
        return dataclasses.replace(base, mode="variable", error_estimate="step-doubling", atol=a, atol_angle=a, atol_velocity=a,
                    atol_rate=a, rtol=a)

    def extrapolation(a):
        return dataclasses.replace(base, mode="variable", error_estimate="extrapolation", atol_velocity=a, atol_rate=a)
    scenario_tol = base.atol_velocity
    configs = [(f"fixed {1e3 * h:g} ms", dataclasses.replace(base, mode="fixed", step=h)) for h in (0.005, 0.01, 0.02)]
    configs.insert(1, ("fixed 10 ms, commands held", dataclasses.replace(base, mode="fixed", step=0.01, input_extrapolation="hold")))
    configs += [(f"extrapolation tol {a:g}" + (" (scenario)" if a == scenario_tol else ""), extrapolation(a))
                for a in (5e-5, 1e-4, scenario_tol, 2e-4, 5e-4)]
    configs += [(f"step doubling tol {a:g}", doubling(a)) for a in (1e-4, 1e-5, 1e-6)]
    configs.append(("step doubling tol 1e-05, commands held", dataclasses.replace(doubling(1e-5), input_extrapolation="hold")))
    if quick:
        configs = [configs[2], configs[6], configs[10]]
    runs = []                 # (label, t, p, p_R, doStep calls per FMU, median wall, ends landed on)
    for label, master in configs:
        walls = []
        for _ in range(repeat):
            result = cosim_run(sc, fmus, master, progress=False)
            rec, stats = result.recorder, result.stats
            walls.append(stats["wall_time_s"])
        t, col, _ = metrics.tracking(rec)
        p = np.column_stack([col[f"plant.p.{a}"] for a in "xyz"])
        pr = np.column_stack([col[f"reference.ref.p.{a}"] for a in "xyz"])
        runs.append((label, t, p, pr, stats["dostep_calls"]["plant"], statistics.median(walls)))
    if not quick:
        runs += _libcosim_runs(sc, fmus, repeat)
    # The anchor once, at every communication point of every run (solve_ivp's dense output).
    t_all = np.unique(np.concatenate([r[1][r[1] <= sc.stop_time] for r in runs]))
    _, x_all, _ = monolithic(t_eval=t_all, **anchor_problem(sc, table))
    rows, points = [], []
    for label, t, p, pr, calls, wall in runs:
        inside = t <= sc.stop_time                      # ECCO's last step may overshoot the stop time
        dev = np.linalg.norm(p[inside] - x_all[np.searchsorted(t_all, t[inside]), 6:9], axis=1)
        ends = metrics.segment_end_errors(sc, t, p, pr)
        rows.append(f"| {label} | {calls} | {20000 / calls:.1f} | {dev.max() * 100:.2f} | "
                    f"{metrics.time_rms(t[inside], dev) * 100:.2f} | {' / '.join(f'{e * 100:.1f}' for e in ends)} | "
                    f"{wall:.2f} | {sc.stop_time / wall:.0f} | {wall / t_mono:.2f} |")
        points.append((label, calls, wall, dev.max()))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for label, calls, wall, dev in points:
        a1.loglog(calls, dev, "o")
        a1.annotate(label, (calls, dev), fontsize=7)
        a2.loglog(wall, dev, "o")
        a2.annotate(label, (wall, dev), fontsize=7)
    a1.set_xlabel("doStep calls per FMU")
    a2.set_xlabel("wall time, s")
    for a in (a1, a2):
        a.set_ylabel("max deviation from monolithic, m")
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle("S-manoeuvre: accuracy against cost")
    fig.tight_layout()
    fig.savefig(DOCS.parent / "accuracy_vs_cost.png", dpi=110)
    plt.close(fig)
    return ["## Co-simulation of the S-manoeuvre (200 s) against the monolithic reference", "",
            f"Monolithic reference (plant + continuous law, one solve_ivp, rtol 1e-9): **{t_mono:.2f} s** "
            f"(median of {repeat}). Deviation = max / RMS distance of the vehicle position from the "
            "monolithic one at the run's communication points. Wall time: median of "
            f"{repeat}. \"Commands held\": the plant's input.extrapolation = 0 (zero-order hold); "
            "otherwise the plant ramps the commands from the last two communication points. "
            "\"extrapolation tol\": variable step with the local error of the coupled signals' "
            "extrapolation (one doStep per step; tol = atol on the velocities the controller samples, "
            "commands at the scenario's atol_cmd_*). \"step doubling tol\": rtol and every atol of the "
            "step-doubling estimate (three doSteps per step).", "",
            "| master | doStep calls per FMU | fixed 10 ms / this | max dev (cm) | RMS dev (cm) | "
            "end-of-segment errors (cm) | wall (s) | x real time | / monolithic |",
            "|---|---|---|---|---|---|---|---|---|", *rows, "",
            "libcosim rows (not in --quick): the exported `OspSystemStructure.xml` files "
            "(`gsfmu export`) run by libcosimpy; wall time includes loading the FMUs; ECCO does not land "
            "on segment ends (errors interpolated there).", "",
            "![accuracy vs cost](accuracy_vs_cost.png)", "",
            "Targets: variable step within 1 cm of the monolithic run with >= 3x fewer doStep "
            "calls than fixed 10 ms, <= 2x its wall time, >= 200x real time. See the rows above for what "
            "is met.", ""]


def _libcosim_runs(sc, fmus, repeat) -> list:
    """libcosim (libcosimpy) on the same FMUs from the exported OSP files: fixed 10 ms
    (Jacobi: all FMUs step from the t_k outputs) and ECCO (no rollback, power bond)."""
    import tempfile

    from support.thirdparty import run_libcosim

    from gsfmu.cosim.wiring import MODELS
    import gsfmu.results.metrics as metrics
    from gsfmu.export import export
    pos, ref = metrics.POSITION, metrics.REFERENCE_POSITION
    runs = []
    with tempfile.TemporaryDirectory(prefix="gsfmu_bench_osp_") as tmp:
        files = export(sc, {k: fmus[k] for k in MODELS.values()},
                       Path(tmp) / sc.name, cross_check=False)
        for label, config in (("libcosim fixed 10 ms (Jacobi)", files["osp_fixed"]),
                              ("libcosim ECCO", files["osp_ecco"])):
            walls = []
            for _ in range(repeat):
                r = run_libcosim(config, sc.stop_time, pos + ref)
                walls.append(r.wall)
            runs.append((label, np.asarray(r.t), r.columns(pos), r.columns(ref), r.steps, statistics.median(walls)))
    return runs


def bench_report(quick: bool) -> list[str]:
    """The run report of the 200 s S-manoeuvre (its own variable-step master, even in
    --quick: the targets are for that run): report.html's generation time from the run's
    files and its size (targets: <= 2 s added to a run, <= 10 MB), beside the PNG figures'."""
    import tempfile

    import gsfmu.report.figures as report
    from gsfmu.cosim.run import run as cosim_run
    from gsfmu.report.html import write_report
    from gsfmu.report.html.page import plotly_js
    from gsfmu.results.summary import write_results
    from gsfmu.scenario.scenario import load_scenario

    fmus = built_fmus()
    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(root / "scenarios" / "s_manoeuvre.toml")
    master = sc.master
    result = cosim_run(sc, fmus, master, progress=False)
    rec = result.recorder
    out = Path(tempfile.mkdtemp(prefix="gsfmu_bench_report_"))
    write_results(out, result)
    t0 = time.perf_counter()
    write_report(out)                          # the first in this process: as `gsfmu run` writes it
    t_first = time.perf_counter() - t0
    repeat = 3 if quick else 5
    t_html = _median_time(lambda: write_report(out), repeat)
    t_png = _median_time(lambda: report.figures(out / "results.csv", out / "figures"), 1 if quick else 3)
    size = (out / "report.html").stat().st_size
    bundle = len(plotly_js().encode())
    met = t_first <= 2.0 and size <= 10e6
    return ["## Run report (report.html) of the S-manoeuvre", "",
            f"Targets: generating report.html adds <= 2 s to a run; the file <= 10 MB. "
            f"{'Both met' if met else '**Not met**'}: **{t_first:.2f} s** (first in the process, as `gsfmu run` "
            f"writes it), **{size / 1e6:.1f} MB**.", "",
            "| what | value |", "|---|---|",
            f"| communication points (rows of results.csv) | {len(rec.t)} |",
            f"| report.html, first generation in the process (s) | {t_first:.2f} |",
            f"| report.html, median of {repeat} (s) | {t_html:.2f} |",
            f"| report.html size (MB) | {size / 1e6:.2f} |",
            f"| of which plotly.js (MB) | {bundle / 1e6:.2f} |",
            f"| the nine PNG figures, for comparison (s) | {t_png:.2f} |", "",
            "The plot data are float32 columns, base64, each written once and shared by the traces that "
            "use it.", ""]


SURVEY_RUN = """
import dataclasses, json, resource, sys, time
from pathlib import Path
from gsfmu.results.summary import run_streamed
from gsfmu.scenario.scenario import MasterSettings, load_scenario
from gsfmu.scenario.plant import MAX_SUBSTEP
sc = load_scenario(sys.argv[1])
if sys.argv[4:] == ["variable"]:       # the default master instead: variable step, rtol 1e-4, ramped commands
    sc = dataclasses.replace(sc, master=MasterSettings(), max_substep=MAX_SUBSTEP)
fmus = json.loads(sys.argv[2])
def peak_rss_mb():
    # VmHWM: this process's own peak (getrusage's ru_maxrss survives exec on Linux, so a child
    # of a big benchmark process would report its parent's size).
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t0, c0 = time.perf_counter(), time.process_time()
summary, result = run_streamed(sc, fmus, Path(sys.argv[3]), progress=False)
stats = result.stats
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
ends = [s["position_error_end_m"] for s in summary["segments"]]
print(json.dumps({"wall": wall, "cpu": cpu, "sim": sc.stop_time, "rtf": sc.stop_time / wall, "error": summary["error"],
                  "peak_rss_mb": peak_rss_mb(),
                  "accepted": stats["accepted"], "rejected": stats["rejected"], "ends": ends,
                  "max": summary["max_position_error_m"], "rms": summary["rms_position_error_m"],
                  "rows": sum(1 for _ in open(Path(sys.argv[3]) / "steps.csv")) - 1}))
"""


def bench_survey(quick: bool) -> list[str]:
    """The 6 h lawnmower survey (scenarios/survey_lawnmower.toml, 79 segments) streamed to
    results.f64, in a fresh process (targets: <= 90 s wall, >= 240x real time, <= 250 MB
    peak resident memory of that process), with its own master (limit mode: each step the
    controller's max_step for held commands); unless ``quick``, the same survey with the
    default variable-step master too, and how far the two runs' trajectories are apart.  The
    24 h case extrapolated (the time is linear in the simulated time, the memory flat:
    tests/results/test_results_files.py)."""
    import json
    import subprocess
    import tempfile

    import numpy as np

    import gsfmu.report.figures as report
    from gsfmu.report.html import write_report
    from gsfmu.results.files import read_binary
    fmus = built_fmus()
    root = Path(__file__).resolve().parent.parent

    def run(*extra):
        out = Path(tempfile.mkdtemp(prefix="gsfmu_bench_survey_"))
        args = [sys.executable, "-c", SURVEY_RUN, str(root / "scenarios" / "survey_lawnmower.toml"),
                json.dumps({k: str(fmus[k]) for k in ("AuvPlant", "GainScheduledController", "TrajectoryReference")}),
                str(out), *extra]
        done = subprocess.run(args, capture_output=True, text=True, check=True)
        return out, json.loads(done.stdout.strip().splitlines()[-1])

    out, r = run()
    t0 = time.perf_counter()
    report.figures(out / "results.f64", out / "figures")
    t_fig = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_report(out)
    t_html = time.perf_counter() - t0
    legs = [e for k, e in enumerate(r["ends"]) if k % 2 == 0]        # segments 0, 2, ...: the legs
    size = (out / "results.f64").stat().st_size
    met = r["wall"] <= 90 and r["rtf"] >= 240 and r["peak_rss_mb"] <= 250
    rows = [f"| wall time of the run (s) | {r['wall']:.1f} |",
            f"| real-time factor | {r['rtf']:.0f} |",
            f"| CPU time of the run (s; the machines are shared: wall / CPU > 1 under load) | {r['cpu']:.1f} |",
            f"| peak resident memory of the run's process (MB) | {r['peak_rss_mb']:.0f} |",
            f"| accepted / rejected steps | {r['accepted']} / {r['rejected']} |",
            f"| results.f64 (MB) | {size / 1e6:.1f} |",
            f"| max / time-RMS of the position error (m) | {r['max']:.4f} / {r['rms']:.4f} |",
            f"| end-of-leg errors, max / median (m) | {max(legs):.1e} / {statistics.median(legs):.1e} |",
            f"| the nine PNG figures (s) | {t_fig:.1f} |",
            f"| report.html (s, MB) | {t_html:.1f}, {(out / 'report.html').stat().st_size / 1e6:.1f} |",
            f"| 24 h survey, extrapolated: wall (s), memory | {r['wall'] * 86400 / r['sim']:.0f}, "
            f"about the same {r['peak_rss_mb']:.0f} MB (flat in run length) |"]
    compare = []
    if not quick:
        out_v, v = run("variable")
        a, b = read_binary(out / "results.f64"), read_binary(out_v / "results.f64")
        dev = max(float(np.max(np.abs(a[f"plant.p.{c}"] - np.interp(a["time"], b["time"], b[f"plant.p.{c}"]))))
                  for c in "xyz")
        legs_v = [e for k, e in enumerate(v["ends"]) if k % 2 == 0]
        rows += [f"| the default variable-step master (rtol 1e-4, ramped commands): wall (s), steps | "
                 f"{v['wall']:.1f}, {v['accepted']} + {v['rejected']} rejected |",
                 f"| its max / time-RMS error (m), end-of-leg errors max (m) | {v['max']:.4f} / {v['rms']:.4f}, "
                 f"{max(legs_v):.1e} |",
                 f"| largest distance between the two runs' positions (m; the variable run interpolated) | "
                 f"{dev:.4f} |"]
        compare = [f"Against the default master the survey's own is {v['wall'] / r['wall']:.1f}x faster in this "
                   "run, with the same figures of merit (rows above).", ""]
    return ["## Long mission: the 6 h lawnmower survey", "",
            f"`scenarios/survey_lawnmower.toml` (40 legs of 1 km, 79 segments, {r['sim']:.0f} s) with its own "
            "master: limit mode, every communication step the controller's `max_step` for held commands (the "
            "gain table's h_max at the current scheduling point, ~0.25 s), one RK4 step of the plant per "
            "communication step, no error control (a digital controller at its longest stable sampling "
            "period), results streamed to results.f64 every 0.5 s, in a fresh process. Targets: <= 90 s wall, "
            f">= 240x real time, <= 250 MB peak memory. {'All met' if met else '**Not all met**'}: "
            f"**{r['wall']:.1f} s**, **{r['rtf']:.0f}x**, **{r['peak_rss_mb']:.0f} MB**.", "",
            "| what | value |", "|---|---|", *rows, "", *compare]


def bench_profile(quick: bool) -> list[str]:
    """Where a variable-step S-manoeuvre run spends its time: cProfile of one run, split by
    the entry points of each layer (cumulative times, so nested layers are subtracted)."""
    import cProfile
    import dataclasses
    import pstats

    from gsfmu.cosim.run import run as cosim_run
    from gsfmu.scenario.scenario import load_scenario

    fmus = built_fmus()
    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(root / "scenarios" / "s_manoeuvre.toml")
    if quick:
        sc = dataclasses.replace(sc, stop_time=60.0)
    master = sc.master
    result = cosim_run(sc, fmus, master, progress=False)
    plain = result.stats          # unprofiled wall time
    prof = cProfile.Profile()
    prof.enable()
    result = cosim_run(sc, fmus, master, progress=False)
    stats = result.stats
    prof.disable()
    st = pstats.Stats(prof).stats      # (file, line, name) -> (cc, nc, tottime, cumtime, callers)

    def cum(file_end, name):
        return sum(v[3] for (f, _, n), v in st.items() if f.endswith(file_end) and n == name)

    total = stats["wall_time_s"]
    fmi = cum("fmpy/fmi1.py", "_call")                       # every FMI call, through ctypes and the shim
    plant = cum("gsfmu/fmu/plant.py", "_step")               # the plant model: RK4 over Vehicle.nu_dot
    law = cum("gsfmu/control/controller.py", "step")                 # the controller law (+ gain interpolation)
    ref = cum("gsfmu/fmu/reference.py", "_step")
    fmu_py = sum(cum("gsfmu/fmu/base.py", n) for n in ("do_step", "get_real", "set_real", "_get_fmu_state",
                                                       "_set_fmu_state"))
    fmu_py = max(fmu_py, plant + law + ref)
    parts = [("plant model (AuvPlant._step: RK4, Vehicle.nu_dot)", plant),
             ("controller law (DiscreteController.step, gain interpolation)", law),
             ("reference (TrajectoryReference._step)", ref),
             ("FMU adapters (gsfmu.fmu.base + pythonfmu, Python side)", fmu_py - plant - law - ref),
             ("FMI layer (fmpy + ctypes + loader shim + pythonfmu C++)", fmi - fmu_py),
             ("master bookkeeping (gsfmu.master, step control, recording)", total - fmi)]
    rows = [f"| {name} | {1e3 * t:.0f} | {100 * t / total:.0f} % |" for name, t in parts]
    return ["## Profile of a variable-step run" + (" (first 60 s, --quick)" if quick else " (S-manoeuvre, 200 s)"),
            "",
            f"One run under cProfile ({total:.2f} s; the same run unprofiled: {plain['wall_time_s']:.2f} s, "
            f"{plain['dostep_calls']['plant']} doStep calls per FMU, {plain['accepted']} accepted and "
            f"{plain['rejected']} rejected steps). The profiler inflates many small Python calls more than "
            "few large ones, so read the shares, not the milliseconds.", "",
            "| layer | ms (profiled) | share |", "|---|---|---|", *rows, ""]


def bench_fmus(quick: bool) -> list[str]:
    """Per-call cost of each FMU through fmpy (targets: plant doStep of 10 ms <= 150 us,
    controller doStep <= 60 us, set + get of all exchanged variables <= 30 us), against a
    trivial pythonfmu FMU built here (the FMI floor on this machine)."""
    from pythonfmu.builder import FmuBuilder

    from gsfmu.fmu.build.build import OPTIONS
    from gsfmu.fmu.interface import COMMANDS, REF, STATE
    from gsfmu.master.slave import Slave

    fmus = built_fmus()
    tmp = fmus["AuvPlant"].parent
    (tmp / "gsfmu_bench_trivial_fmu.py").write_text(TRIVIAL)
    fmus["trivial"] = FmuBuilder.build_FMU(tmp / "gsfmu_bench_trivial_fmu.py", dest=tmp / "Trivial.fmu", **OPTIONS)

    def slave(name, params=()):
        """Started as the master starts it (gsfmu.master.Slave); the timed calls go to fmpy."""
        s = Slave(name, fmus[name], dict(params))
        s.instantiate()
        return s.fmu, {n: v.valueReference for n, v in s.vars.items()}

    n = 500 if quick else 3000
    h = 0.01
    rows = []

    def per_call(fn):
        return _median_time(lambda: [fn() for _ in range(n)], 5) / n

    triv, tv = slave("trivial")
    clock = iter(np.arange(10 ** 7) * h)
    t_triv_step = per_call(lambda: triv.doStep(next(clock), h))
    t_triv_io = per_call(lambda: (triv.setReal([tv["u"]], [1.0]), triv.getReal([tv["y"]])))
    plant, pv = slave("AuvPlant", [("initial.nu.u", 2.0)])
    plant.setReal([pv["cmd.n"]], [1591.5])
    pclock = iter(np.arange(10 ** 7) * h)
    t_plant = per_call(lambda: plant.doStep(next(pclock), h))
    ctl, cv = slave("GainScheduledController", [("u0.n", 1591.5)])
    cclock = iter(np.arange(10 ** 7) * h)
    t_ctl = per_call(lambda: ctl.doStep(next(cclock), h))
    ref, rv = slave("TrajectoryReference")
    rclock = iter(np.arange(10 ** 7) * h)
    t_ref = per_call(lambda: ref.doStep(next(rclock), h))
    c_in = [cv[k] for k in STATE + REF]
    c_out = [cv[k] for k in COMMANDS]
    p_in = [pv[k] for k in COMMANDS]
    p_out = [pv[k] for k in STATE]
    values = [0.1] * len(c_in)

    def exchange():
        ctl.setReal(c_in, values)
        u = ctl.getReal(c_out)
        plant.setReal(p_in, u)
        plant.getReal(p_out)
    t_io = per_call(exchange)
    st = plant.getFMUstate()
    t_state = per_call(lambda: plant.setFMUstate(st))
    t_getstate = per_call(lambda: plant.freeFMUstate(plant.getFMUstate()))
    from gsfmu.control.controller import DiscreteController, Reference
    from gsfmu.control.schedule import GainSchedule, GainTable
    table = GainTable.load(fmus["gain_table"])
    n = 5000
    tr = trim_helix(2.0, math.radians(4.6), math.radians(19.5))
    ctl = DiscreteController(GainSchedule(table), u0=tr.inputs)
    nu, p, lam = tr.nu, np.array([0.1, -0.2, 0.05]), np.array([0.01, tr.theta, 0.3])
    ref = Reference(p=np.zeros(3), psi=0.3, yaw_rate=tr.eta.yaw_rate, yaw_integral=0.0)
    clock = iter(np.arange(1, 10 ** 6) * 0.01)
    ctl.step(0.0, nu, p, lam, ref)
    t_step = _median_time(lambda: [ctl.step(next(clock), nu, p, lam, ref) for _ in range(n)], 5) / n
    sch = GainSchedule(table)
    t_interp = _median_time(lambda: [sch.gains((2.0, 0.04, 0.17)) for _ in range(n)], 5) / n
    rows += [f"| (library) DiscreteController.step, interpolation included | - | {1e6 * t_step:.1f} | <= 50 |",
             f"| (library) GainSchedule.gains | - | {1e6 * t_interp:.1f} | |",
             f"| trivial pythonfmu FMU | doStep | {1e6 * t_triv_step:.1f} | |",
             f"| trivial pythonfmu FMU | setReal + getReal (1 + 1) | {1e6 * t_triv_io:.1f} | |",
             f"| AuvPlant | doStep (10 ms, one RK4 substep) | {1e6 * t_plant:.1f} | <= 150 |",
             f"| GainScheduledController | doStep | {1e6 * t_ctl:.1f} | <= 60 |",
             f"| TrajectoryReference | doStep | {1e6 * t_ref:.1f} | |",
             f"| controller + plant | set + get of all exchanged variables (20 + 5, 5 + 12) | {1e6 * t_io:.1f} "
             "| <= 30 |",
             f"| AuvPlant | getFMUstate + freeFMUstate | {1e6 * t_getstate:.1f} | |",
             f"| AuvPlant | setFMUstate | {1e6 * t_state:.1f} | |"]
    return ["## FMU per-call costs (fmpy FMU2Slave, in-process)", "",
            "| FMU | call | us per call | target |", "|---|---|---|---|", *rows, "",
            "Every call crosses ctypes -> the gsfmu loader shim -> pythonfmu's C++ -> Python; the trivial "
            "FMU's numbers are that floor. In the plant, the model itself (4 right-hand sides of "
            "~17 us each) is most of the doStep.", ""]


def bench_proxy(quick: bool) -> list[str]:
    """Proxy mode's price (benchmarks/proxy_cost.py): the plant's calls in a Python host with
    numpy (in-process) and in one without (a server process per instance)."""
    import proxy_cost
    medians = proxy_cost.compare(built_fmus()["AuvPlant"], 3 if quick else 7, 500 if quick else 2000)
    return ["## Proxy mode: a Python host without numpy", "",
            "The same calls through ctypes in two hosts of this CPython, alternating rounds (medians): this venv "
            "(numpy present: the FMU runs on the host's interpreter) and a venv without numpy (the FMU runs on "
            "its bundled runtime in a server process, every call one round trip over a socketpair).  First "
            "instantiate: loading the shim, instantiating and initializing (in-process: importing numpy and the "
            "FMU's code into the host; proxy: starting the server and the bundled CPython).", "",
            *proxy_cost.table(medians), ""]


def bench_throughput(quick: bool) -> list[str]:
    """The S-manoeuvre, a 3 h mission and the survey, this tree against an earlier revision
    (benchmarks/throughput.py)."""
    import throughput
    return throughput.bench_throughput(quick, SURVEY_RUN)


def bench_testsuite(quick: bool) -> list[str]:
    """The test suite's wall time, serial and on two processes, and its slowest tests
    (benchmarks/suite_time.py; two whole runs, so only with --sections testsuite)."""
    import suite_time
    return suite_time.bench_testsuite(quick)


SECTIONS = {"core": bench_core, "fmus": bench_fmus, "artifacts": bench_artifacts, "cosim": bench_cosim,
            "report": bench_report, "survey": bench_survey, "profile": bench_profile, "design": bench_design,
            "fresh": bench_fresh, "throughput": bench_throughput,
            "proxy": bench_proxy, "testsuite": bench_testsuite}


def _kept_section(path: Path, heading: str) -> list[str]:
    """The lines of an existing section of ``path`` (from ``heading`` to the next '## ' or the
    total line), to carry a section over that the full run does not remake."""
    if not path.exists():
        return []
    old = path.read_text().split("\n")
    start = next((i for i, line in enumerate(old) if line == heading), None)
    if start is None:
        return []
    end = next((i for i in range(start + 1, len(old)) if old[i].startswith("## ")
                or old[i].startswith("Total benchmark wall time")), len(old))
    return old[start:end]


def _run_sections(args) -> int:
    """Re-run some sections and put them in place of the same sections of args.output (a
    section runs from its '## ' heading to the next one)."""
    names = [n.strip() for n in args.sections.split(",") if n.strip()]
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        raise SystemExit(f"unknown section(s) {unknown}; choose from {sorted(SECTIONS)}")
    text = args.output.read_text() if args.output.exists() else "# Benchmarks\n"
    for name in names:
        lines = SECTIONS[name](args.quick)
        old = text.split("\n")
        start = next((i for i, line in enumerate(old) if line.startswith("## ") and line[3:].split(" ")[0:2]
                      == lines[0][3:].split(" ")[0:2]), None)
        if start is None:
            end_at = next((i for i, line in enumerate(old) if line.startswith("Total benchmark wall time")), len(old))
            old[end_at:end_at] = lines
        else:
            end = next((i for i in range(start + 1, len(old)) if old[i].startswith("## ")
                        or old[i].startswith("Total benchmark wall time")), len(old))
            old[start:end] = lines
        text = "\n".join(old)
        print("\n".join(lines))
    args.output.write_text(text)
    print(f"\nwrote {args.output} (sections: {', '.join(names)})")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a subset, in well under 2 minutes")
    ap.add_argument("-o", "--output", type=Path, default=DOCS)
    ap.add_argument("--only", help="run just this section (e.g. survey) and print it; docs are not written")
    ap.add_argument("--fmus", type=Path, help="with --only: FMUs already built in this folder (gsfmu build)")
    ap.add_argument("--sections", help="comma-separated subset (core, fmus, proxy, artifacts, cosim, report, profile, "
                                       "design, fresh, survey, throughput, testsuite): run only these and replace them in the existing "
                                       "output file (testsuite: two whole runs of the test suite, about 30 minutes)")
    args = ap.parse_args(argv)
    if args.fmus:
        _BUILT.update({m: args.fmus / f"{m}.fmu" for m in ("AuvPlant", "GainScheduledController",
                                                           "TrajectoryReference")})
        _BUILT["gain_table"] = args.fmus / "gain_table.json"
    if args.only:
        print("\n".join(globals()[f"bench_{args.only}"](args.quick)))
        return 0
    if args.sections:
        return _run_sections(args)
    t0 = time.perf_counter()
    lines = [
        "# Benchmarks",
        "",
        f"Generated by `python benchmarks/run.py{' --quick' if args.quick else ''}` on "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.machine()}, {platform.processor() or 'cpu'}.",
        "",
    ]
    # Timing-sensitive sections first: the in-process LMI design leaves solver thread pools behind.
    lines += bench_core(args.quick)
    lines += bench_fmus(args.quick)
    lines += bench_proxy(args.quick)
    lines += bench_artifacts(args.quick)
    lines += bench_cosim(args.quick)
    lines += bench_report(args.quick)
    lines += bench_survey(args.quick)
    lines += bench_throughput(args.quick)
    lines += bench_profile(args.quick)
    lines += bench_design(args.quick)
    lines += bench_fresh(args.quick)
    # The test suite's section takes two whole runs of it: remade only by --sections testsuite.
    import suite_time
    lines += _kept_section(args.output, suite_time.HEADING)
    lines.append(f"Total benchmark wall time: {time.perf_counter() - t0:.1f} s.")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
