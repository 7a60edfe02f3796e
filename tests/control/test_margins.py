"""Margins at the plant input (gsfmu.control.margins): a loop whose margins are known in
closed form, Kalman's return-difference inequality for LQR, and the H-infinity norms against
a dense frequency sweep of the designed AUV loop."""
import math

import numpy as np
import pytest
import scipy.linalg

from gsfmu.control.margins import disk_gain_phase, input_margins, sensitivity
from gsfmu.control.plant import augmented_plant
from gsfmu.control.spec import DesignSpec


def _sweep(A, B, C, D, omega):
    """max over omega of sigma_max(C (j omega I - A)^-1 B + D)."""
    n = A.shape[0]
    return max(np.linalg.norm(C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D, 2) for w in omega)


def test_first_order_loop_has_its_closed_form_margins():
    # x' = a x + b u, u = k x: S = (s - a)/(s - a_cl), |S - 1/2| peaks at max(1/2, |a_cl - 2a| / (2|a_cl|)).
    a, b, k = 1.0, 1.0, -3.0
    a_cl = a + b * k
    alpha = 1.0 / max(0.5, abs(a_cl - 2 * a) / (2 * abs(a_cl)))
    m = input_margins([[a]], [[b]], [[k]])
    assert m["disk_margin"] == pytest.approx(alpha, rel=1e-6)
    assert m["loops"][0]["disk_margin"] == pytest.approx(alpha, rel=1e-6)
    # |S| = sqrt(w^2 + a^2) / sqrt(w^2 + a_cl^2) peaks at w = 0 (|a| < |a_cl|) or w -> inf.
    assert m["sigma_min_return_difference"] == pytest.approx(1.0 / max(1.0, abs(a) / abs(a_cl)), rel=1e-6)
    # alpha = 1 guarantees gains in [1/3, 3]; the true lower limit of L = 3/(s - 1) is 1/3.
    low, high, phase = disk_gain_phase(alpha)
    assert (low, high) == pytest.approx((1 / 3, 3.0), rel=1e-6)
    assert phase == pytest.approx(math.degrees(2 * math.atan(0.5)), rel=1e-9)


def test_lqr_meets_kalmans_return_difference_inequality():
    """For u = K x from LQR with R = I, (I + L)^H (I + L) >= I at every frequency."""
    rng = np.random.default_rng(3)
    A, B = rng.normal(size=(6, 6)), rng.normal(size=(6, 3))
    P = scipy.linalg.solve_continuous_are(A, B, np.eye(6), np.eye(3))
    K = -B.T @ P
    m = input_margins(A, B, K)
    assert m["sigma_min_return_difference"] >= 1 - 1e-6
    # ||S|| <= 1 bounds every |S_ii| <= 1, so |S_ii - 1/2| <= 3/2 and each loop's disk margin >= 2/3.
    assert all(loop["disk_margin"] >= 2 / 3 - 1e-9 for loop in m["loops"])


def test_an_unstable_loop_has_no_margins():
    with pytest.raises(ValueError, match="not stable"):
        input_margins([[1.0]], [[1.0]], [[-0.5]])


def test_the_designed_loop_matches_a_frequency_sweep(paper_points):
    """sigma_min(I + L) and the disk margin of a designed point, by AB13DD and by a dense sweep."""
    _, lin, K = paper_points[(2.0, 0.0, 0.0)]
    A, B = augmented_plant(lin)
    scale = DesignSpec().input_scale
    m = input_margins(A, B, K, scale)
    D = np.diag(scale)
    A_cl, Bs, Cs, Ds = sensitivity(A, B @ D, np.linalg.solve(D, K))
    omega = np.concatenate([[0.0], np.logspace(-3, 3, 3000)])
    s_peak = _sweep(A_cl, Bs, Cs, Ds, omega)
    d_peak = _sweep(A_cl, Bs, Cs, 0.5 * Ds, omega)
    # The sweep samples the supremum from below; 3000 points a decade apart by 0.2 % find it
    # to a fraction of a per cent on these well-damped loops.
    assert 1.0 / s_peak >= m["sigma_min_return_difference"] * (1 - 1e-9)
    assert 1.0 / s_peak == pytest.approx(m["sigma_min_return_difference"], rel=5e-3)
    assert 1.0 / d_peak == pytest.approx(m["disk_margin"], rel=5e-3)
    for i, loop in enumerate(m["loops"]):
        peak = _sweep(A_cl, Bs[:, [i]], Cs[[i], :], np.array([[0.5]]), omega)
        assert 1.0 / peak == pytest.approx(loop["disk_margin"], rel=5e-3)
    # The coupled margin is a lower bound of every loop-at-a-time margin.
    assert m["disk_margin"] <= min(loop["disk_margin"] for loop in m["loops"]) * (1 + 1e-9)


def test_only_the_multi_loop_margins_depend_on_the_input_units(paper_points):
    """D^-1 L D has the diagonal of L: the loop-at-a-time margins are the same in rad/rpm
    and in the design's normalised units; the coupled ones are not."""
    _, lin, K = paper_points[(2.0, 4.6, 19.5)]
    A, B = augmented_plant(lin)
    raw, scaled = input_margins(A, B, K), input_margins(A, B, K, DesignSpec().input_scale)
    for a, b in zip(raw["loops"], scaled["loops"]):
        assert a["disk_margin"] == pytest.approx(b["disk_margin"], rel=1e-6)
    # rpm against rad: the propeller row of K is ~1e4 larger in raw units, the coupling dominates.
    assert raw["sigma_min_return_difference"] < 0.1 * scaled["sigma_min_return_difference"]
