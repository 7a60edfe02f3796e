"""Work checked before it starts: a fixed step the controller would refuse or that means an
absurd number of steps, inputs that are not what they must be, output folders that must not
be written; each one line on stderr naming the option or file, exit status 2, and nothing
designed, built or co-simulated."""
import os
from pathlib import Path

import pytest

import gsfmu.cli.main as cli
from gsfmu.cli.args import verbosity
from gsfmu.control.schedule import GainTable
from gsfmu.cosim.artifacts import default_reference
from gsfmu.cosim.scenario_run import MAX_STEPS, StepError, check_step_count

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = ROOT / "scenarios" / "s_manoeuvre.toml"


class Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def gsfmu(capsys, monkeypatch):
    """``gsfmu ARGV`` in this process: exit status, stdout, stderr (``cwd=``: from that folder)."""
    def call(*argv, cwd=None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
        out, err = capsys.readouterr()
        return Result(rc, out, err)
    return call


def error_line(r) -> str:
    lines = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.fixture
def fmus(tmp_path):
    d = tmp_path / "fmus"
    d.mkdir()
    return d


def _no_fmus(d: Path) -> bool:
    return not list(d.glob("*.fmu"))


def _h_max_floor() -> float:
    """The smallest h_max of the table a run of the scenario takes (the shipped reference of
    the default grid), for the plant's linear input extrapolation."""
    return float(GainTable.load(default_reference()).h_max_grid("extrapolated").min())


def test_run_refuses_a_fixed_step_above_the_controllers_max_step(fmus, tmp_path, gsfmu):
    floor = _h_max_floor()
    r = gsfmu("run", S_MANOEUVRE, "--fixed-step", floor * 1.01, "--fmus", fmus, "-o", tmp_path / "out")
    line = error_line(r)
    assert r.returncode == 2 and line.startswith("gsfmu run: error: argument --fixed-step:")
    assert "max_step" in line and f"{floor:.4g} s" in line
    assert _no_fmus(fmus) and not (tmp_path / "out").exists()


def test_export_refuses_a_step_above_the_controllers_max_step(fmus, tmp_path, gsfmu):
    floor = _h_max_floor()
    r = gsfmu("export", S_MANOEUVRE, "--step", floor * 1.01, "--fmus", fmus, "-o", tmp_path / "out")
    line = error_line(r)
    assert r.returncode == 2 and line.startswith("gsfmu export: error: argument --step:") and f"{floor:.4g} s" in line
    assert _no_fmus(fmus) and not (tmp_path / "out").exists()


def test_run_refuses_more_steps_than_the_bound(fmus, tmp_path, gsfmu):
    step = 200.0 / (10 * MAX_STEPS)                       # the scenario's 200 s in ten times the bound
    r = gsfmu("run", S_MANOEUVRE, "--fixed-step", step, "--fmus", fmus, "-o", tmp_path / "out")
    line = error_line(r)
    assert r.returncode == 2 and line.startswith("gsfmu run: error: argument --fixed-step:")
    assert f"{10 * MAX_STEPS:,} steps" in line and f"{MAX_STEPS:,}" in line
    assert not any(fmus.iterdir()) and not (tmp_path / "out").exists()


def test_a_scenario_files_own_step_is_checked_and_named(fmus, tmp_path, gsfmu):
    text = S_MANOEUVRE.read_text().replace('mode = "variable"', 'mode = "fixed"').replace("step_s = 0.01 ", "step_s = 1e-9")
    scenario = tmp_path / "tiny_step.toml"
    scenario.write_text(text)
    r = gsfmu("run", scenario, "--fmus", fmus, "-o", tmp_path / "out")
    line = error_line(r)
    assert r.returncode == 2 and f"{scenario}: master.step_s:" in line and "steps" in line
    assert not any(fmus.iterdir())


def _campaign_file(tmp_path, body: str) -> Path:
    """A campaign of the S-manoeuvre (absolute path) with ``body`` after its header."""
    f = tmp_path / "steps.toml"
    f.write_text(f'name = "steps"\nscenario = "{S_MANOEUVRE}"\n{body}')
    return f


def test_campaign_refuses_a_fixed_step_above_the_controllers_max_step(fmus, tmp_path, gsfmu):
    """The check `gsfmu run` makes (the gain table's smallest h_max), on every step of the
    grid, before a run starts: the message names the key and the value."""
    floor = _h_max_floor()
    for body, key in ((f'[master]\nmode = "fixed"\nstep_s = {floor * 1.01!r}\n', "master.step_s"),
                      (f'[master]\nmode = "fixed"\n[grid]\nmaster.step_s = [0.01, {floor * 1.01!r}]\n',
                       "grid.master.step_s")):
        f = _campaign_file(tmp_path, body)
        r = gsfmu("campaign", f, "--fmus", fmus, "-o", tmp_path / "out")
        line = error_line(r)
        assert r.returncode == 2 and f"{f}: {key} = {floor * 1.01:g}:" in line, line
        assert "max_step" in line and f"{floor:.4g} s" in line
        assert _no_fmus(fmus) and not (tmp_path / "out").exists()


def test_campaign_refuses_more_steps_than_the_bound(fmus, tmp_path, gsfmu):
    step = 200.0 / (10 * MAX_STEPS)
    for body, key in ((f'[master]\nmode = "fixed"\n[grid]\nmaster.step_s = [0.01, {step!r}]\n',
                       "grid.master.step_s"),
                      (f'stop_time_s = 200.0\n[master]\nmode = "fixed"\nstep_s = {step!r}\n', "master.step_s")):
        f = _campaign_file(tmp_path, body)
        r = gsfmu("campaign", f, "--fmus", fmus, "-o", tmp_path / "out")
        line = error_line(r)
        assert r.returncode == 2 and f"{f}: {key} = {step:g}:" in line, line
        assert f"{10 * MAX_STEPS:,} steps" in line and f"{MAX_STEPS:,}" in line
        assert not any(fmus.iterdir()) and not (tmp_path / "out").exists()


def test_campaign_steps_within_the_bounds_pass_the_check(tmp_path):
    """The same check lets a grid of allowed fixed steps through (and a variable-step
    campaign, whose steps the controller's max_step bounds as it runs)."""
    from gsfmu.campaign import check_steps, load_campaign
    floor = _h_max_floor()
    table = GainTable.load(default_reference())
    f = _campaign_file(tmp_path, f'[master]\nmode = "fixed"\n[grid]\nmaster.step_s = [{floor / 2!r}, {floor!r}]\n')
    check_steps(load_campaign(f), table)
    check_steps(load_campaign(ROOT / "scenarios" / "currents.toml"), table)


def test_the_step_bound_is_inclusive():
    check_step_count(100.0, 100.0 / MAX_STEPS)              # exactly the bound: allowed
    with pytest.raises(StepError, match=f"{MAX_STEPS + 1:,} steps"):
        check_step_count(100.0, 100.0 / (MAX_STEPS + 1))


# --------------------------------------------------------------------------- input files

@pytest.fixture
def trims_json(tmp_path):
    f = tmp_path / "trims.json"
    f.write_text('[{"speed": 1.0}]')                      # JSON, but a list (what `gsfmu trim` writes)
    return f


@pytest.mark.parametrize("command", ["run", "build"])
def test_a_gain_table_that_is_a_list_or_a_folder(command, trims_json, fmus, tmp_path, gsfmu):
    head = ["run", S_MANOEUVRE, "-o", tmp_path / "out", "--fmus", fmus] if command == "run" else ["build", "-o", fmus]
    for table, needle in ((trims_json, "holds a JSON list"), (tmp_path, "is a folder, not a gain-table file")):
        r = gsfmu(*head, "--gain-table", table)
        line = error_line(r)
        assert r.returncode == 2 and f"argument --gain-table: {table}" in line and needle in line
    assert not any(fmus.iterdir())


def test_a_scenarios_gain_table_that_is_not_one_is_named(trims_json, fmus, tmp_path, gsfmu):
    scenario = tmp_path / "s.toml"
    text = S_MANOEUVRE.read_text()
    assert 'gain_table = "auto"' in text
    scenario.write_text(text.replace('gain_table = "auto"', f'gain_table = "{trims_json}"'))
    r = gsfmu("run", scenario, "-o", tmp_path / "out", "--fmus", fmus)
    line = error_line(r)
    assert r.returncode == 2 and "controller.gain_table" in line and "holds a JSON list" in line
    assert not any(fmus.iterdir())


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("command", ["run", "campaign", "export"])
def test_an_output_where_nothing_can_be_created(command, fmus, gsfmu):
    """/proc refuses new folders even to root, whose permissions allow everything."""
    target = ROOT / "scenarios" / ("currents.toml" if command == "campaign" else "s_manoeuvre.toml")
    r = gsfmu(command, target, "-o", "/proc/gsfmu-test", "--fmus", fmus)
    line = error_line(r)
    assert r.returncode == 2 and "argument -o/--output: cannot create anything in /proc" in line
    assert not any(fmus.iterdir())


def _run_folder(d: Path) -> Path:
    d.mkdir()
    (d / "summary.json").write_text('{"completed": true}')
    (d / "results.csv").write_text("time,plant.p.x\n0.0,0.0\n0.1,0.5\n")
    return d


@pytest.mark.parametrize("name, cut, needle", [
    ("results.csv", lambda text: text[:-3], "last row is cut off"),
    ("results.csv", lambda text: text.rsplit(",", 1)[0] + "\n", "last row has 1 fields, the header 2"),
    ("summary.json", lambda text: text[:10], "not valid JSON"),
    ("summary.json", lambda text: "[1, 2]", "holds a JSON list"),
    ("summary.json", lambda text: '{"segments": [], "max_position_error": 1.0}', "written by an earlier gsfmu"),
])
def test_report_names_a_broken_file(name, cut, needle, tmp_path, gsfmu):
    d = _run_folder(tmp_path / "run")
    (d / name).write_text(cut((d / name).read_text()))
    r = gsfmu("report", d)
    line = error_line(r)
    assert r.returncode == 2 and line.startswith(f"gsfmu report: error: {d / name}:") and needle in line
    assert not (d / "report.html").exists()


# --------------------------------------------------------------------------- output folders

@pytest.mark.parametrize("kind", ["the user's files", "a run folder"])
def test_export_refuses_a_folder_it_did_not_write(kind, fmus, tmp_path, gsfmu):
    d = tmp_path / "mine"
    if kind == "a run folder":
        _run_folder(d)
    else:
        d.mkdir()
        (d / "chapter1.tex").write_text("x")
    before = sorted(p.name for p in d.iterdir())
    r = gsfmu("export", S_MANOEUVRE, "-o", d, "--fmus", fmus)
    line = error_line(r)
    assert r.returncode == 2 and "argument -o/--output:" in line and "refusing" in line
    assert sorted(p.name for p in d.iterdir()) == before and not any(fmus.iterdir())


@pytest.mark.parametrize("command", ["run", "export", "campaign"])
def test_a_missing_fmus_folder_needs_build(command, tmp_path, gsfmu):
    target = ROOT / "scenarios" / ("currents.toml" if command == "campaign" else "s_manoeuvre.toml")
    typo = tmp_path / "fmsu"
    r = gsfmu(command, target, "--fmus", typo, "-o", tmp_path / "out")
    line = error_line(r)
    assert r.returncode == 2 and f"argument --fmus: no such folder: {typo}" in line and "--build" in line
    assert not typo.exists() and not (tmp_path / "out").exists()


def test_build_and_the_default_fmus_folder_pass_the_folder_check(tmp_path, gsfmu):
    """With --build, or the default fmus/ (missing in this folder), the check that comes next
    (a step the run refuses) is the one that ends the command: the folder check let it by."""
    too_small = 200.0 / (10 * MAX_STEPS)
    for argv in (["--fmus", tmp_path / "new", "--build"], []):
        r = gsfmu("run", S_MANOEUVRE, *argv, "--fixed-step", too_small, "-o", tmp_path / "out", cwd=tmp_path)
        assert r.returncode == 2 and "argument --fixed-step:" in error_line(r)


def test_a_second_writer_of_the_same_folder_is_refused(fmus, tmp_path, gsfmu):
    from gsfmu.results.folder import FolderLock
    out = tmp_path / "results" / "s"
    with FolderLock(out):                                 # a first run, writing out
        r = gsfmu("run", S_MANOEUVRE, "--fmus", fmus, "-o", out)
        line = error_line(r)
        assert r.returncode == 2 and f"{out} is being written by another gsfmu (process {os.getpid()})" in line
        assert not any(fmus.iterdir()) and not out.exists()
    assert [p.name for p in out.parent.iterdir()] == []    # the lock file gone with the lock


def test_the_lock_is_free_again_after_a_writer_ends(tmp_path):
    from gsfmu.results.folder import FolderBusy, FolderLock
    out = tmp_path / "s"
    with FolderLock(out):
        with pytest.raises(FolderBusy):
            with FolderLock(out):
                pass
    with FolderLock(out):
        pass


# --------------------------------------------------------------------------- smaller mistakes

def test_quiet_and_verbose_before_the_subcommand(gsfmu):
    from gsfmu.cli.parser import build_parser
    for argv, level in ((["-q", "trim"], -1), (["--verbose", "trim"], 1), (["trim", "-q"], -1), (["trim"], 0)):
        args = build_parser().parse_args(argv)
        assert verbosity(build_parser(), args) == level, argv
    r = gsfmu("-q", "trim", "-v", "--table-i")
    assert r.returncode == 2 and "not allowed with" in error_line(r)


def test_a_quiet_run_before_the_subcommand_is_quiet(tmp_path, gsfmu):
    """-q before the subcommand silences the notes as -q after it does (here the note that
    the reference table is taken, before a refused step ends the run)."""
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    step = _h_max_floor() * 1.01
    loud = gsfmu("run", S_MANOEUVRE, "--fixed-step", step, "--fmus", fmus, "-o", tmp_path / "out")
    (fmus / "gain_table.json").unlink()
    quiet = gsfmu("-q", "run", S_MANOEUVRE, "--fixed-step", step, "--fmus", fmus, "-o", tmp_path / "out")
    assert "reference gain table" in loud.stderr and "reference gain table" not in quiet.stderr
    assert quiet.returncode == loud.returncode == 2


@pytest.mark.parametrize("text, item", [("4.6,,0", 2), (",0", 1), ("0,", 2)])
def test_an_empty_item_of_a_list_is_named(text, item, gsfmu):
    r = gsfmu("design", "--yaw-rate", text)
    line = error_line(r)
    assert r.returncode == 2 and f"argument --yaw-rate: item {item} of {text!r} is empty" in line


def test_a_gamma_out_of_range_says_what_was_given(gsfmu):
    r = gsfmu("design", "--gamma", "0,-95,10")
    assert r.returncode == 2 and "must be < 90 deg, got -95" in error_line(r)


@pytest.mark.parametrize("option", ["--speed", "--yaw-rate", "--gamma"])
def test_trim_table_i_refuses_a_point_option(option, gsfmu):
    r = gsfmu("trim", "--table-i", option, "3")
    assert r.returncode == 2 and f"argument {option}: not allowed with --table-i" in error_line(r)


def test_run_help_names_the_grid_auto_uses(gsfmu):
    from gsfmu.control.design import DEFAULT_GRID, GRIDS
    r = gsfmu("run", "--help")
    text = " ".join(r.stdout.split())
    speeds, yaw_rates, gammas = GRIDS[DEFAULT_GRID]
    assert f"{len(speeds) * len(yaw_rates) * len(gammas)} points" in text
    assert "gamma " + ", ".join(f"{g:g}" for g in gammas) + " deg" in text


def test_gsfmu_help_opens_with_what_it_does(gsfmu):
    r = gsfmu("--help")
    first = r.stdout.split("\n\n")[1]                      # after the usage line
    assert "gsfmu.cli" not in r.stdout and "module" not in first and "``" not in r.stdout
    assert "underwater vehicle" in first and "FMU" in first
