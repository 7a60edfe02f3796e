"""The NPS AUV plant against the reference note's test vectors and analytic properties."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gsfmu.model.params import NPS_AUV
from gsfmu.model.vehicle import OceanCurrent, Vehicle, mass_matrix

NU = [1.8, 0.05, 0.08, 0.02, 0.03, 0.04]
PHI, THETA, PSI = 0.05, 0.1, 0.3
# Reference section 2.14: [dr, ds, dbp, dbs, n] = [0.1, -0.1, 0.05, 0.05, 1400]: equal bow
# planes, i.e. delta_d = 0, delta_b = 0.05.
U = [0.0, 0.05, -0.1, 0.1, 1400.0]
# Row "current file with B1 + B2 corrected" (GNU Octave, 12 digits).
NU_DOT_B1B2 = [-0.0100257419411, -0.0248995580925, -0.0281816186104,
               -0.0733738446855, 0.00992260763526, -0.0436904311657]


def test_nu_dot_matches_reference_with_b1_b2_corrected(vehicle):
    got = np.array(vehicle.nu_dot(NU, PHI, THETA, PSI, U))
    np.testing.assert_allclose(got, NU_DOT_B1B2, rtol=1e-9)


def test_mass_matrix_matches_reference_print(vehicle):
    M = mass_matrix(NPS_AUV)
    assert M[0, 0] == pytest.approx(6023.301, abs=1e-3)
    assert M[2, 4] == pytest.approx(2749.833, abs=1e-3)
    assert M[4, 4] == pytest.approx(50022.282, abs=1e-3)
    assert M[5, 5] == pytest.approx(20874.056, abs=1e-3)
    np.testing.assert_allclose(M, M.T, atol=1e-9)


def test_kinematic_rates_are_R_v_and_Q_omega(vehicle):
    from gsfmu.model.kinematics import euler_rate, rotation
    x = np.array(NU + [1.0, 2.0, 3.0, PHI, THETA, PSI])
    f = vehicle.derivatives(x, U)
    lam = x[9:12]
    np.testing.assert_allclose(f[6:9], rotation(lam) @ x[0:3], atol=1e-14)
    np.testing.assert_allclose(f[9:12], euler_rate(lam) @ x[3:6], atol=1e-14)


def test_differential_planes_add_only_the_roll_moment(vehicle):
    p = NPS_AUV
    assert p.Kdd == pytest.approx((2 * 0.013 * 0.5 + 0.073 * 0.5) / 5.3, rel=1e-12)
    assert 9.2e-3 < p.Kdd < 9.4e-3
    dd = 0.07
    a = np.array(vehicle.nu_dot(NU, PHI, THETA, PSI, U))
    b = np.array(vehicle.nu_dot(NU, PHI, THETA, PSI, [dd] + U[1:]))
    r3 = 0.5 * p.rho * p.L ** 3
    tau = np.zeros(6)
    tau[3] = r3 * NU[0] ** 2 * p.Kdd * dd
    np.testing.assert_allclose(b - a, vehicle.M_inv @ tau, rtol=1e-9, atol=1e-15)


def test_inputs_saturate_at_the_limits(vehicle):
    lim = NPS_AUV.limits
    over = [1.0, -1.0, 0.9, -0.9, 9000.0]
    at = [lim.surface_max, -lim.surface_max, lim.surface_max, -lim.surface_max, lim.n_max]
    assert vehicle.nu_dot(NU, PHI, THETA, PSI, over) == vehicle.nu_dot(NU, PHI, THETA, PSI, at)
    assert vehicle.saturate([0, 0, 0, 0, -50.0])[4] == lim.n_min
    assert lim.upper[4] == 2500.0 and lim.lower[0] == pytest.approx(-math.radians(20))


def test_current_enters_through_relative_velocity():
    # With n = 0 the propeller terms do not depend on u (eta = 0, eps = -1), and with r = 0
    # the current's rotation term vanishes: a vehicle at u_r + V_c in a head-on current of
    # V_c feels what a vehicle at u_r feels in still water.
    Vc, psi = 0.4, 0.7
    cur = Vehicle(current=OceanCurrent(speed=Vc, direction=psi))
    still = Vehicle()
    nu_r = [1.5, 0.02, -0.03, 0.01, 0.02, 0.0]
    nu = [nu_r[0] + Vc] + nu_r[1:]
    u = [0.01, 0.02, -0.03, 0.04, 0.0]
    np.testing.assert_allclose(cur.nu_dot(nu, 0.1, 0.05, psi, u), still.nu_dot(nu_r, 0.1, 0.05, psi, u),
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("bad", [dict(speed=-1.0), dict(direction=float("nan")), dict(w="x")])
def test_invalid_current_is_rejected(bad):
    with pytest.raises(ValueError, match="current"):
        OceanCurrent(**bad)


def test_propeller_ratio_is_guarded_at_low_speed(vehicle):
    # Below u_min_prop the ratio is evaluated at u_min_prop: finite, and continuous there.
    for u in (0.0, 1e-9, NPS_AUV.u_min_prop):
        out = vehicle.nu_dot([u, 0, 0, 0, 0, 0], 0, 0, 0, [0, 0, 0, 0, 1000.0])
        assert all(math.isfinite(x) for x in out)
    a = vehicle.nu_dot([NPS_AUV.u_min_prop * (1 - 1e-9), 0, 0, 0, 0, 0], 0, 0, 0, [0, 0, 0, 0, 1000.0])
    b = vehicle.nu_dot([NPS_AUV.u_min_prop * (1 + 1e-9), 0, 0, 0, 0, 0], 0, 0, 0, [0, 0, 0, 0, 1000.0])
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_coefficient_perturbation_copy():
    p = NPS_AUV.with_coefficients(Zds=-0.08)
    assert p.coefficients["Zds"] == -0.08 and NPS_AUV.coefficients["Zds"] == -0.073
    with pytest.raises(KeyError, match="Zzz"):
        NPS_AUV.with_coefficients(Zzz=1.0)


# ---------------------------------------------------------------------------- Vehicle.integrate
# Checked against scipy's DOP853 (rtol = atol = 1e-13), which shares only the right-hand side
# with it.  The state starts off any trim and the inputs move, so that every state component
# changes over the 2 s step (by up to 3.4 in the largest).
X0 = np.array(NU + [1.0, 2.0, 3.0, PHI, THETA, PSI])
U_RAMP_START = np.array([0.02, 0.01, -0.03, 0.05, 1500.0])
U_RAMP_RATE = np.array([0.004, -0.002, 0.006, -0.01, 40.0])      # per s: inside the limits over 2 s
STEP = 2.0


def _dop853(vehicle, u_of_t, t_end=STEP):
    sol = solve_ivp(lambda t, y: vehicle.derivatives(y, u_of_t(t)), (0.0, t_end), X0, method="DOP853",
                    rtol=1e-13, atol=1e-13, max_step=0.005)
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.parametrize("ramped", [False, True])
def test_rk4_substeps_converge_at_fourth_order_to_an_independent_solution(vehicle, ramped):
    """Halving the substep divides the error by 2^4: measured orders 4.15 (0.2 -> 0.1 s) and
    4.08 (0.1 -> 0.05 s), so [3.8, 4.3] is asserted; at 10 ms substeps the error is 3.2e-12
    (bound 1e-11).  A wrong RK4 weight makes the method first order (or inconsistent)."""
    rate = U_RAMP_RATE if ramped else np.zeros(5)
    exact = _dop853(vehicle, lambda t: U_RAMP_START + rate * t)
    err = {sub: np.max(np.abs(np.array(vehicle.integrate(X0, U_RAMP_START, STEP, max_substep=sub,
                                                          u_rate=list(rate) if ramped else None)) - exact))
           for sub in (0.2, 0.1, 0.05, 0.01)}
    orders = [math.log2(err[0.2] / err[0.1]), math.log2(err[0.1] / err[0.05])]
    assert all(3.8 <= q <= 4.3 for q in orders), (orders, err)
    assert err[0.01] <= 1e-11, err


def test_rk4_ramp_is_saturated_at_every_stage(vehicle):
    """A rudder ramp that reaches its 20 deg limit half way through the step: the plant sees
    min(u(t), limit).  Measured 1.0e-8 from DOP853 at 10 ms substeps (the kink costs RK4 its
    order in one substep), bound 3e-8; the unsaturated ramp would be 1e-2 off."""
    u0 = np.array([0.02, 0.01, -0.03, 0.30, 1500.0])
    rate = np.array([0.0, 0.0, 0.0, 0.05, 0.0])                  # 0.30 + 0.05 t reaches 0.349 at t = 0.98 s
    exact = _dop853(vehicle, lambda t: u0 + rate * t)            # derivatives() saturates
    got = np.array(vehicle.integrate(X0, u0, STEP, max_substep=0.01, u_rate=list(rate)))
    assert np.max(np.abs(got - exact)) <= 3e-8


@pytest.mark.parametrize("u, n", [(2.0, 1900.0), (1.0, 800.0), (0.05, 1500.0), (2.5, 0.0)])
def test_the_propeller_thrust_is_the_surge_force_less_the_hull_drag(u, n):
    """With the surfaces at zero and no rotation the control surge force is the propeller's
    thrust less the hull drag r2 u^2 Cd0 (the model's x_prop term), at any speed and rpm."""
    v = Vehicle()
    x_prop, eps = v._propeller(u, n)
    tau1 = v._control_forces((0.0, 0.0, 0.0, 0.0), u, 0.0, 0.0, 0.0, 0.0, 0.0, x_prop, eps)[0]
    drag = v._r2 * u * u * v.params.Cd0
    assert v.propeller_thrust(u, u, n) == pytest.approx(tau1 + drag, rel=1e-12, abs=1e-9)
