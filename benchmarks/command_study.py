"""Command quality on the two S-manoeuvres against the design (docs/design.md, "Commands and the scheduling envelope").

For a design (DesignSpec overrides on the command line, a grid of gsfmu.control.design.GRIDS or
given axes) it designs the gain table (cached in --cache by its spec and grid), then runs the
in-process sampled loop (closed_loop.simulate_discrete, fixed 10 ms, linear input
extrapolation, as benchmarks/tracking_study.py) on scenarios/s_manoeuvre.toml and
scenarios/s_manoeuvre_ramped.toml and prints, per scenario, the criteria of
:func:`gsfmu.results.command_quality.command_quality`: the end errors of the 40 s and 20 s
segments, the max error, the share of the run with any command at a limit, the lowest
propeller command, the largest reversal within 1 s (share of the command's range) and the
share of the run scheduled outside the grid.

    PYTHONPATH=src python benchmarks/command_study.py [--grid wide] [--set W3=2,1,2,5,8 kappa_K=...]
    PYTHONPATH=src python benchmarks/command_study.py --table fmus/gain_table.json
    PYTHONPATH=src python benchmarks/command_study.py --fmus fmus      # through the FMUs

The FMU runs of the same criteria are tests/cosim/test_commands.py (``gsfmu run``'s master).
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.cosim.run import run
from gsfmu.cosim.wiring import STATE_NAMES, prepare
from gsfmu.control.closed_loop import simulate_discrete
from gsfmu.control.controller import DiscreteController
from gsfmu.control.design import GRIDS
from gsfmu.control.schedule import GainSchedule, GainTable
from gsfmu.control.spec import DesignSpec
from gsfmu.model.vehicle import Vehicle
from gsfmu.results.command_quality import command_quality, run_quality
from gsfmu.scenario.scenario import load_scenario

H = 0.01
SCENARIOS = ("scenarios/s_manoeuvre.toml", "scenarios/s_manoeuvre_ramped.toml")


def parse_set(items) -> dict:
    out = {}
    for it in items or ():
        k, v = it.split("=", 1)
        vals = [float(a) for a in v.split(",")]
        out[k] = tuple(vals) if "," in v else vals[0]
    return out


def design(spec: DesignSpec, grid, cache: Path, workers: int) -> tuple[GainTable, float]:
    from gsfmu.control.design import design_table
    key = hashlib.sha1(json.dumps([spec.to_dict(), grid], sort_keys=True).encode()).hexdigest()[:12]
    path = cache / f"table_{key}.json"
    if path.exists():
        t = GainTable.load(path)
        return t, t.meta["design_time_s"]
    speeds, yrs, gs = grid
    t = design_table(speeds, [math.radians(a) for a in yrs], [math.radians(a) for a in gs], spec, workers=workers)
    cache.mkdir(parents=True, exist_ok=True)
    t.save(path)
    return t, t.meta["design_time_s"]


def simulate(scenario_path: str, table: GainTable) -> dict:
    sc = load_scenario(scenario_path)
    setup = prepare(sc)
    ref = setup.reference
    x0 = np.array([setup.plant[f"initial.{n}"] for n in STATE_NAMES])
    u0 = [setup.controller[f"u0.{n}"] for n in INPUT_NAMES]
    ctl = DiscreteController(GainSchedule(table), u0=u0, schedule_on=sc.controller.schedule_on,
                             anti_windup=sc.controller.anti_windup)
    etas = []
    real_step = ctl.step

    def step(t, nu, p, lam, r):
        u = real_step(t, nu, p, lam, r)
        etas.append(ctl.eta_k)
        return u
    ctl.step = step
    t, x, u = simulate_discrete(Vehicle(), ctl, ref, x0, sc.stop_time, H, max_substep=0.01, extrapolation=1)
    pr = np.array([ref(tk).p for tk in t])
    e = np.linalg.norm(x[:, 6:9] - pr, axis=1)
    ends = [s.t_start for s in sc.segments[1:]] + [sc.stop_time]
    return command_quality(t, u, e, np.array(etas), table.bounds(), ends)


def fmu_run(scenario_path: str, fmu_dir: str) -> dict:
    """The same criteria through the FMUs in ``fmu_dir`` with the scenario's own master
    (what ``gsfmu run SCENARIO --fmus DIR`` runs), against the table embedded there."""
    sc = load_scenario(scenario_path)
    fmus = {p.stem: p for p in Path(fmu_dir).glob("*.fmu")}
    result = run(sc, fmus, progress=False)
    if result.error is not None:
        raise RuntimeError(str(result.error))
    table = GainTable.load(Path(fmu_dir) / "gain_table.json")
    return run_quality(result, table.bounds())


def fmt(q: dict) -> str:
    ends = "/".join(f"{100 * a:.1f}" for a in q["end_errors"])
    return (f"ends {ends} cm | 40s {100 * q['worst_end_40']:.2f} 20s {100 * q['worst_end_20']:.2f} cm | "
            f"max {q['max_error']:.2f} m | sat {100 * q['saturated_share']:.1f} % | "
            f"min n {q['min_rpm']:.0f} | rev {q['worst_reversal']:.2f} ({q['worst_reversal_command']}) | "
            f"out {100 * q['outside_share']:.1f} % ({100 * q['outside_share_margin']:.1f} % by >0.5)")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", default="paper", help="a name in gsfmu.control.design.GRIDS")
    ap.add_argument("--yaw-rates", type=float, nargs="*", help="deg/s, replaces the grid's")
    ap.add_argument("--gammas", type=float, nargs="*", help="deg, replaces the grid's")
    ap.add_argument("--set", nargs="*", help="DesignSpec overrides, name=value or name=a,b,c")
    ap.add_argument("--table", help="an existing gain table instead of a design")
    ap.add_argument("--cache", default="/tmp/command_study")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--label", default="")
    ap.add_argument("--fmus", help="instead: through the FMUs in this folder (gsfmu build -o DIR --gain-table "
                    "DIR/gain_table.json), each scenario's own variable-step master")
    a = ap.parse_args(argv)
    if a.fmus:
        for s in SCENARIOS:
            q = fmu_run(s, a.fmus)
            print(f"  {Path(s).stem:20s} FMUs: {fmt(q)} | doStep {q['dostep_calls']}", flush=True)
        return 0
    if a.table:
        table, dt = GainTable.load(a.table), float("nan")
    else:
        sp, yr, gm = GRIDS[a.grid]
        grid = [list(sp), list(a.yaw_rates or yr), list(a.gammas or gm)]
        spec = dataclasses.replace(DesignSpec(), **parse_set(a.set))
        t0 = time.time()
        try:
            table, dt = design(spec, grid, Path(a.cache), a.workers)
        except Exception as exc:          # an infeasible design is a result too
            print(f"{a.label} {a.set}: design failed: {exc}")
            return 1
        print(f"# {a.label} {a.set} grid {grid}: design {dt:.1f} s ({time.time() - t0:.1f} s wall)", flush=True)
    for s in SCENARIOS:
        q = simulate(s, table)
        print(f"  {Path(s).stem:20s} {fmt(q)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
