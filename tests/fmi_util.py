"""Small fmpy helpers shared by the FMU tests."""
from __future__ import annotations

import itertools

from fmpy import extract, read_model_description  # noqa: F401
from fmpy.fmi2 import FMU2Slave

_count = itertools.count()
_extracted: dict = {}


def unpacked(fmu) -> tuple:
    """(model description, unzip dir) of an FMU, extracted once per process (so its
    binary is loaded once, as a host that instantiates it repeatedly would)."""
    key = str(fmu)
    if key not in _extracted:
        _extracted[key] = (read_model_description(key), extract(key))
    return _extracted[key]


class Slave:
    """An instantiated FMU with name -> value-reference lookup."""

    def __init__(self, fmu, params=None, start=0.0, instance=None):
        self.md, self.dir = unpacked(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=instance or f"{self.md.modelName}_{next(_count)}")
        self.s.instantiate()
        self.s.setupExperiment(startTime=start)
        self.s.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.s.exitInitializationMode()
        self.t = start

    def set(self, name, value):
        t = self.types[name]
        {"Real": self.s.setReal, "Integer": self.s.setInteger, "Boolean": self.s.setBoolean,
         "String": self.s.setString}[t]([self.vr[name]], [value])

    def get(self, *names):
        return self.s.getReal([self.vr[n] for n in names])

    def step(self, h):
        self.s.doStep(self.t, h)
        self.t += h

    def free(self):
        self.s.terminate()
        self.s.freeInstance()
