"""The lawnmower survey generator and the shipped scenarios/survey_lawnmower.toml."""
import math
from pathlib import Path

import numpy as np
import pytest

from gsfmu.control.schedule import GainTable
from gsfmu.guidance.mission import lawnmower
from gsfmu.scenario.envelope import check_envelope
from gsfmu.scenario.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
YAW, GAMMA = math.radians(4.6), math.radians(19.5)
PAPER_GRID = GainTable([2.0], [-YAW, 0.0, YAW], [0.0, GAMMA], np.zeros((1, 3, 2, 5, 17)))   # the paper's box


def test_the_shipped_survey_is_the_generators_and_inside_the_paper_envelope():
    text = (ROOT / "scenarios" / "survey_lawnmower.toml").read_text()
    assert text == lawnmower()
    sc = load_scenario(ROOT / "scenarios" / "survey_lawnmower.toml")
    check_envelope(sc, PAPER_GRID)                       # 2 m/s / 25 m = 4.584 deg/s <= 4.6
    assert len(sc.segments) == 79 and sc.output.format == "binary"
    turn = math.pi / (2.0 / 25.0)
    assert sc.stop_time == pytest.approx(40 * 500.0 + 39 * turn, abs=1e-9)       # 21,531.5 s, about 6 h
    rates = [math.degrees(s.eta.yaw_rate) for s in sc.segments]
    assert rates[0::2] == [0.0] * 40 and rates[1::4] == [pytest.approx(4.5836624)] * 20
    assert all(r == -rates[1] for r in rates[3::4])
    # The reference: every leg 1 km north or south, the legs 50 m apart (180 deg turns of
    # the course, whatever the ramps: the turned angle is yaw rate x segment duration).
    ref = sc.reference()
    for k in range(0, 78, 2):
        a, b = ref(sc.segments[k].t_start), ref(sc.segments[k + 1].t_start)
        heading = math.atan2(b.p_dot[1], b.p_dot[0])
        assert abs(abs(b.p[0] - a.p[0]) - 1000.0) < 15.0 and abs(math.sin(heading)) < 1e-12
    # The legs' spacing: 50 m for sharp joints; the 6 s ramps into and out of each turn widen
    # it to the lateral offset of the ramped yaw-rate profile (r tau / T, r, then down to 0
    # over T), integrated here by quadrature: about 50.48 m (the README says so).
    from scipy.integrate import quad
    V, r, T, D = 2.0, 2.0 / 25.0, 6.0, math.pi / (2.0 / 25.0)

    def chi(tau):
        if tau <= T:
            return r * tau * tau / (2 * T)
        if tau <= D:
            return r * (tau - T / 2)
        u = tau - D
        return r * (D - T / 2) + r * (u - u * u / (2 * T))
    offset = quad(lambda tau: V * math.sin(chi(tau)), 0.0, D + T, points=[T, D], epsabs=1e-12, limit=200)[0]
    assert chi(D + T) == pytest.approx(math.pi, abs=1e-12) and 50.3 < offset < 50.6
    y_legs = [ref(sc.segments[k].t_start + 250.0).p[1] for k in range(0, 79, 2)]
    np.testing.assert_allclose(np.diff(y_legs), offset, atol=1e-6)


def test_a_turn_tighter_than_the_envelope_is_refused_naming_the_segment():
    sc = parse_scenario(lawnmower(legs=3, spacing_m=40.0), "<tight>")      # 2 m/s / 20 m = 5.73 deg/s
    with pytest.raises(ScenarioError, match=r"segment\[1\]\.yaw_rate_deg_s = 5\.72957.* outside the designed gain "
                                            r"envelope \[-4\.6, 4\.6\] deg/s"):
        check_envelope(sc, PAPER_GRID)


@pytest.mark.parametrize("kw, needle", [({"legs": 0}, "legs must be an integer >= 1"),
                                        ({"spacing_m": -5.0}, "spacing_m must be > 0"),
                                        ({"transition_s": 60.0}, "transition_s must be <= 39.26"),
                                        ({"output_format": "hdf5"}, 'output_format must be "csv" or "binary"')])
def test_bad_generator_arguments_name_the_argument(kw, needle):
    with pytest.raises(ValueError, match=needle):
        lawnmower(**kw)


def test_a_survey_in_a_current():
    sc = parse_scenario(lawnmower(legs=2, current_speed_m_s=0.2, current_direction_deg=90.0))
    assert sc.current.speed == 0.2 and sc.current.direction == pytest.approx(math.pi / 2)


def test_export_binds_a_long_segment_table_as_one_string_parameter():
    """SSD and OSP files of the 79-segment survey: the reference's segments are one String
    binding, segment_table, whose XML value parses back to the wired segments exactly (the
    types here are the interface table's, what the built FMUs declare)."""
    from xml.etree import ElementTree as ET

    from gsfmu.cosim.wiring import MODELS, prepare
    from gsfmu.export.osp import osp_system_structure
    from gsfmu.export.ssp import system_structure_description
    from gsfmu.export.values import scenario_parameters
    from gsfmu.fmu.interface import INTERFACES
    from gsfmu.guidance.reference import parse_segment_table
    sc = load_scenario(ROOT / "scenarios" / "survey_lawnmower.toml")
    params = scenario_parameters(sc)
    assert "segment_table" in params["reference"] and "segments.count" not in params["reference"]
    types = {s: {v.name: v.type for v in INTERFACES[m]} for s, m in MODELS.items()}
    wired = prepare(sc).segments
    ssd = ET.fromstring(system_structure_description(sc.name, params, types, {s: f"{s}.fmu" for s in MODELS}))
    osp = ET.fromstring(osp_system_structure(params, types, {s: f"{s}.fmu" for s in MODELS}))
    for root, attr in ((ssd, "name"), (osp, "variable")):
        [value] = [c for e in root.iter() if e.get(attr) == "segment_table" for c in e
                   if c.tag.endswith("String") and c.get("value") is not None]
        assert parse_segment_table(value.get("value"))[0] == list(wired)


def test_the_survey_master_steps_at_the_controllers_h_max_and_tracks_as_the_variable_step(built_fmus, paper_table):
    """The survey's own master (limit mode, held commands, one RK4 step per communication
    step) on a survey of two 300 m legs and one turn, through the FMUs: every step is the gain
    table's h_max for held commands at the scheduling point of the controller's sample before
    it (0.250-0.253 s on the paper table), except at most one step ending on each breakpoint
    (segment switches and ramp ends); and the run is within 1 cm of the default variable-step
    master's (rtol 1e-4, ramped commands), the project's bound for a master against its
    reference, each leg ending within 1 mm of the path in both."""
    import dataclasses

    from gsfmu.control.schedule import GainSchedule
    from gsfmu.cosim.run import run
    from gsfmu.cosim.wiring import breakpoints
    from gsfmu.results.summary import summarize
    from gsfmu.scenario.plant import MAX_SUBSTEP
    from gsfmu.scenario.scenario import MasterSettings
    sc = parse_scenario(lawnmower(legs=2, leg_length_m=300.0), "<short survey>")
    assert sc.master.mode == "limit" and sc.master.input_extrapolation == "hold" and sc.max_substep >= 0.26
    runs = {}
    for name, scenario in (("limit", sc), ("variable", dataclasses.replace(sc, master=MasterSettings(),
                                                                           max_substep=MAX_SUBSTEP))):
        res = run(scenario, built_fmus, progress=False)
        assert res.error is None
        runs[name] = res.recorder
        leg_ends = [s["position_error_end_m"] for s in summarize(res)["segments"]][0::2]
        assert len(leg_ends) == 2 and max(leg_ends) <= 1e-3
    rec = runs["limit"]
    t = np.array(rec.t)
    eta = rec.array()[:, [rec.variables.index(("controller", f"eta.{n}")) for n in ("speed", "yaw_rate", "gamma")]]
    sch = GainSchedule(paper_table)
    limits = np.array([sch.h_max_at(e, "held") for e in eta[:-1]])
    limits[0] = paper_table.h_max_grid("held").min()          # before the first sample: the table's minimum
    steps = np.diff(t)
    assert np.all(steps <= limits * (1 + 1e-9))
    short = steps < limits * (1 - 1e-9)
    breaks = breakpoints(sc) + [sc.stop_time]
    assert all(min(abs(b - e) for b in breaks) < 1e-9 for e in t[1:][short])
    assert short.sum() <= len(breaks)
    positions = {}
    for name, r in runs.items():
        a = r.array()
        positions[name] = (np.array(r.t), a[:, [r.variables.index(("plant", f"p.{c}")) for c in "xyz"]])
    (ta, pa), (tb, pb) = positions["limit"], positions["variable"]
    deviation = max(float(np.max(np.abs(pa[:, k] - np.interp(ta, tb, pb[:, k])))) for k in range(3))
    assert deviation <= 0.01


def test_the_cli_names_the_scenario_after_its_output_file(tmp_path, capsys):
    """``gsfmu mission lawnmower -o my.toml`` writes a scenario named ``my`` (its run writes
    results/my, not the shipped survey's folder); --name still wins; on stdout the name is
    the shipped survey's."""
    import gsfmu.cli.main as cli
    args = ["mission", "lawnmower", "--legs", "2"]
    assert cli.main([*args, "-o", str(tmp_path / "my_survey.toml")]) == 0
    assert load_scenario(tmp_path / "my_survey.toml").name == "my_survey"
    assert cli.main([*args, "-o", str(tmp_path / "other.toml"), "--name", "chosen"]) == 0
    assert load_scenario(tmp_path / "other.toml").name == "chosen"
    capsys.readouterr()
    assert cli.main(args) == 0
    assert parse_scenario(capsys.readouterr().out).name == "survey_lawnmower"


def test_the_cli_refuses_an_output_stem_that_is_not_a_scenario_name(tmp_path, capsys):
    import gsfmu.cli.main as cli
    with pytest.raises(SystemExit) as exc:
        cli.main(["mission", "lawnmower", "-o", str(tmp_path / "my survey.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "argument -o/--output" in err[0] and "--name" in err[0]
    assert not (tmp_path / "my survey.toml").exists()
