"""Scenario files (gsfmu.scenario.scenario): the shipped scenarios, every validation rule, the gain
envelope check, and a fuzz test that only ScenarioError ever escapes the parser."""
import copy
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gsfmu.scenario.scenario as sc
from gsfmu.control.schedule import GainTable
from gsfmu.guidance.reference import TABLE_I, Segment, table_i_segments
from gsfmu.model.trim import Eta
from gsfmu.scenario.envelope import check_envelope, load_gain_table
from gsfmu.scenario.plant import ACTUATOR_KEYS, PLANT_KEYS
from gsfmu.scenario.sensors import SENSOR_KEYS
from gsfmu.scenario.scenario import Scenario, ScenarioError, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SHIPPED = ("s_manoeuvre", "helix_climb", "s_manoeuvre_current")

YAW = math.radians(4.6)
GAMMA = math.radians(19.5)


def paper_grid_table() -> GainTable:
    """A synthetic table on the paper's grid: V 2, yaw rate -4.6/0/4.6 deg/s, gamma 0/19.5 deg."""
    return GainTable([2.0], [-YAW, 0.0, YAW], [0.0, GAMMA], np.zeros((1, 3, 2, 5, 17)))


# --------------------------------------------------------------------------- a tiny TOML writer

def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)                       # nan, inf, -inf and 1e-05 are valid TOML
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    lines, tables = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append(f"[{k}]\n" + "".join(f"{json.dumps(kk)} = {_value(vv)}\n" for kk, vv in v.items()))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.extend(f"[[{k}]]\n" + "".join(f"{json.dumps(kk)} = {_value(vv)}\n" for kk, vv in x.items())
                          for x in v)
        else:
            lines.append(f"{json.dumps(k)} = {_value(v)}\n")
    return "".join(lines) + "\n" + "\n".join(tables)


def base_doc() -> dict:
    """A complete valid document: Table I with every optional table."""
    return {
        "name": "base", "description": "test", "stop_time_s": 200.0,
        "segment": [{"start_s": t, "speed_m_s": V, "yaw_rate_deg_s": yr, "gamma_deg": g} for t, V, yr, g in TABLE_I],
        "initial": {"position_m": [0.0, 0.0, 0.0], "heading_deg": 0.0, "speed_m_s": 2.0},
        "reference": {"position_m": [0.0, 0.0, 0.0], "course_deg": 0.0},
        "current": {"speed_m_s": 0.0, "direction_deg": 0.0, "w_body_m_s": 0.0},
        "master": {"mode": "variable", "step_s": 0.01, "rtol": 1e-4, "atol_m": 1e-3, "atol_rad": 1e-3,
                   "min_step_s": 1e-3, "max_step_s": 0.5},
        "controller": {"gain_table": "auto", "schedule_on": "measured", "anti_windup": True},
    }


# --------------------------------------------------------------------------- shipped scenarios

@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load(name):
    s = load_scenario(SCENARIOS / f"{name}.toml")
    assert isinstance(s, Scenario)
    assert s.name == name
    assert s.description
    assert s.source == str(SCENARIOS / f"{name}.toml")
    assert all(seg.course_offset == 0.0 for seg in s.segments)
    assert s.segments[0].t_start == 0.0 and s.stop_time > s.segments[-1].t_start
    s.reference()(s.stop_time)               # the reference accepts the segments


def test_s_manoeuvre_is_table_i_exactly():
    s = load_scenario(SCENARIOS / "s_manoeuvre.toml")
    expected = tuple(Segment(t, Eta.from_paper_units(V, yr, g)) for t, V, yr, g in TABLE_I)
    assert s.segments == expected
    assert s.segments == tuple(table_i_segments())
    assert s.stop_time == 200.0
    assert s.master.mode == "variable"
    assert s.current.speed == 0.0
    assert s.controller.gain_table is None and s.controller.schedule_on == "measured"
    assert s.controller.anti_windup is True
    assert dataclasses.asdict(s.master) == {"mode": "variable", "step": 0.01, "rtol": 1e-5, "atol": 1e-5,
                                            "atol_angle": 1e-5, "atol_velocity": 1.5e-4, "atol_rate": 1.5e-4,
                                            "min_step": 1e-3, "max_step": 0.5, "input_extrapolation": "linear",
                                            "error_estimate": "extrapolation", "atol_command_angle": 1e-2,
                                            "atol_command_speed": 10.0}
    # The flat views.
    assert s.reference_position == s.reference_start.position and s.reference_course == 0.0
    assert s.initial_position == (0.0, 0.0, 0.0) and s.initial_heading is None
    assert (s.gain_table, s.schedule_on, s.anti_windup) == (None, "measured", True)


def test_s_manoeuvre_current_is_table_i_in_a_cross_current():
    s = load_scenario(SCENARIOS / "s_manoeuvre_current.toml")
    assert s.segments == load_scenario(SCENARIOS / "s_manoeuvre.toml").segments
    assert s.current.speed == 0.3
    # Across the first leg: the current is perpendicular to the initial course.
    assert math.cos(s.current.direction - s.reference_start.course) == pytest.approx(0.0, abs=1e-12)
    assert s.current.w == 0.0


def test_helix_climb_stays_in_the_paper_envelope_and_climbs():
    s = load_scenario(SCENARIOS / "helix_climb.toml")
    assert s.master.mode == "fixed"
    assert any(seg.eta.yaw_rate != 0.0 and seg.eta.gamma > 0.0 for seg in s.segments)
    assert all(0.0 <= seg.eta.gamma <= GAMMA for seg in s.segments)
    ref = s.reference()
    assert ref(s.stop_time).p[2] < s.reference_start.position[2] - 50.0      # climbed (z is down)
    assert ref(s.stop_time).p[2] > 0.0                                        # still submerged


def test_defaults_of_a_minimal_document():
    s = parse_scenario('stop_time_s = 10\n[[segment]]\nstart_s = 0\nspeed_m_s = 1.5\n'
                       'yaw_rate_deg_s = 0\ngamma_deg = 0\n[reference]\nposition_m = [1, 2, 3]\ncourse_deg = 90\n')
    assert s.name == "scenario" and s.description == "" and s.source == "<string>"
    assert s.stop_time == 10.0 and isinstance(s.stop_time, float)
    assert s.initial.position == (1.0, 2.0, 3.0)          # the reference start
    assert s.initial.speed == 1.5 and s.initial.heading is None
    assert s.reference_start.course == pytest.approx(math.pi / 2)
    assert s.current.speed == 0.0 and s.current.w == 0.0
    assert s.master == sc.MasterSettings()
    assert s.controller == sc.ControllerSettings()
    assert s.spans() == [(0.0, 10.0)]
    assert s.end_error_targets == (0.05,) and s.end_error_target(0) == 0.05


def test_master_settings_read_back_under_their_file_keys():
    """MasterSettings.as_toml gives each [master] key the value the file set: every key, each
    set to a value of its own (so a key mapped to the wrong field shows)."""
    given = {"mode": "variable", "step_s": 0.011, "error_estimate": "step-doubling", "rtol": 1.3e-4,
             "atol_m": 1.7e-3, "atol_rad": 1.9e-3, "atol_m_s": 2.3e-3, "atol_rad_s": 2.9e-3,
             "atol_cmd_rad": 3.1e-2, "atol_cmd_rpm": 37.0, "min_step_s": 4.1e-3, "max_step_s": 0.43,
             "input_extrapolation": "hold"}
    assert set(given) == set(sc.MASTER_KEYS)
    lines = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in given.items())
    s = parse_scenario('stop_time_s = 10\n[[segment]]\nstart_s = 0\nspeed_m_s = 1.5\n'
                       f'yaw_rate_deg_s = 0\ngamma_deg = 0\n[master]\n{lines}\n')
    assert s.master.as_toml() == given and list(s.master.as_toml()) == list(sc.MASTER_KEYS)


def test_end_error_targets_per_segment():
    doc = base_doc()
    doc["targets"] = {"end_error_m": [0.01, 0.05, 0.05, 0.01, 0.05, 0.05, 0.01]}
    s = parse_scenario(doc)
    assert [s.end_error_target(k) for k in range(7)] == doc["targets"]["end_error_m"]


def test_reference_transition_is_read_and_reaches_the_reference():
    doc = base_doc()
    assert parse_scenario(doc).reference_start.transition == 0.0           # default: steps
    doc["reference"]["transition_s"] = 20                                 # = the shortest segment: allowed
    assert parse_scenario(doc).reference_start.transition == 20.0
    doc["reference"]["transition_s"] = 6.0
    s = parse_scenario(doc)
    assert s.reference().transition == 6.0
    assert s.reference()(43.0).eta[1] == pytest.approx(YAW / 2)           # halfway up the 40 s ramp


def test_parse_accepts_a_mapping_and_names_after_the_file(tmp_path):
    doc = base_doc()
    del doc["name"]
    assert parse_scenario(doc).segments == tuple(table_i_segments())
    path = tmp_path / "my_run.toml"
    path.write_text(to_toml(doc))
    s = load_scenario(path)
    assert s.name == "my_run"
    assert s.initial.heading == 0.0
    assert s.spans()[1] == (40.0, 60.0) and s.spans()[-1] == (160.0, 200.0)
    with pytest.raises(TypeError):
        parse_scenario(42)


def test_gain_table_path_is_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "tables").mkdir()
    paper_grid_table().save(tmp_path / "tables" / "k.json")
    doc = base_doc()
    doc["controller"]["gain_table"] = "tables/k.json"
    path = tmp_path / "run.toml"
    path.write_text(to_toml(doc))
    s = load_scenario(path)
    assert s.controller.gain_table == tmp_path / "tables" / "k.json"
    table = load_gain_table(s)
    assert table.bounds() == paper_grid_table().bounds()
    assert load_gain_table(load_scenario(SCENARIOS / "s_manoeuvre.toml")) is None

    doc["controller"]["gain_table"] = "tables/missing.json"
    path.write_text(to_toml(doc))
    with pytest.raises(ScenarioError, match=r"run\.toml: controller\.gain_table = .*missing\.json"):
        load_gain_table(load_scenario(path))


def test_docstring_documents_every_key():
    """The schema table of the module docstring and the parser's key sets agree."""
    documented = set(re.findall(r"^    ((?:[a-z_]+(?:\[k\])?\.)*[a-z_]+)\s{2,}(?:string|number|array|table|boolean|integer)",
                                sc.__doc__, flags=re.M))
    keys = set(sc._TOP_KEYS) - {"segment", "initial", "reference", "current", "master", "controller", "targets",
                                "output", "plant", "sensors"} | {"plant.actuators"}
    for prefix, names in (("segment[k]", sc._SEGMENT_KEYS), ("initial", sc._INITIAL_KEYS),
                          ("reference", sc._REFERENCE_KEYS), ("current", sc._CURRENT_KEYS),
                          ("master", sc.MASTER_KEYS), ("controller", sc._CONTROLLER_KEYS),
                          ("targets", sc._TARGET_KEYS), ("output", sc._OUTPUT_KEYS),
                          ("plant.actuators", ACTUATOR_KEYS),
                          ("plant", set(PLANT_KEYS) - {"actuators"}), ("sensors", (*SENSOR_KEYS, "seed"))):
        keys |= {f"{prefix}.{n}" for n in names}
    assert documented == keys


# --------------------------------------------------------------------------- validation rules

def _set(path: str, value):
    """A mutation setting the dotted path (``segment[3].speed_m_s``) of the base document."""
    def mutate(doc):
        *parents, last = path.split(".")
        node = doc
        for p in parents:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", p)
            node = node[m[1]][int(m[2])] if m else node[p]
        m = re.fullmatch(r"(\w+)\[(\d+)\]", last)
        if m:
            node[m[1]][int(m[2])] = value
        else:
            node[last] = value
    return mutate


def _delete(path: str):
    def mutate(doc):
        *parents, last = path.split(".")
        node = doc
        for p in parents:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", p)
            node = node[m[1]][int(m[2])] if m else node[p]
        del node[last]
    return mutate


def _both(*mutations):
    def mutate(doc):
        for m in mutations:
            m(doc)
    return mutate


# (id, mutation of the base document, key path in the message, offending value as written, other text)
RULES = [
    ("unknown-top-key", _set("stop_tme_s", 200.0), "stop_tme_s", "200.0", "did you mean 'stop_time_s'"),
    ("unknown-key-in-master", _set("master.rtoll", 1e-4), "master.rtoll", "0.0001", "did you mean 'rtol'"),
    ("unknown-key-in-segment", _set("segment[3].speed", 2.0), "segment[3].speed", "2.0", "unknown key"),
    ("unknown-key-in-current", _set("current.vertical_m_s", 0.1), "current.vertical_m_s", "0.1", "unknown key"),
    ("unknown-key-in-initial", _set("initial.depth_m", 5.0), "initial.depth_m", "5.0", "unknown key"),
    ("target-not-positive", _set("targets", {"end_error_m": 0.0}), "targets.end_error_m", "0.0", "must be > 0"),
    ("targets-one-per-segment", _set("targets", {"end_error_m": [0.05, 0.01]}), "targets.end_error_m",
     "[0.05, 0.01]", "one value per segment (7), got 2"),
    ("target-string", _set("targets", {"end_error_m": "5 cm"}), "targets.end_error_m", '"5 cm"', "must be a number"),
    ("string-for-number", _set("stop_time_s", "200"), "stop_time_s", '"200"', "must be a number"),
    ("string-for-speed", _set("segment[1].speed_m_s", "fast"), "segment[1].speed_m_s", '"fast"', "a string"),
    ("bool-for-number", _set("segment[0].speed_m_s", True), "segment[0].speed_m_s", "true", "a boolean"),
    ("bool-for-step", _set("master.step_s", False), "master.step_s", "false", "must be a number"),
    ("array-for-number", _set("segment[2].gamma_deg", [1.0]), "segment[2].gamma_deg", "[1.0]", "an array"),
    ("nan", _set("segment[2].gamma_deg", math.nan), "segment[2].gamma_deg", "nan", "finite"),
    ("inf", _set("stop_time_s", math.inf), "stop_time_s", "inf", "finite"),
    ("-inf-yaw-rate", _set("segment[4].yaw_rate_deg_s", -math.inf), "segment[4].yaw_rate_deg_s", "-inf", "finite"),
    ("missing-stop-time", _delete("stop_time_s"), "stop_time_s", None, "missing required key"),
    ("missing-segments", _delete("segment"), "segment", None, "missing required key"),
    ("empty-segments", _set("segment", []), "segment", None, "at least one"),
    ("segment-as-table", _set("segment", {"start_s": 0.0}), "segment", None, "[[segment]]"),
    ("missing-start", _delete("segment[3].start_s"), "segment[3].start_s", None, "missing required key"),
    ("missing-speed", _delete("segment[3].speed_m_s"), "segment[3].speed_m_s", None, "missing required key"),
    ("missing-yaw-rate", _delete("segment[3].yaw_rate_deg_s"), "segment[3].yaw_rate_deg_s", None, "missing"),
    ("missing-gamma", _delete("segment[3].gamma_deg"), "segment[3].gamma_deg", None, "missing required key"),
    ("first-start-late", _set("segment[0].start_s", 5.0), "segment[0].start_s", "5.0", "must start at 0.0 s"),
    ("first-start-negative", _set("segment[0].start_s", -1.0), "segment[0].start_s", "-1.0", "must start at 0.0"),
    ("unordered", _set("segment[2].start_s", 30.0), "segment[2].start_s", "30.0", "previous starts at 40.0 s"),
    ("duplicate-start", _set("segment[2].start_s", 40.0), "segment[2].start_s", "40.0", "same time as segment[1]"),
    ("stop-before-last-start", _set("stop_time_s", 150.0), "stop_time_s", "150.0", "segment[6].start_s = 160.0"),
    ("stop-at-last-start", _set("stop_time_s", 160.0), "stop_time_s", "160.0", "must be after the last"),
    ("zero-speed", _set("segment[5].speed_m_s", 0.0), "segment[5].speed_m_s", "0.0", "> 0 m/s"),
    ("negative-speed", _set("segment[1].speed_m_s", -2.0), "segment[1].speed_m_s", "-2.0", "> 0 m/s"),
    ("gamma-90", _set("segment[2].gamma_deg", 90.0), "segment[2].gamma_deg", "90.0", "< 90 deg"),
    ("gamma-minus-95", _set("segment[2].gamma_deg", -95), "segment[2].gamma_deg", "-95", "< 90 deg"),
    ("bad-mode", _set("master.mode", "adaptive"), "master.mode", '"adaptive"', '"fixed", "variable", "limit"'),
    ("max-substep-zero", lambda d: d.update(plant={"max_substep_s": 0.0}), "plant.max_substep_s", "0.0",
     "[0.001, 1] s"),
    ("max-substep-below-the-work-bound", lambda d: d.update(plant={"max_substep_s": 1e-5}), "plant.max_substep_s",
     "1e-05", "[0.001, 1] s"),
    ("max-substep-above-1-s", lambda d: d.update(plant={"max_substep_s": 1.5}), "plant.max_substep_s", "1.5",
     "[0.001, 1] s"),
    ("mode-not-string", _set("master.mode", 1), "master.mode", "1", "must be a string"),
    ("zero-step", _set("master.step_s", 0.0), "master.step_s", "0.0", "must be > 0"),
    ("negative-min-step", _set("master.min_step_s", -1e-3), "master.min_step_s", "-0.001", "must be > 0"),
    ("zero-max-step", _set("master.max_step_s", 0), "master.max_step_s", "0", "must be > 0"),
    ("zero-atol", _set("master.atol_m", 0.0), "master.atol_m", "0.0", "must be > 0"),
    ("negative-atol-rad", _set("master.atol_rad", -1), "master.atol_rad", "-1", "must be > 0"),
    ("zero-atol-m-s", _set("master.atol_m_s", 0.0), "master.atol_m_s", "0.0", "must be > 0"),
    ("negative-atol-rad-s", _set("master.atol_rad_s", -1e-5), "master.atol_rad_s", "-1e-05", "must be > 0"),
    ("bad-extrapolation", _set("master.input_extrapolation", "cubic"), "master.input_extrapolation", '"cubic"',
     '"linear", "hold"'),
    ("bad-error-estimate", _set("master.error_estimate", "richardson"), "master.error_estimate", '"richardson"',
     '"extrapolation", "step-doubling"'),
    ("zero-atol-cmd-rad", _set("master.atol_cmd_rad", 0), "master.atol_cmd_rad", "0", "must be > 0"),
    ("negative-atol-cmd-rpm", _set("master.atol_cmd_rpm", -10), "master.atol_cmd_rpm", "-10", "must be > 0"),
    ("min-above-max", _both(_set("master.min_step_s", 1.0), _set("master.step_s", 1.0)),
     "master.min_step_s", "1.0", "master.max_step_s = 0.5"),
    ("initial-step-above-max", _set("master.step_s", 1.0), "master.step_s", "1.0", "[0.001, 0.5]"),
    ("step-above-stop-time", _both(_set("master.mode", "fixed"), _set("master.step_s", 500.0)),
     "master.step_s", "500.0", "stop_time_s = 200.0"),
    ("zero-rtol", _set("master.rtol", 0.0), "master.rtol", "0.0", "0 < rtol < 1"),
    ("negative-rtol", _set("master.rtol", -1e-6), "master.rtol", "-1e-06", "0 < rtol < 1"),
    ("negative-current", _set("current.speed_m_s", -0.3), "current.speed_m_s", "-0.3", ">= 0 m/s"),
    ("negative-transition", _set("reference.transition_s", -1.0), "reference.transition_s", "-1.0", ">= 0 s"),
    ("transition-longer-than-a-segment", _set("reference.transition_s", 20.5), "reference.transition_s", "20.5",
     "must be <= 20.0 s, the duration of the shortest segment after the first (segment[1])"),
    ("transition-not-number", _set("reference.transition_s", "6 s"), "reference.transition_s", '"6 s"',
     "must be a number (s)"),
    ("current-nan-direction", _set("current.direction_deg", math.nan), "current.direction_deg", "nan", "finite"),
    ("bad-schedule-on", _set("controller.schedule_on", "estimated"), "controller.schedule_on", '"estimated"',
     '"measured", "reference"'),
    ("empty-gain-table", _set("controller.gain_table", ""), "controller.gain_table", '""', '"auto" or the path'),
    ("anti-windup-int", _set("controller.anti_windup", 1), "controller.anti_windup", "1", "true or false"),
    ("bad-derivative", _set("controller.derivative", "exact"), "controller.derivative", '"exact"',
     '"difference", "kinematic"'),
    ("bad-feedback", _set("controller.feedback", "observer"), "controller.feedback", '"observer"',
     '"state", "output"'),
    ("output-feedback-kinematic", _both(_set("controller.feedback", "output"), _set("controller.schedule_on", "reference"),
                                        _set("controller.derivative", "kinematic")),
     "controller.derivative", '"kinematic"', 'must be "difference" with feedback = "output"'),
    ("output-feedback-measured-eta", _set("controller.feedback", "output"), "controller.schedule_on", '"measured"',
     'must be "reference" with feedback = "output"'),
    ("negative-noise", _set("sensors", {"position_std_m": -0.25}), "sensors.position_std_m", "-0.25",
     "must be >= 0 m (a standard deviation"),
    ("noise-string", _set("sensors", {"heading_std_deg": "1 deg"}), "sensors.heading_std_deg", '"1 deg"',
     "must be a number (deg)"),
    ("noise-nan", _set("sensors", {"velocity_std_m_s": math.nan}), "sensors.velocity_std_m_s", "nan", "finite"),
    ("seed-negative", _set("sensors", {"seed": -1}), "sensors.seed", "-1", "must be an integer in 0..2147483647"),
    ("seed-float", _set("sensors", {"seed": 1.5}), "sensors.seed", "1.5", "must be an integer in 0..2147483647"),
    ("seed-too-large", _set("sensors", {"seed": 2 ** 31}), "sensors.seed", "2147483648", "integer in 0..2147483647"),
    ("unknown-sensor-key", _set("sensors", {"usbl_std_m": 0.2}), "sensors.usbl_std_m", "0.2", "unknown key"),
    ("position-two-numbers", _set("initial.position_m", [0.0, 0.0]), "initial.position_m", "[0.0, 0.0]",
     "3 finite numbers"),
    ("position-four-numbers", _set("reference.position_m", [0, 0, 0, 0]), "reference.position_m", "[0, 0, 0, 0]",
     "got 4 elements"),
    ("position-string-element", _set("initial.position_m", [0.0, 0.0, "deep"]), "initial.position_m",
     '[0.0, 0.0, "deep"]', "a string in it"),
    ("position-nan-element", _set("reference.position_m", [0.0, math.nan, 0.0]), "reference.position_m",
     "[0.0, nan, 0.0]", "3 finite numbers"),
    ("position-bool-element", _set("initial.position_m", [0.0, True, 0.0]), "initial.position_m",
     "[0.0, true, 0.0]", "a boolean in it"),
    ("position-scalar", _set("initial.position_m", 5.0), "initial.position_m", "5.0", "got a number"),
    ("initial-speed-zero", _set("initial.speed_m_s", 0.0), "initial.speed_m_s", "0.0", "> 0 m/s"),
    ("master-not-table", _set("master", "fast"), "master", '"fast"', "must be a table"),
    ("segment-not-table", _set("segment", [1.0, 2.0]), "segment[0]", "1.0", "must be a table"),
    ("bad-name", _set("name", "my run!"), "name", '"my run!"', "letters, digits"),
    ("description-not-string", _set("description", 3), "description", "3", "must be a string"),
]


@pytest.mark.parametrize("mutate, key, value, text", [r[1:] for r in RULES], ids=[r[0] for r in RULES])
def test_validation_rule(tmp_path, mutate, key, value, text):
    doc = base_doc()
    mutate(doc)
    path = tmp_path / "bad.toml"
    path.write_text(to_toml(doc))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: {key}"), msg
    if value is not None:
        assert f"{key} = {value}" in msg, msg
    assert text in msg, msg
    assert "\n" not in msg
    assert isinstance(info.value, ValueError) and info.value.key == key
    # The same document as a mapping gives the same message.
    with pytest.raises(ScenarioError) as info2:
        parse_scenario(doc, source=str(path))
    assert str(info2.value) == msg


def test_base_document_is_valid(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(to_toml(base_doc()))
    assert load_scenario(path).segments == tuple(table_i_segments())


def test_toml_syntax_error_names_file_and_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\nstop_time_s = 200.0\n[[segment]\nstart_s = 0.0\n')
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(path))}: invalid TOML: .*line 3"):
        load_scenario(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing\.toml: cannot read scenario file"):
        load_scenario(tmp_path / "missing.toml")
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match=r"latin1\.toml: not UTF-8"):
        load_scenario(path)


def test_huge_integers_are_rejected_cleanly():
    doc = base_doc()
    doc["stop_time_s"] = 10 ** 400
    with pytest.raises(ScenarioError, match="stop_time_s = 1000.*must be a finite number"):
        parse_scenario(doc)


# --------------------------------------------------------------------------- gain envelope

@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_are_inside_the_paper_envelope(name):
    check_envelope(load_scenario(SCENARIOS / f"{name}.toml"), paper_grid_table())


@pytest.mark.parametrize("path, value, key, message", [
    ("segment[4].yaw_rate_deg_s", 9.0, "segment[4].yaw_rate_deg_s",
     "segment[4].yaw_rate_deg_s = 9.0 is outside the designed gain envelope [-4.6, 4.6] deg/s"),
    ("segment[2].gamma_deg", -5.0, "segment[2].gamma_deg",
     "segment[2].gamma_deg = -5.0 is outside the designed gain envelope [0.0, 19.5] deg"),
    ("segment[6].speed_m_s", 2.5, "segment[6].speed_m_s",
     "segment[6].speed_m_s = 2.5 is outside the designed gain envelope [2.0, 2.0] m/s"),
    ("segment[0].speed_m_s", 2.0001, "segment[0].speed_m_s", "= 2.0001 is outside"),
])
def test_check_envelope_names_the_segment_and_component(tmp_path, path, value, key, message):
    doc = base_doc()
    _set(path, value)(doc)
    file = tmp_path / "out.toml"
    file.write_text(to_toml(doc))
    s = load_scenario(file)
    with pytest.raises(ScenarioError) as info:
        check_envelope(s, paper_grid_table())
    assert message in str(info.value)
    assert str(info.value).startswith(f"{file}: {key} = ")
    assert info.value.key == key


def test_check_envelope_tolerance_on_single_value_axes():
    table = paper_grid_table()
    doc = base_doc()
    doc["segment"] = doc["segment"][:1]
    for V in (2.0, 2.0 * (1 + 1e-12), 2.0 * (1 - 1e-12)):
        doc["segment"][0]["speed_m_s"] = V
        check_envelope(parse_scenario(doc), table)
    for V in (2.0 * (1 + 1e-8), 2.0 * (1 - 1e-8)):
        doc["segment"][0]["speed_m_s"] = V
        with pytest.raises(ScenarioError, match=r"segment\[0\]\.speed_m_s"):
            check_envelope(parse_scenario(doc), table)
    # The corners of the grid, written in degrees, are inside.
    doc["segment"][0].update(speed_m_s=2.0, yaw_rate_deg_s=-4.6, gamma_deg=19.5)
    check_envelope(parse_scenario(doc), table)


# --------------------------------------------------------------------------- fuzz

_ALL_KEYS = sorted(set(sc._TOP_KEYS + sc._SEGMENT_KEYS + sc._INITIAL_KEYS + sc._REFERENCE_KEYS
                       + sc._CURRENT_KEYS + sc.MASTER_KEYS + sc._CONTROLLER_KEYS + sc._TARGET_KEYS))
_keys = st.one_of(st.sampled_from(_ALL_KEYS), st.text(max_size=8), st.integers(-3, 3))
_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-10 ** 400, 10 ** 400), st.floats(),
    st.sampled_from([0, 0.0, -0.0, 1e-300, 1e308, -1e308, 90.0, 2.0, 4.6, 19.5, 200.0]),
    st.text(max_size=12), st.sampled_from(["auto", "fixed", "variable", "measured", "reference", ""]),
    st.datetimes(), st.dates(), st.times())
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(_keys, inner, max_size=4)),
                       max_leaves=12)
_random_docs = st.dictionaries(_keys, _values, max_size=8)


@st.composite
def _mutated_docs(draw):
    """The valid base document with a few random edits at random depths."""
    doc = copy.deepcopy(base_doc())
    for _ in range(draw(st.integers(1, 3))):
        node = doc
        while True:
            children = [k for k, v in (node.items() if isinstance(node, dict) else enumerate(node))
                        if isinstance(v, (dict, list))]
            if not children or draw(st.booleans()):
                break
            node = node[draw(st.sampled_from(children))]
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        op = draw(st.sampled_from(["set", "delete", "add"]))
        if op == "set" and keys:
            node[draw(st.sampled_from(keys))] = draw(_values)
        elif op == "delete" and keys:
            k = draw(st.sampled_from(keys))
            node.pop(k)
        elif isinstance(node, dict):
            node[draw(_keys)] = draw(_values)
        else:
            node.append(draw(_values))
    return doc


_toml_lines = st.lists(st.one_of(
    st.builds(lambda k, v: f"{k} = {v}", st.sampled_from(_ALL_KEYS),
              st.sampled_from(["0", "2.0", "-4.6", "nan", "inf", "true", '"auto"', '"fixed"', "[0, 0, 0]",
                               "[1, 2]", "{a = 1}", "1979-05-27", "07:32:00", "'x'", "1e999", "0x10"])),
    st.sampled_from(["[[segment]]", "[master]", "[controller]", "[initial]", "[reference]", "[current]",
                     "[segment]", "[[master]]", "[master.sub]", "stop_time_s = 200", "start_s = 0.0"]),
    st.text(max_size=20)), max_size=25)
_SHIPPED_TEXT = (SCENARIOS / "s_manoeuvre.toml").read_text()


@st.composite
def _texts(draw):
    kind = draw(st.sampled_from(["random", "lines", "spliced"]))
    if kind == "random":
        return draw(st.text(max_size=200))
    if kind == "lines":
        return "\n".join(draw(_toml_lines))
    i = draw(st.integers(0, len(_SHIPPED_TEXT)))
    j = draw(st.integers(i, min(len(_SHIPPED_TEXT), i + 40)))
    return _SHIPPED_TEXT[:i] + draw(st.text(max_size=20)) + _SHIPPED_TEXT[j:]


def _check_parse(doc):
    try:
        s = parse_scenario(doc, source="fuzz.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.toml: ")
        return
    assert isinstance(s, Scenario)
    starts = [seg.t_start for seg in s.segments]
    assert starts[0] == 0.0 and all(b > a for a, b in zip(starts, starts[1:])) and s.stop_time > starts[-1]
    assert all(seg.eta.speed > 0 and abs(seg.eta.gamma) < math.pi / 2 for seg in s.segments)
    assert s.master.mode in sc.MODES and s.master.min_step <= s.master.max_step


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(_random_docs, _mutated_docs()))
def test_fuzz_mappings_raise_only_scenario_error(doc):
    _check_parse(doc)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_texts())
def test_fuzz_text_raises_only_scenario_error(text):
    _check_parse(text)


def test_any_number_of_segments_and_the_output_table():
    """1,200 segments load (the reference FMU takes them as its segment_table text); the
    [output] table's keys and their limits."""
    from gsfmu.cosim.wiring import reference_segment_parameters
    from gsfmu.fmu.interface import INTERFACES
    from gsfmu.guidance.reference import Segment, parse_segment_table
    segs = "".join(f"[[segment]]\nstart_s = {10.0 * k}\nspeed_m_s = 2.0\nyaw_rate_deg_s = {(-1) ** k * 1.0}\n"
                   f"gamma_deg = 0.0\n" for k in range(1200))
    sc = parse_scenario(f"stop_time_s = 12005\n{segs}[output]\nformat = \"binary\"\ninterval_s = 0.5\n")
    assert len(sc.segments) == 1200 and sc.output.format == "binary" and sc.output.interval == 0.5
    assert parse_scenario(f"stop_time_s = 12005\n{segs}").output.format == "csv"
    wired = [Segment(s.t_start, s.eta, 0.01 * k) for k, s in enumerate(sc.segments)]
    rp = reference_segment_parameters(wired)
    assert set(rp) == {"segment_table"}
    table = next(v for v in INTERFACES["TrajectoryReference"] if v.name == "segment_table")
    assert table.problem(rp["segment_table"]) is None
    assert parse_segment_table(rp["segment_table"])[0] == wired             # exact round trip
    # rows separated by spaces or ";" too (XML attribute newline normalization), header optional
    body = rp["segment_table"].split("\n", 1)[1]
    assert parse_segment_table(body.replace("\n", " "))[0] == wired == parse_segment_table(body.replace("\n", ";"))[0]
    assert set(reference_segment_parameters(wired[:16])) == {"segments.count"} | {
        f"segment[{k}].{a}" for k in range(16) for a in ("t_start", "speed", "yaw_rate", "gamma", "course_offset")}
    assert "row 3: speed_m_s must be > 0" in table.problem("0,2,0,0,0\n10,2,0,0,0\n20,0,0,0,0\n")
    assert "row 2: t_start_s = 0.0 must be greater" in table.problem("0,2,0,0,0\n0,2,0,0,0\n")
    assert "expected 5" in table.problem("0,2,0,0\n")
    for key, value, needle in (("format", "parquet", '"csv", "binary"'), ("interval_s", -1.0, ">= 0 s"),
                               ("interval_s", 1e6, "<= stop_time_s")):
        with pytest.raises(ScenarioError, match=re.escape(needle)) as exc:
            one = "[[segment]]\nstart_s = 0.0\nspeed_m_s = 2.0\nyaw_rate_deg_s = 0.0\ngamma_deg = 0.0\n"
            parse_scenario(f"stop_time_s = 100\n{one}[output]\n{key} = {value!r}\n".replace("'", '"'))
        assert f"output.{key}" in str(exc.value)


def test_sensors_and_derivative_reach_the_controller_fmu_parameters():
    """The noise scenario's [sensors] in SI, and the controller FMU's parameters from them; a
    scenario without [sensors] sets none of them (the FMU's defaults: exact measurements, the
    differenced derivative path)."""
    from gsfmu.cosim.wiring import prepare
    sc = load_scenario(SCENARIOS / "s_manoeuvre_noise.toml")
    assert sc.controller.derivative == "kinematic" and sc.sensors.enabled and sc.master.mode == "fixed"
    assert sc.sensors.heading == pytest.approx(math.radians(1.0), rel=1e-15)
    assert sc.sensors.rate == pytest.approx(math.radians(0.05), rel=1e-15)
    params = prepare(sc).controller
    assert params["derivative"] == "kinematic"
    assert {k: params[f"noise.{k}"] for k in sc.sensors.to_dict()} == sc.sensors.to_dict()
    plain = prepare(load_scenario(SCENARIOS / "s_manoeuvre_ramped.toml")).controller
    assert not any(k.startswith("noise.") or k == "derivative" for k in plain)


def test_the_output_feedback_scenarios_reach_the_controller_fmu_parameters():
    """controller.feedback = "output" sets the controller FMU's ``feedback``; a state-feedback
    scenario sets none (the FMU's default, "state")."""
    from gsfmu.cosim.wiring import prepare
    for name in ("s_manoeuvre_output_feedback.toml", "s_manoeuvre_output_feedback_ramped.toml"):
        sc = load_scenario(SCENARIOS / name)
        assert sc.controller.feedback == "output" and sc.schedule_on == "reference" and sc.actuators is None
        assert prepare(sc).controller["feedback"] == "output"
    assert "feedback" not in prepare(load_scenario(SCENARIOS / "s_manoeuvre_ramped.toml")).controller


def test_a_gain_table_of_the_other_kind_is_named(tmp_path, paper_table):
    """load_gain_table refuses a state-feedback table for feedback = "output" (and the other way),
    naming controller.gain_table and both kinds."""
    from gsfmu.scenario.envelope import load_gain_table
    table = paper_table.save(tmp_path / "state.json")
    doc = base_doc()
    _set("controller.feedback", "output")(doc)
    _set("controller.schedule_on", "reference")(doc)
    _set("controller.gain_table", str(table))(doc)
    path = tmp_path / "of.toml"
    path.write_text(to_toml(doc))
    with pytest.raises(ScenarioError) as info:
        load_gain_table(load_scenario(path))
    assert info.value.key == "controller.gain_table"
    assert "it holds a state-feedback controller, but controller.feedback = 'output'" in str(info.value)
