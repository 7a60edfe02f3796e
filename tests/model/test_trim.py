"""Helical trims (paper section 3.2) and the helix they generate (eq. 26-27)."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gsfmu.model.params import NPS_AUV
from gsfmu.model.trim import RESIDUAL_TOL, TABLE_I_POINTS, Eta, TrimError, trim_helix
from gsfmu.model.vehicle import Vehicle


@pytest.mark.parametrize("V", [0.8, 1.5, 1.8288, 2.0, 2.5])
def test_straight_and_level_trim_is_analytic(vehicle, V):
    tr = trim_helix(V, 0.0, 0.0, vehicle)
    np.testing.assert_allclose(tr.inputs[:4], 0.0, atol=1e-12)
    assert tr.inputs[4] == pytest.approx(V / 0.012 * 60 / (2 * math.pi), rel=1e-12)
    np.testing.assert_allclose(tr.nu, [V, 0, 0, 0, 0, 0], atol=1e-12)


def _assert_is_the_helix_trim(vehicle, tr, V, yaw_rate_deg, gamma_deg):
    """The trim definition (eq. 24-26) checked on the model itself, not on the solver's own
    residual: zero accelerations at any heading (measured <= 4e-17 at the 18 points of the
    tests; bound 1e-14, the round-off of forces ~1e4 N over masses ~6e3 kg), speed V, Euler
    rates [0, 0, psi_dot], climb rate V sin(gamma), roll and bow planes 0, inputs within
    their limits."""
    assert tr.phi == 0.0 and tr.inputs[1] == 0.0
    for psi in (0.0, 1.234, -2.9):
        nu_dot = vehicle.nu_dot(tr.nu, tr.phi, tr.theta, psi, tr.inputs, saturate=False)
        assert max(abs(a) for a in nu_dot) <= 1e-14, nu_dot
    assert np.linalg.norm(tr.v) == pytest.approx(V, rel=1e-14)
    x = np.concatenate([tr.nu, [0, 0, 0, tr.phi, tr.theta, 0.7]])
    f = vehicle.derivatives(x, tr.inputs)
    np.testing.assert_allclose(f[9:12], [0, 0, math.radians(yaw_rate_deg)], atol=1e-14)
    assert -f[8] == pytest.approx(V * math.sin(math.radians(gamma_deg)), abs=1e-13)
    lo, hi = vehicle.params.limits.lower, vehicle.params.limits.upper
    assert all(lo[i] <= tr.inputs[i] <= hi[i] for i in range(5))


def test_table_i_trims_satisfy_the_paper_constraints(table_i_trims, vehicle):
    for (V, yr, g), tr in table_i_trims.items():
        assert tr.residual <= RESIDUAL_TOL
        _assert_is_the_helix_trim(vehicle, tr, V, yr, g)


@pytest.mark.parametrize("V", [1.5, 2.5])
@pytest.mark.parametrize("yr,g", [(yr, g) for _, yr, g in TABLE_I_POINTS])
def test_table_i_helices_also_trim_at_other_speeds(vehicle, V, yr, g):
    """Every Table I helix trims at 1.5 and 2.5 m/s too (within the actuator limits: what
    does not fit is test_limit_error_names_input_value_and_limit's case)."""
    _assert_is_the_helix_trim(vehicle, trim_helix(V, math.radians(yr), math.radians(g), vehicle), V, yr, g)


def test_limit_error_names_input_value_and_limit():
    # The source's 1500 rpm limit cannot hold V = 2 m/s (1591.5 rpm needed).
    lim = dataclasses.replace(NPS_AUV.limits, n_max=1500.0)
    slow = Vehicle(dataclasses.replace(NPS_AUV, limits=lim))
    with pytest.raises(TrimError, match=r"n = 1591\.5 rpm is outside its limit \[0, 1500\] rpm"):
        trim_helix(2.0, 0.0, 0.0, slow)
    with pytest.raises(TrimError, match=r"delta_d = .* deg is outside its limit \[-20, 20\] deg"):
        trim_helix(2.0, math.radians(20.0), 0.0)


@pytest.mark.parametrize("args,field", [
    ((0.0, 0.0, 0.0), "speed"), ((-1.0, 0.0, 0.0), "speed"), ((float("nan"), 0.0, 0.0), "speed"),
    ((2.0, float("inf"), 0.0), "yaw_rate"), ((2.0, 0.0, math.pi / 2), "gamma"),
    ((2.0, 0.0, "x"), "gamma"), ((2.0, None, 0.0), "yaw_rate")])
def test_bad_eta_names_the_argument(args, field):
    with pytest.raises(ValueError, match=field):
        trim_helix(*args)


def test_paper_units_constructor():
    e = Eta.from_paper_units(2.0, 4.6, 19.5)
    assert e.yaw_rate == pytest.approx(math.radians(4.6)) and e.gamma == pytest.approx(math.radians(19.5))


def test_continuation_guess_gives_the_same_trim(table_i_trims, vehicle):
    tr0 = table_i_trims[(2.0, 4.6, 19.5)]
    tr1 = trim_helix(2.0, math.radians(4.7), math.radians(19.5), vehicle, guess=tr0)
    tr2 = trim_helix(2.0, math.radians(4.7), math.radians(19.5), vehicle)
    np.testing.assert_allclose(tr1.inputs, tr2.inputs, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("pt", TABLE_I_POINTS)
def test_nonlinear_plant_on_trim_follows_the_helix(vehicle, table_i_trims, pt):
    """Eq. (27): started on the trim with the trim inputs, the plant stays on the helix."""
    tr = table_i_trims[pt]
    p0, psi0 = np.array([3.0, -2.0, 10.0]), 0.4
    x0 = np.concatenate([tr.nu, p0, [tr.phi, tr.theta, psi0]])
    ts = np.linspace(0, 10, 11)
    sol = solve_ivp(lambda t, x: vehicle.derivatives(x, tr.inputs), (0, 10), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=ts)
    assert sol.success
    p_C, lam_C = tr.helix(ts, p0=p0, psi0=psi0)
    assert np.max(np.linalg.norm(sol.y[6:9].T - p_C, axis=1)) <= 1e-6
    assert np.max(np.abs(sol.y[9:12].T - lam_C)) <= 1e-8


def test_helix_is_continuous_in_the_yaw_rate(table_i_trims):
    # The closed form must tend to the straight line as psi_dot -> 0 (no 1/psi_dot blow-up).
    tr = table_i_trims[(2.0, 4.6, 0.0)]
    tiny = dataclasses.replace(tr, eta=Eta(tr.eta.speed, 1e-12, tr.eta.gamma))
    zero = dataclasses.replace(tr, eta=Eta(tr.eta.speed, 0.0, tr.eta.gamma))
    np.testing.assert_allclose(tiny.helix(50.0, psi0=0.3)[0], zero.helix(50.0, psi0=0.3)[0], atol=1e-9)


def test_every_point_of_every_named_design_grid_trims():
    """The named grids of ``gsfmu design --grid`` (the wide grid's 45 points included, which
    the README names but the tests do not design) are all trimmable within the actuator
    limits, so a design over them starts."""
    from gsfmu.control.design import GRIDS
    for name, (speeds, yaw_rates, gammas) in GRIDS.items():
        for V in speeds:
            for yr in yaw_rates:
                for g in gammas:
                    tr = trim_helix(V, math.radians(yr), math.radians(g))
                    assert tr.residual < RESIDUAL_TOL, (name, V, yr, g, tr.residual)
