"""The nonlinear 6-DOF AUV plant (paper eq. 15-21): NPS AUV / SDV model with five inputs.

Equations: Healey & Lienard (1993) as coded in Fossen's MSS ``npsauv.m`` (its current
structure) with the sign corrections B1 (heave rigid-body Coriolis term, ``- m(...)``) and
B2 (pitch gyroscopic term, ``+ (Iz - Ix) p r``) applied, no actuator dynamics (the
paper's plant takes its five inputs directly), plus the roll moment of the differential
planes ``tau_4 += r3 u^2 K'dd delta_d`` (a project assumption, see
:mod:`gsfmu.model.params`).  State order, input order and signs: :mod:`gsfmu.conventions`.

The right-hand side is written with plain floats: it is the per-step hot path of the
plant FMU, where numpy's per-call overhead would dominate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gsfmu.model.kinematics import skew
from gsfmu.model.params import NPS_AUV, VehicleParams


@dataclass(frozen=True)
class OceanCurrent:
    """Constant current (MSS ``npsauv.m``): horizontal speed ``speed`` (m/s) towards
    the NED direction ``direction`` (rad), and vertical body-axis component ``w`` (m/s).

    Attributes
    ----------
    speed : float
        Horizontal current speed, m/s (>= 0).
    direction : float
        NED direction the current flows towards, rad.
    w : float
        Vertical body-axis component, m/s.
    """
    speed: float = 0.0
    direction: float = 0.0
    w: float = 0.0

    def __post_init__(self):
        for name in ("speed", "direction", "w"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"current.{name} must be a finite number, got {v!r}")
        if self.speed < 0:
            raise ValueError(f"current.speed must be >= 0 m/s, got {self.speed}")


def mass_matrix(params: VehicleParams) -> np.ndarray:
    """M = M_RB + M_A (Healey & Lienard 1993; MSS ``npsauv.m``).

    Parameters
    ----------
    params : VehicleParams
        The vehicle's constants.

    Returns
    -------
    (6, 6) array
        M (kg for the linear block, kg m^2 for the angular block), order [u, v, w, p, q, r].
    """
    c, m, L = params.coefficients, params.mass, params.L
    r3 = 0.5 * params.rho * L ** 3
    Ig = np.array([[params.Ix, -params.Ixy, -params.Ixz],
                   [-params.Ixy, params.Iy, -params.Iyz],
                   [-params.Ixz, -params.Iyz, params.Iz]])
    S = skew(params.r_bg)
    M_rb = np.block([[m * np.eye(3), -m * S], [m * S, Ig]])
    A = np.array([
        [c["Xudot"], 0, 0, 0, 0, 0],
        [0, c["Yvdot"], 0, c["Ypdot"], 0, c["Yrdot"]],
        [0, 0, c["Zwdot"], 0, c["Zqdot"], 0],
        [0, c["Kvdot"], 0, c["Kpdot"], 0, c["Krdot"]],
        [0, 0, c["Mwdot"], 0, c["Mqdot"], 0],
        [0, c["Nvdot"], 0, c["Npdot"], 0, c["Nrdot"]]], dtype=float)
    T = np.diag([1.0, 1.0, 1.0, L, L, L])
    return M_rb - r3 * T @ A @ T


class Vehicle:
    """The AUV: parameters plus ``nu_dot`` / ``derivatives``; simulation lives elsewhere.

    ``derivatives(x, u)`` is f(x, u) of the 12-state plant; it saturates the inputs at
    ``params.limits`` like the physical actuators.  ``nu_dot(..., saturate=False)`` is the
    unsaturated model used for trimming and linearization.

    Parameters
    ----------
    params : VehicleParams, optional
        The plant's constants (default: the NPS AUV).
    current : OceanCurrent, optional
        Constant ocean current (default: none).
    """

    def __init__(self, params: VehicleParams = NPS_AUV, current: OceanCurrent = OceanCurrent()):
        self.params = params
        self.current = current
        self.M = mass_matrix(params)
        self.M_inv = np.linalg.inv(self.M)
        self._Minv_rows = tuple(tuple(float(v) for v in row) for row in self.M_inv)
        self._lower = tuple(params.limits.lower)
        self._upper = tuple(params.limits.upper)
        L, rho = params.L, params.rho
        self._r2, self._r3 = 0.5 * rho * L ** 2, 0.5 * rho * L ** 3
        self._r4, self._r5 = 0.5 * rho * L ** 4, 0.5 * rho * L ** 5
        dx = L / (params.n_strips - 1)
        self._strips = tuple(-L / 2 + i * dx for i in range(params.n_strips))
        self._dx = dx
        self._ct_half = params.prop_ct * L ** 2 / 2.0          # C_T = ct_half |ratio| ratio; C_T1 = ct_half
        self._ct1_den = math.sqrt(self._ct_half + 1.0) - 1.0

    # ------------------------------------------------------------------ inputs
    def saturate(self, u) -> tuple[float, ...]:
        """Clamp the five inputs to the actuator limits (what the physical plant does)."""
        (l0, l1, l2, l3, l4), (h0, h1, h2, h3, h4) = self._lower, self._upper
        u0, u1, u2, u3, u4 = map(float, u)      # unrolled: on every RK4 stage of every doStep
        return (min(max(u0, l0), h0), min(max(u1, l1), h1), min(max(u2, l2), h2), min(max(u3, l3), h3),
                min(max(u4, l4), h4))

    # ------------------------------------------------------------------ dynamics
    def nu_dot(self, nu, phi: float, theta: float, psi: float, u, saturate: bool = True) -> list[float]:
        """d/dt [u, v, w, p, q, r] = Dnu_c + M^-1 (tau_control + tau_h + tau_cf + tau_hs)."""
        if saturate:
            u = self.saturate(u)
        delta_d, delta_b, delta_s, delta_r, n_rpm = map(float, u)
        uu, v, w, p, q, r = map(float, nu)

        cur = self.current
        if cur.speed or cur.w:
            u_c = cur.speed * math.cos(cur.direction - psi)
            v_c = cur.speed * math.sin(cur.direction - psi)
            w_c = cur.w
        else:
            u_c = v_c = w_c = 0.0
        ur, vr, wr = uu - u_c, v - v_c, w - w_c

        x_prop, eps = self._propeller(uu, n_rpm)
        tau1, tau2, tau3, tau4, tau5, tau6 = self._control_forces(
            (delta_d, delta_b, delta_s, delta_r), ur, vr, wr, p, q, r, x_prop, eps)
        X_h, Y_h, Z_h, K_h, M_h, N_h = self._hydro_coriolis(ur, vr, wr, p, q, r)
        Cy, Cz, Cm, Cn = self._cross_flow(vr, wr, q, r)
        g_hs = self._restoring(phi, theta)
        half_rho = 0.5 * self.params.rho

        tau = (
            tau1 + X_h - g_hs[0],
            tau2 + Y_h - half_rho * Cy - g_hs[1],
            tau3 + Z_h - half_rho * Cz - g_hs[2],
            tau4 + K_h - g_hs[3],
            tau5 + M_h - half_rho * Cm - g_hs[4],
            tau6 + N_h - half_rho * Cn - g_hs[5],
        )
        t0, t1, t2, t3, t4, t5 = tau
        out = [a0 * t0 + a1 * t1 + a2 * t2 + a3 * t3 + a4 * t4 + a5 * t5
               for a0, a1, a2, a3, a4, a5 in self._Minv_rows]
        if u_c or v_c:
            out[0] += v_c * r
            out[1] -= u_c * r
        return out

    def _propeller(self, uu: float, n_rpm: float) -> tuple[float, float]:
        """Propeller thrust term and wake factor (Healey & Lienard 1993; MSS ``npsauv.m``): ``(x_prop, eps)``.

        The speed ratio ``prop_ratio = prop_k n / u`` uses u (not u_r), as MSS does, and is
        guarded at low speed by ``u_min_prop``; ``c_thrust = ct_half |ratio| ratio``.
        """
        P = self.params
        n = n_rpm * (2.0 * math.pi / 60.0)
        u_g = uu if uu > P.u_min_prop else P.u_min_prop
        prop_ratio = P.prop_k * n / u_g
        x_prop = P.Cd0 * (abs(prop_ratio) * prop_ratio - 1.0)
        c_thrust = self._ct_half * abs(prop_ratio) * prop_ratio
        sgn_n = (n > 0) - (n < 0)
        eps = -1.0 + sgn_n * (math.sqrt(c_thrust + 1.0) - 1.0) / self._ct1_den
        return x_prop, eps

    def propeller_thrust(self, ur: float, uu: float, n_rpm: float) -> float:
        """The propeller's thrust, N: the part of the surge force ``r2 u_r^2 Cd0 (|ratio| ratio - 1)``
        that the propeller gives (the ``-1`` is the hull's drag), with ratio = prop_k n / u as in
        :meth:`_propeller`.

        Parameters
        ----------
        ur : float
            Surge speed through the water, m/s.
        uu : float
            Surge speed, m/s (the ratio's, guarded by ``u_min_prop``).
        n_rpm : float
            Propeller speed, rpm.

        Returns
        -------
        float
        """
        P = self.params
        u_g = uu if uu > P.u_min_prop else P.u_min_prop
        prop_ratio = P.prop_k * n_rpm * (2.0 * math.pi / 60.0) / u_g
        return self._r2 * ur * ur * P.Cd0 * abs(prop_ratio) * prop_ratio

    def _control_forces(self, surfaces, ur, vr, wr, p, q, r, x_prop, eps) -> tuple[float, ...]:
        """tau_control: the control-surface and propeller forces and moments (Healey & Lienard 1993).

        Bow planes: port = delta_b + delta_d, starboard = delta_b - delta_d; every source term
        uses their sum 2 delta_b.
        """
        c, r2, r3, r4 = self.params.coefficients, self._r2, self._r3, self._r4
        delta_d, delta_b, delta_s, delta_r = surfaces
        db_sum = 2.0 * delta_b
        ur2 = ur * ur
        tau1 = (r3 * (c["Xrdr"] * ur * r * delta_r + (c["Xqds"] * delta_s + c["Xqdb2"] * db_sum) * ur * q)
                + r2 * (c["Xvdr"] * ur * vr * delta_r + (c["Xwds"] * delta_s + c["Xwdb2"] * db_sum) * ur * wr
                        + (c["Xdsds"] * delta_s ** 2 + c["Xdrdr"] * delta_r ** 2) * ur2)
                + r3 * c["Xqdsn"] * ur * q * delta_s * eps
                + r2 * (c["Xwdsn"] * ur * wr * delta_s + c["Xdsdsn"] * ur2 * delta_s ** 2) * eps
                + r2 * ur2 * x_prop)
        tau2 = r2 * c["Ydr"] * ur2 * delta_r
        tau3 = (r2 * ur2 * (c["Zds"] * delta_s + c["Zdb2"] * db_sum)
                + r3 * c["Zqn"] * ur * q * eps + r2 * (c["Zwn"] * ur * wr + c["Zdsn"] * ur2 * delta_s) * eps)
        tau4 = (r4 * c["Kpn"] * ur * p * eps + r3 * ur ** 3 * c["Kprop"]
                + r3 * ur2 * c["Kdb2"] * db_sum
                + r3 * ur2 * self.params.Kdd * delta_d)
        tau5 = (r4 * c["Mqn"] * ur * q * eps + r3 * (c["Mwn"] * wr * ur + c["Mdsn"] * ur2 * delta_s) * eps
                + r3 * ur2 * (c["Mds"] * delta_s + c["Mdb2"] * db_sum))
        tau6 = r3 * ur2 * c["Nprop"] + r3 * ur2 * c["Ndr"] * delta_r
        return tau1, tau2, tau3, tau4, tau5, tau6

    def _cross_flow(self, vr: float, wr: float, q: float, r: float) -> tuple[float, float, float, float]:
        """Cross-flow drag sums (Cy, Cz, Cm, Cn) over the strips (Healey & Lienard 1993, as published
        incl. B3/B4); the forces are -rho/2 times them."""
        P = self.params
        Cy = Cz = Cm = Cn = 0.0
        Cdy_Hx, Cdz_Bx, dx = P.Cdy * P.Hx, P.Cdz * P.Bx, self._dx
        for xl in self._strips:
            a = vr + xl * r
            b = wr - xl * q
            ucf = math.sqrt(a * a + b * b) + 1e-6
            k = dx * (Cdy_Hx * a * a + Cdz_Bx * b * b) / ucf
            Cy += k * a
            Cz += k * b
            Cm += k * (wr + xl * q) * xl
            Cn += k * a * xl
        return Cy, Cz, Cm, Cn

    def _restoring(self, phi: float, theta: float) -> tuple[float, ...]:
        """Restoring forces g(phi, theta) (MSS gvect); tau_hs = -g."""
        P = self.params
        W, B = P.W, P.B
        xG, yG, zG = P.r_bg
        xB, yB, zB = P.r_bb
        s_phi, c_phi = math.sin(phi), math.cos(phi)
        s_theta, c_theta = math.sin(theta), math.cos(theta)
        return (
            (W - B) * s_theta,
            -(W - B) * c_theta * s_phi,
            -(W - B) * c_theta * c_phi,
            -(yG * W - yB * B) * c_theta * c_phi + (zG * W - zB * B) * c_theta * s_phi,
            (zG * W - zB * B) * s_theta + (xG * W - xB * B) * c_theta * c_phi,
            -(xG * W - xB * B) * c_theta * s_phi - (yG * W - yB * B) * s_theta,
        )

    def _hydro_coriolis(self, ur, vr, wr, p, q, r) -> tuple[float, ...]:
        """Hydrodynamic and rigid-body Coriolis terms (X_h ... N_h), with the sign corrections
        B1 (heave) and B2 (pitch) of the vehicle-model notes applied."""
        P, c = self.params, self.params.coefficients
        r2, r3, r4, r5 = self._r2, self._r3, self._r4, self._r5
        xG, yG, zG = P.r_bg
        m, mp, L = P.mass, P.mass / r3, P.L
        Ix, Iy, Iz, Ixy, Iyz, Ixz = P.Ix, P.Iy, P.Iz, P.Ixy, P.Iyz, P.Ixz
        X_h = (r2 * (c["Xvv"] * vr ** 2 + c["Xww"] * wr ** 2)
               + r3 * ((mp + c["Xvr"]) * vr * r + (c["Xwq"] - mp) * wr * q + c["Xvp"] * vr * p)
               + r4 * ((mp * xG / L + c["Xqq"]) * q ** 2 + (mp * xG / L + c["Xrr"]) * r ** 2
                       - mp * yG / L * p * q + (c["Xpr"] - mp * zG / L) * p * r + c["Xpp"] * p ** 2))
        Y_h = (r2 * (c["Yv"] * ur * vr + c["Yvw"] * vr * wr)
               + r3 * (c["Yp"] * ur * p + c["Yr"] * ur * r + c["Yvq"] * vr * q + c["Ywp"] * wr * p + c["Ywr"] * wr * r)
               + r4 * (c["Ypq"] * p * q + c["Yqr"] * q * r)
               - m * (ur * r - wr * p + xG * p * q - yG * (p ** 2 + r ** 2) + zG * q * r))
        Z_h = (r2 * (c["Zw"] * wr * ur + c["Zvv"] * vr ** 2)
               + r3 * (c["Zq"] * ur * q + c["Zvp"] * vr * p + c["Zvr"] * vr * r)
               + r4 * (c["Zpp"] * p ** 2 + c["Zpr"] * p * r + c["Zrr"] * r ** 2)
               - m * (vr * p - ur * q + xG * p * r + yG * q * r - zG * (p ** 2 + q ** 2)))       # B1
        K_h = (r3 * (c["Kv"] * ur * vr + c["Kvw"] * vr * wr)
               + r4 * (c["Kp"] * ur * p + c["Kr"] * ur * r + c["Kvq"] * vr * q + c["Kwp"] * wr * p + c["Kwr"] * wr * r)
               + r5 * (c["Kpq"] * p * q + c["Kqr"] * q * r)
               + (Iy - Iz) * q * r - Ixy * p * r - (r ** 2 - q ** 2) * Iyz + Ixz * p * q
               - m * (yG * (vr * p - ur * q) - zG * (ur * r - wr * p)))
        M_h = (r3 * (c["Muw"] * ur * wr + c["Mvv"] * vr ** 2)
               + r4 * (c["Muq"] * ur * q + c["Mvp"] * vr * p + c["Mvr"] * vr * r)
               + r5 * (c["Mpp"] * p ** 2 + c["Mpr"] * p * r + c["Mrr"] * r ** 2)
               + (Iz - Ix) * p * r                                                              # B2
               + Ixy * q * r - Iyz * p * q - (p ** 2 - r ** 2) * Ixz
               + m * (xG * (vr * p - ur * q) - zG * (wr * q - vr * r)))
        N_h = (r3 * (c["Nv"] * ur * vr + c["Nvw"] * vr * wr)
               + r4 * (c["Np"] * ur * p + c["Nr"] * ur * r + c["Nvq"] * vr * q + c["Nwp"] * wr * p + c["Nwr"] * wr * r)
               + r5 * (c["Npq"] * p * q + c["Nqr"] * q * r)
               + (Ix - Iy) * p * q + (p ** 2 - q ** 2) * Ixy + Iyz * p * r - Ixz * q * r
               - m * (xG * (ur * r - wr * p) - yG * (wr * q - vr * r)))
        return X_h, Y_h, Z_h, K_h, M_h, N_h

    def derivatives(self, x, u, saturate: bool = True) -> np.ndarray:
        """f(x, u) of the 12-state plant: [nu_dot; R(lambda) v; Q(lambda) omega] (eq. 21)."""
        return np.array(self._f([float(a) for a in x], self.saturate(u) if saturate else u))

    def __call__(self, t: float, x, u) -> np.ndarray:
        """``f(t, x, u)`` signature for ODE solvers (time invariant)."""
        return self.derivatives(x, u)

    def _f(self, x: list, u) -> list:
        """The right-hand side on plain floats, inputs as given (no saturation)."""
        nd = self.nu_dot(x[0:6], x[9], x[10], x[11], u, saturate=False)
        return nd + kinematics_rates(x[0:6], x[9], x[10], x[11])

    def integrate(self, x, u, h: float, max_substep: float = 0.01, u_rate=None) -> list[float]:
        """State after h seconds: classical RK4 in n = ceil(h / max_substep) equal substeps
        (global error O(max_substep^4)), plain floats.  The input is u held over the step,
        or, with ``u_rate``, the ramp u + u_rate * tau (tau in [0, h]); either way it is
        saturated as the actuators would, the ramp at every RK stage."""
        return rk4(self._f, x, u, h, max(1, math.ceil(h / max_substep - 1e-9)), self.saturate, u_rate)


def rk4(f, y, u, h: float, n: int, saturate, u_rate=None) -> list[float]:
    """Classical RK4 of y' = f(y, u(tau)) over [0, h] in n equal substeps, on plain floats.
    The input is u held, or with ``u_rate`` the ramp u + u_rate tau; either way passed
    through ``saturate`` at every stage (what the actuators do).  The plant's integrator,
    with and without actuator states (:func:`gsfmu.model.actuators.integrate`).

    Parameters
    ----------
    f : callable
        ``f(y, u)`` -> list of float, the right-hand side.
    y : sequence of float
        The state at tau = 0.
    u : sequence of float
        The input at tau = 0.
    h : float
        The step, s.
    n : int
        Number of substeps (>= 1).
    saturate : callable
        Input -> saturated input.
    u_rate : sequence of float, optional
        Input rate over the step (None or zeros: held).

    Returns
    -------
    list of float
        The state at tau = h.
    """
    dt = h / n
    y = [float(a) for a in y]
    held = u_rate is None or not any(u_rate)
    if held:
        u_start = u_mid = u_end = saturate(u)
    else:
        u, ramp = [float(a) for a in u], [float(a) for a in u_rate]
        u_end = saturate(u)
    for i in range(n):
        if not held:
            u_start = u_end
            u_mid = saturate([a + (i + 0.5) * dt * b for a, b in zip(u, ramp)])
            u_end = saturate([a + (i + 1) * dt * b for a, b in zip(u, ramp)])
        k1 = f(y, u_start)
        k2 = f([a + 0.5 * dt * b for a, b in zip(y, k1)], u_mid)
        k3 = f([a + 0.5 * dt * b for a, b in zip(y, k2)], u_mid)
        k4 = f([a + dt * b for a, b in zip(y, k3)], u_end)
        y = [a + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
    return y


def kinematics_rates(nu, phi: float, theta: float, psi: float) -> list[float]:
    """[p_dot; lambda_dot] = [R(lambda) v; Q(lambda) omega] with plain floats (eq. 16).

    Parameters
    ----------
    nu : sequence of 6 float
        [u, v, w] (m/s) and [p, q, r] (rad/s), body frame.
    phi, theta, psi : float
        Euler angles, rad.

    Returns
    -------
    list of 6 float
        [x_dot, y_dot, z_dot] (m/s, NED) and [phi_dot, theta_dot, psi_dot] (rad/s).
    """
    u, v, w, p, q, r = nu
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return [
        cp * ct * u + (-sp * cf + cp * st * sf) * v + (sp * sf + cp * cf * st) * w,
        sp * ct * u + (cp * cf + sf * st * sp) * v + (-cp * sf + st * sp * cf) * w,
        -st * u + ct * sf * v + ct * cf * w,
        p + (sf * q + cf * r) * st / ct,
        cf * q - sf * r,
        (sf * q + cf * r) / ct,
    ]
