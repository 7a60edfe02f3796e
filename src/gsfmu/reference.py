"""Reference trajectories made of trim segments (paper section 8, Table I).

Each segment k starts at t_k and follows the helix of its eta_k (eq. 27).  The path is
continuous in position and in **course** (the direction of the horizontal velocity) at
the joints.  The commanded heading is the trim heading of the segment,
psi_R = course + psi_v with psi_v the trim's offset between body heading and course
(eq. 27); it jumps by the change of psi_v where the sideslip of the trim changes, which
enters the controller only through its roll-error integrator (see docs/design.md).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .controller import Reference
from .kinematics import rotation
from .trim import Eta, Trim, trim_eta
from .vehicle import Vehicle


@dataclass(frozen=True)
class Segment:
    """A trim segment starting at ``t_start`` (s) with parameter ``eta`` (SI)."""
    t_start: float
    eta: Eta


def course_offset(trim: Trim) -> float:
    """atan2 of the horizontal velocity in the heading frame: course = heading + offset."""
    a, b, _ = rotation([trim.phi, trim.theta, 0.0]) @ trim.v
    return math.atan2(b, a)


class SegmentReference:
    """p_R(t), psi_R(t), psi_dot_R(t), eta_R(t) of a segment table; callable as ref(t).

    ``p0`` is the position and ``course0`` the course (rad, NED) at the first segment's
    start.  Before the first segment's start the first segment is extended backwards.
    Trims are solved for every segment (``vehicle`` defaults to the nominal plant) unless
    ``trims`` are given.
    """

    def __init__(self, segments, p0=(0.0, 0.0, 0.0), course0: float = 0.0, vehicle: Vehicle | None = None,
                 trims=None):
        segments = list(segments)
        if not segments:
            raise ValueError("reference: at least one segment is needed")
        starts = [float(s.t_start) for s in segments]
        if not all(math.isfinite(t) for t in starts):
            raise ValueError(f"reference: segment start times must be finite, got {starts}")
        for i in range(1, len(starts)):
            if starts[i] <= starts[i - 1]:
                raise ValueError(f"reference: segment {i} starts at {starts[i]} s, not after segment {i - 1} "
                                 f"({starts[i - 1]} s)")
        vehicle = vehicle or Vehicle()
        self.segments = segments
        self.trims = list(trims) if trims is not None else [trim_eta(s.eta, vehicle) for s in segments]
        self._starts = starts
        self._p0, self._psi0 = [], []
        p, course = np.asarray(p0, float), float(course0)
        for i, (seg, tr) in enumerate(zip(segments, self.trims)):
            psi0 = course - course_offset(tr)
            self._p0.append(p)
            self._psi0.append(psi0)
            if i + 1 < len(segments):
                T = starts[i + 1] - starts[i]
                p, lam = tr.helix(T, p0=p, psi0=psi0)
                course = float(lam[2]) + course_offset(tr)

    def index(self, t: float) -> int:
        """The active segment at time t."""
        return max(0, bisect.bisect_right(self._starts, t) - 1)

    def __call__(self, t: float) -> Reference:
        i = self.index(t)
        tr = self.trims[i]
        p, lam = tr.helix(t - self._starts[i], p0=self._p0[i], psi0=self._psi0[i])
        e = tr.eta
        return Reference(p=p, psi=float(lam[2]), yaw_rate=e.yaw_rate, p_dot=rotation(lam) @ tr.v,
                         eta=(e.speed, e.yaw_rate, e.gamma))


# Table I of the paper: start time (s), V (m/s), yaw rate (deg/s), gamma (deg).
TABLE_I = ((0.0, 2.0, 0.0, 0.0), (40.0, 2.0, 4.6, 0.0), (60.0, 2.0, 4.6, 19.5), (80.0, 2.0, 0.0, 19.5),
           (120.0, 2.0, -4.6, 19.5), (140.0, 2.0, -4.6, 0.0), (160.0, 2.0, 0.0, 0.0))


def table_i_segments() -> list[Segment]:
    return [Segment(t, Eta.from_paper_units(V, yr, g)) for t, V, yr, g in TABLE_I]
