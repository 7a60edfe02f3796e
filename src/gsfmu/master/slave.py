"""Slaves: what an execution and its algorithm see of an FMU instance.

:class:`SlaveProtocol` is the interface (after libcosim's ``slave``): variables addressed by
name, values moved by value reference, doStep, and FMU state for rollback.  :class:`Slave`
implements it over fmpy's ``FMU2Slave``; :class:`FakeSlave` implements it in Python for
tests of the master that need no FMU (a step function over a dict of values).  A failed
call raises :class:`CosimError` naming time, slave, function, status and the message the
FMU logged with it.
"""
from __future__ import annotations

import collections
import copy
import shutil
from ctypes import byref
from typing import Callable, Protocol

from gsfmu.errors import GsfmuError

STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
GETTERS = {"Real": "fmi2GetReal", "Integer": "fmi2GetInteger", "Boolean": "fmi2GetBoolean"}   # per-step reads


class CosimError(GsfmuError):
    """A failed FMI call: ``time``, ``fmu``, ``function`` and ``status`` say which, ``detail``
    why (the FMU's log message, where it logged one)."""

    def __init__(self, t, fmu, function, status, detail=""):
        self.time, self.fmu, self.function, self.status, self.detail = t, fmu, function, status, detail
        msg = f"t = {t:.6g} s: {fmu}: {function} returned {STATUS.get(status, status)}"
        super().__init__(msg + (f" ({detail})" if detail else ""))


class _LogBook:
    """The warnings and errors FMUs logged, numbered in order (the last 100 kept).  One per
    process, not per slave: pythonfmu 0.7 hands every instance's messages to the logger of
    the instance created last (the messages name their instance)."""

    def __init__(self, keep: int = 100):
        self.count = 0
        self.recent: collections.deque = collections.deque(maxlen=keep)

    def add(self, message: str) -> None:
        self.count += 1
        self.recent.append((self.count, message))

    def since(self, count: int) -> list[str]:
        return [m for k, m in self.recent if k > count]


_LOG = _LogBook()
_CALLBACKS = []


def _logger(component, instance, status, category, message) -> None:
    """The FMUs' logger callback: prints as fmpy's does, keeps warnings and errors in _LOG."""
    from fmpy.fmi1 import printLogMessage
    printLogMessage(component, instance, status, category, message)
    if status >= 1:
        _LOG.add(message.decode("utf-8", "replace"))


def _callbacks():
    """The callback functions of every instance: one set per process that is never freed
    (an instance may call the logger of another, see _LogBook)."""
    if not _CALLBACKS:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy  # formats the FMUs' printf-style arguments
            addLoggerProxy(byref(cb))
        except Exception:                               # no proxy library: messages unformatted
            pass
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class SlaveProtocol(Protocol):
    """What the master needs of a slave; times in s, values in the FMU's units."""
    name: str
    dostep_calls: int

    def vr(self, name: str) -> int: ...
    def type_of(self, name: str) -> str: ...          # "Real", "Integer", "Boolean" or "String"
    def instantiate(self, start_time: float = 0.0) -> None: ...
    def set(self, name: str, value) -> None: ...
    def set_reals(self, vrs, values) -> None: ...
    def get_reals(self, vrs) -> list[float]: ...
    def get_values(self, typ: str, vrs) -> list: ...
    def do_step(self, t: float, h: float) -> None: ...
    def get_state(self): ...
    def set_state(self, state, t: float) -> None: ...
    def free_state(self, state) -> None: ...
    def free(self) -> None: ...


class Slave:
    """An FMU instance (fmpy ``FMU2Slave``) with name-based access; counts its doStep calls.

    Parameters
    ----------
    name : str
        The slave's name in the execution.
    fmu_path : str or path
        The FMU file; it is extracted here and removed again by :meth:`free`.
    parameters : dict, optional
        Variable name -> value, set between entering and leaving Initialization Mode.
    unzip_dir : str or path, optional
        A folder the FMU is already extracted into, used as it is and left in place by
        :meth:`free` (as a host that loads each binary once does).
    """

    def __init__(self, name: str, fmu_path, parameters: dict | None = None, unzip_dir=None):
        from fmpy import extract, read_model_description
        self.name = name
        self.path = str(fmu_path)
        self.md = read_model_description(self.path)
        self._own_dir = unzip_dir is None
        self._dir = extract(self.path) if unzip_dir is None else str(unzip_dir)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.parameters = dict(parameters or {})
        self.fmu = None
        self.dostep_calls = 0
        self.t = 0.0

    def vr(self, name: str) -> int:
        try:
            return self.vars[name].valueReference
        except KeyError:
            raise KeyError(f"{self.name} ({self.md.modelName}) has no variable '{name}'") from None

    def type_of(self, name: str) -> str:
        self.vr(name)
        return self.vars[name].type

    def _call(self, function, fn, *args):
        logged = _LOG.count
        try:
            return fn(*args)
        except self._fmi_error as exc:
            raise CosimError(self.t, self.name, function, exc.status, "; ".join(_LOG.since(logged))) from None

    def _raw(self, function: str, *args) -> None:
        """Call an FMI function of the loaded library directly (the per-step calls: fmpy's
        wrappers build the ctypes arrays and check the status in Python on every call,
        about 25 us of a ~40 us getReal measured); any status above Warning is an error."""
        logged = _LOG.count
        status = self._fns[function](self._component, *args)
        if status > 1:
            raise CosimError(self.t, self.name, function, status, "; ".join(_LOG.since(logged)))

    def _buffers(self, typ: str, vrs) -> tuple:
        """(value references, values) ctypes arrays for ``vrs`` and their count, made once per
        list of them (the master reads and writes the same lists at every step)."""
        key = (typ, tuple(vrs))
        buf = self._arrays.get(key)
        if buf is None:
            from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference
            ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[typ]
            buf = self._arrays[key] = ((fmi2ValueReference * len(vrs))(*vrs), (ctype * len(vrs))(), len(vrs))
        return buf

    def instantiate(self, start_time: float = 0.0) -> None:
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        self._fmi_error = FMICallException       # caught on every call: looked up once, not per call
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        # fmpy loads the library and declares the functions' argument types; the per-step
        # calls go to those ctypes functions directly (see _raw).
        self._fns = {f: getattr(self.fmu.dll, f) for f in
                     ("fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2SetReal", "fmi2DoStep",
                      "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")}
        self._arrays: dict = {}
        from fmpy.fmi2 import fmi2FMUstate
        self._state_type = fmi2FMUstate
        try:
            self.fmu.instantiate(callbacks=_callbacks())
        except Exception as exc:
            raise CosimError(start_time, self.name, "fmi2Instantiate", 3, str(exc)) from None
        self._component = self.fmu.component
        self.t = start_time
        self._call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start_time)
        self._call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        for k, v in self.parameters.items():
            self.set(k, v)
        self._call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def set(self, name: str, value) -> None:
        typ = self.vars[name].type if name in self.vars else None
        fn = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean,
              "String": self.fmu.setString}.get(typ)
        if fn is None:
            raise KeyError(f"{self.name} ({self.md.modelName}) has no variable '{name}'")
        self._call(f"fmi2Set{typ} ({name})", fn, [self.vr(name)], [value])

    def set_reals(self, vrs, values) -> None:
        refs, buf, n = self._buffers("Real", vrs)
        buf[:] = values
        self._raw("fmi2SetReal", refs, n, buf)

    def get_reals(self, vrs) -> list[float]:
        return self.get_values("Real", vrs)

    def get_values(self, typ: str, vrs) -> list:
        """Values of the variables ``vrs`` of one FMI type ("Real", "Integer" or "Boolean")."""
        refs, buf, n = self._buffers(typ, vrs)
        self._raw(GETTERS[typ], refs, n, buf)
        return buf[:]

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        self._raw("fmi2DoStep", t, h, 1)          # noSetFMUStatePriorToCurrentPoint: fmi2True, as fmpy
        self.dostep_calls += 1
        self.t = t + h

    # The FMU-state calls, as fmpy's getFMUstate, setFMUstate and freeFMUstate make them
    # (the variable-step master makes them at every step: see _raw).
    def get_state(self):
        state = self._state_type()
        self._raw("fmi2GetFMUstate", byref(state))
        return state

    def set_state(self, state, t: float) -> None:
        self._raw("fmi2SetFMUstate", state)
        self.t = t

    def free_state(self, state) -> None:
        self._raw("fmi2FreeFMUstate", byref(state))

    def free(self) -> None:
        from fmpy.fmi1 import FMICallException
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
            self.fmu.freeInstance()
            self.fmu = None
        if self._dir is not None and self._own_dir:
            shutil.rmtree(self._dir, ignore_errors=True)     # the folder extract() made for this slave
        self._dir = None


class FakeSlave:
    """A slave in Python, for tests of the master without FMUs.

    Parameters
    ----------
    name : str
        The slave's name in the execution.
    values : dict
        Every variable with its start value (inputs, outputs and hidden state alike); the
        value references are the positions in this dict.  Ints are Integer variables,
        everything else Real.
    step : callable
        ``step(t, h, values)`` advances ``values`` (a dict, changed in place) over [t, t + h].
    fail_at : float, optional
        A doStep that reaches beyond this time fails with status Error (a :class:`CosimError`).
    """

    def __init__(self, name: str, values: dict, step: Callable[[float, float, dict], None],
                 fail_at: float | None = None):
        self.name = name
        self.values = dict(values)
        self._names = list(values)
        self._vr = {n: i for i, n in enumerate(self._names)}
        self.step_function = step
        self.fail_at = fail_at
        self.dostep_calls = 0
        self.t = 0.0
        self.states_alive = 0            # get_state minus free_state: a test's leak check

    def vr(self, name: str) -> int:
        try:
            return self._vr[name]
        except KeyError:
            raise KeyError(f"{self.name} has no variable '{name}'") from None

    def type_of(self, name: str) -> str:
        return "Integer" if isinstance(self.values[self._names[self.vr(name)]], int) else "Real"

    def instantiate(self, start_time: float = 0.0) -> None:
        self.t = start_time

    def set(self, name: str, value) -> None:
        self.values[name] = value

    def set_reals(self, vrs, values) -> None:
        for vr, v in zip(vrs, values):
            self.values[self._names[vr]] = float(v)

    def get_reals(self, vrs) -> list[float]:
        return [float(self.values[self._names[vr]]) for vr in vrs]

    def get_values(self, typ: str, vrs) -> list:
        return [self.values[self._names[vr]] for vr in vrs]

    def do_step(self, t: float, h: float) -> None:
        if self.fail_at is not None and t + h > self.fail_at:
            raise CosimError(t, self.name, "fmi2DoStep", 3, "the fake slave's planned failure")
        self.step_function(t, h, self.values)
        self.dostep_calls += 1
        self.t = t + h

    def get_state(self):
        self.states_alive += 1
        return copy.deepcopy(self.values), self.t

    def set_state(self, state, t: float) -> None:
        self.values = copy.deepcopy(state[0])
        self.t = t

    def free_state(self, state) -> None:
        self.states_alive -= 1

    def free(self) -> None:
        pass
