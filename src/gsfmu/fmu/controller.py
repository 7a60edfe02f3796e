"""GainScheduledController.fmu: the discrete D-methodology law (:class:`gsfmu.controller.DiscreteController`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..controller import DiscreteController, Reference
from ..schedule import GainSchedule, GainTable
from .base import GsfmuSlave
from .interface import COMMANDS, STATE

EMBEDDED_TABLE = "gain_table.json"   # in the FMU's resources/


class GainScheduledController(GsfmuSlave):
    """Gain-scheduled trajectory-tracking controller.  At each communication point t_k it
    reads the measured state and the reference, and outputs u_k (held until t_k+1).  The
    outputs change only in doStep (no direct feedthrough)."""

    description = ("Gain-scheduled H-infinity trajectory-tracking controller, D-methodology "
                   "(Silvestre, Pascoal & Kaminer 2002, eq. 70), discrete incremental form")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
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
        self.law.reset([v[f"u0.{name[4:]}"] for name in COMMANDS])
        self._publish()
        return None

    def _publish(self):
        v, law = self.values, self.law
        for name, value in zip(COMMANDS, law.u):
            v[name] = float(value)
        v["error.p_E.x"], v["error.p_E.y"], v["error.p_E.z"] = (float(a) for a in law.e_p)
        v["eta.speed"], v["eta.yaw_rate"], v["eta.gamma"] = law.eta_k
        v["out_of_envelope_time"] = law.out_of_envelope_time

    def _step(self, t, h):
        v = self.values
        nu = [v[name] for name in STATE[:6]]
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
