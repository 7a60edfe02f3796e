"""The output-feedback controller (gsfmu.control.dynamic_controller, no body velocities measured)
through the FMUs with each scenario's own variable-step master: the observer-based table on the
default state-feedback table, as ``gsfmu run`` makes it for ``controller.feedback = "output"``."""
import dataclasses
import json

import numpy as np
import pytest
from support.fmi_util import started
from support.readme_numbers import DESIGN, agrees, figures, quoted, table

from gsfmu.control.closed_loop import monolithic
from gsfmu.control.dynamic_controller import ControllerTable
from gsfmu.control.dynamic_design import observer_table
from gsfmu.cosim.run import run
from gsfmu.cosim.wiring import anchor_problem
from gsfmu.master.slave import CosimError
from gsfmu.results.summary import summarize
from gsfmu.scenario.scenario import load_scenario

RUNS = {}


@pytest.fixture(scope="module")
def output_table_file(default_table, tmp_path_factory):
    return observer_table(default_table).save(tmp_path_factory.mktemp("output_feedback") / "table.json")


def _run(name, default_fmus, table_file, root):
    if name not in RUNS:
        sc = load_scenario(root / "scenarios" / f"{name}.toml")
        sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, gain_table=table_file))
        result = run(sc, default_fmus, progress=False)
        assert result.error is None
        segments = summarize(result)["segments"]
        RUNS[name] = (sc, result, [(s["t_end_s"] - s["t_start_s"], s["position_error_end_m"]) for s in segments])
    return RUNS[name]


@pytest.fixture(scope="module")
def ramped(default_fmus, output_table_file, request):
    return _run("s_manoeuvre_output_feedback_ramped", default_fmus, output_table_file, request.config.rootpath)


@pytest.fixture(scope="module")
def stepped(default_fmus, output_table_file, request):
    return _run("s_manoeuvre_output_feedback", default_fmus, output_table_file, request.config.rootpath)


def test_ramped_run_meets_its_targets(ramped):
    """Without velocity measurements: the 40 s segments end within 1 cm, the 20 s ones within 5 cm."""
    _, _, ends = ramped
    assert len(ends) == 7
    for duration, end in ends:
        assert end <= (0.01 if duration >= 40.0 else 0.05), ends


def test_stepped_run_ends_the_40_s_segments_within_1_cm(stepped):
    _, _, ends = stepped
    assert all(end <= 0.01 for duration, end in ends if duration >= 40.0), ends


# The sampled law is first order in the step (tests/control/test_dynamic_controller.py); over
# the stepped joints it keeps 1.01 cm from the continuous law at the scenario's steps, 0.37 cm
# with the ramps; the state-feedback runs' criterion is 1 cm.
ANCHOR_TOL_M = {"ramped": 0.01, "stepped": 0.015}


@pytest.mark.parametrize("which", ["ramped", "stepped"])
def test_close_to_the_continuous_time_law(which, request):
    """The same scenario with the continuous-time dynamic law (eq. 43, exact derivatives) in one
    solve_ivp, on the co-simulation's time axis: the sampled law through the FMUs stays within
    ANCHOR_TOL_M of it."""
    sc, result, _ = request.getfixturevalue(which)
    rec = result.recorder
    t, arr = np.array(rec.t), rec.array()
    col = {v: i for i, v in enumerate(rec.variables)}
    p = arr[:, [col[("plant", f"p.{a}")] for a in "xyz"]]
    _, x, _ = monolithic(t_eval=t, rtol=1e-7, **anchor_problem(sc, ControllerTable.load(sc.gain_table)))
    assert np.linalg.norm(p - x[:, 6:9], axis=1).max() <= ANCHOR_TOL_M[which]


STEPPED_ENDS = (r"output feedback, stepped \| " + r" / ".join([r"([\d.]+)"] * 4) + r" cm")
RAMPED_ENDS = (r"output feedback, ramped \| " + r" / ".join([r"([\d.]+)"] * 4) + r" cm")


def test_docs_design_quotes_the_output_feedback_runs(ramped, stepped):
    """docs/design.md, "Output feedback": the 20 s segment ends of both runs, to the decimals printed."""
    for pattern, (_, _, ends) in ((STEPPED_ENDS, stepped), (RAMPED_ENDS, ramped)):
        found = quoted(pattern, DESIGN)[:4]
        short = [100.0 * end for duration, end in ends if duration < 40.0]
        assert len(found) == 4 and all(agrees(f, v) for f, v in zip(found, short)), (pattern, found, short)


def test_the_controller_fmu_refuses_a_table_of_the_other_kind(default_fmus, output_table_file, capfd):
    """feedback = output with the embedded state-feedback table, and feedback = state with an
    output-feedback table: fmi2Error naming the parameter and the kind."""
    fmu = default_fmus["GainScheduledController"]
    with pytest.raises(CosimError) as exc:
        started(fmu, {"u0.n": 1500.0, "feedback": "output"})
    out = capfd.readouterr().out
    assert exc.value.status == 3
    assert "parameter 'gain_table'" in out and "holds a state_feedback controller, not an output_feedback one" in out
    with pytest.raises(CosimError) as exc:
        started(fmu, {"u0.n": 1500.0, "gain_table": str(output_table_file)})
    out = capfd.readouterr().out
    assert exc.value.status == 3
    assert "holds an output_feedback controller, not a state-feedback gain" in out


def test_the_output_feedback_law_refuses_the_kinematic_derivative(default_fmus, output_table_file, capfd):
    fmu = default_fmus["GainScheduledController"]
    with pytest.raises(CosimError) as exc:
        started(fmu, {"u0.n": 1500.0, "feedback": "output", "gain_table": str(output_table_file),
                      "derivative": "kinematic"})
    assert exc.value.status == 3
    assert "parameter 'derivative'" in capfd.readouterr().out


def test_the_table_file_names_its_kind_and_measurements(output_table_file):
    d = json.loads(output_table_file.read_text())
    assert d["kind"] == "output_feedback" and d["measurement"] == "no_body_velocities"
    assert not {"u", "v", "w"} & set(d["measured"])
    assert all(set(p["h_max"]) == {"held", "extrapolated"} for p in d["points"])


def test_docs_design_quotes_the_smallest_h_max(output_table_file, default_table):
    """docs/design.md, "Output feedback": the output-feedback table's smallest h_max (held,
    ramped) and the state-feedback table's (ramped), to the decimals printed."""
    found = quoted(r"the smallest h_max\s+is ([\d.]+) s held and ([\d.]+) s ramped, at the climbing-turn nodes; "
                   r"the state-feedback table has\s+([\d.]+) s ramped", DESIGN)
    table = ControllerTable.load(output_table_file)
    want = [table.h_max_grid("held").min(), table.h_max_grid("extrapolated").min(),
            default_table.h_max_grid("extrapolated").min()]
    assert len(found) == 3 and all(agrees(f, v) for f, v in zip(found, want)), (found, want)


def test_docs_design_quotes_the_estimators_noise_ratios():
    from gsfmu.control.dynamic_design import DEFAULT_DYNAMICS_NOISE, DEFAULT_MEASUREMENT_NOISE
    found = quoted(r"The velocity and rate states\s+carry ([\d.]+) times the process noise of the others.*?"
                   r"The measurements carry ([\d.]+) times\s+the process noise", DESIGN)
    assert [f for f, _ in found] == [DEFAULT_DYNAMICS_NOISE, DEFAULT_MEASUREMENT_NOISE], found


def test_docs_design_quotes_the_command_criteria_of_both_runs(ramped, stepped, default_table):
    """docs/design.md, "Output feedback": min n, time at a limit, worst reversal and max error of
    both runs (gsfmu.results.command_quality), to the decimals printed."""
    from gsfmu.results.command_quality import run_quality
    rows = {r[0].split(" ")[0]: r for r in table("| output-feedback run |")}
    for name, (_, result, _) in (("ramped", ramped), ("stepped", stepped)):
        q = run_quality(result, default_table.bounds())
        want = [q["min_rpm"], 100 * q["saturated_share"], q["worst_reversal"], q["max_error"]]
        found = [figures(c)[0] for c in rows[name][1:5]]
        assert all(agrees(f, v) for f, v in zip(found, want)), (name, found, want)
