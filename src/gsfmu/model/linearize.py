"""Generalized error dynamics and their time-invariant linearization (Theorems 4.1 and 6.1).

Error state order ``x_E = [dv (3), domega (3), p_E (3), lambda_E (3)]``;
:mod:`gsfmu.conventions` has the definitions.  The linearization P_L(eta_C) of eq. (35) is
obtained by differentiating the nonlinear error dynamics (eq. 34 for the eq. 31
coordinates, eq. 62 for the eq. 59 coordinates) numerically about x_E = 0, u = u_C at a
point of the helix; nothing of the expected structure is assembled by hand.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gsfmu.model.kinematics import (
    euler_from_rotation,
    euler_rate,
    euler_rate_inv,
    euler_rate_inv_dot,
    kinematic_error,
    pose_from_error,
    rotation,
    skew,
)
from gsfmu.model.trim import Eta, Trim, trim_eta
from gsfmu.model.vehicle import Vehicle

COORDS = ("eq31", "eq59")


def error_dynamics(x_E, u, trim: Trim, vehicle: Vehicle, t: float = 0.0, coords: str = "eq31",
                   psi0: float = 0.0) -> np.ndarray:
    """d/dt x_E of the plant in generalized error coordinates about the helix of ``trim``.

    eq. 34 (``coords="eq31"``, lambda_E = arg(R_C^T R)):
        v_E' = f_v, omega_E' = f_omega, p_E' = v - R_E^T v_C - S(omega) p_E,
        lambda_E' = Q(lambda_E) (omega - R_E^T omega_C);
    eq. 62 (``coords="eq59"``, lambda_E = Q(lambda)^-1 (lambda - lambda_C)):
        lambda_E' = omega - Q^-1 Q_C omega_C + (d/dt Q^-1) Q lambda_E.
    ``t`` and ``psi0`` place the reference frame {C} on the helix (lambda_C(t)); the
    position p_C never enters, since p_E is resolved in the body frame.

    Parameters
    ----------
    x_E : (12,) array_like
        Error state [v_E (m/s), omega_E (rad/s), p_E (m), lambda_E (rad)].
    u : (5,) array_like
        Inputs [delta_d, delta_b, delta_s, delta_r] (rad), n (rpm); not saturated.
    trim : Trim
        The trimming trajectory (its eta, v_C, omega_C, phi_C, theta_C).
    vehicle : Vehicle
        The plant.
    t : float
        Time on the helix, s.
    coords : {"eq31", "eq59"}
        Error coordinates.
    psi0 : float
        Heading of the helix at t = 0, rad.

    Returns
    -------
    (12,) array
        d/dt x_E, same order and units per second.
    """
    x_E = np.asarray(x_E, dtype=float)
    v_C, w_C = trim.v, trim.omega
    lam_C = np.array([trim.phi, trim.theta, psi0 + trim.eta.yaw_rate * t])
    R_C = rotation(lam_C)
    v, w = v_C + x_E[0:3], w_C + x_E[3:6]
    p_E, lam_E = x_E[6:9], x_E[9:12]
    if coords == "eq31":
        R_E = rotation(lam_E)
        lam = euler_from_rotation(R_C @ R_E)
    elif coords == "eq59":
        _, lam = pose_from_error(np.concatenate([np.zeros(3), lam_E]), np.zeros(3), lam_C, "eq59")
        R_E = R_C.T @ rotation(lam)
    else:
        raise ValueError(f"coords must be one of {COORDS}, got {coords!r}")
    nu_dot = vehicle.nu_dot(np.concatenate([v, w]), lam[0], lam[1], lam[2], u, saturate=False)
    p_E_dot = v - R_E.T @ v_C - skew(w) @ p_E
    if coords == "eq31":
        lam_E_dot = euler_rate(lam_E) @ (w - R_E.T @ w_C)
    else:
        Q = euler_rate(lam)
        lam_C_dot = np.array([0.0, 0.0, trim.eta.yaw_rate])        # Q_C omega_C
        lam_E_dot = (w - euler_rate_inv(lam) @ lam_C_dot
                     + euler_rate_inv_dot(lam, Q @ w) @ Q @ lam_E)
    return np.concatenate([nu_dot, p_E_dot, lam_E_dot])


@dataclass(frozen=True)
class ErrorLinearization:
    """P_L(eta_C) of eq. (35): d/dt dx = A dx + B du, dx = [dx_dyn; dx_kinE] (12 states).

    Attributes
    ----------
    trim : Trim
        The trim point linearized about.
    A : (12, 12) array
        State matrix, order [dv, domega, dp_E, dlambda_E].
    B : (12, 5) array
        Input matrix, inputs [delta_d, delta_b, delta_s, delta_r] (rad), n (rpm).
    coords : {"eq31", "eq59"}
        Error coordinates.
    """
    trim: Trim
    A: np.ndarray     # 12 x 12
    B: np.ndarray     # 12 x 5
    coords: str

    @property
    def A_dd(self) -> np.ndarray:
        """A_d^d = d x_dyn' / d x_dyn."""
        return self.A[:6, :6]

    @property
    def A_dk(self) -> np.ndarray:
        """A_k^d = d x_dyn' / d x_kinE (non-zero only in the lambda_E columns)."""
        return self.A[:6, 6:]

    @property
    def A_kd(self) -> np.ndarray:
        """d x_kinE' / d x_dyn (the identity, eq. 35)."""
        return self.A[6:, :6]

    @property
    def A_kk(self) -> np.ndarray:
        """A_k^k = [[-S(omega_C), -S(v_C)], [0, -S(omega_C)]]."""
        return self.A[6:, 6:]

    @property
    def B_d(self) -> np.ndarray:
        """B = d x_dyn' / d u (the kinematic rows of B are zero)."""
        return self.B[:6]


def _input_steps(trim: Trim) -> np.ndarray:
    # Relative steps ~ eps^(1/3): 6e-6 rad on the surfaces, 6e-6 of the trim rpm on n.
    return 6e-6 * np.array([1.0, 1.0, 1.0, 1.0, max(1.0, abs(trim.inputs[4]))])


def error_linearization(eta: Eta | Trim, vehicle: Vehicle | None = None, coords: str = "eq31",
                        t: float = 0.0, psi0: float = 0.0, step: float = 6e-6) -> ErrorLinearization:
    """P_L(eta_C) by central differences of :func:`error_dynamics` about x_E = 0, u = u_C.

    ``eta`` may be an :class:`Eta` (the trim is solved) or a ready :class:`Trim`.  Theorem
    4.1 says the result does not depend on ``t`` or ``psi0``; the tests check that.

    Parameters
    ----------
    eta : Eta or Trim
        Operating point [V (m/s), yaw rate (rad/s), gamma (rad)], or its trim.
    vehicle : Vehicle, optional
        The plant (default: ``Vehicle()``).
    coords : {"eq31", "eq59"}
        Error coordinates.
    t : float
        Time on the helix, s.
    psi0 : float
        Heading of the helix at t = 0, rad.
    step : float
        Central-difference step on the states (their SI units).

    Returns
    -------
    ErrorLinearization
    """
    vehicle = vehicle or Vehicle()
    trim = eta if isinstance(eta, Trim) else trim_eta(eta, vehicle)
    u_C = np.asarray(trim.inputs, float)

    def f(x, u):
        return error_dynamics(x, u, trim, vehicle, t=t, coords=coords, psi0=psi0)

    A = np.empty((12, 12))
    for j in range(12):
        e = np.zeros(12)
        e[j] = step
        A[:, j] = (f(e, u_C) - f(-e, u_C)) / (2 * step)
    B = np.empty((12, 5))
    hs = _input_steps(trim)
    zero = np.zeros(12)
    for j in range(5):
        du = np.zeros(5)
        du[j] = hs[j]
        B[:, j] = (f(zero, u_C + du) - f(zero, u_C - du)) / (2 * hs[j])
    return ErrorLinearization(trim=trim, A=A, B=B, coords=coords)


def error_state(x, trim: Trim, t: float = 0.0, coords: str = "eq31", p0=(0.0, 0.0, 0.0),
                psi0: float = 0.0) -> np.ndarray:
    """The generalized error x_E of a full plant state x about the helix (eq. 31 / 59).

    Parameters
    ----------
    x : (12,) array_like
        Plant state [u, v, w, p, q, r, x, y, z, phi, theta, psi] (m/s, rad/s, m, rad).
    trim : Trim
        The helix.
    t : float
        Time on the helix, s.
    coords : {"eq31", "eq59"}
        Error coordinates.
    p0 : (3,) array_like
        Helix position at t = 0, m (NED).
    psi0 : float
        Helix heading at t = 0, rad.

    Returns
    -------
    (12,) array
        x_E = [v_E (m/s), omega_E (rad/s), p_E (m), lambda_E (rad)].
    """
    x = np.asarray(x, dtype=float)
    p_C, lam_C = trim.helix(t, p0=p0, psi0=psi0)
    return np.concatenate([x[0:6] - trim.nu, kinematic_error(x[6:9], x[9:12], p_C, lam_C, coords)])
