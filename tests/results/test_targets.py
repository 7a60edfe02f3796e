"""Segment ends against their targets (gsfmu.results.targets), from a summary.json's segments."""
from gsfmu.results.targets import missed, segment_ends


def _summary(*ends):
    return {"segments": [{"t_start_s": 10.0 * k, "t_end_s": 10.0 * (k + 1), "position_error_end_m": e,
                          "end_error_target_m": target} for k, (e, target) in enumerate(ends)]}


def test_an_end_on_its_target_meets_it_and_one_not_reached_misses_it():
    summary = _summary((0.01, 0.05), (0.05, 0.05), (0.0500001, 0.05), (None, 0.05), (3.0, None))
    ends = segment_ends(summary)
    assert [e.met for e in ends] == [True, True, False, False, True]        # no target: nothing to miss
    assert [e.reached for e in ends] == [True, True, True, False, True]
    assert [(e.index, e.t_start, e.t_end, e.error) for e in missed(summary)] == [(2, 20.0, 30.0, 0.0500001),
                                                                                  (3, 30.0, 40.0, None)]
    assert missed(_summary((0.0, 0.01))) == []
