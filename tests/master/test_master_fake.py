"""The master's algorithms, couplings and bookkeeping with fake slaves (no FMU, no compiler).

The loop: a plant x' = -a x + u (integrated exactly over each step, its input held or, with
``ramp``, extrapolated linearly from the last two communication points, as the AUV plant
FMU does) and a proportional controller u = k (r(t) - x) sampled at its doStep, with a step
in the set point r at t = 1 s.  Hand-written loops give the fixed-step answers; variable
steps are checked by replaying their accepted steps (rollback must leave no trace) and by
the states they leave allocated.
"""
import math

import numpy as np
import pytest

from gsfmu.master.algorithms import AtStepLimit, ErrorControlled, FixedStep, InputExtrapolationControlled, Replay
from gsfmu.master.execution import Connection, Execution
from gsfmu.master.observers import Recorder
from gsfmu.master.slave import CosimError, FakeSlave

A, K = 2.0, 3.0


def setpoint(t):
    return 0.0 if t < 1.0 - 1e-12 else 1.0


def plant_step(ramp):
    def step(t, h, v):
        u, e = v["u"], math.exp(-A * h)
        if ramp and v["t_last"] is not None and t > v["t_last"]:
            rate = (u - v["u_last"]) / (t - v["t_last"])
            # exact solution of x' = -a x + u + rate (s - t) over the step
            x = e * v["x"] + (1 - e) / A * u + rate * (h / A - (1 - e) / A ** 2)
        else:
            x = e * v["x"] + (1 - e) / A * u
        v["x"], v["t_last"], v["u_last"] = x, t, u
    return step


def controller_step(t, h, v):
    v["u"] = K * (setpoint(t) - v["x"])


def slaves(ramp=False, fail_at=None):
    plant = FakeSlave("plant", {"u": 0.0, "x": 0.0, "t_last": None, "u_last": 0.0}, plant_step(ramp), fail_at)
    ctl = FakeSlave("controller", {"x": 0.0, "u": 0.0}, controller_step)
    return ctl, plant


CONNECTIONS = [Connection("plant", "x", "controller", "x"), Connection("controller", "u", "plant", "u")]


def run(algorithm, scheme="gauss-seidel", t_end=3.0, breakpoints=(1.0,), ramp=False, fail_at=None):
    ctl, plant = slaves(ramp, fail_at)
    rec = Recorder([("plant", "x"), ("controller", "u")])
    ex = Execution([ctl, plant], CONNECTIONS, [rec], scheme=scheme)
    try:
        stats = ex.run(algorithm, 0.0, t_end, breakpoints=breakpoints)
    finally:
        alive = plant.states_alive + ctl.states_alive
    return np.array(rec.t), rec.array(), stats, alive


def hand_loop(h, n, jacobi):
    """The fixed-step loop written out: Gauss-Seidel (the controller samples x(t_k) and the
    plant is driven by that u over the step) or Jacobi (the plant gets the u of t_k-1)."""
    x, u, out = 0.0, 0.0, []
    for k in range(n):
        t = k * h
        u_plant = u                      # Jacobi: the controller's output before this step
        u = K * (setpoint(t) - x)
        x = math.exp(-A * h) * x + (1 - math.exp(-A * h)) / A * (u_plant if jacobi else u)
        out.append((x, u))
    return np.array(out)


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_fixed_step_equals_the_loop_written_out(scheme):
    h = 0.125                                     # exact in binary: t_k = k h without rounding
    t, y, stats, _ = run(FixedStep(h), scheme)
    n = round(3.0 / h)
    np.testing.assert_array_equal(t, np.arange(n + 1) * h)
    np.testing.assert_allclose(y[1:], hand_loop(h, n, scheme == "jacobi"), rtol=0, atol=1e-15)
    assert stats.accepted == n and stats.rejected == 0 and stats.trace == [h] * n


def test_fixed_step_lands_on_breakpoints():
    t, _, stats, _ = run(FixedStep(0.3), breakpoints=(1.0, 2.05))
    assert 1.0 in t and 2.05 in t and t[-1] == 3.0
    assert all(np.diff(t) > 0) and max(stats.steps) <= 0.3 * (1 + 1e-9)


@pytest.mark.parametrize("make, ramp, pieces", [
    (lambda: ErrorControlled([("plant", "x", 1e-6)], rtol=1e-6, h0=0.01, h_max=0.5), False, 2),
    (lambda: InputExtrapolationControlled([("plant", "u", 1e-4, 0.0), ("controller", "x", 1e-6)], order=1,
                                          h0=0.01, h_max=0.5), True, 1),
])
def test_variable_step_rolls_back_without_a_trace(make, ramp, pieces):
    """Replaying the accepted steps gives the same trajectory bit for bit: rejected and
    retracted steps left nothing behind; every saved state was freed."""
    t, y, stats, alive = run(make(), ramp=ramp)
    assert stats.rejected > 0                       # the set-point step forces rejections
    assert alive == 0
    assert 1.0 in t and np.all(np.diff(t) > 0)      # breakpoint landed; retracted samples gone
    assert stats.accepted == len(stats.steps) == len(t) - 1
    t2, y2, _, _ = run(Replay(list(stats.trace)), ramp=ramp)
    np.testing.assert_array_equal(t2[np.isin(t2, t)], t)
    np.testing.assert_array_equal(y2[np.isin(t2, t)], y)
    assert len(stats.trace) == pieces * stats.accepted     # step doubling keeps two half steps


def test_step_doubling_keeps_the_two_half_steps_and_grows_the_step():
    """The kept trajectory is the sampled loop over the half steps (written out by hand),
    recorded at the end of each accepted step; in the quiet stretches the step grows."""
    t, y, stats, _ = run(ErrorControlled([("plant", "x", 1e-6)], rtol=0.0, h0=0.01, h_max=0.5))
    x, u, xs = 0.0, 0.0, [0.0]
    tt = 0.0
    for h in stats.trace:
        u = K * (setpoint(tt) - x)
        x = math.exp(-A * h) * x + (1 - math.exp(-A * h)) / A * u
        tt += h
        xs.append(x)
    np.testing.assert_allclose(y[:, 0], np.array(xs)[::2], rtol=0, atol=1e-14)
    assert max(stats.steps) > 10 * 0.01


def test_a_failing_slave_stops_the_run_with_its_time_and_the_samples_before_it():
    ctl, plant = slaves(fail_at=0.55)
    rec = Recorder([("plant", "x")])
    ex = Execution([ctl, plant], CONNECTIONS, [rec])
    with pytest.raises(CosimError) as err:
        ex.run(FixedStep(0.1), 0.0, 3.0)
    assert err.value.fmu == "plant" and err.value.function == "fmi2DoStep" and err.value.status == 3
    assert err.value.time == pytest.approx(0.5) and rec.t[-1] == pytest.approx(0.5)


def test_connections_and_schemes_are_checked():
    ctl, plant = slaves()
    with pytest.raises(KeyError, match="no slave named 'nobody'"):
        Execution([ctl, plant], [Connection("nobody", "x", "plant", "u")])
    with pytest.raises(KeyError, match="no variable 'y'"):
        Execution([ctl, plant], [Connection("plant", "y", "controller", "x")])
    with pytest.raises(ValueError, match="scheme"):
        Execution([ctl, plant], CONNECTIONS, scheme="sideways")
    with pytest.raises(KeyError, match="not connected"):
        run(InputExtrapolationControlled([("plant", "x", 1e-6)]))


def _limited_controller(steps_taken):
    """The controller, announcing after each doStep the largest next step it accepts (0.05 s
    until t = 2 s, then 0.2 s); every doStep's (size, limit announced before it) goes into
    ``steps_taken`` (outside the slave's state: rolled-back steps count too)."""
    def step(t, h, v):
        steps_taken.append((h, v["max_step"]))
        controller_step(t, h, v)
        v["max_step"] = 0.05 if t + h < 2.0 - 1e-12 else 0.2
    return step


@pytest.mark.parametrize("make", [
    lambda limits: ErrorControlled([("plant", "x", 1e-3)], rtol=1e-3, h0=0.01, h_max=0.5, step_limits=limits),
    lambda limits: InputExtrapolationControlled([("plant", "u", 1e-2, 0.0)], order=1, h0=0.01, h_max=0.5,
                                                step_limits=limits),
])
def test_the_step_control_never_exceeds_the_limit_a_slave_announces(make):
    """With loose tolerances the step grows to h_max = 0.5 s in the quiet stretches; with the
    controller's announced limit no doStep (rolled back or kept) exceeds the limit announced
    before it, and the accepted steps reach the limit (the cap binds)."""
    def go(limits):
        taken = []
        plant = FakeSlave("plant", {"u": 0.0, "x": 0.0, "t_last": None, "u_last": 0.0}, plant_step(True))
        ctl = FakeSlave("controller", {"x": 0.0, "u": 0.0, "max_step": 0.05}, _limited_controller(taken))
        ex = Execution([ctl, plant], CONNECTIONS)
        stats = ex.run(make(limits), 0.0, 6.0, breakpoints=(1.0,))
        return np.array(taken), np.array(stats.steps)

    _, free = go(())
    assert free.max() > 0.2 * 1.5                 # unlimited, the step outgrows the later limit
    taken, steps = go((("controller", "max_step"),))
    assert np.all(taken[:, 0] <= taken[:, 1] * (1 + 1e-9))
    starts = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
    assert np.all(steps[starts < 2.0 - 1e-9] <= 0.05 * (1 + 1e-9))
    assert np.isclose(steps[starts < 2.0].max(), 0.05) and np.isclose(steps.max(), 0.2)


@pytest.mark.parametrize("h_max", [0.5, 0.1])
def test_at_step_limit_steps_exactly_at_the_announced_limit_capped_by_h_max(h_max):
    """Every doStep is the limit announced before it (0.05 s until t = 2 s, then 0.2 s),
    capped by h_max, except the one before the breakpoint at 1 s and the stop at 6 s,
    which land on them exactly; nothing is rejected or rolled back."""
    taken = []
    plant = FakeSlave("plant", {"u": 0.0, "x": 0.0, "t_last": None, "u_last": 0.0}, plant_step(True))
    ctl = FakeSlave("controller", {"x": 0.0, "u": 0.0, "max_step": 0.05}, _limited_controller(taken))
    ex = Execution([ctl, plant], CONNECTIONS)
    stats = ex.run(AtStepLimit((("controller", "max_step"),), h_max=h_max), 0.0, 6.0, breakpoints=(1.0,))
    taken, steps = np.array(taken), np.array(stats.steps)
    ends = np.cumsum(steps)
    assert stats.rejected == 0 and len(taken) == len(steps) == stats.accepted
    assert np.any(np.abs(ends - 1.0) < 1e-12) and ends[-1] == pytest.approx(6.0, abs=1e-12)
    expected = np.minimum(taken[:, 1], h_max)
    landing = (np.abs(ends - 1.0) < 1e-9) | (np.abs(ends - 6.0) < 1e-9)
    assert np.allclose(steps[~landing], expected[~landing], rtol=1e-12)
    assert np.all(steps[landing] <= expected[landing] * (1 + 1e-9))
    assert np.isclose(steps.max(), min(0.2, h_max))


def test_at_step_limit_needs_a_limit_to_follow():
    with pytest.raises(ValueError, match="step_limits"):
        AtStepLimit(())
    with pytest.raises(ValueError, match="h_max"):
        AtStepLimit((("controller", "max_step"),), h_max=0.0)


def test_at_step_limit_refuses_to_start_without_an_announced_limit():
    """A controller announcing 0 (no limit, e.g. a gain table without h_max): the run stops
    at its start with a CosimError naming the slave, before any doStep."""
    taken = []
    plant = FakeSlave("plant", {"u": 0.0, "x": 0.0, "t_last": None, "u_last": 0.0}, plant_step(True))
    ctl = FakeSlave("controller", {"x": 0.0, "u": 0.0, "max_step": 0.0}, _limited_controller(taken))
    ex = Execution([ctl, plant], CONNECTIONS)
    with pytest.raises(CosimError, match="controller.*no slave announces a step limit"):
        ex.run(AtStepLimit((("controller", "max_step"),)), 0.0, 1.0)
    assert taken == [] and ctl.dostep_calls == plant.dostep_calls == 0
