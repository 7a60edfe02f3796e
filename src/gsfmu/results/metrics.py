"""Figures of merit of a co-simulation, from the recorder's named columns.

One definition for ``gsfmu run`` (:func:`gsfmu.results.summary.summarize`, and
:class:`gsfmu.results.files.ResultsWriter` for a run streamed to disk), campaigns
(:func:`gsfmu.campaign.summarize`), the interop checks and the benchmarks: the position
error |p - p_R| (NED, m) at every communication point, its value at each segment end, its
RMS over time; :class:`Merit` gathers them, from a run's samples in one go or chunk by
chunk.  Columns are named ``"slave.variable"`` (``"plant.p.x"``), as the
:class:`gsfmu.master.Recorder` records them.
"""
from __future__ import annotations

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.fmu.interface import COMMANDS
from gsfmu.model.kinematics import wrap_angle

POSITION = [("plant", f"p.{a}") for a in "xyz"]                      # p, NED (m)
REFERENCE_POSITION = [("reference", f"ref.p.{a}") for a in "xyz"]    # p_R, NED (m)


def column(pair) -> str:
    """The recorder's column name of a (slave, variable) pair: ``"slave.variable"``.

    Parameters
    ----------
    pair : (str, str)
        (slave, variable).

    Returns
    -------
    str
    """
    return f"{pair[0]}.{pair[1]}"




def positions(col: dict) -> tuple[np.ndarray, np.ndarray]:
    """(p, p_R), each (n, 3) NED in m, from named columns.

    Parameters
    ----------
    col : dict of str to (n,) array
        Named columns, as from :func:`columns`.

    Returns
    -------
    p, p_R : (n, 3) array
        Plant and reference position, NED, m.
    """
    return (np.column_stack([col[column(v)] for v in POSITION]),
            np.column_stack([col[column(v)] for v in REFERENCE_POSITION]))


ERROR_COLUMNS = ["error.position", "error.x", "error.y", "error.z", "error.heading", "error.roll"]


def tracking(rec) -> tuple[np.ndarray, dict, np.ndarray]:
    """(t, columns by "slave.variable", tracking errors): the recorded signals and the
    derived ``error.*`` columns (position error |p - p_R|, its NED components, heading and
    roll errors).

    Parameters
    ----------
    rec : Recorder
        The run's recorder (plant and reference positions among its variables).

    Returns
    -------
    t : (n,) array
        Communication points, s.
    columns : dict of str to (n,) array
        Recorded and derived columns (m, rad).
    error : (n,) array
        |p - p_R|, m.
    """
    col, err = tracking_columns(rec.array(), rec.variables)
    return np.array(rec.t), col, err


def tracking_columns(data, variables) -> tuple[dict, np.ndarray]:
    """:func:`tracking` of recorded rows, for rows in chunks (:mod:`gsfmu.results.files`).

    Parameters
    ----------
    data : (n, m) array
        Recorded rows, one column per variable.
    variables : list of (str, str)
        The (slave, variable) pairs of the columns, among them :data:`POSITION` and
        :data:`REFERENCE_POSITION`.

    Returns
    -------
    columns : dict of str to (n,) array
        The columns by "slave.variable" and the derived ``error.*`` columns (m, rad).
    error : (n,) array
        |p - p_R|, m.
    """
    names = [column(v) for v in variables]
    data = np.asarray(data, float)
    col = {c: data[:, i] for i, c in enumerate(names)} if len(data) else {c: np.zeros(0) for c in names}
    p, pr = positions(col)
    dp = p - pr
    err = np.linalg.norm(dp, axis=1)
    extra = {"error.position": err, "error.x": dp[:, 0], "error.y": dp[:, 1], "error.z": dp[:, 2],
             "error.heading": wrap_angle(col["plant.lambda.psi"] - col["reference.ref.psi"]),
             "error.roll": col["plant.lambda.phi"]}
    return {**col, **extra}, err


def segment_end_times(scenario) -> list[float]:
    """The end of every segment of a scenario: the next segment's start, the last one's the
    stop time.

    Parameters
    ----------
    scenario : Scenario
        Its segments and stop time.

    Returns
    -------
    list of float
        One time per segment, s.
    """
    return [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]


def command_columns(col: dict) -> dict:
    """The controller's commands among a run's named columns, by input name (the paper's
    order, :data:`gsfmu.conventions.INPUT_NAMES`).

    Parameters
    ----------
    col : dict of str to (n,) array
        Named columns, as from :func:`tracking`.

    Returns
    -------
    dict of str to (n,) array
        Commands, rad x 4 and rpm.
    """
    return {n: col[column(("controller", c))] for n, c in zip(INPUT_NAMES, COMMANDS)}


def segment_ends(scenario, t) -> list[tuple[float, int | None]]:
    """(t_end, index of the communication point on it, or None if the run did not reach it)
    for every segment of the scenario.

    Parameters
    ----------
    scenario : Scenario
        Its segments and stop time.
    t : (n,) array
        Communication points, s.

    Returns
    -------
    list of (float, int or None)
    """
    out = []
    for t_end in segment_end_times(scenario):
        i = int(np.argmin(np.abs(t - t_end))) if len(t) else 0
        out.append((t_end, i if len(t) and abs(t[i] - t_end) < 1e-9 * max(1.0, t_end) else None))
    return out


def segment_end_errors(scenario, t, p, p_ref) -> list[float]:
    """|p - p_R| at each segment end (the next segment's start; the last: the stop time), as
    in ``summary.json``; where a run has no communication point at a segment end (e.g.
    libcosim's ECCO), the error vector is interpolated linearly between the two points
    around it.

    Parameters
    ----------
    scenario : Scenario
        Its segments and stop time.
    t : (n,) array_like
        Communication points, s.
    p, p_ref : (n, 3) array_like
        Plant and reference positions, NED, m.

    Returns
    -------
    list of float
        One error per segment, m.

    Raises
    ------
    ValueError
        The run ends before a segment end.
    """
    t = np.asarray(t)
    e = np.asarray(p) - np.asarray(p_ref)
    out = []
    for t_end, landed in segment_ends(scenario, t):
        k = int(np.searchsorted(t, t_end))
        if landed is not None:
            ev = e[landed]
        elif 0 < k < len(t):
            w = (t_end - t[k - 1]) / (t[k] - t[k - 1])
            ev = (1 - w) * e[k - 1] + w * e[k]
        else:
            raise ValueError(f"the run does not reach t = {t_end:g} s (it ends at {t[-1]:g} s)")
        out.append(float(np.linalg.norm(ev)))
    return out


def time_rms(t, e) -> float:
    """sqrt(1/T integral e^2 dt) (trapezoid): the RMS over time, not over samples, which a
    variable step would weight towards the transients where its samples crowd.

    Parameters
    ----------
    t : (n,) array_like
        Times, s.
    e : (n,) array_like
        Signal.

    Returns
    -------
    float
        RMS, unit of ``e``.
    """
    t, e = np.asarray(t, float), np.asarray(e, float)
    if len(t) < 2 or t[-1] <= t[0]:
        return float(np.sqrt(np.mean(e ** 2)))
    return float(np.sqrt(np.trapezoid(e ** 2, t) / (t[-1] - t[0])))


class Merit:
    """The figures of merit of a run's |p - p_R|, from its samples in time order, all at
    once or chunk by chunk (:meth:`add`): the peak and its time, the time RMS
    (:func:`time_rms`, its trapezoid summed chunk by chunk), the last value, and the error
    and commands at the communication point on each segment end.

    The peak ignores NaN (a run that diverges keeps the largest error it had before): the
    first sample of the largest value; with no value but NaN, NaN at the first sample's time.

    Parameters
    ----------
    segment_ends : sequence of float
        Times at which the error and the commands are wanted, s (the master lands on them;
        a sample within 1e-9 * max(1, t) of one is on it).
    """

    def __init__(self, segment_ends=()):
        self.ends = [float(t) for t in segment_ends]
        self.at_end: dict[int, tuple[float, dict]] = {}          # segment k -> (error, commands)
        self.peak, self.peak_time = None, None
        self.t_first = self.t_last = self.last = None
        self._sq_integral, self._sq_sum, self._n = 0.0, 0.0, 0   # trapezoid of e^2; sum of e^2; samples

    def add(self, t, err, commands: dict | None = None) -> None:
        """Take the next samples.

        Parameters
        ----------
        t : (k,) array_like
            Their times, s, after those taken before.
        err : (k,) array_like
            |p - p_R| at them, m.
        commands : dict of str to (k,) array_like, optional
            The commands by input name (rad, rpm), for the values at the segment ends.
        """
        t, err = np.asarray(t, float), np.asarray(err, float)
        if not len(t):
            return
        if self.t_first is None:
            self.t_first = float(t[0])
        valid = ~np.isnan(err)
        i = int(np.argmax(np.where(valid, err, -np.inf))) if valid.any() else 0
        if self.peak is None or (err[i] > self.peak or (np.isnan(self.peak) and valid[i])):
            self.peak, self.peak_time = float(err[i]), float(t[i])
        tt, ee = (t, err) if self.last is None else (np.r_[self.t_last, t], np.r_[self.last, err])
        if len(tt) > 1:
            self._sq_integral += float(np.trapezoid(ee ** 2, tt))
        self._sq_sum += float(np.sum(err ** 2))
        self._n += len(err)
        self.t_last, self.last = float(t[-1]), float(err[-1])
        for k, t_end in enumerate(self.ends):
            tol = 1e-9 * max(1.0, t_end)
            if k in self.at_end or not t[0] - tol <= t_end <= t[-1] + tol:
                continue
            j = int(np.argmin(np.abs(t - t_end)))
            if abs(t[j] - t_end) < tol:
                self.at_end[k] = (float(err[j]), {n: float(v[j]) for n, v in (commands or {}).items()})

    @property
    def rms(self) -> float | None:
        """The time RMS of the samples taken (:func:`time_rms`), m; None before any."""
        if self.t_first is None:
            return None
        span = self.t_last - self.t_first
        if self._n < 2 or span <= 0:
            return float(np.sqrt(self._sq_sum / self._n))
        return float(np.sqrt(self._sq_integral / span))

    def to_dict(self) -> dict:
        """The figures of merit :func:`gsfmu.results.summary.summary_dict` takes.

        Returns
        -------
        dict
            ``t_reached`` (s), ``max_error`` (m), ``max_error_time`` (s), ``rms`` (m),
            ``final_error`` (m), all None before any sample, and ``ends``: per segment end
            (|p - p_R| in m, {input: command}) or None where no sample was on it.
        """
        return {"t_reached": self.t_last, "max_error": self.peak, "max_error_time": self.peak_time,
                "rms": self.rms, "final_error": self.last,
                "ends": [self.at_end.get(k) for k in range(len(self.ends))]}
