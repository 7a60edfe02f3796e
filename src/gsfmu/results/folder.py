"""A results folder written atomically, and Ctrl-C turned into a clean stop while FMUs run.

- :class:`AtomicFolder`: a results folder is written into a temporary folder beside the
  target and moved into place at the end (the previous folder renamed away, the new one
  renamed in, the old one removed), so the target holds one run's files, never a mix.
- :class:`DeferredInterrupt`: while FMUs run, SIGINT only sets a flag (a KeyboardInterrupt
  raised inside an FMU's Python code would surface as an fmi2Fatal status or worse), and the
  :class:`InterruptCheck` observer stops the master at the next communication point with
  :class:`Interrupted` (the time reached).

:func:`gsfmu.cosim.scenario_run.run_scenario` writes a run's folder with them; ``gsfmu campaign``
writes a campaign's.
"""
from __future__ import annotations

import os
import shutil
import signal
import tempfile
from pathlib import Path

from gsfmu.errors import GsfmuError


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


class Interrupted(GsfmuError):
    """Ctrl-C stopped the work.  ``time`` is the last communication time a co-simulation
    reached (None before the first, or outside one); ``target`` is the results folder the
    interruption left as it was (None when there is none); ``writing`` says that the
    interruption came while the results were being written (after the co-simulation)."""

    def __init__(self, time=None, target=None, writing: bool = False):
        what = "interrupted" if time is None else f"interrupted at t = {time:.2f} s"
        if writing:
            what = f"interrupted while writing the results; {target} left as it was"
        elif target is not None:
            what += f"; nothing written ({target} left as it was)"
        super().__init__(what)
        self.time, self.target, self.writing = time, target, writing


class DeferredInterrupt:
    """Within the block, SIGINT sets :attr:`requested` instead of raising KeyboardInterrupt.
    On leaving, the previous handler is back; a request not handled inside is raised then as
    KeyboardInterrupt (unless :attr:`swallow`).

    Parameters
    ----------
    swallow : bool
        Do not raise a request left unhandled on leaving.
    """

    active = None                                  # the innermost instance, for InterruptCheck

    def __init__(self, swallow: bool = False):
        self.requested = False
        self.swallow = swallow

    def _handler(self, signum, frame):
        self.requested = True

    def __enter__(self):
        # SIGINT ignored (a background job, nohup): stays ignored.
        self._ignored = signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        self._previous = signal.SIG_IGN if self._ignored else signal.signal(signal.SIGINT, self._handler)
        self._outer, DeferredInterrupt.active = DeferredInterrupt.active, self
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self._ignored:
            signal.signal(signal.SIGINT, self._previous)
        DeferredInterrupt.active = self._outer
        if self.requested and exc_type is None and not self.swallow:
            if self._outer is not None:
                self._outer.requested = True
            else:
                raise KeyboardInterrupt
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
            raise Interrupted(self.t)

    def start(self, ex):
        self._check()

    def sample(self, ex, t):
        self.t = t if self.t is None else max(self.t, t)
        self._check()

    def rollback(self, ex, t):
        self._check()

    def finish(self, ex):
        pass
