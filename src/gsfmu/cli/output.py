"""What the command line does around its work: output paths checked before any work, result
folders written atomically, and Ctrl-C turned into a clean stop.

- :func:`output_file_problem` / :func:`output_dir_problem`: why a path cannot be written (or
  None), so that a bad ``-o`` fails in one line before a design, build or simulation starts.
- :class:`AtomicFolder`: a results folder is written into a temporary folder beside the
  target and moved into place at the end (the previous folder renamed away, the new one
  renamed in, the old one removed), so the target holds one run's files, never a mix.
- :class:`DeferredInterrupt`: while FMUs run, SIGINT only sets a flag (a KeyboardInterrupt
  raised inside an FMU's Python code would surface as an fmi2Fatal status or worse), and the
  :class:`InterruptCheck` observer stops the master at the next communication point with
  :class:`Interrupted` (the time reached).
"""
from __future__ import annotations

import os
import shutil
import signal
import tempfile
from pathlib import Path

from gsfmu.errors import GsfmuError


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _parent_problem(path: Path) -> str | None:
    anc = _nearest_existing(path.parent if path.parent != Path("") else Path("."))
    if not anc.is_dir():
        return f"{anc} is a file, not a folder"
    if not os.access(anc, os.W_OK | os.X_OK):
        return f"cannot create anything in {anc} (permission denied)"
    return None


def output_file_problem(text: str) -> str | None:
    """Why ``text`` cannot be written as a file, or None.

    Parameters
    ----------
    text : str
        The -o argument.

    Returns
    -------
    str or None
    """
    if text.endswith(("/", os.sep)) or text in ("", ".", ".."):
        return f"{text!r} names a folder; give a file name"
    path = Path(text)
    if path.is_dir():
        return f"{text} is a folder; give a file name"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{text} is not writable"
    return _parent_problem(path)


def output_dir_problem(text: str, markers: tuple[str, ...]) -> str | None:
    """Why ``text`` cannot be (re)written as a results folder, or None.

    An existing folder is replaced only when it is empty or holds one of ``markers`` (e.g.
    ``summary.json``: a results folder this command wrote), never an arbitrary folder.

    Parameters
    ----------
    text : str
        The -o argument.
    markers : tuple of str
        Files that mark a folder this command wrote.

    Returns
    -------
    str or None
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        return f"{text} is a file, not a folder"
    if path.is_dir():
        if any(path.iterdir()) and not any((path / m).exists() for m in markers):
            return (f"{text} exists and is not a results folder (no {' or '.join(markers)}); "
                    f"refusing to replace it: choose another folder")
        if not os.access(path.parent if str(path.parent) else Path("."), os.W_OK | os.X_OK):
            return f"cannot replace {text}: its parent folder is not writable"
        return None
    return _parent_problem(path)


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
    """Ctrl-C stopped a co-simulation; ``time`` is the last communication time reached (None
    before the first)."""

    def __init__(self, time=None):
        super().__init__("interrupted" if time is None else f"interrupted at t = {time:.2f} s")
        self.time = time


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


SCHEDULER_TIMEOUT_S = 5.0


def scheduler_problem(address: str, timeout: float = SCHEDULER_TIMEOUT_S) -> str | None:
    """Why ``address`` does not answer as a Dask scheduler within ``timeout`` seconds (None
    when it does): connect, ask its identity, expect type "Scheduler".

    Parameters
    ----------
    address : str
        A Dask scheduler address, e.g. tcp://host:8786.
    timeout : float
        s.

    Returns
    -------
    str or None
    """
    import asyncio

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            await comm.close()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout))
    except (asyncio.TimeoutError, TimeoutError):
        return f"no Dask scheduler answered at {address} within {timeout:g} s"
    except Exception as exc:          # refused, not resolvable, not speaking Dask's protocol
        return f"{address} does not answer as a Dask scheduler ({type(exc).__name__}: {exc})"
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        return f"{address} answers but is not a Dask scheduler"
    return None


def default_run_folder(scenario_name: str, fixed_step=None, rtol=None, gain_table=None) -> Path:
    """results/NAME, with what the command line changed in the name, so that runs of one
    scenario with other settings do not replace each other: ``-fixed-0.01`` (--fixed-step),
    ``-rtol-1e-05`` (--rtol), ``-table-STEM`` (--gain-table).

    Parameters
    ----------
    scenario_name : str
        The scenario's name.
    fixed_step : float, optional
        --fixed-step, s.
    rtol : float, optional
        --rtol.
    gain_table : str or path-like, optional
        --gain-table.

    Returns
    -------
    Path
    """
    name = scenario_name
    if fixed_step is not None:
        name += f"-fixed-{fixed_step:g}"
    if rtol is not None:
        name += f"-rtol-{rtol:g}"
    if gain_table is not None:
        name += f"-table-{Path(gain_table).stem}"
    return Path("results") / name
