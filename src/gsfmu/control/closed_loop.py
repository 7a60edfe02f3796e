"""In-process closed loops of the plant and the controller, for analysis and as references.

- :class:`HelixReference`: the commands that make a trim's helix the reference.
- :func:`simulate_continuous`: plant + continuous law (eq. 70) in one ``solve_ivp``;
  :func:`monolithic`, the same on a co-simulation's time axis (its accuracy anchor).
- :func:`simulate_discrete`: plant + incremental law sampled every h (Gauss-Seidel: the
  controller sees the plant at t_k, then the plant advances with u_k over [t_k, t_k + h]).
- :func:`closed_loop_linearization`: Theorem 5.2's trajectory-compensated linearization;
  :func:`closed_loop_io_linearization` adds the command inputs (Theorem 5.2 (ii)).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp

from gsfmu.control.controller import ContinuousController, DiscreteController, Reference
from gsfmu.control.plant import augmented_plant
from gsfmu.model.kinematics import pose_from_error, rotation, skew
from gsfmu.model.linearize import error_dynamics
from gsfmu.model.trim import Trim
from gsfmu.model.vehicle import Vehicle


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
    with ``y`` = [x (12); c], c the controller's state (u (5) for the state-feedback law;
    [x_c1; u] for :class:`gsfmu.control.dynamic_controller.ContinuousDynamicController`,
    whose filter state starts at 0).

    Parameters
    ----------
    vehicle : Vehicle
        The plant.
    controller : ContinuousController
        The law.
    reference : callable
        ``reference(t)`` (s) to a :class:`gsfmu.control.controller.Reference` with ``p_dot``.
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
        ``t`` (N,) in s, ``y`` (12 + controller.n_state, N).

    Raises
    ------
    RuntimeError
        The integration failed.
    """
    def rhs(t, y):
        x, c = y[:12], y[12:]
        f = vehicle.derivatives(x, c[-5:])
        dc = controller.rate(x, c, f[:6], reference(t))
        return np.concatenate([f, dc])

    c0 = np.zeros(controller.n_state)
    c0[-5:] = u0
    sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([x0, c0]), method="DOP853", rtol=rtol, atol=atol,
                    t_eval=t_eval)
    if not sol.success:
        raise RuntimeError(f"closed-loop integration failed: {sol.message}")
    return sol


def monolithic(vehicle: Vehicle, controller: ContinuousController, reference, x0, u0, t0: float,
               t_stop: float, t_eval, rtol: float = 1e-9):
    """The accuracy anchor of a co-simulation: plant + continuous-time law (eq. 70) in one
    solve_ivp (:func:`simulate_continuous`, rtol = atol = ``rtol``) from ``t0`` to
    ``t_stop``; :func:`gsfmu.cosim.wiring.anchor_problem` gives every argument but
    ``t_eval`` and ``rtol`` for a scenario, with the co-simulation's initial conditions and gains.

    Parameters
    ----------
    vehicle : Vehicle
        The plant.
    controller : ContinuousController
        The law.
    reference : callable
        ``reference(t)`` to a :class:`gsfmu.control.controller.Reference`, called with the
        solver's time, which runs from 0 (``t - t0``).
    x0 : (12,) array_like
        Initial plant state (m/s, rad/s, m, rad).
    u0 : (5,) array_like
        Initial commands (rad x 4, rpm).
    t0, t_stop : float
        Start and stop time, s.
    t_eval : (n,) array_like
        Output times, s (absolute: from ``t0``).
    rtol : float
        Relative and absolute tolerance of the solver.

    Returns
    -------
    t : (n,) array
        Times, s.
    x : (n, 12) array
        Plant states (m/s, rad/s, m, rad).
    u : (n, 5) array
        Commands (rad x 4, rpm).
    """
    sol = simulate_continuous(vehicle, controller, reference, x0, u0, t_stop - t0,
                              t_eval=np.asarray(t_eval) - t0, rtol=rtol, atol=rtol)
    return sol.t + t0, sol.y[:12].T, sol.y[-5:].T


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
        ``reference(t)`` (s) to a :class:`gsfmu.control.controller.Reference`.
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


def _loop_rhs(trim: Trim, controller: ContinuousController, vehicle: Vehicle, t: float, psi0: float):
    """F(z, r): d/dt of z = [x_E (eq. 59); c - c_C] for the plant + continuous law about the
    trim's helix, with the reference perturbed by r = [dp_R (3), dpsi_R, dp_dot_R (3), dpsi_dot_R];
    c is the controller's state, whose last five entries are u (c_C: u_C there, 0 before)."""
    ref = HelixReference(trim, (0.0, 0.0, 0.0), psi0)(t)
    u_C = np.asarray(trim.inputs, float)
    lam_C = np.array([trim.phi, trim.theta, psi0 + trim.eta.yaw_rate * t])

    c_C = np.zeros(controller.n_state)
    c_C[-5:] = u_C

    def F(z, r=np.zeros(8)):
        x_E, c = z[:12], c_C + z[12:]
        u = c[-5:]
        p, lam = pose_from_error(x_E[6:12], ref.p, lam_C, "eq59")
        x = np.concatenate([trim.nu + x_E[:6], p, lam])
        dx_E = error_dynamics(x_E, u, trim, vehicle, t=t, coords="eq59", psi0=psi0)
        nu_dot = vehicle.nu_dot(x[:6], lam[0], lam[1], lam[2], u, saturate=False)
        ref_r = replace(ref, p=ref.p + r[0:3], psi=ref.psi + r[3], p_dot=ref.p_dot + r[4:7],
                        yaw_rate=ref.yaw_rate + r[7])
        dc = controller.rate(x, c, nu_dot, ref_r)
        return np.concatenate([dx_E, dc])
    return F, ref, lam_C


def _state_scale(trim: Trim, n: int = 17) -> np.ndarray:
    scale = np.ones(n)
    scale[n - 1] = max(1.0, abs(float(trim.inputs[4])))          # rpm
    return scale


def closed_loop_linearization(trim: Trim, controller: ContinuousController, vehicle: Vehicle,
                              t: float = 0.0, psi0: float = 0.0, step: float = 6e-6) -> np.ndarray:
    """Jacobian of the nonlinear closed loop (plant + continuous law with exact derivatives)
    about the trim's helix, in trajectory-compensated coordinates [x_E (eq. 59); c - c_C]
    (c the controller's state: u for the state-feedback law, 17 x 17), by central
    differences.  Theorem 5.2: its eigenvalues are those of A + B2 K; Theorem 5.1 those of
    the frozen dynamic design (:func:`gsfmu.control.dynamic_design.command_closed_loop`).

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
        Central-difference step (scaled per state).

    Returns
    -------
    (n, n) array
        Jacobian in [x_E (12); c - c_C], n = 12 + controller.n_state.
    """
    F, _, _ = _loop_rhs(trim, controller, vehicle, t, psi0)
    n = 12 + controller.n_state
    scale = _state_scale(trim, n)
    J = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = step * scale[j]
        J[:, j] = (F(e) - F(-e)) / (2 * e[j])
    return J


def _richardson_jacobian(f, n: int, scale, step: float, levels: int = 3) -> np.ndarray:
    """Jacobian of f at 0 by central differences at steps step * scale / 2^i, Richardson-
    extrapolated over ``levels`` halvings (error O(step^levels) also where f is only
    piecewise smooth, e.g. at a node of the multilinear gain interpolation)."""
    cols = []
    for j in range(n):
        D = []
        for i in range(levels):
            e = np.zeros(n)
            e[j] = step * scale[j] / 2 ** i
            D.append((f(e) - f(-e)) / (2 * e[j]))
        for k in range(1, levels):                       # eliminate step^k, k = 1, 2, ...
            D = [(2 ** k * D[i + 1] - D[i]) / (2 ** k - 1) for i in range(len(D) - 1)]
        cols.append(D[0])
    return np.column_stack(cols)


@dataclass(frozen=True)
class LoopLinearization:
    """Linearization of the nonlinear loop with its command inputs at one point of the helix:
    z' = J z + B0 r + B1 r', z = [x_E (eq. 59); c - c_C] (c the controller's state),
    r = [dp_R (3); dpsi_R] (the reference perturbations; the law also reads their rates
    p_dot_R and psi_dot_R)."""
    J: np.ndarray        # n x n, n = 12 + the controller's states
    B0: np.ndarray       # n x 4
    B1: np.ndarray       # n x 4
    R_C: np.ndarray      # R(lambda_C(t))
    omega_C: np.ndarray  # body rates of the trim

    def transfer(self, omega) -> np.ndarray:
        """Trajectory-compensated responses x_kinE(j omega) to v = [zeta_p (3); dpsi_R], array
        (len(omega), 6, 4).  The position command is dp_R = R_C(t) zeta_p (eq. 56), so
        dp_dot_R = R_C (zeta_p' + S(omega_C) zeta_p); psi_R's frame does not rotate."""
        s = 1j * np.atleast_1d(np.asarray(omega, float))[:, None, None]
        P0 = self.B0[:, :3] @ self.R_C + self.B1[:, :3] @ self.R_C @ skew(self.omega_C)
        B0 = np.hstack([P0, self.B0[:, 3:]])
        B1 = np.hstack([self.B1[:, :3] @ self.R_C, self.B1[:, 3:]])
        H = np.linalg.solve(s * np.eye(self.J.shape[0]) - self.J, B0 + s * B1)
        return H[:, 6:12, :]


def closed_loop_io_linearization(trim: Trim, controller: ContinuousController, vehicle: Vehicle,
                                 t: float = 0.0, psi0: float = 0.0, step: float = 1e-4) -> LoopLinearization:
    """:func:`closed_loop_linearization` with the command inputs (Theorem 5.2 (ii)), by
    Richardson-extrapolated central differences (accurate to ~1e-10, nodes included).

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
        First central-difference step of the Richardson sequence.

    Returns
    -------
    LoopLinearization
    """
    F, ref, lam_C = _loop_rhs(trim, controller, vehicle, t, psi0)
    n = 12 + controller.n_state
    zero_z, zero8 = np.zeros(n), np.zeros(8)
    J = _richardson_jacobian(lambda z: F(z, zero8), n, _state_scale(trim, n), step)
    Br = _richardson_jacobian(lambda r: F(zero_z, r), 8, np.ones(8), step)
    return LoopLinearization(J=J, B0=Br[:, 0:4], B1=Br[:, 4:8], R_C=rotation(lam_C), omega_C=np.asarray(trim.omega, float))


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
