"""Figures of merit of a co-simulation, from the recorder's named columns.

One definition for ``gsfmu run`` (:func:`gsfmu.cosim.run.summarize`), campaigns
(:func:`gsfmu.campaign.summarize`), the interop checks and the benchmarks: the position
error |p - p_R| (NED, m) at every communication point, its value at each segment end, its
RMS over time.  Columns are named ``"slave.variable"`` (``"plant.p.x"``), as the
:class:`gsfmu.master.Recorder` records them.
"""
from __future__ import annotations

import numpy as np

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
    for t_end in [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]:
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
