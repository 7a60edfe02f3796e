"""Reference trajectories made of trim segments (paper section 8, Table I).

Each segment k starts at t_k and follows the helix of its eta_k = [V, psi_dot, gamma]
(eq. 26-27): the course chi (direction of the horizontal velocity) turns at psi_dot, the
speed is V and the climb rate V sin(gamma).  The path is continuous in position and in
course at the joints.  The commanded heading is the trim heading of the segment,
psi_R = chi - course_offset_k, where course_offset = atan2 of the trim's horizontal
velocity in the heading frame (the psi_v of eq. 27, with its sign); it jumps where the
trim's sideslip changes, which enters the controller only through its roll-error
integrator (docs/design.md).

The reference itself is pure kinematics (no trim solver, no scipy): the offsets come from
:func:`course_offsets`, so the TrajectoryReference FMU can be given them as parameters.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .controller import Reference
from .kinematics import rotation
from .trim import Eta


@dataclass(frozen=True)
class Segment:
    """A segment starting at ``t_start`` (s) with parameter ``eta`` (SI) and the trim's
    ``course_offset`` (rad, course = heading + offset; 0 for a straight segment)."""
    t_start: float
    eta: Eta
    course_offset: float = 0.0


def course_offset(trim) -> float:
    """atan2 of the trim's horizontal velocity in the heading frame: course = heading + offset."""
    a, b, _ = rotation([trim.phi, trim.theta, 0.0]) @ trim.v
    return math.atan2(b, a)


def course_offsets(segments, vehicle=None) -> list[Segment]:
    """The segments with the course offsets of their trims (solves one trim per segment)."""
    from .trim import trim_eta
    return [Segment(s.t_start, s.eta, course_offset(trim_eta(s.eta, vehicle))) for s in segments]


def _helix(eta: Eta, p0, chi0: float, t: float) -> np.ndarray:
    """Position after t seconds on the helix of eta from p0 with initial course chi0."""
    half = 0.5 * eta.yaw_rate * t
    s = t * math.sin(half) / half if half != 0.0 else t        # int_0^t of cos/sin, exact as psi_dot -> 0
    vh = eta.speed * math.cos(eta.gamma)
    return np.array([p0[0] + vh * s * math.cos(chi0 + half), p0[1] + vh * s * math.sin(chi0 + half),
                     p0[2] - eta.speed * math.sin(eta.gamma) * t])


class SegmentReference:
    """p_R(t), psi_R(t), psi_dot_R(t), eta_R(t) of a segment table; callable as ref(t).

    ``p0`` is the position and ``course0`` the course (rad, NED) at the first segment's
    start.  Before the first segment's start the first segment is extended backwards.
    """

    def __init__(self, segments, p0=(0.0, 0.0, 0.0), course0: float = 0.0):
        segments = list(segments)
        if not segments:
            raise ValueError("reference: at least one segment is needed")
        starts = [float(s.t_start) for s in segments]
        if not all(math.isfinite(t) for t in starts + [s.course_offset for s in segments]):
            raise ValueError(f"reference: segment start times and offsets must be finite, got {starts}")
        for i in range(1, len(starts)):
            if starts[i] <= starts[i - 1]:
                raise ValueError(f"reference: segment {i} starts at {starts[i]} s, not after segment {i - 1} "
                                 f"({starts[i - 1]} s)")
        self.segments = segments
        self._starts = starts
        self._p0, self._chi0 = [], []
        p, chi = np.asarray(p0, float), float(course0)
        for i, seg in enumerate(segments):
            self._p0.append(p)
            self._chi0.append(chi)
            if i + 1 < len(segments):
                T = starts[i + 1] - starts[i]
                p, chi = _helix(seg.eta, p, chi, T), chi + seg.eta.yaw_rate * T

    def index(self, t: float) -> int:
        """The active segment at time t."""
        return max(0, bisect.bisect_right(self._starts, t) - 1)

    def __call__(self, t: float) -> Reference:
        i = self.index(t)
        seg = self.segments[i]
        e = seg.eta
        dt = t - self._starts[i]
        chi = self._chi0[i] + e.yaw_rate * dt
        vh = e.speed * math.cos(e.gamma)
        return Reference(p=_helix(e, self._p0[i], self._chi0[i], dt), psi=chi - seg.course_offset,
                         yaw_rate=e.yaw_rate,
                         p_dot=np.array([vh * math.cos(chi), vh * math.sin(chi), -e.speed * math.sin(e.gamma)]),
                         eta=(e.speed, e.yaw_rate, e.gamma))


# Table I of the paper: start time (s), V (m/s), yaw rate (deg/s), gamma (deg).
TABLE_I = ((0.0, 2.0, 0.0, 0.0), (40.0, 2.0, 4.6, 0.0), (60.0, 2.0, 4.6, 19.5), (80.0, 2.0, 0.0, 19.5),
           (120.0, 2.0, -4.6, 19.5), (140.0, 2.0, -4.6, 0.0), (160.0, 2.0, 0.0, 0.0))


def table_i_segments() -> list[Segment]:
    """Table I as segments (without course offsets; see :func:`course_offsets`)."""
    return [Segment(t, Eta.from_paper_units(V, yr, g)) for t, V, yr, g in TABLE_I]
