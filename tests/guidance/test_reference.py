"""Trim-segment references (Table I): continuity, kinematics, validation."""
import itertools
import math

import numpy as np
import pytest

from gsfmu.guidance.reference import (
    Segment,
    SegmentReference,
    course_offset,
    course_offsets,
    switch_tolerance,
    table_i_segments,
)
from gsfmu.model.trim import Eta


@pytest.fixture(scope="module")
def s_ref(vehicle):
    return SegmentReference(course_offsets(table_i_segments(), vehicle), p0=(0.0, 0.0, 30.0), course0=0.2)


def _before_the_switch(t_k: float) -> float:
    """A time just before the switch at t_k, outside its tolerance band."""
    return t_k - 2 * switch_tolerance(t_k)


def test_position_and_course_are_continuous_at_the_joints(s_ref):
    for k in range(1, len(s_ref.segments)):
        t = s_ref.segments[k].t_start
        before, after = s_ref(_before_the_switch(t)), s_ref(t)
        assert s_ref.index(_before_the_switch(t)) == k - 1
        assert np.linalg.norm(after.p - before.p) < 1e-6           # |p_dot| 2 tol <= 2 m/s 3.2e-7 s
        c_before = math.atan2(before.p_dot[1], before.p_dot[0])
        c_after = math.atan2(after.p_dot[1], after.p_dot[0])
        assert abs(c_after - c_before) < 1e-7
        # The heading jumps exactly by the change of the trims' course offset.
        segs = s_ref.segments
        jump = (after.psi - before.psi) - (segs[k - 1].course_offset - segs[k].course_offset)
        assert abs(jump) < 1e-7


@pytest.mark.parametrize("key", [(2.0, 4.6, 19.5), (2.0, -4.6, 0.0), (2.0, 0.0, 19.5)])
def test_segment_reference_is_the_trim_helix(table_i_trims, key):
    """Two independent constructions of eq. 27: the kinematic reference and Trim.helix."""
    tr = table_i_trims[key]
    off = course_offset(tr)
    ref = SegmentReference([Segment(0.0, tr.eta, off)], p0=(1.0, 2.0, 3.0), course0=0.4 + off)
    for t in (0.0, 7.0, 33.3, 90.0):
        p_C, lam_C = tr.helix(t, p0=(1.0, 2.0, 3.0), psi0=0.4)
        r = ref(t)
        np.testing.assert_allclose(r.p, p_C, atol=1e-10)
        assert r.psi == pytest.approx(float(lam_C[2]), abs=1e-12)


# The paper's Table I: segment start (s), yaw rate (deg/s), gamma (deg); V = 2 m/s throughout.
PAPER_TABLE_I = ((0.0, 0.0, 0.0), (40.0, 4.6, 0.0), (60.0, 4.6, 19.5), (80.0, 0.0, 19.5), (120.0, -4.6, 19.5),
                 (140.0, -4.6, 0.0), (160.0, 0.0, 0.0))


def _table_i_by_hand(t, offsets, p0, course0):
    """(p_R, psi_R, psi_dot_R, p_dot_R, I_R) of Table I at t from the helix formulas, segment
    by segment: course chi = chi_k + psi_dot_k tau, horizontal position p_k + V cos(gamma) /
    psi_dot_k [sin(chi) - sin(chi_k), cos(chi_k) - cos(chi)] (a straight line for psi_dot_k
    = 0), depth z_k - V sin(gamma) tau; psi_R = chi - course offset."""
    p, chi = np.array(p0, float), course0
    rows = [(t0, 2.0, math.radians(yr), math.radians(g)) for t0, yr, g in PAPER_TABLE_I]
    for k, (t_k, V, yr, g) in enumerate(rows):
        t_next = rows[k + 1][0] if k + 1 < len(rows) else math.inf
        tau = min(t, t_next) - t_k
        chi1 = chi + yr * tau
        if yr == 0.0:
            dxy = V * math.cos(g) * tau * np.array([math.cos(chi), math.sin(chi)])
        else:
            dxy = V * math.cos(g) / yr * np.array([math.sin(chi1) - math.sin(chi), math.cos(chi) - math.cos(chi1)])
        p = p + np.array([dxy[0], dxy[1], -V * math.sin(g) * tau])
        if t < t_next:
            v = V * np.array([math.cos(g) * math.cos(chi1), math.cos(g) * math.sin(chi1), -math.sin(g)])
            return p, chi1 - offsets[k], yr, v, chi1 - course0
        chi = chi1


def test_table_i_reference_is_the_chain_of_helices_written_out():
    """Table I with made-up course offsets (the reference is pure kinematics), p0 and course0:
    p_R, psi_R, psi_dot_R, p_dot_R and the yaw integral against the formulas above, in every
    segment, 0.25 s after each switch and just before the next; 1e-10 m / 1e-12 rad (closed
    forms, coordinates up to 200 m)."""
    offsets = [0.0, -0.011, -0.023, 0.004, 0.019, 0.012, 0.0]
    segs = [Segment(s.t_start, s.eta, off) for s, off in zip(table_i_segments(), offsets)]
    ref = SegmentReference(segs, p0=(5.0, -3.0, 30.0), course0=0.2)
    times = [0.0, 17.0] + [t0 + dt for t0, *_ in PAPER_TABLE_I[1:] for dt in (0.25, 9.5, 19.99)] + [199.0, 230.0]
    for t in times:
        p, psi, yaw_rate, p_dot, yaw_integral = _table_i_by_hand(t, offsets, (5.0, -3.0, 30.0), 0.2)
        r = ref(t)
        np.testing.assert_allclose(r.p, p, rtol=0, atol=1e-10, err_msg=f"t = {t}")
        np.testing.assert_allclose(r.p_dot, p_dot, rtol=0, atol=1e-12, err_msg=f"t = {t}")
        assert (r.psi, r.yaw_rate, r.yaw_integral) == pytest.approx((psi, yaw_rate, yaw_integral), abs=1e-12), t


def test_reference_velocity_is_the_derivative_of_the_position(s_ref):
    for t in (10.0, 50.0, 70.0, 100.0, 130.0, 150.0, 190.0):
        h = 1e-4
        num = (s_ref(t + h).p - s_ref(t - h).p) / (2 * h)
        np.testing.assert_allclose(num, s_ref(t).p_dot, atol=1e-8)
        assert np.linalg.norm(s_ref(t).p_dot) == pytest.approx(2.0, rel=1e-12)
        r = s_ref(t)
        assert -r.p_dot[2] == pytest.approx(2.0 * math.sin(r.eta[2]), abs=1e-12)    # climb rate V sin(gamma)


def test_s_manoeuvre_geometry(s_ref):
    # Two half turns of opposite sign: the course returns to its start; semicircles of
    # radius V / psi_dot; the 19.5 deg segments climb 2 sin(19.5 deg) m/s for 80 s.
    end, start = s_ref(200.0), s_ref(0.0)
    c0 = math.atan2(start.p_dot[1], start.p_dot[0])
    c1 = math.atan2(end.p_dot[1], end.p_dot[0])
    assert abs(c1 - c0) < 1e-9
    climb = start.p[2] - end.p[2]
    assert climb == pytest.approx(80.0 * 2.0 * math.sin(math.radians(19.5)), rel=1e-12)
    assert [s_ref.index(t) for t in (0, 39.9, 40, 79.99, 80, 199)] == [0, 0, 1, 2, 3, 6]


def _circumradius(a, b, c) -> float:
    """Radius of the circle through three points of the horizontal plane."""
    a, b, c = (np.asarray(q[:2], dtype=float) for q in (a, b, c))
    ab, bc, ca = np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c)
    cross = (b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0]
    return ab * bc * ca / (2.0 * abs(cross))


def test_table_i_geometry_not_the_papers_text(s_ref):
    """The project follows Table I where the paper's text disagrees with it (README and
    docs/design.md, "The S-manoeuvre"): the turns have radius V cos(gamma) / psi_dot =
    24.9 m level and 23.5 m climbing (the text: 48 m), each turn (two 20 s segments at
    4.6 deg/s) is 184 deg, not a semicircle, so the middle leg is tilted 4 deg from the
    first, and the climb is 19.5 deg over 80 s, 53.4 m (the text: a slope of -10 deg)."""
    rate = math.radians(4.6)
    level = _circumradius(*(s_ref(t).p for t in (41.0, 50.0, 59.0)))
    climbing = _circumradius(*(s_ref(t).p for t in (61.0, 70.0, 79.0)))
    assert level == pytest.approx(2.0 / rate, rel=1e-9) and round(level, 1) == 24.9
    assert climbing == pytest.approx(2.0 * math.cos(math.radians(19.5)) / rate, rel=1e-9)
    assert round(climbing, 1) == 23.5

    def course(t):
        v = s_ref(t).p_dot
        return math.degrees(math.atan2(v[1], v[0]))
    turn = (course(100.0) - course(20.0)) % 360.0
    assert turn == pytest.approx(184.0, abs=1e-9)
    climb = s_ref(0.0).p[2] - s_ref(200.0).p[2]
    assert round(climb, 1) == 53.4
    slope = math.degrees(math.asin(-s_ref(100.0).p_dot[2] / 2.0))
    assert slope == pytest.approx(19.5, abs=1e-9)


def test_a_time_a_few_ulps_below_a_switch_selects_the_new_segment(s_ref):
    """A master's clock that reads a few ulps (or, after thousands of fixed steps, a few
    hundred: ecos's 59.99999999999663 s) below a switch time gets the new segment, with its
    eta; a time below the tolerance band gets the old one."""
    segs = s_ref.segments
    for k in range(1, len(segs)):
        t_k = segs[k].t_start
        few_ulps_below = t_k - 4 * math.ulp(t_k)
        assert s_ref.index(few_ulps_below) == k
        assert s_ref(few_ulps_below).eta == (segs[k].eta.speed, segs[k].eta.yaw_rate, segs[k].eta.gamma)
        assert s_ref.index(_before_the_switch(t_k)) == k - 1
    assert s_ref.index(59.99999999999663) == 2
    # The band stays far narrower than a communication step (1e-4 of 10 ms at the last switch).
    assert switch_tolerance(segs[-1].t_start) <= 1e-4 * 0.01


@pytest.mark.parametrize("which", ["steps", "ramped"])
def test_reference_is_continuous_across_the_switch_tolerance_band(s_ref, ramped, which):
    """The path does not depend on the switch tolerance: across the band [t_k - tol, t_k]
    p_R moves with the path's velocity, to first order (remainder |p_ddot| tol^2 / 2 < 1e-14
    m, plus round-off of coordinates ~100 m), and so does the course; inside it eta_R is
    its value at t_k; where the band starts, psi_R steps by the course offsets' change as
    it would at t_k (steps), or not at all (ramps)."""
    ref = s_ref if which == "steps" else ramped
    segs = ref.segments
    for k in range(1, len(segs)):
        t_k = segs[k].t_start
        tol = switch_tolerance(t_k)
        band_start, d = t_k - tol, 1e-3 * tol
        old, new, at = ref(band_start - d), ref(band_start), ref(t_k)
        assert ref.index(band_start - d) == k - 1 and ref.index(band_start) == k
        for t in np.linspace(band_start, t_k, 5):
            r = ref(t)
            np.testing.assert_allclose(r.p, old.p + old.p_dot * (t - band_start + d), rtol=0, atol=1e-12)
            assert r.eta == at.eta
        np.testing.assert_allclose(at.p, old.p + old.p_dot * (t_k - band_start + d), rtol=0, atol=1e-12)
        chi = [math.atan2(r.p_dot[1], r.p_dot[0]) for r in (old, new)]
        assert chi[1] - chi[0] == pytest.approx(old.eta[1] * d, abs=1e-12)
        jump = segs[k - 1].course_offset - segs[k].course_offset if which == "steps" else 0.0
        assert new.psi - old.psi == pytest.approx(jump + old.yaw_rate * d, abs=1e-12)


@pytest.mark.parametrize("segs,needle", [
    ([], "at least one"),
    ([Segment(0.0, Eta(2, 0, 0)), Segment(0.0, Eta(2, 0.05, 0))], "not after"),
    ([Segment(10.0, Eta(2, 0, 0)), Segment(5.0, Eta(2, 0, 0))], "not after"),
    ([Segment(10.0, Eta(2, 0, 0)), Segment(10.0 + 5e-9, Eta(2, 0.05, 0))], "switch tolerance"),
    ([Segment(float("nan"), Eta(2, 0, 0))], "finite"),
    ([Segment(0.0, Eta(2, 0, 0), float("inf"))], "finite"),
])
def test_invalid_segment_tables(segs, needle):
    with pytest.raises(ValueError, match=needle):
        SegmentReference(segs)


# --------------------------------------------------------------------------- ramped joints

RAMP = 6.0


@pytest.fixture(scope="module")
def ramped(s_ref):
    return SegmentReference(s_ref.segments, p0=(0.0, 0.0, 30.0), course0=0.2, transition=RAMP)


def _ramp_kinematics(a, b, T, chi0):
    """Course, speed and flight-path angle tau s into the ramp from segment a to b, written from
    the definition (linear ramps of eta; course = integral of the yaw rate), for complex tau too."""
    ea, eb = a.eta, b.eta
    return lambda tau: (chi0 + ea.yaw_rate * tau + (eb.yaw_rate - ea.yaw_rate) * tau ** 2 / (2 * T),
                        ea.speed + (eb.speed - ea.speed) * tau / T, ea.gamma + (eb.gamma - ea.gamma) * tau / T)


def _velocity(kin, tau):
    chi, V, g = kin(tau)
    return np.array([V * np.cos(g) * np.cos(chi), V * np.cos(g) * np.sin(chi), -V * np.sin(g)])


def _gauss_legendre_bound(kin, tau, n, rho=3.0):
    """Error bound of the n-point Gauss-Legendre rule on [0, tau] for the velocity, which is
    entire in tau: |I - I_n| <= (tau / 2) 64 M / (15 (rho^2 - 1) rho^(2n)) with M the max
    modulus on the Bernstein ellipse E_rho (Trefethen 2008, Thm 4.5), sampled on its
    boundary with a 10 % margin."""
    z = 0.5 * (rho * np.exp(1j * np.linspace(0, 2 * np.pi, 4001)) + np.exp(-1j * np.linspace(0, 2 * np.pi, 4001))
               / rho)
    M = 1.1 * np.max(np.abs(_velocity(kin, 0.5 * tau * (1 + z))))
    return 0.5 * tau * 64 * M / (15 * (rho ** 2 - 1) * rho ** (2 * n))


def test_ramped_position_is_the_integral_of_its_velocity(ramped):
    """Inside each ramp, p_R(t_k + tau) - p_R(t_k) against an adaptive quadrature of the
    velocity written from the definition; the tolerance is the Gauss-Legendre error bound
    (~1e-15 m here) plus round-off of coordinates ~100 m."""
    from scipy.integrate import quad

    from gsfmu.guidance.reference import GAUSS_NODES
    segs = ramped.segments
    for k in range(1, len(segs)):
        t_k = segs[k].t_start
        chi0 = math.atan2(ramped(t_k).p_dot[1], ramped(t_k).p_dot[0])
        kin = _ramp_kinematics(segs[k - 1], segs[k], RAMP, chi0)
        for tau in (0.7, RAMP / 2, RAMP - 1e-9):
            exact = [quad(lambda s, kin=kin, c=c: _velocity(kin, s)[c], 0.0, tau, epsabs=1e-13, epsrel=1e-13)[0] for c in range(3)]
            tol = _gauss_legendre_bound(kin, tau, GAUSS_NODES) + 1e-12
            assert tol < 2e-12
            np.testing.assert_allclose(ramped(t_k + tau).p - ramped(t_k).p, exact, rtol=0, atol=tol)
            # The course is the closed-form integral of the yaw rate (eta_R[1]).
            r = ramped(t_k + tau)
            assert math.atan2(r.p_dot[1], r.p_dot[0]) == pytest.approx(math.remainder(kin(tau)[0], 2 * math.pi),
                                                                       abs=1e-12)
    # And over the whole manoeuvre, piecewise over the joints and the ramp ends.
    knots = sorted({0.0, 200.0} | {s.t_start for s in segs[1:]} | {s.t_start + RAMP for s in segs[1:]})
    total = sum(np.array([quad(lambda t, c=c: ramped(t).p_dot[c], a, b, epsabs=1e-13, epsrel=1e-13, limit=200)[0]
                          for c in range(3)]) for a, b in itertools.pairwise(knots))
    np.testing.assert_allclose(ramped(200.0).p - ramped(0.0).p, total, rtol=0, atol=1e-10)


def test_ramped_reference_is_continuous_and_its_rates_are_derivatives(ramped):
    segs = ramped.segments
    # Joints (from just before their switch tolerance band) and ramp ends: first-order
    # continuity, the remainder is O(a d^2) ~ 1e-14 m plus round-off of coordinates ~100 m.
    joints = [(s.t_start, _before_the_switch(s.t_start)) for s in segs[1:]]
    for t, t0 in joints + [(s.t_start + RAMP, s.t_start + RAMP - 1e-9) for s in segs[1:]]:
        before, after, d = ramped(t0), ramped(t), t - t0
        assert np.linalg.norm(after.p - before.p - before.p_dot * d) < 1e-12
        # |p_ddot| = V sqrt((yaw rate cos gamma)^2 + gamma_dot^2) <= 2 sqrt(0.080^2 + 0.057^2) = 0.197 m/s^2
        assert np.linalg.norm(after.p_dot - before.p_dot) < 0.25 * d
        assert abs(after.psi - before.psi - before.yaw_rate * d) < 1e-12  # no heading jump, unlike steps
        assert np.allclose(after.eta, before.eta, rtol=0, atol=1e-8)     # eta ramps, no step
    h = 1e-5
    for k in range(1, len(segs)):
        for tau in (0.5, 3.0, 5.5):
            t = segs[k].t_start + tau
            r = ramped(t)
            np.testing.assert_allclose((ramped(t + h).p - ramped(t - h).p) / (2 * h), r.p_dot, atol=1e-9)
            # psi_dot_R is the derivative of psi_R (the course rate minus the offset's rate).
            assert (ramped(t + h).psi - ramped(t - h).psi) / (2 * h) == pytest.approx(r.yaw_rate, abs=1e-9)
            chi = [math.atan2(ramped(s).p_dot[1], ramped(s).p_dot[0]) for s in (t - h, t + h)]
            assert (chi[1] - chi[0]) / (2 * h) == pytest.approx(r.eta[1], abs=1e-9)


def test_ramped_reference_equals_the_segment_helices_away_from_the_ramps(s_ref, ramped):
    # Before the first joint: the pure reference itself.
    for t in (-5.0, 0.0, 20.0, 39.999):
        a, b = s_ref(t), ramped(t)
        assert np.array_equal(b.p, a.p) and (b.psi, b.yaw_rate, b.eta) == (a.psi, a.yaw_rate, a.eta)
    # After each ramp: segment k's helix, started where the ramp ends.
    segs = ramped.segments
    for k in range(1, len(segs)):
        t1 = segs[k].t_start + RAMP
        r1 = ramped(t1)
        course1 = math.atan2(r1.p_dot[1], r1.p_dot[0])
        helix = SegmentReference([Segment(t1, segs[k].eta, segs[k].course_offset)], p0=r1.p, course0=course1)
        t_end = segs[k + 1].t_start if k + 1 < len(segs) else 200.0
        for t in np.linspace(t1, t_end - 1e-6, 5):
            a, b = helix(t), ramped(t)
            np.testing.assert_allclose(b.p, a.p, rtol=0, atol=1e-9)
            assert b.yaw_rate == a.yaw_rate and b.eta == a.eta
            assert math.remainder(b.psi - a.psi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_zero_transition_is_the_step_reference(s_ref):
    steps = SegmentReference(s_ref.segments, p0=(0.0, 0.0, 30.0), course0=0.2, transition=0.0)
    for t in (0.0, 40.0, 45.0, 60.0, 139.0, 200.0):
        a, b = s_ref(t), steps(t)
        assert np.array_equal(a.p, b.p) and (a.psi, a.yaw_rate, a.eta) == (b.psi, b.yaw_rate, b.eta)


@pytest.mark.parametrize("T,needle", [(-1.0, ">= 0"), (float("nan"), ">= 0"), (20.5, "longer than segment 1")])
def test_invalid_transitions(s_ref, T, needle):
    with pytest.raises(ValueError, match=needle):
        SegmentReference(s_ref.segments, transition=T)


@pytest.mark.parametrize("which", ["steps", "ramped"])
def test_yaw_integral_is_the_integral_of_the_yaw_rate(s_ref, ramped, which):
    """ref.yaw_integral = int_0^t psi_dot_R (the discrete law's increment of it is exact):
    against scipy quad over the piecewise-smooth yaw rate (breaks at the joints and ramp
    ends), to quad's tolerance; psi_R's jumps at stepped joints are not part of it."""
    from scipy.integrate import quad
    ref = s_ref if which == "steps" else ramped
    starts = [s.t_start for s in ref.segments[1:]]
    knots = sorted(set(starts) | ({t + RAMP for t in starts} if which == "ramped" else set()))
    for t in (10.0, 43.0, 61.5, 100.0, 125.0, 150.0, 199.0):
        pts = [0.0] + [k for k in knots if k < t] + [t]
        total = sum(quad(lambda s: ref(s).yaw_rate, a, b, epsabs=1e-12, epsrel=1e-12)[0]
                    for a, b in zip(pts[:-1], pts[1:]))
        assert ref(t).yaw_integral - ref(0.0).yaw_integral == pytest.approx(total, abs=1e-10)


# ----------------------------------------------------------------------------- long tables
def _long_table(n: int, seed: int, min_duration: float) -> list[Segment]:
    """n segments in the paper grid's box (V 1.5..2.5 m/s, |yaw rate| <= 4.6 deg/s, |gamma|
    <= 19.5 deg, a third of them straight), random durations of min_duration..60 s."""
    rng = np.random.default_rng(seed)
    t, segs = 0.0, []
    for k in range(n):
        r = 0.0 if k % 3 == 0 else math.radians(rng.uniform(-4.6, 4.6))
        segs.append(Segment(t, Eta(rng.uniform(1.5, 2.5), r, math.radians(rng.uniform(-19.5, 19.5))),
                            rng.uniform(-0.05, 0.05)))
        t += float(rng.uniform(min_duration, 60.0))
    return segs


def _helix_by_hand(V, r, g, chi0, tau):
    """Displacement and turn of tau s on the helix (V, r, gamma) from course chi0: x, y from
    the antiderivative (V cos g / r)[sin(chi), -cos(chi)] (a line for r = 0), z = -V sin(g) tau."""
    vh = V * math.cos(g)
    if r == 0.0:
        d = (vh * tau * math.cos(chi0), vh * tau * math.sin(chi0))
    else:
        d = (vh / r * (math.sin(chi0 + r * tau) - math.sin(chi0)), -vh / r * (math.cos(chi0 + r * tau) - math.cos(chi0)))
    return (d[0], d[1], -V * math.sin(g) * tau), r * tau


def _ramp_by_hand(a, b, T, chi0, tau):
    """Displacement and turn tau s into a linear ramp from eta a to eta b over T s: the
    velocity integrated by adaptive quadrature (scipy.integrate.quad, not the reference's
    fixed Gauss-Legendre rule)."""
    from scipy.integrate import quad
    def chi(s):
        return chi0 + a.yaw_rate * s + (b.yaw_rate - a.yaw_rate) * s * s / (2 * T)
    def V(s):
        return a.speed + (b.speed - a.speed) * s / T
    def g(s):
        return a.gamma + (b.gamma - a.gamma) * s / T
    kw = dict(epsabs=1e-13, epsrel=1e-13, limit=200)
    d = (quad(lambda s: V(s) * math.cos(g(s)) * math.cos(chi(s)), 0, tau, **kw)[0],
         quad(lambda s: V(s) * math.cos(g(s)) * math.sin(chi(s)), 0, tau, **kw)[0],
         -quad(lambda s: V(s) * math.sin(g(s)), 0, tau, **kw)[0])
    return d, chi(tau) - chi0


def _long_table_by_hand(segs, p0, course0, T, times):
    """p_R and the course at ``times`` (each inside its segment) from the formulas above, the
    segment start states summed exactly (math.fsum of the segments' displacements)."""
    starts = [s.t_start for s in segs]
    dx, dy, dz, dchi = [p0[0]], [p0[1]], [p0[2]], [course0]
    start_state = []
    for i, seg in enumerate(segs):
        p, chi = (math.fsum(dx), math.fsum(dy), math.fsum(dz)), math.fsum(dchi)
        start_state.append((p, chi))
        end = starts[i + 1] - starts[i] if i + 1 < len(segs) else None
        if end is None:
            break
        if T > 0 and i > 0:
            d, turn = _ramp_by_hand(segs[i - 1].eta, seg.eta, T, chi, T)
            d2, turn2 = _helix_by_hand(seg.eta.speed, seg.eta.yaw_rate, seg.eta.gamma, chi + turn, end - T)
            parts = [(d, turn), (d2, turn2)]
        else:
            parts = [_helix_by_hand(seg.eta.speed, seg.eta.yaw_rate, seg.eta.gamma, chi, end)]
        for d, turn in parts:
            dx.append(d[0]); dy.append(d[1]); dz.append(d[2]); dchi.append(turn)      # noqa: E702
    out = []
    for t in times:
        i = max(0, int(np.searchsorted(starts, t, side="right")) - 1)
        (x, y, z), chi = start_state[i]
        tau = t - starts[i]
        seg = segs[i]
        if T > 0 and i > 0:
            d, turn = _ramp_by_hand(segs[i - 1].eta, seg.eta, T, chi, min(tau, T))
            if tau > T:
                d2, turn2 = _helix_by_hand(seg.eta.speed, seg.eta.yaw_rate, seg.eta.gamma, chi + turn, tau - T)
                d, turn = tuple(map(math.fsum, zip(d, d2))), turn + turn2
        else:
            d, turn = _helix_by_hand(seg.eta.speed, seg.eta.yaw_rate, seg.eta.gamma, chi, tau)
        out.append((np.array([math.fsum((x, d[0])), math.fsum((y, d[1])), math.fsum((z, d[2]))]), chi + turn))
    return out


@pytest.mark.parametrize("T", [0.0, 3.0], ids=["steps", "ramps"])
def test_a_1000_segment_reference_is_the_chain_of_helices_to_a_micrometre(T):
    """After 1,000 segments (about 9 h, 18 km of path) the reference's position is the
    independent evaluation's within 1e-6 m and its course within 1e-9 rad, just before each
    of the last segments' ends, at random times and on the last segment; with ramped joints
    too.  The bound: the reference's start states are compensated sums, so they carry about
    one rounding (ulp(2e4 m) = 4e-12 m) plus each segment's own formula error, not a
    rounding per joint."""
    segs = _long_table(1000, seed=20, min_duration=5.0)
    p0, course0 = (100.0, -50.0, 30.0), 0.3
    ref = SegmentReference(segs, p0=p0, course0=course0, transition=T)
    starts = [s.t_start for s in segs]
    rng = np.random.default_rng(1)
    times = sorted(rng.uniform(0.0, starts[-1] + 100.0, 60)) + [starts[k] - 1e-3 for k in range(960, 1000)]
    times += [starts[-1] + 100.0]
    expected = _long_table_by_hand(segs, p0, course0, T, times)
    worst_p = worst_chi = worst_int = 0.0
    for t, (p, chi) in zip(times, expected):
        r = ref(t)
        worst_p = max(worst_p, float(np.linalg.norm(r.p - p)))
        worst_chi = max(worst_chi, abs(math.atan2(r.p_dot[1], r.p_dot[0]) - math.atan2(math.sin(chi), math.cos(chi))))
        # The yaw integral is the course turned since the start, less (with ramps) the
        # course offset's change; checked outside the ramps, where the offset is segment k's.
        k = ref.index(t)
        if T == 0.0 or k == 0 or t - starts[k] >= T:
            drift = segs[k].course_offset - segs[0].course_offset if T > 0 else 0.0
            worst_int = max(worst_int, abs(r.yaw_integral - (chi - course0 - drift)))
    assert ref(starts[-1]).p.shape == (3,) and np.linalg.norm(expected[-1][0] - np.asarray(p0)) > 1e3
    assert worst_p < 1e-6, worst_p
    assert worst_chi < 1e-9, worst_chi
    assert worst_int < 1e-9, worst_int
    print(f"worst |p - p_hand| {worst_p:.2e} m, course {worst_chi:.2e} rad, yaw integral {worst_int:.2e} rad")
