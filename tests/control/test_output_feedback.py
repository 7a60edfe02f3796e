"""Full-order H-infinity output feedback (gsfmu.control.output_feedback): the change of variables
checked against the closed loop it stands for, and the designs at (2 m/s, 0, 0) checked from
the plant and the returned controller alone."""
import math

import cvxpy as cp
import numpy as np
import pytest

from gsfmu.control.output_feedback import _Lmis, closed_loop, reconstruct_controller, synthesize_output_feedback
from gsfmu.control.plant import synthesis_model
from gsfmu.control.spec import MEASUREMENT_SETS, N_X, STATE_NAMES, DesignSpec, measurement_matrix
from gsfmu.control.synthesis import damping, hinf_norm, synthesize_hinf
from gsfmu.model.linearize import error_linearization

SPEC = DesignSpec()
POINT = (2.0, 0.0, 0.0)      # V m/s, yaw rate deg/s, gamma deg: a design point of the paper grid
# Both gamma optima are solved by CVXOPT to a relative duality gap of SPEC.cvxopt_reltol = 1e-4:
# ten times that bounds the error of comparing two of them.
GAMMA_REL_TOL = 10 * SPEC.cvxopt_reltol


def test_measurement_sets_select_states_by_name():
    for name, components in MEASUREMENT_SETS.items():
        Cy = measurement_matrix(name)
        assert Cy.shape == (len(components), N_X)
        assert np.array_equal(Cy @ Cy.T, np.eye(len(components)))          # distinct unit rows
        assert sorted(STATE_NAMES[i] for i in np.flatnonzero(Cy.sum(axis=0))) == sorted(components)
        assert set(STATE_NAMES[12:]) <= set(components)                     # the controller's integrators
    assert not {"u", "v", "w"} & set(MEASUREMENT_SETS["no_body_velocities"])
    assert np.array_equal(measurement_matrix("full_state"), np.eye(N_X))


def test_unknown_measurement_set_is_refused_with_the_allowed_names():
    with pytest.raises(ValueError, match="measurement must be one of no_body_velocities, full_state"):
        measurement_matrix("dvl_only")


def _random_problem(rng, n=5, m=2, p=3, nw=2, nz=3):
    A = rng.normal(size=(n, n))
    B1, B2 = rng.normal(size=(n, nw)), rng.normal(size=(n, m))
    C1, D12 = rng.normal(size=(nz, n)), rng.normal(size=(nz, m))
    Cy = rng.normal(size=(p, n))
    K = (rng.normal(size=(n, n)), rng.normal(size=(n, p)), rng.normal(size=(m, n)), rng.normal(size=(m, p)))
    Q = rng.normal(size=(2 * n, 2 * n))
    P = Q @ Q.T + 2 * n * np.eye(2 * n)
    return (A, B1, B2, C1, D12, Cy), K, P


def _lmi_variables(A, B2, Cy, K, P):
    """The change of variables (module docstring), forward: X, Y, A_hat ... from a controller
    and a closed-loop Lyapunov matrix P = [[X, N], [N^T, *]], P^-1 = [[Y, M], [M^T, *]]."""
    n = A.shape[0]
    AK, BK, CK, DK = K
    Pinv = np.linalg.inv(P)
    X, N, Y, M = P[:n, :n], P[:n, n:], Pinv[:n, :n], Pinv[:n, n:]
    A_hat = N @ AK @ M.T + N @ BK @ Cy @ Y + X @ B2 @ CK @ M.T + X @ (A + B2 @ DK @ Cy) @ Y
    return X, Y, A_hat, N @ BK + X @ B2 @ DK, CK @ M.T + DK @ Cy @ Y, DK, M


def test_lmi_matrices_are_the_congruent_closed_loop_matrices():
    """calA = Pi1^T P A_cl Pi1, calB = Pi1^T P B_cl, calC = C_cl Pi1, calX = Pi1^T P Pi1 with
    Pi1 = [[Y, I], [M^T, 0]], evaluated on the LMI expressions (to rounding)."""
    rng = np.random.default_rng(7)
    (A, B1, B2, C1, D12, Cy), K, P = _random_problem(rng)
    n = A.shape[0]
    AK, BK, CK, DK = K
    X, Y, A_hat, B_hat, C_hat, D_hat, M = _lmi_variables(A, B2, Cy, K, P)
    lmi = _Lmis(A, B1, B2, C1, D12, Cy)
    for var, val in ((lmi.X, X), (lmi.Y, Y), (lmi.A_hat, A_hat), (lmi.B_hat, B_hat), (lmi.C_hat, C_hat),
                     (lmi.D_hat, D_hat)):
        var.value = 0.5 * (val + val.T) if var.is_symmetric() else val
    Acl = np.block([[A + B2 @ DK @ Cy, B2 @ CK], [BK @ Cy, AK]])
    Bcl = np.vstack([B1, np.zeros_like(B1)])
    Ccl = np.hstack([C1 + D12 @ DK @ Cy, D12 @ CK])
    Pi1 = np.block([[Y, np.eye(n)], [M.T, np.zeros((n, n))]])
    scale = np.abs(P).max() * np.abs(Acl).max() * np.abs(Pi1).max() ** 2
    np.testing.assert_allclose(lmi.calA.value, Pi1.T @ P @ Acl @ Pi1, atol=1e-10 * scale)
    np.testing.assert_allclose(lmi.calB.value, Pi1.T @ P @ Bcl, atol=1e-10 * scale)
    np.testing.assert_allclose(lmi.calC.value, Ccl @ Pi1, atol=1e-10 * scale)
    np.testing.assert_allclose(lmi.calX.value, Pi1.T @ P @ Pi1, atol=1e-10 * scale)


def test_reconstruction_inverts_the_change_of_variables():
    """The controller rebuilt from (X, Y, A_hat, B_hat, C_hat, D_hat) has the transfer function
    of the one they were made from (its state coordinates are another split of I - X Y)."""
    rng = np.random.default_rng(11)
    (A, B1, B2, C1, D12, Cy), K, P = _random_problem(rng)
    X, Y, A_hat, B_hat, C_hat, D_hat, _ = _lmi_variables(A, B2, Cy, K, P)
    AK, BK, CK, DK, cond = reconstruct_controller(A, B2, Cy, X, Y, A_hat, B_hat, C_hat, D_hat)
    assert math.isfinite(cond) and cond >= 1
    n = A.shape[0]
    for w in (0.0, 0.3, 2.0, 50.0):
        want = K[2] @ np.linalg.solve(1j * w * np.eye(n) - K[0], K[1]) + K[3]
        got = CK @ np.linalg.solve(1j * w * np.eye(n) - AK, BK) + DK
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())


# ---- designs at one point of the paper grid (the LMI solves: slow) ----

@pytest.fixture(scope="module")
def point(table_i_trims, vehicle):
    lin = error_linearization(table_i_trims[POINT], vehicle, coords="eq59")
    return lin, synthesis_model(lin, SPEC)


@pytest.fixture(scope="module")
def designs(point):
    lin, _ = point
    return {name: synthesize_output_feedback(lin, SPEC, name) for name in ("full_state", "no_body_velocities")}


def _loop(model, res):
    """The interconnection y = C_y x, du = C_K x_K + D_K y, x_K' = A_K x_K + B_K y, written out."""
    n_K = res.A_K.shape[0]
    Cy = measurement_matrix(res.measurement)
    A = np.zeros((N_X + n_K, N_X + n_K))
    A[:N_X, :N_X] = model.A + model.B2 @ res.D_K @ Cy
    A[:N_X, N_X:] = model.B2 @ res.C_K
    A[N_X:, :N_X] = res.B_K @ Cy
    A[N_X:, N_X:] = res.A_K
    B = np.vstack([model.B1, np.zeros((n_K, model.B1.shape[1]))])
    C = np.hstack([model.C1 + model.D12 @ res.D_K @ Cy, model.D12 @ res.C_K])
    return A, B, C, model.D11


@pytest.mark.slow
@pytest.mark.parametrize("name", ["full_state", "no_body_velocities"])
def test_closed_loop_is_stable_and_in_the_pole_region(designs, point, name):
    _, model = point
    res = designs[name]
    assert res.A_K.shape == (N_X, N_X) and res.D_K.shape == (5, len(MEASUREMENT_SETS[name]))
    A, *_ = _loop(model, res)
    np.testing.assert_allclose(closed_loop(model, res)[0], A, rtol=0, atol=0)
    ev = np.linalg.eigvals(A)
    # The LMIs hold with margin eps (stage 1) / t (stage 2) in scaled units; 1e-6 relative covers
    # the eigenvalue computation of the 34-state loop.
    assert ev.real.max() <= -SPEC.decay_min * (1 - 1e-6), name
    assert damping(ev).min() >= SPEC.zeta_min * (1 - 1e-6), name
    assert np.abs(ev).max() <= SPEC.radius_max * (1 + 1e-6), name


@pytest.mark.slow
@pytest.mark.parametrize("name", ["full_state", "no_body_velocities"])
def test_achieved_hinf_norm_is_below_the_certified_gamma(designs, point, name):
    """||T_zw||_inf of the plant and the returned controller (slycot AB13DD) against the bound the
    LMIs certify; the solver's feasibility tolerance (1e-6) and the norm computation's relative
    accuracy sit well inside 1e-3."""
    _, model = point
    res = designs[name]
    assert res.gamma_min <= res.gamma <= SPEC.backoff * res.gamma_min * (1 + 1e-12)
    norm = hinf_norm(*_loop(model, res))
    assert norm <= res.gamma * (1 + 1e-3), (name, norm, res.gamma)


@pytest.mark.slow
def test_full_state_output_feedback_does_at_least_as_well_as_state_feedback(designs, point):
    """A static gain K is the controller D_K = K (with any stable A_K in the region, B_K = 0,
    C_K = 0): the output-feedback LMIs with C_y = I contain the state-feedback design, so their
    optimum gamma_1 is not above the state-feedback optimum, to the solvers' tolerance."""
    lin, _ = point
    sf = synthesize_hinf(lin, SPEC, two_stage=False)
    assert designs["full_state"].gamma_min <= sf.gamma_min * (1 + GAMMA_REL_TOL), (designs["full_state"].gamma_min,
                                                                                  sf.gamma_min)


@pytest.mark.slow
def test_fewer_measurements_do_not_lower_the_optimal_gamma(designs):
    """Any controller of the velocity-free measurements is one of the full state (zero columns on
    u, v, w): its optimum cannot be below the full-state one."""
    full, partial = designs["full_state"], designs["no_body_velocities"]
    assert partial.gamma_min >= full.gamma_min * (1 - GAMMA_REL_TOL), (partial.gamma_min, full.gamma_min)
    assert partial.solver in ("cvxopt", "clarabel") and partial.solve_time > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["full_state", "no_body_velocities"])
def test_theorem_5_1_holds_for_the_lmi_design(designs, point, vehicle, name):
    """The LMI controller, implemented by the D-methodology (gsfmu.control.dynamic_controller,
    eq. 43) on the nonlinear plant: assumption A2 holds, the linearized loop has the 34
    eigenvalues of the frozen design, and the sampled loop has an h_max."""
    from scipy.optimize import linear_sum_assignment

    from gsfmu.control.analysis import COUPLINGS
    from gsfmu.control.closed_loop import closed_loop_linearization
    from gsfmu.control.dynamic_controller import (ContinuousDynamicController, ControllerSchedule, ControllerTable,
                                                  controller_blocks)
    from gsfmu.control.dynamic_design import assumption_a2_rcond, command_closed_loop, dynamic_h_max
    lin, _ = point
    res = designs[name]
    b = controller_blocks(res.A_K, res.B_K, res.C_K, res.D_K, name)
    assert assumption_a2_rcond(b) > 1e3 * 22 * np.finfo(float).eps
    eta = lin.trim.eta.as_array()
    table = ControllerTable([eta[0]], [eta[1]], [eta[2]], b.stacked()[None, None, None], N_X, name)
    J = closed_loop_linearization(lin.trim, ContinuousDynamicController(ControllerSchedule(table)), vehicle,
                                  t=11.0, psi0=0.7)
    F, _ = command_closed_loop(lin, b)
    a, f = np.linalg.eigvals(J), np.linalg.eigvals(F)
    C = np.abs(a[:, None] - f[None, :])
    r, c = linear_sum_assignment(C)
    assert (C[r, c] / np.abs(f[c])).max() <= 1e-6
    # The frozen loop is the synthesis loop: the same eigenvalues as closed_loop(model, res).
    _, model = point
    e = np.linalg.eigvals(closed_loop(model, res)[0])
    C = np.abs(f[:, None] - e[None, :])
    r, c = linear_sum_assignment(C)
    assert (C[r, c] / np.abs(e[c])).max() <= 1e-9
    for coupling, extrapolation in COUPLINGS.items():
        assert 0.05 < dynamic_h_max(lin, b, extrapolation, SPEC.sampled_decay_fraction * SPEC.decay_min) < 2.0, coupling
