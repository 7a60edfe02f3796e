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

from gsfmu.linearize import error_linearization
from gsfmu.trim import trim_helix
from gsfmu.vehicle import Vehicle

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
    """Gain-table design time (targets: 6 points <= 10 s, 45 points <= 60 s) and the cost of
    one discrete controller step, interpolation included (target <= 50 us)."""
    from gsfmu.cli import GRIDS
    from gsfmu.controller import DiscreteController, Reference
    from gsfmu.schedule import GainSchedule
    from gsfmu.synthesis import design_table

    def grid(name):
        S, Y, G = GRIDS[name]
        return list(S), [math.radians(v) for v in Y], [math.radians(v) for v in G]

    rows = []
    t0 = time.perf_counter()
    table = design_table(*grid("paper"), workers=1)
    t6_1 = time.perf_counter() - t0
    per_point = [p["solve_time"] for p in table.points]
    t0 = time.perf_counter()
    design_table(*grid("paper"), workers=2)
    t6_2 = time.perf_counter() - t0
    rows.append(f"| paper (6 points) | 1 | {t6_1:.1f} | {t6_1 / 6:.1f} |")
    rows.append(f"| paper (6 points) | 2 | {t6_2:.1f} | {t6_2 / 6:.1f} |")
    if not quick:
        t0 = time.perf_counter()
        design_table(*grid("wide"), workers=2)
        t45 = time.perf_counter() - t0
        rows.append(f"| wide (45 points) | 2 | {t45:.1f} | {t45 / 45:.1f} |")

    tr = trim_helix(2.0, math.radians(4.6), math.radians(19.5))
    ctl = DiscreteController(GainSchedule(table), u0=tr.inputs)
    nu, p, lam = tr.nu, np.array([0.1, -0.2, 0.05]), np.array([0.01, tr.theta, 0.3])
    ref = Reference(p=np.zeros(3), psi=0.3, yaw_rate=tr.eta.yaw_rate)
    clock = iter(np.arange(1, 10 ** 6) * 0.01)
    ctl.step(0.0, nu, p, lam, ref)
    n = 5000
    t_step = _median_time(lambda: [ctl.step(next(clock), nu, p, lam, ref) for _ in range(n)], 5) / n
    sch = GainSchedule(table)
    t_interp = _median_time(lambda: [sch.gains((2.0, 0.04, 0.17)) for _ in range(n)], 5) / n
    return [
        "## Gain-table design (LMIs, cvxpy + Clarabel) and the controller law",
        "",
        "Targets: 6 points <= 10 s, 45 points <= 60 s; one controller step <= 50 us.",
        "",
        "| grid | worker processes | wall time (s) | per point (s) |",
        "|---|---|---|---|",
        *rows,
        "",
        f"Clarabel time per point (two LMI stages): {min(per_point):.1f}-{max(per_point):.1f} s. "
        "The time is inside Clarabel: each interior-point iteration factors the full KKT system, "
        "whose PSD-cone blocks (H-infinity LMI 39 x 39, sector and disk LMIs 34 x 34) are dense, "
        "about 0.2 s per iteration and ~30 iterations per stage on this machine; cvxpy compilation "
        "takes ~0.05 s. The design-time targets are **not met**.",
        "",
        f"`DiscreteController.step` (measurement-scheduled, interpolation included): "
        f"**{1e6 * t_step:.1f} us**; `GainSchedule.gains` alone {1e6 * t_interp:.1f} us.",
        "",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a subset, in well under 2 minutes")
    ap.add_argument("-o", "--output", type=Path, default=DOCS)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    lines = [
        "# Benchmarks",
        "",
        f"Generated by `python benchmarks/run.py{' --quick' if args.quick else ''}` on "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; Python {platform.python_version()}, "
        f"numpy {np.__version__}, {platform.machine()}, {platform.processor() or 'cpu'}.",
        "",
    ]
    lines += bench_core(args.quick)
    lines += bench_design(args.quick)
    lines.append(f"Total benchmark wall time: {time.perf_counter() - t0:.1f} s.")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
