"""gsfmu export: SSP / OSP files that libcosim runs, FMI cross-check folders, and agreement
between libcosim and the gsfmu (fmpy) master in the same coupling scheme."""
from __future__ import annotations

import ast
import re
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from support import thirdparty

import gsfmu.export as E
import gsfmu.export.osp as osp
import gsfmu.export.ssp as ssp
import gsfmu.results.metrics as metrics
from gsfmu.cosim.wiring import MODELS, ORDER, breakpoints, connections
from gsfmu.master.algorithms import FixedStep
from gsfmu.master.execution import Execution
from gsfmu.master.observers import Recorder
from gsfmu.master.slave import Slave
from gsfmu.scenario.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = ROOT / "scenarios" / "s_manoeuvre.toml"
POS, REF = metrics.POSITION, metrics.REFERENCE_POSITION
FIXED_STEPS = 20000                    # 200 s at 10 ms


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(S_MANOEUVRE)


@pytest.fixture(scope="module")
def exported(scenario, built_fmus, tmp_path_factory):
    return E.export(scenario, built_fmus, tmp_path_factory.mktemp("dist") / scenario.name)


def _fmpy_run(scenario, fmus, scheme, stop=None, params=None, order=ORDER):
    """(t, p, p_R) of the gsfmu master, fixed 10 ms."""
    params = params or E.scenario_parameters(scenario)
    rec = Recorder(POS + REF)
    ex = Execution([Slave(n, fmus[MODELS[n]], params[n]) for n in order], connections(), [rec],
                   scheme=scheme)
    stop = scenario.stop_time if stop is None else stop
    try:
        ex.run(FixedStep(0.01), 0.0, stop, breakpoints=breakpoints(scenario))
    finally:
        ex.free()
    d = rec.array()
    return np.array(rec.t), d[:, :3], d[:, 3:]


@pytest.fixture(scope="module")
def fmpy_jacobi(scenario, built_fmus):
    return _fmpy_run(scenario, built_fmus, "jacobi")


def _libcosim(config, scenario, ssp=False):
    r = thirdparty.run_libcosim(config, scenario.stop_time, POS + REF, ssp=ssp)
    return r.t, r.columns(POS), r.columns(REF), r.steps


# libcosim vs the fmpy master in Jacobi mode: measured 7.3e-11 m, all of it from their clocks
# (libcosim counts integer nanoseconds, the fmpy master adds floats: 3.6e-11 s apart at most)
# times |p_dot| = 2 m/s; bound 1e-10 m.
JACOBI_TOL_M = 1e-10


def _assert_same_trajectory(lc, fm, tol=JACOBI_TOL_M):
    t, p = lc[0], lc[1]
    assert len(t) == len(fm[0]) == FIXED_STEPS + 1
    assert np.max(np.abs(t - fm[0])) < 1e-9
    dev = np.max(np.linalg.norm(p - fm[1], axis=1))
    assert dev <= tol, f"libcosim and the fmpy master (Jacobi) differ by {dev:.3g} m"


# --------------------------------------------------------------------------- the master's Jacobi option

def test_jacobi_scheme_does_not_depend_on_slave_order(scenario, built_fmus):
    """Jacobi: every slave steps from the outputs at t_k, so listing the slaves in another
    order gives the same trajectory, bit for bit; Gauss-Seidel does not (the controller's
    command reaches the plant one step earlier when the controller is listed first).  The
    vehicle starts 1 m off the path so that the commands change from the first step."""
    params = E.scenario_parameters(scenario)
    params["plant"]["initial.p.y"] += 1.0
    rev = tuple(reversed(ORDER))
    run = lambda scheme, order: _fmpy_run(scenario, built_fmus, scheme, stop=2.0, params=params, order=order)[1]  # noqa: E731
    assert np.array_equal(run("jacobi", ORDER), run("jacobi", rev))
    gs = run("gauss-seidel", ORDER), run("gauss-seidel", rev)
    assert np.max(np.abs(gs[0] - gs[1])) > 1e-9


def test_unknown_scheme_is_rejected():
    with pytest.raises(ValueError, match="scheme must be one of"):
        Execution([], [], scheme="seidel")


# --------------------------------------------------------------------------- libcosim runs the files

def test_libcosim_fixed_step_osp_file_matches_fmpy_master(exported, scenario, fmpy_jacobi):
    """libcosim's fixed-step algorithm is Jacobi: from OspSystemStructure.xml (10 ms) it must
    reproduce the fmpy master in Jacobi mode to JACOBI_TOL_M over the whole S-manoeuvre."""
    _assert_same_trajectory(_libcosim(exported["osp_fixed"], scenario), fmpy_jacobi)


def test_libcosim_runs_the_ssp_with_its_parameter_bindings(exported, scenario, fmpy_jacobi, built_fmus):
    """From the SSP archive (SystemStructure.ssd) libcosim applies the parameter bindings:
    the bound initial state differs from the FMU's start values (a tool ignoring the
    bindings would start at 1.5 m/s and from zero commands), and the run agrees with the
    fmpy master to JACOBI_TOL_M."""
    from fmpy import read_model_description
    start = {v.name: v.start for v in read_model_description(str(built_fmus["AuvPlant"])).modelVariables}
    bound = E.scenario_parameters(scenario)["plant"]
    assert float(start["initial.nu.u"]) != pytest.approx(bound["initial.nu.u"], abs=0.1)
    _assert_same_trajectory(_libcosim(exported["ssp"], scenario, ssp=True), fmpy_jacobi)


@pytest.fixture(scope="module")
def ecco_run(exported, scenario):
    return _libcosim(exported["osp_ecco"], scenario)


def test_libcosim_ecco_completes_the_s_manoeuvre(ecco_run, scenario, fmpy_jacobi):
    """ECCO (variable step, no rollback) reaches the stop time in fewer macro steps than
    fixed 10 ms (measured 12995 against 20000, bound 14000), and its end-of-segment errors
    differ from those of the fixed-step Jacobi run (the same coupling, fixed 10 ms) by at
    most 0.2 cm (measured 0.10 cm, at 140 s)."""
    t, p, pr, steps = ecco_run
    assert t[-1] >= scenario.stop_time
    assert steps <= 14000
    ecco = metrics.segment_end_errors(scenario, t, p, pr)
    fixed = metrics.segment_end_errors(scenario, *fmpy_jacobi)
    worst = max(abs(a - b) for a, b in zip(ecco, fixed))
    assert worst <= 0.002, f"ECCO {ecco} vs fixed 10 ms {fixed} (m)"


def test_libcosim_ecco_meets_the_stepped_targets(ecco_run, scenario):
    """The tracking targets for the paper's step joints, in libcosim ECCO from the exported
    files: <= 1 cm at the ends of the 40 s segments, <= 10 cm at the ends of the 20 s ones
    (the scenario's [targets] say the same)."""
    t, p, pr, _ = ecco_run
    ends = metrics.segment_end_errors(scenario, t, p, pr)
    targets = [scenario.end_error_target(k) for k in range(len(ends))]
    assert targets == [0.01, 0.10, 0.10, 0.01, 0.10, 0.10, 0.01]
    assert all(e <= target for e, target in zip(ends, targets)), ends


# ECCO's run of the exported files with the reference paper table (gsfmu.control.reference_tables):
# every segment end and the peak error, m, measured on an AMD EPYC.  The same bound as the
# fmpy master's pins (tests/cosim/test_cosim.py PIN_TOL_M): with a shipped table only the
# simulation's arithmetic differs between machines (3e-12 m measured).
PINNED_ECCO = {"ends": [0.0, 0.06711552310154831, 0.06824711973116962, 2.358217013292109e-06, 0.022912679809052365,
                        0.0532677519639853, 3.5064717100271913e-06], "peak": 2.0246250633077114}


def test_libcosim_ecco_step_joint_errors_stay_at_the_pinned_values(ecco_run, scenario):
    """Pinned (tighter than the targets above): ECCO's errors at every segment end and its
    peak error within PIN_TOL_M of PINNED_ECCO.  An issue that changes these figures on
    purpose moves the pins in the same commit."""
    from support.pins import PIN_TOL_M
    t, p, pr, _ = ecco_run
    ends = metrics.segment_end_errors(scenario, t, p, pr)
    durations = [b.t_start - a.t_start for a, b in zip(scenario.segments, scenario.segments[1:])]
    assert durations + [scenario.stop_time - scenario.segments[-1].t_start] == [40, 20, 20, 40, 20, 20, 40]
    peak = float(np.max(np.linalg.norm(p - pr, axis=1)))
    assert np.all(np.abs(np.array(ends) - PINNED_ECCO["ends"]) <= PIN_TOL_M), \
        f"ends {list(map(float, ends))!r} peak {peak!r}, pinned {PINNED_ECCO!r}"
    assert abs(peak - PINNED_ECCO["peak"]) <= PIN_TOL_M, f"peak {peak!r}, pinned {PINNED_ECCO['peak']!r}"


@pytest.fixture(scope="module")
def ramped_exported(built_fmus, tmp_path_factory):
    """(scenario, files) of the ramped S-manoeuvre: every FMU has a bound value that differs
    from its start value there (the ramp duration, the initial speed and propeller speed)."""
    sc = load_scenario(ROOT / "scenarios" / "s_manoeuvre_ramped.toml")
    return sc, E.export(sc, built_fmus, tmp_path_factory.mktemp("dist") / sc.name, cross_check=False)


def test_libcosim_ecco_meets_the_ramped_targets(ramped_exported):
    """The tracking targets on Table I with 6 s ramps at the joints: ECCO, from the exported
    files (the ramp is a TrajectoryReference parameter bound there), ends the 20 s segments
    within 5 cm and the 40 s ones within 1 cm, in fewer steps than fixed 10 ms."""
    sc, files = ramped_exported
    t, p, pr, steps = _libcosim(files["osp_ecco"], sc)
    assert t[-1] >= sc.stop_time and steps < FIXED_STEPS
    ends = metrics.segment_end_errors(sc, t, p, pr)
    targets = [sc.end_error_target(k) for k in range(len(ends))]
    assert targets == [0.01, 0.05, 0.05, 0.01, 0.05, 0.05, 0.01]
    assert all(e <= target for e, target in zip(ends, targets)), ends


# --------------------------------------------------------------------------- ecos runs the SSP

@pytest.fixture(scope="module")
def ecos():
    """ecospy's EcosSimulation class, or a skip saying why it cannot be imported (its
    libecosc needs Debian's libtbb12, which .ci/run installs)."""
    try:
        from ecospy.EcosSimulation import EcosSimulation
    except (ImportError, OSError) as exc:         # OSError: libecosc.so's dependencies missing
        pytest.skip(f"ecospy cannot be imported ({type(exc).__name__}: {exc})")
    return EcosSimulation


def test_one_ecos_init_applies_every_binding_of_the_ssd(ecos, ramped_exported, built_fmus):
    """ecos applies one of the SSD's parameter sets per init, by name: the exported SSD's
    single set carries every component's bindings, so after ``init(parameter_set=NAME)``
    each bound parameter of all three FMUs reads back its bound value (in each FMU at least
    one of them differs from the FMU's start value, so a component left out would show)."""
    from fmpy import read_model_description
    sc, files = ramped_exported
    assert thirdparty.ssp_parameter_set_names(files["ssp"]) == [sc.name]
    params = E.scenario_parameters(sc)
    with ecos(step_size=E.FIXED_STEP, ssp_path=str(files["ssp"])) as sim:
        assert sim.init(parameter_set=sc.name)
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool,
                   "String": sim.get_string}
        for slave, model in MODELS.items():
            variables = {v.name: v for v in read_model_description(str(built_fmus[model])).modelVariables}
            changed = 0
            for name, value in params[slave].items():
                var = variables[name]
                assert getters[var.type](f"{slave}::{name}") == value, f"{slave}.{name}"
                changed += {"Real": float, "Integer": int, "Boolean": lambda s: s == "true",
                            "String": str}[var.type](var.start) != value
            assert changed, f"no bound value of {slave} differs from its start value"
        sim.terminate()


def test_ecos_runs_the_exported_ssp_as_the_fmpy_master_in_jacobi_mode(ecos, exported, scenario, fmpy_jacobi):
    """ecos's fixed step is Jacobi: from the SSP as exported (its parameter set applied by
    name) it reproduces the gsfmu master's Jacobi run to 1e-9 m over the S-manoeuvre,
    although its clock drifts off the communication points (it adds 0.01 to a float: 3.4e-12
    s short of 60 s at step 6000).  Before the reference's switch tolerance the drift made
    it switch segments one step late, 4.3e-7 m off; what the drift itself moves is
    |p_dot| 4e-11 s ~ 1e-10 m."""
    run = thirdparty.run_ecos(exported["ssp"], scenario.stop_time, POS + REF)
    assert run.steps == FIXED_STEPS
    _assert_same_trajectory((run.t, run.columns(POS)), fmpy_jacobi, tol=1e-9)


def test_run_ecos_names_a_missing_parameter_set(exported, scenario):
    with pytest.raises(ValueError, match=f"no parameter set 'init'.*'{scenario.name}'"):
        thirdparty.run_ecos(exported["ssp"], 1.0, POS, parameter_set="init")


# --------------------------------------------------------------------------- schemas

def _ssd(exported) -> bytes:
    with zipfile.ZipFile(exported["ssp"]) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd"} | {f"resources/{m}.fmu" for m in MODELS.values()} <= names
        return z.read("SystemStructure.ssd")


def test_fmpy_simulates_the_exported_ssp_as_written(exported, scenario, fmpy_jacobi):
    """FMPy's own SSP master loads the archive unmodified (OMSimulator's annotation and the
    OSP one side by side) and runs it.  It ignores the SSD's parameter bindings
    (docs/interop.md), so the scenario's parameters are passed as its parameter set; it is then
    a Jacobi master at 10 ms like ours, but that it labels each row with its step's start time
    (row k holds the outputs at t_k + 10 ms) and takes its first step with all inputs 0.0: the
    controller's first sample then sees a vehicle at rest at the origin, and its integrators
    keep that increment for a while.  Compared one step shifted, the first 10 s stay within
    5 cm of the gsfmu master in Jacobi mode (measured: 2.8 cm in depth at 5 s, 5 mm at 10 s;
    with the parameters left to the SSD, as FMPy does, the run is 2 m off)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet
    params = E.scenario_parameters(scenario)
    ps = ParameterSet(parameters=[Parameter(name=f"{slave}.{name}", value=v) for slave, p in params.items()
                                  for name, v in p.items() if not isinstance(v, str)])
    h = E.FIXED_STEP
    res = simulate_ssp(str(exported["ssp"]), stop_time=10.0, step_size=h, parameter_set=ps)
    t, p = res["time"], np.column_stack([res[f"plant.p.{a}"] for a in "xyz"])
    t_ours, p_ours = fmpy_jacobi[0], fmpy_jacobi[1]
    assert t[-1] >= 10.0 - 2 * h and np.all(np.isfinite(p))
    t, p = t[:-1], p[:-1]                  # the last row's outputs lie past the runs' end
    ours = np.column_stack([np.interp(t + h, t_ours, p_ours[:, k]) for k in range(3)])
    dev = np.linalg.norm(p - ours, axis=1)
    assert dev[:3].max() <= 1e-4, dev[:3]         # the first steps: the one-step shift is right
    assert dev.max() <= 0.05, f"FMPy's SSP run is {dev.max():.3g} m from the gsfmu master"


def test_ssd_validates_against_the_ssp_1_0_schema(exported):
    from lxml import etree
    schema = ssp.ssp_schema()
    doc = etree.fromstring(_ssd(exported))
    schema.assertValid(doc)
    # The inline parameter sets are checked too: a non-number Real value is rejected.
    bad = etree.fromstring(_ssd(exported))
    real = bad.find(f".//{{{ssp.SSV_NS}}}Real")
    real.set("value", "fast")
    assert not schema.validate(bad)


def test_ssd_binds_the_scenario(exported, scenario):
    """Every parameter gsfmu.cosim.run sets is bound in the SSD, with its value, but for String
    values equal to the FMU's start value (OMSimulator imports no String binding); no String
    is left for the S-manoeuvre, so OMSimulator reads every binding of it."""
    from lxml import etree

    from gsfmu.fmu.interface import INTERFACES
    doc = etree.fromstring(_ssd(exported))
    ns = {"ssd": ssp.SSD_NS, "ssv": ssp.SSV_NS}
    for slave, params in E.scenario_parameters(scenario).items():
        comp = doc.find(f".//ssd:Component[@name='{slave}']", ns)
        bound = {p.get("name"): p[0].get("value") for p in comp.iterfind(".//ssv:Parameter", ns)}
        start = {v.name: v.start for v in INTERFACES[MODELS[slave]] if v.type == "String"}
        left_out = {k for k, v in params.items() if k in start and v == start[k]}
        assert set(bound) == set(params) - left_out
        assert not any(k in start for k in bound), bound
        connectors = {c.get("name") for c in comp.iterfind("ssd:Connectors/ssd:Connector", ns)}
        assert not left_out & connectors
        for k, v in params.items():
            if isinstance(v, float):
                assert float(bound[k]) == v
    conns = doc.findall(".//ssd:Connection", ns)
    assert len(conns) == len(connections())
    # OMSimulator's system type: a fixed-step ("weakly coupled") master at the file's step.
    master = doc.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                      "oms:SimulationInformation/oms:FixedStepMaster",
                      {**ns, "ssc": ssp.SSC_NS, "oms": ssp.OMS_NS})
    assert master is not None and float(master.get("stepSize")) == E.FIXED_STEP
    # One parameter set for the whole scenario (ecos applies one name per init).
    assert {ps.get("name") for ps in doc.iterfind(".//ssv:ParameterSet", ns)} == {scenario.name}


def test_osp_files_validate_against_libcosims_schema(exported):
    """The OSP XSD libcosim validates with is embedded in libcosimpy's libcosimc; both files
    pass it (and a misspelt element does not)."""
    from lxml import etree
    text = thirdparty.osp_schema_text()
    assert text is not None, "the OSP schema was not found in libcosimpy's libcosimc"
    schema = etree.XMLSchema(etree.fromstring(text))
    for key in ("osp_fixed", "osp_ecco"):
        schema.assertValid(etree.parse(str(exported[key])))
    bad = etree.parse(str(exported["osp_ecco"]))
    bad.find(f".//{{{osp.OSP_NS}}}SafetyFactor").tag = f"{{{osp.OSP_NS}}}Safety"
    assert not schema.validate(bad)


def test_ecco_file_declares_the_power_bond(exported):
    from lxml import etree
    doc = etree.parse(str(exported["osp_ecco"]))
    ns = {"o": osp.OSP_NS}
    assert doc.findtext("o:Algorithm", namespaces=ns) == "ecco"
    bonded = doc.findall(".//o:VariableConnection[@powerBond='surge']", ns)
    ends = {tuple((v.get("simulator"), v.get("name"), v.get("causality")) for v in c) for c in bonded}
    assert ends == {(("plant", "nu.u", "output"), ("controller", "nu.u", "input")),
                    (("controller", "cmd.n", "output"), ("plant", "cmd.n", "input"))}
    cfg = {e.tag.split("}")[1]: float(e.text) for e in doc.find("o:EccoConfiguration", ns)}
    assert cfg["MaximumChangeRate"] > 1 > cfg["MinimumChangeRate"]      # the step can grow and shrink
    assert cfg["MinimumStepSize"] <= cfg["StepSize"] <= cfg["MaximumStepSize"]


# --------------------------------------------------------------------------- cross-check

def test_cross_check_folder_passes_fmpys_validator_with_its_results(exported):
    """fmpy's vendor-repository validator finds the three FMU folders and the three FMPy
    result folders (``passed`` + ``_out.csv``, checked against ``_ref.csv``), no problems."""
    root = exported["cross_check"]
    r = subprocess.run([sys.executable, "-m", "fmpy.cross_check.validate_vendor_repo", str(root)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 problems found" in r.stdout and "Validated 3 FMUs and 3 results" in r.stdout, r.stdout
    for d in exported["cross_check_models"]:
        model = d.name
        assert {f"{model}.fmu", f"{model}_ref.csv", f"{model}_ref.opt", "ReadMe.md"} <= {p.name for p in d.iterdir()}
        assert (d / f"{model}_in.csv").exists() == (model != "TrajectoryReference")
    assert sorted(d.name for d in exported["cross_check_results"]) == sorted(MODELS.values())
    for d in exported["cross_check_results"]:
        assert {f"{d.name}_out.csv", "passed", "ReadMe.md"} == {p.name for p in d.iterdir()}


@pytest.mark.parametrize("model", list(MODELS.values()))
def test_cross_check_results_reproduce_the_reference(exported, model):
    """FMPy's result (fmpy.simulate_fmu driving the FMU alone with the _ref.opt settings,
    the _in.csv inputs and the ReadMe's parameters) reproduces the _ref.csv recorded in the
    closed loop: the same communication points and to 1e-6 in every column (the closed loop
    and the lone FMU get the same inputs at the same points, so only round-off separates
    them); fmpy's cross-check band is far wider."""
    from fmpy.cross_check import validate_result
    from fmpy.util import read_ref_opt_file
    d = next(p for p in exported["cross_check_models"] if p.name == model)
    out = next(p for p in exported["cross_check_results"] if p.name == model)
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    ref = np.genfromtxt(d / f"{model}_ref.csv", delimiter=",", names=True, deletechars="")
    res = np.genfromtxt(out / f"{model}_out.csv", delimiter=",", names=True, deletechars="")
    assert res.dtype.names == ref.dtype.names
    assert validate_result(res, ref, opt["StartTime"], opt["StopTime"]) is None
    assert len(res) == len(ref) and np.max(np.abs(res["time"] - ref["time"])) < 1e-9
    for name in ref.dtype.names[1:]:
        assert np.max(np.abs(res[name] - ref[name])) <= 1e-6, name


def test_cross_check_readmes_list_the_parameters_as_plain_python_values(exported, scenario):
    """Every ReadMe's parameter table holds plain Python literals (no numpy reprs such as
    np.float64(0.0)) that are the scenario's values."""
    readmes = list(Path(exported["cross_check"]).rglob("ReadMe.md"))
    assert len(readmes) == 6
    for f in readmes:
        assert "np.float64" not in f.read_text(), f
    params = E.scenario_parameters(scenario)
    for d in exported["cross_check_models"]:
        slave = next(s for s, m in MODELS.items() if m == d.name)
        table = dict(re.findall(r"^\| `([^`]+)` \| `([^`]+)` \|$", (d / "ReadMe.md").read_text(), re.M))
        assert {k: ast.literal_eval(v) for k, v in table.items()} == params[slave]


# --------------------------------------------------------------------------- CLI

def test_cli_export_writes_the_files(built_fmus, scenario, tmp_path, monkeypatch, capsys):
    import gsfmu.cli.main as cli
    import gsfmu.cosim.artifacts as artifacts
    monkeypatch.setattr(artifacts, "ensure_artifacts",
                        lambda sc, fmu_dir, **kw: artifacts.Artifacts(None, built_fmus, None, scenario))
    out = tmp_path / "dist"
    assert cli.main(["export", str(S_MANOEUVRE), "-o", str(out)]) == 0
    for f in (f"{scenario.name}.ssp", "osp/fixed/OspSystemStructure.xml", "osp/ecco/OspSystemStructure.xml",
              "fmus/AuvPlant.fmu", "cross-check/fmus/2.0/cs/linux64"):
        assert (out / f).exists(), f
    assert "wrote" in capsys.readouterr().out


def test_built_and_exported_files_have_mode_0644(built_fmus, exported):
    """The FMUs gsfmu build writes and every file export writes (the SSP's members too) are
    0644, readable by the other users and hosts that load them."""
    for fmu in built_fmus.values():
        assert stat.S_IMODE(fmu.stat().st_mode) == 0o644, fmu
    root = Path(exported["ssp"]).parent
    files = [f for f in root.rglob("*") if f.is_file()]
    assert len([f for f in files if f.suffix == ".fmu"]) == 6
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
    with zipfile.ZipFile(exported["ssp"]) as z:
        for info in z.infolist():
            assert stat.S_IMODE(info.external_attr >> 16) == 0o644, info.filename


def test_cli_export_bad_scenario_exits_2_naming_the_field(tmp_path, capsys):
    import gsfmu.cli.main as cli
    bad = tmp_path / "bad.toml"
    bad.write_text(S_MANOEUVRE.read_text().replace("speed_m_s = 2.0", "speed_m_s = -2.0", 1))
    assert cli.main(["export", str(bad), "--build", "--fmus", str(tmp_path / "fmus"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "segment[0].speed_m_s" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_cli_export_bad_step_exits_2(tmp_path, capsys):
    import gsfmu.cli.main as cli
    with pytest.raises(SystemExit) as exc:
        cli.main(["export", str(S_MANOEUVRE), "--step", "0", "-o", str(tmp_path / "o")])
    assert exc.value.code == 2
    assert "--step" in capsys.readouterr().err


# --------------------------------------------------------------------------- FMUs in Initialization Mode

@pytest.mark.parametrize("model", list(MODELS.values()))
def test_outputs_read_in_initialization_mode_are_the_initial_outputs(built_fmus, scenario, model):
    """libcosim's ECCO algorithm transfers the outputs read in Initialization Mode as the
    first step's inputs, so they must already be the initial outputs (computed from the
    parameters set so far), not the variables' placeholders: the same values as after
    fmi2ExitInitializationMode."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = str(built_fmus[model])
    md = read_model_description(path)
    slave = next(s for s, m in MODELS.items() if m == model)
    params = E.scenario_parameters(scenario)[slave]
    vars_ = {v.name: v for v in md.modelVariables}
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=slave)
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        setters = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean, "String": fmu.setString}
        for name, value in params.items():
            setters[vars_[name].type]([vars_[name].valueReference], [value])
        during = fmu.getReal(outs)
        fmu.exitInitializationMode()
        after = fmu.getReal(outs)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    assert during == after
    assert any(abs(v) > 0 for v in after)          # not all placeholders


def test_export_refuses_a_step_above_the_controllers_max_step(scenario, paper_table, tmp_path):
    """The files carry the step statically (libcosim and ecos do not read max_step): a step
    above the gain table's smallest h_max for the controller's coupling is refused, naming
    the limit; at the limit it passes; held commands allow the larger held h_max."""
    path = paper_table.save(tmp_path / "table.json")
    params = E.scenario_parameters(scenario)
    params["controller"]["gain_table"] = str(path)
    assert params["controller"]["max_step.coupling"] == "extrapolated"      # the plant ramps its commands
    floor = float(paper_table.h_max_grid("extrapolated").min())
    assert E.h_max_floor(params, {}) == floor
    E.check_steps_below_h_max(params, {}, {"the step": floor, "ECCO": E.ECCO.max_step_size})
    with pytest.raises(E.ExportError, match=rf"the step is .* {floor:.4g} s .*'extrapolated'"):
        E.check_steps_below_h_max(params, {}, {"the step": 1.01 * floor})
    params["controller"]["max_step.coupling"] = "held"
    held = float(paper_table.h_max_grid("held").min())
    assert held > 1.5 * floor
    E.check_steps_below_h_max(params, {}, {"the step": 1.01 * floor})


# --------------------------------------------------------------------------- the output-feedback controller

@pytest.fixture(scope="module")
def output_feedback_exported(built_fmus, paper_table, tmp_path_factory):
    """scenarios/s_manoeuvre_output_feedback_ramped.toml with the observer-based table made from
    the paper table (the one built_fmus embed), exported."""
    import dataclasses

    from gsfmu.control.dynamic_design import observer_table
    d = tmp_path_factory.mktemp("output_feedback")
    table = observer_table(paper_table).save(d / "gain_table_output_feedback.json")
    sc = load_scenario(ROOT / "scenarios" / "s_manoeuvre_output_feedback_ramped.toml")
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, gain_table=table))
    return sc, E.export(sc, built_fmus, d / sc.name, cross_check=False)


def test_libcosim_runs_the_output_feedback_controller_as_the_fmpy_master(output_feedback_exported, built_fmus):
    """The exported files set the controller's feedback = output and its table: libcosim's fixed
    10 ms run from OspSystemStructure.xml is the fmpy master's Jacobi run to 1e-10 m."""
    sc, files = output_feedback_exported
    params = E.scenario_parameters(sc)
    assert params["controller"]["feedback"] == "output"
    _assert_same_trajectory(_libcosim(files["osp_fixed"], sc), _fmpy_run(sc, built_fmus, "jacobi"))
