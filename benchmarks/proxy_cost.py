"""Cost of proxy mode: the same FMI calls on the plant FMU in a Python host that runs it
in-process (this venv: numpy present) and in one without numpy (a bare venv of the same
CPython: proxy mode, one server process per instance).

    python benchmarks/proxy_cost.py [--fmus DIR] [--rounds N]

Without --fmus the three FMUs are built first (paper grid, a few minutes).  Both hosts drive
the shim with ctypes (tests/support/hosts/ctypes_loop.py's Fmu class), alternating rounds so that the
shared machine's load hits both alike; prints a markdown table of medians.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "support" / "hosts"))

CASES = ("first instantiate (s)", "doStep 10 ms", "setReal + getReal (1 + 1)", "getReal of 12",
         "a plant step: setReal 5 + doStep + getReal 12")


def measure(unzipped: str, n: int) -> dict:
    """One round, in this process: {case: seconds per call (the first: per instantiation)}."""
    import ctypes as C

    from ctypes_loop import Fmu
    md = (Path(unzipped) / "modelDescription.xml").read_text()
    guid = md.split('guid="')[1].split('"')[0]
    vr = {}
    for part in md.split("<ScalarVariable")[1:]:
        vr[part.split('name="')[1].split('"')[0]] = int(part.split('valueReference="')[1].split('"')[0])
    t0 = time.perf_counter()
    s = Fmu("plant", unzipped, "AuvPlant", guid)
    s.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
    s.call("fmi2EnterInitializationMode")
    s.call("fmi2ExitInitializationMode")
    out = {CASES[0]: time.perf_counter() - t0}
    states = [vr[f"nu.{a}"] for a in "uvwpqr"] + [vr[f"p.{a}"] for a in "xyz"] + \
             [vr[f"lambda.{a}"] for a in ("phi", "theta", "psi")]
    cmds = [vr[f"cmd.{c}"] for c in ("delta_d", "delta_b", "delta_s", "delta_r", "n")]
    sv, cv = (C.c_uint * 12)(*states), (C.c_uint * 5)(*cmds)
    vals12, vals5 = (C.c_double * 12)(), (C.c_double * 5)(0.0, 0.0, 0.0, 0.01, 1500.0)
    one, x = (C.c_uint * 1)(cmds[-1]), (C.c_double * 1)(1500.0)
    t = [0.0]

    def step():
        s.call("fmi2DoStep", t[0], 0.01, 0)
        t[0] += 0.01

    def set_get():
        s.call("fmi2SetReal", one, 1, x)
        s.call("fmi2GetReal", one, 1, x)

    def plant_step():
        s.call("fmi2SetReal", cv, 5, vals5)
        step()
        s.call("fmi2GetReal", sv, 12, vals12)

    for name, fn in zip(CASES[1:], (step, set_get, lambda: s.call("fmi2GetReal", sv, 12, vals12), plant_step)):
        w = time.perf_counter()
        for _ in range(n):
            fn()
        out[name] = (time.perf_counter() - w) / n
    s.lib.fmi2FreeInstance(s.c)
    return out


def compare(plant_fmu: Path, rounds: int, calls: int) -> dict:
    """{host: {case: median seconds}} of the two hosts, alternating rounds."""
    from support.python_hosts import host_python
    hosts = {"in-process (host with numpy)": sys.executable,
             "proxy (host without numpy)": str(host_python(sys.version_info.minor, ()))}
    results = {h: [] for h in hosts}
    with tempfile.TemporaryDirectory(prefix="gsfmu_proxy_cost_") as tmp:
        unzipped = Path(tmp) / "AuvPlant"
        with zipfile.ZipFile(plant_fmu) as zf:
            zf.extractall(unzipped)
        for _ in range(rounds):
            for h, python in hosts.items():
                r = subprocess.run([python, __file__, "--measure", str(unzipped), "--calls", str(calls)],
                                   capture_output=True, text=True, check=True, env={"PATH": "/usr/bin:/bin"})
                results[h].append(json.loads(r.stdout.splitlines()[-1]))
    return {h: {c: statistics.median(r[c] for r in results[h]) for c in CASES} for h in hosts}


def table(medians: dict) -> list[str]:
    """The markdown table of :func:`compare`'s medians."""
    names = list(medians)
    lines = [f"| call (AuvPlant, through ctypes) | {' | '.join(names)} | proxy - in-process |",
             "|---|" + "---|" * (len(names) + 1)]
    for case in CASES:
        med = [medians[h][case] for h in names]
        scale, unit, fmt = (1.0, "s", ".2f") if case == CASES[0] else (1e6, "us", ".1f")
        cells = [f"{m * scale:{fmt}} {unit}" for m in med]
        lines.append(f"| {case} | {' | '.join(cells)} | {(med[1] - med[0]) * scale:{fmt}} {unit} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, help="a folder with AuvPlant.fmu (default: build the FMUs)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--calls", type=int, default=2000, help="calls per case and round")
    ap.add_argument("--measure", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args.measure, args.calls)))
        return 0
    with tempfile.TemporaryDirectory(prefix="gsfmu_proxy_fmus_") as tmp:
        fmus = args.fmus
        if fmus is None:
            import math

            from gsfmu.control.design import design_table
            from gsfmu.fmu.build.build import build_all
            table_file = design_table([2.0], [math.radians(v) for v in (-4.6, 0.0, 4.6)],
                                      [math.radians(v) for v in (0.0, 19.5)], workers=2).save(Path(tmp) / "t.json")
            fmus = Path(tmp)
            build_all(fmus, table_file)
        print("\n".join(table(compare(fmus / "AuvPlant.fmu", args.rounds, args.calls))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
