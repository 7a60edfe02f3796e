"""The three FMUs: conformance, state, step splitting, agreement with the library, bad input."""
import gc
import json
import math
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp
from support.fmi_util import (
    CLEAN_ENV,
    alone_command,
    alone_fmpy_rows,
    compile_c_host,
    outputs,
    rollback_runs,
    started,
    step,
)

from gsfmu.fmu.interface import COMMANDS, STATE
from gsfmu.guidance.reference import Segment, SegmentReference, course_offset, course_offsets, table_i_segments
from gsfmu.master.slave import CosimError
from gsfmu.model.vehicle import Vehicle

NAMES = ("AuvPlant", "GainScheduledController", "TrajectoryReference")
STATE_NAMES = list(STATE)
CMD = list(COMMANDS)


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_and_fmutool_check_are_clean(built_fmus, name):
    assert validate_fmu(str(built_fmus[name])) == []
    r = subprocess.run([str(Path(sys.executable).parent / "fmutool"), "-input", str(built_fmus[name]), "-check"],
                       capture_output=True, text=True)
    out = r.stdout + r.stderr
    assert r.returncode == 0 and "compliant with FMI-2.0" in out and "No semantic error" in out, out
    assert "ERROR" not in out and "WARNING" not in out, out


@pytest.mark.parametrize("name", NAMES)
def test_model_description_flags_and_structure(built_fmus, name):
    root = ET.fromstring(zipfile.ZipFile(built_fmus[name]).read("modelDescription.xml"))
    cs = root.find("CoSimulation").attrib
    assert cs["needsExecutionTool"] == "false" and cs["canHandleVariableCommunicationStepSize"] == "true"
    assert cs["canGetAndSetFMUstate"] == "true" and cs["canSerializeFMUstate"] == "true"
    variables = root.find("ModelVariables").findall("ScalarVariable")
    output_indices = [i + 1 for i, v in enumerate(variables) if v.get("causality") == "output"]
    ms = root.find("ModelStructure")
    assert [int(u.get("index")) for u in ms.find("Outputs")] == output_indices
    assert all(u.get("dependencies") == "" for u in ms.find("Outputs"))       # no direct feedthrough
    assert [int(u.get("index")) for u in ms.find("InitialUnknowns")] == output_indices
    for v in variables:
        assert v.get("description") and "." in v.get("name") or v.get("name") in (
            "speed", "segment", "gain_table", "schedule_on", "anti_windup", "course0", "out_of_envelope_time",
            "perturbation", "max_step", "segment_table", "derivative", "feedback")


def _plant(fmu, **params):
    tr_nu = {"initial.nu.u": 2.0}
    return started(fmu, {**tr_nu, **params})


def _run_plant(p, steps, cmd):
    for name, value in zip(CMD, cmd):
        p.set(name, value)
    for h in steps:
        step(p, h)
    return np.array(outputs(p, *STATE_NAMES))


CMD0 = [0.02, 0.01, -0.03, 0.05, 1700.0]


def test_step_splitting_gives_the_same_state(built_fmus):
    irregular = [0.013, 0.2, 0.037, 0.3, 0.25, 0.4, 0.1, 0.2, 0.5]
    assert sum(irregular) == pytest.approx(2.0, abs=1e-15)
    fine = {"solver.max_substep": 0.01}       # every split's RK4 error far below the 1e-8 m checked
    a = _run_plant(_plant(built_fmus["AuvPlant"], **fine), [2.0], CMD0)
    b = _run_plant(_plant(built_fmus["AuvPlant"], **fine), [0.01] * 200, CMD0)
    c = _run_plant(_plant(built_fmus["AuvPlant"], **fine), irregular, CMD0)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-8)
    np.testing.assert_allclose(c, a, rtol=0, atol=1e-8)


def test_plant_fmu_agrees_with_the_library_in_process(built_fmus):
    """Against an independent integration of gsfmu.model.vehicle (DOP853, rtol 1e-12)."""
    p = _plant(built_fmus["AuvPlant"], **{"solver.max_substep": 0.005})
    x = _run_plant(p, [0.05] * 200, CMD0)
    veh = Vehicle()
    x0 = np.zeros(12)
    x0[0] = 2.0
    sol = solve_ivp(lambda t, y: veh.derivatives(y, CMD0), (0, 10), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(x, sol.y[:, -1], rtol=0, atol=1e-8)


@pytest.mark.parametrize("extrapolation", [0, 1])
def test_plant_continues_the_commands_as_input_extrapolation_says(built_fmus, extrapolation):
    """Commands sampled from the ramp u(t) = u_a + b t at communication points h apart.
    Hold (0): the plant sees the staircase u(t_k); linear (1): u(t_0) on the first step (no
    history yet), then the ramp itself.  Reference: solve_ivp of the library plant with that
    piecewise input, step by step (DOP853, rtol 1e-12)."""
    h, n = 0.05, 100
    u_a = np.array([0.01, 0.0, -0.02, 0.03, 1600.0])
    b = np.array([0.002, 0.001, 0.004, -0.006, 20.0])            # per s: stays inside the limits
    p = _plant(built_fmus["AuvPlant"], **{"solver.max_substep": 0.005, "input.extrapolation": extrapolation})
    for k in range(n):
        for name, value in zip(CMD, u_a + b * k * h):
            p.set(name, float(value))
        step(p, h)
    got = np.array(outputs(p, *STATE_NAMES))
    veh = Vehicle()
    x = np.zeros(12)
    x[0] = 2.0
    for k in range(n):
        if extrapolation and k > 0:
            def u(t):
                return u_a + b * t
        else:
            def u(t, k=k):
                return u_a + b * k * h
        x = solve_ivp(lambda t, y: veh.derivatives(y, u(t)), (k * h, (k + 1) * h), x, method="DOP853",
                      rtol=1e-12, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(got, x, rtol=0, atol=1e-8)


def test_plant_rejects_an_unknown_input_extrapolation(built_fmus, capfd):
    with pytest.raises(CosimError) as exc:
        _plant(built_fmus["AuvPlant"], **{"input.extrapolation": 2})
    assert exc.value.status == 3 and "input.extrapolation" in capfd.readouterr().out


# --------------------------------------------------------------------------- FMU state
PARAMS = {"AuvPlant": {"initial.nu.u": 2.0}, "GainScheduledController": {"u0.n": 1500.0}, "TrajectoryReference": {}}


def _drive(s, T, h=0.05):
    """Step ``s`` for T seconds with inputs that are functions of time; returns all its Real
    outputs."""
    model = s.md.modelName
    for _ in range(int(round(T / h))):
        t = s.t
        if model == "AuvPlant":
            s.set("cmd.delta_r", 0.05 * math.sin(0.3 * t))
            s.set("cmd.n", 1700.0)
        elif model == "GainScheduledController":
            s.set("nu.u", 2.0 + 0.01 * math.sin(t))
            s.set("p.y", 0.3 * math.cos(0.2 * t))
            s.set("lambda.psi", 0.05 * math.sin(0.1 * t))
            s.set("ref.p.x", 2.0 * t)
        step(s, h)
    return outputs(s, *[v.name for v in s.md.modelVariables if v.causality == "output" and v.type == "Real"])


@pytest.mark.parametrize("name", NAMES)
def test_state_save_restore_and_serialize_is_bitwise(built_fmus, name):
    """Run 10 s, save, run 5 s (A); restore, run 5 s (B); serialize into a fresh instance (C).
    The hidden state (the plant's last input, the controller's previous samples and
    integrators) must be in the FMU state."""
    A, B, C = rollback_runs(built_fmus[name], PARAMS[name], _drive, 10.0, 5.0)
    assert A == B == C


@pytest.mark.parametrize("name", NAMES)
def test_a_state_saved_before_every_step_holds_that_steps_start(built_fmus, name):
    """States saved one step apart, as the variable-step master saves them (each doStep in
    between saves its own as well): each, restored, gives the step first taken from it,
    bitwise, also restored in the reverse order."""
    s = started(built_fmus[name], PARAMS[name])
    _drive(s, 2.0)
    saved = []
    for _ in range(4):
        state, t = s.fmu.getFMUstate(), s.t
        saved.append((state, t, _drive(s, 0.05)))
    for state, t, first in reversed(saved):
        s.fmu.setFMUstate(state)
        s.t = t
        assert _drive(s, 0.05) == first


NOISY = {**PARAMS["GainScheduledController"], "derivative": "kinematic", "noise.position": 0.25,
         "noise.velocity": 0.01, "noise.heading": 0.02, "noise.seed": 4}


def test_the_noisy_controller_is_reproducible_by_its_seed_and_through_a_rollback(built_fmus):
    """The sensor noise is a function of (seed, channel, sample time): a restored or
    deserialized state re-does the same steps bitwise, a second instance with the same seed
    gives the same commands, another seed others, and the noise does reach the commands."""
    fmu = built_fmus["GainScheduledController"]
    A, B, C = rollback_runs(fmu, NOISY, _drive, 2.0, 1.0)
    assert A == B == C
    same = _drive(started(fmu, NOISY), 3.0)
    assert same == _drive(started(fmu, NOISY), 3.0)
    assert same != _drive(started(fmu, {**NOISY, "noise.seed": 5}), 3.0)
    exact = _drive(started(fmu, {**NOISY, **{k: 0.0 for k in NOISY if k.startswith("noise.") and k != "noise.seed"}}),
                   3.0)
    assert same != exact


@pytest.fixture(scope="module")
def other_plant_build(tmp_path_factory):
    """AuvPlant.fmu built a second time (another GUID)."""
    from gsfmu.fmu.build.build import build_fmu
    return build_fmu("AuvPlant", tmp_path_factory.mktemp("other_build"))


@pytest.fixture
def zero_gain_table(paper_table, tmp_path):
    """The paper table with all gains 0 (the commands stay at u0)."""
    zero = paper_table.to_dict()
    zero["K"] = np.zeros_like(paper_table.K).tolist()
    path = tmp_path / "zero.json"
    path.write_text(json.dumps(zero))
    return path


@pytest.mark.parametrize("target,donor", [("GainScheduledController", "AuvPlant"),
                                          ("AuvPlant", "GainScheduledController"),
                                          ("TrajectoryReference", "AuvPlant"), ("AuvPlant", "another build")])
def test_setting_a_foreign_fmu_state_is_an_error_that_changes_nothing(built_fmus, other_plant_build, target,
                                                                      donor, capfd):
    s, twin = (started(built_fmus[target], PARAMS[target]) for _ in range(2))
    d = (started(other_plant_build, {"initial.nu.u": 1.0}) if donor == "another build"
         else started(built_fmus[donor], PARAMS[donor]))
    for x in (s, twin, d):
        _drive(x, 1.0)
    foreign = d.fmu.getFMUstate()
    with pytest.raises(FMICallException) as exc:
        s.fmu.setFMUstate(foreign)
    assert exc.value.status == 3 and "fmi2SetFMUstate" in capfd.readouterr().out
    d.fmu.freeFMUstate(foreign)
    assert _drive(s, 2.0) == _drive(twin, 2.0)


def _edited(blob: bytes, edit) -> bytes:
    state = json.loads(blob)
    edit(state)
    return json.dumps(state).encode()


NOT_A_STATE = {        # label -> bytes from (a plant state, a controller state)
    "empty": lambda plant, ctl: b"",
    "garbage": lambda plant, ctl: b"garbage",
    "empty JSON object": lambda plant, ctl: b"{}",
    "truncated": lambda plant, ctl: plant[:len(plant) // 2],
    "another FMU's": lambda plant, ctl: ctl,
    "another format": lambda plant, ctl: _edited(plant, lambda s: s.update(format=2)),
    "an unknown variable": lambda plant, ctl: _edited(plant, lambda s: s["values"].update({"nu.x": 0.0})),
    "a String for a Real": lambda plant, ctl: _edited(plant, lambda s: s["values"].update({"cmd.n": "fast"})),
    "a parameter out of range": lambda plant, ctl: _edited(
        plant, lambda s: s["values"].update({"solver.max_substep": 0.0})),
    "a short plant state": lambda plant, ctl: _edited(plant, lambda s: s["core"]["x"].pop()),
}


@pytest.mark.parametrize("label", list(NOT_A_STATE))
def test_deserializing_bytes_that_are_no_state_of_the_fmu_is_an_error(built_fmus, label, capfd):
    p, twin = (started(built_fmus["AuvPlant"], PARAMS["AuvPlant"]) for _ in range(2))
    c = started(built_fmus["GainScheduledController"], PARAMS["GainScheduledController"])
    for x in (p, twin, c):
        _drive(x, 1.0)
    bad = NOT_A_STATE[label](p.fmu.serializeFMUstate(p.fmu.getFMUstate()), c.fmu.serializeFMUstate(c.fmu.getFMUstate()))
    with pytest.raises(FMICallException) as exc:
        p.fmu.deSerializeFMUstate(bad)
    assert exc.value.status == 3                       # fmi2Error, never fmi2Fatal
    assert "fmi2DeSerializeFMUstate" in capfd.readouterr().out
    assert _drive(p, 2.0) == _drive(twin, 2.0)


@pytest.mark.parametrize("name", NAMES)
def test_a_state_with_other_parameters_brings_them_with_it(built_fmus, zero_gain_table, name):
    """A serialized state restored into an instance set up differently continues exactly
    like its source: the models built from the parameters are rebuilt from the state's."""
    other = {"AuvPlant": {"initial.nu.u": 2.0, "current.speed": 0.3, "current.direction": 1.0},
             "GainScheduledController": {"u0.n": 1500.0, "gain_table": str(zero_gain_table)},
             "TrajectoryReference": {"p0.x": 10.0, "course0": 0.5}}[name]
    a, b = started(built_fmus[name], other), started(built_fmus[name], PARAMS[name])
    _drive(a, 1.0)
    _drive(b, 0.5)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(a.fmu.serializeFMUstate(a.fmu.getFMUstate())))
    b.t = a.t
    assert _drive(b, 3.0) == _drive(a, 3.0)


def test_restoring_an_own_state_after_one_with_other_parameters_brings_the_own_back(built_fmus):
    fmu = built_fmus["AuvPlant"]
    s, twin = (started(fmu, PARAMS["AuvPlant"]) for _ in range(2))
    other = started(fmu, {"initial.nu.u": 2.0, "current.speed": 0.3})
    for x in (s, twin, other):
        _drive(x, 1.0)
    own = s.fmu.getFMUstate()
    s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(other.fmu.serializeFMUstate(other.fmu.getFMUstate())))
    _drive(s, 1.0)                                     # in the current
    s.fmu.setFMUstate(own)
    s.t = twin.t
    assert _drive(s, 2.0) == _drive(twin, 2.0)


def test_a_state_whose_models_cannot_be_rebuilt_is_an_error_that_changes_nothing(built_fmus, zero_gain_table,
                                                                                 capfd):
    fmu = built_fmus["GainScheduledController"]
    a = started(fmu, {"u0.n": 1500.0, "gain_table": str(zero_gain_table)})
    _drive(a, 1.0)
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    zero_gain_table.unlink()
    b, twin = (started(fmu, PARAMS["GainScheduledController"]) for _ in range(2))
    for x in (b, twin):
        _drive(x, 0.5)
    with pytest.raises(FMICallException) as exc:
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    assert exc.value.status == 3 and "gain_table" in capfd.readouterr().out
    assert _drive(b, 2.0) == _drive(twin, 2.0)


@pytest.mark.parametrize("transition", [0.0, 6.0])
def test_reference_fmu_equals_the_library_reference(built_fmus, transition):
    """Wiring: the FMU wraps the SegmentReference it is compared with (its parameters, outputs
    and clock); the reference's maths is test_reference's."""
    ref = SegmentReference(course_offsets(table_i_segments()), transition=transition)
    r = started(built_fmus["TrajectoryReference"], {"transition.duration": transition} if transition else {})
    names = ["ref.p.x", "ref.p.y", "ref.p.z", "ref.psi", "ref.yaw_rate", "ref.eta.yaw_rate", "ref.eta.gamma"]
    for _ in range(800):
        step(r, 0.25)
        lib = ref(r.t)
        assert outputs(r, *names) == [*map(float, lib.p), lib.psi, lib.yaw_rate, lib.eta[1], lib.eta[2]]


def test_two_plants_and_a_controller_in_one_process_behave_as_alone(built_fmus):
    alone = _run_plant(_plant(built_fmus["AuvPlant"], **{"current.speed": 0.3}), [0.1] * 30, CMD0)
    p1 = _plant(built_fmus["AuvPlant"], **{"current.speed": 0.3})
    p2 = _plant(built_fmus["AuvPlant"], **{"initial.nu.u": 1.5})
    c = started(built_fmus["GainScheduledController"])
    for name, value in zip(CMD, CMD0):
        p1.set(name, value)
        p2.set(name, 0.0)
    for _ in range(30):
        step(p1, 0.1)
        step(p2, 0.1)
        step(c, 0.1)
    np.testing.assert_array_equal(np.array(outputs(p1, *STATE_NAMES)), alone)


def test_gain_table_parameter_set_after_instantiation_takes_effect(built_fmus, zero_gain_table):
    outs = {}
    for label, params in (("embedded", {}), ("zero", {"gain_table": str(zero_gain_table)})):
        c = started(built_fmus["GainScheduledController"], {"u0.n": 1500.0, **params})
        for k in range(5):
            c.set("p.y", 1.0 + k)
            step(c, 0.1)
        outs[label] = outputs(c, *CMD)
    assert outs["zero"] == [0.0, 0.0, 0.0, 0.0, 1500.0]          # K = 0: commands stay at u0
    assert outs["embedded"] != outs["zero"]


def test_closed_loop_of_the_three_fmus_holds_a_trim(built_fmus, table_i_trims):
    """Plain fmpy loop at h = 10 ms, Gauss-Seidel: reference -> controller -> plant."""
    tr = table_i_trims[(2.0, 4.6, 19.5)]
    seg = {"segments.count": 1, "segment[0].t_start": 0.0, "segment[0].speed": 2.0,
           "segment[0].yaw_rate": tr.eta.yaw_rate, "segment[0].gamma": tr.eta.gamma,
           "segment[0].course_offset": course_offset(tr)}
    ref = started(built_fmus["TrajectoryReference"], seg)
    lib_ref = SegmentReference([Segment(0.0, tr.eta, course_offset(tr))])
    r0 = lib_ref(0.0)
    init = dict(zip([f"initial.{n}" for n in STATE_NAMES],
                    [*map(float, tr.nu), *map(float, r0.p), tr.phi, tr.theta, r0.psi]))
    plant = started(built_fmus["AuvPlant"], init)
    ctl = started(built_fmus["GainScheduledController"], {"u0.n": 1000.0})
    h, errs = 0.01, []
    ref_names = ["ref.p.x", "ref.p.y", "ref.p.z", "ref.psi", "ref.yaw_rate", "ref.yaw_integral",
                 "ref.eta.speed", "ref.eta.yaw_rate", "ref.eta.gamma"]
    for k in range(12000):
        y = outputs(plant, *STATE_NAMES)
        rv = outputs(ref, *ref_names)
        ctl.fmu.setReal([ctl.vr(n) for n in STATE_NAMES + ref_names], y + rv)
        step(ctl, h)
        plant.fmu.setReal([plant.vr(n) for n in CMD], outputs(ctl, *CMD))
        step(plant, h)
        step(ref, h)
        if k % 100 == 99:
            errs.append(np.linalg.norm(np.array(outputs(plant, "p.x", "p.y", "p.z")) - outputs(ref, *ref_names[:3])))
    assert max(errs[-20:]) <= 1e-3, errs[-20:]
    np.testing.assert_allclose(outputs(ctl, *CMD), tr.inputs, rtol=1e-3, atol=1e-4)


def _resident_mb() -> float:
    """The process's resident set now (/proc/self/statm), not its high-water mark."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def test_instantiate_free_cycles_do_not_leak(built_fmus):
    """100 cycles of instantiate, one step and free of each FMU, after 10 to warm up: what is
    still held at the end, in resident memory and in blocks of the Python heap
    (sys.getallocatedblocks; the FMUs run on this interpreter).  Measured: +0.9 MB and +51
    blocks per cycle (about 17 per instantiation, kept on pythonfmu's C side); bounds 5 MB
    and 150 blocks per cycle.  One plant never freed would hold about 1800 blocks."""
    def cycle():
        for name in NAMES:
            s = started(built_fmus[name])
            step(s, 0.01)
            s.free()
    for _ in range(10):
        cycle()
    gc.collect()
    resident, blocks = _resident_mb(), sys.getallocatedblocks()
    for _ in range(100):
        cycle()
    gc.collect()
    assert _resident_mb() - resident <= 5.0
    assert (sys.getallocatedblocks() - blocks) / 100 <= 150


@pytest.mark.parametrize("call,needle", [
    (lambda p: p.fmu.setReal([p.vr("cmd.n")], [float("nan")]), "cmd.n"),
    (lambda p: p.fmu.setReal([p.vr("cmd.delta_r")], [float("inf")]), "cmd.delta_r"),
    (lambda p: p.fmu.doStep(p.t, 0.0), "communicationStepSize"),
    (lambda p: p.fmu.doStep(p.t, -0.1), "communicationStepSize"),
    (lambda p: p.fmu.getReal([123456]), "value reference 123456"),
    (lambda p: p.fmu.setReal([123456], [1.0]), "value reference 123456"),
    (lambda p: p.fmu.setReal([p.vr("p.x")], [1.0]), "'p.x' is an output"),
    (lambda p: p.fmu.setReal([p.vr("current.speed")], [0.2]), "current.speed"),
    (lambda p: p.fmu.doStep(p.t + 3.0, 0.1), "does not match"),
    (lambda p: p.fmu.enterInitializationMode(), "EnterInitializationMode"),
])
def test_bad_input_returns_fmi2error_and_the_instance_survives(built_fmus, call, needle, capfd):
    p = _plant(built_fmus["AuvPlant"])
    step(p, 0.1)
    before = outputs(p, *STATE_NAMES)
    with pytest.raises(FMICallException) as exc:
        call(p)
    assert exc.value.status == 3                       # fmi2Error, never fmi2Fatal
    assert needle in capfd.readouterr().out
    step(p, 0.1)                                        # still usable
    assert outputs(p, *STATE_NAMES) != before


def test_calls_in_the_wrong_state_and_bad_parameters(built_fmus, capfd):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    fmu = built_fmus["GainScheduledController"]
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="wrong_state")
    s.instantiate()
    with pytest.raises(FMICallException) as exc:
        s.doStep(0.0, 0.1)                              # before initialization
    assert exc.value.status == 3 and "initialization not completed" in capfd.readouterr().out
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.setString([vr["schedule_on"]], ["magic"])
    assert "schedule_on" in capfd.readouterr().out
    s.setString([vr["gain_table"]], ["/nonexistent/table.json"])
    with pytest.raises(FMICallException) as exc:
        s.exitInitializationMode()
    assert exc.value.status == 3 and "gain_table" in capfd.readouterr().out
    s.freeInstance()


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    return compile_c_host("fmi2_host", tmp_path_factory.mktemp("c_host"))


@pytest.mark.parametrize("name", NAMES)
def test_c_host_without_environment_matches_fmpy(built_fmus, c_host, name, tmp_path):
    """A C host (dlopen RTLD_LOCAL, started with env -i) loads, steps and reads each FMU."""
    fmu = built_fmus[name]
    d = tmp_path / "unz"
    zipfile.ZipFile(fmu).extractall(d)
    r = subprocess.run(alone_command(c_host, d, fmu, 100, 0.1), env=CLEAN_ENV, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    rows = [list(map(float, line.split(","))) for line in r.stdout.strip().splitlines()]
    assert rows == alone_fmpy_rows(fmu, 100, 0.1)


@pytest.mark.parametrize("modules,package", [
    # scipy's teardown crashes the embedded interpreter of a non-Python host at exit
    # (seen: segfault in Py_FinalizeEx after importing scipy.optimize), so no FMU loads it.
    ("gsfmu.fmu.plant, gsfmu.fmu.controller, gsfmu.fmu.reference", "scipy"),
    # The FMUs' interface and the master side need no pythonfmu (only building and running FMUs do).
    ("gsfmu.fmu.interface, gsfmu.cosim.run, gsfmu.scenario.scenario, gsfmu.export, gsfmu.campaign", "pythonfmu"),
])
def test_modules_do_not_import(modules, package):
    code = (f"import sys, {modules}; "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] == {package!r}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _same_up_to_rounding(a: str, b: str) -> bool:
    """Equal texts but for numbers that differ at the rounding level: start values computed at
    build time (trims, course offsets) come out of the machine's arithmetic, so another CPU
    writes e.g. 1.667e-33 where this one wrote 6.81e-34 for a course offset that is zero in
    exact arithmetic.  Numbers agree within 1e-12 relative or 1e-15 absolute (the trims
    converge to ~1e-16 scaled residuals); everything else must be identical."""
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False
    return all(math.isclose(float(x), float(y), rel_tol=1e-12, abs_tol=1e-15)
               for x, y in zip(_NUMBER.findall(a), _NUMBER.findall(b)))


def test_rounding_level_comparison_of_the_docs_can_fail():
    assert _same_up_to_rounding("offset 6.81e-34 rad", "offset 1.667e-33 rad")
    assert not _same_up_to_rounding("offset 0.0123 rad", "offset 0.0124 rad")
    assert not _same_up_to_rounding("offset 0 rad", "offset 0 deg")


def test_docs_fmus_md_is_current(built_fmus):
    from gsfmu.fmu.build.build import variables_markdown
    docs = Path(__file__).resolve().parents[2] / "docs" / "fmus.md"
    assert _same_up_to_rounding(docs.read_text(), variables_markdown([built_fmus[n] for n in NAMES])), \
        "docs/fmus.md is stale: run gsfmu build --docs docs/fmus.md"


def test_reference_fmu_takes_a_1000_segment_table_as_text(built_fmus, capfd):
    """The segment_table String parameter: 1,000 ramped segments (the inline parameters hold
    16) give the library reference's outputs exactly, switches included; a malformed table
    is fmi2Error naming the line, not a crash."""
    from gsfmu.guidance.reference import segment_table_text
    from gsfmu.model.trim import Eta
    rng = np.random.default_rng(7)
    segs, t = [], 0.0
    for k in range(1000):
        segs.append(Segment(t, Eta(2.0, math.radians(rng.uniform(-4.6, 4.6)) if k % 2 else 0.0, 0.0),
                            float(rng.uniform(-0.05, 0.05))))
        t += float(rng.uniform(8.0, 30.0))
    lib = SegmentReference(segs, p0=(1.0, 2.0, 3.0), course0=0.5, transition=4.0)
    r = started(built_fmus["TrajectoryReference"], {"segment_table": segment_table_text(segs), "transition.duration": 4.0,
                                                    "p0.x": 1.0, "p0.y": 2.0, "p0.z": 3.0, "course0": 0.5})
    names = ["ref.p.x", "ref.p.y", "ref.p.z", "ref.psi", "ref.yaw_rate", "ref.yaw_integral", "ref.eta.yaw_rate"]
    stops = [s.t_start for s in segs[1:]][::37] + [segs[-1].t_start + 50.0]
    for stop in stops:
        r.do_step(r.t, stop - r.t)
        e = lib(r.t)
        assert outputs(r, *names) == [*map(float, e.p), e.psi, e.yaw_rate, e.yaw_integral, e.eta[1]]
        assert r.get_values("Integer", [r.vr("segment")])[0] == lib.index(r.t)
    assert r.get_values("Integer", [r.vr("segment")])[0] == 999
    capfd.readouterr()
    with pytest.raises(CosimError) as exc:
        started(built_fmus["TrajectoryReference"], {"segment_table": "0,2,0,0,0\n10,2,0,0\n"})
    assert exc.value.status == 3
    assert "segment_table" in capfd.readouterr().out


def test_controller_announces_max_step_and_with_enforce_refuses_a_longer_step_with_discard(
        built_fmus, paper_table, capfd):
    """max_step is the table's smallest h_max before the first step, then h_max at the
    scheduling point (minimum over the cell's corners); with max_step.enforce a longer doStep
    returns fmi2Discard (status 2) with a warning naming the limit, leaves the instance where
    it was (the same step at the limit then succeeds) and does not ask the master to stop
    (fmi2Terminated false); held commands announce the held h_max."""
    from fmpy.fmi2 import fmi2Terminated

    from gsfmu.control.schedule import GainSchedule
    sch = GainSchedule(paper_table)
    ctl = started(built_fmus["GainScheduledController"], {**PARAMS["GainScheduledController"],
                                                           "max_step.enforce": True})
    limit = outputs(ctl, "max_step")[0]
    assert limit == pytest.approx(paper_table.h_max_grid("extrapolated").min(), rel=1e-12)
    before = outputs(ctl, *CMD)
    with pytest.raises(FMICallException) as exc:
        ctl.fmu.doStep(ctl.t, 1.01 * limit)          # fmpy directly: the status itself
    assert exc.value.status == 2                                   # fmi2Discard
    assert ctl.fmu.getBooleanStatus(fmi2Terminated) is False
    out = capfd.readouterr().out
    assert "max_step" in out and f"{limit:.6g}" in out
    assert outputs(ctl, *CMD) == before
    _drive(ctl, 1.0)                                               # steps of 0.05 s from the same time
    eta = outputs(ctl, "eta.speed", "eta.yaw_rate", "eta.gamma")
    assert outputs(ctl, "max_step")[0] == pytest.approx(sch.h_max_at(eta, "extrapolated"), rel=1e-12)
    step(ctl, outputs(ctl, "max_step")[0])                               # at the limit: accepted

    held = started(built_fmus["GainScheduledController"], {**PARAMS["GainScheduledController"],
                                                            "max_step.coupling": "held"})
    assert outputs(held, "max_step")[0] == pytest.approx(paper_table.h_max_grid("held").min(), rel=1e-12)


def test_controller_by_default_takes_a_longer_step_and_warns_once(built_fmus, capfd):
    """Without max_step.enforce (the default, for masters that know nothing of max_step) steps
    above max_step are taken, and only the first is reported, naming the limit and the way to
    have them refused."""
    from fmpy.fmi2 import fmi2Terminated
    free = started(built_fmus["GainScheduledController"], PARAMS["GainScheduledController"])
    limit = outputs(free, "max_step")[0]
    capfd.readouterr()
    for _ in range(3):
        step(free, 0.4)                     # fmuCheck's default step for a 200 s experiment
    assert free.t == pytest.approx(1.2, abs=1e-12) and 0.4 > limit
    assert free.fmu.getBooleanStatus(fmi2Terminated) is False
    out = capfd.readouterr().out
    assert out.count("exceeds max_step") == 1, out
    assert f"{limit:.6g}" in out and "max_step.enforce" in out


def test_outputs_that_overflow_are_an_error_and_the_step_is_undone(built_fmus, capfd):
    """Measured speeds of 1.3e154 m/s are finite, but the controller's scheduling speed |nu|
    overflows to inf: the doStep is fmi2Error naming eta.speed, and the controller stays at the
    step's start (time, outputs), so a sane input afterwards steps normally."""
    ctl = started(built_fmus["GainScheduledController"], {**PARAMS["GainScheduledController"],
                                                           "max_step.enforce": False})
    _drive(ctl, 0.5)
    before, t = outputs(ctl, *CMD, "eta.speed"), ctl.t
    for n in ("nu.u", "nu.v", "nu.w"):
        ctl.set(n, 1.3e154)
    with pytest.raises(FMICallException) as exc:
        ctl.fmu.doStep(ctl.t, 0.05)
    assert exc.value.status == 3
    out = capfd.readouterr().out
    assert "eta.speed" in out and "not be finite" in out, out
    assert outputs(ctl, *CMD, "eta.speed") == before
    ctl.set("nu.u", 2.0), ctl.set("nu.v", 0.0), ctl.set("nu.w", 0.0)
    ctl.fmu.doStep(t, 0.05)                     # the FMU time did not advance: the same point again
    assert all(math.isfinite(v) for v in outputs(ctl, *CMD, "eta.speed"))
