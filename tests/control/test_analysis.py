"""The sampled loop's largest step h_max and the command responses (Figure 10)."""
import json
import math

import numpy as np
import pytest

from gsfmu.control.analysis import COUPLINGS, frequency_response, h_max, sampled_loop_matrix
from gsfmu.control.closed_loop import HelixReference
from gsfmu.control.controller import DiscreteController
from gsfmu.control.schedule import GainSchedule, GainTable
from gsfmu.control.spec import S1, S2, DesignSpec
from gsfmu.model.kinematics import pose_from_error
from gsfmu.model.linearize import error_linearization, error_state
from gsfmu.model.trim import trim_helix

SIGMA = DesignSpec().sampled_decay_fraction * DesignSpec().decay_min


def _step_map(tr, vehicle, schedule, h, extrapolation, t_k=7.0, p0=(3.0, -1.0, 2.0), psi0=0.4):
    """One communication step of the FMU loop as code: DiscreteController samples at t_k,
    Vehicle.integrate advances with u_k held or ramped (as AuvPlant does), in the error
    coordinates [x_E,k; x_E,k-1; u_k-1 - u_C] -> [x_E,k+1; x_E,k; u_k - u_C]."""
    ref = HelixReference(tr, p0, psi0)
    u_C = np.asarray(tr.inputs, float)

    def plant_state(x_E, t):
        p_C, lam_C = tr.helix(t, p0=p0, psi0=psi0)
        p, lam = pose_from_error(x_E[6:12], p_C, lam_C, "eq59")
        return np.concatenate([tr.nu + x_E[:6], p, lam])

    def F(z):
        x_k, x_km1 = plant_state(z[:12], t_k), plant_state(z[12:24], t_k - h)
        ctl = DiscreteController(schedule, u0=u_C + z[24:], schedule_on="reference")
        ctl.step(t_k - h, x_km1[:6], x_km1[6:9], x_km1[9:12], ref(t_k - h))
        u_k = ctl.step(t_k, x_k[:6], x_k[6:9], x_k[9:12], ref(t_k))
        rate = (u_k - (u_C + z[24:])) / h if extrapolation else None
        x_next = np.array(vehicle.integrate(x_k, u_k, h, 0.002, u_rate=rate))
        return np.concatenate([error_state(x_next, tr, t_k + h, "eq59", p0, psi0), z[:12], u_k - u_C])
    return F


@pytest.mark.parametrize("extrapolation", [0, 1])
@pytest.mark.parametrize("key", [(2.0, 4.6, 19.5), (2.0, -2.0, 7.0)])
def test_sampled_loop_matrix_is_the_linearized_fmu_step(key, extrapolation, paper_table, vehicle):
    """The 29-state matrix equals the Jacobian of the step the FMUs take (controller law and
    plant integration as code, not as formulas), at a node and between nodes."""
    tr = trim_helix(key[0], math.radians(key[1]), math.radians(key[2]), vehicle)
    sch = GainSchedule(paper_table)
    h = 0.1
    F = _step_map(tr, vehicle, sch, h, extrapolation)
    scale = np.ones(29)
    scale[28] = tr.inputs[4]                          # rpm: the propeller command u_k-1
    J = np.empty((29, 29))
    for j in range(29):
        e = np.zeros(29)
        e[j] = 1e-6 * scale[j]
        J[:, j] = (F(e) - F(-e)) / (2 * e[j])
    M = sampled_loop_matrix(error_linearization(tr, vehicle, coords="eq59"), sch.gains(tr.eta.as_array()), h,
                            extrapolation)
    # Row-scaled comparison: the rpm row is ~1e3 larger than the others; finite differences
    # (step 1e-6) and RK4 (2 ms substeps) leave ~1e-8 of the row size.
    rows = np.maximum(np.abs(M).max(axis=1, keepdims=True), 1.0)
    np.testing.assert_allclose(J / rows, M / rows, rtol=0, atol=1e-6)


def _simulate_linear_loop(lin, K, h, extrapolation, T, seed=0):
    """The linearized sampled loop stepped in time, independently of sampled_loop_matrix:
    the plant x' = A x + B u(t) by RK4 (20 substeps per step) with u held or ramped, the law
    u_k = u_k-1 + K_x (x_k - x_k-1) + h K3 (S1 x_kin,k + S2 u_k-1).  Returns |x| and |u|
    (rpm / 1000) per communication point."""
    A, B = lin.A, lin.B
    Kx, K3 = K[:, :12], K[:, 12:]
    rng = np.random.default_rng(seed)
    x = 1e-3 * rng.standard_normal(12)
    x_prev, u_prev = x.copy(), np.zeros(5)
    n_sub = 20
    dt = h / n_sub
    norms = []
    for _ in range(int(round(T / h))):
        u = u_prev + Kx @ (x - x_prev) + h * K3 @ (S1 @ x[6:12] + S2 @ u_prev)
        ramp = (u - u_prev) / h if extrapolation else np.zeros(5)
        x_prev = x.copy()
        for i in range(n_sub):
            def f(xx, tau):
                return A @ xx + B @ (u + ramp * tau)
            tau = i * dt
            k1 = f(x, tau)
            k2 = f(x + 0.5 * dt * k1, tau + 0.5 * dt)
            k3 = f(x + 0.5 * dt * k2, tau + 0.5 * dt)
            k4 = f(x + dt * k3, tau + dt)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        u_prev = u
        scaled_u = u.copy()
        scaled_u[4] /= 1000.0
        norms.append(math.sqrt(x @ x + x_prev @ x_prev + scaled_u @ scaled_u))
    return np.array(norms)


@pytest.mark.parametrize("coupling", list(COUPLINGS))
def test_h_max_is_where_the_linear_sampled_loop_stops_decaying(coupling, paper_points, paper_table):
    """At 0.95 h_max the simulated loop decays at least at the margin
    rate sigma = decay_min / 2 over the second half of 60 s; at 1.1 h_max it grows."""
    for key, (tr, lin, K) in paper_points.items():
        rec = next(r for r in paper_table.points if np.allclose(r["eta"], tr.eta.as_array()))
        hm = rec["h_max"][coupling]
        T = 60.0
        ok = _simulate_linear_loop(lin, K, 0.95 * hm, COUPLINGS[coupling], T)
        half = len(ok) // 2
        assert ok[-1] / ok[half] <= math.exp(-SIGMA * (len(ok) - 1 - half) * 0.95 * hm), (key, coupling)
        bad = _simulate_linear_loop(lin, K, 1.1 * hm, COUPLINGS[coupling], T)
        half = len(bad) // 2
        assert bad[-1] > bad[half], (key, coupling)


def _simulate_servo_loop(lin, K, servos, h, extrapolation, T, seed=0):
    """The linearized sampled loop of a table designed with actuators, stepped in time
    independently of sampled_loop_matrix: x_E' = A x_E + B a, a' = (u(t) - a) / T_a by RK4
    (40 substeps per step) with u held or ramped, the law u_k = u_k-1 + K_x (x_k - x_k-1) +
    Ka (a_k - a_k-1) + h K3 (S1 x_kin,k + S2 u_k-1).  Returns |[x; a; u]| per point."""
    A, B = lin.A, lin.B
    tau_inv = 1.0 / np.asarray(servos.time_constants)
    Kx, K3, Ka = K[:, :12], K[:, 12:17], K[:, 17:]
    rng = np.random.default_rng(seed)
    x, a = 1e-3 * rng.standard_normal(12), np.zeros(5)
    x_prev, a_prev, u_prev = x.copy(), a.copy(), np.zeros(5)
    n_sub = 40
    dt = h / n_sub
    norms = []
    for _ in range(int(round(T / h))):
        u = u_prev + Kx @ (x - x_prev) + Ka @ (a - a_prev) + h * K3 @ (S1 @ x[6:12] + S2 @ u_prev)
        ramp = (u - u_prev) / h if extrapolation else np.zeros(5)
        x_prev, a_prev = x.copy(), a.copy()
        z = np.concatenate([x, a])
        for i in range(n_sub):
            def f(zz, t):
                return np.concatenate([A @ zz[:12] + B @ zz[12:], tau_inv * (u + ramp * t - zz[12:])])
            t = i * dt
            k1 = f(z, t)
            k2 = f(z + 0.5 * dt * k1, t + 0.5 * dt)
            k3 = f(z + 0.5 * dt * k2, t + 0.5 * dt)
            k4 = f(z + dt * k3, t + dt)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x, a, u_prev = z[:12], z[12:], u
        scale = np.array([1.0, 1.0, 1.0, 1.0, 1e-3])          # rpm / 1000
        norms.append(math.sqrt(z @ z + (scale * u) @ (scale * u)))
    return np.array(norms)


@pytest.mark.parametrize("coupling", list(COUPLINGS))
def test_h_max_of_a_table_designed_with_actuators(coupling, actuator_table, vehicle):
    """A table designed with actuator dynamics stores h_max too (the sampled loop with the
    servo states and Ka): at 0.95 h_max the simulated loop decays at least at the margin
    rate over the second half of 40 s, at 1.1 h_max it grows; the loop holds its rate up to a
    few per cent of a 0.1 s servo's h_max, not beyond (h_max below 1 s, above 10 ms)."""
    from gsfmu.model.actuators import ActuatorParams
    table = GainTable.load(actuator_table)
    assert table.actuators is not None
    servos = ActuatorParams.from_dict(table.actuators)
    for rec in table.points[::2]:                    # three of the six points (time)
        tr = trim_helix(*rec["eta"], vehicle)
        lin = error_linearization(tr, vehicle, coords="eq59")
        K = np.asarray(table.K[tuple(rec["index"])])
        hm = rec["h_max"][coupling]
        assert 0.01 < hm < 1.0, rec["eta"]
        ok = _simulate_servo_loop(lin, K, servos, 0.95 * hm, COUPLINGS[coupling], 40.0)
        half = len(ok) // 2
        assert ok[-1] / ok[half] <= math.exp(-SIGMA * (len(ok) - 1 - half) * 0.95 * hm), (rec["eta"], coupling)
        bad = _simulate_servo_loop(lin, K, servos, 1.1 * hm, COUPLINGS[coupling], 40.0)
        half = len(bad) // 2
        assert bad[-1] > bad[half], (rec["eta"], coupling)


def test_h_max_per_coupling_and_the_issue_measurement(paper_table):
    """Ramped commands halve the usable step: instability was measured from about
    0.14 s (ramped) and 0.26 s (held); h_max lies a few per cent below where the loop goes
    unstable, so it must be below those and above 80 % of them."""
    for rec in paper_table.points:
        held, ramped = rec["h_max"]["held"], rec["h_max"]["extrapolated"]
        assert 0.8 * 0.26 < held < 0.26 and 0.8 * 0.14 < ramped < 0.14, rec["eta"]


@pytest.mark.parametrize("coupling", list(COUPLINGS))
def test_h_max_found_from_above_equals_h_max_found_from_below(coupling, paper_points, paper_table):
    """A scan that starts where the margin already fails (a fast design's case) comes down to
    the h_max the upward scan stored."""
    tr, lin, K = paper_points[(2.0, 0.0, 0.0)]
    spec = DesignSpec.from_dict(paper_table.spec)
    sigma = spec.sampled_decay_fraction * spec.decay_min
    rec = next(r for r in paper_table.points if np.allclose(r["eta"], tr.eta.as_array()))
    stored = rec["h_max"][coupling]
    assert h_max(lin, K, COUPLINGS[coupling], sigma, h_min=1.5 * stored) == pytest.approx(stored, rel=1e-4)


def test_h_max_at_is_the_minimum_over_the_weighted_nodes(paper_table):
    sch = GainSchedule(paper_table)
    grid = paper_table.h_max_grid("extrapolated")
    yr, g = paper_table.yaw_rates, paper_table.gammas
    # On a node: the node's own value.
    assert sch.h_max_at((2.0, yr[1], g[1])) == grid[0, 1, 1]
    # Inside a cell: the minimum of its four corners, below every one of them.
    inside = sch.h_max_at((2.0, 0.5 * (yr[0] + yr[1]), 0.3 * g[1]))
    assert inside == grid[0, 0:2, 0:2].min()
    # On a cell edge (gamma on a node): the two corners of that edge only.
    assert sch.h_max_at((2.0, 0.5 * (yr[1] + yr[2]), g[0]), "held") == paper_table.h_max_grid("held")[0, 1:3, 0].min()
    # Outside: clamped to the box (the nearest edge), and not counted as a gain query.
    assert sch.h_max_at((2.0, 10.0, 10.0)) == grid[0, -1, -1] and sch.clamp_count == 0


def test_h_max_at_between_nodes_is_below_the_true_h_max_there(paper_table, vehicle):
    """Conservative in fact, not only by construction: at interpolated points (re-trimmed and
    re-linearized, interpolated gains) the true h_max is at least the value h_max_at gives."""
    from gsfmu.control.analysis import h_max
    sch = GainSchedule(paper_table)
    for yr, g in ((2.3, 9.75), (-3.1, 15.0)):
        tr = trim_helix(2.0, math.radians(yr), math.radians(g), vehicle)
        lin = error_linearization(tr, vehicle, coords="eq59")
        K = sch.gains(tr.eta.as_array())
        for name, c in COUPLINGS.items():
            assert h_max(lin, K, c, SIGMA) >= sch.h_max_at(tr.eta.as_array(), name), (yr, g, name)


def test_version_1_tables_load_but_have_no_h_max(paper_table):
    d = json.loads(json.dumps(paper_table.to_dict()))      # a copy: to_dict shares the records
    assert d["version"] == 2
    d["version"] = 1
    for rec in d["points"]:
        del rec["h_max"], rec["command_response"]
    old = GainTable.from_dict(d)
    np.testing.assert_array_equal(old.K, paper_table.K)
    with pytest.raises(ValueError, match="re-run gsfmu design"):
        GainSchedule(old).h_max_at((2.0, 0.0, 0.0))


def test_stored_command_responses_are_the_design_models(paper_points, paper_table):
    """Figure 10 data: the stored bandwidth is where |T_ii| crosses DC / sqrt(2) (checked on
    the frequency response, to 1e-6), the peak is the maximum over a dense grid (to 1e-3),
    for both operators; and the two differ only by the -K2 zeta path."""
    w = np.logspace(-3, 3, 6001)
    for key, (tr, lin, K) in paper_points.items():
        rec = next(r for r in paper_table.points if np.allclose(r["eta"], tr.eta.as_array()))
        for op in ("implemented", "lmi"):
            data = rec["command_response"][op]
            H = frequency_response(lin, K, w, op)
            dc = np.abs(np.diagonal(frequency_response(lin, K, [0.0], op)[0]))
            for c in range(4):
                bw = data["bandwidth"][c]
                at_bw = abs(frequency_response(lin, K, [bw], op)[0, c, c])
                assert at_bw == pytest.approx(dc[c] / math.sqrt(2), rel=1e-6), (key, op, c)
                assert np.all(np.abs(H[w < 0.999 * bw, c, c]) > dc[c] / math.sqrt(2)), (key, op, c)
                assert data["peak"][c] == pytest.approx(np.abs(H[:, c, c]).max(), rel=1e-3), (key, op, c)
        # The -K2 zeta path: the implemented loop's response minus the LMI operator's is the
        # response to B2 (-K2 zeta), computed from the closed-loop matrix directly.
        from gsfmu.control.closed_loop import design_closed_loop
        from gsfmu.control.plant import augmented_plant
        _, B2 = augmented_plant(lin)
        F = design_closed_loop(lin, K)
        s = 1j * w[::500, None, None]
        extra = (np.linalg.solve(s * np.eye(17) - F, -B2 @ K[:, 6:10]))[:, 6:10, :]
        diff = frequency_response(lin, K, w[::500], "implemented") - frequency_response(lin, K, w[::500], "lmi")
        np.testing.assert_allclose(diff, extra, rtol=1e-9, atol=1e-12)
