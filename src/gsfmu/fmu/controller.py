"""GainScheduledController.fmu: the discrete D-methodology law (:class:`gsfmu.controller.DiscreteController`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..controller import SCHEDULE_ON, DiscreteController, Reference
from ..schedule import GainSchedule, GainTable
from .base import GsfmuSlave
from .plant import COMMANDS, STATE

EMBEDDED_TABLE = "gain_table.json"   # in the FMU's resources/
REFERENCE = (("ref.p.x", "reference north position, m"), ("ref.p.y", "reference east position, m"),
             ("ref.p.z", "reference depth, m"), ("ref.psi", "reference heading, rad"),
             ("ref.yaw_rate", "reference yaw rate, rad/s"),
             ("ref.yaw_integral", "integral of the reference yaw rate, rad (any fixed origin)"),
             ("ref.eta.speed", "reference eta: speed, m/s (used when schedule_on = reference)"),
             ("ref.eta.yaw_rate", "reference eta: yaw rate, rad/s (used when schedule_on = reference)"),
             ("ref.eta.gamma", "reference eta: flight-path angle, rad (used when schedule_on = reference)"))


class GainScheduledController(GsfmuSlave):
    """Gain-scheduled trajectory-tracking controller.  At each communication point t_k it
    reads the measured state and the reference, and outputs u_k (held until t_k+1).  The
    outputs change only in doStep (no direct feedthrough)."""

    description = ("Gain-scheduled H-infinity trajectory-tracking controller, D-methodology "
                   "(Silvestre, Pascoal & Kaminer 2002, eq. 70), discrete incremental form")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, desc in STATE:
            self._declare(name, "input", 2.0 if name == "nu.u" else 0.0, f"measured {desc}")
        for name, desc in REFERENCE:
            self._declare(name, "input", 2.0 if name == "ref.eta.speed" else 0.0, desc)
        for name, desc in COMMANDS:
            self._declare(name, "output", 0.0, desc.replace("command", "command (saturated)"))
        for axis in "xyz":
            self._declare(f"error.p_E.{axis}", "output", 0.0, f"body-frame position error {axis}, m")
        self._declare("eta.speed", "output", 0.0, "scheduling variable: speed, m/s")
        self._declare("eta.yaw_rate", "output", 0.0, "scheduling variable: yaw rate, rad/s")
        self._declare("eta.gamma", "output", 0.0, "scheduling variable: flight-path angle, rad")
        self._declare("out_of_envelope_time", "output", 0.0, "time scheduled outside the gain grid (clamped), s")
        for name, desc in COMMANDS:
            self._declare(f"u0.{name[4:]}", "parameter", 0.0, f"initial {desc}")
        self._declare("gain_table", "parameter", "",
                      "gain-table file (JSON from gsfmu design); empty: the table embedded in resources/")
        self._declare("schedule_on", "parameter", "measured",
                      "scheduling variable: 'measured' (from the state) or 'reference' (ref.eta.*)",
                      check=lambda v: None if v in SCHEDULE_ON else f"must be one of {SCHEDULE_ON}")
        self._declare("anti_windup", "parameter", True,
                      "clamp the integrators (the commands) at the actuator limits")
        self.law = None
        self._table_path = None

    def _table_file(self) -> str:
        return self.values["gain_table"] or str(Path(self.resources) / EMBEDDED_TABLE)

    def _load(self):
        path = self._table_file()
        try:
            table = GainTable.load(path)
        except (ValueError, KeyError) as exc:
            return f"parameter 'gain_table': {exc}"
        self.law = DiscreteController(GainSchedule(table), anti_windup=self.values["anti_windup"],
                                      schedule_on=self.values["schedule_on"])
        self._table_path = path
        return None

    def _initialize(self):
        msg = self._load()
        if msg:
            return msg
        v = self.values
        self.law.reset([v[f"u0.{name[4:]}"] for name, _ in COMMANDS])
        self._publish()
        return None

    def _publish(self):
        v, law = self.values, self.law
        for (name, _), value in zip(COMMANDS, law.u):
            v[name] = float(value)
        v["error.p_E.x"], v["error.p_E.y"], v["error.p_E.z"] = (float(a) for a in law.e_p)
        v["eta.speed"], v["eta.yaw_rate"], v["eta.gamma"] = law.eta_k
        v["out_of_envelope_time"] = law.out_of_envelope_time

    def _step(self, t, h):
        v = self.values
        nu = [v[name] for name, _ in STATE[:6]]
        p = np.array([v["p.x"], v["p.y"], v["p.z"]])
        lam = np.array([v["lambda.phi"], v["lambda.theta"], v["lambda.psi"]])
        ref = Reference(p=np.array([v["ref.p.x"], v["ref.p.y"], v["ref.p.z"]]), psi=v["ref.psi"],
                        yaw_rate=v["ref.yaw_rate"], yaw_integral=v["ref.yaw_integral"],
                        eta=(v["ref.eta.speed"], v["ref.eta.yaw_rate"], v["ref.eta.gamma"]))
        self.law.step(t, nu, p, lam, ref)
        self._publish()
        return None

    def _core_state(self):
        return {"law": None if self.law is None else self.law.state()}

    def _set_core_state(self, core):
        if core["law"] is None:
            return
        if self.law is None or self._table_path != self._table_file():
            msg = self._load()
            if msg:
                self._error(msg)
                return
        self.law.set_state(core["law"])
