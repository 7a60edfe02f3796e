"""`gsfmu run`'s verdict on the scenario's targets, with the run faked (no FMUs): a line per
missed segment end and the count of met ones on stdout, and `--check` turning a miss into
status 3 (a run whose FMU failed stays status 1)."""
from pathlib import Path
from types import SimpleNamespace

import pytest

import gsfmu.cosim.scenario_run as scenario_run
from gsfmu.cli.main import main
from gsfmu.cli.parser import build_parser

S_MANOEUVRE = Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml"


@pytest.fixture
def ends(monkeypatch, tmp_path):
    """Set ``ends[:]`` to the (|p - p_R| at the end, target) of the faked run's segments and
    ``ends.error`` to make its FMU fail; returns the arguments of `gsfmu run` for it."""
    state = SimpleNamespace(segments=[], error=None)

    def run_scenario(scenario, out, fmu_dir, **kw):
        segs = [{"t_start_s": 20.0 * k, "t_end_s": 20.0 * (k + 1), "position_error_end_m": e,
                 "end_error_target_m": target} for k, (e, target) in enumerate(state.segments)]
        summary = {"segments": segs, "max_position_error_m": 0.1, "max_position_error_time_s": 1.0,
                   "rms_position_error_m": 0.05, "wall_time_s": 1.0, "realtime_factor": 40.0,
                   "results_file": "results.csv", "t_reached_s": 30.0,
                   "steps": {"accepted": 10, "rejected": 0, "dostep_calls": {"plant": 10}, "h_min_s": 0.1,
                             "h_mean_s": 0.1, "h_max_s": 0.1}}
        return scenario_run.ScenarioRun(summary, SimpleNamespace(error=state.error), Path(out), scenario,
                                        SimpleNamespace(mode="variable"))

    monkeypatch.setattr(scenario_run, "run_scenario", run_scenario)
    (tmp_path / "fmus").mkdir()
    state.argv = ["run", str(S_MANOEUVRE), "-o", str(tmp_path / "out"), "--fmus", str(tmp_path / "fmus")]
    return state


def test_each_missed_target_is_a_line_and_check_makes_it_status_3(ends, capsys):
    ends.segments = [(0.004, 0.01), (0.0723, 0.05), (0.05, 0.05), (0.2, 0.1)]
    assert main(ends.argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line for line in out if line.startswith("target")] == [
        "target missed: segment 1 (20.0 to 40.0 s): |p - p_R| = 0.0723 m at its end, target 0.0500 m",
        "target missed: segment 3 (60.0 to 80.0 s): |p - p_R| = 0.2000 m at its end, target 0.1000 m",
        "targets met: 2 of 4 segment ends"]
    assert main(ends.argv + ["--check"]) == 3
    ends.segments = [(0.004, 0.01), (0.05, 0.05)]
    assert main(ends.argv + ["--check"]) == 0
    assert "targets met: 2 of 2 segment ends" in capsys.readouterr().out.splitlines()


def test_a_failed_run_names_the_ends_it_did_not_reach_and_stays_status_1(ends, capsys):
    ends.segments, ends.error = [(0.004, 0.01), (None, 0.05)], RuntimeError("plant: fmi2DoStep failed")
    assert main(ends.argv + ["--check"]) == 1
    out, err = capsys.readouterr()
    assert "target missed: segment 1 (20.0 to 40.0 s): not reached, target 0.0500 m" in out.splitlines()
    assert "targets met: 1 of 2 segment ends" in out and "plant: fmi2DoStep failed" in err


def test_help_documents_check_and_its_status():
    run = build_parser()._subparsers._group_actions[0].choices["run"]
    text = " ".join(run.format_help().split())
    assert "--check" in text and "exit with status 3 when a segment end misses its target" in text


def _table(out: str) -> list[str]:
    """The segment-end lines of `gsfmu run`'s summary: up to the targets' lines."""
    lines = out.splitlines()
    return lines[:next(k for k, line in enumerate(lines) if line.startswith("target"))]


def test_a_long_mission_prints_its_largest_segment_ends_and_a_line_on_the_rest(ends, capsys):
    """79 segments (the survey's count): the 12 largest errors in time order with their
    index, then one line on the other 67 (their largest: the 13th largest) and the unreached."""
    import numpy as np
    from gsfmu.cli.text import SEGMENT_ROWS
    errors = [float(e) for e in np.random.default_rng(3).exponential(0.01, 75)] + [None] * 4
    ends.segments = [(e, 1.0) for e in errors]
    assert main(ends.argv) == 0
    table = _table(capsys.readouterr().out)
    assert table[0] == f"the {SEGMENT_ROWS} largest of 79 segment-end errors:" and len(table) == SEGMENT_ROWS + 3
    rows = [line.split() for line in table[2:-1]]
    index = [int(r[0]) for r in rows]
    ranked = sorted(range(75), key=lambda k: -errors[k])
    assert index == sorted(ranked[:SEGMENT_ROWS])
    for k, r in zip(index, rows):
        assert float(r[1]) == 20.0 * (k + 1) and float(r[2]) == pytest.approx(errors[k], rel=1e-3)
    assert table[-1].startswith(f"the other {79 - SEGMENT_ROWS} segment ends, at most "
                                f"{errors[ranked[SEGMENT_ROWS]]:.3g} m; 4 not reached")
    assert "summary.json" in table[-1]


def test_a_short_mission_prints_every_segment_end(ends, capsys):
    ends.segments = [(0.004, 0.01), (0.0723, 0.1), (None, 0.05)]
    main(ends.argv)
    assert _table(capsys.readouterr().out)[:4] == [
        " segment end  |p - p_R|   (m)", "        20.0     0.0040", "        40.0     0.0723", "        60.0          -"]
