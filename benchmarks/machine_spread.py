"""How far a design on another machine lies from the shipped reference (docs/design.md,
"Reference gain tables").

Another machine's arithmetic is emulated by designing with every vehicle coefficient
perturbed by 1e-12 relative (seeded; the BLAS configuration is left as the machine sets it),
and the simulation's own arithmetic by the reference's gains perturbed by 1e-13.  For each
table: the largest relative gain and h_max difference from the reference, and the
S-manoeuvre through the FMUs in ``--fmus`` (the controller reads the table from its
``gain_table`` parameter).  Run: ``python benchmarks/machine_spread.py [--grid paper]
[--seeds 0,1] [--scenario scenarios/s_manoeuvre.toml]`` (a design of the default grid takes
about 2 minutes on 2 cores).
"""
from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from gsfmu.cosim.run import run
from gsfmu.control.design import GRIDS, design_table
from gsfmu.control.reference_tables import compare_tables, reference_table
from gsfmu.control.schedule import GainTable
from gsfmu.cosim.artifacts import ensure_artifacts
from gsfmu.model.params import PERTURBABLE, perturbed_params
from gsfmu.model.vehicle import Vehicle
from gsfmu.scenario.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def perturbed_design(grid: str, seed: int) -> GainTable:
    """The grid designed with the vehicle data perturbed by 1e-12 (``seed``)."""
    rng = np.random.default_rng(seed)
    vehicle = Vehicle(perturbed_params({n: 1.0 + 1e-12 * rng.standard_normal() for n in PERTURBABLE}))
    speeds, yaw_rates, gammas = GRIDS[grid]
    return design_table(list(speeds), [math.radians(v) for v in yaw_rates], [math.radians(v) for v in gammas],
                        vehicle=vehicle, workers=2)


def gains_perturbed(table: GainTable, seed: int, rel: float = 1e-13) -> GainTable:
    """The same table with every gain multiplied by 1 + rel * N(0, 1)."""
    rng = np.random.default_rng(seed)
    return GainTable(table.speeds, table.yaw_rates, table.gammas, table.K * (1 + rel * rng.standard_normal(table.K.shape)),
                     table.points, table.spec, table.meta, table.actuators)


def segment_ends(scenario, fmus, table_file) -> tuple[list[float], float]:
    """The S-manoeuvre's |p - p_R| at each segment end and its peak, m."""
    res = run(scenario, fmus, progress=False, overrides={"controller": {"gain_table": str(table_file)}})
    rec, setup = res.recorder, res.setup
    p = rec.array()[:, [rec.variables.index(("plant", f"p.{a}")) for a in "xyz"]]
    t = np.array(rec.t)
    err = np.array([np.linalg.norm(p[k] - setup.reference(tk).p) for k, tk in enumerate(t)])
    ends = [float(err[np.argmin(np.abs(t - s1))]) for s1 in [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]]
    return ends, float(err.max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", default="paper", choices=["paper", "envelope"])
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "s_manoeuvre.toml")
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus")
    args = ap.parse_args(argv)
    scenario = load_scenario(args.scenario)
    fmus = ensure_artifacts(scenario, args.fmus).fmus
    ref = reference_table(args.grid)
    tables = [("reference", ref), ("gains x (1 + 1e-13 N)", gains_perturbed(ref, 10))]
    tables += [(f"data x (1 + 1e-12 N), seed {s}", perturbed_design(args.grid, int(s))) for s in args.seeds.split(",")]
    print(f"| {args.grid} | max relative gain difference | h_max | segment ends (cm) | peak (m) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for label, table in tables:
            cmp = compare_tables(table, ref)
            ends, peak = segment_ends(scenario, fmus, table.save(Path(tmp) / "table.json"))
            print(f"| {label} | {cmp['max_rel_gain_difference']:.3g} | {cmp['max_rel_h_max_difference']:.3g} | "
                  f"{' / '.join(f'{100 * e:.2f}' for e in ends)} | {peak:.4f} |"
                  + ("" if not any(cmp["checks"].values()) else f" checks: {cmp['checks']}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
