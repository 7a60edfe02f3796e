"""Trim-segment references (Table I): continuity, kinematics, validation."""
import math

import numpy as np
import pytest

from gsfmu.reference import Segment, SegmentReference, course_offset, course_offsets, table_i_segments
from gsfmu.trim import Eta


@pytest.fixture(scope="module")
def s_ref(vehicle):
    return SegmentReference(course_offsets(table_i_segments(), vehicle), p0=(0.0, 0.0, 30.0), course0=0.2)


def test_position_and_course_are_continuous_at_the_joints(s_ref):
    for k in range(1, len(s_ref.segments)):
        t = s_ref.segments[k].t_start
        before, after = s_ref(t - 1e-7), s_ref(t)
        assert np.linalg.norm(after.p - before.p) < 1e-6           # |p_dot| 1e-7 s ~ 2e-7 m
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


@pytest.mark.parametrize("segs,needle", [
    ([], "at least one"),
    ([Segment(0.0, Eta(2, 0, 0)), Segment(0.0, Eta(2, 0.05, 0))], "not after"),
    ([Segment(10.0, Eta(2, 0, 0)), Segment(5.0, Eta(2, 0, 0))], "not after"),
    ([Segment(float("nan"), Eta(2, 0, 0))], "finite"),
    ([Segment(0.0, Eta(2, 0, 0), float("inf"))], "finite"),
])
def test_invalid_segment_tables(segs, needle):
    with pytest.raises(ValueError, match=needle):
        SegmentReference(segs)
