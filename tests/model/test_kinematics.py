"""R, Q, S and the error transformations against independent constructions."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsfmu.model.kinematics as k

ANGLES = [(0.05, 0.1, 0.3), (-0.7, 0.4, 2.9), (1.2, -1.1, -3.0)]


def test_skew_is_cross_product():
    a, b = np.array([0.3, -1.2, 2.0]), np.array([-0.5, 0.7, 0.1])
    np.testing.assert_allclose(k.skew(a) @ b, np.cross(a, b), rtol=0, atol=1e-15)


@pytest.mark.parametrize("lam", ANGLES)
def test_rotation_matches_scipy_zyx(lam):
    phi, theta, psi = lam
    ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    np.testing.assert_allclose(k.rotation(lam), ref, atol=1e-14)


@pytest.mark.parametrize("lam", ANGLES)
def test_euler_from_rotation_inverts_rotation(lam):
    np.testing.assert_allclose(k.euler_from_rotation(k.rotation(lam)), lam, atol=1e-13)


@pytest.mark.parametrize("lam", ANGLES)
def test_euler_rate_satisfies_rdot_equals_r_s_omega(lam):
    # R(lambda + h Q omega) = R(lambda) (I + h S(omega)) + O(h^2): central difference.
    w = np.array([0.2, -0.1, 0.3])
    h = 1e-6
    Rdot = (k.rotation(np.add(lam, h * k.euler_rate(lam) @ w)) -
            k.rotation(np.subtract(lam, h * k.euler_rate(lam) @ w))) / (2 * h)
    np.testing.assert_allclose(Rdot, k.rotation(lam) @ k.skew(w), atol=1e-9)
    np.testing.assert_allclose(k.euler_rate_inv(lam) @ k.euler_rate(lam), np.eye(3), atol=1e-14)


def test_euler_rate_inv_dot_is_the_time_derivative():
    lam, lam_dot = np.array([0.3, -0.4, 1.0]), np.array([0.05, -0.02, 0.1])
    h = 1e-6
    num = (k.euler_rate_inv(lam + h * lam_dot) - k.euler_rate_inv(lam - h * lam_dot)) / (2 * h)
    np.testing.assert_allclose(k.euler_rate_inv_dot(lam, lam_dot), num, atol=1e-10)


@pytest.mark.parametrize("coords", ["eq31", "eq59"])
def test_kinematic_error_round_trip(coords):
    p_ref, lam_ref = np.array([10.0, -3.0, 5.0]), np.array([0.0, 0.3, 2.0])
    e = np.array([0.5, -0.2, 0.1, 0.03, -0.02, 0.05])
    p, lam = k.pose_from_error(e, p_ref, lam_ref, coords)
    np.testing.assert_allclose(k.kinematic_error(p, lam, p_ref, lam_ref, coords), e, atol=1e-13)


def test_eq31_error_is_zero_on_the_reference_and_first_order_equal_to_eq59():
    p_ref, lam_ref = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.35, -2.5])
    np.testing.assert_allclose(k.kinematic_error(p_ref, lam_ref, p_ref, lam_ref), 0.0, atol=1e-14)
    # Both attitude errors agree to first order (differences are O(|lambda_E|^2)).
    lam = lam_ref + 1e-5 * np.array([1.0, -2.0, 0.5])
    e31 = k.kinematic_error(p_ref, lam, p_ref, lam_ref, "eq31")
    e59 = k.kinematic_error(p_ref, lam, p_ref, lam_ref, "eq59")
    np.testing.assert_allclose(e31, e59, atol=1e-9)


def test_heading_error_is_wrapped():
    e = k.kinematic_error([0, 0, 0], [0, 0, math.pi - 0.01], [0, 0, 0], [0, 0, -math.pi + 0.01], "eq59")
    assert e[5] == pytest.approx(-0.02, abs=1e-12)
