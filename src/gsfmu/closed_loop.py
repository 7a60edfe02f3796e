"""In-process closed loops of the plant and the controller, for analysis and as references.

- :class:`HelixReference`: the commands that make a trim's helix the reference.
- :func:`simulate_continuous`: plant + continuous law (eq. 70) in one ``solve_ivp``.
- :func:`simulate_discrete`: plant + incremental law sampled every h (Gauss-Seidel: the
  controller sees the plant at t_k, then the plant advances with u_k over [t_k, t_k + h]).
- :func:`closed_loop_linearization`: Theorem 5.2's trajectory-compensated linearization.
- :func:`sampled_loop_matrix`: the linear sampled loop of the design model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from .controller import ContinuousController, DiscreteController, Reference
from .kinematics import pose_from_error, rotation
from .linearize import error_dynamics
from .synthesis import S1, S2, augmented_plant
from .trim import Trim
from .vehicle import Vehicle


@dataclass(frozen=True)
class HelixReference:
    """p_R(t), psi_R(t), psi_dot_R of the trim's helix started at p0 with heading psi0.

    Attributes
    ----------
    trim : Trim
        The helix.
    p0 : (3,) tuple
        Start position, m (NED).
    psi0 : float
        Start heading, rad.
    """
    trim: Trim
    p0: tuple = (0.0, 0.0, 0.0)
    psi0: float = 0.0

    def __call__(self, t: float) -> Reference:
        p, lam = self.trim.helix(t, p0=self.p0, psi0=self.psi0)
        p_dot = rotation(lam) @ self.trim.v
        e = self.trim.eta
        return Reference(p=p, psi=float(lam[2]), yaw_rate=e.yaw_rate, p_dot=p_dot,
                         eta=(e.speed, e.yaw_rate, e.gamma), yaw_integral=e.yaw_rate * t)


def simulate_continuous(vehicle: Vehicle, controller: ContinuousController, reference, x0, u0,
                        t_end: float, t_eval=None, rtol: float = 1e-9, atol: float = 1e-9):
    """Plant (saturating its inputs) + continuous controller; returns the solve_ivp result
    with ``y`` = [x (12); u (5)].

    Parameters
    ----------
    vehicle : Vehicle
        The plant.
    controller : ContinuousController
        The law.
    reference : callable
        ``reference(t)`` (s) to a :class:`gsfmu.controller.Reference` with ``p_dot``.
    x0 : (12,) array_like
        Initial plant state (m/s, rad/s, m, rad).
    u0 : (5,) array_like
        Initial commands (rad x 4, rpm).
    t_end : float
        End time, s.
    t_eval : (N,) array_like, optional
        Output times, s (default: the solver's).
    rtol, atol : float
        Solver tolerances (DOP853).

    Returns
    -------
    scipy.integrate.OdeResult
        ``t`` (N,) in s, ``y`` (17, N).

    Raises
    ------
    RuntimeError
        The integration failed.
    """
    def rhs(t, y):
        x, u = y[:12], y[12:]
        f = vehicle.derivatives(x, u)
        du = controller.rate(x, u, f[:6], reference(t))
        return np.concatenate([f, du])

    sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([x0, u0]), method="DOP853", rtol=rtol, atol=atol,
                    t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"closed-loop integration failed: {sol.message}")
    return sol


def simulate_discrete(vehicle: Vehicle, controller: DiscreteController, reference, x0, t_end: float,
                      h: float, max_substep: float = 0.005, extrapolation: int = 0):
    """Sampled loop at communication step h; returns (t, x, u) arrays.  ``extrapolation``
    0: u_k held on [t_k, t_k+1); 1: the ramp u_k + (u_k - u_k-1) / h (t - t_k) (what
    AuvPlant.fmu does with input.extrapolation = 1).

    Parameters
    ----------
    vehicle : Vehicle
        The plant.
    controller : DiscreteController
        The law (reset to its initial commands by the caller).
    reference : callable
        ``reference(t)`` (s) to a :class:`gsfmu.controller.Reference`.
    x0 : (12,) array_like
        Initial plant state (m/s, rad/s, m, rad).
    t_end : float
        End time, s.
    h : float
        Communication step, s.
    max_substep : float
        Largest RK4 substep of the plant, s.
    extrapolation : {0, 1}
        Input held (0) or ramped (1) over a step.

    Returns
    -------
    t : (n + 1,) array
        Times, s.
    x : (n + 1, 12) array
        Plant states.
    u : (n + 1, 5) array
        Commands (rad x 4, rpm).
    """
    n = int(round(t_end / h))
    ts = np.arange(n + 1) * h
    xs = np.empty((n + 1, 12))
    us = np.empty((n + 1, 5))
    x = np.asarray(x0, float)
    for k, t in enumerate(ts):
        xs[k] = x
        u = controller.step(t, x[0:6], x[6:9], x[9:12], reference(t))
        us[k] = u
        if k < n:
            rate = (u - us[k - 1]) / h if extrapolation and k > 0 else None
            x = np.array(vehicle.integrate(x, u, h, max_substep, u_rate=rate))
    return ts, xs, us


def closed_loop_linearization(trim: Trim, controller: ContinuousController, vehicle: Vehicle,
                              t: float = 0.0, psi0: float = 0.0, step: float = 6e-6) -> np.ndarray:
    """17 x 17 Jacobian of the nonlinear closed loop (plant + continuous law with exact
    derivatives) about the trim's helix, in trajectory-compensated coordinates
    [x_E (eq. 59); u - u_C].  Theorem 5.2: its eigenvalues are those of A + B2 K.

    Parameters
    ----------
    trim : Trim
        The helix.
    controller : ContinuousController
        The law.
    vehicle : Vehicle
        The plant.
    t : float
        Time on the helix, s.
    psi0 : float
        Helix heading at t = 0, rad.
    step : float
        Central-difference step (times max(1, n_C) on the rpm input).

    Returns
    -------
    (17, 17) array
        Jacobian in [x_E (12); u - u_C (5)].
    """
    ref = HelixReference(trim, (0.0, 0.0, 0.0), psi0)(t)
    u_C = np.asarray(trim.inputs, float)
    lam_C = np.array([trim.phi, trim.theta, psi0 + trim.eta.yaw_rate * t])

    def F(z):
        x_E, u = z[:12], u_C + z[12:]
        p, lam = pose_from_error(x_E[6:12], ref.p, lam_C, "eq59")
        x = np.concatenate([trim.nu + x_E[:6], p, lam])
        dx_E = error_dynamics(x_E, u, trim, vehicle, t=t, coords="eq59", psi0=psi0)
        nu_dot = vehicle.nu_dot(x[:6], lam[0], lam[1], lam[2], u, saturate=False)
        du = controller.rate(x, u, nu_dot, ref)
        return np.concatenate([dx_E, du])

    scale = np.ones(17)
    scale[16] = max(1.0, abs(u_C[4]))            # rpm
    J = np.empty((17, 17))
    for j in range(17):
        e = np.zeros(17)
        e[j] = step * scale[j]
        J[:, j] = (F(e) - F(-e)) / (2 * e[j])
    return J


def design_closed_loop(lin, K) -> np.ndarray:
    """A + B2 K of the integrator-augmented design model (eq. 44 with state feedback).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    K : (5, 17) array
        State-feedback gain.

    Returns
    -------
    (17, 17) array
    """
    A, B2 = augmented_plant(lin)
    return A + B2 @ K


def sampled_loop_matrix(lin, K, h: float) -> np.ndarray:
    """Transition matrix of the design model (ZOH over h) in closed loop with the linear
    incremental law u_k = u_{k-1} + K_x (x_k - x_{k-1}) + h K3 (S1 x_kin,k + S2 u_{k-1}).
    State [x_k; x_{k-1}; u_{k-1}] (12 + 12 + 5).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    K : (5, 17) array
        Gain; K[:, :12] on x, K[:, 12:] the integrator gain K3.
    h : float
        Sampling period, s.

    Returns
    -------
    (29, 29) array
    """
    Ap, Bp = lin.A, lin.B
    n, m = Ap.shape[0], Bp.shape[1]
    E = scipy.linalg.expm(np.block([[Ap, Bp], [np.zeros((m, n + m))]]) * h)
    Phi, Gam = E[:n, :n], E[:n, n:]
    Kx, K3 = K[:, :12], K[:, 12:]
    S1e = np.hstack([np.zeros((5, 6)), S1])
    Ga = Kx + h * K3 @ S1e
    Gb = -Kx
    Gc = np.eye(m) + h * K3 @ S2
    eye, Z = np.eye(n), np.zeros((n, n))
    return np.block([[Phi + Gam @ Ga, Gam @ Gb, Gam @ Gc],
                     [eye, Z, np.zeros((n, m))],
                     [Ga, Gb, Gc]])
