"""TrajectoryReference.fmu: the trim-segment reference (:class:`gsfmu.guidance.reference.SegmentReference`)."""
from __future__ import annotations

import json
from pathlib import Path

from gsfmu.fmu.base import GsfmuSlave
from gsfmu.fmu.interface import MAX_SEGMENTS
from gsfmu.guidance.reference import Segment, SegmentReference, parse_segment_table
from gsfmu.model.trim import Eta

DEFAULTS = "reference_defaults.json"   # in resources/: the course offsets of the default table


class TrajectoryReference(GsfmuSlave):
    """Reference generator for masters that see only FMUs: from a table of trim segments
    (SI units; up to MAX_SEGMENTS as inline segment[k].* parameters, any number as the CSV
    text of the ``segment_table`` String parameter; default: the paper's Table I) it
    outputs p_R, psi_R, psi_dot_R and eta_R at the current time.  Continuous in position and
    course; with ``transition.duration`` > 0 the joints are linear ramps of that duration.

    Parameters
    ----------
    **kwargs
        As for :class:`gsfmu.fmu.base.GsfmuSlave`.
    """
    description = "Trim-segment reference trajectory (helices of eq. 27) for the AUV tracking controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.reference = None

    def _start_values(self):
        # Course offsets of the default (Table I) trims, computed by gsfmu build: the FMU
        # itself runs no trim solver (scipy's teardown crashes embedded interpreters).
        try:
            offsets = json.loads((Path(self.resources) / DEFAULTS).read_text())["course_offsets"]
        except (OSError, TypeError, ValueError, KeyError):
            offsets = []
        return {f"segment[{k}].course_offset": float(c) for k, c in enumerate(offsets[:MAX_SEGMENTS])}

    def _build_models(self):
        v = self.values
        if v["segment_table"].strip():
            segs, msg = parse_segment_table(v["segment_table"])
            if msg:
                return f"segment_table: {msg}"
        else:
            segs = self._inline_segments()
            if isinstance(segs, str):
                return segs
        try:
            self.reference = SegmentReference(segs, p0=(v["p0.x"], v["p0.y"], v["p0.z"]), course0=v["course0"],
                                              transition=v["transition.duration"])
        except ValueError as exc:
            return str(exc)
        return None

    def _inline_segments(self):
        """The segments of the inline segment[k].* parameters, or an error message."""
        v = self.values
        segs = []
        for k in range(v["segments.count"]):
            try:
                eta = Eta(v[f"segment[{k}].speed"], v[f"segment[{k}].yaw_rate"], v[f"segment[{k}].gamma"])
            except ValueError as exc:
                return f"segment {k}: {exc}"
            segs.append(Segment(v[f"segment[{k}].t_start"], eta, v[f"segment[{k}].course_offset"]))
        return segs

    def _initialize(self):
        msg = self._build_models()
        if msg:
            return msg
        self._publish(self.time)
        return None

    def _publish(self, t):
        r = self.reference(t)
        v = self.values
        v["ref.p.x"], v["ref.p.y"], v["ref.p.z"] = (float(a) for a in r.p)
        v["ref.psi"], v["ref.yaw_rate"], v["ref.yaw_integral"] = r.psi, r.yaw_rate, r.yaw_integral
        v["ref.eta.speed"], v["ref.eta.yaw_rate"], v["ref.eta.gamma"] = r.eta
        v["ref.p_dot.x"], v["ref.p_dot.y"], v["ref.p_dot.z"] = (float(a) for a in r.p_dot)
        v["segment"] = int(self.reference.index(t))

    def _step(self, t, h):
        self._publish(t + h)
        return None
