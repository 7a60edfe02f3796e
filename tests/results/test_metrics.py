"""The figures of merit (gsfmu.results.metrics.Merit): the same numbers whether a run's
samples come at once or chunk by chunk, NaN ignored by the peak, and the steps.csv writer's
ordering (gsfmu.results.files.write_steps)."""
import csv

import numpy as np
import pytest

from gsfmu.results.files import write_steps
from gsfmu.results.metrics import Merit, time_rms


def _signal(n=2001):
    t = np.linspace(0.0, 200.0, n)
    return t, 0.5 + np.abs(np.sin(0.05 * t)) * np.exp(-0.01 * t), {"n": 1000.0 + t, "delta_r": 0.001 * t}


@pytest.mark.parametrize("chunk", [1, 7, 500, 5000])
def test_chunks_give_the_figures_of_the_whole_run(chunk):
    t, e, cmd = _signal()
    ends = [60.0, 120.0, 200.0]
    whole = Merit(ends)
    whole.add(t, e, cmd)
    parts = Merit(ends)
    for a in range(0, len(t), chunk):
        parts.add(t[a:a + chunk], e[a:a + chunk], {k: v[a:a + chunk] for k, v in cmd.items()})
    w, p = whole.to_dict(), parts.to_dict()
    i = int(np.argmax(e))
    assert w["max_error"] == p["max_error"] == e[i] and w["max_error_time"] == p["max_error_time"] == t[i]
    assert w["rms"] == time_rms(t, e)
    assert p["rms"] == pytest.approx(w["rms"], rel=1e-12)
    assert w["t_reached"] == p["t_reached"] == 200.0 and w["final_error"] == p["final_error"] == e[-1]
    assert w["ends"] == p["ends"]
    j = int(np.flatnonzero(t == 120.0)[0])
    assert w["ends"][1] == (e[j], {"n": cmd["n"][j], "delta_r": cmd["delta_r"][j]})


def test_a_segment_end_without_a_sample_on_it_has_no_value():
    t, e, _ = _signal()
    m = Merit([60.0, 60.05, 250.0])
    m.add(t, e)
    ends = m.to_dict()["ends"]
    assert ends[0] is not None and ends[1] is None and ends[2] is None


def test_the_peak_ignores_nan_and_keeps_the_first_largest_value():
    t = np.arange(6.0)
    m = Merit()
    m.add(t[:3], np.array([1.0, 3.0, np.nan]))
    m.add(t[3:], np.array([np.nan, 3.0, 2.0]))
    d = m.to_dict()
    assert (d["max_error"], d["max_error_time"]) == (3.0, 1.0)
    assert np.isnan(d["rms"])                       # the RMS of a diverged run is not a number
    nan_first = Merit()
    nan_first.add(t[:2], np.array([np.nan, np.nan]))
    nan_first.add(t[2:4], np.array([np.nan, 0.5]))
    assert (nan_first.peak, nan_first.peak_time) == (0.5, 3.0)
    only_nan = Merit()
    only_nan.add(t, np.full(6, np.nan))
    assert np.isnan(only_nan.peak) and only_nan.peak_time == 0.0


def test_no_sample_no_figures():
    m = Merit([10.0])
    m.add(np.zeros(0), np.zeros(0))
    assert m.to_dict() == {"t_reached": None, "max_error": None, "max_error_time": None, "rms": None,
                           "final_error": None, "ends": [None]}


def test_one_instant_has_the_rms_of_its_values():
    m = Merit()
    m.add(np.array([5.0, 5.0]), np.array([3.0, 4.0]))
    assert m.rms == pytest.approx(np.sqrt(12.5)) == time_rms([5.0, 5.0], [3.0, 4.0])


def test_steps_are_in_time_order_with_rejected_tries_first(tmp_path):
    times = np.array([0.0, 0.1, 0.15, 0.35])
    write_steps(tmp_path / "steps.csv", times, [(0.15, 0.4), (0.1, 0.1), (0.15, 0.3)])
    rows = list(csv.reader(open(tmp_path / "steps.csv")))
    assert rows[0] == ["t_start_s", "step_s", "outcome"]
    got = [(float(a), float(h), o) for a, h, o in rows[1:]]
    assert [r[0] for r in got] == sorted(r[0] for r in got)
    assert got == [(0.0, 0.1, "accepted"), (0.1, 0.1, "rejected"), (0.1, 0.15 - 0.1, "accepted"),
                   (0.15, 0.3, "rejected"), (0.15, 0.4, "rejected"), (0.15, 0.35 - 0.15, "accepted")]
    sizes = [h for a, h, o in got if o == "accepted"]
    assert sum(sizes) == pytest.approx(times[-1] - times[0])
