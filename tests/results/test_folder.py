"""Result folders written atomically and Ctrl-C deferred while FMUs run (gsfmu.results.folder)."""
import os
import signal

import pytest

from gsfmu.results.folder import AtomicFolder, DeferredInterrupt, InterruptCheck, Interrupted


def _tree(d):
    return {str(p.relative_to(d)): p.read_text() for p in sorted(d.rglob("*")) if p.is_file()}


def _previous(tmp_path):
    target = tmp_path / "results" / "run"
    (target / "figures").mkdir(parents=True)
    (target / "summary.json").write_text("old")
    (target / "figures" / "fig11.png").write_text("old figure")
    return target


def test_commit_replaces_the_whole_folder(tmp_path):
    target = _previous(tmp_path)
    with AtomicFolder(target) as f:
        assert f.path.parent == target.parent and f.path.name.startswith(".run.partial-")
        (f.path / "summary.json").write_text("new")
        assert _tree(target) == {"summary.json": "old", "figures/fig11.png": "old figure"}   # not yet
        f.commit()
    assert _tree(target) == {"summary.json": "new"}                  # no figure of the old run left
    assert [p.name for p in target.parent.iterdir()] == ["run"]


def test_a_failure_before_the_commit_leaves_the_previous_folder(tmp_path):
    target = _previous(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with AtomicFolder(target) as f:
            (f.path / "summary.json").write_text("half")
            raise KeyboardInterrupt
    assert _tree(target) == {"summary.json": "old", "figures/fig11.png": "old figure"}
    assert [p.name for p in target.parent.iterdir()] == ["run"]


def test_first_commit_creates_the_folder(tmp_path):
    target = tmp_path / "a" / "b"
    with AtomicFolder(target) as f:
        (f.path / "x").write_text("1")
        f.commit()
    assert _tree(target) == {"x": "1"} and [p.name for p in target.parent.iterdir()] == ["b"]


class _Ex:
    pass


@pytest.fixture
def sigint_default():
    """Python's own SIGINT handler for the test, whatever the test process inherited (a
    background job started without job control has SIGINT ignored, which DeferredInterrupt
    respects: tested below)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_sigint_is_deferred_to_the_next_communication_point(sigint_default):
    with DeferredInterrupt(swallow=True) as guard:
        check = InterruptCheck(guard)
        check.start(_Ex())
        check.sample(_Ex(), 1.5)
        os.kill(os.getpid(), signal.SIGINT)                          # no KeyboardInterrupt here
        assert guard.requested
        with pytest.raises(Interrupted, match=r"interrupted at t = 1.50 s"):
            check.sample(_Ex(), 1.0)                                 # a rollback's sample: time kept
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_deferred_sigint_not_handled_inside_is_raised_on_leaving(sigint_default):
    with pytest.raises(KeyboardInterrupt):
        with DeferredInterrupt():
            os.kill(os.getpid(), signal.SIGINT)
    assert str(Interrupted()) == "interrupted"


def test_an_interruption_names_the_folder_it_left_as_it_was(tmp_path):
    """What the command line says after Ctrl-C: where the run got to and that the previous
    results are untouched, or that it came while the results were being written."""
    target = tmp_path / "run"
    stopped = Interrupted(2.5, target)
    assert str(stopped) == f"interrupted at t = 2.50 s; nothing written ({target} left as it was)"
    assert (stopped.time, stopped.target, stopped.writing) == (2.5, target, False)
    assert str(Interrupted(None, target)) == f"interrupted; nothing written ({target} left as it was)"
    assert str(Interrupted(target=target, writing=True)) == \
        f"interrupted while writing the results; {target} left as it was"


def test_an_ignored_sigint_stays_ignored():
    """A run started as a background job (SIGINT ignored) is not made interruptible."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with DeferredInterrupt() as guard:
            os.kill(os.getpid(), signal.SIGINT)
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert not guard.requested
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.fixture
def stop_signals_default():
    """SIGTERM and SIGHUP at their default action for the test, whatever the test process
    inherited (a suite run under nohup has SIGHUP ignored, which stop_signals_raise respects:
    tested below)."""
    previous = {s: signal.signal(s, signal.SIG_DFL) for s in (signal.SIGTERM, signal.SIGHUP)}
    yield
    for s, handler in previous.items():
        signal.signal(s, handler)


def test_an_ignored_sighup_stays_ignored():
    from gsfmu.results.folder import stop_signals_raise
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with stop_signals_raise():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_are_deferred_and_named(signum, sigint_default, stop_signals_default, tmp_path):
    from gsfmu.results.folder import signal_of, stop_signals_raise
    with stop_signals_raise():
        with DeferredInterrupt(swallow=True) as guard:
            check = InterruptCheck(guard)
            check.sample(_Ex(), 2.0)
            os.kill(os.getpid(), signum)                             # no exception here
            with pytest.raises(Interrupted, match=rf"stopped by {signal.Signals(signum).name} at t = 2.50 s"):
                check.sample(_Ex(), 2.5)
        assert guard.signum == signum
        with pytest.raises(KeyboardInterrupt) as stopped:                      # outside a deferral: raised at once
            with AtomicFolder(tmp_path / "run") as folder:
                partial = folder.path
                os.kill(os.getpid(), signum)
        assert signal_of(stopped.value) == signum and not partial.exists()
    assert signal.getsignal(signum) == signal.SIG_DFL


def test_the_folder_follows_the_umask(tmp_path):
    mask = os.umask(0o027)
    try:
        with AtomicFolder(tmp_path / "run") as f:
            f.commit()
    finally:
        os.umask(mask)
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o750
