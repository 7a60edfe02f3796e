"""gsfmu.fmu.build.hostload, the shim in front of pythonfmu's binary: how the FMUs start Python.

- pythonfmu's own binary cannot run in a C host (the problem being solved);
- a self-contained FMU starts its bundled runtime isolated from the host's environment, and
  says what is missing and where it looked when it cannot;
- a lean FMU (``--runtime host``) runs in a Python host, or in a C host given a findable
  libpython, and says so clearly otherwise;
- a Python host is left alone: its environment, its libpython, its sys.path (a Python host
  without numpy: tests/fmu/test_proxy.py).
gcc is required: a missing gcc fails, never skips.
"""
import ctypes
import json
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pythonfmu.builder import FmuBuilder
from support import sandbox
from support.fmi_util import CLEAN_ENV, alone_command, alone_fmpy_rows, compile_c_host

from gsfmu.fmu.build.build import build_fmu
from gsfmu.fmu.build.hostload import ORIGINAL_SUFFIX, HostLoadError, lean_sonames, shim_binaries

N_STEPS, STEP = 40, 0.05


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_host", tmp_path_factory.mktemp("c_host"))


@pytest.fixture(scope="module")
def lean_plant(tmp_path_factory) -> Path:
    return build_fmu("AuvPlant", tmp_path_factory.mktemp("lean"), runtime="host")


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return dest


def _run(c_host, fmu, unzipped, env=CLEAN_ENV):
    return subprocess.run(alone_command(c_host, unzipped, fmu, N_STEPS, STEP), env=env, capture_output=True,
                          text=True, timeout=120, check=False)


def _rows(stdout: str) -> list:
    return [[float(v) for v in line.split(",")] for line in stdout.splitlines()]


PROBE = '''\
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class HostloadProbe(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.x *= 0.5
        return True
'''


def test_pythonfmus_own_binary_fails_in_a_c_host(c_host, tmp_path):
    """The problem being solved: pythonfmu's binary does not link libpython."""
    script = tmp_path / "hostload_probe_fmu.py"
    script.write_text(PROBE)
    fmu = Path(FmuBuilder.build_FMU(script, dest=tmp_path, needsExecutionTool="false"))
    d = _unzip(fmu, tmp_path / "raw")
    from fmpy import read_model_description
    md = read_model_description(str(fmu))
    res = subprocess.run([str(c_host), str(d), md.coSimulation.modelIdentifier, md.guid, "1", "0.1"],
                         env=CLEAN_ENV, capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode != 0 and "undefined symbol" in res.stderr, (
        "pythonfmu's binary now runs in a C host without any environment: pythonfmu may have started "
        f"linking libpython, and the shim may no longer be needed.\n{res.stderr[-2000:]}")


def test_bundled_runtime_ignores_the_hosts_python_environment(built_fmus, c_host, tmp_path):
    """PYTHONHOME/PYTHONPATH of the host point at nonsense: the isolated runtime does not read them."""
    fmu = built_fmus["AuvPlant"]
    d = _unzip(fmu, tmp_path / "p")
    junk = {**CLEAN_ENV, "PYTHONHOME": "/nonexistent", "PYTHONPATH": str(tmp_path), "PYTHONSTARTUP": "/x"}
    (tmp_path / "numpy.py").write_text("raise SystemExit('the host PYTHONPATH was used')\n")
    res = _run(c_host, fmu, d, junk)
    assert res.returncode == 0, res.stderr[-3000:]
    assert _rows(res.stdout) == alone_fmpy_rows(fmu, N_STEPS, STEP)


@pytest.mark.parametrize("remove, needle", [
    ("resources/runtime", "the bundled Python runtime is missing: no folder"),
    ("resources/runtime/lib/python311.zip", "failed to start"),
    ("binaries/linux64/AuvPlant" + ORIGINAL_SUFFIX + ".so", "AuvPlant" + ORIGINAL_SUFFIX + ".so"),
])
def test_a_broken_self_contained_fmu_says_what_is_missing(built_fmus, c_host, tmp_path, remove, needle):
    fmu = built_fmus["AuvPlant"]
    d = _unzip(fmu, tmp_path / "p")
    target = d / remove
    assert target.exists(), f"{remove} is not where this test expects it"
    shutil.rmtree(target) if target.is_dir() else target.unlink()
    res = _run(c_host, fmu, d)
    assert res.returncode == 4, res.stderr                 # the host's "fmi2Instantiate returned NULL"
    assert needle in res.stderr and str(d) in res.stderr, res.stderr[-3000:]


def test_lean_fmu_in_a_c_host_without_python_says_what_it_needs(lean_plant, c_host):
    """In the sandbox (no libpython anywhere): NULL, and a message naming what it tried."""
    box = sandbox.workdir()
    try:
        d = _unzip(lean_plant, box / "p")
        assert not (d / "resources" / "runtime").exists()
        host = shutil.copy(c_host, box / "fmi2_host")
        for p in [box, *box.rglob("*")]:
            p.chmod(p.stat().st_mode | 0o555)
        res = sandbox.run(alone_command(host, d, lean_plant, 1, STEP))
    finally:
        shutil.rmtree(box, ignore_errors=True)
    assert res.returncode == 4, res.stderr[-3000:]
    for needed in ["--runtime host", "Python host", "numpy", *lean_sonames()]:
        assert needed in res.stderr, (needed, res.stderr[-3000:])


def test_lean_fmu_on_a_python_without_numpy_says_so(lean_plant, c_host, tmp_path):
    """A libpython is found (here: the build interpreter's), but its Python has no numpy (a
    module first on PYTHONPATH hides the one installed there)."""
    d = _unzip(lean_plant, tmp_path / "p")
    (tmp_path / "hide").mkdir()
    (tmp_path / "hide" / "numpy.py").write_text("raise ImportError(\"No module named 'numpy'\")\n")
    env = {**CLEAN_ENV, "LD_LIBRARY_PATH": sysconfig.get_config_var("LIBDIR"), "PYTHONHOME": sys.base_prefix,
           "PYTHONPATH": str(tmp_path / "hide")}
    res = _run(c_host, lean_plant, d, env)
    assert res.returncode == 4, res.stderr[-3000:]
    assert "lean FMU (gsfmu build --runtime host)" in res.stderr and "numpy" in res.stderr, res.stderr[-3000:]


def test_lean_fmu_in_a_c_host_with_a_findable_libpython(lean_plant, c_host, tmp_path):
    """LD_LIBRARY_PATH finds the build interpreter's libpython, PYTHONPATH its numpy."""
    d = _unzip(lean_plant, tmp_path / "p")
    numpy_site = str(Path(np.__file__).parent.parent)
    env = {**CLEAN_ENV, "LD_LIBRARY_PATH": sysconfig.get_config_var("LIBDIR"), "PYTHONHOME": sys.base_prefix,
           "PYTHONPATH": numpy_site}
    res = _run(c_host, lean_plant, d, env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert _rows(res.stdout) == alone_fmpy_rows(lean_plant, N_STEPS, STEP)


def _libc_getenv(name: str):
    """The process environment as C code sees it (os.environ is a snapshot)."""
    libc = ctypes.CDLL(None)
    libc.getenv.restype = ctypes.c_char_p
    return libc.getenv(name.encode())


def _mapped_libpythons() -> set:
    return {line.split()[-1] for line in Path("/proc/self/maps").read_text().splitlines() if "libpython" in line}


@pytest.mark.parametrize("runtime", ["bundled", "host"])
def test_a_python_host_is_left_alone(built_fmus, lean_plant, runtime):
    """Environment, mapped libpython, sys.path and importable names as before; results as a C host's."""
    fmu = built_fmus["AuvPlant"] if runtime == "bundled" else lean_plant
    env, libs, path, modules = (_libc_getenv("PYTHONHOME"), _mapped_libpythons(), list(sys.path),
                                set(sys.modules))
    rows = alone_fmpy_rows(fmu, N_STEPS, STEP)
    assert (_libc_getenv("PYTHONHOME"), _mapped_libpythons(), sys.path) == (env, libs, path)
    new = {m.split(".")[0] for m in set(sys.modules) - modules}
    assert all(m.startswith("gsfmu_AuvPlant_") for m in new if m.startswith(("gsfmu", "pythonfmu"))), new
    assert len(rows) == N_STEPS


NO_NUMPY = textwrap.dedent('''\
    import sys
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    sys.modules["numpy"] = None            # from here on this host has no numpy (fmpy keeps its own)
    s.instantiate()
    ''')


def test_a_lean_fmu_in_a_python_host_without_numpy_gets_a_clear_error(lean_plant, tmp_path):
    """A lean FMU has no runtime to run in a server process (a self-contained one does:
    tests/fmu/test_proxy.py)."""
    script = tmp_path / "no_numpy.py"
    script.write_text(NO_NUMPY)
    res = subprocess.run([sys.executable, str(script), str(lean_plant)], capture_output=True,
                         text=True, timeout=120, check=False)
    out = res.stdout + res.stderr
    assert res.returncode != 0
    assert "AuvPlant.fmu cannot start in this Python" in out and "pip install numpy" in out, out[-3000:]


def test_shim_binaries_need_linux_x86_64_and_gcc(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))            # no gcc on PATH
    with pytest.raises(HostLoadError, match="gcc"):
        shim_binaries(b"\x7fELF", "AuvPlant", "AuvPlant")


def test_build_json_and_entry_name_the_private_package(built_fmus):
    with zipfile.ZipFile(built_fmus["AuvPlant"]) as zf:
        info = json.loads(zf.read("resources/gsfmu_build.json"))
        entry = zf.read("resources/slavemodule.txt").decode().strip()
        names = zf.namelist()
    assert entry == info["package"] + "_fmu" and f"resources/{entry}.py" in names
    assert f"resources/{info['package']}/fmu/plant.py" in names
    assert info["runtime"] == "bundled" and info["python"] == ".".join(map(str, sys.version_info[:3]))


# ---------------------------------------------------------------------------- as third-party tools call it
# fmi2_tool (tests/support/c_host/fmi2_tool.c) calls the FMUs the way FMUComplianceChecker and fmusim
# do, and the corner cases FMI 2.0 defines; it prints one "key values..." line per observation.
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
FMI2_TRUE, FMI2_FALSE = 1, 0


@pytest.fixture(scope="module")
def tool(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_tool", tmp_path_factory.mktemp("fmi2_tool"))


@pytest.fixture(scope="module")
def unzipped(built_fmus, tmp_path_factory) -> dict:
    """name -> (unzipped folder, model description) of each FMU, unzipped once."""
    from fmpy import read_model_description
    root = tmp_path_factory.mktemp("unzipped")
    return {name: (_unzip(fmu, root / name), read_model_description(str(fmu))) for name, fmu in built_fmus.items()}


def _tool(tool, unzipped, name, *args, guid=None, timeout=300):
    d, md = unzipped[name]
    res = subprocess.run([str(tool), str(d), md.coSimulation.modelIdentifier, guid or md.guid, *map(str, args)],
                         env=CLEAN_ENV, capture_output=True, text=True, timeout=timeout, check=False)
    assert res.returncode == 0, res.stderr[-3000:]
    seen = {}
    for line in res.stdout.splitlines():
        key, *values = line.split()
        seen.setdefault(key, []).append(values)
    return seen, res.stderr


def _vr(unzipped, name, variable) -> int:
    return next(v.valueReference for v in unzipped[name][1].modelVariables if v.name == variable)


def test_fmucheck_stepping_runs_every_fmu_to_the_stop_time(tool, unzipped):
    """fmuCheck's default: stopTime / 500 steps over the DefaultExperiment (0.4 s over 200 s),
    stopping at the first non-OK doStep whose fmi2Terminated is true.  The plant and the
    reference reach the stop time; the controller refuses the 0.4 s step (above max_step, with
    max_step.enforce set) with fmi2Discard and says it is not terminated, and a shorter retry
    is accepted at every point."""
    stop = float(unzipped["AuvPlant"][1].defaultExperiment.stopTime)
    h = stop / 500
    for name in ("AuvPlant", "TrajectoryReference"):
        seen, err = _tool(tool, unzipped, name, "steps", h, stop)
        (t_end, n_ok), = seen["end"]
        assert "dostep" not in seen and int(n_ok) == 500, err[-2000:]
        assert float(t_end) == pytest.approx(stop, rel=1e-12)
    enforce = _vr(unzipped, "GainScheduledController", "max_step.enforce")
    seen, err = _tool(tool, unzipped, "GainScheduledController", "steps", h, stop, "setb", enforce, 1, "retry", h / 4)
    assert {int(s) for _, s in seen["dostep"]} == {DISCARD}
    assert seen["terminated"][0] == [str(OK), str(FMI2_FALSE)] and len(set(map(tuple, seen["terminated"]))) == 1
    assert seen["dostepstatus"][0] == [str(OK), str(OK)]            # never pending
    assert float(seen["lastsuccessful"][0][1]) == 0.0                # the refused step did not advance
    assert seen["otherkinds"][0] == [str(DISCARD)] * 4               # kinds these getters do not have
    assert "status kind" in err and "max_step" in err
    assert all(int(s) == OK for _, s in seen["retry"])
    (t_end, n_ok), = seen["end"]
    assert float(t_end) == pytest.approx(stop, rel=1e-12) and int(n_ok) == len(seen["retry"]) == round(stop / (h / 4))


def test_a_one_second_step_is_taken_by_the_plant_and_the_reference(tool, unzipped):
    for name in ("AuvPlant", "TrajectoryReference"):
        seen, err = _tool(tool, unzipped, name, "steps", 1.0, 20.0)
        assert "dostep" not in seen and seen["end"] == [["20", "20"]], err[-2000:]


@pytest.mark.parametrize("case", ["guid", "type", "resources of another FMU", "guid of the resources"])
def test_instantiate_refuses_what_is_not_this_fmu_with_a_reason(tool, unzipped, case, tmp_path):
    """NULL and a logged reason, never another FMU's code: a GUID other than the FMU's own,
    model exchange, another FMU's resources (its slavemodule.txt names another module), or
    a copy of the FMU's resources beside another modelDescription.xml (another GUID)."""
    plant, ctl = unzipped["AuvPlant"], unzipped["GainScheduledController"]
    own = f"file://{plant[0]}/resources"
    if case == "guid":
        args, needle = (ctl[1].guid, 1, own), f"fmuGUID {ctl[1].guid} is not this FMU's GUID {plant[1].guid}"
    elif case == "type":
        args, needle = (plant[1].guid, 0, own), "fmuType 0 is not fmi2CoSimulation"
    elif case == "resources of another FMU":
        args, needle = (plant[1].guid, 1, f"file://{ctl[0]}/resources"), "belongs to another FMU"
    else:
        shutil.copytree(plant[0] / "resources", tmp_path / "x" / "resources", symlinks=True,
                        ignore=shutil.ignore_patterns("runtime"))
        shutil.copy(ctl[0] / "modelDescription.xml", tmp_path / "x" / "modelDescription.xml")
        args, needle = (plant[1].guid, 1, f"file://{tmp_path}/x/resources"), f"has the GUID {ctl[1].guid}"
    seen, err = _tool(tool, unzipped, "AuvPlant", "instantiate", *args)
    assert seen["instance"] == [["NULL"]]
    assert needle in err, err[-2000:]
    seen, err = _tool(tool, unzipped, "AuvPlant", "instantiate", plant[1].guid, 1, own)
    assert seen["instance"] == [["OK"]], err[-2000:]                 # the right arguments work


def test_null_pointers_and_bad_strings_are_errors_or_no_ops(tool, unzipped):
    """fmi2FreeFMUstate of NULL or of *state == NULL: a no-op (fmi2OK); fmi2SetFMUstate(NULL)
    and fmi2SetString of NULL or of bytes that are not UTF-8: fmi2Error with a message naming
    the value reference; the instance then initializes and steps."""
    vr = _vr(unzipped, "AuvPlant", "perturbation")
    seen, err = _tool(tool, unzipped, "AuvPlant", "nulls", vr)
    assert seen["free_null_pointer"] == seen["free_null_state"] == [[str(OK)]]
    assert seen["set_null_state"] == seen["setstring_null"] == seen["setstring_not_utf8"] == [[str(ERROR)]]
    assert f"value reference {vr} is a NULL pointer" in err and f"value reference {vr} is not valid UTF-8" in err
    assert "fmi2SetFMUstate: the FMU state is NULL" in err
    assert seen["step_after"] == [[str(OK)]]


@pytest.mark.parametrize("name,output", [("AuvPlant", "p.y"), ("TrajectoryReference", "ref.p.x")])
def test_get_fmu_state_into_an_existing_state_updates_that_state(tool, unzipped, name, output):
    """The handle stays the same, and it holds the newer state: setting it restores the value
    at the second fmi2GetFMUstate (bitwise), and the same steps from it give the same value."""
    seen, err = _tool(tool, unzipped, name, "states", _vr(unzipped, name, output))
    assert seen["same_handle"] == [["1"]], err[-2000:]
    y0, y1, y2, restored = (float(v) for v in seen["values"][0])
    assert len({y0, y1, y2}) == 3                          # the output moves, so the check can fail
    assert restored == y1
    assert float(seen["replayed"][0][0]) == y2
    assert seen["freed_is_null"] == [["1"]]


RSS_PER_100_CYCLES_KB = 1.0      # the bound asked of the FMUs (VmRSS, after warm-up)


def test_instantiate_free_cycles_do_not_grow_resident_memory(tool, unzipped):
    """1000 instantiate / initialize / step / free cycles of the plant in a C host, after 2000
    to warm up (the allocators take about that long to settle): VmRSS grows by at most 1 kB
    per 100 cycles (before the fixes: about 280 kB)."""
    seen, err = _tool(tool, unzipped, "AuvPlant", "cycles", 2000, 1000, timeout=600)
    before, after = (int(v) for v in seen["rss"][0])
    assert (after - before) / 10 <= RSS_PER_100_CYCLES_KB, (before, after)


@pytest.mark.parametrize("name", ["AuvPlant", "GainScheduledController"])
def test_fmu_state_cycles_do_not_grow_resident_memory(tool, unzipped, name):
    """1000 cycles of get (new), set, get (into it), serialize, deserialize (into it), set and
    free of the FMU state, after 2000 to warm up: VmRSS grows by at most 1 kB per 100 cycles
    (before the shim's own state handles: about 1.1 MB).  The allocators settle as for
    instantiate / free: the controller, after only 100 cycles, grew 204 kB over the next 1000
    and 380 kB over the next 3000, after 2000 cycles 0 kB over 3000 (a settling step, not a
    growth per cycle)."""
    seen, err = _tool(tool, unzipped, name, "statecycles", 2000, 1000, timeout=600)
    before, after = (int(v) for v in seen["rss"][0])
    assert (after - before) / 10 <= RSS_PER_100_CYCLES_KB, (before, after)


@pytest.mark.parametrize("variable,value", [("solver.max_substep", 1e-5), ("actuators.fin_time_constant", 1e-5),
                                            ("actuators.propeller_time_constant", 1e-5)])
def test_parameters_that_would_make_a_step_unboundedly_costly_are_refused(tool, unzipped, variable, value):
    """Each of them sets the plant's RK4 substep: a value below its bound is fmi2Error with a
    message giving the allowed range, read here from the modelDescription.xml."""
    var = next(v for v in unzipped["AuvPlant"][1].modelVariables if v.name == variable)
    assert var.min is not None and value < float(var.min)
    seen, err = _tool(tool, unzipped, "AuvPlant", "setreal", var.valueReference, value)
    assert seen["status"] == [[str(ERROR)]]
    assert f"'{variable}'" in err and "must be in" in err and repr(float(var.min)) in err, err[-2000:]
