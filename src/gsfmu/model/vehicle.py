"""The nonlinear 6-DOF AUV plant (paper eq. 15-21): NPS AUV / SDV model with five inputs.

Equations: Healey & Lienard (1993) as coded in Fossen's MSS ``npsauv.m`` (its current
structure) with the sign corrections B1 (heave rigid-body Coriolis term, ``- m(...)``) and
B2 (pitch gyroscopic term, ``+ (Iz - Ix) p r``) applied, no actuator dynamics (the
paper's plant takes its five inputs directly), plus the roll moment of the differential
planes ``tau_4 += r3 u^2 K'dd delta_d`` (a project assumption, see
:mod:`gsfmu.model.params`).  State order, input order and signs: :mod:`gsfmu.conventions`.

The right-hand side is written with plain floats: it is the per-step hot path of the
plant FMU (four evaluations per RK4 step), where numpy's per-call overhead would dominate.
What does not depend on the state is looked up once per :class:`Vehicle` (the coefficients
by equation, the rigid-body constants, the restoring forces' weights and arms, the
cross-flow constants), not per evaluation; the expressions stay as the model writes them,
operation for operation, so the right-hand side is the same to the last bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gsfmu.model.kinematics import skew
from gsfmu.model.params import NPS_AUV, VehicleParams


# The coefficients each equation of ``Vehicle._hydro_coriolis`` and ``Vehicle._control_forces``
# uses, in the order they are unpacked there (looked up by name once per Vehicle, not per call).
_HYDRO = {"X": ("Xvv", "Xww", "Xvr", "Xwq", "Xvp", "Xqq", "Xrr", "Xpr", "Xpp"),
          "Y": ("Yv", "Yvw", "Yp", "Yr", "Yvq", "Ywp", "Ywr", "Ypq", "Yqr"),
          "Z": ("Zw", "Zvv", "Zq", "Zvp", "Zvr", "Zpp", "Zpr", "Zrr"),
          "K": ("Kv", "Kvw", "Kp", "Kr", "Kvq", "Kwp", "Kwr", "Kpq", "Kqr"),
          "M": ("Muw", "Mvv", "Muq", "Mvp", "Mvr", "Mpp", "Mpr", "Mrr"),
          "N": ("Nv", "Nvw", "Np", "Nr", "Nvq", "Nwp", "Nwr", "Npq", "Nqr")}
_CONTROL = {"X": ("Xrdr", "Xqds", "Xqdb2", "Xvdr", "Xwds", "Xwdb2", "Xdsds", "Xdrdr", "Xqdsn", "Xwdsn", "Xdsdsn"),
            "Y": ("Ydr",),
            "Z": ("Zds", "Zdb2", "Zqn", "Zwn", "Zdsn"),
            "K": ("Kpn", "Kprop", "Kdb2"),
            "M": ("Mqn", "Mwn", "Mdsn", "Mds", "Mdb2"),
            "N": ("Nprop", "Ndr")}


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
        # Made once, used on every right-hand side (see the methods that use them): the
        # coefficients by equation, the rigid-body constants, the restoring forces' weights and
        # arms, the cross-flow constants.
        c = params.coefficients
        self._hydro = tuple(tuple(c[name] for name in _HYDRO[eq]) for eq in "XYZKMN")
        self._control = tuple(tuple(c[name] for name in _CONTROL[eq]) for eq in "XYZKMN")
        self._rigid = (params.mass, *params.r_bg, params.Ix, params.Iy, params.Iz, params.Ixy, params.Iyz,
                       params.Ixz)
        (xG, yG, zG), (xB, yB, zB), W, B = params.r_bg, params.r_bb, params.W, params.B
        self._arms = (W - B, xG * W - xB * B, yG * W - yB * B, zG * W - zB * B)
        self._cross_flow_k = (params.Cdy * params.Hx, params.Cdz * params.Bx)

    # ------------------------------------------------------------------ inputs
    def saturate(self, u) -> tuple[float, ...]:
        """Clamp the five inputs to the actuator limits (what the physical plant does)."""
        (l0, l1, l2, l3, l4), (h0, h1, h2, h3, h4) = self._lower, self._upper
        u0, u1, u2, u3, u4 = map(float, u)      # unrolled, without calls to min and max: on every RK4 stage
        return (l0 if u0 < l0 else h0 if u0 > h0 else u0, l1 if u1 < l1 else h1 if u1 > h1 else u1,
                l2 if u2 < l2 else h2 if u2 > h2 else u2, l3 if u3 < l3 else h3 if u3 > h3 else u3,
                l4 if u4 < l4 else h4 if u4 > h4 else u4)

    # ------------------------------------------------------------------ dynamics
    def nu_dot(self, nu, phi: float, theta: float, psi: float, u, saturate: bool = True) -> list[float]:
        """d/dt [u, v, w, p, q, r] = Dnu_c + M^-1 (tau_control + tau_h + tau_cf + tau_hs)."""
        uu, v, w, p, q, r = map(float, nu)
        return self._nu_dot(uu, v, w, p, q, r, float(phi), float(theta), float(psi),
                            self.saturate(u) if saturate else tuple(map(float, u)))

    def _nu_dot(self, uu, v, w, p, q, r, phi, theta, psi, u) -> list[float]:
        """:meth:`nu_dot` on floats, the inputs ``u`` as given (five floats)."""
        delta_d, delta_b, delta_s, delta_r, n_rpm = u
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
        g1, g2, g3, g4, g5, g6 = self._restoring(phi, theta)
        half_rho = 0.5 * self.params.rho

        t0 = tau1 + X_h - g1
        t1 = tau2 + Y_h - half_rho * Cy - g2
        t2 = tau3 + Z_h - half_rho * Cz - g3
        t3 = tau4 + K_h - g4
        t4 = tau5 + M_h - half_rho * Cm - g5
        t5 = tau6 + N_h - half_rho * Cn - g6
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
        uses their sum 2 delta_b.  The coefficients come unpacked from ``_control`` (made in
        ``__init__``), the expressions as the model writes them.
        """
        r2, r3, r4 = self._r2, self._r3, self._r4
        (Xrdr, Xqds, Xqdb2, Xvdr, Xwds, Xwdb2, Xdsds, Xdrdr, Xqdsn, Xwdsn, Xdsdsn), (Ydr,), \
            (Zds, Zdb2, Zqn, Zwn, Zdsn), (Kpn, Kprop, Kdb2), (Mqn, Mwn, Mdsn, Mds, Mdb2), (Nprop, Ndr) = self._control
        delta_d, delta_b, delta_s, delta_r = surfaces
        db_sum = 2.0 * delta_b
        ur2 = ur * ur
        tau1 = (r3 * (Xrdr * ur * r * delta_r + (Xqds * delta_s + Xqdb2 * db_sum) * ur * q)
                + r2 * (Xvdr * ur * vr * delta_r + (Xwds * delta_s + Xwdb2 * db_sum) * ur * wr
                        + (Xdsds * delta_s ** 2 + Xdrdr * delta_r ** 2) * ur2)
                + r3 * Xqdsn * ur * q * delta_s * eps
                + r2 * (Xwdsn * ur * wr * delta_s + Xdsdsn * ur2 * delta_s ** 2) * eps
                + r2 * ur2 * x_prop)
        tau2 = r2 * Ydr * ur2 * delta_r
        tau3 = (r2 * ur2 * (Zds * delta_s + Zdb2 * db_sum)
                + r3 * Zqn * ur * q * eps + r2 * (Zwn * ur * wr + Zdsn * ur2 * delta_s) * eps)
        tau4 = (r4 * Kpn * ur * p * eps + r3 * ur ** 3 * Kprop
                + r3 * ur2 * Kdb2 * db_sum
                + r3 * ur2 * self.params.Kdd * delta_d)
        tau5 = (r4 * Mqn * ur * q * eps + r3 * (Mwn * wr * ur + Mdsn * ur2 * delta_s) * eps
                + r3 * ur2 * (Mds * delta_s + Mdb2 * db_sum))
        tau6 = r3 * ur2 * Nprop + r3 * ur2 * Ndr * delta_r
        return tau1, tau2, tau3, tau4, tau5, tau6

    def _cross_flow(self, vr: float, wr: float, q: float, r: float) -> tuple[float, float, float, float]:
        """Cross-flow drag sums (Cy, Cz, Cm, Cn) over the strips (Healey & Lienard 1993, as published
        incl. B3/B4); the forces are -rho/2 times them."""
        Cdy_Hx, Cdz_Bx = self._cross_flow_k
        dx, sqrt = self._dx, math.sqrt
        Cy = Cz = Cm = Cn = 0.0
        for xl in self._strips:
            a = vr + xl * r
            b = wr - xl * q
            ucf = sqrt(a * a + b * b) + 1e-6
            k = dx * (Cdy_Hx * a * a + Cdz_Bx * b * b) / ucf
            ka = k * a
            Cy += ka
            Cz += k * b
            Cm += k * (wr + xl * q) * xl
            Cn += ka * xl
        return Cy, Cz, Cm, Cn

    def _restoring(self, phi: float, theta: float) -> tuple[float, ...]:
        """Restoring forces g(phi, theta) (MSS gvect); tau_hs = -g.  ``_arms``: W - B and the
        moments' arms xG W - xB B, yG W - yB B, zG W - zB B."""
        WB, xWB, yWB, zWB = self._arms
        s_phi, c_phi = math.sin(phi), math.cos(phi)
        s_theta, c_theta = math.sin(theta), math.cos(theta)
        return (
            WB * s_theta,
            -WB * c_theta * s_phi,
            -WB * c_theta * c_phi,
            -yWB * c_theta * c_phi + zWB * c_theta * s_phi,
            zWB * s_theta + xWB * c_theta * c_phi,
            -xWB * c_theta * s_phi - yWB * s_theta,
        )

    def _hydro_coriolis(self, ur, vr, wr, p, q, r) -> tuple[float, ...]:
        """Hydrodynamic and rigid-body Coriolis terms (X_h ... N_h), with the sign corrections
        B1 (heave) and B2 (pitch) of the vehicle-model notes applied.  The coefficients come
        unpacked from ``_hydro`` (made in ``__init__``), the expressions as the model writes them."""
        r2, r3, r4, r5 = self._r2, self._r3, self._r4, self._r5
        (Xvv, Xww, Xvr, Xwq, Xvp, Xqq, Xrr, Xpr, Xpp), (Yv, Yvw, Yp, Yr, Yvq, Ywp, Ywr, Ypq, Yqr), \
            (Zw, Zvv, Zq, Zvp, Zvr, Zpp, Zpr, Zrr), (Kv, Kvw, Kp, Kr, Kvq, Kwp, Kwr, Kpq, Kqr), \
            (Muw, Mvv, Muq, Mvp, Mvr, Mpp, Mpr, Mrr), (Nv, Nvw, Np, Nr, Nvq, Nwp, Nwr, Npq, Nqr) = self._hydro
        m, xG, yG, zG, Ix, Iy, Iz, Ixy, Iyz, Ixz = self._rigid
        L = self.params.L
        mp = m / r3
        X_h = (r2 * (Xvv * vr ** 2 + Xww * wr ** 2)
               + r3 * ((mp + Xvr) * vr * r + (Xwq - mp) * wr * q + Xvp * vr * p)
               + r4 * ((mp * xG / L + Xqq) * q ** 2 + (mp * xG / L + Xrr) * r ** 2
                       - mp * yG / L * p * q + (Xpr - mp * zG / L) * p * r + Xpp * p ** 2))
        Y_h = (r2 * (Yv * ur * vr + Yvw * vr * wr)
               + r3 * (Yp * ur * p + Yr * ur * r + Yvq * vr * q + Ywp * wr * p + Ywr * wr * r)
               + r4 * (Ypq * p * q + Yqr * q * r)
               - m * (ur * r - wr * p + xG * p * q - yG * (p ** 2 + r ** 2) + zG * q * r))
        Z_h = (r2 * (Zw * wr * ur + Zvv * vr ** 2)
               + r3 * (Zq * ur * q + Zvp * vr * p + Zvr * vr * r)
               + r4 * (Zpp * p ** 2 + Zpr * p * r + Zrr * r ** 2)
               - m * (vr * p - ur * q + xG * p * r + yG * q * r - zG * (p ** 2 + q ** 2)))       # B1
        K_h = (r3 * (Kv * ur * vr + Kvw * vr * wr)
               + r4 * (Kp * ur * p + Kr * ur * r + Kvq * vr * q + Kwp * wr * p + Kwr * wr * r)
               + r5 * (Kpq * p * q + Kqr * q * r)
               + (Iy - Iz) * q * r - Ixy * p * r - (r ** 2 - q ** 2) * Iyz + Ixz * p * q
               - m * (yG * (vr * p - ur * q) - zG * (ur * r - wr * p)))
        M_h = (r3 * (Muw * ur * wr + Mvv * vr ** 2)
               + r4 * (Muq * ur * q + Mvp * vr * p + Mvr * vr * r)
               + r5 * (Mpp * p ** 2 + Mpr * p * r + Mrr * r ** 2)
               + (Iz - Ix) * p * r                                                              # B2
               + Ixy * q * r - Iyz * p * q - (p ** 2 - r ** 2) * Ixz
               + m * (xG * (vr * p - ur * q) - zG * (wr * q - vr * r)))
        N_h = (r3 * (Nv * ur * vr + Nvw * vr * wr)
               + r4 * (Np * ur * p + Nr * ur * r + Nvq * vr * q + Nwp * wr * p + Nwr * wr * r)
               + r5 * (Npq * p * q + Nqr * q * r)
               + (Ix - Iy) * p * q + (p ** 2 - q ** 2) * Ixy + Iyz * p * r - Ixz * q * r
               - m * (xG * (ur * r - wr * p) - yG * (wr * q - vr * r)))
        return X_h, Y_h, Z_h, K_h, M_h, N_h

    def derivatives(self, x, u, saturate: bool = True) -> np.ndarray:
        """f(x, u) of the 12-state plant: [nu_dot; R(lambda) v; Q(lambda) omega] (eq. 21)."""
        return np.array(self._f([float(a) for a in x], self.saturate(u) if saturate else tuple(map(float, u))))

    def __call__(self, t: float, x, u) -> np.ndarray:
        """``f(t, x, u)`` signature for ODE solvers (time invariant)."""
        return self.derivatives(x, u)

    def _f(self, x: list, u) -> list:
        """The right-hand side on plain floats, the inputs five floats as given (no saturation)."""
        uu, v, w, p, q, r, _, _, _, phi, theta, psi = x
        return self._nu_dot(uu, v, w, p, q, r, phi, theta, psi, u) + kinematics_rates(x[0:6], phi, theta, psi)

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
    half, sixth = 0.5 * dt, dt / 6.0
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
        k2 = f([a + half * b for a, b in zip(y, k1)], u_mid)
        k3 = f([a + half * b for a, b in zip(y, k2)], u_mid)
        k4 = f([a + dt * b for a, b in zip(y, k3)], u_end)
        y = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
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
