"""SIGTERM and SIGHUP end `gsfmu run` and `gsfmu campaign` as Ctrl-C does: one line on stderr,
the hidden partial folder removed, the previous results kept, exit status 128 + the signal.
The command runs in a child process with the artifacts and the co-simulation faked (the
co-simulation samples for as long as it is let run), so that a real signal reaches it."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
S_MANOEUVRE = ROOT / "scenarios" / "s_manoeuvre.toml"

_CHILD = r'''
import signal, sys, time
# As in a terminal session: under nohup SIGHUP is ignored, and in a shell's background job
# SIGINT, and a signal ignored at start stays ignored.
signal.signal(signal.SIGHUP, signal.SIG_DFL)
signal.signal(signal.SIGINT, signal.default_int_handler)
from pathlib import Path
import gsfmu.cosim.artifacts as artifacts
import gsfmu.results.summary as summary
import gsfmu.cli.main as cli

artifacts.ensure_artifacts = lambda scenario, fmu_dir, **kw: artifacts.Artifacts(None, {}, None)

def run_streamed(scenario, fmus, out_dir, master, progress=True, observers=()):
    (Path(out_dir) / "results.csv").write_text("t\n" * 1000)
    print("running", flush=True)
    t = 0.0
    while True:
        t += 0.5
        for o in observers:
            o.sample(None, t)
        time.sleep(0.01)

summary.run_streamed = run_streamed
sys.exit(cli.main(sys.argv[1:]))
'''


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_a_signal_in_mid_run_removes_the_partial_folder_and_keeps_the_previous(signum, status, tmp_path):
    out = tmp_path / "results" / "s"
    out.mkdir(parents=True)
    (out / "summary.json").write_text("old")
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, "-c", _CHILD, "run", str(S_MANOEUVRE), "-q", "-o", str(out),
                              "--fmus", str(fmus)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env, start_new_session=True)
    try:
        assert child.stdout.readline() == "running\n", child.stderr.read()
        time.sleep(0.2)
        child.send_signal(signum)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == status, err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    word = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
    assert lines[0].startswith(f"gsfmu run: {word} at t = ") and f"nothing written ({out} left as it was)" in lines[0]
    assert [p.name for p in out.parent.iterdir()] == ["s"]            # no .s.partial-* left
    assert (out / "summary.json").read_text() == "old"


_CAMPAIGN_CHILD = r'''
import signal, sys, time
# As in a terminal session: under nohup SIGHUP is ignored, and in a shell's background job
# SIGINT, and a signal ignored at start stays ignored.
signal.signal(signal.SIGHUP, signal.SIG_DFL)
signal.signal(signal.SIGINT, signal.default_int_handler)
import gsfmu.campaign as cp
import gsfmu.cosim.artifacts as artifacts
import gsfmu.cli.main as cli

artifacts.ensure_artifacts = lambda scenario, fmu_dir, **kw: artifacts.Artifacts(None, {}, None)

def execute(camp, fmus, **kw):
    print("running", flush=True)
    time.sleep(60)

cp.execute = execute
sys.exit(cli.main(sys.argv[1:]))
'''


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_during_a_campaign_ends_it_in_one_line(signum, status, tmp_path):
    out = tmp_path / "results" / "c"
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]))
    child = subprocess.Popen([sys.executable, "-c", _CAMPAIGN_CHILD, "campaign", str(ROOT / "scenarios" / "currents.toml"),
                              "-q", "-o", str(out), "--fmus", str(fmus)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    try:
        assert child.stdout.readline() == "running\n", child.stderr.read()
        child.send_signal(signum)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == status, err
    assert [line for line in err.splitlines() if line] == [f"gsfmu campaign: stopped by {signal.Signals(signum).name}"]
    assert not out.parent.exists() or list(out.parent.iterdir()) == []
