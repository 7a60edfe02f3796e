"""Mistakes on the command line end in one line on stderr naming the argument, before any work,
with status 2; the conventions of every subcommand.  No FMU, design or build here:
every check must fail before any of those starts (a test whose command got that far would
take minutes and print more than one line)."""
import json
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

import gsfmu.cli.main as cli
import gsfmu.cli.output as cli_output
from gsfmu import __version__
from gsfmu.cli.args import join_negative_values
from gsfmu.cli.parser import build_parser
from gsfmu.cli.text import master_line
from gsfmu.master.observers import Progress

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = str(ROOT / "scenarios" / "s_manoeuvre.toml")
CURRENTS = str(ROOT / "scenarios" / "currents.toml")
SUBCOMMANDS = ("trim", "design", "build", "run", "report", "export", "campaign", "mission")
# The commands that take options: every subcommand, mission with its pattern.
COMMANDS = tuple(("mission lawnmower" if c == "mission" else c) for c in SUBCOMMANDS)


class Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def gsfmu(capsys, monkeypatch):
    """``gsfmu ARGV`` in this process (the checks must not need a fresh one): exit status,
    stdout, stderr.  ``cwd=`` runs it from that folder."""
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


def gsfmu_process(*argv, timeout=120):
    return subprocess.run([sys.executable, "-m", "gsfmu", *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout)


def one_line(r) -> str:
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    return lines[0]


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "a_file.txt"
    f.write_text("not a folder\n")
    return f


@pytest.fixture
def empty_fmus(tmp_path):
    """A --fmus folder that stays empty unless a command starts designing or building."""
    d = tmp_path / "fmus"
    d.mkdir()
    return d


# --------------------------------------------------------------------------- output paths

@pytest.mark.parametrize("command", ["run", "campaign"])
def test_output_folder_that_is_a_file(command, a_file, empty_fmus, gsfmu):
    target = S_MANOEUVRE if command == "run" else CURRENTS
    r = gsfmu(command, target, "-o", a_file, "--fmus", empty_fmus)
    assert r.returncode == 2
    line = one_line(r)
    assert line.startswith(f"gsfmu {command}: error: argument -o/--output:") and "is a file, not a folder" in line
    assert a_file.read_text() == "not a folder\n" and not any(empty_fmus.iterdir())     # no work done


def test_run_refuses_to_replace_a_folder_that_is_not_a_results_folder(tmp_path, empty_fmus, gsfmu):
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "chapter1.tex").write_text("x")
    r = gsfmu("run", S_MANOEUVRE, "-o", precious, "--fmus", empty_fmus)
    assert r.returncode == 2 and "argument -o/--output" in one_line(r) and "not a results folder" in r.stderr
    assert [p.name for p in precious.iterdir()] == ["chapter1.tex"] and not any(empty_fmus.iterdir())


@pytest.mark.parametrize("command", [["trim", "--table-i"], ["design"]])
def test_output_file_that_is_a_folder(command, tmp_path, gsfmu):
    r = gsfmu(*command, "-o", f"{tmp_path}/")
    assert r.returncode == 2
    line = one_line(r)
    assert f"gsfmu {command[0]}: error: argument -o/--output:" in line and "names a folder" in line
    assert not any(tmp_path.iterdir())


def test_design_output_existing_folder_without_slash(tmp_path, gsfmu):
    r = gsfmu("design", "-o", tmp_path)
    assert r.returncode == 2 and "is a folder" in one_line(r)


def test_output_below_a_file(a_file, gsfmu):
    r = gsfmu("trim", "--table-i", "-o", a_file / "trims.json")
    assert r.returncode == 2 and "is a file, not a folder" in one_line(r)


# --------------------------------------------------------------------------- numeric ranges

@pytest.mark.parametrize("argv,needle", [
    (["--fixed-step", "0"], "argument --fixed-step: must be > 0 s, got 0"),
    (["--fixed-step", "-0.01"], "argument --fixed-step: must be > 0 s, got -0.01"),
    (["--fixed-step", "nan"], "argument --fixed-step: must be finite"),
    (["--rtol", "-1"], "argument --rtol: must satisfy 0 < rtol < 1, got -1"),
    (["--rtol", "1"], "argument --rtol: must satisfy 0 < rtol < 1, got 1"),
    (["--gain-table", "no_such_table.json"], "argument --gain-table: no such file"),
])
def test_run_bad_numbers_exit_2_before_any_work(argv, needle, empty_fmus, tmp_path, gsfmu):
    r = gsfmu("run", S_MANOEUVRE, "--fmus", empty_fmus, "-o", tmp_path / "out", *argv, cwd=tmp_path)
    assert r.returncode == 2 and needle in one_line(r)
    assert not any(empty_fmus.iterdir()) and not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv,needle", [
    (["campaign", CURRENTS, "--workers", "0"], "argument --workers: must be >= 1, got 0"),
    (["design", "--workers", "-1"], "argument --workers: must be >= 1, got -1"),
    (["export", S_MANOEUVRE, "--step", "0"], "argument --step: must be > 0 s"),
])
def test_other_bad_numbers(argv, needle, gsfmu):
    r = gsfmu(*argv)
    assert r.returncode == 2 and needle in one_line(r)


def test_a_gain_table_that_is_not_one(tmp_path, empty_fmus, gsfmu):
    bad = tmp_path / "table.json"
    bad.write_text('{"not": "a table"}')
    r = gsfmu("run", S_MANOEUVRE, "--gain-table", bad, "--fmus", empty_fmus, "-o", tmp_path / "out")
    assert r.returncode == 2 and "argument --gain-table:" in one_line(r) and "is not a gain table" in r.stderr


# --------------------------------------------------------------------------- negative lists, design

def test_negative_first_value_of_a_comma_list_is_a_value():
    args = build_parser().parse_args(join_negative_values(
        ["design", "--speed", "2", "--yaw-rate", "-4.6,0,4.6", "--gamma", "0,10,19.5"]))
    assert args.yaw_rate == (-4.6, 0.0, 4.6) and args.gamma == (0.0, 10.0, 19.5) and args.speed == (2.0,)
    args = build_parser().parse_args(join_negative_values(["design", "--gamma", "-19.5,0"]))
    assert args.gamma == (-19.5, 0.0)


def test_design_trims_every_point_before_any_synthesis(tmp_path, gsfmu):
    """A negative list as the README writes it, with one point that cannot be trimmed (last in
    the grid's order): the command fails naming it within seconds, before the synthesis (which
    would first import cvxpy and design the trimmable points, tens of seconds)."""
    out = tmp_path / "gt.json"
    t0 = time.perf_counter()
    r = gsfmu("design", "--speed", "2", "--yaw-rate", "-4.6,0,30", "--gamma", "0", "-o", out)
    took = time.perf_counter() - t0
    assert r.returncode == 1
    line = one_line(r)
    assert "cannot trim V=2 m/s, yaw rate=30 deg/s, gamma=0 deg" in line and "no gain table written" in line
    assert "designing" not in r.stderr and not out.exists() and took < 20


# --------------------------------------------------------------------------- pipes, scheduler

def test_broken_pipe_ends_quietly(tmp_path):
    err = tmp_path / "stderr"
    with open(err, "w") as fe:
        p = subprocess.Popen([sys.executable, "-m", "gsfmu", "trim", "--table-i"], stdout=subprocess.PIPE,
                             stderr=fe, text=True)
        p.stdout.close()                  # the reader is gone before the trims are printed
        rc = p.wait(timeout=60)
    assert err.read_text() == "" and rc == 141


class _NotAScheduler:
    """A TCP server that answers every connection with bytes that are not Dask's protocol
    (the frame lengths they decode to are absurd: "allocate 3.07 EiB")."""

    def __init__(self, reply: bytes | None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen()
        self.port = self.sock.getsockname()[1]
        self.reply = reply
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if self.reply is not None:
                conn.sendall(self.reply)
            threading.Timer(30, conn.close).start()                # silent, open


@pytest.mark.parametrize("reply,needle", [(b"\xff" * 64, "does not answer as a Dask scheduler"),
                                          (None, "no Dask scheduler answered")])
def test_scheduler_that_is_not_one(reply, needle, empty_fmus, gsfmu):
    server = _NotAScheduler(reply)
    t0 = time.perf_counter()
    r = gsfmu("campaign", CURRENTS, "--scheduler", f"tcp://127.0.0.1:{server.port}", "--fmus", empty_fmus)
    server.sock.close()
    assert r.returncode == 2 and time.perf_counter() - t0 < cli_output.SCHEDULER_TIMEOUT_S + 15
    line = one_line(r)
    assert line.startswith("gsfmu campaign: error: argument --scheduler:") and needle in line
    assert not any(empty_fmus.iterdir())


# --------------------------------------------------------------------------- conventions

def test_version_and_python_dash_m():
    r = gsfmu_process("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"gsfmu {__version__}"
    r = gsfmu_process("--help")
    assert r.returncode == 0 and all(c in r.stdout for c in SUBCOMMANDS)


@pytest.mark.parametrize("command", COMMANDS)
def test_help_of_every_subcommand(command, gsfmu):
    """-q and -v on every subcommand, a default in the help of every option that takes a value,
    required arguments under "required arguments"."""
    r = gsfmu(*command.split(), "--help")
    assert r.returncode == 0
    text = r.stdout
    assert "-q, --quiet" in text and "-v, --verbose" in text
    options = text[text.index("options:"):]
    # one entry per option: a line starting with "  -", continued by deeper-indented lines
    entries = re.split(r"\n(?=  -)", options.split("\n\n")[0])[1:]
    for entry in entries:
        head = entry.split()[0].rstrip(",")
        flag_like = re.match(r"\s*(-\w, )?--?[\w-]+\s{2,}", entry) is not None and \
            head in ("-h", "-q", "-v", "--json", "--table-i")
        if not flag_like:
            assert "default" in " ".join(entry.split()), f"{command}: no default in {entry!r}"
    if command not in ("build", "design", "mission lawnmower"):
        assert "required arguments" in text


def test_trim_shows_its_required_arguments(gsfmu):
    text = gsfmu("trim", "--help").stdout
    group = text[text.index("required arguments"):]
    assert all(a in group for a in ("--speed", "--yaw-rate", "--gamma"))


def test_design_help_lists_the_axes_of_the_wide_grid(gsfmu):
    text = " ".join(gsfmu("design", "--help").stdout.split())
    assert "wide: 45 points, V 1.5, 2, 2.5 m/s x yaw rate -4.6, -2.3, 0, 2.3, 4.6 deg/s x gamma -19.5, 0, 19.5 deg" \
        in text


@pytest.mark.parametrize("flag", ["-q", "--quiet", "-v", "--verbose"])
def test_quiet_and_verbose_are_accepted_everywhere(flag, tmp_path, gsfmu):
    r = gsfmu("trim", "--speed", "2", "--yaw-rate", "0", "--gamma", "0", flag)
    assert r.returncode == 0 and "1591.5" in r.stdout and r.stderr == ""
    for command in COMMANDS:
        args = build_parser().parse_args(command.split() + [flag] + {"run": ["x"], "export": ["x"], "report": ["x"],
                                                                     "campaign": ["x"]}.get(command, []))
        assert args.verbosity == (-1 if flag in ("-q", "--quiet") else 1)


def test_quiet_and_verbose_together_is_a_mistake(gsfmu):
    r = gsfmu("trim", "--table-i", "-q", "-v")
    assert r.returncode == 2 and "not allowed with argument" in one_line(r)


class _Ex:
    t = 0.0


def test_progress_in_a_log_is_a_line_per_segment_and_never_goes_back(tmp_path):
    import io
    log = io.StringIO()
    p = Progress(200.0, stream=log, marks=[40.0, 60.0], tty=False)
    p.start(_Ex())
    for t in (0.0, 10.0, 39.0, 40.0, 50.0, 80.0, 79.97, 200.0):
        p.sample(_Ex(), t)
    p.finish(_Ex())
    assert "\r" not in log.getvalue()
    assert log.getvalue().splitlines() == ["t = 40.00 s of 200 s (20 %)", "t = 60.00 s of 200 s (30 %)",
                                           "t = 200.00 s of 200 s (100 %)"]
    bar = io.StringIO()
    p = Progress(100.0, stream=bar, tty=True)
    p.start(_Ex())
    for t in (79.0, 80.0, 79.97, 80.5, 81.0):                  # a rollback from 80 to 79.97
        p.sample(_Ex(), t)
    shown = [float(x) for x in re.findall(r"t = +([\d.]+) s", bar.getvalue())]
    assert shown == sorted(shown) and 79.97 not in shown and shown[-1] == 81.0


def test_master_summary_line_is_in_words():
    steps = {"accepted": 900, "rejected": 3, "h_min_s": 0.01, "h_max_s": 0.5, "h_mean_s": 0.05,
             "dostep_calls": {"controller": 900, "plant": 903, "reference": 900}}
    line = master_line("variable", steps, 1.25, 160.0)
    assert "{" not in line and "'" not in line
    assert "doStep calls: controller 900, plant 903, reference 900" in line and "160x real time" in line


def test_default_run_folder_names_the_mode():
    assert cli_output.default_run_folder("s_manoeuvre") == Path("results/s_manoeuvre")
    assert cli_output.default_run_folder("s_manoeuvre", fixed_step=0.01) == Path("results/s_manoeuvre-fixed-0.01")
    assert cli_output.default_run_folder("s", rtol=1e-5) == Path("results/s-rtol-1e-05")
    assert cli_output.default_run_folder("s", gain_table="x/wide.json") == Path("results/s-table-wide")


@pytest.fixture
def faked_campaign(tmp_path, monkeypatch):
    """`gsfmu campaign` with all the work faked (no FMUs, no Dask): its first two runs fail
    with the cause ``fake.cause`` (a task error: the task raised); returns the fake."""
    import gsfmu.campaign as cp
    import gsfmu.campaign.engine as cp_engine
    import gsfmu.campaign.results as cp_results
    import gsfmu.cosim.artifacts as artifacts
    import gsfmu.report.html
    fake = SimpleNamespace(cause="task_error", out=tmp_path / "camp")
    engine = {"scheduler": "local", "workers": 1, "threads": 1, "startup_s": 0.0, "wall_s": 1.0}

    def fake_execute(campaign, fmus, **kw):
        rows = [cp_engine._task_failed(t, len(campaign.scenario.segments), RuntimeError("boom"))
                for t in cp.tasks(campaign)][:2]
        for r in rows:
            r["cause"] = fake.cause
        return rows, engine

    monkeypatch.setattr(artifacts, "ensure_artifacts", lambda *a, **k: artifacts.Artifacts(None, {}, None))
    monkeypatch.setattr(cp, "execute", fake_execute)
    monkeypatch.setattr(gsfmu.report.html, "write_report", lambda d: (Path(d) / "report.html").write_text("r"))
    monkeypatch.setattr(cp_results, "figures", lambda *a, **k: [])          # tested in test_campaign
    return fake


def test_campaign_with_runs_not_carried_out_exits_1_with_the_count(faked_campaign, tmp_path, capsys):
    """A run that could not be carried out (here its task raised) makes the campaign's
    results incomplete: status 1, after writing them, saying how many."""
    out = faked_campaign.out
    assert cli.main(["campaign", CURRENTS, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "gsfmu campaign: 2 of 2 runs could not be carried out (status 1" in err
    agg = json.loads((out / "campaign.json").read_text())
    assert agg["failed"] == agg["run_errors"] == 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]     # no temporary folder left


def test_campaign_runs_failing_the_criteria_are_results_and_check_makes_them_status_3(faked_campaign, capsys):
    """Runs that finished and failed the failure criteria are what the campaign found:
    status 0 (runs.csv says which and why); --check turns them into status 3."""
    faked_campaign.cause = "end_error"
    out = faked_campaign.out
    assert cli.main(["campaign", CURRENTS, "-o", str(out)]) == 0
    out_text, err = capsys.readouterr()
    assert "2 runs: 0 ok, 2 failed;" in out_text and "status" not in err
    agg = json.loads((out / "campaign.json").read_text())
    assert agg["failed"] == 2 and agg["run_errors"] == 0
    assert cli.main(["campaign", CURRENTS, "-o", str(out), "--check"]) == 3
    assert "gsfmu campaign: 2 of 2 runs failed the failure criteria (--check: status 3" in capsys.readouterr().err
    faked_campaign.cause = "end_error; fmu_error"                 # one cause a run error: status 1 wins
    assert cli.main(["campaign", CURRENTS, "-o", str(out), "--check"]) == 1
