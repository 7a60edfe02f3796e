"""A results folder written atomically, and Ctrl-C (or SIGTERM, SIGHUP) turned into a clean
stop while FMUs run.

- :class:`AtomicFolder`: a results folder is written into a temporary folder beside the
  target and moved into place at the end (the previous folder renamed away, the new one
  renamed in, the old one removed), so the target holds one run's files, never a mix.
- :class:`FolderLock`: one writer per results folder, an fcntl lock on ``.NAME.lock`` beside
  it (held for the whole run, gone when it ends; a second writer gets :class:`FolderBusy`).
- :class:`DeferredInterrupt`: while FMUs run, SIGINT, SIGTERM and SIGHUP only set a flag (a
  KeyboardInterrupt raised inside an FMU's Python code would surface as an fmi2Fatal status or
  worse), and the :class:`InterruptCheck` observer stops the master at the next communication
  point with :class:`Interrupted` (the time reached, the signal).
- :class:`stop_signals_raise`: outside those blocks, SIGTERM and SIGHUP raise
  :func:`stopped` (a KeyboardInterrupt) as SIGINT does, so that a folder being written is
  removed on the way out instead of being left behind by the default action (end at once).

:func:`gsfmu.cosim.scenario_run.run_scenario` writes a run's folder with them; ``gsfmu campaign``
writes a campaign's.
"""
from __future__ import annotations

import fcntl
import os
import shutil
import signal
import tempfile
from pathlib import Path

from gsfmu.errors import GsfmuError, InputError

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def stopped(signum: int) -> KeyboardInterrupt:
    """The KeyboardInterrupt that SIGTERM or SIGHUP raises, as SIGINT raises one: its
    ``signum`` attribute names the signal (a KeyboardInterrupt, not an Exception, so that no
    ``except Exception`` takes it for a failure of the work).

    Parameters
    ----------
    signum : int
        The signal.

    Returns
    -------
    KeyboardInterrupt
    """
    exc = KeyboardInterrupt(signal.Signals(signum).name)
    exc.signum = signum
    return exc


def signal_of(exc: BaseException) -> int:
    """The signal that ``exc`` (a KeyboardInterrupt, :func:`stopped`'s or :class:`Interrupted`)
    stands for: SIGINT unless it says otherwise.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    int
    """
    return getattr(exc, "signum", None) or signal.SIGINT


def _raise_stopped(signum, frame):
    raise stopped(signum)


class stop_signals_raise:
    """Within the block, SIGTERM and SIGHUP raise :func:`stopped` (unless ignored, as under
    ``nohup``); afterwards their handlers are as they were."""

    def __enter__(self):
        self._previous = {}
        for signum in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(signum) != signal.SIG_IGN:
                self._previous[signum] = signal.signal(signum, _raise_stopped)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        return False


def _umask() -> int:
    """The process's umask: read from /proc where it is there (setting it to read it back
    would change it for a moment under the other threads, e.g. a Dask client's)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class AtomicFolder:
    """A temporary folder beside ``target`` (``.NAME.partial-XXXX``), moved into place by
    :meth:`commit`; :meth:`discard` (or leaving the ``with`` block by an exception before the
    commit) removes it and leaves ``target`` as it was.

    Parameters
    ----------
    target : str or path-like
        The folder to write.
    """

    def __init__(self, target):
        self.target = Path(target)
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}.partial-"))
        # mkdtemp makes it private (0700); the results folder follows the umask like its files.
        os.chmod(self.path, 0o777 & ~_umask())
        self.committed = False

    def commit(self) -> Path:
        old = None
        # The two renames happen together or not at all: a Ctrl-C that arrives meanwhile is
        # dropped (the results are complete by then; the command ends normally).
        with DeferredInterrupt(swallow=True):
            if self.target.exists():
                old = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}.old-"))
                os.rmdir(old)
                os.replace(self.target, old)
            os.replace(self.path, self.target)
            self.committed = True
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.target

    def discard(self):
        if not self.committed:
            shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()
        return False


class FolderBusy(InputError):
    """Another process is writing the results folder (it holds its :class:`FolderLock`)."""


class FolderLock:
    """An exclusive lock on writing ``target``: ``flock`` on ``.NAME.lock`` beside it, taken on
    entering (:class:`FolderBusy` at once if another process holds it, naming that process),
    released and the file removed on leaving.  The operating system releases it when the
    process ends in any way, so a killed writer leaves no stale lock.

    Parameters
    ----------
    target : str or path-like
        The folder to be written.
    """

    def __init__(self, target):
        self.target = Path(target)
        self.path = self.target.parent / f".{self.target.name}.lock"
        self._fd = None

    def _holder(self, fd: int) -> str:
        try:
            pid = os.pread(fd, 32, 0).decode().strip()
        except OSError:
            pid = ""
        return f" (process {pid})" if pid.isdigit() else ""

    def __enter__(self):
        self.target.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = self._holder(fd)
                os.close(fd)
                raise FolderBusy(f"{self.target} is being written by another gsfmu{holder}: wait for it to "
                                 f"end or choose another output folder") from None
            try:                     # the previous holder may have removed the file meanwhile
                current = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                current = False
            if current:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *exc):
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None
        return False


class Interrupted(GsfmuError):
    """Ctrl-C (or SIGTERM, SIGHUP: ``signum``) stopped the work.  ``time`` is the last
    communication time a co-simulation reached (None before the first, or outside one);
    ``target`` is the results folder the interruption left as it was (None when there is
    none); ``writing`` says that the interruption came while the results were being written
    (after the co-simulation)."""

    def __init__(self, time=None, target=None, writing: bool = False, signum: int = signal.SIGINT):
        word = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
        what = word if time is None else f"{word} at t = {time:.2f} s"
        if writing:
            what = f"{word} while writing the results; {target} left as it was"
        elif target is not None:
            what += f"; nothing written ({target} left as it was)"
        super().__init__(what)
        self.time, self.target, self.writing, self.signum = time, target, writing, signum


class DeferredInterrupt:
    """Within the block, SIGINT, SIGTERM and SIGHUP set :attr:`requested` (and :attr:`signum`)
    instead of raising.  On leaving, the previous handlers are back; a request not handled
    inside is raised then as KeyboardInterrupt (:func:`stopped` for SIGTERM, SIGHUP) unless
    :attr:`swallow`.

    Parameters
    ----------
    swallow : bool
        Do not raise a request left unhandled on leaving.
    """
    active = None                                  # the innermost instance, for InterruptCheck

    def __init__(self, swallow: bool = False):
        self.requested = False
        self.signum = signal.SIGINT
        self.swallow = swallow

    def _handler(self, signum, frame):
        if not self.requested:
            self.signum = signum
        self.requested = True

    def __enter__(self):
        # A signal ignored (SIGINT of a background job, SIGHUP under nohup) stays ignored.
        self._previous = {}
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) != signal.SIG_IGN:
                self._previous[signum] = signal.signal(signum, self._handler)
        self._outer, DeferredInterrupt.active = DeferredInterrupt.active, self
        return self

    def __exit__(self, exc_type, exc, tb):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        DeferredInterrupt.active = self._outer
        if self.requested and exc_type is None and not self.swallow:
            if self._outer is not None:
                self._outer._handler(self.signum, None)
            elif self.signum == signal.SIGINT:
                raise KeyboardInterrupt
            else:
                raise stopped(self.signum)
        return False


class InterruptCheck:
    """A master observer: raises :class:`Interrupted` at the first communication point after
    a SIGINT that ``guard`` (a :class:`DeferredInterrupt`) deferred, and remembers the time.

    Parameters
    ----------
    guard : DeferredInterrupt
        The block that defers SIGINT.
    """

    def __init__(self, guard: DeferredInterrupt):
        self.guard = guard
        self.t = None

    def _check(self):
        if self.guard.requested:
            raise Interrupted(self.t, signum=self.guard.signum)

    def start(self, ex):
        self._check()

    def sample(self, ex, t):
        self.t = t if self.t is None else max(self.t, t)
        self._check()

    def rollback(self, ex, t):
        self._check()

    def finish(self, ex):
        pass
