"""Closed-loop specs for hosts that know nothing of gsfmu (tests/support/c_host/fmi2_loop.c,
tests/support/hosts/fmpy_loop.py): the gsfmu master's run of a scenario written out as FMU folders,
parameter values, connections, recorded outputs and the exact sequence of macro steps.

:func:`master_reference` runs the scenario with the gsfmu master (fmpy, fixed step,
Gauss-Seidel) and :func:`write_spec` writes what another host needs to repeat that run
operation for operation, so that its results can be compared with the master's to the last
bit.
"""
from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

import gsfmu.results.metrics as metrics
from gsfmu.cosim.run import run
from gsfmu.cosim.wiring import ORDER, connections, parameters
from gsfmu.scenario.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = ROOT / "scenarios" / "s_manoeuvre.toml"
RECORDED = (metrics.POSITION + [("plant", "lambda.psi"), ("plant", "nu.u")]
            + [("controller", "cmd.delta_r"), ("controller", "cmd.n")] + metrics.REFERENCE_POSITION)


def master_reference(fmus: dict, h: float = 0.01, scenario_path=S_MANOEUVRE):
    """(scenario, parameters per slave, step sizes, times, recorded values) of the gsfmu
    master's fixed-step Gauss-Seidel run; ``fmus`` maps model names to FMU files."""
    scenario = load_scenario(scenario_path)
    master = dataclasses.replace(scenario.master, mode="fixed", step=h)
    result = run(scenario, fmus, master, progress=False, recorded=list(RECORDED))
    setup, rec, stats, error = result.setup, result.recorder, result.stats, result.error
    assert error is None, error
    params = parameters(setup, master)
    return scenario, params, list(stats["trace"]), np.array(rec.t), rec.array()


def unpack(fmu: Path, dest: Path) -> Path:
    """Unzip an FMU into dest (world-readable, for a sandboxed unprivileged host)."""
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    for p in [dest, *dest.rglob("*")]:
        p.chmod(p.stat().st_mode | 0o444 | (0o111 if p.is_dir() else 0))
    return dest


def write_spec(path: Path, unpacked: dict, params: dict, steps, t0: float = 0.0) -> Path:
    """Write the spec: ``unpacked`` maps slave names ("plant", ...) to unzipped FMU folders."""
    mds = {n: read_model_description(str(d / "modelDescription.xml")) for n, d in unpacked.items()}
    var = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
    lines = []
    for n in ORDER:
        md = mds[n]
        lines.append(f"fmu\t{n}\t{unpacked[n]}\t{md.coSimulation.modelIdentifier}\t{md.guid}")
    for n in ORDER:
        for name, value in params[n].items():
            v = var[n][name]
            kind = v.type.lower()
            text = (repr(float(value)) if kind == "real" else str(int(value)) if kind == "integer"
                    else ("1" if value else "0") if kind == "boolean" else str(value))
            lines.append(f"{kind}\t{n}\t{v.valueReference}\t{text}")
    for c in connections():
        lines.append(f"conn\t{c.src}\t{var[c.src][c.src_var].valueReference}\t{c.dst}\t"
                     f"{var[c.dst][c.dst_var].valueReference}")
    for n, name in RECORDED:
        lines.append(f"record\t{n}\t{var[n][name].valueReference}")
    lines.append(f"start\t{t0!r}")
    lines += [f"step\t{h!r}" for h in steps]
    path.write_text("\n".join(lines) + "\n")
    return path


def parse_rows(stdout: str) -> np.ndarray:
    """The "t,v1,..." lines of a loop host's output as an array (comment lines skipped)."""
    return np.array([[float(x) for x in line.split(",")] for line in stdout.splitlines()
                     if line and not line.startswith("#")])
