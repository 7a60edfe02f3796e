"""The optional actuator dynamics (gsfmu.model.actuators): the servo law against its closed-form
solutions, saturation on the actual positions, trim preserved, validation, the scenario keys."""
import math

import numpy as np
import pytest

import gsfmu.model.actuators as actuators
from gsfmu.model.actuators import ActuatorParams, actuator_rates
from gsfmu.model.params import InputLimits
from gsfmu.model.trim import trim_helix
from gsfmu.scenario.scenario import ScenarioError, parse_scenario

BASE = "stop_time_s = 10\n[[segment]]\nstart_s = 0\nspeed_m_s = 2\nyaw_rate_deg_s = 0\ngamma_deg = 0\n"
NO_RATE = ActuatorParams(fin_rate_limit=0.0)


def _rk4_factor(z: float) -> float:
    """RK4's amplification on y' = lambda y for z = lambda dt: its exact discrete solution."""
    return 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24


@pytest.fixture(scope="module")
def trim(vehicle):
    return trim_helix(2.0, 0.0, 0.0, vehicle)


def test_linear_servo_is_rk4_of_the_first_order_lag_and_close_to_the_exponential(vehicle, trim):
    """Without a rate limit, a' = (u - a)/T is linear: RK4 in n substeps of dt gives
    a_n - u = R(-dt/T)^n (a_0 - u) exactly, and the exponential within RK4's O(dt^4) error."""
    x0 = list(trim.nu) + [0.0, 0.0, 0.0, trim.phi, trim.theta, 0.0]
    a0 = list(trim.inputs)
    u = [a0[0] + 0.01, a0[1] - 0.02, a0[2] + 0.03, a0[3] - 0.04, a0[4] + 100.0]     # inside the limits
    T, h = NO_RATE.fin_time_constant, 0.3
    _, a = actuators.integrate(vehicle, NO_RATE, x0, a0, u, h, max_substep=0.2)
    n = math.ceil(h / (actuators.SUBSTEP_FRACTION * T) - 1e-9)
    expected = [ui + _rk4_factor(-h / n / T) ** n * (ai - ui) for ai, ui in zip(a0, u)]
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-12 * 2000)
    exact = [ui + math.exp(-h / T) * (ai - ui) for ai, ui in zip(a0, u)]
    z = h / n / T
    bound = n * z ** 5 / 120 * 1.2                 # RK4's local error term z^5/5!, n steps, relative to |a0 - u|
    for ai, ui, ei, a_init in zip(a, u, exact, a0):
        assert abs(ai - ei) <= bound * abs(a_init - ui)


def test_rate_limit_gives_a_ramp_at_the_limit_rate(vehicle, trim):
    """A 20 deg rudder step from 0 with rate limit R: while (u - a)/T > R the servo moves at R,
    a(t) = R t (RK4 integrates a constant rate exactly), until u - a = R T."""
    p = ActuatorParams()                                # 40 deg/s
    x0 = list(trim.nu) + [0.0, 0.0, 0.0, trim.phi, trim.theta, 0.0]
    a0 = list(trim.inputs)
    a0[3] = 0.0
    u = list(a0)
    u[3] = math.radians(20.0)
    R, T = p.fin_rate_limit, p.fin_time_constant
    t_ramp = (u[3] - R * T) / R                         # the ramp ends here (0.4 s)
    for t in (0.1, 0.25, t_ramp - 0.05):
        _, a = actuators.integrate(vehicle, p, x0, a0, u, t, max_substep=0.01)
        assert a[3] == pytest.approx(R * t, abs=1e-12)
        assert a[:3] == pytest.approx(a0[:3], abs=1e-12) and a[4] == pytest.approx(a0[4], abs=1e-9)
    _, a = actuators.integrate(vehicle, p, x0, a0, u, 3.0, max_substep=0.01)
    assert abs(a[3] - u[3]) < R * T * math.exp(-(3.0 - t_ramp) / T) * 1.01        # then the exponential tail


def test_saturation_acts_on_the_actual_positions(vehicle, trim):
    """A command beyond the limits drives the servo to the limit, never beyond it."""
    lim = InputLimits()
    x = list(trim.nu) + [0.0, 0.0, 0.0, trim.phi, trim.theta, 0.0]
    a = list(trim.inputs)
    u = [math.radians(35.0), -math.radians(35.0), a[2], a[3], 4000.0]
    path = []
    for _ in range(40):
        x, a = actuators.integrate(vehicle, NO_RATE, x, a, u, 0.05, max_substep=0.05)
        path.append(a)
    path = np.array(path)
    assert path[:, 0].max() <= lim.surface_max and path[:, 1].min() >= -lim.surface_max
    assert path[:, 4].max() <= lim.n_max
    assert path[-1, 0] == pytest.approx(lim.surface_max, rel=1e-6)
    assert path[-1, 4] == pytest.approx(lim.n_max, rel=1e-6)


def test_a_run_started_on_trim_stays_on_trim_as_without_actuators(vehicle, trim):
    """Actuators at the trim inputs and commanded there have zero rates: the vehicle moves as
    the plant without actuator dynamics (same RK4 substeps), to rounding."""
    x0 = list(trim.nu) + [0.0, 0.0, 0.0, trim.phi, trim.theta, 0.3]
    u = list(trim.inputs)
    x, a = x0, u
    x_ref = x0
    for _ in range(20):
        x, a = actuators.integrate(vehicle, ActuatorParams(), x, a, u, 0.5, max_substep=0.2)
        x_ref = vehicle.integrate(x_ref, u, 0.5, max_substep=actuators.SUBSTEP_FRACTION * 0.1)
    assert a == u
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:6], trim.nu, rtol=0, atol=1e-7)          # and trim is trim


def test_rates_are_clipped_symmetrically():
    p = ActuatorParams(fin_rate_limit=0.5, propeller_rate_limit=100.0)
    r = actuator_rates([0.0, 0.0, 0.0, 0.0, 1000.0], [1.0, -1.0, 0.01, 0.0, 0.0], p)
    assert r == pytest.approx([0.5, -0.5, 0.1, 0.0, -100.0])
    assert actuator_rates([0.0] * 5, [1.0] * 4 + [500.0], NO_RATE) == pytest.approx([10.0] * 4 + [5000.0])


@pytest.mark.parametrize("field,value", [("fin_time_constant", 0.0), ("propeller_time_constant", -1.0),
                                         ("fin_rate_limit", -0.1), ("propeller_rate_limit", math.nan),
                                         ("fin_time_constant", True)])
def test_parameters_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        ActuatorParams(**{field: value})


def test_parameters_round_trip_through_a_dict():
    p = ActuatorParams(0.2, 0.3, 0.4, 500.0)
    assert ActuatorParams.from_dict(p.to_dict()) == p


def test_scenario_keys_default_off_and_convert_units():
    assert parse_scenario(BASE).actuators is None
    assert parse_scenario(BASE + "[plant.actuators]\nfin_time_constant_s = 0.2\n").actuators is None
    p = parse_scenario(BASE + "[plant.actuators]\nenabled = true\nfin_rate_limit_deg_s = 30\n"
                       "propeller_time_constant_s = 0.5\npropeller_rate_limit_rpm_s = 200\n").actuators
    assert p == ActuatorParams(0.1, math.radians(30.0), 0.5, 200.0)


@pytest.mark.parametrize("text,message", [
    ("enabled = 1", "plant.actuators.enabled = 1: must be true or false"),
    ("fin_time_constant_s = 0", "plant.actuators.fin_time_constant_s = 0: must be >= 0.002 s"),
    ("fin_time_constant_s = 1e-5", "plant.actuators.fin_time_constant_s = 1e-05: must be >= 0.002 s"),
    ("propeller_time_constant_s = -0.1", "plant.actuators.propeller_time_constant_s = -0.1: must be >= 0.002 s"),
    ("fin_rate_limit_deg_s = -5", "plant.actuators.fin_rate_limit_deg_s = -5: must be >= 0 deg/s"),
    ("propeller_rate_limit_rpm_s = -1", "plant.actuators.propeller_rate_limit_rpm_s = -1: must be >= 0 rpm/s"),
    ("fin_time_constant = 0.1", "plant.actuators.fin_time_constant = 0.1: unknown key"),
    ("fin_rate_limit_deg_s = inf", "must be a finite number")])
def test_bad_scenario_keys_name_the_key_and_the_range(text, message):
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_scenario(BASE + "[plant.actuators]\n" + text + "\n")
    with pytest.raises(ScenarioError, match=r"plant = 1: must be a table"):
        parse_scenario("plant = 1\n" + BASE)


def test_time_at_limits_counts_overlaps_once():
    from gsfmu.results.saturation import AtLimit, time_at_limits
    runs = {"delta_r": [AtLimit("delta_r", "upper", 0.3, 1.0, 3.0), AtLimit("delta_r", "lower", -0.3, 7.0, 8.0)],
            "n": [AtLimit("n", "upper", 2500.0, 2.0, 4.0), AtLimit("n", "upper", 2500.0, 2.5, 2.7)]}
    assert time_at_limits(runs) == pytest.approx(3.0 + 1.0)            # [1, 4] and [7, 8]
    assert time_at_limits({}) == 0.0


def test_gsfmu_design_actuators_needs_a_scenario_with_them(tmp_path, capsys):
    from pathlib import Path

    import gsfmu.cli.main as cli
    root = Path(__file__).resolve().parents[2]
    with pytest.raises(SystemExit) as exc:
        cli.main(["design", "--actuators", str(root / "scenarios" / "s_manoeuvre_ramped.toml"),
                  "-o", str(tmp_path / "t.json")])
    assert exc.value.code == 2
    assert "has no [plant.actuators] with enabled = true" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["design", "--actuators", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "t.json")])
    assert "argument --actuators" in capsys.readouterr().err
    assert not (tmp_path / "t.json").exists()
