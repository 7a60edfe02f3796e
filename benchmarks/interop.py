"""Third-party masters on the S-manoeuvre, written into docs/interop.md (between its markers).

Run: ``python benchmarks/interop.py [SCENARIO] [--fmus DIR] [--out docs/interop.md]``.

Times the gsfmu fmpy master (fixed 10 ms Gauss-Seidel and Jacobi, variable step with the
scenario's settings), libcosim (libcosimpy) from the files ``gsfmu export`` writes
(fixed 10 ms from ``osp/fixed/OspSystemStructure.xml`` and from the SSP, ECCO from
``osp/ecco/OspSystemStructure.xml``) and ecos (ecospy, fixed 10 ms from the SSP with its
parameter set); prints a markdown table of wall time, macro steps,
end-of-segment errors and the largest distance of each trajectory from the fmpy Jacobi run
at common communication points.  Wall times include loading and instantiating the FMUs.
One run each: the machine is shared, so only the ratios within one run mean much.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))   # thirdparty: the other masters

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "interop.md"
MARKERS = "<!-- interop-benchmark:start{} -->", "<!-- interop-benchmark:end{} -->"   # {}: "" or ":NAME"


def fmpy_run(scenario, fmus, master: dict, scheme: str = "gauss-seidel"):
    """(t, p, p_ref, macro steps, wall, plant doStep calls) of the gsfmu master."""
    from gsfmu.cosim.run import run as cosim_run
    import gsfmu.results.metrics as metrics
    wall0 = time.perf_counter()
    result = cosim_run(scenario, fmus, master, progress=False, scheme=scheme, recorded=metrics.POSITION + metrics.REFERENCE_POSITION)
    rec, stats, error = result.recorder, result.stats, result.error
    wall = time.perf_counter() - wall0
    if error is not None:
        raise error
    d = rec.array()
    return np.array(rec.t), d[:, :3], d[:, 3:], stats["accepted"], wall, stats["dostep_calls"]["plant"]


def third_party_run(run):
    """(t, p, p_ref, macro steps, wall, doStep calls per FMU) of a ``thirdparty.ThirdPartyRun`` (tests/support/thirdparty.py)."""
    from gsfmu.results.metrics import POSITION, REFERENCE_POSITION
    return run.t, run.columns(POSITION), run.columns(REFERENCE_POSITION), run.steps, run.wall, run.steps


def lc_run(config, scenario, ssp=False):
    from support.thirdparty import run_libcosim

    from gsfmu.results.metrics import POSITION, REFERENCE_POSITION
    return third_party_run(run_libcosim(config, scenario.stop_time, POSITION + REFERENCE_POSITION, ssp=ssp))


def ecos_run(ssp, scenario):
    from support.thirdparty import run_ecos

    from gsfmu.results.metrics import POSITION, REFERENCE_POSITION
    return third_party_run(run_ecos(ssp, scenario.stop_time, POSITION + REFERENCE_POSITION))


def deviation(run, ref) -> float:
    """max |p - p_ref| over the reference run's communication points, the run's positions
    interpolated linearly in time (exact where the grids coincide, as for fixed 10 ms; for
    ECCO the interpolation error is below 1 mm: v^2 h^2 / (8 R) with h <= 20 ms)."""
    t, p = run[0], run[1]
    tr, pr = ref[0], ref[1]
    inside = (tr >= t[0]) & (tr <= t[-1])
    pi = np.column_stack([np.interp(tr[inside], t, p[:, i]) for i in range(3)])
    return float(np.max(np.linalg.norm(pi - pr[inside], axis=1)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "s_manoeuvre.toml"))
    ap.add_argument("--fmus", default=str(ROOT / "fmus"), help="FMU folder (built when missing or stale)")
    ap.add_argument("--out", default=str(OUT), help="markdown file to write (default docs/interop.md)")
    args = ap.parse_args(argv)
    from gsfmu.cosim.artifacts import ensure_artifacts
    from gsfmu.export import export
    from gsfmu.export.osp import ECCO, POWER_BONDS
    from gsfmu.results.metrics import segment_end_errors
    from gsfmu.scenario.scenario import load_scenario
    scenario = load_scenario(args.scenario)
    made = ensure_artifacts(scenario, args.fmus)
    scenario, fmus = made.scenario or scenario, made.fmus
    master = scenario.master
    fixed = dataclasses.replace(master, mode="fixed", step=0.01)
    load = os.getloadavg()[0]          # the machine is shared: say how busy it was
    with tempfile.TemporaryDirectory(prefix="gsfmu_interop_") as tmp:
        files = export(scenario, fmus, Path(tmp) / scenario.name, cross_check=False)
        runs = {}
        runs["fmpy fixed 10 ms (Gauss-Seidel)"] = fmpy_run(scenario, fmus, fixed)
        runs["fmpy fixed 10 ms (Jacobi)"] = fmpy_run(scenario, fmus, fixed, "jacobi")
        runs[f"fmpy adaptive ({master.error_estimate}, scenario settings)"] = fmpy_run(scenario, fmus, master)
        runs["libcosim fixed 10 ms (OspSystemStructure.xml)"] = lc_run(files["osp_fixed"], scenario)
        runs["libcosim fixed 10 ms (SSP)"] = lc_run(files["ssp"], scenario, ssp=True)
        runs["libcosim ECCO (OspSystemStructure.xml)"] = lc_run(files["osp_ecco"], scenario)
        try:
            runs["ecos fixed 10 ms (SSP)"] = ecos_run(files["ssp"], scenario)
            ecos_note = ("ecos: ecospy (`EcosSimulation(ssp_path=..., step_size=0.01)`, "
                         f"`init(parameter_set=\"{scenario.name}\")`, one `step()` per communication point); "
                         "its wall time includes reading the six positions after every step.")
        except (ImportError, OSError) as exc:           # ecospy missing, or its libtbb12
            ecos_note = f"ecos: not run (ecospy cannot be imported: {exc})."
    jac = runs["fmpy fixed 10 ms (Jacobi)"]
    rows = []
    for name, (t, p, pr, steps, wall, calls) in runs.items():
        ends = segment_end_errors(scenario, t, p, pr)
        dev = deviation((t, p), (jac[0], jac[1]))
        rows.append(f"| {name} | {wall:.2f} | {steps} | {calls} | {dev:.2e} | "
                    + " / ".join(f"{100 * e:.1f}" for e in ends) + " |")
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    bonds = "; ".join(f"`{b}`: " + ", ".join(f"{a[0]}.{a[1]} -> {c[0]}.{c[1]}" for a, c in pairs)
                      for b, pairs in POWER_BONDS)
    lines = [
        f"## Measured: third-party masters on `{scenario.name}`",
        "",
        f"Generated by `python benchmarks/interop.py` on {stamp}; Python {platform.python_version()}, "
        f"{platform.machine()}; scenario `{scenario.name}` ({scenario.stop_time:g} s simulated).  One run each "
        f"on a shared 2-core machine (load average {load:.1f} when the runs started): compare ratios within "
        "this table only.",
        "",
        "Wall time includes loading and instantiating the three FMUs.  Deviation: largest distance of the "
        "vehicle position from the fmpy Jacobi run at its communication points (the fixed-step algorithms "
        "of libcosim and ecos are Jacobi, so this is the like-for-like comparison; ECCO's positions "
        "interpolated).  End-of-segment errors: "
        "|p - p_R| at each segment end (ECCO does not land on them: interpolated between the two "
        "communication points around it).",
        "",
        "| master | wall (s) | accepted macro steps | doStep calls per FMU | max deviation from fmpy Jacobi (m) "
        "| end-of-segment errors (cm) |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        f"ECCO settings: {', '.join(f'{k} {v:g}' for k, v in dataclasses.asdict(ECCO).items())}; power bond "
        f"{bonds}.",
        "",
        ecos_note,
        "",
    ]
    text = "\n".join(lines)
    print(text)
    out = Path(args.out)
    # One block per scenario (the S-manoeuvre's keeps the unnamed markers).
    tag = "" if scenario.name == "s_manoeuvre" else f":{scenario.name}"
    START, END = (m.format(tag) for m in MARKERS)
    block = f"{START}\n{text}{END}\n"
    old = out.read_text() if out.exists() else ""
    if START in old and END in old:
        out.write_text(old[:old.index(START)] + block + old[old.index(END) + len(END):].lstrip("\n"))
    else:
        out.write_text(old + ("\n" if old else "") + block)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
