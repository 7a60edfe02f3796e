"""Observers of an execution: ``start(execution)``, ``sample(execution, t)`` at every kept
communication point, ``rollback(execution, t)`` (forget the samples after t: a step already
sampled was taken back) and ``finish(execution)``."""
from __future__ import annotations

import sys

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
    """A text progress bar on stderr.

    Parameters
    ----------
    t_end : float
        Stop time, s (the bar's 100 %).
    width : int
        Bar width, characters.
    stream : file-like, optional
        Where to write (default: sys.stderr).
    """

    def __init__(self, t_end: float, width: int = 30, stream=None):
        self.t_end, self.width, self.stream = t_end, width, stream or sys.stderr
        self._last = -1

    def start(self, ex):
        pass

    def sample(self, ex, t):
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        k = int(frac * 100)
        if k != self._last:
            self._last = k
            n = round(self.width * frac)
            print(f"\r[{'#' * n}{'.' * (self.width - n)}] t = {t:7.2f} s", end="", file=self.stream, flush=True)

    def rollback(self, ex, t):
        pass

    def finish(self, ex):
        print(file=self.stream)
