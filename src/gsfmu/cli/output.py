"""What the command line does around its work: output paths checked before any work, the
Dask scheduler asked before a campaign, the default results folder, and the lines it writes on
stderr.

- :func:`output_file_problem` / :func:`output_dir_problem`: why a path cannot be written (or
  None), so that a bad ``-o`` fails in one line before a design, build or simulation starts.
- :func:`scheduler_problem`: why an address does not answer as a Dask scheduler (or None).
- :func:`default_run_folder`: ``results/NAME`` with the options that change a run in its name.
- :func:`stderr_logging`: the library's ``logging`` records (under the ``gsfmu`` logger) on
  stderr as the command's notes and warnings, as many as -q/-v ask for; :func:`note` adds one.
- :class:`CommandError`: a failure the command line words itself (exit status 1).

(A results folder written atomically is :mod:`gsfmu.results.folder`'s.)
"""
from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sys
import tempfile
from pathlib import Path

from gsfmu.errors import GsfmuError


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _creation_problem(folder: Path) -> str | None:
    """Why nothing can be created in the existing ``folder``, or None: the permissions, then a
    folder actually made and removed there (permissions do not stop root, but a read-only or
    virtual file system such as /proc does)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"cannot create anything in {folder} (permission denied)"
    try:
        os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".gsfmu-probe-"))
    except OSError as exc:
        return f"cannot create anything in {folder} ({exc.strerror or exc})"
    return None


def _parent_problem(path: Path) -> str | None:
    anc = _nearest_existing(path.parent if path.parent != Path("") else Path("."))
    if not anc.is_dir():
        return f"{anc} is a file, not a folder"
    return _creation_problem(anc)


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
        problem = _creation_problem(path.parent if str(path.parent) else Path("."))
        return f"cannot replace {text}: {problem}" if problem else None
    return _parent_problem(path)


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


class CommandError(GsfmuError):
    """A failure of the work that the command line words itself, e.g. a build tool's error
    or an unreachable Dask scheduler (:func:`gsfmu.cli.main.main`: ``PROG: error: MESSAGE``,
    status 1)."""


LOGGER = "gsfmu"        # the library's loggers are below it (gsfmu.cosim.artifacts, gsfmu.campaign.engine, ...)
_LEVELS = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}


def note(message: str, level: int = 0) -> None:
    """An informational line on stderr: shown unless -q (level 0), or only with -v (level 1).

    Parameters
    ----------
    message : str
        The line.
    level : int
        0: shown unless -q; 1: only with -v.
    """
    logging.getLogger(f"{LOGGER}.cli").log(logging.INFO if level <= 0 else logging.DEBUG, message)


def stderr_is_terminal() -> bool:
    """True when stderr is a terminal (progress bars redraw one line there).

    Returns
    -------
    bool
    """
    return bool(getattr(sys.stderr, "isatty", None) and sys.stderr.isatty())


class _StderrHandler(logging.Handler):
    """A record as one line on the current ``sys.stderr``: a note as it is, a warning as
    ``PROG: warning: MESSAGE``."""

    def __init__(self, prog: str):
        super().__init__()
        self.prog = prog

    def emit(self, record):
        message = record.getMessage()
        if record.levelno >= logging.WARNING:
            message = f"{self.prog}: warning: {message}"
        print(message, file=sys.stderr, flush=True)


@contextlib.contextmanager
def stderr_logging(prog: str, verbosity: int):
    """Within the block, the ``gsfmu`` logger's records go to stderr: warnings always, notes
    (INFO) unless -q, the files used (DEBUG) only with -v; afterwards the logger is as it was.

    Parameters
    ----------
    prog : str
        The command, e.g. "gsfmu campaign", that a warning starts with.
    verbosity : int
        -1 (-q), 0 or 1 (-v).

    Yields
    ------
    None
    """
    logger = logging.getLogger(LOGGER)
    handler = _StderrHandler(prog)
    level, propagate = logger.level, logger.propagate
    logger.addHandler(handler)
    logger.setLevel(_LEVELS[max(-1, min(1, verbosity))])
    logger.propagate = False          # the lines once, whatever the root logger does with records
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
        logger.propagate = propagate
