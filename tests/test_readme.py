"""Every command and code block of README.md, run as written, so that the README
cannot drift from the program again.

The blocks are extracted from README.md itself: every fenced ``sh`` and ``python`` block must
be listed in ``EXPECTED`` below (a new block fails :func:`test_every_block_is_checked` until it
is), and each is run in a temporary copy of the repository (the tracked files, committed into a
fresh git repository, with this checkout's ``.venv`` linked in), in bash, from the copy's root,
after the README's activation block where the README says to activate.  Each test asserts the
exit status and the files the block says it writes, and that ``git status`` shows nothing
untracked afterwards.

To keep the runtime reasonable, the copy's ``fmus/`` starts with the session's FMUs and the
paper table (what ``make main`` designs and builds in a fresh clone: ``tests/cosim/test_run_path.py``
tests that part), so the blocks only run.  Two blocks cannot be run in full inside the suite
and are checked as far as they can be: ``make test`` (the suite itself: ``make -n`` must show
the pytest command) and the pytest commands (collected with ``--collect-only``, so their
markers and paths must be right).  The ``--scheduler`` block names a placeholder host; it
must end in the documented one-line error.
"""
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from support.documented_campaign import documented_outcome
from support.pins import RUN_FIGURES

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks() -> list[tuple[str, str]]:
    return [(lang, body) for lang, body in FENCE.findall(README.read_text()) if lang in ("sh", "python")]


def commands(body: str) -> list[str]:
    """The command lines of a sh block, without their comments."""
    return [line.split("  #")[0].strip() for line in body.splitlines() if line.strip()]


RUN_FILES = ("results.csv", "summary.json", "steps.csv", "report.html")


def _run_folder(name):
    def check(copy: Path, r):
        d = copy / "results" / name
        for f in RUN_FILES:
            assert (d / f).is_file(), f"{d / f} missing"
        assert sorted(f.name for f in (d / "figures").glob("*.png")) == sorted(RUN_FIGURES)
        s = json.loads((d / "summary.json").read_text())
        assert s["completed"] and s["error"] is None
        return s
    return check


def _missions(copy, r):
    """The generator rewrites the shipped survey exactly and writes the smaller one, named
    after its file (its run writes results/my_survey, as README says)."""
    assert subprocess.run(["git", "diff", "--quiet", "--", "scenarios/survey_lawnmower.toml"], cwd=copy).returncode == 0
    text = (copy / "results" / "my_survey.toml").read_text()
    assert "[[segment]]" in text and '\nname = "my_survey"\n' in text


def _trims(copy, r):
    assert "wrote results/trims.json" in r.stdout
    assert len(json.loads((copy / "results" / "trims.json").read_text())) == 6
    assert r.stdout.count("Trim of the helix") == 7 and '"inputs"' in r.stdout


def _designs(copy, r):
    from gsfmu.control.schedule import GainTable
    shapes = {f: GainTable.load(copy / "results" / f).K.shape[:3]
              for f in ("gain_table.json", "paper.json", "gamma10.json")}
    assert shapes == {"gain_table.json": (1, 3, 4), "paper.json": (1, 3, 2), "gamma10.json": (1, 3, 3)}
    # the default and the paper grid have references, the gamma-10 grid none
    assert r.stdout.count("against the reference gain_table_") == 2 and "max relative gain difference" in r.stdout
    assert r.stdout.count("no reference gain table was designed from these inputs") == 1


def _runs(copy, r):
    for name in ("s_manoeuvre", "s_manoeuvre_ramped", "current"):
        _run_folder(name)(copy, r)
    fixed = _run_folder("s_manoeuvre-fixed-0.01")(copy, r)
    assert fixed["master"]["mode"] == "fixed" and fixed["steps"]["dostep_calls"]["plant"] == 20000
    table = _run_folder("s_manoeuvre-table-gain_table")(copy, r)
    assert table["fmu_parameters"]["controller"]["gain_table"] == str((copy / "fmus" / "gain_table.json").resolve())
    current = json.loads((copy / "results" / "current" / "summary.json").read_text())
    assert current["master"]["rtol"] == 1e-5
    assert r.stdout.count("master (") == 5 and "{" not in r.stdout


def _campaigns(copy, r):
    """Both commands do what README.md and docs/campaigns.md say the shipped campaign does:
    the count of ok and failed runs, which directions, status 0 (every run carried out)."""
    doc = documented_outcome()
    for name, res in zip(("currents", "robust"), r.each):
        c = json.loads((copy / "results" / name / "campaign.json").read_text())
        assert c["runs"] == doc["runs"] == 8 and c["completed"] == 8
        assert (copy / "results" / name / "runs.csv").is_file() and (copy / "results" / name / "report.html").is_file()
        assert res.returncode == doc["status"] == 0, res.stderr
        assert (c["ok"], c["failed"]) == (doc["ok"], doc["failed"]), c["failures"]
        failed = {c["grid"]["current.direction_deg"][f["index"]]: f["cause"] for f in c["failures"]}
        assert failed == {d: row["cause"] for d, row in doc["rows"].items() if row["status"] == "failed"}


def _placeholder_scheduler(copy, r):
    line = r.stderr.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("gsfmu campaign: error: argument --scheduler:")
    assert "scheduler.example:8786" in line[0] and not (copy / "results" / "currents-scheduler").exists()


def _snippet(copy, r):
    m = re.fullmatch(r"\|p - p_R\| after 30 s: ([\d.]+) m \(0.5 m at the start\)\n", r.stdout)
    assert m and float(m.group(1)) < 0.05, r.stdout


def _make_main(copy, r):
    _run_folder("s_manoeuvre")(copy, r)


def _collected(r):
    assert re.search(r"\d+ tests? collected|\d+/\d+ tests collected", r.stdout), r.stdout[-500:]


# The first command of each block -> (how it is run, expected exit status, check).
EXPECTED = {
    "make main": ("run", 0, _make_main),
    "make test": ("make -n", 0, lambda copy, r: re.search(r"^\.venv/bin/python -m pytest -q -n 2 --dist loadfile --durations=20$", r.stdout, re.M)
                  or pytest.fail(r.stdout)),
    '.venv/bin/python -m pytest -q -m "not slow"': ("collect", 0, lambda copy, r: _collected(r)),
    ".venv/bin/python -m pytest -q tests/test_mutations.py": ("collect", 0, lambda copy, r: _collected(r)),
    ". .venv/bin/activate": ("run", 0, lambda copy, r: r.stdout.strip() == "gsfmu 0.1.0" or pytest.fail(r.stdout)),
    "gsfmu trim --speed 2 --yaw-rate 4.6 --gamma 19.5": ("activated", 0, _trims),
    "gsfmu design -o results/gain_table.json": ("activated", 0, _designs),
    "gsfmu run scenarios/s_manoeuvre.toml": ("activated", 0, _runs),
    "gsfmu campaign scenarios/currents.toml": ("activated", 0, _campaigns),
    "gsfmu campaign scenarios/currents.toml --scheduler tcp://scheduler.example:8786": ("activated", 2,
                                                                                        _placeholder_scheduler),
    "import math": ("python", 0, _snippet),
    "gsfmu mission lawnmower -o scenarios/survey_lawnmower.toml": ("activated", 0, _missions),
}
# Blocks that run for minutes on 2 cores (27 LMI designs in the design block): still run by
# the slow suite, selectable by name.
IDS = {"gsfmu design -o results/gain_table.json": "design", "make main": "make_main",
       "gsfmu run scenarios/s_manoeuvre.toml": "runs", "gsfmu campaign scenarios/currents.toml": "campaigns"}


def _key(lang, body) -> str:
    return commands(body)[0] if lang == "sh" else body.splitlines()[0]


def test_every_block_is_checked():
    """Every sh/python block of the README has an entry (and every entry a block), and no
    other fenced block holds a command line."""
    keys = [_key(lang, body) for lang, body in blocks()]
    assert sorted(keys) == sorted(EXPECTED) and len(set(keys)) == len(keys)
    for lang, body in FENCE.findall(README.read_text()):
        if lang not in ("sh", "python"):
            assert not re.search(r"^\s*(gsfmu|make|\.venv/bin)\b", body, re.M), body


@pytest.fixture(scope="module")
def repo_copy(built_fmus, tmp_path_factory):
    """The tracked files in a fresh git repository, with this checkout's .venv linked in and
    fmus/ holding the session's FMUs and their gain table (mtimes kept: fresh)."""
    copy = tmp_path_factory.mktemp("readme") / "gsfmu"
    copy.mkdir()
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split("\0")
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (copy / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, copy / f)
    (copy / ".venv").symlink_to(ROOT / ".venv")
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@example.invalid"]
    subprocess.run(git + ["init", "-q"], cwd=copy, check=True)
    subprocess.run(git + ["add", "-A"], cwd=copy, check=True)
    subprocess.run(git + ["commit", "-qm", "copy"], cwd=copy, check=True)
    source = next(iter(built_fmus.values())).parent
    (copy / "fmus").mkdir(exist_ok=True)
    for name in ["gain_table.json"] + [p.name for p in built_fmus.values()]:
        shutil.copy2(source / name, copy / "fmus" / name)
    # make must not set up a venv here (it would reinstall this checkout's): the stamp is fresh
    r = subprocess.run(["make", "-n", "main"], cwd=copy, capture_output=True, text=True, env=_shell_env())
    assert r.stdout.strip() == ".venv/bin/gsfmu run scenarios/s_manoeuvre.toml -o results/s_manoeuvre", r.stdout
    return copy


def _activation() -> str:
    body = next(body for lang, body in blocks() if lang == "sh" and commands(body)[0] == ". .venv/bin/activate")
    return commands(body)[0]


def _shell_env():
    # Not this process's venv, nor the make that may be running the suite (`make test`: a
    # nested make would print "Entering directory" and take over its flags).
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PYTHONPATH", "MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}
    bindir = str(ROOT / ".venv" / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != bindir)
    env.pop("COLUMNS", None)
    return env


@pytest.mark.parametrize("lang,body", blocks(), ids=[IDS.get(_key(*b), f"block{i}") for i, b in enumerate(blocks())])
def test_readme_block_runs_as_written(lang, body, repo_copy):
    how, status, check = EXPECTED[_key(lang, body)]
    env = _shell_env()
    if how == "python":
        argv = [str(ROOT / ".venv" / "bin" / "python"), "-c", body]
        lines = []
    else:
        lines = commands(body)
        if how == "make -n":
            lines = [f"make -n {line.split()[1]}" for line in lines]
        elif how == "collect":
            lines = [f"{line} --collect-only" for line in lines]
        elif how == "activated":
            lines = [_activation()] + lines
        # one command at a time, as pasted into a shell: each must end with the block's status
        argvs = [["bash", "-c", "set -e -o pipefail\n" + (lines[0] + "\n" if how == "activated" else "") + line]
                 for line in (lines[1:] if how == "activated" else lines)]
    if how == "python":
        argvs = [argv]
    elif how == "run":                     # one shell session (the activation block sets PATH for the next line)
        argvs = [["bash", "-c", "set -e -o pipefail\n" + "\n".join(lines)]]
    each = [subprocess.run(a, cwd=repo_copy, env=env, capture_output=True, text=True, timeout=3600) for a in argvs]
    r = subprocess.CompletedProcess(argvs, each[-1].returncode, "".join(x.stdout for x in each),
                                    "".join(x.stderr for x in each))
    r.each = each
    for x, a in zip(each, argvs):
        if status is not None:
            assert x.returncode == status, f"{a[-1]}\n--- stdout\n{x.stdout[-3000:]}\n--- stderr\n{x.stderr[-3000:]}"
        assert "Traceback" not in x.stderr, x.stderr
    check(repo_copy, r)
    untracked = subprocess.run(["git", "status", "--porcelain"], cwd=repo_copy, capture_output=True, text=True,
                               check=True).stdout
    assert untracked == "", untracked
