"""Proxy mode (gsfmu/fmu/build/hostload_proxy.c): a self-contained FMU in a Python host that cannot run
its code (no numpy, a numpy older than the code supports) runs each instance on its bundled
runtime in a server process.

- A host with nothing but the standard library (tests/support/hosts/ctypes_loop.py: the shims driven
  with ctypes) runs the closed loop over the S-manoeuvre with results identical, bit for bit,
  to the gsfmu master's in-process run; on CPython 3.10-3.13 alike;
- its sys.path, sys.modules and environment are as before, numpy is still not importable,
  and the bundled runtime is not mapped into it;
- a numpy older than the minimum is recognised by its metadata, without importing it;
- a host whose numpy will do keeps running the FMUs on its own interpreter;
- FMU states (get, set, serialize, deserialize) work across the process boundary;
- the FMU's log messages reach the host's logger in the calling thread, during the call;
- a server killed mid-run makes the calls return fmi2Error, with a message, without a hang;
- ecos in a venv holding only ecospy runs the exported SSP as libcosim does (in-process).
"""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from support import thirdparty
from support.loop_spec import master_reference, parse_rows, unpack, write_spec
from support.python_hosts import host_python

import gsfmu.export as E
import gsfmu.results.metrics as metrics
from gsfmu.cosim.wiring import MODELS
from gsfmu.fmu.build.build import without_runtime
from gsfmu.fmu.build.hostload import NUMPY_MINIMUM
from gsfmu.scenario.scenario import load_scenario

HOSTS = Path(__file__).resolve().parents[1] / "support" / "hosts"
LOOP = HOSTS / "ctypes_loop.py"
ECOS = HOSTS / "ecos_run.py"
S_MANOEUVRE = Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml"
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}
PROXY_NOTE = "each instance runs on the bundled runtime in a server process"
SHORT = 200                                # steps of the shorter runs (10 s at 50 ms)
FIRST_50S = 1000


@pytest.fixture(scope="module")
def run_50ms(built_fmus):
    """The gsfmu master's S-manoeuvre (in this process: numpy present, FMUs in-process)."""
    _, params, steps, t, values = master_reference(built_fmus, 0.05)
    return params, steps, t, values


@pytest.fixture(scope="module")
def spec(built_fmus, run_50ms, tmp_path_factory):
    where = tmp_path_factory.mktemp("proxy_spec")
    params, steps, _, _ = run_50ms
    unpacked = {n: unpack(built_fmus[m], where / m) for n, m in MODELS.items()}
    return write_spec(where / "spec.tsv", unpacked, params, steps)


@pytest.fixture
def lean_plant_copy(built_fmus, tmp_path):
    """The lean copy of the plant (what the cross-check folders hold)."""
    return without_runtime(built_fmus["AuvPlant"], tmp_path / "AuvPlant.fmu")


def _first_steps(spec: Path, n: int, name: str) -> Path:
    lines = spec.read_text().splitlines()
    steps = [line for line in lines if line.startswith("step\t")]
    path = spec.with_name(name)
    path.write_text("\n".join([line for line in lines if not line.startswith("step\t")] + steps[:n]) + "\n")
    return path


@pytest.fixture(scope="module")
def short_spec(spec):
    return _first_steps(spec, SHORT, "short.tsv")


@pytest.fixture(scope="module")
def first_50s_spec(spec):
    """The S-manoeuvre's first 50 s: the first segment switch (40 s) included."""
    return _first_steps(spec, FIRST_50S, "first_50s.tsv")


def _host(python, spec, *args, env=None, timeout=900):
    return subprocess.run([str(python), str(LOOP), str(spec), *args], capture_output=True, text=True,
                          timeout=timeout, env={**CLEAN_ENV, **(env or {})})


def _markers(stdout: str) -> dict:
    return dict(line[1:].split("=", 1) for line in stdout.splitlines() if line.startswith("#"))


def _assert_identical(stdout: str, run, n=None) -> None:
    """The host's rows are the master's values, to the last bit."""
    _, steps, t, values = run
    rows = parse_rows(stdout)
    n = len(steps) if n is None else n
    assert rows.shape == (n, values.shape[1] + 1)
    np.testing.assert_array_equal(rows[:, 0], t[1:n + 1])
    np.testing.assert_array_equal(rows[:, 1:], values[1:n + 1])


def _assert_untouched(m: dict) -> None:
    assert m["sys.path-unchanged"] == "True" and m["sys.modules-unchanged"] == "True", m
    assert m["environ-unchanged"] == "True", m
    assert m["numpy-importable"] == "False", m
    assert m["bundled-runtime-mapped"] == "False", m


def _assert_no_numpy(python) -> None:
    r = subprocess.run([str(python), "-c", "import importlib.util as u; print(u.find_spec('numpy') is None)"],
                       capture_output=True, text=True, check=True, env=CLEAN_ENV)
    assert r.stdout.strip() == "True", f"{python} has numpy: the test would not test proxy mode"


@pytest.mark.parametrize("minor", [11, 10, 12, 13])
def test_a_python_host_without_numpy_runs_the_closed_loop_as_in_process(spec, first_50s_spec, run_50ms, minor):
    """3.11 (the bundled runtime's version) over the whole S-manoeuvre, the others over its
    first 50 s: the gsfmu master's values, bit for bit."""
    python = host_python(minor, ())
    _assert_no_numpy(python)
    r = _host(python, spec if minor == 11 else first_50s_spec)
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_identical(r.stdout, run_50ms, None if minor == 11 else FIRST_50S)
    m = _markers(r.stdout)
    _assert_untouched(m)
    assert m["children"] == "3", m                                  # one server per instance
    # said once per FMU, at info level (the host turned logging on)
    assert r.stderr.count(PROXY_NOTE) == 3 and r.stderr.count("it has no numpy") == 3, r.stderr[-3000:]
    assert all(line.startswith("[0]") for line in r.stderr.splitlines() if PROXY_NOTE in line)


def test_an_older_numpy_is_recognised_without_importing_it(short_spec, run_50ms, tmp_path):
    """A numpy package that must not be imported, with metadata saying 1.21.0, first on the
    host's path: proxy mode, the stand-in never imported, sys.modules as before (what
    importlib.metadata imported for the check is gone again)."""
    old = (NUMPY_MINIMUM[0] - 1, 21)
    site = tmp_path / "site"
    (site / "numpy").mkdir(parents=True)
    (site / "numpy" / "__init__.py").write_text("raise SystemExit('the old numpy was imported')\n")
    dist = site / f"numpy-{old[0]}.{old[1]}.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: numpy\nVersion: {old[0]}.{old[1]}.0\n")
    (dist / "RECORD").write_text("numpy/__init__.py,,\n")
    python = host_python(12, ())
    r = _host(python, short_spec, env={"PYTHONPATH": str(site)})
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_identical(r.stdout, run_50ms, SHORT)
    m = _markers(r.stdout)
    assert m["sys.modules-unchanged"] == "True" and m["children"] == "3", m
    assert "the old numpy was imported" not in r.stdout + r.stderr
    minimum = ".".join(map(str, NUMPY_MINIMUM))
    assert f"its numpy {old[0]}.{old[1]}.0 is older than {minimum}" in r.stderr, r.stderr[-3000:]


def test_numpy_minimum_is_the_projects(tmp_path):
    text = (Path(__file__).resolve().parents[2] / "pyproject.toml").read_text()
    assert f'"numpy>={NUMPY_MINIMUM[0]}.{NUMPY_MINIMUM[1]}"' in text


def test_a_host_whose_numpy_will_do_runs_the_fmus_itself(short_spec, run_50ms):
    """This interpreter has numpy >= the minimum: no server, no proxy note, same results."""
    r = _host(sys.executable, short_spec)
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_identical(r.stdout, run_50ms, SHORT)
    m = _markers(r.stdout)
    assert m["children"] == "0" and PROXY_NOTE not in r.stderr, (m, r.stderr[-3000:])


def test_the_server_starts_with_or_without_its_execute_bit(short_spec, run_50ms):
    """zipfile (fmpy's extract, these tests' unpack) drops the execute bit: the server is then
    started through the dynamic loader; with the bit, directly."""
    servers = sorted(short_spec.parent.glob("*/binaries/linux64/*_server"))
    assert len(servers) == 3 and not any(os.access(p, os.X_OK) for p in servers)
    try:
        for p in servers:
            p.chmod(0o755)
        r = _host(host_python(11, ()), short_spec)
    finally:
        for p in servers:
            p.chmod(0o644)
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_identical(r.stdout, run_50ms, SHORT)
    assert _markers(r.stdout)["children"] == "3"


def test_fmu_states_cross_the_process_boundary(short_spec, run_50ms):
    r = _host(host_python(11, ()), short_spec, "--rollback", str(SHORT // 2))
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_identical(r.stdout, run_50ms, SHORT)
    m = _markers(r.stdout)
    assert m["rollback-identical"] == "True" and m["deserialized-identical"] == "True", m
    _assert_untouched(m)


def test_log_messages_reach_the_host_in_the_calling_thread(short_spec, run_50ms):
    """A doStep longer than the controller's max_step is refused (fmi2Discard) with a warning
    that the FMU logs in its server: the host's logger gets it in the calling thread before
    the call returns, as in-process; the refused step changes nothing."""
    markers = {}
    for host, python in (("proxy", host_python(11, ())), ("in-process", sys.executable)):
        r = _host(python, short_spec, "--long-step", "controller")
        assert r.returncode == 0, r.stderr[-3000:]
        _assert_identical(r.stdout, run_50ms, SHORT)
        markers[host] = _markers(r.stdout)
    proxy, direct = markers["proxy"], markers["in-process"]
    assert proxy["children"] == "3" and direct["children"] == "0"
    assert proxy["long-step-status"] == direct["long-step-status"] == "2"
    assert "exceeds max_step" in proxy["long-step-warning"]
    assert proxy["long-step-warning"] == direct["long-step-warning"]


def test_a_killed_server_gives_fmi2error_not_a_hang(short_spec):
    r = _host(host_python(11, ()), short_spec, "--kill-server-after", "20", timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    m = _markers(r.stdout)
    killed, *others = m["status-after-kill"].split(",")
    assert killed == "3" and others == ["0", "0"], m          # fmi2Error; the other instances go on
    assert m["status-next-call"] == "3", m
    assert "was killed by signal 9" in r.stderr and "every call returns fmi2Error" in r.stderr, r.stderr[-3000:]


def test_ecos_without_numpy_runs_the_exported_ssp_as_libcosim(built_fmus, tmp_path):
    """ecos in a venv holding only ecospy (all three FMUs in proxy mode) and libcosim in this
    process (the FMUs on this interpreter) run the exported SSP with fixed 10 ms steps: the
    vehicle's positions agree to 1e-9 m at every segment end."""
    sc = load_scenario(S_MANOEUVRE)
    files = E.export(sc, built_fmus, tmp_path / sc.name)
    python = host_python(11, ("ecospy",))
    _assert_no_numpy(python)
    probe = subprocess.run([str(python), "-c", "import ecospy.EcosSimulation"], capture_output=True, text=True,
                           env=CLEAN_ENV)
    if probe.returncode != 0:                      # libecosc needs Debian's libtbb12, as in test_export
        pytest.skip(f"ecospy cannot be imported: {probe.stderr.strip().splitlines()[-1]}")
    steps = round(sc.stop_time / E.FIXED_STEP)
    ids = [f"{slave}::{var}" for slave, var in metrics.POSITION]
    r = subprocess.run([str(python), str(ECOS), str(files["ssp"]), sc.name, repr(E.FIXED_STEP), str(steps), *ids],
                       capture_output=True, text=True, timeout=1800, env=CLEAN_ENV)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "#numpy-importable=False" in r.stdout
    ecos = parse_rows(r.stdout)
    lc = thirdparty.run_libcosim(files["ssp"], sc.stop_time, metrics.POSITION, ssp=True)
    assert ecos.shape == (steps + 1, 4) and lc.steps == steps
    p_lc = lc.columns(metrics.POSITION)
    for _, end in sc.spans():
        k = round(end / E.FIXED_STEP)
        assert abs(ecos[k, 0] - end) < 1e-9 and abs(lc.t[k] - end) < 1e-9
        dev = np.linalg.norm(ecos[k, 1:] - p_lc[k])
        assert dev <= 1e-9, f"ecos (proxy) and libcosim differ by {dev:.3g} m at t = {end} s"
    # and the vehicle moved: the comparison is not one of constants
    assert np.linalg.norm(ecos[-1, 1:] - ecos[0, 1:]) > 100.0


def test_only_a_self_contained_fmu_ships_a_server(built_fmus, lean_plant_copy):
    def binaries(fmu):
        with zipfile.ZipFile(fmu) as zf:
            return sorted(n.split("/")[-1] for n in zf.namelist() if n.startswith("binaries/"))
    assert binaries(built_fmus["AuvPlant"]) == ["AuvPlant.so", "AuvPlant_pythonfmu.so", "AuvPlant_server"]
    assert binaries(lean_plant_copy) == ["AuvPlant.so", "AuvPlant_pythonfmu.so"]
