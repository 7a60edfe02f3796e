"""When a recorded command sat at an actuator limit (plain numpy: no FMI, no files)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.model.params import InputLimits

LIMIT_RTOL = 1e-9      # a command within this (relative to its range's size) of a limit is at it


@dataclass(frozen=True)
class AtLimit:
    """A command held at one limit from ``start`` to ``end`` (s); ``side`` "lower" or "upper".

    Attributes
    ----------
    command : str
        Input name (:data:`gsfmu.conventions.INPUT_NAMES`).
    side : {"lower", "upper"}
        Which limit.
    limit : float
        Its value, rad or rpm.
    start, end : float
        The interval, s.
    """
    command: str
    side: str
    limit: float
    start: float
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def at_limit(t, values, lower: float, upper: float, command: str = "") -> list[AtLimit]:
    """The intervals over which a command sampled at ``t`` sat at ``lower`` or ``upper``.  A
    sample at a limit holds over the step that follows it (the plant is driven by it until
    the next communication point), so a run of k such samples lasts until the next sample.

    Parameters
    ----------
    t : (N,) array_like
        Sample times, s.
    values : (N,) array_like
        The command at those times (rad or rpm).
    lower, upper : float
        Its limits, same unit.
    command : str
        Name copied into the results.

    Returns
    -------
    list of AtLimit
        In time order.
    """
    t = np.asarray(t, float)
    c = np.asarray(values, float)[:-1]
    if len(c) == 0:
        return []
    tol = LIMIT_RTOL * max(1.0, abs(lower), abs(upper))
    side = np.where(c <= lower + tol, -1, np.where(c >= upper - tol, 1, 0))
    change = np.flatnonzero(np.diff(side)) + 1
    starts, ends = np.r_[0, change], np.r_[change, len(side)]
    return [AtLimit(command, "lower" if side[a] < 0 else "upper", lower if side[a] < 0 else upper,
                    float(t[a]), float(t[b])) for a, b in zip(starts, ends) if side[a]]


def commands_at_limits(t, commands: dict, limits: InputLimits = InputLimits()) -> dict[str, list[AtLimit]]:
    """:func:`at_limit` of every command in ``commands`` (name in INPUT_NAMES -> samples).

    Parameters
    ----------
    t : (N,) array_like
        Sample times, s.
    commands : dict of str to (N,) array_like
        Command samples by input name (rad, rpm).
    limits : InputLimits
        The actuator limits.

    Returns
    -------
    dict of str to list of AtLimit
        Per command present in ``commands``.
    """
    return {name: at_limit(t, commands[name], lo, hi, name)
            for name, lo, hi in zip(INPUT_NAMES, limits.lower, limits.upper) if name in commands}


def longest(intervals: dict[str, list[AtLimit]]) -> AtLimit | None:
    """The longest interval of all, None if no command reached a limit.

    Parameters
    ----------
    intervals : dict of str to list of AtLimit
        As returned by :func:`commands_at_limits`.

    Returns
    -------
    AtLimit or None
    """
    every = [a for runs in intervals.values() for a in runs]
    return max(every, key=lambda a: a.duration) if every else None


def time_at_limits(intervals: dict[str, list[AtLimit]]) -> float:
    """How long at least one command was at a limit: the length of the union of all
    intervals (overlaps counted once), s.

    Parameters
    ----------
    intervals : dict of str to list of AtLimit
        As from :func:`commands_at_limits`.

    Returns
    -------
    float
        Seconds.
    """
    spans = sorted((a.start, a.end) for runs in intervals.values() for a in runs)
    total, end = 0.0, -np.inf
    for s, e in spans:
        if e > end:
            total += e - max(s, end)
            end = e
    return total
