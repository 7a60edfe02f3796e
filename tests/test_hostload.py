"""gsfmu.hostload: pythonfmu FMUs run in a plain C host with an empty environment.

A trivial probe FMU (x' = -a x + u, stepped with numpy) is built with pythonfmu,
post-processed with make_host_loadable and run in tests/c_host/fmi2_host.c (which
dlopen()s it RTLD_LOCAL, like FMUComplianceChecker) under ``env -i``; its outputs
must equal fmpy's bit for bit.  gcc is required: a missing gcc fails, never skips.
"""
import ctypes
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu
from pythonfmu.builder import FmuBuilder

from gsfmu.hostload import (
    ENV_JSON,
    ORIGINAL_SUFFIX,
    HostLoadError,
    fmi2_headers_dir,
    make_host_loadable,
)

C_HOST_SRC = Path(__file__).parent / "c_host" / "fmi2_host.c"
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}   # what `env -i PATH=/usr/bin:/bin` leaves
N_STEPS, STEP = 100, 0.05
A, U = 1.3, 2.0                         # parameter a and input u, set before initialization

# The module name must be unique: the builder imports it into this process.
PROBE_SCRIPT = '''\
"""Probe FMU: x' = -a x + u, integrated exactly over each step with numpy."""
import os

try:
    import numpy as np
except ImportError:  # embedded interpreter of a non-Python host: add the build venv
    import json
    import site

    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "python_env.json")) as f:
        for d in json.load(f)["site_dirs"]:
            site.addsitedir(d)
    import numpy as np

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class HostloadProbe(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.7
        self.u = 0.0
        self.x = 1.0
        self.register_variable(Real("a", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        e = np.exp(-self.a * step_size)
        self.x = float(e * self.x + (1.0 - e) / self.a * self.u)
        return True
'''


def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("gcc is required by gsfmu.hostload and by these tests; install it")
    return gcc


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run([_gcc(), "-O2", "-Wall", "-I", str(fmi2_headers_dir()), str(C_HOST_SRC),
                    "-o", str(exe), "-ldl"], check=True)
    return exe


@pytest.fixture(scope="module")
def raw_fmu(tmp_path_factory) -> Path:
    """The probe FMU exactly as pythonfmu builds it."""
    d = tmp_path_factory.mktemp("raw")
    script = d / "hostload_probe_fmu.py"
    script.write_text(PROBE_SCRIPT)
    return Path(FmuBuilder.build_FMU(script, dest=d, needsExecutionTool="false"))


@pytest.fixture(scope="module")
def host_fmu(raw_fmu, tmp_path_factory) -> Path:
    """The probe FMU after make_host_loadable."""
    fmu = tmp_path_factory.mktemp("host") / raw_fmu.name
    shutil.copy(raw_fmu, fmu)
    assert make_host_loadable(fmu) == fmu
    return fmu


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return dest


def _vrs(fmu: Path) -> dict:
    return {v.name: v.valueReference for v in read_model_description(fmu).modelVariables}


def _run_c_host(c_host: Path, fmu: Path, workdir: Path) -> subprocess.CompletedProcess:
    """Run the unzipped FMU in the C host with no environment but PATH."""
    md = read_model_description(fmu)
    vr = _vrs(fmu)
    unzipped = _unzip(fmu, workdir)
    cmd = [str(c_host), str(unzipped), md.coSimulation.modelIdentifier, md.guid,
           str(N_STEPS), repr(STEP), "--set", f"{vr['a']}={A!r}", "--set", f"{vr['u']}={U!r}",
           "--get", str(vr["x"])]
    return subprocess.run(cmd, env=CLEAN_ENV, capture_output=True, text=True, timeout=60,
                          check=False)


def _fmpy_rows(fmu: Path, workdir: Path) -> np.ndarray:
    """(t, x) after each step, in this (Python) process with fmpy's FMU2Slave."""
    md = read_model_description(fmu)
    vr = _vrs(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(_unzip(fmu, workdir)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="instance")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr["a"], vr["u"]], [A, U])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    rows, t = [], 0.0
    for _ in range(N_STEPS):
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
        t += STEP                                   # same accumulation as the C host
        rows.append((t, slave.getReal([vr["x"]])[0]))
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


def _libc_getenv(name: str):
    """The process environment as C code sees it (os.environ is a snapshot)."""
    libc = ctypes.CDLL(None)
    libc.getenv.restype = ctypes.c_char_p
    return libc.getenv(name.encode())


def _mapped_libpythons() -> set:
    return {line.split()[-1] for line in Path("/proc/self/maps").read_text().splitlines()
            if "libpython" in line}


def test_raw_pythonfmu_fmu_fails_in_c_host(c_host, raw_fmu, tmp_path):
    """The problem being solved: pythonfmu's binary does not link libpython."""
    res = _run_c_host(c_host, raw_fmu, tmp_path)
    assert res.returncode != 0, (
        "the unprocessed pythonfmu FMU now runs in a C host without any environment: "
        "pythonfmu may have started linking libpython, and gsfmu.hostload may no longer "
        f"be needed.\nstdout:\n{res.stdout[-2000:]}\nstderr:\n{res.stderr[-2000:]}")
    assert "undefined symbol" in res.stderr, res.stderr


def test_host_loadable_fmu_in_c_host_matches_fmpy(c_host, raw_fmu, host_fmu, tmp_path):
    res = _run_c_host(c_host, host_fmu, tmp_path / "c")
    assert res.returncode == 0, f"C host failed ({res.returncode}):\n{res.stderr[-4000:]}"
    c_rows = np.array([[float(v) for v in line.split(",")] for line in res.stdout.splitlines()])
    assert c_rows.shape == (N_STEPS, 2)
    ref = _fmpy_rows(raw_fmu, tmp_path / "fmpy")    # the unmodified FMU in a Python host
    np.testing.assert_array_equal(c_rows, ref)      # %.17g round-trips: bitwise equality
    # Sanity: the model really ran (exact discretisation of x' = -a x + u from x = 1).
    t = ref[:, 0]
    np.testing.assert_allclose(ref[:, 1], U / A + (1.0 - U / A) * np.exp(-A * t), rtol=1e-12)


def test_failure_is_reported_through_logger(c_host, host_fmu, tmp_path):
    """A missing original binary: fmi2Instantiate returns NULL and logs why."""
    md = read_model_description(host_fmu)
    mid = md.coSimulation.modelIdentifier
    unzipped = _unzip(host_fmu, tmp_path / "fmu")
    (unzipped / "binaries" / "linux64" / f"{mid}{ORIGINAL_SUFFIX}.so").unlink()
    res = subprocess.run([str(c_host), str(unzipped), mid, md.guid, "1", "0.1"],
                         env=CLEAN_ENV, capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode == 4, res.stderr       # the host's "fmi2Instantiate returned NULL"
    assert "logStatusError" in res.stderr and f"{mid}{ORIGINAL_SUFFIX}.so" in res.stderr, res.stderr


def test_host_loadable_fmu_still_works_in_fmpy(raw_fmu, host_fmu, tmp_path):
    """A Python host is left alone: same results, environment and libpython untouched."""
    pythonhome, libpythons = _libc_getenv("PYTHONHOME"), _mapped_libpythons()
    rows = _fmpy_rows(host_fmu, tmp_path / "host")
    assert _libc_getenv("PYTHONHOME") == pythonhome
    assert _mapped_libpythons() == libpythons
    np.testing.assert_array_equal(rows, _fmpy_rows(raw_fmu, tmp_path / "raw"))
    new = set(validate_fmu(str(host_fmu))) - set(validate_fmu(str(raw_fmu)))
    assert not new, f"make_host_loadable introduced validation problems: {sorted(new)}"


def test_fmu_contents_and_python_env(raw_fmu, host_fmu):
    mid = read_model_description(host_fmu).coSimulation.modelIdentifier
    with zipfile.ZipFile(raw_fmu) as zf:
        original = zf.read(f"binaries/linux64/{mid}.so")
    with zipfile.ZipFile(host_fmu) as zf:
        names = zf.namelist()
        assert zf.read(f"binaries/linux64/{mid}{ORIGINAL_SUFFIX}.so") == original
        assert zf.read(f"binaries/linux64/{mid}.so") != original
        env = json.loads(zf.read(ENV_JSON))
    assert len(names) == len(set(names))
    assert Path(env["libpython"]).is_file() and Path(env["base_prefix"]).is_dir()
    assert str(Path(np.__file__).parent.parent) in env["site_dirs"]


def test_idempotent(host_fmu, tmp_path):
    again = tmp_path / host_fmu.name
    shutil.copy(host_fmu, again)
    make_host_loadable(again)
    assert again.read_bytes() == host_fmu.read_bytes()   # no double wrapping, same archive


def test_clear_errors(raw_fmu, tmp_path, monkeypatch):
    no_linux = tmp_path / "nolinux.fmu"
    with zipfile.ZipFile(raw_fmu) as src, zipfile.ZipFile(no_linux, "w") as dst:
        for info in src.infolist():
            if not info.filename.startswith("binaries/linux64/"):
                dst.writestr(info, src.read(info))
    with pytest.raises(HostLoadError, match="linux64"):
        make_host_loadable(no_linux)

    fmu = tmp_path / "nogcc.fmu"
    shutil.copy(raw_fmu, fmu)
    monkeypatch.setenv("PATH", str(tmp_path))            # no gcc on PATH
    with pytest.raises(HostLoadError, match="gcc"):
        make_host_loadable(fmu)
    assert fmu.read_bytes() == raw_fmu.read_bytes()      # left untouched
