"""The gain-scheduled dynamic controller (gsfmu.control.dynamic_controller, designed and analysed
by gsfmu.control.dynamic_design): Theorem 5.1, auto-trimming, the sampled form and its linear
analysis, the table file.

Theorem 5.1 holds for any C^1 family of linear controllers with assumptions A1-A3, however
designed; these tests use the observer-based controllers built on the shipped state-feedback
table (cheap and well conditioned), and tests/control/test_output_feedback.py checks the
theorem at an LMI design as well."""
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from gsfmu.control.closed_loop import (HelixReference, closed_loop_io_linearization, closed_loop_linearization,
                                       simulate_continuous, simulate_discrete)
from gsfmu.control.analysis import spectral_radius
from gsfmu.control.dynamic_controller import (ContinuousDynamicController, ControllerSchedule, ControllerTable,
                                              DiscreteDynamicController, controller_blocks, expm, step_matrices)
from gsfmu.control.dynamic_design import (assumption_a2_rcond, command_closed_loop, observer_based,
                                          sampled_dynamic_loop_matrix)
from gsfmu.control.schedule import GainTable
from gsfmu.model.kinematics import euler_rate
from gsfmu.model.linearize import error_linearization, error_state
from gsfmu.model.trim import TABLE_I_POINTS, trim_helix

MEASUREMENT = "no_body_velocities"
INTERPOLATED = [(2.0, 2.3, 9.75), (2.0, -3.1, 15.0)]


@pytest.fixture(scope="module")
def observer_table(paper_table, vehicle):
    """Observer-based controllers (no body velocities measured) at the paper's six nodes."""
    G = np.zeros(paper_table.K.shape[:3] + (17 + 5, 17 + 14 + 5))
    for rec in paper_table.points:
        i, j, k = rec["index"]
        lin = error_linearization(trim_helix(*rec["eta"], vehicle=vehicle), vehicle, coords="eq59")
        G[i, j, k] = observer_based(lin, paper_table.K[i, j, k], MEASUREMENT).stacked()
    return ControllerTable(paper_table.speeds, paper_table.yaw_rates, paper_table.gammas, G, 17, MEASUREMENT)


def _point(key, table_i_trims, vehicle, table):
    tr = table_i_trims.get(key) or trim_helix(key[0], math.radians(key[1]), math.radians(key[2]), vehicle)
    lin = error_linearization(tr, vehicle, coords="eq59")
    return tr, lin, ControllerSchedule(table).blocks(tr.eta.as_array())


def _max_rel_eig_error(J, F):
    a, b = np.linalg.eigvals(J), np.linalg.eigvals(F)
    C = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(C)
    return float((C[r, c] / np.abs(b[c])).max())


def test_the_family_meets_assumption_a2_and_is_stabilizing(observer_table, table_i_trims, vehicle):
    for key in TABLE_I_POINTS:
        tr, lin, b = _point(key, table_i_trims, vehicle, observer_table)
        # A thousand times numpy's rank tolerance (n eps of sigma_max): full rank in double precision.
        assert assumption_a2_rcond(b) > 1e3 * 22 * np.finfo(float).eps, key
        F, _ = command_closed_loop(lin, b)
        assert np.linalg.eigvals(F).real.max() < -0.3, key


@pytest.mark.parametrize("key", list(TABLE_I_POINTS) + INTERPOLATED)
def test_theorem_5_1_linearization_keeps_the_frozen_eigenvalues(key, observer_table, table_i_trims, vehicle):
    """Theorem 5.1 (i): the linearized nonlinear loop (plant + eq. 43, 12 + 17 + 5 states) has
    the 34 eigenvalues of the frozen loop of eq. (42), at nodes and between them."""
    tr, lin, b = _point(key, table_i_trims, vehicle, observer_table)
    J = closed_loop_linearization(tr, ContinuousDynamicController(ControllerSchedule(observer_table)), vehicle,
                                  t=11.0, psi0=0.7)
    F, _ = command_closed_loop(lin, b)
    assert J.shape == F.shape == (34, 34)
    assert _max_rel_eig_error(J, F) <= 1e-6


def _frozen_response(tr, lin, b, omega):
    """zeta -> dx_kinE of eq. (42), restricted like the state-feedback test to zeta_p and the
    attitude command of a yaw reference step, Q_C^-1 [0, 0, dpsi_R] (eq. 55)."""
    F, Bz = command_closed_loop(lin, b)
    Z = np.zeros((6, 4))
    Z[:3, :3] = np.eye(3)
    Z[3:, 3] = np.linalg.solve(euler_rate([tr.phi, tr.theta, 0.0]), [0.0, 0.0, 1.0])
    s = 1j * np.asarray(omega)[:, None, None]
    return (np.linalg.solve(s * np.eye(F.shape[0]) - F, Bz) @ Z)[:, 6:12, :]


@pytest.mark.parametrize("key", [(2.0, 0.0, 19.5), (2.0, 4.6, 0.0), (2.0, -4.6, 19.5)] + INTERPOLATED)
def test_theorem_5_1_ii_transfer_functions(key, observer_table, table_i_trims, vehicle):
    """Theorem 5.1 (ii): the trajectory-compensated linearization has the frozen design's
    transfer functions from the commands to the six kinematic errors, to 1e-8 relative."""
    tr, lin, b = _point(key, table_i_trims, vehicle, observer_table)
    L = closed_loop_io_linearization(tr, ContinuousDynamicController(ControllerSchedule(observer_table)), vehicle,
                                     t=11.0, psi0=0.7)
    omega = np.logspace(-3, 2, 51)
    got, want = L.transfer(omega), _frozen_response(tr, lin, b, omega)
    rel = np.linalg.norm(got - want, axis=(1, 2)) / np.linalg.norm(want, axis=(1, 2))
    assert rel.max() <= 1e-8, rel.max()


@pytest.mark.parametrize("key", [(2.0, 4.6, 19.5), (2.0, -4.6, 0.0)])
def test_auto_trimming_without_trim_feed_forward(key, observer_table, table_i_trims, vehicle):
    """Started on the trim with u = 0 and x_c1 = 0, the loop settles at u = u_C, x_c1 = 0 and
    no position error (x_c1 = 0, x_c2 = u_C at equilibrium: A2)."""
    tr = table_i_trims[key]
    ref = HelixReference(tr, (5.0, -3.0, 20.0), 0.4)
    x0 = np.concatenate([tr.nu, ref.p0, [tr.phi, tr.theta, ref.psi0]])
    sol = simulate_continuous(vehicle, ContinuousDynamicController(ControllerSchedule(observer_table)), ref, x0,
                              np.zeros(5), 110.0, t_eval=[110.0], rtol=1e-10, atol=1e-10)
    lim = vehicle.params.limits
    span = np.array(lim.upper) - np.array(lim.lower)
    assert np.max(np.abs(sol.y[-5:, -1] - tr.inputs) / span) <= 1e-6
    assert np.abs(sol.y[12:29, -1]).max() <= 1e-6
    assert np.linalg.norm(sol.y[6:9, -1] - ref(110.0).p) <= 1e-6


def test_discrete_law_converges_to_the_continuous_one_at_first_order(observer_table, table_i_trims, vehicle):
    tr = table_i_trims[(2.0, 4.6, 19.5)]
    ref = HelixReference(tr, (0.0, 0.0, 0.0), 0.3)
    x0 = np.concatenate([tr.nu, [1.0, -0.5, 0.3], [0.0, tr.theta, 0.3]])
    u0 = 0.9 * tr.inputs
    ts = np.linspace(0, 30, 61)
    sch = ControllerSchedule(observer_table)
    ref_sol = simulate_continuous(vehicle, ContinuousDynamicController(sch), ref, x0, u0, 30.0, t_eval=ts,
                                  rtol=1e-11, atol=1e-11)
    devs = []
    for h in (0.05, 0.025, 0.0125):          # divide the 0.5 s output spacing
        t, x, u = simulate_discrete(vehicle, DiscreteDynamicController(sch, u0=u0), ref, x0, 30.0, h)
        idx = np.round(ts / h).astype(int)
        devs.append(np.max(np.linalg.norm(x[idx, 6:9] - ref_sol.y[6:9].T, axis=1)))
    ratios = [devs[0] / devs[1], devs[1] / devs[2]]
    assert all(1.8 < r < 2.2 for r in ratios), (devs, ratios)


@pytest.mark.parametrize("extrapolation", [0, 1])
def test_sampled_loop_matrix_is_the_linearization_of_the_discrete_loop(extrapolation, observer_table,
                                                                       table_i_trims, vehicle):
    """A small perturbation of the trim propagated by the nonlinear sampled loop (plant RK4 +
    DiscreteDynamicController) and by the transition matrix agree to second order: halving the
    perturbation quarters their difference, so it halves the difference relative to the response."""
    tr, lin, b = _point((2.0, 4.6, 19.5), table_i_trims, vehicle, observer_table)
    h, n, psi0 = 0.1, 60, 0.3
    M = sampled_dynamic_loop_matrix(lin, b, h, extrapolation)
    ref = HelixReference(tr, (0.0, 0.0, 0.0), psi0)
    direction = np.array([0.2, -0.1, 0.1, 0.01, -0.02, 0.01, 1.0, -1.0, 0.5, 0.02, -0.01, 0.03])
    errs = []
    for eps in (1e-3, 5e-4):
        x = np.concatenate([tr.nu, [0.0, 0.0, 0.0], [tr.phi, tr.theta, psi0]]) + eps * direction
        ctl = DiscreteDynamicController(ControllerSchedule(observer_table), u0=tr.inputs)
        u_prev = ctl.step(0.0, x[:6], x[6:9], x[9:12], ref(0.0))        # records only: u_0 = u_C
        E = [error_state(x, tr, 0.0, "eq59", psi0=psi0)]
        x = np.array(vehicle.integrate(x, u_prev, h, 0.005))
        E.append(error_state(x, tr, h, "eq59", psi0=psi0))
        for k in range(1, n):
            u = ctl.step(k * h, x[:6], x[6:9], x[9:12], ref(k * h))
            rate = (u - u_prev) / h if extrapolation else None
            x = np.array(vehicle.integrate(x, u, h, 0.005, u_rate=rate))
            E.append(error_state(x, tr, (k + 1) * h, "eq59", psi0=psi0))
            u_prev = u
        # The linear loop from k = 1: [x_E1; x_E0; x_c1,0 = 0; u_0 - u_C = 0].
        S = [np.concatenate([E[1], E[0], np.zeros(17), np.zeros(5)])]
        for _ in range(1, n):
            S.append(M @ S[-1])
        got, want = np.array(E[1:]), np.array([s[:12] for s in S])
        errs.append(np.abs(got - want).max() / np.abs(want).max())
    assert errs[0] < 1e-2 and 1.8 < errs[0] / errs[1] < 2.2, errs


def test_sampled_loop_at_10_ms_decays_like_the_continuous_loop(observer_table, table_i_trims, vehicle):
    for key in TABLE_I_POINTS:
        tr, lin, b = _point(key, table_i_trims, vehicle, observer_table)
        F, _ = command_closed_loop(lin, b)
        rho = spectral_radius(sampled_dynamic_loop_matrix(lin, b, 0.01, 0))
        assert rho < 1.0 and abs(rho - math.exp(0.01 * np.linalg.eigvals(F).real.max())) < 1e-3, key


def test_unmeasured_velocities_are_never_read(observer_table, table_i_trims, vehicle):
    tr = table_i_trims[(2.0, 4.6, 19.5)]
    ref = HelixReference(tr, (0.0, 0.0, 0.0), 0.3)
    sch = ControllerSchedule(observer_table)
    a, b = DiscreteDynamicController(sch, u0=tr.inputs), DiscreteDynamicController(sch, u0=tr.inputs)
    x = np.concatenate([tr.nu, [0.5, -0.2, 0.1], [0.01, tr.theta, 0.32]])
    for k, t in enumerate((0.0, 0.1, 0.2)):
        nu = x[:6] * (1 + 0.01 * k)
        blind = nu.copy()
        blind[:3] = np.nan
        ua = a.step(t, nu, x[6:9], x[9:12], ref(t))
        ub = b.step(t, blind, x[6:9], x[9:12], ref(t))
        assert np.all(np.isfinite(ub)) and np.array_equal(ua, ub)


def test_controller_table_file_round_trip_and_kind(observer_table, tmp_path):
    path = observer_table.save(tmp_path / "of.json")
    back = ControllerTable.load(path)
    assert np.array_equal(back.K, observer_table.K) and back.measurement == MEASUREMENT and back.n_K == 17
    assert json.loads(path.read_text())["kind"] == "output_feedback"
    with pytest.raises(ValueError, match="holds an output_feedback controller, not a state-feedback gain"):
        GainTable.load(path)


def test_a_state_feedback_table_is_refused_as_a_controller_table(paper_table, tmp_path):
    path = paper_table.save(tmp_path / "sf.json")
    with pytest.raises(ValueError, match="holds a state_feedback controller, not an output_feedback one"):
        ControllerTable.load(path)


def test_wrong_realization_shapes_are_named(observer_table):
    with pytest.raises(ValueError, match="controller table K has shape"):
        dataclasses.replace(observer_table, n_K=16)
    with pytest.raises(ValueError, match="B_K has shape"):
        controller_blocks(np.eye(3), np.zeros((3, 2)), np.zeros((5, 3)), np.zeros((5, 14)), MEASUREMENT)
    with pytest.raises(ValueError, match="measurement must be one of"):
        dataclasses.replace(observer_table, measurement="dvl_only")


@pytest.mark.parametrize("scale", [1e-3, 1.0, 30.0, 900.0])
def test_the_numpy_matrix_exponential_is_scipys(scale):
    """expm (numpy only, for the FMU) against scipy.linalg.expm on random matrices over six
    decades of norm, and the step matrices on a table's A_K: 1e-12 relative to the result's
    norm (scaling and squaring loses ~ s eps per squaring, s <= 11 here)."""
    import scipy.linalg
    rng = np.random.default_rng(3)
    M = scale * rng.normal(size=(12, 12)) / 12
    want = scipy.linalg.expm(M)
    assert np.abs(expm(M) - want).max() <= 1e-12 * np.abs(want).max()


def test_the_step_matrices_are_the_integrals_of_the_exponential(observer_table, table_i_trims, vehicle):
    import scipy.linalg
    from scipy.integrate import quad_vec
    _, _, b = _point((2.0, 4.6, 19.5), table_i_trims, vehicle, observer_table)
    h = 0.1
    Phi, G1, G2 = step_matrices(b.A, h)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(b.A * h), rtol=0, atol=1e-12 * np.abs(Phi).max())
    want1 = quad_vec(lambda s: scipy.linalg.expm(b.A * s), 0.0, h, epsabs=1e-14)[0]
    want2 = quad_vec(lambda s: (h - s) * scipy.linalg.expm(b.A * s), 0.0, h, epsabs=1e-14)[0]
    np.testing.assert_allclose(G1, want1, rtol=0, atol=1e-10 * np.abs(want1).max())
    np.testing.assert_allclose(G2, want2, rtol=0, atol=1e-10 * np.abs(want2).max())


def test_the_schedule_gives_back_the_controllers_of_the_nodes(paper_table, observer_table, vehicle):
    """ControllerSchedule.blocks (no shape checks per call) at a node is, block for block and
    bit for bit, the observer-based controller the table was made from."""
    sch = ControllerSchedule(observer_table)
    for rec in paper_table.points:
        lin = error_linearization(trim_helix(*rec["eta"], vehicle=vehicle), vehicle, coords="eq59")
        want = observer_based(lin, paper_table.K[tuple(rec["index"])], MEASUREMENT)
        got = sch.blocks(rec["eta"])
        assert got.measured == want.measured
        for name in ("A", "C", "B_m", "D_m", "B_I", "D_I", "B_u"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), (rec["eta"], name)
