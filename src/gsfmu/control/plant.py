"""The synthesis plant J(eta_C) of Figure 9: P_L(eta_C) augmented with the integrators (and,
for a plant with actuator dynamics, the servo states), weighted, in physical units; the
LMIs on it are :mod:`gsfmu.control.synthesis`.

    x  = [dx_dyn (6), dx_kinE (6), x_I (5)],   x_I' = S1 (dx_kinE - zeta) + S2 du
    x' = A x + B1 w + B2 du,  w = zeta / W1 (the fictitious command, eq. 57)
    z  = [W2 dx_dyn; W3 du; W4 x_I]          (static weights, section 7.1)

S1 selects the three position errors and the roll error, S2 the common bow planes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gsfmu.control.spec import N_IN, N_X, S1, S2, DesignSpec
from gsfmu.model.linearize import ErrorLinearization


@dataclass(frozen=True)
class SynthesisModel:
    """x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, physical units (rad, rpm, m, ...).

    Attributes
    ----------
    A : (17, 17) array
        Augmented plant, state [dx_dyn, dx_kinE, x_I].
    B1 : (17, 6) array
        Disturbance input w.
    B2 : (17, 5) array
        Control input du (rad x 4, rpm).
    C1 : (16, 17) array
        Performance output z = [W2 dx_dyn; W3 du; W4 x_I].
    D11 : (16, 6) array
        Zero.
    D12 : (16, 5) array
        Input weights.
    """
    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    D12: np.ndarray


def augmented_plant(lin: ErrorLinearization) -> tuple[np.ndarray, np.ndarray]:
    """P_L(eta_C) augmented with the integrators x_I' = S1 dx_kinE + S2 du: (A, B2), 17 states.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C) (12 states).

    Returns
    -------
    A : (17, 17) array
    B2 : (17, 5) array
    """
    A = np.zeros((N_X, N_X))
    A[:12, :12] = lin.A
    A[12:, 6:12] = S1
    B2 = np.zeros((N_X, N_IN))
    B2[:12] = lin.B
    B2[12:] = S2
    return A, B2


def synthesis_model(lin: ErrorLinearization, spec: DesignSpec) -> SynthesisModel:
    """The weighted synthesis model J(eta_C) of Figure 9, in physical units.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C).
    spec : DesignSpec
        Weights and scales.

    Returns
    -------
    SynthesisModel
    """
    A, B2 = augmented_plant(lin)
    Tx, Tu = np.asarray(spec.state_scale), np.asarray(spec.input_scale)
    B1 = np.zeros((N_X, 6))
    B1[12:] = -S1 @ np.diag(spec.W1)
    # Weights act on normalised signals: W2 dx_dyn / scale, W3 du / scale, W4 x_I / scale.
    C1 = np.zeros((16, N_X))
    C1[:6, :6] = np.diag(np.asarray(spec.W2) / Tx[:6])
    C1[11:, 12:] = np.diag(np.asarray(spec.W4) / Tx[12:])
    D12 = np.zeros((16, N_IN))
    D12[6:11] = np.diag(np.asarray(spec.W3) / Tu)
    return SynthesisModel(A=A, B1=B1, B2=B2, C1=C1, D11=np.zeros((16, 6)), D12=D12)


def actuator_synthesis_model(lin: ErrorLinearization, spec: DesignSpec, servos) -> SynthesisModel:
    """J(eta_C) of the plant with first-order actuators (:mod:`gsfmu.model.actuators`, linear: no
    rate limits), 22 states [dx_dyn, dx_kinE, x_I, da], input the command du_c:
    dx_p' = A dx_p + B da, da' = T^-1 (du_c - da), x_I' = S1 dx_kinE + S2 du_c.  The
    integrators stay at the plant input, now the actuator command (docs/design.md,
    "Actuator dynamics"); z is that of :func:`synthesis_model`.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C) (12 states, driven by the actual positions).
    spec : DesignSpec
        Weights and scales (the actuator states are scaled like the inputs).
    servos : ActuatorParams
        The actuators' time constants.

    Returns
    -------
    SynthesisModel
        22 states; K = [K1 K2 K3 Ka] (5 x 22).
    """
    base, n = synthesis_model(lin, spec), N_X + N_IN
    A = np.zeros((n, n))
    A[:N_X, :N_X] = base.A
    A[:12, N_X:] = lin.B
    A[N_X:, N_X:] = -np.diag(1.0 / np.asarray(servos.time_constants))
    B2 = np.zeros((n, N_IN))
    B2[12:N_X] = S2
    B2[N_X:] = np.diag(1.0 / np.asarray(servos.time_constants))
    return SynthesisModel(A=A, B1=np.vstack([base.B1, np.zeros((N_IN, 6))]), B2=B2,
                          C1=np.hstack([base.C1, np.zeros((base.C1.shape[0], N_IN))]), D11=base.D11, D12=base.D12)


def feedback_plant(lin: ErrorLinearization, spec: DesignSpec, servos=None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the plant a table's gain closes, u = K x: the integrator-augmented plant
    (17 states), or with actuator dynamics the 22-state one of :func:`actuator_synthesis_model`.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C).
    spec : DesignSpec
        The design's specification (scales only matter for the weights, not for A, B).
    servos : ActuatorParams, optional
        The actuators the gain was designed for.

    Returns
    -------
    A : (n, n) array
    B : (n, 5) array
    """
    if servos is None:
        return augmented_plant(lin)
    model = actuator_synthesis_model(lin, spec, servos)
    return model.A, model.B2


def state_scale(spec: DesignSpec, n: int) -> np.ndarray:
    """The state scale of an n-state synthesis model: ``spec.state_scale``, then the actuator
    states (n > 17) scaled like the inputs.

    Parameters
    ----------
    spec : DesignSpec
        The scales.
    n : int
        Number of states (17, or 22 with actuators).

    Returns
    -------
    (n,) array
    """
    return np.asarray(spec.state_scale + (spec.input_scale if n > N_X else ()))
