"""Design and analysis of the dynamic (output-feedback) controllers that
:mod:`gsfmu.control.dynamic_controller` runs: the observer-based controllers and their table,
the frozen loop of eq. (42) with its command, assumption A2, and the linearized sampled loop
with its h_max (docs/design.md, "Output feedback")."""
from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg

from gsfmu.control.analysis import discretized_plant, search_h_max, spectral_radius
from gsfmu.control.dynamic_controller import (N_PLANT, ControllerBlocks, ControllerTable, controller_blocks,
                                              measured_components, step_matrices)
from gsfmu.control.plant import augmented_plant
from gsfmu.control.schedule import GainTable
from gsfmu.control.spec import N_IN, N_X, S1, S2, DesignSpec, measurement_matrix


def observer_based(lin, K, measurement: str, spec=None, measurement_noise: float = 1.0,
                   dynamics_noise: float = 1.0) -> ControllerBlocks:
    """A full-order observer-based controller: the state-feedback gain K on a Kalman-filter
    estimate of the synthesis state (the separation design), x_K' = (A + B2 K - L C_y) x_K + L y,
    du = K x_K.  L = P C_y^T R^-1 from the filter Riccati equation with the process noise
    intensity diag(w state_scale^2), w = ``dynamics_noise`` on the six dynamic states [u v w p q r]
    and 1 on the others, and the measurement noise intensity ``measurement_noise``
    diag(C_y state_scale)^2: in the design's scales, an error of one scale unit on every state
    and every measurement, times the ratios.  A larger ``dynamics_noise`` trusts the model of the
    velocities less (the estimator follows the measured kinematics faster); a smaller
    ``measurement_noise`` trusts the sensors more.  The closed loop has the eigenvalues of
    A + B2 K and of A - L C_y.  The estimator is driven by the commands the plant gets:
    B_u = B2, so that a saturated command does not wind it up.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    K : (5, 17) array
        State-feedback gain of the integrator-augmented plant.
    measurement : str
        The measurement set.
    spec : DesignSpec, optional
        Its ``state_scale`` (default DesignSpec()).
    measurement_noise : float, optional
        Ratio of the measurement to the process noise intensity, > 0 (smaller: a faster
        estimator, a smaller h_max).
    dynamics_noise : float, optional
        Ratio of the dynamic states' process noise to the others', > 0.

    Returns
    -------
    ControllerBlocks
    """
    spec = spec or DesignSpec()
    A, B2 = augmented_plant(lin)
    C_y = measurement_matrix(measurement)
    Tx = np.asarray(spec.state_scale, float)
    for name, value in (("measurement_noise", measurement_noise), ("dynamics_noise", dynamics_noise)):
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")
    w = np.ones(N_X)
    w[:6] = dynamics_noise
    Q, R = np.diag(w * Tx ** 2), measurement_noise * np.diag((C_y @ Tx) ** 2)
    P = scipy.linalg.solve_continuous_are(A.T, C_y.T, Q, R)
    L = P @ C_y.T @ np.linalg.inv(R)
    return controller_blocks(A + B2 @ K - L @ C_y, L, np.asarray(K, float), np.zeros((N_IN, C_y.shape[0])),
                             measurement, B_u=B2)


def command_closed_loop(lin, blocks: ControllerBlocks):
    """The frozen loop of eq. (42) with its command: state [x (17); x_K], input zeta (6),
    entering as x_kinE - zeta in the measurements and the integrators.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    blocks : ControllerBlocks
        The frozen controller.

    Returns
    -------
    F : (17 + n_K, 17 + n_K) array
    B_zeta : (17 + n_K, 6) array
    """
    A, B2 = augmented_plant(lin)
    rows = list(blocks.measured) + list(range(N_PLANT, N_X))
    C_y = np.eye(N_X)[rows]
    B_K = np.hstack([blocks.B_m, blocks.B_I])
    D_K = np.hstack([blocks.D_m, blocks.D_I])
    F = np.block([[A + B2 @ D_K @ C_y, B2 @ blocks.C], [B_K @ C_y, blocks.A]])
    E = np.zeros((N_X, 6))
    E[6:12] = np.eye(6)                                   # zeta enters as x_kinE - zeta
    Bz = np.vstack([-B2 @ D_K @ C_y @ E, -B_K @ C_y @ E])
    Bz[12:N_X] -= S1
    return F, Bz


def assumption_a2_rcond(blocks: ControllerBlocks) -> float:
    """sigma_min / sigma_max of [[A_K, B_I], [C_K, D_I]]: assumption A2 at s = 0 (no
    transmission zero at the origin) holds, and the equilibrium x_c1 = 0, u = u_C is unique,
    when it is well above the rounding level (n_K + 5) eps.

    Parameters
    ----------
    blocks : ControllerBlocks
        The frozen controller.

    Returns
    -------
    float
    """
    s = np.linalg.svd(np.block([[blocks.A, blocks.B_I], [blocks.C, blocks.D_I]]), compute_uv=False)
    return float(s[-1] / s[0])


# observer_table's estimator (docs/design.md, "Output feedback": the choice, measured on both
# output-feedback S-manoeuvres).
DEFAULT_MEASUREMENT_NOISE = 0.03     # ratio of the measurement to the process noise
DEFAULT_DYNAMICS_NOISE = 300.0       # ratio of the dynamic states' process noise to the others'


def observer_table(state_table: GainTable, measurement: str = "no_body_velocities",
                   measurement_noise: float = DEFAULT_MEASUREMENT_NOISE,
                   dynamics_noise: float = DEFAULT_DYNAMICS_NOISE, vehicle=None) -> ControllerTable:
    """The output-feedback table of a state-feedback table: at every node the
    :func:`observer_based` controller on its gain, with the h_max of the sampled loop
    (:func:`dynamic_h_max`, margin ``sampled_decay_fraction`` decay_min of the table's
    specification) for held and ramped commands.

    Parameters
    ----------
    state_table : GainTable
        The state-feedback gains (no actuator dynamics).
    measurement : str
        The measurement set.
    measurement_noise, dynamics_noise : float
        :func:`observer_based`'s ratios.
    vehicle : Vehicle, optional
        The plant (default: the NPS AUV).

    Returns
    -------
    ControllerTable
    """
    from gsfmu.control.analysis import COUPLINGS
    from gsfmu.model.linearize import error_linearization
    from gsfmu.model.trim import trim_helix
    if state_table.actuators is not None:
        raise ValueError("observer_table: the state-feedback table was designed with actuator dynamics; "
                         "output feedback is designed for the 17-state plant only")
    spec = DesignSpec.from_dict(state_table.spec) if state_table.spec else DesignSpec()
    sigma = spec.sampled_decay_fraction * spec.decay_min
    measured = measured_components(measurement)
    G = np.zeros(state_table.K.shape[:3] + (N_X + N_IN, N_X + len(measured) + N_IN))
    points = []
    for rec in state_table.points:
        t0 = time.perf_counter()
        idx = tuple(rec["index"])
        lin = error_linearization(trim_helix(*rec["eta"], vehicle=vehicle), vehicle, coords="eq59")
        b = observer_based(lin, state_table.K[idx], measurement, spec, measurement_noise, dynamics_noise)
        G[idx] = b.stacked()
        ev = np.linalg.eigvals(command_closed_loop(lin, b)[0])
        points.append({"index": list(idx), "eta": list(rec["eta"]),
                       "h_max": {c: dynamic_h_max(lin, b, e, sigma) for c, e in COUPLINGS.items()},
                       "slowest_pole": float(-ev.real.max()), "fastest_pole": float(np.abs(ev).max()),
                       "a2_rcond": assumption_a2_rcond(b), "design_time_s": time.perf_counter() - t0})
    meta = {"design": "observer_based", "measurement_noise": measurement_noise, "dynamics_noise": dynamics_noise,
            "state_feedback": {"meta": state_table.meta, "spec": state_table.spec}}
    return ControllerTable(state_table.speeds, state_table.yaw_rates, state_table.gammas, G, N_X, measurement,
                           points, state_table.spec, meta)


# ---------------------------------------------------------------- the sampled loop

def sampled_dynamic_loop_matrix(lin, blocks: ControllerBlocks, h: float, extrapolation: int = 0) -> np.ndarray:
    """Transition matrix of the linearized sampled loop (plant + :class:`DiscreteDynamicController`)
    in [x_k; x_{k-1}; x_c1,k-1; u_{k-1}] (24 + n_K + 5 states), the plant driven over a step by
    u_k held (``extrapolation`` 0) or ramped from u_{k-1} (1), as
    :func:`gsfmu.control.analysis.sampled_loop_matrix` for the state-feedback law.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    blocks : ControllerBlocks
        The frozen controller.
    h : float
        Step, s.
    extrapolation : {0, 1}
        Held or ramped commands.

    Returns
    -------
    (29 + n_K, 29 + n_K) array
    """
    if extrapolation not in (0, 1):
        raise ValueError(f"extrapolation must be 0 or 1, got {extrapolation!r}")
    Phi, G0, G1p = discretized_plant(lin, h)
    n, m, nk = N_PLANT, N_IN, blocks.n_K
    Cm = np.eye(n)[list(blocks.measured)]
    S1e = np.hstack([np.zeros((m, 6)), S1])
    Pc, G1, G2 = step_matrices(blocks.A, h)
    # g = Bm Cm (x_k - x_k-1) + h B_I (S1e x_k + S2 u_k-1), likewise g_u with D: as [x_k, x_k-1, u_k-1] rows.
    g = np.hstack([blocks.B_m @ Cm + h * blocks.B_I @ S1e, -blocks.B_m @ Cm, h * blocks.B_I @ S2])
    gu = np.hstack([blocks.D_m @ Cm + h * blocks.D_I @ S1e, -blocks.D_m @ Cm, h * blocks.D_I @ S2])
    Z = np.zeros
    # u_k = u_k-1 + C (G1 x_c1 + G2 g / h) + g_u, x_c1,k = Pc x_c1 + G1 g / h, in [x_k, x_k-1, x_c1, u_k-1].
    Uk = np.hstack([(blocks.C @ G2 @ g + h * gu)[:, :2 * n] / h, blocks.C @ G1,
                    np.eye(m) + (blocks.C @ G2 @ g[:, 2 * n:] / h + gu[:, 2 * n:])])
    Xc = np.hstack([(G1 @ g[:, :2 * n]) / h, Pc, (G1 @ g[:, 2 * n:]) / h])
    Gu = G0 + extrapolation * G1p / h
    Gp = -extrapolation * G1p / h
    Xn = np.hstack([Phi, Z((n, n)), Z((n, nk)), Gp]) + Gu @ Uk
    return np.vstack([Xn, np.hstack([np.eye(n), Z((n, n + nk + m))]), Xc, Uk])


def dynamic_h_max(lin, blocks: ControllerBlocks, extrapolation: int, sigma: float, **search) -> float:
    """h_max of the sampled dynamic loop: the largest step up to which its spectral radius stays
    below exp(-sigma h) (:func:`gsfmu.control.analysis.search_h_max`).

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    blocks : ControllerBlocks
        The frozen controller.
    extrapolation : {0, 1}
        Held or ramped commands.
    sigma : float
        Required decay rate, 1/s.
    **search
        ``h_min``, ``ratio``, ``rtol`` of the search.

    Returns
    -------
    float
        h_max, s.
    """
    return search_h_max(lambda h: spectral_radius(sampled_dynamic_loop_matrix(lin, blocks, h, extrapolation))
                        <= math.exp(-sigma * h), **search)
