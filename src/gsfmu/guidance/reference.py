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
import re
from dataclasses import dataclass

import numpy as np

from gsfmu.control.controller import Reference
from gsfmu.model.kinematics import rotation
from gsfmu.model.trim import Eta


@dataclass(frozen=True)
class Segment:
    """A segment starting at ``t_start`` (s) with parameter ``eta`` (SI) and the trim's
    ``course_offset`` (rad, course = heading + offset; 0 for a straight segment).

    Attributes
    ----------
    t_start : float
        Segment start, s.
    eta : Eta
        [V (m/s), yaw rate (rad/s), gamma (rad)].
    course_offset : float
        Course minus heading of the segment's trim, rad.
    """
    t_start: float
    eta: Eta
    course_offset: float = 0.0


def course_offset(trim) -> float:
    """atan2 of the trim's horizontal velocity in the heading frame: course = heading + offset.

    Parameters
    ----------
    trim : Trim
        A helix trim.

    Returns
    -------
    float
        The offset, rad.
    """
    a, b, _ = rotation([trim.phi, trim.theta, 0.0]) @ trim.v
    return math.atan2(b, a)


def course_offsets(segments, vehicle=None) -> list[Segment]:
    """The segments with the course offsets of their trims (solves one trim per segment).

    Parameters
    ----------
    segments : iterable of Segment
        The segment table.
    vehicle : Vehicle, optional
        The plant to trim (default: ``Vehicle()``).

    Returns
    -------
    list of Segment
    """
    from gsfmu.model.trim import trim_eta
    return [Segment(s.t_start, s.eta, course_offset(trim_eta(s.eta, vehicle))) for s in segments]


def _helix(eta: Eta, p0, chi0: float, t: float) -> np.ndarray:
    """Position after t seconds on the helix of eta from p0 with initial course chi0."""
    half = 0.5 * eta.yaw_rate * t
    s = t * math.sin(half) / half if half != 0.0 else t        # int_0^t of cos/sin, exact as psi_dot -> 0
    vh = eta.speed * math.cos(eta.gamma)
    return np.array([p0[0] + vh * s * math.cos(chi0 + half), p0[1] + vh * s * math.sin(chi0 + half),
                     p0[2] - eta.speed * math.sin(eta.gamma) * t])


class _Sum:
    """A compensated (Neumaier) running sum of float arrays: the sum of n terms is exact to
    about one rounding of the result, not n of them."""

    def __init__(self, x0):
        self.s = np.array(x0, float)
        self.c = np.zeros_like(self.s)

    def add(self, x) -> None:
        x = np.asarray(x, float)
        t = self.s + x
        big = np.abs(self.s) >= np.abs(x)
        self.c += np.where(big, (self.s - t) + x, (x - t) + self.s)
        self.s = t

    def value(self) -> np.ndarray:
        return self.s + self.c


SWITCH_TOLERANCE = 1e-9


def switch_tolerance(t_switch: float) -> float:
    """How far before a segment switch at ``t_switch`` (s) a time already counts as the
    switch: SWITCH_TOLERANCE x max(1 s, |t_switch|).

    Why relative, and why 1e-9: a master that advances its clock as t_(n+1) = fl(t_n + h)
    (ecos does) makes a rounding error of at most ulp(t)/2 <= eps t / 2 per step
    (eps = 2.2e-16), so after n steps its clock is off by up to n eps t_n / 2 (plus n times
    the representation error of h, 2e-19 s for 0.01 s): a *relative* error that grows with
    the step count, not a few ulps (ecos: 3.4e-12 s at 60 s after 6000 steps of 10 ms,
    about 480 ulps of 60).  1e-9 covers n <= 2e-9 / eps, about 9 million steps before the
    switch.  And 1e-9 t stays far below any step a master takes on purpose (0.2 us at
    200 s, against the 1 ms minimum of the exported ECCO file); it is also the tolerance
    within which the FMUs accept a doStep's communication point as their own time
    (:meth:`gsfmu.fmu.base.GsfmuSlave.do_step`).

    Parameters
    ----------
    t_switch : float
        Switch time, s.

    Returns
    -------
    float
        The tolerance, s.
    """
    return SWITCH_TOLERANCE * max(1.0, abs(t_switch))


GAUSS_NODES = 16                    # Gauss-Legendre points of the position integral over a transition
_GL_X, _GL_W = np.polynomial.legendre.leggauss(GAUSS_NODES)


class SegmentReference:
    """p_R(t), psi_R(t), psi_dot_R(t), eta_R(t) of a segment table; callable as ref(t).

    ``p0`` is the position and ``course0`` the course (rad, NED) at the first segment's
    start.  Before the first segment's start the first segment is extended backwards.

    ``transition`` T > 0 (s) replaces the steps at the joints by ramps: over the first T
    seconds of every segment k >= 1, speed, yaw rate, flight-path angle and course offset
    move linearly in time from segment k-1's values to segment k's; from t_k + T on, the
    segment's helix continues from where the ramp left the path.  The path is then the one
    of a vehicle that follows these kinematics: the course is the exact integral of the
    yaw rate (a quadratic in t), the position the integral of the velocity by a fixed
    16-point Gauss-Legendre rule (the velocity is entire in t; error bound 2e-15 m for
    6 s ramps and 1e-14 m for 20 s ramps between the Table I segments, see
    tests/guidance/test_reference.py), no ODE solver.  psi_dot_R is the derivative of psi_R (yaw
    rate minus the offset's rate inside a ramp); eta_R carries the ramped yaw rate.
    T = 0: the pure segment table (steps at the joints), as the paper.

    Segment switches are robust to the rounding of a master's clock: segment k is active
    from t_k - tol(t_k) on, tol(t) = :data:`SWITCH_TOLERANCE` x max(1 s, |t|) (see
    :func:`switch_tolerance`), so a master whose time reads 59.99999999999663 s where it
    means 60 s gets the new segment.  Inside that band the reference's eta_R, course offset
    (so psi_R), yaw rate and velocity are those at t_k, what a master that lands on t_k
    gets; the path (p_R and the course) does not depend on the tolerance, so it stays
    continuous.  psi_R, eta_R and p_dot_R step at t_k - tol(t_k) instead of t_k, by the
    amounts they would step at t_k (with ramps they do not step).

    Parameters
    ----------
    segments : iterable of Segment
        At least one, start times increasing.
    p0 : (3,) array_like
        NED position at the first segment's start, m.
    course0 : float
        Course at the first segment's start, rad.
    transition : float
        Ramp time T at each joint, s (0: steps).
    """

    def __init__(self, segments, p0=(0.0, 0.0, 0.0), course0: float = 0.0, transition: float = 0.0):
        segments = list(segments)
        if not segments:
            raise ValueError("reference: at least one segment is needed")
        starts = [float(s.t_start) for s in segments]
        if not all(math.isfinite(t) for t in starts + [s.course_offset for s in segments]):
            raise ValueError(f"reference: segment start times and offsets must be finite, got {starts}")
        switch_at = [t - switch_tolerance(t) for t in starts]
        for i in range(1, len(starts)):
            if switch_at[i] <= starts[i - 1]:
                raise ValueError(f"reference: segment {i} starts at {starts[i]} s, not after segment {i - 1} "
                                 f"({starts[i - 1]} s) by more than the switch tolerance "
                                 f"({switch_tolerance(starts[i]):.1g} s)")
        T = float(transition)
        if not (math.isfinite(T) and T >= 0.0):
            raise ValueError(f"reference: transition must be a finite time >= 0 s, got {transition!r}")
        for i in range(1, len(starts) - 1):
            if T > starts[i + 1] - starts[i]:
                raise ValueError(f"reference: transition {T} s is longer than segment {i} "
                                 f"({starts[i + 1] - starts[i]} s)")
        self.segments = segments
        self.transition = T
        self._starts = starts
        self._switch_at = switch_at       # where each segment becomes active (t_k less the tolerance)
        self._p0, self._chi0 = [], []       # path at the segment start
        self._pT, self._chiT = [], []       # where the segment's own helix starts (t_k + T with a ramp)
        # The start states are sums of every earlier segment's displacement and turn.  Summed
        # naively, each joint adds a rounding error of ulp(|p|) (ulp(chi)), which grows with
        # the segment count; compensated (Neumaier) sums keep every start state within an
        # ulp or two of the exact sum of the segments' own closed-form displacements,
        # whatever the count (tests/guidance/test_reference.py checks 1,000 segments against the
        # helix formulas to 1e-6 m).
        p_sum, chi_sum = _Sum(np.asarray(p0, float)), _Sum(np.array([float(course0)]))
        for i, seg in enumerate(segments):
            p, chi = p_sum.value(), float(chi_sum.value()[0])
            self._p0.append(p)
            self._chi0.append(chi)
            if self._ramped(i):
                p_sum.add(self._ramp_displacement(i, T))
                chi_sum.add(np.array([self._ramp_turn(i, T)]))
                p, chi = p_sum.value(), float(chi_sum.value()[0])
            self._pT.append(p)
            self._chiT.append(chi)
            if i + 1 < len(segments):
                dt = starts[i + 1] - starts[i] - (T if self._ramped(i) else 0.0)
                p_sum.add(_helix(seg.eta, np.zeros(3), chi, dt))
                chi_sum.add(np.array([seg.eta.yaw_rate * dt]))

    def _ramped(self, i: int) -> bool:
        return i > 0 and self.transition > 0.0

    # The shape of a transition, x = tau / T in [0, 1]: S(x), int_0^x S, dS/dx (a linear
    # ramp; benchmarks/tracking_study.py overrides it to compare smooth steps).
    @staticmethod
    def _shape(x):
        return x, 0.5 * x * x, 1.0

    def _ramp_turn(self, i: int, tau: float) -> float:
        """The course turned tau s into segment i's transition (what :meth:`_ramp` adds to
        the segment's start course)."""
        ea, eb, T = self.segments[i - 1].eta, self.segments[i].eta, self.transition
        return ea.yaw_rate * tau + (eb.yaw_rate - ea.yaw_rate) * T * self._shape(tau / T)[1]

    def _ramp_kinematics(self, i: int):
        a, b = self.segments[i - 1], self.segments[i]
        ea, eb, T = a.eta, b.eta, self.transition
        dr = eb.yaw_rate - ea.yaw_rate

        def kin(s):
            S, IS, dS = self._shape(s / T)
            return (self._chi0[i] + ea.yaw_rate * s + dr * T * IS, ea.speed + (eb.speed - ea.speed) * S,
                    ea.gamma + (eb.gamma - ea.gamma) * S, S, dS)
        return kin

    def _ramp_displacement(self, i: int, tau: float, kin=None) -> np.ndarray:
        """The path's displacement tau s into segment i's transition (Gauss-Legendre)."""
        kin = kin or self._ramp_kinematics(i)
        chi_s, V_s, g_s, _, _ = kin(0.5 * tau * (1.0 + _GL_X))
        w = 0.5 * tau * _GL_W
        vh = V_s * np.cos(g_s)
        return np.array([w @ (vh * np.cos(chi_s)), w @ (vh * np.sin(chi_s)), -(w @ (V_s * np.sin(g_s)))])

    def _ramp(self, i: int, tau: float):
        """(p, chi, V, yaw rate, gamma, course offset, its rate) tau s into segment i's transition."""
        a, b = self.segments[i - 1], self.segments[i]
        ea, eb, T = a.eta, b.eta, self.transition
        dr = eb.yaw_rate - ea.yaw_rate
        kin = self._ramp_kinematics(i)
        p = self._p0[i] + self._ramp_displacement(i, tau, kin)
        chi, V, g, S, dS = kin(tau)
        d_off = b.course_offset - a.course_offset
        return (p, float(chi), float(V), ea.yaw_rate + dr * S, float(g), a.course_offset + d_off * S,
                d_off * dS / T)

    def index(self, t: float) -> int:
        """The active segment at time t: the last k with t >= t_k - tol(t_k)."""
        return max(0, bisect.bisect_right(self._switch_at, t) - 1)

    def _on_segment(self, i: int, t: float):
        """(p, chi, V, yaw rate, gamma, course offset, its rate) at t on segment i's own
        kinematics (continued backwards for t before its start)."""
        seg = self.segments[i]
        dt = t - self._starts[i]
        if self._ramped(i) and dt < self.transition:
            return self._ramp(i, dt)
        e = seg.eta
        if self._ramped(i):
            dt -= self.transition
        return (_helix(e, self._pT[i], self._chiT[i], dt), self._chiT[i] + e.yaw_rate * dt, e.speed,
                e.yaw_rate, e.gamma, seg.course_offset, 0.0)

    def __call__(self, t: float) -> Reference:
        i = self.index(t)
        on_path = max(0, bisect.bisect_right(self._starts, t) - 1)
        if on_path == i:
            p, chi, V, r, g, off, off_rate = self._on_segment(i, t)
        else:
            # Inside segment i's switch tolerance band, before t_i: segment i is active with
            # its kinematics at t_i, but the path (p_R, course) is still the previous
            # segment's, so it stays continuous.
            V, r, g, off, off_rate = self._on_segment(i, self._starts[i])[2:]
            p, chi = self._on_segment(on_path, t)[:2]
        vh = V * math.cos(g)
        # int psi_dot_R dt from the first segment's start: the course turned, less the offset
        # change where the offset ramps (its steps are not part of psi_dot_R).
        drift = off - self.segments[0].course_offset if self.transition > 0.0 else 0.0
        return Reference(p=p, psi=chi - off, yaw_rate=r - off_rate,
                         p_dot=np.array([vh * math.cos(chi), vh * math.sin(chi), -V * math.sin(g)]),
                         eta=(V, r, g), yaw_integral=chi - self._chi0[0] - drift)


# Table I of the paper: start time (s), V (m/s), yaw rate (deg/s), gamma (deg).
TABLE_I = ((0.0, 2.0, 0.0, 0.0), (40.0, 2.0, 4.6, 0.0), (60.0, 2.0, 4.6, 19.5), (80.0, 2.0, 0.0, 19.5),
           (120.0, 2.0, -4.6, 19.5), (140.0, 2.0, -4.6, 0.0), (160.0, 2.0, 0.0, 0.0))


def table_i_segments() -> list[Segment]:
    """Table I as segments (without course offsets; see :func:`course_offsets`).

    Returns
    -------
    list of Segment
        Seven segments, SI units, course offsets 0.
    """
    return [Segment(t, Eta.from_paper_units(V, yr, g)) for t, V, yr, g in TABLE_I]


# The segment table as text: the TrajectoryReference FMU's ``segment_table`` String
# parameter (any number of segments; the inline segment[k].* parameters hold at most 16).
SEGMENT_TABLE_HEADER = "t_start_s,speed_m_s,yaw_rate_rad_s,gamma_rad,course_offset_rad"


def segment_table_text(segments) -> str:
    """The segments as CSV text: the header :data:`SEGMENT_TABLE_HEADER`, then one line per
    segment, SI, numbers as Python's shortest round-trip repr (parsing gives the same floats).

    Parameters
    ----------
    segments : sequence of Segment
        With their start times (s), eta (m/s, rad/s, rad) and course offsets (rad).

    Returns
    -------
    str
    """
    lines = [SEGMENT_TABLE_HEADER]
    for s in segments:
        lines.append(",".join(repr(float(x)) for x in (s.t_start, s.eta.speed, s.eta.yaw_rate, s.eta.gamma,
                                                       s.course_offset)))
    return "\n".join(lines) + "\n"


def parse_segment_table(text: str):
    """(segments, None) from :func:`segment_table_text`'s CSV text, or (None, error message
    naming the row and the allowed values).  Rows are separated by newlines, ``;`` or any
    white space (a tool that normalizes the newlines of an XML attribute to spaces keeps a
    valid table); the header row is optional.  Start times must be finite and increasing
    (the reference checks the spacing), speed > 0, |gamma| < pi/2, all values finite.

    Parameters
    ----------
    text : str
        The table (columns :data:`SEGMENT_TABLE_HEADER`, SI).

    Returns
    -------
    segments : list of Segment or None
    error : str or None
    """
    segs = []
    rows = [r for r in re.split(r"[\s;]+", text) if r]
    for n, line in enumerate(rows, start=1):
        if n == 1 and line == SEGMENT_TABLE_HEADER:
            continue
        fields = line.split(",")
        if len(fields) != 5:
            return None, (f"row {n}: expected 5 comma-separated numbers ({SEGMENT_TABLE_HEADER}), "
                          f"got {len(fields)} fields")
        try:
            t, V, r, g, off = (float(f) for f in fields)
        except ValueError:
            return None, f"row {n}: not a number in {line[:80]!r} (columns {SEGMENT_TABLE_HEADER})"
        if not all(math.isfinite(x) for x in (t, V, r, g, off)):
            return None, f"row {n}: values must be finite, got {line[:80]!r}"
        if not V > 0.0:
            return None, f"row {n}: speed_m_s must be > 0, got {V!r}"
        if not abs(g) < math.pi / 2:
            return None, f"row {n}: gamma_rad must satisfy |gamma| < pi/2, got {g!r}"
        if segs and not t > segs[-1].t_start:
            return None, (f"row {n}: t_start_s = {t!r} must be greater than the previous segment's "
                          f"({segs[-1].t_start!r})")
        try:
            segs.append(Segment(t, Eta(V, r, g), off))
        except ValueError as exc:
            return None, f"row {n}: {exc}"
    if not segs:
        return None, "no segments (one CSV row per segment: " + SEGMENT_TABLE_HEADER + ")"
    return segs, None
