"""The gain-scheduled D-methodology controller (paper eq. 58, simplified as eq. 70).

External commands are only the reference position p_R, heading psi_R and yaw rate
psi_dot_R (plus, when scheduling on the reference, its eta_R); no trim value is ever
given to the controller: the integrators at the plant input find u_C themselves.

Tracking errors (eq. 59 coordinates, roll reference 0):
    e_p   = R(lambda)^T (p - p_R)                               body-frame position error
    e_phi = phi - sin(theta) wrap(psi - psi_R)                  row 1 of Q^-1 (lambda - lambda_R)
    tau   = omega - Q(lambda)^-1 [0, 0, psi_dot_R]              replaces d/dt lambda_E (eq. 70)
    e_I   = S1 [e_p; e_phi] + S2 u = [e_p; e_phi; delta_b]       integrator input

Continuous law (analysis):   u' = K1 nu' + K2 [e_p'; tau] + K3 e_I,   gains K(eta).
Discrete incremental law for a step h (control notes 3.5):
    u_k = sat(u_{k-1} + K1 (nu_k - nu_{k-1}) + K2 [Delta e_p; Delta lambda] + h K3 e_I(u_{k-1}))
with Delta lambda = Q^-1(lambda_mid) (Delta lambda_k - [0, 0, Delta I_R]), the increment of
the integral of tau, where I_R = int psi_dot_R dt is given by the reference: like eq. 70,
the derivative path sees only the commanded yaw rate, so a jump of psi_R (e.g. a new
segment's sideslip offset) enters only through e_phi.  The reference's own integral is
exact for any reference and any sampling: h psi_dot_R,k-1 is exact only for yaw rates
that are constant between samples, and a trapezoid only for continuous ones (ramped
joints have both kinds of piece).
Saturating the accumulated u at the actuator limits is the anti-windup (the integrators
are the commands).

The derivative path of the discrete law comes in two forms (``derivative``), with the same
continuous limit, eq. (70):
    "difference"  [Delta e_p; Delta lambda] from differences of the measured pose (above);
    "kinematic"   the same increments as integrals of the kinematic rates of Section 5.1
                  (property 9 after Theorem 5.1: the derivatives from the on-board velocity
                  and rate sensors), by the trapezoid rule over the step:
        Delta e_p = h/2 [(v - S(omega) e_p)_k + (v - S(omega) e_p)_k-1] - R_m^T (p_R,k - p_R,k-1)
        Delta lambda = h/2 (omega_k + omega_k-1) - Q^-1(lambda_mid) [0, 0, Delta I_R]
    with R_m = (R(lambda_k) + R(lambda_k-1)) / 2: e_p' = v - S(omega) e_p - R^T p_dot_R and
    tau of eq. (70) integrated.  On a smooth motion the two agree to O(h^3) per step
    (both are second-order quadratures of the same integral), so they have the same
    linearization as h -> 0; they differ in what a measurement error does: the difference
    passes the position noise of each sample to the command (K2 Delta e_p), the kinematic
    form only through h S(omega) e_p and the integrators (h K3 e_I).  K1 Delta nu is the same
    in both (the accelerations are not measured).

A gain table designed for a plant with actuator dynamics (:mod:`gsfmu.model.actuators`) has a
fifth block Ka on the actual actuator positions a: the law adds Ka a' (continuous) or
Ka (a_k - a_{k-1}) (discrete), from the measured positions; u is then the actuator command.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gsfmu.control.schedule import GainSchedule, eta_from_state
from gsfmu.model.kinematics import euler_rate_inv, rotation, skew, wrap_angle
from gsfmu.model.params import InputLimits

SCHEDULE_ON = ("measured", "reference")
DERIVATIVES = ("difference", "kinematic")      # the discrete law's derivative path (module docstring)
# How the plant is driven between communication points, as the gain table's h_max names them
# (gsfmu.control.analysis.COUPLINGS): commands ramped from the last two points, or held.
STEP_COUPLINGS = ("extrapolated", "held")


@dataclass(frozen=True)
class Reference:
    """Commands at one instant: p_R (m), psi_R (rad), psi_dot_R (rad/s); p_dot_R (m/s) is
    needed by the continuous law only, ``yaw_integral`` I_R = int psi_dot_R dt (rad, from
    any fixed origin) by the discrete law only; eta_R only when scheduling on the reference.

    Attributes
    ----------
    p : (3,) array
        p_R, NED position, m.
    psi : float
        psi_R, heading, rad.
    yaw_rate : float
        psi_dot_R, rad/s.
    p_dot : (3,) array or None
        p_dot_R, NED velocity, m/s.
    eta : tuple of 3 float or None
        eta_R = (V (m/s), yaw rate (rad/s), gamma (rad)).
    yaw_integral : float or None
        I_R, rad.
    """
    p: np.ndarray
    psi: float
    yaw_rate: float
    p_dot: np.ndarray | None = None
    eta: tuple[float, float, float] | None = None
    yaw_integral: float | None = None


def tracking_errors(p, lam, p_R, psi_R) -> tuple[np.ndarray, float]:
    """(e_p, e_phi) of the module docstring.

    Parameters
    ----------
    p : (3,) array_like
        NED position, m.
    lam : (3,) array_like
        [phi, theta, psi], rad.
    p_R : (3,) array_like
        Reference position, m.
    psi_R : float
        Reference heading, rad.

    Returns
    -------
    e_p : (3,) array
        Body-frame position error, m.
    e_phi : float
        Roll error, rad.
    """
    R = rotation(lam)
    e_p = R.T @ (np.asarray(p, float) - np.asarray(p_R, float))
    e_phi = float(lam[0]) - math.sin(float(lam[1])) * wrap_angle(float(lam[2]) - float(psi_R))
    return e_p, e_phi


def derivative_increments(derivative: str, h: float, prev, cur) -> tuple[np.ndarray, np.ndarray]:
    """(Delta e_p, Delta lambda) of the discrete law over one step of h s (module docstring:
    "difference" or "kinematic").  ``prev`` and ``cur`` are the samples at t_k-1 and t_k, each
    (nu (6), e_p (3), lambda (3), p_R (3), I_R): measured velocities, position error and
    Euler angles, the reference position and yaw integral.

    Parameters
    ----------
    derivative : {"difference", "kinematic"}
    h : float
        t_k - t_k-1, s.
    prev, cur : tuple
        The two samples.

    Returns
    -------
    d_e_p : (3,) array
        m.
    d_att : (3,) array
        rad.
    """
    nu0, e_p0, lam0, p_R0, yaw_integral0 = prev
    nu, e_p, lam, p_R, yaw_integral = cur
    d_lam = lam - lam0
    d_lam[2] = wrap_angle(float(d_lam[2]))
    d_I = float(yaw_integral) - float(yaw_integral0)
    q_inv = euler_rate_inv(0.5 * (lam + lam0))
    if derivative == "difference":
        d_lam[2] -= d_I
        return e_p - e_p0, q_inv @ d_lam
    if derivative != "kinematic":
        raise ValueError(f"derivative must be one of {DERIVATIVES}, got {derivative!r}")
    rate = nu[:3] - np.cross(nu[3:], e_p)              # e_p' + R^T p_dot_R, at each sample
    rate0 = nu0[:3] - np.cross(nu0[3:], e_p0)
    R_m = 0.5 * (rotation(lam) + rotation(lam0))
    d_e_p = 0.5 * h * (rate + rate0) - R_m.T @ (np.asarray(p_R, float) - np.asarray(p_R0, float))
    d_att = 0.5 * h * (nu[3:] + nu0[3:]) - q_inv @ np.array([0.0, 0.0, d_I])
    return d_e_p, d_att


class _Scheduled:
    def __init__(self, schedule: GainSchedule, limits: InputLimits = InputLimits(), anti_windup: bool = True,
                 schedule_on: str = "measured"):
        if schedule_on not in SCHEDULE_ON:
            raise ValueError(f"schedule_on must be one of {SCHEDULE_ON}, got {schedule_on!r}")
        self.schedule = schedule
        self.lower = np.asarray(limits.lower, float)
        self.upper = np.asarray(limits.upper, float)
        self.anti_windup = anti_windup
        self.schedule_on = schedule_on

    def eta(self, nu, lam, ref: Reference):
        if self.schedule_on == "reference":
            if ref.eta is None:
                raise ValueError("schedule_on='reference' needs the reference eta (Reference.eta)")
            return ref.eta
        return eta_from_state(nu, lam)


class ContinuousController(_Scheduled):
    """Eq. (70) in continuous time with exact derivatives: the analysis form.

    Parameters
    ----------
    schedule : GainSchedule
        K(eta), (5, 17) per query.
    limits : InputLimits, optional
        Actuator limits for the anti-windup.
    anti_windup : bool, optional
        Stop integrating a command at its limit.
    schedule_on : {"measured", "reference"}, optional
        Schedule on eta from the state (:func:`gsfmu.control.schedule.eta_from_state`) or on the
        reference's eta_R.
    """

    n_state = 5          # the controller's state is the command u (the integrators at the plant input)

    def rate(self, x, u, nu_dot, ref: Reference, a_dot=None) -> np.ndarray:
        """u' given the plant state x (12), the command u (= the controller state), the exact
        nu' of the plant and the reference (with p_dot); ``a_dot``, the actual actuator
        positions' rates, is needed (only) by a table designed with actuators."""
        x = np.asarray(x, float)
        nu, p, lam = x[0:6], x[6:9], x[9:12]
        v, w = nu[:3], nu[3:]
        e_p, e_phi = tracking_errors(p, lam, ref.p, ref.psi)
        R = rotation(lam)
        e_p_dot = -skew(w) @ e_p + v - R.T @ np.asarray(ref.p_dot, float)
        tau = w - euler_rate_inv(lam) @ np.array([0.0, 0.0, ref.yaw_rate])
        K = self.schedule.gains(self.eta(nu, lam, ref))
        e_I = np.array([e_p[0], e_p[1], e_p[2], e_phi, u[1]])
        du = K[:, :6] @ np.asarray(nu_dot, float) + K[:, 6:12] @ np.concatenate([e_p_dot, tau]) + K[:, 12:17] @ e_I
        if K.shape[1] > 17:
            du = du + K[:, 17:] @ np.asarray(_needed(a_dot, "the actuator rates a_dot"), float)
        if self.anti_windup:
            u = np.asarray(u, float)
            du = np.where((u >= self.upper) & (du > 0) | (u <= self.lower) & (du < 0), 0.0, du)
        return du


class DiscreteController(_Scheduled):
    """The incremental law, sampled at communication points t_k of any spacing.

    ``reset(u0)`` sets the actuator commands the controller starts from; the first
    ``step`` only records the measurements (bumpless: zero increments), then each
    ``step(t_k, ...)`` returns u_k, with h = t_k - t_{k-1} the time since the previous
    sample.  ``state()`` / ``set_state()`` expose everything it remembers.

    Parameters
    ----------
    *args, **kw
        ``schedule``, ``limits``, ``anti_windup``, ``schedule_on`` as for
        :class:`ContinuousController`.
    u0 : (5,) array_like, optional
        Initial commands [delta_d, delta_b, delta_s, delta_r] (rad), n (rpm).
    derivative : {"difference", "kinematic"}, optional
        How the derivative path's [Delta e_p; Delta lambda] is formed (module docstring).
    """

    def __init__(self, *args, u0=(0.0, 0.0, 0.0, 0.0, 0.0), derivative: str = "difference", **kw):
        super().__init__(*args, **kw)
        if derivative not in DERIVATIVES:
            raise ValueError(f"derivative must be one of {DERIVATIVES}, got {derivative!r}")
        self.derivative = derivative
        self.reset(u0)

    def reset(self, u0) -> None:
        self.u = np.array(u0, dtype=float)
        if self.anti_windup:
            self.u = np.clip(self.u, self.lower, self.upper)
        self._prev = None             # (t, nu, e_p, lam, I_R, a, p_R) of the previous sample
        self.out_of_envelope_time = 0.0
        self.e_p = np.zeros(3)        # last body-frame position error (diagnostic)
        self.eta_k = (0.0, 0.0, 0.0)  # last scheduling variable (diagnostic)

    def increments(self, t: float, nu, p, lam, ref: Reference, actual=None):
        """Sample the measurements at time t; returns (h, derivative-path increment
        K1 dnu + K2 [de_p; d_att] (+ Ka da with actuators), integrator-path increment
        h K3 e_I), or None on the first sample.  ``actual``: the measured actuator
        positions, needed by a table designed with actuators.  Updates the remembered
        sample and the diagnostics, not u."""
        with_servos = self.schedule.table.actuators is not None
        a = np.asarray(_needed(actual, "the actual actuator positions"), float) if with_servos else None
        nu = np.asarray(nu, float)
        lam = np.asarray(lam, float)
        e_p, e_phi = tracking_errors(p, lam, ref.p, ref.psi)
        self.e_p = e_p
        self.eta_k = tuple(float(a) for a in self.eta(nu, lam, ref))
        prev = self._prev
        if prev is not None and not t > prev[0]:
            raise ValueError(f"controller sampled at t = {t} s, not after the previous sample ({prev[0]} s)")
        if ref.yaw_integral is None:
            raise ValueError("the discrete law needs the reference's yaw_integral (int psi_dot_R dt)")
        p_R = np.array(ref.p, dtype=float)
        self._prev = (float(t), nu, e_p, lam, float(ref.yaw_integral), a, p_R)
        if prev is None:
            return None
        t0, nu0, e_p0, lam0, yaw_integral0, a0, p_R0 = prev
        h = float(t) - t0
        d_e_p, d_att = derivative_increments(self.derivative, h, (nu0, e_p0, lam0, p_R0, yaw_integral0),
                                             (nu, e_p, lam, p_R, float(ref.yaw_integral)))
        K = self.schedule.gains(self.eta_k)
        if self.schedule.clamped:
            self.out_of_envelope_time += h
        e_I = np.array([e_p[0], e_p[1], e_p[2], e_phi, self.u[1]])
        d_path = K[:, :6] @ (nu - nu0) + K[:, 6:9] @ d_e_p + K[:, 9:12] @ d_att
        if with_servos:
            d_path = d_path + K[:, 17:] @ (a - a0)
        return h, d_path, h * (K[:, 12:17] @ e_I)

    def max_step(self, coupling: str = "extrapolated") -> float | None:
        """Largest communication step (s) for the step after the last sample: the gain
        table's h_max for ``coupling`` ("held" or "extrapolated": how the plant is driven
        between samples, gsfmu.control.analysis) at the last scheduling variable eta_k, the minimum
        over the grid nodes around it (:meth:`GainSchedule.h_max_at`); before the first
        sample, the minimum over the whole table.  None if the table has no h_max (format
        version 1)."""
        try:
            if self._prev is None:
                return self.schedule.h_max_min(coupling)
            return self.schedule.h_max_at(self.eta_k, coupling)
        except ValueError:
            return None

    def step(self, t: float, nu, p, lam, ref: Reference, actual=None) -> np.ndarray:
        """Sample the measurements (and, for a table designed with actuators, the actual
        actuator positions) at time t; returns u_k."""
        inc = self.increments(t, nu, p, lam, ref, actual)
        if inc is None:
            return self.u.copy()
        u = self.u + inc[1] + inc[2]
        if self.anti_windup:
            u = np.clip(u, self.lower, self.upper)
        self.u = u
        return u.copy()

    def state(self) -> dict:
        """Everything the controller remembers, as JSON-safe plain values."""
        pr = self._prev
        prev = None if pr is None else [pr[0], *(list(map(float, a)) for a in pr[1:4]), pr[4],
                                        None if pr[5] is None else list(map(float, pr[5])),
                                        list(map(float, pr[6]))]
        return {"u": [float(a) for a in self.u], "prev": prev, "out_of_envelope_time": self.out_of_envelope_time,
                "clamp_count": self.schedule.clamp_count, "e_p": [float(a) for a in self.e_p],
                "eta_k": list(self.eta_k)}

    def set_state(self, st: dict) -> None:
        self.u = np.array(st["u"], dtype=float)
        p = st["prev"]
        self._prev = None if p is None else (float(p[0]), np.array(p[1]), np.array(p[2]), np.array(p[3]), float(p[4]),
                                             None if p[5] is None else np.array(p[5], dtype=float),
                                             np.array(p[6], dtype=float))
        self.out_of_envelope_time = float(st["out_of_envelope_time"])
        self.schedule.clamp_count = int(st["clamp_count"])
        self.e_p = np.array(st["e_p"], dtype=float)
        self.eta_k = tuple(st["eta_k"])


def _needed(value, what: str):
    if value is None:
        raise ValueError(f"the gain table was designed for a plant with actuator dynamics: the law needs {what}")
    return value
