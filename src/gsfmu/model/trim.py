"""Trimming trajectories: helices parameterised by eta = [V, yaw rate, gamma] (paper section 3.2).

Trim constraints of the paper: roll phi_C = 0 (3.2.4) and common bow planes delta_b = 0
(3.2.3, option iii).  The remaining unknowns are found by Newton-type least squares on
the six force/moment equations; see :func:`trim_helix`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gsfmu.conventions import INPUT_NAMES, INPUT_UNITS
from gsfmu.errors import GsfmuError
from gsfmu.model.kinematics import rotation
from gsfmu.model.vehicle import Vehicle

RESIDUAL_TOL = 1e-10   # accepted scaled residual of a trim
_RPM = 60.0 / (2.0 * math.pi)


class TrimError(GsfmuError, ValueError):
    """A trim does not exist within the actuator limits, or the solver did not converge."""


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


@dataclass(frozen=True)
class Eta:
    """Trim / scheduling parameter eta = [V, yaw rate, gamma] (eq. 28), SI units.

    speed V > 0 (m/s), yaw_rate (rad/s), gamma flight-path angle in (-pi/2, pi/2), > 0
    climbing.  Use :meth:`from_paper_units` for m/s, deg/s, deg.

    Attributes
    ----------
    speed : float
        V, m/s.
    yaw_rate : float
        psi_dot, rad/s.
    gamma : float
        Flight-path angle, rad.
    """
    speed: float
    yaw_rate: float
    gamma: float

    def __post_init__(self):
        object.__setattr__(self, "speed", _finite("speed", self.speed))
        object.__setattr__(self, "yaw_rate", _finite("yaw_rate", self.yaw_rate))
        object.__setattr__(self, "gamma", _finite("gamma", self.gamma))
        if self.speed <= 0:
            raise ValueError(f"speed must be > 0 m/s, got {self.speed}")
        if abs(self.gamma) >= math.pi / 2:
            raise ValueError(f"gamma must satisfy |gamma| < 90 deg, got {math.degrees(self.gamma)} deg")

    @classmethod
    def from_paper_units(cls, speed: float, yaw_rate_deg_s: float, gamma_deg: float) -> "Eta":
        return cls(_finite("speed", speed), math.radians(_finite("yaw_rate", yaw_rate_deg_s)),
                   math.radians(_finite("gamma", gamma_deg)))

    def as_array(self) -> np.ndarray:
        return np.array([self.speed, self.yaw_rate, self.gamma])


@dataclass(frozen=True)
class Trim:
    """Trimming vector (v_C, omega_C, phi_C, theta_C, u_C) of a helix (eq. 24).

    Attributes
    ----------
    eta : Eta
        The helix this trims.
    nu : (6,) array
        [u, v, w] (m/s), [p, q, r] (rad/s).
    phi, theta : float
        Roll (0 by the trim constraint) and pitch, rad.
    inputs : (5,) array
        u_C = [delta_d, delta_b, delta_s, delta_r] (rad), n (rpm).
    alpha, beta : float
        Angle of attack and sideslip, rad.
    residual : float
        Scaled residual of the six trim equations (non-dimensional).
    jacobian_cond : float
        Condition number of the solver's Jacobian at the solution (nan if unavailable).
    """
    eta: Eta
    nu: np.ndarray             # [u, v, w, p, q, r] = [v_C; omega_C]
    phi: float
    theta: float
    inputs: np.ndarray         # u_C = [delta_d, delta_b, delta_s, delta_r, n]
    alpha: float               # angle of attack, rad
    beta: float                # sideslip angle, rad
    residual: float            # scaled residual of the six trim equations
    jacobian_cond: float = field(default=float("nan"))

    @property
    def v(self) -> np.ndarray:
        return self.nu[:3]

    @property
    def omega(self) -> np.ndarray:
        return self.nu[3:]

    def helix(self, t, p0=(0.0, 0.0, 0.0), psi0: float = 0.0):
        """p_C(t), lambda_C(t) of the trimming trajectory (eq. 26-27).

        ``psi0`` is the body heading and ``p0`` the position at t = 0.  With
        w0 = R(phi_C, theta_C, 0) v_C, p_C(t) = p0 + int_0^t Rz(psi0 + psi_dot s) w0 ds in
        closed form (eq. 27 with the velocity-heading offset psi_v folded into w0); this
        form stays exact as psi_dot -> 0.  Accepts a scalar or an array of times.
        """
        t = np.asarray(t, dtype=float)
        wd = self.eta.yaw_rate
        a, b, c = rotation([self.phi, self.theta, 0.0]) @ self.v
        psi = psi0 + wd * t
        half = 0.5 * wd * t
        # int_0^t cos(psi0 + wd s) ds = t sinc(half) cos(psi0 + half), likewise for sin.
        s = t * np.sinc(half / math.pi)
        ic, is_ = s * np.cos(psi0 + half), s * np.sin(psi0 + half)
        p = np.stack([a * ic - b * is_, a * is_ + b * ic, c * t], axis=-1) + np.asarray(p0, float)
        lam = np.stack(np.broadcast_arrays(np.full_like(t, self.phi), np.full_like(t, self.theta), psi), axis=-1)
        return p, lam

    def to_dict(self) -> dict:
        """SI values, the keys of ``gsfmu trim --json``."""
        return {
            "speed": self.eta.speed, "yaw_rate": self.eta.yaw_rate, "gamma": self.eta.gamma,
            "nu": [float(x) for x in self.nu], "phi": self.phi, "theta": self.theta,
            "inputs": {k: float(x) for k, x in zip(INPUT_NAMES, self.inputs)},
            "residual": self.residual,
        }


def _trim_state(eta: Eta, z):
    """(nu, theta, inputs) from the unknowns z = [alpha, beta, delta_d, delta_s, delta_r, n/1000]."""
    alpha, beta, dd, ds, dr, n_k = z
    V, wd = eta.speed, eta.yaw_rate
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    ratio = math.sin(eta.gamma) / cb
    if abs(ratio) >= 1.0:
        return None
    theta = alpha + math.asin(ratio)                        # eq. 29 with phi = 0
    nu = [V * ca * cb, V * sb, V * sa * cb,                 # section 3.2.1
          -wd * math.sin(theta), 0.0, wd * math.cos(theta)]  # omega_C = Q^-1 [0, 0, psi_dot], phi = 0
    return nu, theta, [dd, 0.0, ds, dr, 1000.0 * n_k]


def trim_helix(speed: float, yaw_rate: float, gamma: float, vehicle: Vehicle | None = None,
               guess=None) -> Trim:
    """Trim of the helix eta = [speed (m/s), yaw_rate (rad/s), gamma (rad)] (section 3.2).

    Unknowns (6): angle of attack alpha, sideslip beta, delta_d, delta_s, delta_r, n.
    Fixed by the paper's constraints: phi = 0, delta_b = 0; then v_C = V [ca cb, sb, sa cb],
    theta = alpha + asin(sin gamma / cos beta) (eq. 29) and omega_C = psi_dot [-s theta, 0,
    c theta] (lambda_dot = Q omega = [0, 0, psi_dot]).
    Equations (6): the dynamic equations nu_dot(v_C, omega_C, phi, theta, u_C) = 0 of
    eq. (24) (the kinematic ones hold by construction), scaled to non-dimensional
    accelerations nu_dot_i L / V^2 (linear) and nu_dot_i L^2 / V^2 (angular).

    The trim is accepted when the scaled residual is <= 1e-10 and every input is within
    the actuator limits; otherwise :class:`TrimError` names the offending input, its value
    and its limit (or reports non-convergence with the residual).  Pass ``guess`` (a
    previous Trim) for continuation.

    Parameters
    ----------
    speed : float
        V, m/s (> 0).
    yaw_rate : float
        psi_dot, rad/s.
    gamma : float
        Flight-path angle, rad, > 0 climbing.
    vehicle : Vehicle, optional
        The plant (default: ``Vehicle()``).
    guess : Trim, optional
        Starting point (continuation from a nearby trim).

    Returns
    -------
    Trim

    Raises
    ------
    TrimError
        No trim within the actuator limits, or no convergence.
    """
    from scipy.optimize import least_squares  # imported here: the FMUs must not load scipy
    eta = Eta(speed, yaw_rate, gamma)
    vehicle = vehicle or Vehicle()
    L, V = vehicle.params.L, eta.speed
    scale = np.array([L / V ** 2] * 3 + [L ** 2 / V ** 2] * 3)

    def residual(z):
        st = _trim_state(eta, z)
        if st is None:
            return np.full(6, 1e3)
        nu, theta, u = st
        return scale * np.array(vehicle.nu_dot(nu, 0.0, theta, 0.0, u, saturate=False))

    if guess is not None:
        z0 = np.array([guess.alpha, guess.beta, guess.inputs[0], guess.inputs[2], guess.inputs[3],
                       guess.inputs[4] / 1000.0])
    else:
        n0 = V / vehicle.params.prop_k * _RPM
        z0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, n0 / 1000.0])
    sol = least_squares(residual, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        x_scale=np.ones(6), max_nfev=2000)
    z = sol.x
    res = float(np.linalg.norm(residual(z)))
    if not np.isfinite(res) or res > RESIDUAL_TOL:
        raise TrimError(
            f"trim solver did not converge for V={V} m/s, yaw rate={math.degrees(eta.yaw_rate)} deg/s, "
            f"gamma={math.degrees(eta.gamma)} deg: scaled residual {res:.3e} > {RESIDUAL_TOL:.0e} "
            f"({sol.message})")
    nu, theta, u = _trim_state(eta, z)
    inputs = np.array(u)
    lo, hi = vehicle.params.limits.lower, vehicle.params.limits.upper
    for i, name in enumerate(INPUT_NAMES):
        if not lo[i] <= inputs[i] <= hi[i]:
            unit = INPUT_UNITS[i]
            shown = (f"{inputs[i]:.1f} rpm" if unit == "rpm" else
                     f"{math.degrees(inputs[i]):.2f} deg")
            lim = (f"[{lo[i]:.0f}, {hi[i]:.0f}] rpm" if unit == "rpm" else
                   f"[{math.degrees(lo[i]):.0f}, {math.degrees(hi[i]):.0f}] deg")
            raise TrimError(
                f"no trim within the actuator limits for V={V} m/s, yaw rate="
                f"{math.degrees(eta.yaw_rate):.3g} deg/s, gamma={math.degrees(eta.gamma):.3g} deg: "
                f"{name} = {shown} is outside its limit {lim}")
    cond = float(np.linalg.cond(sol.jac)) if sol.jac is not None else float("nan")
    return Trim(eta=eta, nu=np.array(nu), phi=0.0, theta=theta, inputs=inputs,
                alpha=float(z[0]), beta=float(z[1]), residual=res, jacobian_cond=cond)


def trim_eta(eta: Eta, vehicle: Vehicle | None = None, guess=None) -> Trim:
    """:func:`trim_helix` for an :class:`Eta`.

    Parameters
    ----------
    eta : Eta
        [V (m/s), yaw rate (rad/s), gamma (rad)].
    vehicle : Vehicle, optional
        The plant (default: ``Vehicle()``).
    guess : Trim, optional
        Starting point for continuation.

    Returns
    -------
    Trim
    """
    return trim_helix(eta.speed, eta.yaw_rate, eta.gamma, vehicle=vehicle, guess=guess)


# The six operating points of the paper's design (section 7.1), paper units: (V, yaw rate, gamma).
# gsfmu.control.design.GRIDS["paper"] is made from them (model/ imports nothing outside model/,
# so the grid is written out here and control/ derives its axes).
TABLE_I_POINTS = tuple((2.0, yr, g) for g in (0.0, 19.5) for yr in (-4.6, 0.0, 4.6))
