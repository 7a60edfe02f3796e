"""The ``gsfmu trim`` command line: output contract and bad-input handling."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from gsfmu.cli.main import main
from gsfmu.model.trim import trim_helix

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def test_trim_json_keys_and_si_values(capsys):
    assert main(["trim", "--speed", "2", "--yaw-rate", "4.6", "--gamma", "19.5", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"speed", "yaw_rate", "gamma", "nu", "phi", "theta", "inputs", "residual"}
    assert set(d["inputs"]) == {"delta_d", "delta_b", "delta_s", "delta_r", "n"}
    assert d["yaw_rate"] == pytest.approx(math.radians(4.6)) and d["gamma"] == pytest.approx(math.radians(19.5))
    ref = trim_helix(2.0, math.radians(4.6), math.radians(19.5))
    assert d["inputs"]["n"] == pytest.approx(ref.inputs[4], rel=1e-12)
    assert d["theta"] == pytest.approx(ref.theta, rel=1e-12) and len(d["nu"]) == 6


def test_trim_table_for_people(capsys):
    assert main(["trim", "--speed", "2", "--yaw-rate", "0", "--gamma", "0"]) == 0
    out = capsys.readouterr().out
    assert "delta_r" in out and "rpm" in out and "1591.5" in out


def test_table_i_writes_six_trims(tmp_path, capsys):
    out = tmp_path / "trims.json"
    assert main(["trim", "--table-i", "-o", str(out)]) == 0
    assert len(json.loads(out.read_text())) == 6


@pytest.mark.parametrize("argv,needle", [
    (["--speed", "0", "--yaw-rate", "0", "--gamma", "0"], "--speed"),
    (["--speed", "-2", "--yaw-rate", "0", "--gamma", "0"], "--speed"),
    (["--speed", "nan", "--yaw-rate", "0", "--gamma", "0"], "--speed"),
    (["--speed", "2", "--yaw-rate", "abc", "--gamma", "0"], "--yaw-rate"),
    (["--speed", "2", "--yaw-rate", "0", "--gamma", "90"], "--gamma"),
    (["--speed", "2", "--yaw-rate", "0", "--gamma", "-95"], "--gamma"),
    (["--speed", "2", "--yaw-rate", "inf", "--gamma", "0"], "--yaw-rate"),
    (["--speed", "2"], "--yaw-rate"),
])
def test_bad_arguments_exit_2_naming_the_argument(argv, needle):
    r = subprocess.run([sys.executable, "-m", "gsfmu", "trim", *argv], capture_output=True, text=True)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr


def test_trim_outside_limits_exits_1_with_the_input_named():
    r = subprocess.run([sys.executable, "-m", "gsfmu", "trim", "--speed", "2", "--yaw-rate", "20", "--gamma", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "delta_d" in r.stderr and "limit" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow                  # an LMI design
def test_design_one_point_writes_a_table_and_its_figure(tmp_path):
    out = tmp_path / "gt.json"
    r = subprocess.run([sys.executable, "-m", "gsfmu", "design", "--speed", "2", "--yaw-rate", "0", "--gamma", "0",
                        "--workers", "1", "-o", str(out), "--plots", str(tmp_path / "fig")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from gsfmu.control.schedule import GainTable
    t = GainTable.load(out)
    assert t.K.shape == (1, 1, 1, 5, 17) and "min zeta" in r.stdout and "1/1" in r.stderr
    # The printout shows the stored h_max and bandwidths (3 decimals / 2 decimals).
    rec = t.points[0]
    row = r.stdout.splitlines()[3].split()
    assert float(row[9]) == pytest.approx(rec["h_max"]["held"], abs=6e-4)
    assert float(row[10]) == pytest.approx(rec["h_max"]["extrapolated"], abs=6e-4)
    assert float(row[12]) == pytest.approx(rec["command_response"]["implemented"]["bandwidth"][3], abs=6e-3)
    pngs = list((tmp_path / "fig").glob("*.png"))
    assert len(pngs) == 1 and pngs[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and str(pngs[0]) in r.stdout
    assert rec["solver"] == t.spec["solver"] == "cvxopt" and "solved by cvxopt at 1 of 1 points" in r.stdout


@pytest.mark.slow                  # an LMI design
def test_design_feedback_output_writes_an_output_feedback_table(tmp_path):
    """--feedback output: the state-feedback design, then the observer-based controllers made from
    it; the file is an output-feedback table whose h_max the printout shows (3 decimals)."""
    out = tmp_path / "of.json"
    r = subprocess.run([sys.executable, "-m", "gsfmu", "design", "--speed", "2", "--yaw-rate", "0", "--gamma", "0",
                        "--workers", "1", "--feedback", "output", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from gsfmu.control.dynamic_controller import ControllerTable
    from gsfmu.control.schedule import GainTable
    t = ControllerTable.load(out)
    assert t.measurement == "no_body_velocities" and t.K.shape == (1, 1, 1, 17 + 5, 17 + 14 + 5)
    h = t.points[0]["h_max"]
    assert f"{h['held']:.3f} / {h['extrapolated']:.3f}" in r.stdout
    with pytest.raises(ValueError, match="holds an output_feedback controller"):
        GainTable.load(out)


def test_design_feedback_output_refuses_actuators(tmp_path):
    r = subprocess.run([sys.executable, "-m", "gsfmu", "design", "--feedback", "output", "--actuators",
                        str(SCENARIOS / "s_manoeuvre_actuators.toml"), "-o", str(tmp_path / "x.json")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--feedback" in r.stderr and "Traceback" not in r.stderr


def test_design_solver_option_offers_the_synthesis_solvers_and_sets_the_spec():
    """--solver's choices are gsfmu.control.spec.SOLVERS; without it each named spec keeps its
    own solver (the project's CVXOPT, the paper's Clarabel)."""
    from gsfmu.cli.parser import build_parser
    from gsfmu.control.spec import SOLVERS, SPECS, DesignSpec
    parser = build_parser()
    action = next(a for a in parser._subparsers._group_actions[0].choices["design"]._actions
                  if a.dest == "solver")
    assert tuple(action.choices) == SOLVERS and action.default is None
    assert SPECS["project"].solver == DesignSpec().solver == SOLVERS[0] and SPECS["paper"].solver == "clarabel"
    assert parser.parse_args(["design", "--solver", "clarabel"]).solver == "clarabel"
    with pytest.raises(SystemExit):
        parser.parse_args(["design", "--solver", "scs"])


@pytest.mark.slow                  # trims and designs before the failing point
def test_design_failure_names_the_point_and_leaves_no_table(tmp_path):
    out = tmp_path / "gt.json"
    r = subprocess.run([sys.executable, "-m", "gsfmu", "design", "--yaw-rate", "0,30", "--gamma", "0",
                        "--workers", "1", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 1 and "yaw rate=30" in r.stderr and "no gain table written" in r.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("argv,needle", [(["--speed", "0"], "--speed"), (["--gamma", "95"], "--gamma"),
                                         (["--yaw-rate", "a,b"], "--yaw-rate"), (["--grid", "huge"], "--grid"),
                                         (["--workers", "0"], "--workers"),
                                         (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
                                         (["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"], "--workers")])
def test_design_bad_arguments_exit_2(argv, needle):
    r = subprocess.run([sys.executable, "-m", "gsfmu", "design", *argv], capture_output=True, text=True)
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
