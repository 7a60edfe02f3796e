"""TrajectoryReference.fmu: the trim-segment reference (:class:`gsfmu.reference.SegmentReference`)."""
from __future__ import annotations

import math

import json
from pathlib import Path

from ..reference import TABLE_I, Segment, SegmentReference
from ..trim import Eta
from .base import GsfmuSlave

DEFAULTS = "reference_defaults.json"   # in resources/: the course offsets of the default table

MAX_SEGMENTS = 16
OUTPUTS = (("ref.p.x", "reference north position, m"), ("ref.p.y", "reference east position, m"),
           ("ref.p.z", "reference depth, m"), ("ref.psi", "reference (trim) heading, rad"),
           ("ref.yaw_rate", "reference yaw rate, rad/s"),
           ("ref.yaw_integral", "integral of the reference yaw rate since the first segment's start, rad"),
           ("ref.eta.speed", "segment eta: speed, m/s"),
           ("ref.eta.yaw_rate", "segment eta: yaw rate, rad/s"),
           ("ref.eta.gamma", "segment eta: flight-path angle (> 0 climbs), rad"),
           ("ref.p_dot.x", "reference inertial velocity north, m/s"),
           ("ref.p_dot.y", "reference inertial velocity east, m/s"),
           ("ref.p_dot.z", "reference inertial velocity down, m/s"),
           ("segment", "index of the active segment (0-based)"))


class TrajectoryReference(GsfmuSlave):
    """Reference generator for masters that see only FMUs: from a table of up to 16 trim
    segments (parameters, SI units; default: the paper's Table I) it outputs p_R, psi_R,
    psi_dot_R and eta_R at the current time.  Continuous in position and course; with
    ``transition.duration`` > 0 the joints are linear ramps of that duration."""

    description = "Trim-segment reference trajectory (helices of eq. 27) for the AUV tracking controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # Course offsets of the default (Table I) trims, computed by gsfmu build: the FMU
        # itself runs no trim solver (scipy's teardown crashes embedded interpreters).
        try:
            offsets = json.loads((Path(self.resources) / DEFAULTS).read_text())["course_offsets"]
        except (OSError, TypeError, ValueError, KeyError):
            offsets = []
        for name, desc in OUTPUTS:
            self._declare(name, "output", 0.0, desc)
        self._declare("segments.count", "parameter", len(TABLE_I),
                      f"number of segments used, 1..{MAX_SEGMENTS}",
                      check=lambda v: None if 1 <= v <= MAX_SEGMENTS else f"must be in 1..{MAX_SEGMENTS}")
        for k in range(MAX_SEGMENTS):
            t0, V, yr, g = TABLE_I[k] if k < len(TABLE_I) else (1e4 + k, 2.0, 0.0, 0.0)
            self._declare(f"segment[{k}].t_start", "parameter", float(t0), f"segment {k} start time, s")
            self._declare(f"segment[{k}].speed", "parameter", float(V), f"segment {k} speed V, m/s (> 0)")
            self._declare(f"segment[{k}].yaw_rate", "parameter", math.radians(yr), f"segment {k} yaw rate, rad/s")
            self._declare(f"segment[{k}].gamma", "parameter", math.radians(g),
                          f"segment {k} flight-path angle, rad (> 0 climbs)")
            self._declare(f"segment[{k}].course_offset", "parameter",
                          float(offsets[k]) if k < len(offsets) else 0.0,
                          f"segment {k} trim course offset (course = heading + offset), rad")
        for axis in "xyz":
            self._declare(f"p0.{axis}", "parameter", 0.0, f"reference position {axis} at the first segment start, m")
        self._declare("course0", "parameter", 0.0, "reference course at the first segment start (NED), rad")
        self._declare("transition.duration", "parameter", 0.0,
                      "duration of the linear ramps from one segment's eta to the next's at every joint, s "
                      "(0: steps, the pure segment table)",
                      check=lambda v: None if math.isfinite(v) and v >= 0.0 else "must be a finite time >= 0 s")
        self.reference = None

    def _build(self):
        v = self.values
        segs = []
        for k in range(v["segments.count"]):
            try:
                eta = Eta(v[f"segment[{k}].speed"], v[f"segment[{k}].yaw_rate"], v[f"segment[{k}].gamma"])
            except ValueError as exc:
                return f"segment {k}: {exc}"
            segs.append(Segment(v[f"segment[{k}].t_start"], eta, v[f"segment[{k}].course_offset"]))
        try:
            self.reference = SegmentReference(segs, p0=(v["p0.x"], v["p0.y"], v["p0.z"]), course0=v["course0"],
                                              transition=v["transition.duration"])
        except ValueError as exc:
            return str(exc)
        return None

    def _initialize(self):
        msg = self._build()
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
        v["segment"] = float(self.reference.index(t))

    def _step(self, t, h):
        self._publish(t + h)
        return None

    def _set_core_state(self, core):
        if self._phase == "stepping" and self.reference is None:
            msg = self._build()
            if msg:
                self._error(msg)
