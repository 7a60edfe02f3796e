"""The FMUs are self-contained artifacts: they run where they are dropped.

- In a sandbox that hides the build machine's Python (its home, the checkout, the venv, /tmp
  and every Python installation; :mod:`sandbox`), as an unprivileged user with an empty
  environment, a C host runs each FMU alone and the closed loop of the three over the 200 s
  S-manoeuvre, with results equal to the gsfmu master's (fmpy, build venv) to 1e-12.
- Python hosts of CPython 3.10, 3.12 and 3.13 (venvs with fmpy only) give the same results on
  their own interpreter and numpy, and their sys.path is what it was.
- Two builds from two source trees run side by side in one process, each its own code.
- No path of the build machine is left in the FMU, which says what it needs of the machine.
"""
import os
import re
import shutil
import stat
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from support import sandbox
from support.fmi_util import alone_command, alone_fmpy_rows, compile_c_host
from support.loop_spec import master_reference, parse_rows, unpack, write_spec
from support.python_hosts import host_python

from gsfmu.cosim.wiring import MODELS

ROOT = Path(__file__).resolve().parents[2]
LOOP = Path(__file__).resolve().parents[1] / "support" / "hosts" / "fmpy_loop.py"
TOL = 1e-12                     # "equal": the same operations on the same numbers
PRIVATE = re.compile(r"^gsfmu_[A-Za-z]+_[0-9a-f]{12}(_fmu)?$")


@pytest.fixture(scope="module")
def c_hosts(tmp_path_factory):
    d = tmp_path_factory.mktemp("c_hosts")
    return {n: compile_c_host(n, d) for n in ("fmi2_host", "fmi2_loop")}


@pytest.fixture(scope="module")
def run_10ms(built_fmus):
    """The gsfmu master's S-manoeuvre, fixed 10 ms, Gauss-Seidel: (params, steps, t, values)."""
    _, params, steps, t, values = master_reference(built_fmus, 0.01)
    return params, steps, t, values


@pytest.fixture(scope="module")
def run_50ms(built_fmus):
    _, params, steps, t, values = master_reference(built_fmus, 0.05)
    return params, steps, t, values


@pytest.fixture
def box():
    d = sandbox.workdir()
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _spec(built_fmus, run, where: Path) -> Path:
    params, steps, _, _ = run
    unpacked = {n: unpack(built_fmus[m], where / m) for n, m in MODELS.items()}
    spec = write_spec(where / "spec.tsv", unpacked, params, steps)
    spec.chmod(0o644)
    return spec


def _assert_same_run(rows: np.ndarray, run) -> None:
    _, steps, t, values = run
    assert rows.shape == (len(steps), values.shape[1] + 1)
    np.testing.assert_array_equal(rows[:, 0], t[1:])                 # the same communication points
    dev = np.abs(rows[:, 1:] - values[1:]).max()
    assert dev <= TOL, f"max deviation from the gsfmu master {dev:.3g}"


def test_sandboxed_c_host_runs_the_closed_loop_as_the_master(built_fmus, c_hosts, run_10ms, box):
    loop = shutil.copy(c_hosts["fmi2_loop"], box / "fmi2_loop")
    spec = _spec(built_fmus, run_10ms, box)
    r = sandbox.run([str(loop), str(spec)], timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = parse_rows(r.stdout)
    _assert_same_run(rows, run_10ms)
    # and it is the S-manoeuvre, tracked: the vehicle ends within 1 cm of the reference
    p, p_ref = rows[-1, 1:4], rows[-1, -3:]
    assert np.linalg.norm(p - p_ref) < 0.01 and rows[-1, 0] == pytest.approx(200.0)


@pytest.mark.parametrize("name", sorted(MODELS.values()))
def test_sandboxed_c_host_runs_each_fmu_alone_as_fmpy(built_fmus, c_hosts, name, box):
    host = shutil.copy(c_hosts["fmi2_host"], box / "fmi2_host")
    unzipped = unpack(built_fmus[name], box / name)
    r = sandbox.run(alone_command(host, unzipped, built_fmus[name], 200, 0.05))
    assert r.returncode == 0, r.stderr[-3000:]
    rows = parse_rows(r.stdout)
    np.testing.assert_allclose(rows, alone_fmpy_rows(built_fmus[name], 200, 0.05), rtol=0, atol=TOL)


@pytest.mark.parametrize("minor", [10, 12, 13])
def test_python_host_of_another_version_gives_the_same_results(built_fmus, run_50ms, minor, tmp_path):
    """On the host's interpreter and numpy; sys.path unchanged; with scipy in the host (3.12),
    the host's own ``import scipy.linalg`` works after the FMUs ran (it picked up the build
    venv's scipy when the FMUs appended it to sys.path)."""
    packages = ("fmpy", "scipy") if minor == 12 else ("fmpy",)
    python = host_python(minor, packages)
    spec = _spec(built_fmus, run_50ms, tmp_path)
    extra = ["--import-after", "scipy.linalg"] if "scipy" in packages else []
    r = subprocess.run([str(python), str(LOOP), str(spec), *extra], capture_output=True, text=True, timeout=900,
                       env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr[-3000:]
    _assert_same_run(parse_rows(r.stdout), run_50ms)
    assert "#sys.path-unchanged=True" in r.stdout
    assert ("#imported=scipy.linalg" in r.stdout) == bool(extra)
    new = [m for m in r.stdout.split("#new-top-level-modules=")[1].split()[0].split(",") if m]
    assert "pythonfmu" not in new and all(PRIVATE.match(m) for m in new if m.startswith("gsfmu")), new


# A plant whose weight and buoyancy are 10 % larger: a different surge response to the same commands.
CHANGED_CONSTANT = ("    W: float = 53400.0             # N, weight", "    W: float = 58740.0             # N, weight")

TWO_PLANTS = textwrap.dedent('''\
    import sys
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave
    slaves = []
    for k, fmu in enumerate(sys.argv[1:]):
        md = read_model_description(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"plant{k}")
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode()
        s.setReal([vr["initial.nu.u"], vr["cmd.n"]], [2.0, 1500.0]); s.exitInitializationMode()
        slaves.append((s, vr))
    t = 0.0
    for _ in range(100):
        for s, _ in slaves:
            s.doStep(t, 0.1)
        t += 0.1
    for s, vr in slaves:
        print(repr(s.getReal([vr["nu.u"], vr["p.x"], vr["p.z"]])))
    ''')


def test_two_builds_of_different_sources_run_side_by_side(built_fmus, tmp_path):
    tree = tmp_path / "other"
    shutil.copytree(ROOT / "src", tree, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    params = tree / "gsfmu" / "model" / "params.py"
    text = params.read_text()
    assert CHANGED_CONSTANT[0] in text, "the constant this test changes moved: update CHANGED_CONSTANT"
    params.write_text(text.replace(*CHANGED_CONSTANT))
    env = {**os.environ, "PYTHONPATH": str(tree)}
    build = "import sys; from gsfmu.fmu.build.build import build_fmu; build_fmu('AuvPlant', sys.argv[1], runtime='host')"
    subprocess.run([sys.executable, "-c", build, str(tmp_path / "out")], check=True, env=env, cwd=tmp_path)
    other, ours = tmp_path / "out" / "AuvPlant.fmu", built_fmus["AuvPlant"]
    script = tmp_path / "two_plants.py"
    script.write_text(TWO_PLANTS)

    def run(*fmus):
        r = subprocess.run([sys.executable, str(script), *map(str, fmus)], capture_output=True, text=True,
                           cwd=tmp_path, check=False)
        assert r.returncode == 0, r.stderr[-3000:]
        return [eval(line) for line in r.stdout.split("\n") if line]          # noqa: S307 (lists of floats)

    together = run(ours, other)
    assert together == run(ours) + run(other)            # each as in a process of its own
    assert together[0] != together[1]                    # and they are two different plants


def _elves(fmu: Path) -> dict:
    with zipfile.ZipFile(fmu) as zf:
        return {n: zf.read(n) for n in zf.namelist() if ".so" in n.rsplit("/", 1)[-1]}


def _inner(fmu: Path):
    """(archive member, inner name or None, bytes) of every file, zips inside the FMU unpacked."""
    import io
    with zipfile.ZipFile(fmu) as zf:
        for name in zf.namelist():
            data = zf.read(name)
            yield name, None, data
            if name.endswith(".zip"):
                with zipfile.ZipFile(io.BytesIO(data)) as inner:
                    for n in inner.namelist():
                        yield name, n, inner.read(n)


@pytest.mark.parametrize("name", sorted(MODELS.values()))
def test_no_path_of_the_build_machine_is_left_in_the_fmu(built_fmus, name):
    """Byte code carries relative source paths; run paths are $ORIGIN-relative.  Allowed: the
    compile-time prefix inside libpython and _sysconfigdata (the sandbox run shows that
    neither is used: both name folders that are hidden there)."""
    places = {"checkout": ROOT, "venv": Path(sys.prefix), "interpreter": Path(sys.base_prefix),
              "executable": Path(sys.executable).resolve().parent, "home": Path.home()}
    needles = {k: re.compile(re.escape(os.fsencode(str(p))) + rb"(?=[/\0'\"\s:;]|$)") for k, p in places.items()}
    found = []
    for member, inner, data in _inner(built_fmus[name]):
        allowed = (re.search(r"resources/runtime/lib/libpython3\.\d+\.so", member) and inner is None
                   or inner is not None and Path(inner).name.startswith("_sysconfigdata"))
        for what, rx in needles.items():
            if rx.search(data) and not allowed:
                found.append((member, inner, what))
    assert not found, found


@pytest.mark.parametrize("name", sorted(MODELS.values()))
def test_the_fmu_says_what_it_needs_and_ships_only_linux64(built_fmus, name, tmp_path):
    fmu = built_fmus[name]
    assert stat.S_IMODE(fmu.stat().st_mode) == 0o644
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
    assert not any(n.startswith("resources/pythonfmu/") for n in names)     # vendored under the private name
    platform = root.find("VendorAnnotations/Tool[@name='gsfmu']/Platform")
    assert platform.get("os") == "linux" and platform.get("arch") == "x86_64"
    # the highest glibc symbol version any shipped binary asks for, read by objdump (not readelf)
    versions = []
    for k, data in enumerate(_elves(fmu).values()):
        (tmp_path / str(k)).write_bytes(data)
        out = subprocess.run(["objdump", "-T", str(tmp_path / str(k))], capture_output=True, check=True).stdout
        versions += [tuple(map(int, v.split(b"."))) for v in re.findall(rb"\(GLIBC_([0-9.]+)\)", out)]
    assert platform.get("glibc") == ".".join(map(str, max(versions)))
    here = tuple(map(int, os.confstr("CS_GNU_LIBC_VERSION").split()[1].split(".")))
    assert max(versions) <= here                                          # and it runs here
    assert f"glibc >= {platform.get('glibc')}" in root.get("description")
