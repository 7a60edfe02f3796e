"""The test suite's wall time and its slowest tests, for docs/benchmarks.md "Test suite".

``python benchmarks/run.py --sections testsuite`` runs the whole suite twice in this
checkout, one process and ``-n 2`` (pytest-xdist, tests of a file kept together), with
``--durations``, and writes the totals and the slowest tests of the serial run.  It takes as
long as two runs of ``make test`` (about 30 minutes on 2 cores), which is why ``make bench``
carries the section over instead of running it.  ``python benchmarks/suite_time.py LOG
[LOG_N2]`` formats the section from the output of runs made by hand.
"""
from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEADING = "## Test suite"
DURATION = re.compile(r"^\s*([\d.]+)s (call|setup|teardown)\s+(\S+)$", re.M)
SUMMARY = re.compile(r"^=*\s*(\d+ passed.*?) in ([\d.]+)s", re.M)

# What the slowest tests build or run (by test file), for the table.
WHAT = {
    "test_readme.py": "runs the README's command blocks in a copy of the repository (designs, runs, campaigns)",
    "test_proxy.py": "runs the FMUs in Python hosts without numpy (server processes), ecos from the SSP",
    "test_campaign.py": "Dask campaigns of S-manoeuvres (local cluster, killed workers, figures)",
    "test_actuator_design.py": "designs actuator-aware points and checks them",
    "test_actuator_fmus.py": "S-manoeuvre through the FMUs with actuator dynamics",
    "test_portability.py": "Python hosts 3.10/3.12/3.13 (venvs with fmpy) and the sandboxed C host",
    "test_results_files.py": "streams 2 h and 6 h runs and compares their memory",
    "test_reference_tables.py": "designs the paper grid with rounding-level perturbations, S-manoeuvre with it",
    "test_controller.py": "closed loops of the discrete and continuous laws",
    "test_commands.py": "S-manoeuvres with the default table through the FMUs (command criteria)",
    "test_export.py": "exports the S-manoeuvre and runs it in libcosim, ecos and FMPy",
    "test_cli_run.py": "gsfmu run end to end, Ctrl-C at each stage",
    "test_cli.py": "the commands end to end",
    "test_fmus.py": "builds the three FMUs (session fixture) and drives them",
    "test_cosim.py": "S-manoeuvres with every master mode",
    "test_report_html.py": "report.html in headless Chromium",
    "test_synthesis.py": "LMI designs of single points",
}


def run(extra: list[str]) -> tuple[str, float]:
    """Run the suite with ``extra`` pytest arguments; (its output, wall seconds)."""
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--durations=25", *extra],
                         cwd=ROOT, capture_output=True, text=True, check=False)
    return res.stdout + res.stderr, time.perf_counter() - t0


def section(serial: str, parallel: str | None = None, walls: tuple | None = None) -> list[str]:
    """The section's lines from the output of a serial run (and of a ``-n 2`` run)."""
    lines = [HEADING, ""]
    rows = []
    for label, out in (("one process", serial), ("`-n 2 --dist loadfile`", parallel)):
        if out is None:
            continue
        m = SUMMARY.search(out)
        rows.append(f"| {label} | {m.group(1) if m else '?'} | {float(m.group(2)) / 60:.1f} min |" if m else
                    f"| {label} | ? | ? |")
    lines += [f"The whole suite in this checkout, {platform.processor() or platform.machine()}, "
              f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d', time.gmtime())} (`make test` runs the "
              "second line; the design tables come from the shipped references, gsfmu.control.reference_tables, "
              "and each test process builds the FMUs once):", "",
              "| run | result | pytest's wall time |", "|---|---|---|", *rows, ""]
    lines += ["The slowest tests of the serial run (setup: the fixtures it is the first to need):", "",
              "| seconds | phase | test | what it builds or runs |", "|---|---|---|---|"]
    for secs, phase, test in DURATION.findall(serial)[:25]:
        what = WHAT.get(test.split("::")[0].split("/")[-1], "")
        lines.append(f"| {float(secs):.1f} | {phase} | `{test}` | {what} |")
    return lines + [""]


def bench_testsuite(quick: bool) -> list[str]:
    """The suite serial and on two processes (``quick``: the fast subset only)."""
    subset = ["-m", "not slow"] if quick else []
    serial, _ = run(subset)
    parallel, _ = run([*subset, "-n", "2", "--dist", "loadfile"])
    return section(serial, parallel)


if __name__ == "__main__":
    logs = [Path(a).read_text() for a in sys.argv[1:3]]
    print("\n".join(section(logs[0], logs[1] if len(logs) > 1 else None)))
