"""Each segment end of a run against its target (the scenario's ``[targets] end_error_m``), from
summary.json's ``segments[i].position_error_end_m`` and ``end_error_target_m``: what ``gsfmu run``
prints (and ``--check`` enforces) and what the report marks met or missed."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SegmentEnd:
    """One segment end against its target."""
    index: int                  # the segment's place in summary.json's ``segments``
    t_start: float | None       # s, the segment's start (None in a summary that lacks it)
    t_end: float                # s, its end
    error: float | None         # m, |p - p_R| at the end; None where the run did not get there
    target: float | None        # m, the target; None where the summary names none

    @property
    def reached(self) -> bool:
        """The run got to the segment's end."""
        return self.error is not None

    @property
    def met(self) -> bool:
        """Reached, and within the target (or without one)."""
        return self.reached and (self.target is None or self.error <= self.target)


def segment_ends(summary: dict) -> list[SegmentEnd]:
    """The segment ends of a run's summary, each with its error and target.

    Parameters
    ----------
    summary : dict
        A run's summary.json.

    Returns
    -------
    list of SegmentEnd
        In segment order.
    """
    return [SegmentEnd(k, s.get("t_start_s"), s["t_end_s"], s["position_error_end_m"], s.get("end_error_target_m"))
            for k, s in enumerate(summary["segments"])]


def missed(summary: dict) -> list[SegmentEnd]:
    """The segment ends that miss their target, a segment the run did not reach included.

    Parameters
    ----------
    summary : dict
        A run's summary.json.

    Returns
    -------
    list of SegmentEnd
    """
    return [end for end in segment_ends(summary) if not end.met]
