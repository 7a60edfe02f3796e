"""Observers of an execution: ``start(execution)``, ``sample(execution, t)`` at every kept
communication point, ``rollback(execution, t)`` (forget the samples after t: a step already
sampled was taken back) and ``finish(execution)``."""
from __future__ import annotations

import sys
import time

import numpy as np


class Recorder:
    """Records named outputs (Real, Integer or Boolean) at every accepted communication point.

    Parameters
    ----------
    variables : list of (str, str)
        (slave name, variable name) pairs; the columns of :meth:`array`, in this order.
    """

    def __init__(self, variables):
        self.variables = list(variables)
        self.t: list[float] = []
        self.rows: list[list[float]] = []

    def start(self, ex):
        self._groups = ex.groups(self.variables)
        # Variables listed slave by slave (and type by type): a row is the concatenation of
        # one read per slave and type.
        self._in_order = [c for *_, cols in self._groups for c in cols] == list(range(len(self.variables)))

    def sample(self, ex, t):
        if self._in_order:
            row = [v for slave, typ, vrs, _ in self._groups for v in slave.get_values(typ, vrs)]
        else:
            row = [0.0] * len(self.variables)
            for slave, typ, vrs, cols in self._groups:
                for c, value in zip(cols, slave.get_values(typ, vrs)):
                    row[c] = value
        self.t.append(t)
        self.rows.append(row)

    def rollback(self, ex, t):
        while self.t and self.t[-1] > t:
            self.t.pop()
            self.rows.pop()

    def finish(self, ex):
        pass

    def array(self) -> np.ndarray:
        """The samples, shape (number of communication points, number of variables)."""
        return np.array(self.rows)


class Progress:
    """Progress on stderr: on a terminal, a bar updated in place (at most every 1 % of the
    run); otherwise (a log, a pipe) one line at each of ``marks`` (e.g. the segment switch
    times), one every ``every`` seconds of wall time (the simulated time, the real-time
    factor so far and the wall time left at that rate) and one at the end, no carriage
    returns.  The time shown never goes backwards: a step taken back
    (rollback) is not un-shown, the bar waits until the run passes it again.

    Parameters
    ----------
    t_end : float
        Stop time, s (the bar's 100 %).
    width : int
        Bar width, characters.
    stream : file-like, optional
        Where to write (default: sys.stderr).
    marks : sequence of float
        Times (s) at which a log gets a line.
    tty : bool, optional
        Draw the bar (default: whether ``stream`` is a terminal).
    every : float
        Wall time, s, between two of a log's lines with the rate and the time left.
    clock : callable, optional
        The wall clock, seconds (default: :func:`time.monotonic`).
    """

    def __init__(self, t_end: float, width: int = 30, stream=None, marks=(), tty: bool | None = None,
                 every: float = 10.0, clock=None):
        self.t_end, self.width, self.stream = t_end, width, stream or sys.stderr
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self.tty = tty
        self.marks = sorted(float(m) for m in marks)
        self.every, self.clock = every, clock or time.monotonic
        self._last = -1
        self._shown = -float("inf")
        self._started = False

    def start(self, ex):
        self._t0 = ex.t
        self._next_mark = 0
        self._started = True
        self._wall0 = self.clock()
        self._due = self._wall0 + self.every

    def sample(self, ex, t):
        if t <= self._shown:
            return
        self._shown = t
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        if self.tty:
            k = int(frac * 100)
            if k != self._last:
                self._last = k
                n = round(self.width * frac)
                print(f"\r[{'#' * n}{'.' * (self.width - n)}] t = {t:7.2f} s", end="", file=self.stream,
                      flush=True)
            return
        while self._next_mark < len(self.marks) and t >= self.marks[self._next_mark] - 1e-9:
            m = self.marks[self._next_mark]
            self._next_mark += 1
            print(f"t = {m:.2f} s of {self.t_end:g} s ({100 * m / self.t_end:.0f} %)", file=self.stream,
                  flush=True)
        now = self.clock()
        if now >= self._due:
            print(self._rate_line(t, now), file=self.stream, flush=True)
            self._due = now + self.every

    def _rate_line(self, t: float, now: float) -> str:
        """The log's timed line: where the run is, how fast it goes and how long it has left."""
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        line = f"t = {t:.2f} s of {self.t_end:g} s ({100 * frac:.0f} %)"
        wall = now - self._wall0
        rate = (t - self._t0) / wall if wall > 0 else 0.0
        if rate <= 0:
            return line + ", no simulated time gained yet"
        return line + f", {rate:.3g}x real time, about {duration_text(max(0.0, self.t_end - t) / rate)} left"

    def rollback(self, ex, t):
        pass

    def finish(self, ex):
        if self.tty:
            print(file=self.stream, flush=True)
        elif self._started:
            print(f"t = {self._shown:.2f} s of {self.t_end:g} s ({100 * min(1.0, self._shown / self.t_end):.0f} %)"
                  + ("" if self._shown >= self.t_end - 1e-9 else ", stopped"), file=self.stream, flush=True)


def duration_text(seconds: float) -> str:
    """A wall time for people: "8 s" (below 100 s), "2 min 5 s" (below an hour), "3 h 20 min".

    Parameters
    ----------
    seconds : float
        The duration, s (>= 0).

    Returns
    -------
    str
    """
    s = int(round(seconds))
    if s < 100:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"
