"""Helpers shared by the FMU tests: the master's Slave on one extraction per FMU, the C hosts."""
from __future__ import annotations

import itertools
from pathlib import Path

from fmpy import extract, read_model_description

from gsfmu.master.slave import Slave

_count = itertools.count()
_extracted: dict = {}


def unpacked(fmu) -> tuple:
    """(model description, unzip dir) of an FMU, extracted once per process (so its
    binary is loaded once, as a host that instantiates it repeatedly would)."""
    key = str(fmu)
    if key not in _extracted:
        _extracted[key] = (read_model_description(key), extract(key))
    return _extracted[key]


def started(fmu, params=None, start=0.0) -> Slave:
    """The master's :class:`gsfmu.master.Slave` of an FMU, instantiated and initialized with
    ``params`` (a unique instance name, the FMU's one extraction: see :func:`unpacked`)."""
    md, unzipped = unpacked(fmu)
    s = Slave(f"{md.modelName}_{next(_count)}", fmu, params, unzip_dir=unzipped)
    s.instantiate(start)
    return s


def outputs(slave: Slave, *names) -> list[float]:
    """The Real variables ``names`` of a slave."""
    return slave.get_reals([slave.vr(n) for n in names])


def step(slave: Slave, h: float) -> None:
    """One doStep of h from the slave's current time."""
    slave.do_step(slave.t, h)


def rollback_runs(fmu, params, drive, warm_up: float, run: float) -> tuple:
    """(A, B, C) of the FMU-state check: run ``warm_up`` s, save the state (and serialize
    it); run ``run`` s (A); restore, run again (B); the serialized state in a fresh
    instance, run (C).  ``drive(slave, T)`` runs T s and returns what to compare."""
    s = started(fmu, params)
    drive(s, warm_up)
    st = s.fmu.getFMUstate()
    blob = s.fmu.serializeFMUstate(st)
    t_save = s.t
    A = drive(s, run)
    s.fmu.setFMUstate(st)
    s.t = t_save
    B = drive(s, run)
    fresh = started(fmu, params)
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    fresh.t = t_save
    return A, B, drive(fresh, run)


# ---------------------------------------------------------------------------- C hosts
C_HOST_DIR = Path(__file__).parent / "c_host"
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}          # what `env -i PATH=/usr/bin:/bin` leaves

# Each FMU alone: parameters/inputs set before initialization, outputs read after each step.
ALONE = {
    "AuvPlant": ({"initial.nu.u": 2.0, "cmd.n": 1700.0, "cmd.delta_r": 0.05}, ["p.x", "p.y", "lambda.psi", "nu.r"]),
    "GainScheduledController": ({"u0.n": 1500.0, "p.y": 0.5, "nu.u": 2.0, "ref.eta.speed": 2.0},
                                ["cmd.delta_r", "cmd.n", "error.p_E.y"]),
    "TrajectoryReference": ({}, ["ref.p.x", "ref.p.y", "ref.psi"]),
}


def compile_c_host(name: str, dest_dir) -> Path:
    """Compile tests/support/c_host/<name>.c against fmpy's FMI 2.0 headers into dest_dir/<name>."""
    import shutil
    import subprocess

    from gsfmu.fmu.build.hostload import fmi2_headers_dir
    gcc = shutil.which("gcc")
    if gcc is None:
        raise FileNotFoundError("gcc is required to build the FMUs and these tests' C hosts; install it")
    exe = Path(dest_dir) / name
    subprocess.run([gcc, "-O2", "-Wall", "-I", str(fmi2_headers_dir()), str(C_HOST_DIR / f"{name}.c"),
                    "-o", str(exe), "-ldl"], check=True)
    exe.chmod(0o755)
    return exe


def alone_command(host, unzipped, fmu, n_steps: int, h: float) -> list[str]:
    """fmi2_host's command line for the FMU's ALONE case, on an unzipped copy of it."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    sets, gets = ALONE[md.modelName]
    args = [str(host), str(unzipped), md.coSimulation.modelIdentifier, md.guid, str(n_steps), repr(h)]
    for k, v in sets.items():
        args += ["--set", f"{vr[k]}={v!r}"]
    for k in gets:
        args += ["--get", str(vr[k])]
    return args


def alone_fmpy_rows(fmu, n_steps: int, h: float) -> list[list[float]]:
    """What fmi2_host prints for the ALONE case, computed in this process with fmpy."""
    md = read_model_description(str(fmu))
    sets, gets = ALONE[md.modelName]
    s = started(fmu, sets)
    rows, t = [], 0.0
    for _ in range(n_steps):
        step(s, h)
        t += h                                   # the C host's accumulation
        rows.append([t, *outputs(s, *gets)])
    s.free()
    return rows
