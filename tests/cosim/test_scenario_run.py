"""run_scenario (gsfmu.cosim.scenario_run), what `gsfmu run` does, with the artifacts and the
co-simulation faked: the folder it writes, the master settings it runs with, and a Ctrl-C in
mid-run or while the results are written leaving the previous results folder as it was.
(tests/cosim/test_run_path.py runs it with the FMUs, through the command line.)"""
from pathlib import Path

import pytest

import gsfmu.cosim.artifacts as artifacts
import gsfmu.cosim.scenario_run as scenario_run
from gsfmu.results.folder import Interrupted
from gsfmu.scenario.scenario import load_scenario

S_MANOEUVRE = Path(__file__).resolve().parents[2] / "scenarios" / "s_manoeuvre.toml"


class _Result:
    error = None


@pytest.fixture
def faked(monkeypatch):
    """No FMUs, no co-simulation, no figures: ``calls`` records the master each run got;
    ``stop`` makes the run raise what it holds (at the run or while writing)."""
    import gsfmu.report.figures
    import gsfmu.report.html
    import gsfmu.results.summary
    state = {"masters": [], "stop_run": None, "stop_writing": None}

    def run_streamed(scenario, fmus, out_dir, master, progress=True, observers=()):
        state["masters"].append(master)
        (Path(out_dir) / "summary.json").write_text("new")
        if state["stop_run"] is not None:
            raise state["stop_run"]
        return {"completed": True}, _Result()

    def figures(results, out):
        if state["stop_writing"] is not None:
            raise state["stop_writing"]
        return []

    monkeypatch.setattr(artifacts, "ensure_artifacts", lambda sc, fmu_dir, **kw: artifacts.Artifacts(None, {}, None))
    monkeypatch.setattr(gsfmu.results.summary, "run_streamed", run_streamed)
    monkeypatch.setattr(gsfmu.report.figures, "figures", figures)
    monkeypatch.setattr(gsfmu.report.html, "write_report", lambda path, folder=None: None)
    return state


def _previous(tmp_path):
    out = tmp_path / "results" / "s"
    out.mkdir(parents=True)
    (out / "summary.json").write_text("old")
    return out


def test_the_folder_is_replaced_and_the_options_set_the_master(tmp_path, faked):
    out = _previous(tmp_path)
    scenario = load_scenario(S_MANOEUVRE)
    done = scenario_run.run_scenario(scenario, out, tmp_path / "fmus", fixed_step=0.02, progress=False)
    assert (out / "summary.json").read_text() == "new" and done.folder == out and done.summary == {"completed": True}
    assert (done.master.mode, done.master.step) == ("fixed", 0.02) and faked["masters"] == [done.master]
    done = scenario_run.run_scenario(scenario, out, tmp_path / "fmus", rtol=1e-5, progress=False)
    assert (done.master.mode, done.master.rtol) == ("variable", 1e-5)
    assert scenario_run.run_scenario(scenario, out, tmp_path / "fmus", progress=False).master == scenario.master
    assert [p.name for p in out.parent.iterdir()] == ["s"]                  # no temporary folder left


@pytest.mark.parametrize("stop,where", [("stop_run", "nothing written"), ("stop_writing", "while writing")])
def test_a_ctrl_c_leaves_the_previous_folder(stop, where, tmp_path, faked):
    out = _previous(tmp_path)
    faked[stop] = Interrupted(1.5) if stop == "stop_run" else KeyboardInterrupt()
    with pytest.raises(Interrupted, match=where) as exc:
        scenario_run.run_scenario(load_scenario(S_MANOEUVRE), out, tmp_path / "fmus", progress=False)
    assert exc.value.target == out and exc.value.writing == (stop == "stop_writing")
    assert (out / "summary.json").read_text() == "old" and [p.name for p in out.parent.iterdir()] == ["s"]


def test_the_figures_and_the_report_are_announced_as_they_start(tmp_path, faked, caplog, monkeypatch):
    """Two notes (INFO, what a log shows while nothing else is said), each before its work."""
    import logging

    import gsfmu.report.figures
    import gsfmu.report.html
    seen = []
    monkeypatch.setattr(gsfmu.report.figures, "figures", lambda results, out: seen.append(
        ("figures", [r.getMessage() for r in caplog.records])) or [])
    monkeypatch.setattr(gsfmu.report.html, "write_report", lambda path, folder=None: seen.append(
        ("report", [r.getMessage() for r in caplog.records])))
    out = _previous(tmp_path)
    with caplog.at_level(logging.INFO, logger="gsfmu.cosim.scenario_run"):
        scenario_run.run_scenario(load_scenario(S_MANOEUVRE), out, tmp_path / "fmus", progress=False)
    notes = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert notes == [f"writing the figures into {out / 'figures'}", f"writing {out / 'report.html'}"]
    assert seen == [("figures", notes[:1]), ("report", notes)]
