"""Per-call cost of today's FMUs against those of an earlier revision, measured in one process.

    python benchmarks/fmu_calls_vs_revision.py [REVISION]      (default 152baca)

Builds the three FMUs of REVISION (a temporary git worktree, imported from its ``src``
with this venv's packages) and of the working tree, then times the same calls on both,
alternating rounds so that the machine's load hits both alike, and prints a markdown table
of medians and ratios.  The machines here are shared: only the ratios are meaningful.
"""
from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILD = ("import sys, math\ntry:\n    from gsfmu.control.design import design_table\nexcept ImportError:   # revisions before gsfmu.control.design\n"
         "    from gsfmu.control.synthesis import design_table\nfrom gsfmu.fmu.build.build import build_all; "
         "t = design_table([2.0], [math.radians(v) for v in (-4.6, 0.0, 4.6)], "
         "[math.radians(v) for v in (0.0, 19.5)], workers=2).save(sys.argv[1] + '/gain_table.json'); "
         "build_all(sys.argv[1], t)")
STATE = [f"nu.{a}" for a in "uvwpqr"] + [f"p.{a}" for a in "xyz"] + [f"lambda.{a}" for a in ("phi", "theta", "psi")]
REF = [f"ref.p.{a}" for a in "xyz"] + ["ref.psi", "ref.yaw_rate", "ref.yaw_integral", "ref.eta.speed",
                                      "ref.eta.yaw_rate", "ref.eta.gamma"]
CMD = [f"cmd.{n}" for n in ("delta_d", "delta_b", "delta_s", "delta_r", "n")]


def build(src: Path, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-c", BUILD, str(out)], check=True, env={"PYTHONPATH": str(src),
                                                                            "PATH": "/usr/bin:/bin"})
    return {n: out / f"{n}.fmu" for n in ("AuvPlant", "GainScheduledController")}


def slave(fmu: Path, name: str, params=()):
    """The fmpy instance of ``fmu`` started as the master starts it (:class:`gsfmu.master.Slave`),
    and its value references by name; the timed calls go to fmpy directly."""
    from gsfmu.master.slave import Slave
    s = Slave(name, fmu, dict(params))
    s.instantiate()
    return s.fmu, {n: v.valueReference for n, v in s.vars.items()}


def calls(fmus: dict, tag: str) -> dict:
    """{call name: function doing it once} on fresh instances of ``fmus``."""
    plant, pv = slave(fmus["AuvPlant"], f"plant_{tag}", [("initial.nu.u", 2.0), ("cmd.n", 1591.5)])
    ctl, cv = slave(fmus["GainScheduledController"], f"ctl_{tag}", [("u0.n", 1591.5)])
    h, clock = 0.01, {"p": 0, "c": 0}
    c_in, c_out = [cv[k] for k in STATE + REF], [cv[k] for k in CMD]
    p_in, p_out = [pv[k] for k in CMD], [pv[k] for k in STATE]
    values = [0.1] * len(c_in)

    def plant_step():
        plant.doStep(clock["p"] * h, h)
        clock["p"] += 1

    def ctl_step():
        ctl.doStep(clock["c"] * h, h)
        clock["c"] += 1

    def exchange():
        ctl.setReal(c_in, values)
        plant.setReal(p_in, ctl.getReal(c_out))
        plant.getReal(p_out)
    return {"AuvPlant doStep (10 ms)": plant_step, "GainScheduledController doStep": ctl_step,
            "set + get of the exchanged variables": exchange}


def main(argv) -> int:
    rev = argv[0] if argv else "152baca"
    with tempfile.TemporaryDirectory(prefix="gsfmu_rev_") as tmp:
        tmp = Path(tmp)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", "--detach", str(tmp / "old"), rev],
                       check=True)
        try:
            t0 = time.perf_counter()
            old = calls(build(tmp / "old" / "src", tmp / "fmus_old"), "old")
            t_old = time.perf_counter() - t0
            t0 = time.perf_counter()
            new = calls(build(ROOT / "src", tmp / "fmus_new"), "new")
            t_new = time.perf_counter() - t0
            n, rounds = 2000, 7
            samples = {k: ([], []) for k in old}
            for _ in range(rounds):
                for k in old:
                    for side, fns in ((0, old), (1, new)):
                        t0 = time.perf_counter()
                        for _ in range(n):
                            fns[k]()
                        samples[k][side].append((time.perf_counter() - t0) / n)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "old")], check=False)
    print(f"| call | {rev} (us) | working tree (us) | ratio |\n|---|---|---|---|")
    for k, (a, b) in samples.items():
        ma, mb = statistics.median(a), statistics.median(b)
        print(f"| {k} | {1e6 * ma:.1f} | {1e6 * mb:.1f} | {mb / ma:.3f} |")
    print(f"\n(median of {rounds} alternating rounds of {n} calls; design + build: {rev} {t_old:.0f} s, "
          f"working tree {t_new:.0f} s; load average {Path('/proc/loadavg').read_text().split()[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
