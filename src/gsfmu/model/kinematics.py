"""Rigid-body kinematics: R(lambda), Q(lambda), S(.) and the generalized errors.

ZYX Euler angles, NED frame; see :mod:`gsfmu.conventions`.
"""
from __future__ import annotations

import math

import numpy as np


def skew(a) -> np.ndarray:
    """S(a) with S(a) b = a x b (paper appendix, eq. A1).

    Parameters
    ----------
    a : (3,) array_like
        Any 3-vector.

    Returns
    -------
    (3, 3) array
        The skew-symmetric matrix S(a).
    """
    return np.array([[0.0, -a[2], a[1]],
                     [a[2], 0.0, -a[0]],
                     [-a[1], a[0], 0.0]])


def rotation(lam) -> np.ndarray:
    """R(lambda): body -> inertial rotation, ZYX Euler angles [phi, theta, psi].

    Parameters
    ----------
    lam : (3,) array_like
        Euler angles lambda = [phi, theta, psi], rad.

    Returns
    -------
    (3, 3) array
        R(lambda), with p_dot = R v.
    """
    cf, sf = math.cos(lam[0]), math.sin(lam[0])
    ct, st = math.cos(lam[1]), math.sin(lam[1])
    cp, sp = math.cos(lam[2]), math.sin(lam[2])
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf]])


def euler_rate(lam) -> np.ndarray:
    """Q(lambda) with lambda_dot = Q omega (singular at theta = +-90 deg).

    Parameters
    ----------
    lam : (3,) array_like
        Euler angles [phi, theta, psi], rad.

    Returns
    -------
    (3, 3) array
        Q(lambda), maps omega (rad/s) to lambda_dot (rad/s).
    """
    cf, sf = math.cos(lam[0]), math.sin(lam[0])
    ct, tt = math.cos(lam[1]), math.tan(lam[1])
    return np.array([[1.0, sf * tt, cf * tt],
                     [0.0, cf, -sf],
                     [0.0, sf / ct, cf / ct]])


def euler_rate_inv(lam) -> np.ndarray:
    """Q(lambda)^-1 with omega = Q^-1 lambda_dot.

    Parameters
    ----------
    lam : (3,) array_like
        Euler angles [phi, theta, psi], rad.

    Returns
    -------
    (3, 3) array
        Q(lambda)^-1.
    """
    cf, sf = math.cos(lam[0]), math.sin(lam[0])
    ct, st = math.cos(lam[1]), math.sin(lam[1])
    return np.array([[1.0, 0.0, -st],
                     [0.0, cf, sf * ct],
                     [0.0, -sf, cf * ct]])


def euler_rate_inv_dot(lam, lam_dot) -> np.ndarray:
    """d/dt Q(lambda)^-1 along lambda_dot (needed by eq. 61/62).

    Parameters
    ----------
    lam : (3,) array_like
        Euler angles [phi, theta, psi], rad.
    lam_dot : (3,) array_like
        Their rates, rad/s (only phi_dot and theta_dot enter).

    Returns
    -------
    (3, 3) array
        d/dt Q(lambda)^-1, 1/s.
    """
    cf, sf = math.cos(lam[0]), math.sin(lam[0])
    ct, st = math.cos(lam[1]), math.sin(lam[1])
    fd, td = lam_dot[0], lam_dot[1]
    return np.array([[0.0, 0.0, -ct * td],
                     [0.0, -sf * fd, cf * ct * fd - sf * st * td],
                     [0.0, -cf * fd, -sf * ct * fd - cf * st * td]])


def euler_from_rotation(R) -> np.ndarray:
    """arg(R): the ZYX Euler angles [phi, theta, psi] of a rotation (paper, after eq. 31).

    Parameters
    ----------
    R : (3, 3) array
        A rotation matrix (theta away from +-90 deg).

    Returns
    -------
    (3,) array
        [phi, theta, psi], rad, theta in [-pi/2, pi/2].
    """
    theta = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    c = math.cos(theta)
    psi = math.atan2(R[1, 0] / c, R[0, 0] / c)
    phi = math.atan2(R[2, 1] / c, R[2, 2] / c)
    return np.array([phi, theta, psi])


def wrap_angle(a):
    """Wrap an angle (or array of angles) to [-pi, pi); plain floats stay plain floats.

    Parameters
    ----------
    a : float or array_like
        Angle(s), rad.

    Returns
    -------
    float or array
        The wrapped angle(s), rad, same shape as ``a``.
    """
    if isinstance(a, float):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def kinematic_error(p, lam, p_ref, lam_ref, coords: str = "eq31") -> np.ndarray:
    """x_kinE = [p_E; lambda_E] of the vehicle pose (p, lam) relative to (p_ref, lam_ref).

    p_E = R^T (p - p_ref) in both coordinate systems; lambda_E = arg(R_ref^T R) for
    ``coords="eq31"`` (eq. 31) or Q(lambda)^-1 (lambda - lambda_ref) for ``"eq59"``
    (eq. 59, heading difference wrapped to [-pi, pi)).

    Parameters
    ----------
    p : (3,) array_like
        Vehicle NED position, m.
    lam : (3,) array_like
        Vehicle Euler angles [phi, theta, psi], rad.
    p_ref : (3,) array_like
        Reference position p_C, m.
    lam_ref : (3,) array_like
        Reference Euler angles lambda_C, rad.
    coords : {"eq31", "eq59"}
        Which error coordinates.

    Returns
    -------
    (6,) array
        [p_E (m, body frame); lambda_E (rad)].
    """
    R = rotation(lam)
    p_E = R.T @ (np.asarray(p, float) - np.asarray(p_ref, float))
    if coords == "eq31":
        lam_E = euler_from_rotation(rotation(lam_ref).T @ R)
    elif coords == "eq59":
        d = np.asarray(lam, float) - np.asarray(lam_ref, float)
        d[2] = wrap_angle(d[2])
        lam_E = euler_rate_inv(lam) @ d
    else:
        raise ValueError(f"coords must be 'eq31' or 'eq59', got {coords!r}")
    return np.concatenate([p_E, lam_E])


def pose_from_error(x_kinE, p_ref, lam_ref, coords: str = "eq31"):
    """Inverse of :func:`kinematic_error`: the pose (p, lambda) with the given error.

    For eq. 59 lambda solves lambda = lambda_ref + Q(lambda) lambda_E, found by fixed-point
    iteration (a contraction for the small errors where the transformation is used).

    Parameters
    ----------
    x_kinE : (6,) array_like
        [p_E (m, body frame); lambda_E (rad)].
    p_ref : (3,) array_like
        Reference position p_C, m.
    lam_ref : (3,) array_like
        Reference Euler angles lambda_C, rad.
    coords : {"eq31", "eq59"}
        Which error coordinates ``x_kinE`` is in.

    Returns
    -------
    p : (3,) array
        NED position, m.
    lam : (3,) array
        Euler angles [phi, theta, psi], rad.
    """
    p_E, lam_E = np.asarray(x_kinE[:3], float), np.asarray(x_kinE[3:6], float)
    lam_ref = np.asarray(lam_ref, float)
    if coords == "eq31":
        R = rotation(lam_ref) @ rotation(lam_E)
        lam = euler_from_rotation(R)
    elif coords == "eq59":
        lam = lam_ref.copy()
        for _ in range(100):
            new = lam_ref + euler_rate(lam) @ lam_E
            if np.max(np.abs(new - lam)) < 1e-15:
                lam = new
                break
            lam = new
        R = rotation(lam)
    else:
        raise ValueError(f"coords must be 'eq31' or 'eq59', got {coords!r}")
    p = np.asarray(p_ref, float) + R @ p_E
    return p, lam
