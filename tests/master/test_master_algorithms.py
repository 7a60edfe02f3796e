"""The master's algorithms and its Recorder on two small Python slaves (no FMU, no build):
where the communication points fall, what the Recorder keeps after a rollback, and that a
run with rejected steps records the trajectory of its accepted ones."""
import math

import numpy as np
import pytest

from gsfmu.master.algorithms import ErrorControlled, FixedStep, InputExtrapolationControlled, Replay
from gsfmu.master.execution import Connection, Execution
from gsfmu.master.observers import Recorder
from gsfmu.master.slave import FakeSlave


def _signal(t):
    """A source whose slope changes abruptly at t = 1: the extrapolation error is large there."""
    return math.sin(3.0 * t) + (5.0 * (t - 1.0) ** 2 if t > 1.0 else 0.0)


def _pair():
    """A source of _signal(t) and an integrator x' = u of its input, held over each step."""
    source = FakeSlave("source", {"y": _signal(0.0)}, lambda t, h, v: v.update(y=_signal(t + h)))
    integrator = FakeSlave("integrator", {"x": 0.0, "u": 0.0}, lambda t, h, v: v.update(x=v["x"] + h * v["u"]))
    return [integrator, source], [Connection("source", "y", "integrator", "u")]


def _run(algorithm, t_end=2.0, breakpoints=(), keep_steps=True):
    slaves, connections = _pair()
    rec = Recorder([("integrator", "x"), ("source", "y")])
    ex = Execution(slaves, connections, [rec], keep_steps=keep_steps)
    stats = ex.run(algorithm, 0.0, t_end, breakpoints=breakpoints)
    return rec, stats


def _integrated(trace) -> dict:
    """{t: x} after each macro step of ``trace`` (the steps of the kept trajectory) in a
    Gauss-Seidel run with the integrator listed first: it holds the source's value at the
    start of each step, x_k+1 = x_k + h_k y(t_k)."""
    t, x, out = 0.0, 0.0, {0.0: 0.0}
    for h in trace:
        x += h * _signal(t)
        t += h
        out[t] = x
    return out


def test_recorder_rollback_forgets_exactly_the_samples_after_t():
    slaves, connections = _pair()
    rec = Recorder([("source", "y")])
    ex = Execution(slaves, connections, [rec])
    rec.start(ex)
    for t in (0.0, 0.1, 0.2, 0.3):
        ex.by_name["source"].values["y"] = _signal(t)
        rec.sample(ex, t)
    rec.rollback(ex, 0.2)
    assert rec.t == [0.0, 0.1, 0.2] and rec.array()[:, 0].tolist() == [_signal(t) for t in (0.0, 0.1, 0.2)]
    rec.rollback(ex, 0.2)                          # nothing after 0.2 any more
    assert rec.t == [0.0, 0.1, 0.2]


def test_fixed_step_lands_on_every_breakpoint_and_shortens_only_the_step_before_it():
    """h = 0.03 does not divide the breakpoints 0.1, 0.55 or the stop 2: each is a
    communication point (bit for bit), every other step is h, and the recorded values are the
    slaves' at those points."""
    h, breaks = 0.03, (0.1, 0.55, 1.37)
    rec, stats = _run(FixedStep(h), breakpoints=breaks)
    t = np.array(rec.t)
    assert all(b in rec.t for b in breaks) and rec.t[-1] == 2.0 and rec.t[0] == 0.0
    steps = np.diff(t)
    short = np.nonzero(np.abs(steps - h) > 1e-12)[0]
    assert set(t[short + 1]) <= set(breaks) | {2.0} and np.all(steps[short] < h)
    assert stats.accepted == len(t) - 1 == sum(math.ceil(round((b - a) / h, 9))
                                               for a, b in zip((0.0, *breaks), (*breaks, 2.0)))
    by_hand = _integrated(stats.trace)
    assert rec.array()[:, 0].tolist() == [by_hand[a] for a in rec.t]
    assert rec.array()[:, 1].tolist() == [_signal(x) for x in rec.t]


@pytest.mark.parametrize("algorithm", [
    lambda: InputExtrapolationControlled([("integrator", "u", 1e-3)], rtol=0.0, h0=0.05, h_min=1e-4, h_max=0.2),
    lambda: ErrorControlled([("integrator", "x", 1e-4)], rtol=0.0, h0=0.05, h_min=1e-4, h_max=0.2),
], ids=["extrapolation", "step-doubling"])
def test_a_run_with_rejections_records_the_trajectory_of_its_accepted_steps(algorithm):
    """The kink at t = 1 forces rejected steps; the Recorder then holds exactly one sample per
    accepted communication point, in order, each the value the kept macro steps produce (the
    hand recursion of _integrated, bit for bit), and a Replay of the accepted steps records the same."""
    rec, stats = _run(algorithm(), breakpoints=(1.0,))
    assert stats.rejected > 0
    t = np.array(rec.t)
    assert len(t) == stats.accepted + 1 and np.all(np.diff(t) > 0) and 1.0 in rec.t and rec.t[-1] == 2.0
    by_hand = _integrated(stats.trace)
    assert rec.array()[:, 0].tolist() == [by_hand[a] for a in rec.t]
    replayed, replay_stats = _run(Replay(list(stats.trace)), breakpoints=(1.0,))
    assert replay_stats.rejected == 0
    kept = dict(zip(replayed.t, replayed.rows))
    assert all(kept[a] == row for a, row in zip(rec.t, rec.rows))


@pytest.mark.parametrize("algorithm", [
    lambda: InputExtrapolationControlled([("integrator", "u", 1e-3)], rtol=0.0, h0=0.05, h_min=1e-4, h_max=0.2),
    lambda: ErrorControlled([("integrator", "x", 1e-4)], rtol=0.0, h0=0.05, h_min=1e-4, h_max=0.2),
], ids=["extrapolation (retractions)", "step-doubling"])
def test_step_figures_without_the_step_list_are_those_of_the_list(algorithm):
    """A run that keeps no step list (a long, streamed run) reports the same smallest, mean
    and largest accepted step as the list of a run that keeps it (retracted steps taken
    out of both), the same counts and rejections, and the accepted steps span the run."""
    rec, full = _run(algorithm(), breakpoints=(1.0,))
    rec_lean, lean = _run(algorithm(), breakpoints=(1.0,), keep_steps=False)
    assert full.rejected > 0 and lean.steps == [] and lean.trace == []
    assert rec_lean.t == rec.t and math.fsum(full.steps) == pytest.approx(2.0, abs=1e-12)
    d, d_lean = full.to_dict([]), lean.to_dict([])
    assert "trace" not in d_lean and d["trace"] == full.trace
    assert (d_lean["h_min"], d_lean["h_max"]) == (min(full.steps), max(full.steps))
    assert d_lean["h_mean"] == pytest.approx(sum(full.steps) / len(full.steps), rel=1e-12)
    assert (d_lean["accepted"], d_lean["rejected"], d_lean["rejections"]) == (
        len(full.steps), d["rejected"], d["rejections"])
