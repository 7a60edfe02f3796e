"""`gsfmu run` with real FMUs (slow: the session's FMU build): Ctrl-C at several points of a run
leaves the previous results as they were (status 130, one line), `--gain-table` and the table
the given FMUs carry are the ones run, the default folder names the mode, and summary.json and
report.html say what the run was made from."""
import hashlib
import json
import re
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gsfmu.control.schedule import GainTable
from gsfmu.cosim.wiring import MODELS

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = ROOT / "scenarios" / "s_manoeuvre.toml"
FMU_FILES = [f"{m}.fmu" for m in MODELS.values()]


@pytest.fixture
def fmu_dir(built_fmus, tmp_path):
    """The session's FMUs in a --fmus folder without gain_table.json, mtimes kept (fresh)."""
    d = tmp_path / "fmus"
    d.mkdir()
    source = next(iter(built_fmus.values())).parent
    for name in FMU_FILES:
        shutil.copy2(source / name, d / name)
    return d




def gsfmu(*argv, cwd=None):
    return subprocess.run([sys.executable, "-m", "gsfmu", *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd, timeout=900)


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("when,expect", [
    ("co-simulating", r"gsfmu run: interrupted(?: at t = [\d.]+ s)?; nothing written"),     # FMUs loading
    ("t = 40.00 s of", r"gsfmu run: interrupted at t = (\d+\.\d\d) s; nothing written"),     # mid-run
    ("writing the results", r"gsfmu run: interrupted while writing the results; .* left as it was"),
])
def test_ctrl_c_leaves_the_previous_results_as_they_were(when, expect, fmu_dir, tmp_path):
    """A complete run first; then the same command interrupted when its -v log says it is
    loading the FMUs, at the first segment switch, or writing: status 130, the last line says
    where, no traceback, the folder is the first run's file for file, nothing beside it."""
    out = tmp_path / "results" / "s_manoeuvre"
    first = gsfmu("run", S_MANOEUVRE, "--fmus", fmu_dir, "-o", out, "-q")
    assert first.returncode == 0, first.stderr
    before = _snapshot(out)
    assert {"summary.json", "results.csv", "steps.csv", "report.html"} <= set(before)
    p = subprocess.Popen([sys.executable, "-m", "gsfmu", "run", str(S_MANOEUVRE), "--fmus", str(fmu_dir),
                          "-o", str(out), "-v"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = []
    for line in p.stderr:
        seen.append(line)
        if when in line:
            if when.startswith("writing"):
                import time
                time.sleep(0.3)                # inside the figures
            p.send_signal(signal.SIGINT)
            break
    seen += p.stderr.readlines()
    rc = p.wait(timeout=300)
    text = "".join(seen)
    assert any(when in s for s in seen), text
    # 130, or killed by the SIGINT itself (-2: seen once on CI after the one-line message, as
    # the interpreter shut down); a shell reports both as status 130.
    assert rc in (130, -signal.SIGINT), text
    assert "Traceback" not in text and "Fatal" not in text
    m = re.fullmatch(expect + r".*", seen[-1].strip())
    assert m, seen[-1]
    if m.groups():
        assert 40.0 <= float(m.group(1)) < 200.0
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["s_manoeuvre"]


def _with_embedded_table(fmu: Path, table: GainTable):
    """Replace the gain table a controller FMU carries (resources/gain_table.json)."""
    tmp = fmu.with_suffix(".new")
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "resources/gain_table.json":
                data = json.dumps(table.to_dict()).encode()
            dst.writestr(item, data)
    tmp.replace(fmu)


def _straight_only(paper_table) -> GainTable:
    """The paper's table cut down to its straight-line nodes (yaw rate 0): a table that does not
    cover the S-manoeuvre's turns."""
    return GainTable(paper_table.speeds, paper_table.yaw_rates[1:2], paper_table.gammas, paper_table.K[:, 1:2])


def test_run_uses_the_table_the_given_fmus_carry(fmu_dir, short_scenario, paper_table, tmp_path):
    """FMUs built from another table (here: the controller's table replaced by a straight-line
    one) and no gain_table.json beside them: run checks the scenario against that table (its
    turn is outside it: status 2, the envelope named), and designs nothing into the folder."""
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "-o", tmp_path / "ok", "-q")   # the paper table: runs
    assert r.returncode == 0, r.stderr
    assert "designing" not in r.stderr and not (fmu_dir / "gain_table.json").exists()
    _with_embedded_table(fmu_dir / "GainScheduledController.fmu", _straight_only(paper_table))
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "-o", tmp_path / "out", "-v")
    assert r.returncode == 2, r.stderr
    assert "using the gain table embedded in" in r.stderr
    assert "segment[1].yaw_rate_deg_s = 4.6 is outside the designed gain envelope [0.0, 0.0]" in r.stderr
    assert "designing" not in r.stderr and not (fmu_dir / "gain_table.json").exists()
    assert not (tmp_path / "out").exists()


def test_run_gain_table_option_and_the_default_folder(fmu_dir, short_scenario, paper_table, tmp_path):
    """--gain-table FILE: that table is checked and given to the controller (the FMU parameter
    gain_table in summary.json); the default folder names it, and a --fixed-step run goes to
    its own folder instead of replacing the first."""
    narrow = tmp_path / "straight.json"
    _straight_only(paper_table).save(narrow)
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "--gain-table", narrow, cwd=tmp_path)
    assert r.returncode == 2 and "outside the designed gain envelope" in r.stderr
    table = paper_table.save(tmp_path / "paper.json")
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "--gain-table", table, "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "results" / "s_manoeuvre-table-paper" / "summary.json").read_text())
    assert s["fmu_parameters"]["controller"]["gain_table"] == str(table.resolve()) and s["completed"]
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "--fixed-step", "0.05", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["s_manoeuvre-fixed-0.05",
                                                                         "s_manoeuvre-table-paper"]
    fixed = json.loads((tmp_path / "results" / "s_manoeuvre-fixed-0.05" / "summary.json").read_text())
    assert fixed["master"]["mode"] == "fixed" and fixed["steps"]["dostep_calls"]["plant"] == 900
    line = next(x for x in r.stdout.splitlines() if x.startswith("master"))
    assert line.startswith("master (fixed step): 900 steps accepted, 0 rejected") and "{" not in line


# summary.json's keys beside its provenance block (results/names.py: each names its unit).
SUMMARY_KEYS = {"scenario", "segments", "max_position_error_m", "max_position_error_time_s", "rms_position_error_m",
                "steps", "wall_time_s", "realtime_factor", "master", "completed", "error", "failure", "t_reached_s",
                "description", "source", "stop_time_s", "initial", "reference", "current", "fmu_parameters",
                "input_limits", "results_file", "output_interval_s"}


def test_summary_and_report_say_what_the_run_was_made_from(fmu_dir, short_scenario, paper_table, tmp_path):
    """The gsfmu version, the scenario file and the gain table with the SHA-256 of their bytes
    (the table embedded in the controller FMU, or the --gain-table file) and the GUIDs the
    three FMUs' modelDescription.xml declare, in summary.json (beside its earlier keys) and in
    report.html's header."""
    from fmpy import read_model_description

    from gsfmu import __version__
    sha = lambda data: hashlib.sha256(data).hexdigest()         # noqa: E731
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "-o", tmp_path / "embedded", "-q")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "embedded" / "summary.json").read_text())
    assert SUMMARY_KEYS | {"provenance"} == set(s)
    made = s["provenance"]
    controller = fmu_dir / "GainScheduledController.fmu"
    with zipfile.ZipFile(controller) as z:
        embedded = z.read("resources/gain_table.json")
    assert made["gsfmu_version"] == __version__
    assert made["scenario"] == {"path": str(short_scenario.resolve()), "sha256": sha(short_scenario.read_bytes())}
    assert made["gain_table"] == {"embedded": True, "path": str(controller.resolve()),
                                  "member": "resources/gain_table.json", "sha256": sha(embedded)}
    guids = {name: read_model_description(str(fmu_dir / f"{model}.fmu")).guid for name, model in MODELS.items()}
    assert {name: f["guid"] for name, f in made["fmus"].items()} == guids and len(set(guids.values())) == 3
    header = (tmp_path / "embedded" / "report.html").read_text()
    header = header[:header.index('id="status"')]
    for shown in (__version__, made["scenario"]["sha256"], made["gain_table"]["sha256"], *guids.values(),
                  f"embedded in {controller.resolve()}"):
        assert shown in header, shown

    table = paper_table.save(tmp_path / "paper.json")
    r = gsfmu("run", short_scenario, "--fmus", fmu_dir, "--gain-table", table, "-o", tmp_path / "file", "-q")
    assert r.returncode == 0, r.stderr
    made = json.loads((tmp_path / "file" / "summary.json").read_text())["provenance"]
    assert made["gain_table"] == {"embedded": False, "path": str(table.resolve()), "member": None,
                                  "sha256": sha(table.read_bytes())}
