"""Campaign engine benchmark: throughput with 1 and 2 local Dask workers, per-run engine overhead.

    python benchmarks/campaign.py [--quick] [--fmus fmus] [--out docs/campaigns.md]

Workloads (the same runs for every engine):

- ``full``: the S-manoeuvre (scenarios/s_manoeuvre.toml, 200 s, its variable-step master)
  in a 0.25 m/s current from 16 directions (8 with --quick);
- ``tiny``: the same with stop_time_s = 5 (a 5 s run, a few hundred doStep calls), 32
  runs, to expose the engine's fixed cost per task.

Engines: serial in this process (``campaign.run_serial``), then a LocalCluster with 1 and
with 2 single-threaded worker processes (``campaign.execute``).  Per run the task measures
the co-simulation's own wall time (``run_wall_s``, the master's loop) and the whole task
(``task_wall_s``: FMU extraction and loading, the run, the summary).  Engine overhead per
run = wall time per run seen by the client x workers - mean task time: scheduling,
serialization of the task and its result, transfer.  Cluster start-up is reported apart.
Then the shipped campaign scenarios/currents.toml runs on 2 workers; its aggregates go
into the report, which is written with the user documentation to docs/campaigns.md.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

import gsfmu.campaign as cp
from gsfmu.cosim.artifacts import ensure_artifacts  # noqa: E402
from gsfmu.model.params import InputLimits  # noqa: E402
from gsfmu.scenario.scenario import load_scenario  # noqa: E402


def workload(tmp: Path, name: str, directions: int, stop: float | None) -> cp.Campaign:
    dirs = ", ".join(repr(360.0 * k / directions) for k in range(directions))
    text = f'name = "{name}"\nscenario = "{ROOT / "scenarios" / "s_manoeuvre.toml"}"\n'
    if stop:
        text += f"stop_time_s = {stop}\n"
    text += f"[grid]\ncurrent.speed_m_s = [0.25]\ncurrent.direction_deg = [{dirs}]\n"
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return cp.load_campaign(path)


def measure(camp, fmus, engine: str, workers: int = 0) -> dict:
    t0 = time.perf_counter()
    if engine == "serial":
        rows = cp.run_serial(camp, fmus)
        info = {"startup_s": 0.0, "wall_s": time.perf_counter() - t0}
        workers = 1
    else:
        rows, info = cp.execute(camp, fmus, workers=workers, progress=False)
    n = len(rows)
    task = float(np.mean([r["task_wall_s"] for r in rows]))
    run = float(np.mean([r["run_wall_s"] for r in rows if r["run_wall_s"] is not None]))
    cpu = float(np.mean([r["task_cpu_s"] for r in rows]))
    per_run = info["wall_s"] / n
    return {"engine": engine, "workers": workers, "runs": n, "wall_s": info["wall_s"],
            "startup_s": info["startup_s"], "runs_per_min": 60.0 * n / info["wall_s"],
            "run_s": run, "task_s": task, "cpu_s": cpu, "load": os.getloadavg()[0], "overhead_s": per_run * workers - task,
            "failed": sum(r["status"] != "ok" for r in rows), "rows": rows}


def criteria_text(camp) -> str:
    """The failure criteria as the campaign file writes them."""
    f = camp.failure
    items = [f"max_position_error_m = {f.max_position_error:g}", f"end_error_m = {f.end_error:g}"]
    if f.max_saturation is not None:
        items.append(f"max_saturation_s = {f.max_saturation:g}")
    return ", ".join(f"`failure.{i}`" for i in items)


def fmt_table(results) -> list[str]:
    lines = ["| workload | engine | runs | wall (s) | runs/min | speed-up vs 1 worker | co-simulation per run (s) "
             "| task per run (s) | task CPU per run (s) | engine overhead per run | overhead / run | load avg after |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for wl, rs in results.items():
        one = next(r for r in rs if r["engine"] == "dask" and r["workers"] == 1)
        for r in rs:
            label = "serial (this process)" if r["engine"] == "serial" else f"LocalCluster, {r['workers']} worker(s)"
            su = f"{one['wall_s'] / r['wall_s']:.2f}x" if r["engine"] == "dask" else "-"
            ov = f"{r['overhead_s'] * 1000:.0f} ms" if r["engine"] == "dask" else "-"
            rel = f"{100 * r['overhead_s'] / r['run_s']:.1f} %" if r["engine"] == "dask" else "-"
            lines.append(f"| {wl} | {label} | {r['runs']} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} | {su} | "
                         f"{r['run_s']:.3f} | {r['task_s']:.3f} | {r['cpu_s']:.3f} | {ov} | {rel} | {r['load']:.1f} |")
    return lines


USER = """\
## Campaign files

A campaign file (TOML) names a base scenario and what it varies; the full schema (every key,
unit, default, allowed range) is the docstring of `src/gsfmu/campaign/__init__.py`.  Example
(`scenarios/currents.toml` is the shipped one):

```toml
name = "robustness"
scenario = "s_manoeuvre.toml"       # base scenario, relative to this file
stop_time_s = 200.0                 # optional: a shorter run drops the later segments
seed = 1                            # numpy default_rng(seed) for [random]
samples = 50                        # random draws per grid point

[master]                            # optional overrides of the scenario's [master]
mode = "variable"

[grid]                              # full factorial (the key written last varies fastest)
current.speed_m_s = [0.1, 0.25, 0.4]
current.direction_deg = [0, 45, 90, 135, 180, 225, 270, 315]

[random]                            # every run draws each quantity, in the order written
plant.Zds = {normal = [1.0, 0.05]}          # relative factors on the PLANT only
plant.Nr = {uniform = [0.8, 1.2]}
plant.mass = {uniform = [0.95, 1.05]}       # W and B together: stays neutrally buoyant
initial.east_offset_m = {normal = [0.0, 1.0]}
initial.heading_offset_deg = {uniform = [-5, 5]}

[failure]                           # the defaults, tied to the vehicle (5.3 m long)
max_position_error_m = 5.3          # lost track: |p - p_R| above one body length at any time
end_error_m = 0.53                  # not back on the path: above a tenth of it at a segment end
# max_saturation_s = 20.0           # optional: also fail a run this long at an actuator limit
```

Varied quantities: `current.speed_m_s`, `current.direction_deg`, `current.w_body_m_s`
(replace the scenario's current); `initial.north_offset_m`, `initial.east_offset_m`,
`initial.down_offset_m`, `initial.heading_offset_deg` (added to the initial state);
`master.step_s`, `master.rtol`; `plant.NAME`, a relative factor (> 0) on a hydrodynamic
coefficient of `gsfmu.model.params` (`Zds`, `Nr`, `Yv`, ...), on `mass` (weight and buoyancy
together), `buoyancy` (B alone: a heavy or light vehicle) or `Ix`, `Iy`, `Iz`.  The factors
reach the plant FMU through its `perturbation` parameter (JSON, e.g. `{"Zds": 1.1}`); the
controller keeps its nominal design model and gains.

A file that breaks the schema stops the command with exit status 2 and a message naming the
file, the key (e.g. `random.plant.Zds`), the value and what is allowed.

## The command

```sh
gsfmu campaign scenarios/currents.toml                       # LocalCluster, up to 2 worker processes
gsfmu campaign FILE -o results/robustness --workers 4        # more local worker processes
gsfmu campaign FILE --scheduler tcp://scheduler.example:8786          # a running Dask cluster
```

It designs/builds the gain table and FMUs when stale (like `gsfmu run`), samples the runs in
the client (`default_rng(seed)`), submits one Dask task per run (at most one in flight per
worker thread, topped up as runs finish and workers join) and shows a progress bar.
Each task co-simulates one run with the fmpy master in its worker process and returns its
summary.  Workers run one task at a time (`threads_per_worker=1`; pythonfmu FMUs share one
Python interpreter per process, so two runs' FMUs never run in one process at once; a lock
in the task enforces it even on a worker started with more threads).  A worker process
that dies (killed, out of memory) loses nothing: the scheduler reruns its run on the other
workers and the nanny restarts it; since no run waits queued on a worker, a run that crashes
its worker every time is the only one blamed (Dask's KilledWorker after its allowed
failures, then one fresh resubmission) and becomes a failed row.

A run fails, with its cause and reason in the table, when it loses track (|p - p_R| above
`failure.max_position_error_m`, default one body length of the NPS AUV, 5.3 m, at any time) or
is not back on the path at a segment end (above `failure.end_error_m`, default a tenth of the
body length, 0.53 m), on non-finite values, or on an FMU error (the master's message: time,
FMU, call, status and what the FMU logged); the campaign goes on.  Saturation (a command at
its actuator limit, `gsfmu.model.params.InputLimits`) is a warning: the `warning` column names every
command that reached a limit, which limit, from when and for how long (its longest stay);
with `failure.max_saturation_s` set, a longer uninterrupted stay also fails the run.  An
unknown quantity name (`plant.Mq`) is an error that lists the valid names and suggests the
closest (`Muq`).

Exit status, after all the results are written: 0 when every run was carried out, whether or
not it met the failure criteria (the runs that did not are the campaign's findings, in
`runs.csv` and `campaign.json`); 1 when a run could not be carried out (cause `fmu_error`,
`run_error` or `task_error`: the results are incomplete; `run_errors` in `campaign.json`);
with `--check`, 3 when a run failed the criteria.  Before any run starts, a fixed step that
`gsfmu run` would refuse (above the gain table's smallest h_max, the controller's max_step, or
more steps than a run may take) stops the command with status 2, naming the key
(`master.step_s`, `grid.master.step_s`, `random.master.step_s`) and the value.

Output folder (default `results/<campaign name>`):

- `runs.csv`: one row per run: `index`, the varied inputs (in the file's units), `status`
  (`ok`/`failed`), `cause` (the failed criteria: `max_position_error`, `end_error`,
  `saturation`, `non_finite`, `fmu_error`, `run_error`, `task_error`), `reason`, `warning`, `t_reached_s`, `max_position_error_m` and its time,
  `rms_position_error_m`, `end_error_max_m` and `end_error_segK_m` (|p - p_R| at the end of
  each segment), `final_position_error_m`, `max_saturation_s` and `saturated_input`, step
  counts, `run_wall_s` (the co-simulation), `task_wall_s` (the whole task), `worker_pid`.
- `campaign.json`: the campaign's settings and failure criteria, counts (runs, ok, failed,
  completed, warnings, `run_errors`: runs not carried out), the failures with causes and reasons and their count per cause,
  percentiles (p50/p90/p95/p99, min, mean, max) of the max, RMS and end-of-segment errors and
  of the longest saturation over the runs that reached the stop time, the 5 worst runs, the
  engine (scheduler, workers, wall time, runs per minute).
- `figures/error_distributions.png` (histograms, end-of-segment errors per segment),
  `figures/error_vs_current.png` (only for a campaign that varies the current: max and
  end-of-segment errors against current direction and speed, failed runs ringed and
  labelled with their cause), `figures/worst_trajectories.png` (the 3 worst runs: path and
  error in time).
- `report.html`: one self-contained page (works offline; `gsfmu report DIR` rebuilds it from
  `runs.csv` and `campaign.json`): what was varied, the failure criteria, percentiles, the
  failures by cause, each varied quantity against the max error, the largest end-of-segment
  error and the longest saturation (the most influential first, by Spearman rank
  correlation; failed runs marked by cause), the distributions and the run table (click a
  header to sort).

## A real cluster

Every machine needs the project installed in the same way and the FMUs at the same path
(the client sends absolute FMU paths; a shared file system or the same checkout everywhere):

```sh
# on every machine (same Python, same path)
git clone ... /opt/gsfmu && cd /opt/gsfmu && python -m venv .venv && .venv/bin/pip install -e .
.venv/bin/gsfmu build -o fmus             # or copy fmus/ to the same path
# scheduler machine
.venv/bin/dask scheduler                  # prints tcp://scheduler.example:8786
# each worker machine: one single-threaded worker process per core
.venv/bin/dask worker tcp://scheduler.example:8786 --nworkers 8 --nthreads 1
# client
.venv/bin/gsfmu campaign scenarios/currents.toml --scheduler tcp://scheduler.example:8786 --fmus /opt/gsfmu/fmus
```

Workers started with `--nthreads` > 1 get a warning: they still run one co-simulation at a
time per process.  Results are identical (bitwise on the summary figures) whatever the
number of workers and machines of the same platform: each run is deterministic given its
inputs, and sampling happens once, in the client.
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="8 full runs instead of 16")
    ap.add_argument("--fmus", default=str(ROOT / "fmus"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "campaigns.md"))
    args = ap.parse_args(argv)
    fmus = ensure_artifacts(load_scenario(ROOT / "scenarios" / "s_manoeuvre.toml"), args.fmus).fmus
    t_all = time.perf_counter()
    load0 = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        loads = {"full (200 s S-manoeuvre)": workload(d, "full", 8 if args.quick else 16, None),
                 "tiny (5 s)": workload(d, "tiny", 32, 5.0)}
        for wl, camp in loads.items():
            rs = []
            for engine, w in (("serial", 0), ("dask", 1), ("dask", 2)):
                r = measure(camp, fmus, engine, w)
                print(f"{wl:26s} {engine:6s} {w} worker(s): {r['runs']} runs in {r['wall_s']:.1f} s "
                      f"({r['runs_per_min']:.1f}/min), run {r['run_s']:.3f} s, task {r['task_s']:.3f} s, "
                      f"cpu {r['cpu_s']:.3f} s, overhead {r['overhead_s'] * 1000:.0f} ms, load {r['load']:.1f}", file=sys.stderr)
                rs.append(r)
            results[wl] = rs
        # Identity across engines (bitwise on the summary figures).
        for wl, rs in results.items():
            keys = list(cp.SUMMARY_KEYS)
            same = all(repr(a[k]) == repr(b[k]) for r in rs[1:] for a, b in zip(rs[0]["rows"], r["rows"]) for k in keys)
            results[wl][0]["identical"] = same
    camp = cp.load_campaign(ROOT / "scenarios" / "currents.toml")
    rows, engine = cp.execute(camp, fmus, workers=2, progress=False)
    agg = cp.aggregate(camp, rows, engine)
    total = time.perf_counter() - t_all
    load1 = os.getloadavg()

    full = results["full (200 s S-manoeuvre)"]
    one, two = full[1], full[2]
    tiny = results["tiny (5 s)"]
    lines = ["# Robustness campaigns on Dask", "",
             "Generated by `python benchmarks/campaign.py" + (" --quick" if args.quick else "") + "` "
             f"({platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, dask "
             f"{__import__('dask').__version__}; load average {load0[0]:.1f} before, {load1[0]:.1f} after: the "
             "machine is shared, so the numbers are indicative).", "",
             "## Throughput and engine overhead", ""]
    lines += fmt_table(results)
    lines += ["",
              f"Scaling on the full runs: 2 workers give **{one['wall_s'] / two['wall_s']:.2f}x** the throughput of "
              f"1 worker ({one['runs_per_min']:.1f} -> {two['runs_per_min']:.1f} runs/min; ideal 2x on 2 cores).  "
              f"Engine overhead per run (client wall per run x workers - the task's own time; scheduling, "
              f"serialization, transfer of the task and its result with a {cp.TRAJECTORY_POINTS}-point "
              f"trajectory): {one['overhead_s'] * 1000:.0f} ms with 1 worker against a co-simulation of "
              f"{one['run_s']:.2f} s ({100 * one['overhead_s'] / one['run_s']:.1f} %); on the 5 s runs "
              f"{tiny[1]['overhead_s'] * 1000:.0f} ms against {tiny[1]['run_s'] * 1000:.0f} ms (the overhead includes "
              "each worker's one-time imports of gsfmu, fmpy and numpy when it unpickles its first task, about 1 s "
              "amortized over the runs, so the 32-run tiny workload is the closer measure of the per-task cost).  "
              "The task's own "
              f"cost beyond the co-simulation (extracting and loading the three FMUs, the summary) is "
              f"{(one['task_s'] - one['run_s']) * 1000:.0f} ms per run.  Starting the LocalCluster: "
              f"{one['startup_s']:.1f} s (1 worker), {two['startup_s']:.1f} s (2 workers), once per campaign; "
              "the first task of each worker also pays its imports.",
              "",
              f"The task's CPU time (its thread's, immune to other load) is {full[0]['cpu_s']:.2f} s serial, "
              f"{one['cpu_s']:.2f} s on 1 worker and {two['cpu_s']:.2f} s on 2 workers per full run: the work per "
              "run does not change with the engine, so wall times above it, and a speed-up below 2x, are time spent "
              "waiting for a core (the client and scheduler process, and other processes on this shared machine: "
              "see the load average).  On a machine with more idle cores than workers the throughput is "
              "about workers / (task wall time + overhead).",
              "",
              "Summary figures identical (bitwise) across serial, 1 and 2 workers: "
              + ", ".join(f"{wl}: {'yes' if rs[0]['identical'] else 'NO'}" for wl, rs in results.items()) + ".",
              "", "## The shipped campaign: scenarios/currents.toml", "",
              "The S-manoeuvre in a 0.25 m/s current flowing to 0, 45, ..., 315 deg (2 workers, "
              f"{engine['wall_s']:.1f} s, {agg['engine']['runs_per_minute']:.1f} runs/min), under the file's "
              f"failure criteria ({criteria_text(camp)}): **{agg['ok']} ok, {agg['failed']} failed** "
              f"({agg['completed']} of {agg['runs']} runs reached the stop time; failures by cause: "
              + (", ".join(f"{k} {v}" for k, v in agg["failures_by_cause"].items()) or "none") + ").  "
              f"`gsfmu campaign scenarios/currents.toml` writes the same table to runs.csv and exits with "
              f"status {1 if agg['run_errors'] else 0} ({agg['run_errors']} runs could not be carried out; "
              "`--check` makes runs that fail the criteria exit with status 3).", ""]
    lines += ["| direction (deg) | status | cause | max error (m) | at t (s) | largest end-of-segment error (m) | "
              "longest saturation (s) | reason |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        reason = (r["reason"] or "-").replace("|", "\\|")           # a | inside a table cell is written \|
        lines.append(f"| {r['current.direction_deg']:g} | {r['status']} | {r['cause'] or '-'} | "
                     f"{r['max_position_error_m']:.3f} | {r['max_position_error_time_s']:.1f} | "
                     f"{r['end_error_max_m']:.3f} | {r['max_saturation_s']:.1f} ({r['saturated_input']}) | "
                     f"{reason} |")
    sat = [r["max_saturation_s"] for r in rows if r["saturated_input"] == "n"]
    lines += ["", f"{agg['warnings']} of the {agg['runs']} runs have a saturation warning; in {len(sat)} the "
              f"propeller stays at its {InputLimits().n_max:g} rpm limit for {min(sat, default=0):.1f} to "
              f"{max(sat, default=0):.1f} s (the longest stay at a limit, column `max_saturation_s`, from the "
              "turns on; the rudder and planes also reach their limits there, column `warning`): the controller, "
              "designed without the current, is at the vehicle's limits in the turns, and the error built up there "
              "is not gone when a turn ends."]
    if agg["failed"] and not agg["run_errors"] and agg["completed"] == agg["runs"]:
        lines[-1] += ("  Every failure is the outcome of a finished run under the criteria: every run reached the "
                      "stop time, none failed on an FMU error.")
    e = agg["errors_over_completed_runs"]
    lines += ["", f"| over the {agg['completed']} runs (m) | p50 | p90 | p95 | max |", "|---|---|---|---|---|"]
    for label, key in (("max abs(p - p_R)", "max_position_error_m"), ("RMS", "rms_position_error_m"),
                       ("largest end-of-segment error", "end_error_max_m")):
        s = e[key]
        lines.append(f"| {label} | {s['p50']:.3f} | {s['p90']:.3f} | {s['p95']:.3f} | {s['max']:.3f} |")
    lines += ["", "End-of-segment error per segment, p50 / max (m): "
              + "; ".join(f"{k}: {s['p50']:.3f} / {s['max']:.3f}" for k, s in enumerate(e["end_error_by_segment_m"])),
              "", f"Benchmark wall time: {total:.0f} s.", "", USER]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    json.dump({wl: [{k: v for k, v in r.items() if k != "rows"} for r in rs] for wl, rs in results.items()},
              sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
