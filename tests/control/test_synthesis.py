"""Posterior checks of the H-infinity LMI design, from K alone."""
import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from gsfmu.control.closed_loop import design_closed_loop
from gsfmu.control.plant import SynthesisModel, synthesis_model
from gsfmu.control.schedule import GainSchedule, GainTable, eta_from_state
from gsfmu.control.spec import S1, S2, SOLVERS, DesignSpec
from gsfmu.control.synthesis import SynthesisError, damping, hinf_norm, riccati_gamma, synthesize_hinf

SPEC = DesignSpec()


def test_every_design_point_was_designed(paper_table):
    assert len(paper_table.points) == 6
    for rec in paper_table.points:
        assert rec["status"] in ("optimal", "optimal_inaccurate")
        assert set(rec) >= {"eta", "gamma_bound", "hinf_norm", "eigenvalues", "min_damping", "cond_K3",
                            "status", "solve_time", "trim_inputs"}


def test_closed_loop_is_in_the_pole_region(paper_points):
    for key, (tr, lin, K) in paper_points.items():
        ev = np.linalg.eigvals(design_closed_loop(lin, K))
        assert ev.real.max() <= -SPEC.decay_min + 1e-6, key
        assert damping(ev).min() >= SPEC.zeta_min - 1e-6, key
        assert np.abs(ev).max() <= SPEC.radius_max * (1 + 1e-6), key


def _record(table, tr):
    return next(r for r in table.points if np.allclose(r["eta"], tr.eta.as_array()))


def test_posterior_hinf_norm_is_below_the_lmi_bound(paper_points, paper_table):
    for key, (tr, lin, K) in paper_points.items():
        m = synthesis_model(lin, SPEC)
        norm = hinf_norm(m.A + m.B2 @ K, m.B1, m.C1 + m.D12 @ K, m.D11)
        assert norm <= _record(paper_table, tr)["gamma_bound"] * (1 + 1e-3), key


@pytest.mark.parametrize("key", [(2.0, 0.0, 0.0), (2.0, 4.6, 19.5), (2.0, -4.6, 0.0)])
def test_region_free_lmi_gamma_equals_the_riccati_optimum(paper_points, key):
    """Without pole regions the LMI optimum is the Riccati (bisection) optimum.  The LMIs'
    strictness margin eps biases the LMI's gamma upwards, and how far depends on the
    machine's arithmetic at the solver's last iterations (measured at (2, 0, 0) with eps =
    1e-7: 1.3e-4 on an AMD EPYC, < 1e-4 on an Intel Xeon); with eps = 1e-9 and Clarabel at
    1e-9 it is 3.1e-5 / 7.3e-6 / 9.9e-6 at the three points (AMD EPYC), bound 1e-4.  The
    controller the LMIs give achieves a closed-loop norm between the two: no controller beats
    the optimum (to the 1e-5 to which hinf_norm and the bisection agree: measured 2e-6
    below it) and the LMI's gamma bounds the achieved norm."""
    tr, lin, _ = paper_points[key]
    spec = DesignSpec(solver="clarabel", solver_tol=1e-9, eps=1e-9)
    res = synthesize_hinf(lin, spec, regions=False, two_stage=False)
    ric = riccati_gamma(synthesis_model(lin, spec), tol=1e-9)
    assert res.gamma_min == pytest.approx(ric, rel=1e-4)
    assert ric * (1 - 1e-5) <= res.hinf_norm <= res.gamma_min * (1 + 1e-6)


def test_regions_cost_performance_but_never_beat_riccati(paper_points, paper_table):
    for key, (tr, lin, K) in paper_points.items():
        ric = riccati_gamma(synthesis_model(lin, SPEC), tol=1e-6)
        rec = _record(paper_table, tr)
        assert rec["gamma_min"] >= ric * (1 - 1e-4) and rec["hinf_norm"] >= ric * (1 - 1e-4), key


def test_stage2_radius_bound_is_inactive_so_its_diagonal_relaxation_is_exact(paper_table):
    """Stage 2 bounds diag(X) <= x_max (a relaxation of X <= x_max I, cheaper for Clarabel);
    with lambda_max(X) below x_max the solution is also optimal for the full bound."""
    for rec in paper_table.points:
        assert rec["max_eig_X"] < SPEC.x_max, rec["eta"]


def test_solver_blas_threads_are_limited_during_the_solve_and_restored():
    import scipy.linalg.cython_blas  # noqa: F401
    from threadpoolctl import threadpool_info

    from gsfmu.control.synthesis import _single_threaded_blas

    def blas_threads():
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    before = blas_threads()
    assert before, "scipy's BLAS not found"
    with _single_threaded_blas():
        assert all(n == 1 for n in blas_threads())
    assert blas_threads() == before


def test_K3_is_invertible_on_the_grid_and_between(paper_table):
    sch = GainSchedule(paper_table)
    for yr in np.linspace(-4.6, 4.6, 9):
        for g in np.linspace(0.0, 19.5, 7):
            K = sch.gains((2.0, math.radians(yr), math.radians(g)))
            assert np.linalg.cond(K[:, 12:]) < 1e8


def test_zero_steady_state_error_on_the_integrated_channels(paper_points):
    """DC gain from zeta to S1 x_kinE is the identity on the four integrated channels."""
    for key, (tr, lin, K) in paper_points.items():
        Acl = design_closed_loop(lin, K)
        K2 = K[:, 6:12]
        Bz = np.zeros((17, 6))
        Bz[:6] = -lin.B_d @ K2                  # u = K x - K2 zeta
        Bz[12:] = -S1 - S2 @ K2                 # x_I' = S1 (x_kinE - zeta) + S2 u
        Cz = np.hstack([np.zeros((5, 6)), S1, np.zeros((5, 5))])
        dc = -Cz @ np.linalg.solve(Acl, Bz)
        np.testing.assert_allclose(dc, S1, atol=1e-8)


def test_gain_table_round_trip_and_validation(paper_table, tmp_path):
    path = paper_table.save(tmp_path / "t.json")
    back = GainTable.load(path)
    assert np.array_equal(back.K, paper_table.K) and back.points == paper_table.points
    assert back.meta["versions"]["cvxpy"] and back.spec["zeta_min"] == SPEC.zeta_min
    assert not list(tmp_path.glob("*.tmp"))
    bad = paper_table.to_dict()
    bad["version"] = 99
    with pytest.raises(ValueError, match="version"):
        GainTable.from_dict(bad)
    with pytest.raises(ValueError, match="shape"):
        GainTable([2.0], [0.0, 1.0], [0.0], np.zeros((1, 1, 1, 5, 17)))


def test_multilinear_interpolation_matches_scipy(paper_table):
    # Two independent paths: GainSchedule against RegularGridInterpolator (method linear)
    # over the non-trivial axes (the single speed is held).
    sch = GainSchedule(paper_table)
    interp = RegularGridInterpolator((paper_table.yaw_rates, paper_table.gammas), paper_table.K[0])
    rng = np.random.default_rng(1)
    for _ in range(20):
        yr = rng.uniform(paper_table.yaw_rates[0], paper_table.yaw_rates[-1])
        g = rng.uniform(paper_table.gammas[0], paper_table.gammas[-1])
        np.testing.assert_allclose(sch.gains((2.0, yr, g)), interp([yr, g])[0], rtol=1e-12, atol=1e-9)
    assert not sch.clamped and sch.clamp_count == 0


def test_interpolation_is_clamped_and_counted(paper_table):
    sch = GainSchedule(paper_table)
    edge = sch.gains((2.0, paper_table.yaw_rates[-1], paper_table.gammas[0]))
    out = sch.gains((2.0, 1.0, -0.5))           # far outside in yaw rate and gamma
    np.testing.assert_array_equal(out, edge)
    assert sch.clamped and sch.clamp_count == 1
    sch.gains((2.7, 0.0, 0.1))                  # off the single-speed axis: held, not counted
    assert sch.clamp_count == 1


def test_measured_scheduling_variable_recovers_eta_on_trims(table_i_trims):
    for (V, yr, g), tr in table_i_trims.items():
        eta = eta_from_state(tr.nu, [tr.phi, tr.theta, 0.3])
        np.testing.assert_allclose(eta, [V, math.radians(yr), math.radians(g)], atol=1e-12)


@pytest.mark.parametrize("bad", [dict(W3=(1, 1, 0, 1, 1)), dict(zeta_min=1.2), dict(W1=(1.0,) * 5),
                                 dict(decay_min=9.0), dict(backoff=0.9), dict(input_peak=(1.0,) * 4),
                                 dict(input_peak=(math.inf,) * 4 + (0.0,))])
def test_invalid_design_spec_is_rejected(bad):
    with pytest.raises(ValueError, match="DesignSpec"):
        DesignSpec(**bad)


def test_design_spec_round_trips_through_json_with_unbounded_inputs():
    """JSON has no infinity: an unbounded input_peak entry is written as null and read back."""
    import json
    spec = DesignSpec(input_peak=(math.inf,) * 4 + (0.8,))
    d = json.loads(json.dumps(spec.to_dict(), allow_nan=False))
    assert d["input_peak"] == [None] * 4 + [0.8] and DesignSpec.from_dict(d) == spec


@pytest.mark.slow
def test_input_peak_bounds_the_thrust_row_on_the_lyapunov_ellipsoid(paper_points, paper_table):
    """DesignSpec.input_peak on the propeller: K_n X K_n^T <= peak^2 holds for the solution
    (the Schur complement of the added LMI, to the solver's tolerance), the bound is active
    (the unbounded design reaches 1.65 there), the thrust row's heading gain drops (measured
    2.9e5 -> 5.0e4 rpm/rad) and the pole region and the H-infinity bound still hold."""
    tr, lin, K = paper_points[(2.0, 4.6, 0.0)]
    peak = 0.8
    spec = DesignSpec(input_peak=(math.inf,) * 4 + (peak,))
    res = synthesize_hinf(lin, spec)
    assert res.info["input_peak"][4] <= peak * (1 + 1e-4)
    assert _record(paper_table, tr)["input_peak"][4] > 1.5 * peak
    assert abs(res.K[4, 11]) < abs(K[4, 11]) / 3
    ev = res.eigenvalues
    assert ev.real.max() <= -spec.decay_min + 1e-6 and damping(ev).min() >= spec.zeta_min - 1e-6
    assert np.abs(ev).max() <= spec.radius_max * (1 + 1e-6) and res.hinf_norm <= res.gamma_bound * (1 + 1e-3)


# --------------------------------------------------------------------------- the two solvers
# Two points of the default grids: a node of the paper grid and a node of the wide grid off
# the paper's (another speed, yaw rate and gamma); the actuator-aware point is in
# tests/test_actuator_design.py.
CROSS_CHECK_POINTS = [(2.0, 4.6, 0.0), (2.5, -2.3, -19.5)]
# Stage 2 is flat (docs/design.md "The solver"): two interior-point solvers stopping within
# their tolerances end at different points of the optimal face, as two machines do.  How far
# apart is set by where on the face each stops, not by the tolerances: measured 0.06 % at
# (2, 4.6, 0), 2.3 % at (2.5, -2.3, -19.5) and 2.5 % at the actuator point (2, 4.6, 19.5),
# where Clarabel alone moves 0.5 % from tolerance 1e-7 to 1e-8 and CVXOPT's gap tolerance
# (1e-6 to 1e-9) changes the distance by 1 % either way.  The bound is 3 %: the 2 % that
# designs on other machines are allowed (tests/test_reference_tables.py FRESH_GAIN_TOL) is
# not met by the two solvers at two of the three points.
SOLVER_GAIN_TOL = 0.03


def _lin(V, yr, g):
    from gsfmu.model.linearize import error_linearization
    from gsfmu.model.trim import trim_helix
    return error_linearization(trim_helix(V, math.radians(yr), math.radians(g)), coords="eq59")


@pytest.fixture(scope="module")
def both_solvers():
    """{point: {solver: GainResult}} at CROSS_CHECK_POINTS."""
    return {pt: {name: synthesize_hinf(_lin(*pt), DesignSpec(solver=name)) for name in SOLVERS}
            for pt in CROSS_CHECK_POINTS}


def passes_posterior_checks(res, model: SynthesisModel, spec: DesignSpec) -> bool:
    """The closed loop of K on the synthesis model, recomputed here: H-infinity norm within
    the LMI bound, every pole in the region (damping, decay, disk), 1e-6 relative slack."""
    ev = np.linalg.eigvals(model.A + model.B2 @ res.K)
    norm = hinf_norm(model.A + model.B2 @ res.K, model.B1, model.C1 + model.D12 @ res.K, model.D11)
    return bool(norm <= res.gamma_bound * (1 + 1e-6) and damping(ev).min() >= spec.zeta_min * (1 - 1e-6)
                and ev.real.max() <= -spec.decay_min * (1 - 1e-6) and np.abs(ev).max() <= spec.radius_max * (1 + 1e-6))


@pytest.mark.slow
@pytest.mark.parametrize("pt", CROSS_CHECK_POINTS)
def test_cvxopt_and_clarabel_agree_and_both_pass_the_posterior_checks(both_solvers, pt):
    """Each solver made its own gain; they agree within SOLVER_GAIN_TOL (largest entry
    difference over the largest entry), and gamma_1, stage 1's optimum, to 2e-4 relative
    (CVXOPT stops at a relative duality gap of 1e-4, DesignSpec.cvxopt_reltol, Clarabel at
    1e-7; a factor 2 for the primal residual both allow)."""
    res = both_solvers[pt]
    assert {name: r.solver for name, r in res.items()} == {name: name for name in SOLVERS}
    assert all(r.fallback is None for r in res.values())
    a, b = res["cvxopt"], res["clarabel"]
    assert np.abs(a.K - b.K).max() / np.abs(b.K).max() <= SOLVER_GAIN_TOL
    assert a.gamma_min == pytest.approx(b.gamma_min, rel=2e-4)
    model = synthesis_model(_lin(*pt), SPEC)
    for name, r in res.items():
        assert passes_posterior_checks(r, model, SPEC), name


@pytest.mark.slow
def test_a_point_where_cvxopt_fails_is_designed_by_clarabel_and_says_so(both_solvers, caplog):
    """CVXOPT capped at 3 iterations cannot converge (cvxpy raises SolverError): the point is
    designed by Clarabel, the same computation as a Clarabel design (bit-identical on one
    machine), with the reason recorded and logged."""
    import logging
    pt = CROSS_CHECK_POINTS[0]
    with caplog.at_level(logging.WARNING, logger="gsfmu.control.synthesis"):
        res = synthesize_hinf(_lin(*pt), DesignSpec(cvxopt_max_iters=3))
    assert res.solver == "clarabel" and "cvxopt failed" in res.fallback and "stage 1" in res.fallback
    assert any("designing the point with clarabel" in r.getMessage() for r in caplog.records)
    np.testing.assert_array_equal(res.K, both_solvers[pt]["clarabel"].K)


def test_the_solver_is_part_of_the_specification():
    """A table records the solver in its spec; a spec written without one was Clarabel's."""
    assert DesignSpec().solver == "cvxopt" and SOLVERS == ("cvxopt", "clarabel")
    d = DesignSpec(solver="clarabel").to_dict()
    assert DesignSpec.from_dict(d).solver == "clarabel"
    del d["solver"]
    assert DesignSpec.from_dict(d) == DesignSpec(solver="clarabel")
    for bad in (dict(solver="scs"), dict(cvxopt_max_iters=0), dict(cvxopt_tol=0.0)):
        with pytest.raises(ValueError, match="DesignSpec"):
            DesignSpec(**bad)


# --------------------------------------------------------------------------- the grid's mirror symmetry
def _symmetric_vehicle():
    """The NPS AUV with its products of inertia Ixy = Iyz set to 0: laterally symmetric."""
    import dataclasses

    from gsfmu.model.params import NPS_AUV
    from gsfmu.model.vehicle import Vehicle
    return Vehicle(dataclasses.replace(NPS_AUV, Ixy=0.0, Iyz=0.0))


def _model(vehicle, V, yr, g):
    from gsfmu.model.linearize import error_linearization
    from gsfmu.model.trim import trim_helix
    return synthesis_model(error_linearization(trim_helix(V, math.radians(yr), math.radians(g), vehicle), vehicle,
                                               coords="eq59"), SPEC)


def test_the_mirrored_gain_gives_the_reflected_closed_loop(paper_table):
    """For a symmetric vehicle the closed loop at -yaw rate with the mirrored gain is the
    reflection P (A + B2 K) P of the loop at +yaw rate: the same eigenvalues (to the 1e-12
    to which the two linearizations are each other's reflection) and the same H-infinity
    norm; mirroring twice is the identity."""
    from gsfmu.control.design import mirror_gain
    veh = _symmetric_vehicle()
    K = paper_table.K[0, 2, 1]                     # any gain of the right shape
    np.testing.assert_array_equal(mirror_gain(mirror_gain(K)), K)
    plus, minus = _model(veh, 2.0, 4.6, 19.5), _model(veh, 2.0, -4.6, 19.5)
    Km = mirror_gain(K)
    a = np.sort_complex(np.linalg.eigvals(plus.A + plus.B2 @ K))
    b = np.sort_complex(np.linalg.eigvals(minus.A + minus.B2 @ Km))
    np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9)
    n_plus = hinf_norm(plus.A + plus.B2 @ K, plus.B1, plus.C1 + plus.D12 @ K, plus.D11)
    n_minus = hinf_norm(minus.A + minus.B2 @ Km, minus.B1, minus.C1 + minus.D12 @ Km, minus.D11)
    assert n_minus == pytest.approx(n_plus, rel=1e-6)


def test_only_a_laterally_symmetric_vehicle_is_mirrored():
    """mirror_plan checks the data: the NPS AUV (Ixy = Iyz = -13.58 kg m^2) is asymmetric far
    beyond MIRROR_TOL and designs every point; with Ixy = Iyz = 0 each -yaw-rate point of
    the paper grid maps to its +yaw-rate twin; a propeller roll torque breaks it again."""
    from gsfmu.control.design import MIRROR_TOL, mirror_plan
    from gsfmu.model.vehicle import Vehicle
    grid = (np.array([2.0]), np.radians([-4.6, 0.0, 4.6]), np.radians([0.0, 19.5]))
    mirrors, err = mirror_plan(*grid, SPEC)
    assert mirrors == {} and err > 1e3 * MIRROR_TOL
    sym = _symmetric_vehicle()
    mirrors, err = mirror_plan(*grid, SPEC, sym)
    assert mirrors == {(0, 0, 0): (0, 2, 0), (0, 0, 1): (0, 2, 1)} and err < MIRROR_TOL
    mirrors, err = mirror_plan(*grid, SPEC, Vehicle(sym.params.with_coefficients(Kprop=1e-6)))
    assert mirrors == {} and err > MIRROR_TOL
    assert mirror_plan(*grid[:1], np.radians([0.0, 4.6]), grid[2], SPEC, sym) == ({}, None)    # no pairs


@pytest.mark.slow
def test_the_symmetric_shortcut_equals_a_direct_design():
    """A symmetric vehicle's table, designed in two processes: the -4.6 deg/s point is the
    mirror of the +4.6 one, within SOLVER_GAIN_TOL of a direct design there (the LMI optimum
    is the reflection; stage 2 ends elsewhere on its flat face), and passes the posterior
    checks on its own closed loop."""
    from gsfmu.control.design import design_point, design_table
    from gsfmu.model.trim import Eta
    veh = _symmetric_vehicle()
    table = design_table([2.0], np.radians([-4.6, 0.0, 4.6]), [0.0], SPEC, vehicle=veh, workers=2)
    assert table.meta["mirror"]["points"] == 1
    recs = {tuple(r["index"]): r for r in table.points}
    assert recs[(0, 0, 0)]["mirror_of"] == [0, 2, 0] and "mirror_of" not in recs[(0, 2, 0)]
    assert recs[(0, 0, 0)]["solver"] == recs[(0, 2, 0)]["solver"] == "cvxopt"
    _, _, direct = design_point(Eta(2.0, math.radians(-4.6), 0.0), SPEC, veh)
    K = table.K[0, 0, 0]
    assert np.abs(K - direct.K).max() / np.abs(direct.K).max() <= SOLVER_GAIN_TOL
    from gsfmu.control.reference_tables import posterior_checks
    assert posterior_checks(table) == []
    assert passes_posterior_checks(direct, _model(veh, 2.0, -4.6, 0.0), SPEC)
    # The sampled loop is reflected too: the same h_max, to the search's 1e-5 bisection.
    for c in ("held", "extrapolated"):
        assert recs[(0, 0, 0)]["h_max"][c] == pytest.approx(recs[(0, 2, 0)]["h_max"][c], rel=3e-5)


@pytest.mark.slow
def test_a_point_that_fails_in_a_worker_fails_the_table():
    """With worker processes the first failure (here an untrimmable yaw rate) is raised,
    naming the point, and no table is returned."""
    from gsfmu.control.design import design_table
    from gsfmu.model.trim import TrimError
    with pytest.raises((TrimError, SynthesisError), match="30"):
        design_table([2.0], np.radians([0.0, 4.6, 30.0]), [0.0], SPEC, workers=2)


@pytest.mark.slow
def test_a_table_designed_on_dask_survives_the_loss_of_a_worker():
    """design_table(scheduler=...) on a local Dask cluster of two worker processes: when the
    first point is done, the worker still designing a point is killed; Dask recomputes that
    point on another worker and the table is the one designed locally, bit for bit (two
    designs on one machine are identical), the mirrored point included."""
    import os
    import signal

    from distributed import Client, LocalCluster

    from gsfmu.control.design import design_table
    veh = _symmetric_vehicle()
    grid = ([2.0], np.radians([-4.6, 0.0, 4.6]), [0.0])
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as watcher:
        def kill_the_busy_worker(i, n, eta, rec):
            if killed:
                return
            busy = [addr for addr, keys in watcher.processing().items() if any("gsfmu-" in str(k) for k in keys)]
            for nanny in cluster.workers.values():
                if nanny.worker_address in busy[:1]:
                    os.kill(nanny.process.process.pid, signal.SIGKILL)
                    killed.append(nanny.worker_address)
        table = design_table(*grid, SPEC, vehicle=veh, scheduler=cluster.scheduler_address,
                             progress=kill_the_busy_worker)
    assert len(killed) == 1 and table.meta["scheduler"] and table.meta["mirror"]["points"] == 1
    local = design_table(*grid, SPEC, vehicle=veh)
    np.testing.assert_array_equal(table.K, local.K)
    assert [r.get("mirror_of") for r in table.points] == [[0, 2, 0], None, None]
