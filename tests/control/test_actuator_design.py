"""The design for a plant with actuator dynamics: the augmented synthesis model, the posterior
checks, Theorem 5.2 with the actuator states, the gain table's record of its plant and the
controller's refusal of a table made for another plant."""
import json
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from gsfmu.control.closed_loop import HelixReference
from gsfmu.control.controller import ContinuousController, DiscreteController, Reference
from gsfmu.control.plant import actuator_synthesis_model, synthesis_model
from gsfmu.control.schedule import GainSchedule, GainTable, plant_mismatch
from gsfmu.control.spec import N_X, S2, DesignSpec
from gsfmu.control.synthesis import synthesize_hinf
from gsfmu.fmu.controller import is_law_state
from gsfmu.fmu.interface import parse_actuators_parameter
from gsfmu.model.actuators import ActuatorParams, actuator_rates
from gsfmu.model.kinematics import pose_from_error
from gsfmu.model.linearize import error_dynamics, error_linearization
from gsfmu.model.trim import trim_helix

SERVOS = ActuatorParams()


@pytest.fixture(scope="module")
def helix(vehicle):
    tr = trim_helix(2.0, math.radians(4.6), math.radians(19.5), vehicle)
    return tr, error_linearization(tr, vehicle, coords="eq59")


def _table(K, servos=SERVOS):
    return GainTable([2.0], [0.0], [0.0], np.asarray(K)[None, None, None], actuators=servos and servos.to_dict())


def test_the_augmented_model_adds_the_servo_poles_and_moves_the_input(helix):
    """Block-triangular: the eigenvalues are those of the 17-state model and -1/T (x5); the
    plant is driven by the actual positions, the integrators by the command's delta_b."""
    _, lin = helix
    spec = DesignSpec()
    base, act = synthesis_model(lin, spec), actuator_synthesis_model(lin, spec, SERVOS)
    assert act.A.shape == (22, 22) and act.B2.shape == (22, 5) and act.C1.shape == (16, 22)
    expected = np.r_[np.linalg.eigvals(base.A), [-1.0 / T for T in SERVOS.time_constants]]
    got = np.linalg.eigvals(act.A)
    C = np.abs(got[:, None] - expected[None, :])
    r, c = linear_sum_assignment(C)
    assert C[r, c].max() <= 1e-9 * max(1.0, np.abs(expected).max())
    np.testing.assert_array_equal(act.A[:12, N_X:], lin.B)
    np.testing.assert_array_equal(act.B2[:12], 0.0)
    np.testing.assert_array_equal(act.B2[12:N_X], S2)
    # Static gain from the command to the plant rows equals the direct plant's B: the servo
    # has unit DC gain, (T^-1) / (T^-1) = 1.
    dc = act.A[:12, N_X:] @ np.linalg.solve(-act.A[N_X:, N_X:], act.B2[N_X:])
    np.testing.assert_allclose(dc, lin.B, rtol=1e-12, atol=0)


def test_a_table_records_its_plant_and_checks_the_gain_width():
    K = np.arange(5 * 22, dtype=float).reshape(5, 22)
    t = GainTable.from_dict(json.loads(json.dumps(_table(K).to_dict())))
    assert t.actuators == SERVOS.to_dict() and t.K.shape[-1] == 22
    assert GainTable.from_dict(json.loads(json.dumps(_table(K[:, :17], None).to_dict()))).actuators is None
    old = _table(K[:, :17], None).to_dict()
    del old["plant"]                                     # a table written before actuators existed
    assert GainTable.from_dict(old).actuators is None
    with pytest.raises(ValueError, match=r"expected \(1, 1, 1, 5, 22\)"):
        _table(K[:, :17])
    with pytest.raises(ValueError, match="fin_time_constant"):
        GainTable([2.0], [0.0], [0.0], K[None, None, None], actuators=dict(SERVOS.to_dict(), fin_time_constant=0))


def test_the_controller_refuses_a_table_for_another_plant():
    assert plant_mismatch(None, None) is None
    assert plant_mismatch(SERVOS.to_dict(), ActuatorParams()) is None
    msg = plant_mismatch(None, SERVOS)
    assert "designed for a plant with no actuator dynamics" in msg and "gsfmu design --actuators" in msg
    msg = plant_mismatch(SERVOS.to_dict(), ActuatorParams(fin_time_constant=0.2))
    assert "'fin_time_constant': 0.1" in msg and "'fin_time_constant': 0.2" in msg
    assert "plant has no actuator dynamics" in plant_mismatch(SERVOS.to_dict(), None)
    assert parse_actuators_parameter("") == (None, None)
    assert parse_actuators_parameter(json.dumps(SERVOS.to_dict())) == (SERVOS, None)
    for bad in ("{", "[1]", '{"fin_time_constant": -1, "fin_rate_limit": 0, "propeller_time_constant": 1, '
                            '"propeller_rate_limit": 0}', '{"T": 1}'):
        servos, problem = parse_actuators_parameter(bad)
        assert servos is None and "must be empty or a JSON object" in problem


def test_the_discrete_law_adds_ka_times_the_actual_increment_and_needs_it():
    """One increment of the law by hand: K1 dnu + Ka da (no position or attitude change)."""
    rng = np.random.default_rng(3)
    K = rng.normal(size=(5, 22))
    law = DiscreteController(GainSchedule(_table(K)), anti_windup=False, u0=[0.0] * 4 + [1500.0])
    ref = Reference(p=np.zeros(3), psi=0.0, yaw_rate=0.0, yaw_integral=0.0)
    nu0, a0 = np.array([2.0, 0, 0, 0, 0, 0]), np.array([0.01, 0.0, -0.02, 0.0, 1500.0])
    law.step(0.0, nu0, np.zeros(3), np.zeros(3), ref, a0)
    nu1, a1 = nu0 + [0.01, 0.002, 0, 0, 0.001, 0], a0 + [0.003, -0.001, 0.002, 0.004, 20.0]
    u = law.step(0.1, nu1, np.zeros(3), np.zeros(3), ref, a1)
    e_I = np.array([0, 0, 0, 0, 0.0])                       # no position, roll or delta_b command yet
    expected = np.array([0.0] * 4 + [1500.0]) + K[:, :6] @ (nu1 - nu0) + K[:, 17:] @ (a1 - a0) + 0.1 * K[:, 12:17] @ e_I
    np.testing.assert_allclose(u, expected, rtol=1e-13, atol=1e-10)
    assert is_law_state(json.loads(json.dumps(law.state())))
    with pytest.raises(ValueError, match="needs the actual actuator positions"):
        law.step(0.2, nu1, np.zeros(3), np.zeros(3), ref)


# --------------------------------------------------------------------------- the synthesis (slow)
@pytest.fixture(scope="module")
def actuator_gain(helix):
    _, lin = helix
    return synthesize_hinf(lin, DesignSpec(), servos=SERVOS)


@pytest.mark.slow
def test_the_actuator_design_passes_the_posterior_checks(helix, actuator_gain):
    """||T_zw||_inf (python-control, from K alone) within the LMI bound; every eigenvalue of
    A + B2 K in the pole region; K3 invertible (the D-implementation needs it)."""
    _, lin = helix
    spec, res = DesignSpec(), actuator_gain
    model = actuator_synthesis_model(lin, spec, SERVOS)
    eigs = np.linalg.eigvals(model.A + model.B2 @ res.K)
    assert res.K.shape == (5, 22) and res.Ka.shape == (5, 5)
    assert res.hinf_norm <= res.gamma_bound * (1 + 1e-6)
    assert eigs.real.max() <= -spec.decay_min * (1 - 1e-6)
    assert np.abs(eigs).max() <= spec.radius_max * (1 + 1e-6)
    assert (-eigs.real / np.abs(eigs)).min() >= spec.zeta_min * (1 - 1e-6)
    assert np.linalg.matrix_rank(res.K3) == 5


@pytest.mark.slow
def test_clarabel_agrees_with_the_default_cvxopt_design(helix, actuator_gain):
    """The 22-state design by the reference solver: the same gain within
    tests/test_synthesis.py SOLVER_GAIN_TOL (the flat stage 2's spread; 2.5 % measured here),
    the same gamma_1 to 2e-4, and it passes the same posterior checks."""
    _, lin = helix
    spec = DesignSpec()
    ref = synthesize_hinf(lin, DesignSpec(solver="clarabel"), servos=SERVOS)
    assert actuator_gain.solver == "cvxopt" and ref.solver == "clarabel"
    assert actuator_gain.fallback is None and ref.fallback is None
    from test_synthesis import SOLVER_GAIN_TOL
    assert np.abs(actuator_gain.K - ref.K).max() / np.abs(ref.K).max() <= SOLVER_GAIN_TOL
    assert actuator_gain.gamma_min == pytest.approx(ref.gamma_min, rel=2e-4)
    model = actuator_synthesis_model(lin, spec, SERVOS)
    eigs = np.linalg.eigvals(model.A + model.B2 @ ref.K)
    assert ref.hinf_norm <= ref.gamma_bound * (1 + 1e-6)
    assert eigs.real.max() <= -spec.decay_min * (1 - 1e-6) and np.abs(eigs).max() <= spec.radius_max * (1 + 1e-6)
    assert (-eigs.real / np.abs(eigs)).min() >= spec.zeta_min * (1 - 1e-6)


@pytest.mark.slow
def test_theorem_5_2_with_the_actuator_states(helix, actuator_gain, vehicle):
    """The nonlinear loop (plant driven by the servo positions, servos, the continuous law
    with Ka a') linearized about the helix in [x_E; a - u_C; u - u_C] has the eigenvalues
    of the design's A + B2 K (22 states): [x_E; a; u] is a similarity transform of
    [x_E; x_I; a] through u = K1 x_dyn + K2 x_kin + K3 x_I + Ka a."""
    tr, lin = helix
    K = actuator_gain.K
    ctl = ContinuousController(GainSchedule(_table(K)), schedule_on="reference", anti_windup=False)
    t, psi0 = 7.0, 0.4
    ref = HelixReference(tr, (0.0, 0.0, 0.0), psi0)(t)
    u_C = np.asarray(tr.inputs, float)
    lam_C = np.array([tr.phi, tr.theta, psi0 + tr.eta.yaw_rate * t])

    def F(z):
        x_E, a, u = z[:12], u_C + z[12:17], u_C + z[17:]
        p, lam = pose_from_error(x_E[6:12], ref.p, lam_C, "eq59")
        x = np.concatenate([tr.nu + x_E[:6], p, lam])
        a_dot = np.array(actuator_rates(a, u, SERVOS))
        nu_dot = vehicle.nu_dot(x[:6], lam[0], lam[1], lam[2], a, saturate=False)
        du = ctl.rate(x, u, nu_dot, ref, a_dot=a_dot)
        return np.concatenate([error_dynamics(x_E, a, tr, vehicle, t=t, coords="eq59", psi0=psi0), a_dot, du])

    scale = np.ones(22)
    scale[[16, 21]] = abs(u_C[4])
    J = np.empty((22, 22))
    for j in range(22):
        e = np.zeros(22)
        e[j] = 6e-6 * scale[j]
        J[:, j] = (F(e) - F(-e)) / (2 * e[j])
    model = actuator_synthesis_model(lin, DesignSpec(), SERVOS)
    a, b = np.linalg.eigvals(J), np.linalg.eigvals(model.A + model.B2 @ K)
    C = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(C)
    assert float((C[r, c] / np.abs(b[c])).max()) <= 1e-6
