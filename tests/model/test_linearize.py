"""Theorem 4.1 / 6.1: the linearization in generalized error coordinates is time invariant."""

import numpy as np
import pytest

from gsfmu.model.kinematics import skew
from gsfmu.model.linearize import error_dynamics, error_linearization, error_state
from gsfmu.model.trim import TABLE_I_POINTS, trim_helix


@pytest.fixture(scope="module")
def lins(table_i_trims, vehicle):
    return {pt: error_linearization(tr, vehicle) for pt, tr in table_i_trims.items()}


@pytest.mark.parametrize("pt", TABLE_I_POINTS)
def test_kinematic_block_structure(lins, pt):
    lin = lins[pt]
    tr = lin.trim
    Akk = np.block([[-skew(tr.omega), -skew(tr.v)], [np.zeros((3, 3)), -skew(tr.omega)]])
    np.testing.assert_allclose(lin.A_kk, Akk, rtol=0, atol=1e-6)
    np.testing.assert_allclose(lin.A_kd, np.eye(6), rtol=0, atol=1e-6)
    np.testing.assert_allclose(lin.B[6:], 0.0, atol=1e-12)
    # Dynamics do not depend on the position error (eq. 35: A_k^d = [0, A^lambda]).
    np.testing.assert_allclose(lin.A_dk[:, :3], 0.0, atol=1e-12)


@pytest.mark.parametrize("pt", TABLE_I_POINTS)
@pytest.mark.parametrize("coords", ["eq31", "eq59"])
def test_time_invariance_along_the_helix(lins, vehicle, pt, coords):
    base = lins[pt] if coords == "eq31" else error_linearization(lins[pt].trim, vehicle, coords=coords)
    later = error_linearization(base.trim, vehicle, coords=coords, t=37.0, psi0=1.3)
    np.testing.assert_allclose(later.A, base.A, rtol=0, atol=1e-8)
    np.testing.assert_allclose(later.B, base.B, rtol=0, atol=1e-8 * np.abs(base.B).max())


@pytest.mark.parametrize("pt", TABLE_I_POINTS)
def test_eq31_and_eq59_give_the_same_linearization(lins, vehicle, pt):
    """Theorem 6.1."""
    alt = error_linearization(lins[pt].trim, vehicle, coords="eq59", t=12.0, psi0=-0.5)
    np.testing.assert_allclose(alt.A, lins[pt].A, rtol=0, atol=1e-6)
    np.testing.assert_allclose(alt.B, lins[pt].B, rtol=0, atol=1e-6 * np.abs(alt.B).max())


def test_gravity_block_is_M_inverse_times_S_of_body_gravity(lins, vehicle):
    # Theorem 4.1: A^lambda = M^-1 d(tau_hs)/d lambda_E.  With W = B only the moment of
    # gravity about the CB remains, W S(r_bg) g_B with g_B = R^T e3; R = R_C R_E gives
    # g_B = g_B0 + S(g_B0) lambda_E + O(|lambda_E|^2), so A^lambda = M^-1 [0; W S(r_bg) S(g_B0)].
    from gsfmu.model.kinematics import rotation
    P = vehicle.params
    for pt, lin in lins.items():
        tr = lin.trim
        gB = rotation([tr.phi, tr.theta, 0.0]).T @ np.array([0, 0, 1.0])
        tau_lam = np.vstack([np.zeros((3, 3)), P.W * skew(P.r_bg) @ skew(gB)])
        np.testing.assert_allclose(lin.A_dk[:, 3:], vehicle.M_inv @ tau_lam, rtol=0, atol=1e-8)


@pytest.mark.parametrize("coords", ["eq31", "eq59"])
def test_error_dynamics_equal_the_time_derivative_of_the_error_map(table_i_trims, vehicle, coords):
    """Eq. 34 / 62 against d/dt of x_E = Phi(x(t), t) along the true plant flow."""
    tr = table_i_trims[(2.0, 4.6, 19.5)]
    p0, psi0, t = np.array([1.0, 2.0, 3.0]), 0.2, 5.0
    p_C, lam_C = tr.helix(t, p0=p0, psi0=psi0)
    x = np.concatenate([tr.nu + [0.05, -0.02, 0.03, 0.01, -0.02, 0.015],
                        p_C + [0.5, -0.3, 0.2], lam_C + [0.03, -0.04, 0.06]])
    u = tr.inputs + [0.01, -0.02, 0.03, -0.01, 20.0]
    f = vehicle.derivatives(x, u, saturate=False)
    h = 1e-5
    num = (error_state(x + h * f, tr, t + h, coords, p0, psi0) -
           error_state(x - h * f, tr, t - h, coords, p0, psi0)) / (2 * h)
    x_E = error_state(x, tr, t, coords, p0, psi0)
    ana = error_dynamics(x_E, u, tr, vehicle, t=t, coords=coords, psi0=psi0)
    np.testing.assert_allclose(ana, num, rtol=0, atol=1e-8)


# Reference section 2.11: linearization about the 1.8288 m/s straight trim, state
# [u v w p q r phi theta], sign-corrected model.
A_REF = np.array([
    [-0.03367, 0, -0.0165, -2.969e-05, 0.05457, -9.491e-06, -1.174e-05, 0.003614],
    [0, -0.2728, -4.804e-05, -0.03462, 0.0001589, -0.6296, -0.03074, 1.052e-05],
    [-2.604e-05, 7.481e-07, -0.3671, -6.235e-05, -0.2887, -1.993e-05, -2.466e-05, 0.007589],
    [-7.308e-07, 0.07978, -0.0009723, -1.948, 0.003216, -0.04863, -0.7819, 0.000213],
    [0.0002249, -6.463e-06, 0.2992, 0.0005386, -0.9898, 0.0001722, 0.000213, -0.06556],
    [0, -0.05614, -0.0001918, -0.0225, 0.0006343, -0.5813, 0.002523, 4.201e-05],
    [0, 0, 0, 1, 0, 0, 0, 0],
    [0, 0, 0, 0, 1, 0, 0, 0]])
# Input columns [delta_r, delta_s, delta_bp, delta_bs, n].
B_REF = np.array([
    [-2.127e-06, 0.01116, -0.001071, -0.001071, 4.231e-05],
    [0.1276, 3.249e-05, -3.12e-06, -3.12e-06, 0],
    [-4.467e-06, -0.1245, -0.0286, -0.0286, 3.272e-08],
    [0.01484, 0.0006576, -6.315e-05, -6.315e-05, 0],
    [3.859e-05, -0.2024, 0.01943, 0.01943, -2.827e-07],
    [-0.156, 0.0001297, -1.245e-05, -1.245e-05, 0]])


def _close_to_table(got, ref):
    """Non-zero entries to 1e-3 relative (the table has 4 significant digits); an entry
    printed as 0 must be below the smallest magnitude the table does print."""
    nz = ref != 0
    rel = np.abs(got[nz] - ref[nz]) / np.abs(ref[nz])
    assert rel.max() <= 1e-3, rel.max()
    assert np.abs(got[~nz]).max() < np.abs(ref[nz]).min()


def test_straight_trim_linearization_matches_reference_table(vehicle):
    tr = trim_helix(1.8288, 0.0, 0.0, vehicle)
    lin = error_linearization(tr, vehicle)
    idx = [0, 1, 2, 3, 4, 5, 9, 10]           # [u v w p q r | phi_E theta_E]
    _close_to_table(lin.A[np.ix_(idx, idx)], A_REF)
    # delta_r, delta_s, n directly; delta_b moves both bow planes: d/d delta_b = 2 d/d delta_bp.
    B = lin.B_d
    _close_to_table(np.column_stack([B[:, 3], B[:, 2], B[:, 1] / 2, B[:, 1] / 2, B[:, 4]]), B_REF)
    ev = np.sort_complex(np.linalg.eigvals(lin.A[np.ix_(idx, idx)]))
    ref_ev = np.sort_complex(np.linalg.eigvals(A_REF))
    np.testing.assert_allclose(ev, ref_ev, rtol=2e-3)


@pytest.mark.parametrize("point", TABLE_I_POINTS)
def test_the_plant_is_open_loop_stable_in_sway_and_yaw(point, table_i_trims, vehicle):
    """docs/design.md ("Yaw stability"): the open-loop dynamic block of P_L(eta) is stable at
    every design point, its sway-yaw pair [v, r] too (so no counter-rudder at turn entry)."""
    lin = error_linearization(table_i_trims[point], vehicle, coords="eq59")
    dyn = np.linalg.eigvals(lin.A[:6, :6])
    sway_yaw = np.linalg.eigvals(lin.A[np.ix_([1, 5], [1, 5])])
    assert dyn.real.max() < 0 and sway_yaw.real.max() < 0
