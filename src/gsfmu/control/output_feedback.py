"""Full-order H-infinity output feedback by LMIs at one design point (paper section 5.1, eq. 42).

The synthesis model is that of the state-feedback design (:func:`gsfmu.control.plant.synthesis_model`:
the same integrator augmentation, weights W1-W4 and scales), with a measured output
y = C_y x that selects the components of the state a set of sensors provides
(:data:`MEASUREMENT_SETS`):

    x' = A x + B1 w + B2 du,   z = C1 x + D12 du,   y = C_y x      (D11 = 0, D21 = 0)
    x_K' = A_K x_K + B_K y,    du = C_K x_K + D_K y                  (the controller K)

The integrator states x_I (paper eq. 42: delta x_c2) are the controller's own, so every
measurement set contains them; the command zeta enters through them, as in the state-feedback
design, so D21 = 0.  The controller has as many states as the synthesis model (17).

LMIs (Gahinet & Apkarian 1994; Scherer, Gahinet & Chilali 1997, the linearizing change of
variables): unknowns X, Y (symmetric, n x n), A_hat (n x n), B_hat (n x p), C_hat (m x n),
D_hat (m x p) and gamma, with

    calA = [[A Y + B2 C_hat, A + B2 D_hat C_y], [A_hat, X A + B_hat C_y]]
    calB = [[B1], [X B1]],   calC = [C1 Y + D12 C_hat, C1 + D12 D_hat C_y],
    calX = [[Y, I], [I, X]] > 0,

the bounded-real LMI [[calA + calA^T, calB, calC^T], [calB^T, -gamma I, 0], [calC, 0, -gamma I]] < 0
and the pole-region LMIs of the state-feedback design (:func:`gsfmu.control.synthesis.region_lmis`
on (calA, calX): damping, decay rate and disk), all with the one closed-loop Lyapunov matrix
P = [[X, N], [N^T, *]], P^-1 = [[Y, M], [M^T, *]].  They are congruent, by
diag(Pi_1, I, I) with Pi_1 = [[Y, I], [M^T, 0]], to the closed-loop LMIs in P, so every
closed-loop eigenvalue (plant and controller modes) lies in the region and ||T_zw||_inf < gamma.
Two stages as in :func:`gsfmu.control.synthesis.synthesize_hinf`: minimise gamma (gamma_1),
then fix gamma_d = backoff gamma_1 and maximise a strictness margin t (every LMI <= -t I,
hence calX >= t / radius_max I through the disk; diag(X), diag(Y) <= x_max, or twice the
stage-1 point's largest diagonal entry if that is larger), which keeps I - X Y, and with it
the controller reconstruction, well conditioned.

Reconstruction: N M^T = I - X Y (split by its singular value decomposition), then

    D_K = D_hat,   C_K = (C_hat - D_K C_y Y) M^-T,   B_K = N^-1 (B_hat - X B2 D_K),
    A_K = N^-1 (A_hat - N B_K C_y Y - X B2 C_K M^T - X (A + B2 D_K C_y) Y) M^-T.

The LMIs are solved on the normalised data of the state-feedback design
(:func:`gsfmu.control.synthesis.scaled_data`) by the same solver path
(:func:`gsfmu.control.synthesis.solve_lmi_problem`): CVXOPT by default, Clarabel when CVXOPT
fails (logged, recorded in ``fallback``).  docs/design.md, "Output feedback".
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from gsfmu.control.plant import SynthesisModel, state_scale, synthesis_model
from gsfmu.control.spec import MEASUREMENT_SETS, DesignSpec, measurement_matrix
from gsfmu.control.synthesis import SynthesisError, region_lmis, scaled_data, solve_lmi_problem
from gsfmu.model.linearize import ErrorLinearization

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class OutputFeedbackResult:
    """The full-order controller of one design point, physical units (y as the state
    components it selects, du in rad and rpm; the controller state in the LMIs' coordinates).

    Attributes
    ----------
    A_K : (n, n) array
    B_K : (n, p) array
    C_K : (5, n) array
    D_K : (5, p) array
        x_K' = A_K x_K + B_K y, du = C_K x_K + D_K y.
    gamma : float
        The bound on ||T_zw||_inf the LMIs certify (gamma_d after stage 2, else gamma_1).
    gamma_min : float
        The stage-1 optimum gamma_1.
    measurement : str
        The measurement set (:data:`MEASUREMENT_SETS`).
    C_y : (p, 17) array
        Its measurement matrix.
    solver : str
        The solver that made the controller.
    solve_time : float
        Seconds in the solver, both stages (and a failed CVXOPT attempt before a fallback).
    status : str
        Solver status of the last stage.
    fallback : str or None
        Why the requested solver was not the one that made it (None: it was).
    info : dict
        Conditioning of the reconstruction: ``cond_I_minus_XY``, ``min_eig_calX``, ``t``
        (stage-2 margin, scaled units), ``x_bound`` (stage 2's bound on diag(X), diag(Y)).
    """
    A_K: np.ndarray
    B_K: np.ndarray
    C_K: np.ndarray
    D_K: np.ndarray
    gamma: float
    gamma_min: float
    measurement: str
    C_y: np.ndarray
    solver: str
    solve_time: float
    status: str
    fallback: str | None = None
    info: dict = field(default_factory=dict)


def closed_loop(model: SynthesisModel, res: OutputFeedbackResult):
    """The closed loop of the synthesis model and the controller, state [x, x_K], w -> z.

    Parameters
    ----------
    model : SynthesisModel
        The physical-unit synthesis model the controller was designed on.
    res : OutputFeedbackResult
        The controller.

    Returns
    -------
    A, B, C, D : arrays
        (n + n_K) states, 6 inputs w, 16 outputs z.
    """
    Cy = res.C_y
    A = np.block([[model.A + model.B2 @ res.D_K @ Cy, model.B2 @ res.C_K], [res.B_K @ Cy, res.A_K]])
    B = np.vstack([model.B1, np.zeros((res.A_K.shape[0], model.B1.shape[1]))])
    C = np.hstack([model.C1 + model.D12 @ res.D_K @ Cy, model.D12 @ res.C_K])
    return A, B, C, model.D11


def _where(lin: ErrorLinearization) -> str:
    eta = lin.trim.eta
    return (f"V={eta.speed:g} m/s, yaw rate={math.degrees(eta.yaw_rate):.4g} deg/s, "
            f"gamma={math.degrees(eta.gamma):.4g} deg")


def synthesize_output_feedback(lin: ErrorLinearization, spec: DesignSpec = DesignSpec(),
                               measurement: str = "no_body_velocities", two_stage: bool = True) -> OutputFeedbackResult:
    """Full-order H-infinity output feedback by LMIs at one operating point (module docstring).

    Raises :class:`gsfmu.control.synthesis.SynthesisError` naming the operating point and
    the solver status when the LMIs cannot be solved.

    Parameters
    ----------
    lin : ErrorLinearization
        P_L(eta_C), eq. 59 coordinates.
    spec : DesignSpec
        Weights, pole region, scales and solver, as for the state-feedback design
        (``input_peak`` is not used here).
    measurement : str
        The measurement set, a key of :data:`MEASUREMENT_SETS`.
    two_stage : bool
        Run stage 2 (maximum strictness at gamma_d = backoff gamma_1).

    Returns
    -------
    OutputFeedbackResult
    """
    C_y = measurement_matrix(measurement)
    model = synthesis_model(lin, spec)
    if spec.solver == "clarabel":
        return _synthesize(lin, model, C_y, measurement, spec, two_stage, "clarabel")
    t0 = time.perf_counter()
    try:
        return _synthesize(lin, model, C_y, measurement, spec, two_stage, spec.solver)
    except SynthesisError as exc:
        why, spent = f"{spec.solver} failed: {exc}", time.perf_counter() - t0
        log.warning("%s; designing the point with clarabel instead", why)
    res = _synthesize(lin, model, C_y, measurement, spec, two_stage, "clarabel")
    return dataclasses.replace(res, fallback=why, solve_time=res.solve_time + spent)


def _sym(M):
    return 0.5 * (M + M.T)


class _Lmis:
    """The unknowns and the affine matrices of the LMIs (module docstring), scaled data."""

    def __init__(self, A, B1, B2, C1, D12, C_y):
        n, m, p = A.shape[0], B2.shape[1], C_y.shape[0]
        self.X = cp.Variable((n, n), symmetric=True)
        self.Y = cp.Variable((n, n), symmetric=True)
        self.A_hat = cp.Variable((n, n))
        self.B_hat = cp.Variable((n, p))
        self.C_hat = cp.Variable((m, n))
        self.D_hat = cp.Variable((m, p))
        X, Y = self.X, self.Y
        self.calA = cp.bmat([[A @ Y + B2 @ self.C_hat, A + B2 @ self.D_hat @ C_y],
                             [self.A_hat, X @ A + self.B_hat @ C_y]])
        self.calB = cp.vstack([B1, X @ B1])
        self.calC = cp.hstack([C1 @ Y + D12 @ self.C_hat, C1 + D12 @ self.D_hat @ C_y])
        self.calX = cp.bmat([[Y, np.eye(n)], [np.eye(n), X]])
        self.nw, self.nz = B1.shape[1], C1.shape[0]

    def hinf(self, gamma):
        nw, nz = self.nw, self.nz
        return _sym(cp.bmat([[self.calA + self.calA.T, self.calB, self.calC.T],
                             [self.calB.T, -gamma * np.eye(nw), np.zeros((nw, nz))],
                             [self.calC, np.zeros((nz, nw)), -gamma * np.eye(nz)]]))

    def regions(self, spec: DesignSpec):
        return [_sym(R) for R in region_lmis(self.calA, self.calX, spec)]


def reconstruct_controller(A, B2, C_y, X, Y, A_hat, B_hat, C_hat, D_hat):
    """(A_K, B_K, C_K, D_K) from the LMI variables (module docstring), with N M^T = I - X Y
    split by its singular value decomposition U S V^T: N = U S^1/2, M^T = S^1/2 V^T.

    Parameters
    ----------
    A, B2 : arrays
        The (scaled) plant's state and control matrices, n x n and n x m.
    C_y : array
        The measurement matrix, p x n.
    X, Y : arrays
        The LMI's symmetric unknowns, n x n.
    A_hat, B_hat, C_hat, D_hat : arrays
        The LMI's linearizing unknowns, n x n, n x p, m x n, m x p.

    Returns
    -------
    A_K, B_K, C_K, D_K : arrays
    cond : float
        Condition number of I - X Y (the reconstruction's sensitivity).
    """
    n = A.shape[0]
    U, s, Vt = np.linalg.svd(np.eye(n) - X @ Y)
    if s[-1] <= 0:
        raise SynthesisError("output feedback: I - X Y is singular, the controller cannot be reconstructed")
    r = np.sqrt(s)
    N, Mt = U * r[None, :], r[:, None] * Vt
    Ninv, Mtinv = U.T / r[:, None], Vt.T / r[None, :]
    D_K = D_hat
    C_K = (C_hat - D_K @ C_y @ Y) @ Mtinv
    B_K = Ninv @ (B_hat - X @ B2 @ D_K)
    A_K = Ninv @ (A_hat - N @ B_K @ C_y @ Y - X @ B2 @ C_K @ Mt - X @ (A + B2 @ D_K @ C_y) @ Y) @ Mtinv
    return A_K, B_K, C_K, D_K, float(s[0] / s[-1])


def _synthesize(lin, model: SynthesisModel, C_y, measurement: str, spec: DesignSpec, two_stage: bool,
                solver: str) -> OutputFeedbackResult:
    """:func:`synthesize_output_feedback` by one solver."""
    A, B1, B2, C1, D12, cwz = scaled_data(model, spec)
    n = A.shape[0]
    # In scaled units y~ = C_y x~: a selection of states is scaled like the states it selects.
    lmi = _Lmis(A, B1, B2, C1, D12, C_y)
    g = cp.Variable()
    where = _where(lin)
    H = lmi.hinf(g)
    region = lmi.regions(spec)
    # With a finite disk its diagonal blocks -radius_max calX already force calX > 0 (in stage 2
    # calX >= t / radius_max I): the separate calX LMI is only needed without one.
    with_disk = math.isfinite(spec.radius_max)
    cons = [] if with_disk else [_sym(lmi.calX) >> spec.eps * np.eye(2 * n)]
    cons += [H << -spec.eps * np.eye(H.shape[0])]
    cons += [R << -spec.eps * np.eye(R.shape[0]) for R in region]
    status, t_total = solve_lmi_problem(cp.Problem(cp.Minimize(g), cons), spec, solver)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or g.value is None:
        raise SynthesisError(f"output-feedback H-infinity LMI (stage 1) failed at {where}: {solver} status {status}")
    gamma1 = gamma_bound = float(g.value)
    margin = None
    # Stage 2's bound on diag(X) and diag(Y): x_max, or twice the stage-1 point's largest entry
    # when that is larger (with D21 = 0 the optimum tends to X -> Y^-1, where X grows like the
    # inverse of Y's smallest eigenvalue), so that the stage-1 point stays feasible with t >= eps.
    x_bound = max(spec.x_max, 2.0 * max(lmi.X.value.diagonal().max(), lmi.Y.value.diagonal().max()))
    if two_stage:
        gd = spec.backoff * gamma1
        t = cp.Variable()
        H2 = lmi.hinf(gd)
        cons2 = [] if with_disk else [_sym(lmi.calX) >> t * np.eye(2 * n)]
        cons2 += [cp.diag(lmi.X) <= x_bound, cp.diag(lmi.Y) <= x_bound, H2 << -t * np.eye(H2.shape[0])]
        cons2 += [R << -t * np.eye(R.shape[0]) for R in region]
        status, t2 = solve_lmi_problem(cp.Problem(cp.Maximize(t), cons2), spec, solver)
        t_total += t2
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or lmi.X.value is None or t.value is None or t.value <= 0:
            raise SynthesisError(f"output-feedback H-infinity LMI (stage 2, gamma_d={gd:.4g}) failed at {where}: "
                                 f"{solver} status {status}")
        gamma_bound, margin = gd, float(t.value)
    Xv, Yv = _sym(lmi.X.value), _sym(lmi.Y.value)
    A_K, B_K, C_K, D_K, cond = reconstruct_controller(A, B2, C_y, Xv, Yv, lmi.A_hat.value, lmi.B_hat.value,
                                                      lmi.C_hat.value, lmi.D_hat.value)
    # Back to physical units: u = Tu u~, y = Ty y~ (the controller state keeps the LMIs' coordinates).
    Tx, Tu = state_scale(spec, n), np.asarray(spec.input_scale)
    Ty = C_y @ Tx
    calX = np.block([[Yv, np.eye(n)], [np.eye(n), Xv]])
    return OutputFeedbackResult(
        A_K=A_K, B_K=B_K / Ty[None, :], C_K=Tu[:, None] * C_K, D_K=Tu[:, None] * D_K / Ty[None, :],
        gamma=gamma_bound / cwz, gamma_min=gamma1 / cwz, measurement=measurement, C_y=C_y, solver=solver,
        solve_time=t_total, status=status,
        info={"cond_I_minus_XY": cond, "min_eig_calX": float(np.linalg.eigvalsh(calX)[0]), "t": margin,
              "x_bound": x_bound})
