"""A small FMI 2.0 co-simulation master over fmpy: knows FMI and connection graphs, not AUVs.

Pieces (after libcosim's nouns):

- :class:`Slave`: one FMU instance (fmpy ``FMU2Slave``) addressed by variable names; a
  failed call raises :class:`CosimError` naming time, FMU, function, status and the
  message the FMU logged with it.
- :class:`Connection`: output ``src.var`` -> input ``dst.var``.
- Algorithms: :class:`FixedStep`, and two variable steps with rollback through get/set
  FMU state and PI step-size control that differ in their local error estimate:
  :class:`InputExtrapolationControlled` (the error of the coupled inputs' extrapolation,
  one doStep per step) and :class:`ErrorControlled` (step doubling, three).  All stop
  exactly on the breakpoints they are given (e.g. reference segment switches).
- An algorithm is anything with ``advance(execution, stop)`` (and optionally
  ``start(execution)``, called once after initialization).
- Observers: anything with ``start(execution)``, ``sample(execution, t)``,
  ``rollback(execution, t)`` (forget the samples after t: a step already sampled was
  rejected later) and ``finish(execution)``, e.g. :class:`Recorder`.
- :class:`Execution`: slaves in Gauss-Seidel order plus connections.  Before a slave
  steps, its inputs are set from the current outputs of their sources, so a slave
  listed later sees the outputs an earlier one produced in the same macro step, and an
  earlier one sees the values at the start of the step.  (For plant and controller:
  list the controller first; it then samples the plant at t_k, and the plant is driven
  over [t_k, t_k + h] by the command computed at t_k.)
"""
from __future__ import annotations

import collections
import math
import shutil
import time
from dataclasses import dataclass, field

from ctypes import byref

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException, printLogMessage
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


class CosimError(RuntimeError):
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


def _logger(component, instance, status, category, message) -> None:
    """The FMUs' logger callback: prints as fmpy's does, keeps warnings and errors in _LOG."""
    printLogMessage(component, instance, status, category, message)
    if status >= 1:
        _LOG.add(message.decode("utf-8", "replace"))


_CALLBACKS = []


def _callbacks():
    """The callback functions of every instance: one set per process that is never freed
    (an instance may call the logger of another, see _LogBook)."""
    if not _CALLBACKS:
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(_logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy     # formats the FMUs' printf-style arguments
            addLoggerProxy(byref(cb))
        except Exception:                               # no proxy library: messages unformatted
            pass
        _CALLBACKS.append(cb)
    return _CALLBACKS[0]


class Slave:
    """An FMU instance with name-based access; counts its doStep calls."""

    def __init__(self, name: str, fmu_path, parameters: dict | None = None):
        self.name = name
        self.path = str(fmu_path)
        self.md = read_model_description(self.path)
        self._dir = extract(self.path)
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

    def _call(self, function, fn, *args):
        logged = _LOG.count
        try:
            return fn(*args)
        except FMICallException as exc:
            raise CosimError(self.t, self.name, function, exc.status, "; ".join(_LOG.since(logged))) from None

    def instantiate(self, start_time: float = 0.0) -> None:
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        self._getters = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}
        try:
            self.fmu.instantiate(callbacks=_callbacks())
        except Exception as exc:
            raise CosimError(start_time, self.name, "fmi2Instantiate", 3, str(exc)) from None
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
        self._call("fmi2SetReal", self.fmu.setReal, vrs, values)

    def get_reals(self, vrs) -> list[float]:
        return self._call("fmi2GetReal", self.fmu.getReal, vrs)

    def get_values(self, typ: str, vrs) -> list:
        """Values of the variables ``vrs`` of one FMI type ("Real", "Integer" or "Boolean")."""
        return self._call(f"fmi2Get{typ}", self._getters[typ], vrs)

    def do_step(self, t: float, h: float) -> None:
        self.t = t
        self._call("fmi2DoStep", self.fmu.doStep, t, h)
        self.dostep_calls += 1
        self.t = t + h

    def get_state(self):
        return self._call("fmi2GetFMUstate", self.fmu.getFMUstate)

    def set_state(self, state, t: float) -> None:
        self._call("fmi2SetFMUstate", self.fmu.setFMUstate, state)
        self.t = t

    def free_state(self, state) -> None:
        self._call("fmi2FreeFMUstate", self.fmu.freeFMUstate, state)

    def free(self) -> None:
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
            self.fmu.freeInstance()
            self.fmu = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)     # the folder extract() made for this slave
            self._dir = None


@dataclass(frozen=True)
class Connection:
    """Output ``src``.``src_var`` feeds input ``dst``.``dst_var``."""
    src: str
    src_var: str
    dst: str
    dst_var: str


@dataclass
class Statistics:
    accepted: int = 0
    rejected: int = 0
    steps: list = field(default_factory=list)      # accepted macro step sizes
    trace: list = field(default_factory=list)      # the macro steps that made the kept trajectory
    rejections: list = field(default_factory=list)  # (start time, size) of every rejected step, in order
    wall_time: float = 0.0
    sim_time: float = 0.0

    def to_dict(self, slaves) -> dict:
        h = np.array(self.steps) if self.steps else np.zeros(1)
        return {"accepted": self.accepted, "rejected": self.rejected,
                "dostep_calls": {s.name: s.dostep_calls for s in slaves},
                "h_min": float(h.min()), "h_mean": float(h.mean()), "h_max": float(h.max()),
                "wall_time_s": self.wall_time, "trace": list(self.trace),
                "rejections": [list(r) for r in self.rejections],
                "realtime_factor": self.sim_time / self.wall_time if self.wall_time > 0 else math.inf}


SCHEMES = ("gauss-seidel", "jacobi")


class Execution:
    """Slaves (in Gauss-Seidel order), connections, an algorithm and observers.

    ``scheme="jacobi"`` instead reads every connected output at t_k, sets all inputs, then
    steps every slave (the order no longer matters; libcosim's fixed-step algorithm)."""

    def __init__(self, slaves: list[Slave], connections: list[Connection], observers=(),
                 scheme: str = "gauss-seidel"):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        self.scheme = scheme
        self.slaves = list(slaves)
        self.by_name = {s.name: s for s in self.slaves}
        self.observers = list(observers)
        self.stats = Statistics()
        self.t = 0.0
        # Per destination slave: (source slave, source vrs, destination vrs), grouped per source.
        groups: dict = {}
        for c in connections:
            for end, var in ((c.src, c.src_var), (c.dst, c.dst_var)):
                if end not in self.by_name:
                    raise KeyError(f"connection {c}: no slave named '{end}'")
                self.by_name[end].vr(var)
            key = (c.dst, c.src)
            src_vrs, dst_vrs = groups.setdefault(key, ([], []))
            src_vrs.append(self.by_name[c.src].vr(c.src_var))
            dst_vrs.append(self.by_name[c.dst].vr(c.dst_var))
        self._inputs = {s.name: [(self.by_name[src], sv, dv) for (dst, src), (sv, dv) in groups.items()
                                 if dst == s.name] for s in self.slaves}

    def initialize(self, t0: float) -> None:
        self.t = t0
        for s in self.slaves:
            s.instantiate(t0)
        for obs in self.observers:
            obs.start(self)
            obs.sample(self, t0)

    def macro_step(self, h: float, before_step=None) -> bool:
        """One macro step from self.t in the execution's scheme (no observer calls).

        ``before_step(slave, inputs)``, if given, is called once the slave's inputs are set
        (``inputs``: [(value references, values)]) and before its doStep; returning False
        abandons the step there (some slaves may have stepped: the caller restores a saved
        state) and macro_step returns False."""
        t = self.t
        if self.scheme == "jacobi":
            values = [(s, [(dst_vrs, src.get_reals(src_vrs)) for src, src_vrs, dst_vrs in self._inputs[s.name]])
                      for s in self.slaves]
            for s, inputs in values:
                for dst_vrs, vals in inputs:
                    s.set_reals(dst_vrs, vals)
            if before_step is not None and not all(before_step(s, inputs) for s, inputs in values):
                return False
            for s in self.slaves:
                s.do_step(t, h)
            self.t = t + h
            return True
        for s in self.slaves:
            inputs = [(dst_vrs, src.get_reals(src_vrs)) for src, src_vrs, dst_vrs in self._inputs[s.name]]
            for dst_vrs, vals in inputs:
                s.set_reals(dst_vrs, vals)
            if before_step is not None and not before_step(s, inputs):
                return False
            s.do_step(t, h)
        self.t = t + h
        return True

    def is_connected(self, slave: str, variable: str) -> bool:
        """Whether input slave.variable is fed by a connection."""
        vr = self.by_name[slave].vr(variable)
        return any(vr in dst_vrs for _, _, dst_vrs in self._inputs[slave])

    def get_state(self):
        return [s.get_state() for s in self.slaves], self.t

    def set_state(self, state) -> None:
        states, t = state
        for s, st in zip(self.slaves, states):
            s.set_state(st, t)
        self.t = t

    def free_state(self, state) -> None:
        for s, st in zip(self.slaves, state[0]):
            s.free_state(st)

    def run(self, algorithm, t0: float, t_end: float, breakpoints=()) -> Statistics:
        """Initialize, then advance to t_end, landing exactly on every breakpoint."""
        wall0 = time.perf_counter()
        try:
            self.initialize(t0)
            if hasattr(algorithm, "start"):
                algorithm.start(self)
            stops = sorted({float(b) for b in breakpoints if t0 < b < t_end} | {float(t_end)})
            for stop in stops:
                algorithm.advance(self, stop)
        finally:
            self.stats.wall_time = time.perf_counter() - wall0
            self.stats.sim_time = self.t - t0
            for obs in self.observers:
                obs.finish(self)
        return self.stats

    def accepted(self, h: float, trace=None) -> None:
        self.stats.accepted += 1
        self.stats.steps.append(h)
        self.stats.trace.extend(trace if trace is not None else [h])
        for obs in self.observers:
            obs.sample(self, self.t)

    def rejected(self, t: float, h: float) -> None:
        """Count and log a rejected step of size h from t (the caller restores the state)."""
        self.stats.rejected += 1
        self.stats.rejections.append((t, h))

    def retract(self, t: float) -> None:
        """Take back the last accepted step, which started at t (the state is restored to t
        by the caller): statistics and observers forget it."""
        self.stats.accepted -= 1
        h = self.stats.steps.pop()
        self.stats.trace.pop()
        self.rejected(t, h)
        for obs in self.observers:
            obs.rollback(self, t)

    def free(self) -> None:
        for s in self.slaves:
            s.free()


def _by_slave(ex: Execution, entries) -> list[tuple[Slave, str, list[int], list[int]]]:
    """[(slave, FMI type, value references, indices into entries)] for entries (slave,
    variable, ...): one FMI call per slave and type reads or checks them all."""
    groups: dict = {}
    for i, (slave, variable, *_) in enumerate(entries):
        vr = ex.by_name[slave].vr(variable)
        vrs, idx = groups.setdefault((slave, ex.by_name[slave].vars[variable].type), ([], []))
        vrs.append(vr)
        idx.append(i)
    return [(ex.by_name[s], typ, vrs, idx) for (s, typ), (vrs, idx) in groups.items()]


def _remaining(t: float, stop: float, h: float) -> float:
    """h, shortened to land on stop (and stretched slightly to avoid a sliver step)."""
    left = stop - t
    return left if h >= left * (1 - 1e-9) or left - h < 1e-6 * h else h


@dataclass
class FixedStep:
    """Constant communication step h (the last step before a breakpoint is shortened)."""
    h: float

    def __post_init__(self):
        if not (math.isfinite(self.h) and self.h > 0):
            raise ValueError(f"fixed step must be > 0, got {self.h}")

    def advance(self, ex: Execution, stop: float) -> None:
        while ex.t < stop - 1e-12 * max(1.0, abs(stop)):
            h = _remaining(ex.t, stop, self.h)
            ex.macro_step(h)
            ex.accepted(h)


@dataclass
class Replay:
    """Replays a given sequence of macro steps (e.g. the accepted steps of another run)."""
    steps: list

    def advance(self, ex: Execution, stop: float) -> None:
        while ex.t < stop - 1e-12 * max(1.0, abs(stop)):
            h = self.steps.pop(0)
            ex.macro_step(h)
            ex.accepted(h)


@dataclass
class _StepSizeControl:
    """Monitored signals, tolerances and the PI step-size controller shared by the
    error-controlled algorithms.

    ``monitor`` lists (slave, variable, atol) or (slave, variable, atol, rtol_i) entries;
    rtol_i defaults to ``rtol`` (use 0 for signals whose size says nothing about their
    accuracy, e.g. positions); the error of a step is err = max_i |e_i| / (atol_i + rtol_i
    |y_i|), err <= 1 accepts.  PI controller (Gustafsson): H_new = H * safety * err^-kI *
    (err_prev / err)^kP, limited to [min_factor, max_factor] and [h_min, h_max].  Every
    ``advance`` (a run's start or a breakpoint, where the inputs may switch) restarts at h0.
    """
    monitor: list
    rtol: float = 1e-3
    h0: float = 0.01
    h_min: float = 1e-3
    h_max: float = 0.5
    # PI gains and change limits: the starting values of Kyllingstad et al. (2025) for
    # co-simulation step control; on the S-manoeuvre they halve the rejections of
    # k_i = 0.3, max_factor = 2 at the same accuracy (docs/benchmarks.md).
    safety: float = 0.9
    k_i: float = 0.15
    k_p: float = 0.2
    min_factor: float = 0.2
    max_factor: float = 1.5
    _err_prev: float = 1.0

    def __post_init__(self):
        if not (self.monitor and self.rtol >= 0 and 0 < self.h_min <= self.h0 <= self.h_max):
            raise ValueError(f"{type(self).__name__} needs monitored signals, rtol >= 0 and "
                             "0 < h_min <= h0 <= h_max")
        self._atol = np.array([m[2] for m in self.monitor], float)
        self._rtol = np.array([m[3] if len(m) > 3 else self.rtol for m in self.monitor], float)

    def _next_step(self, H: float, err: float, accepted: bool) -> float:
        factor = self.safety * err ** -self.k_i
        if accepted:
            factor *= (self._err_prev / err) ** self.k_p
            self._err_prev = err
        factor = min(self.max_factor, max(self.min_factor, factor))
        return min(self.h_max, max(self.h_min, H * factor))


@dataclass
class ErrorControlled(_StepSizeControl):
    """Variable communication step with rollback (step doubling) and PI step-size control.

    From the state at t: one step of size H gives y1; rollback; two steps of H/2 give y2
    (kept); the monitored outputs' error is e = y2 - y1 (three doSteps per FMU and step).
    A rejected step restores the state and retries with a smaller H.
    """

    def _outputs(self, ex, groups):
        y = np.empty(len(self.monitor))
        for slave, typ, vrs, idx in groups:
            y[idx] = slave.get_values(typ, vrs)
        return y

    def advance(self, ex: Execution, stop: float) -> None:
        groups = _by_slave(ex, self.monitor)
        h = self.h0
        self._err_prev = 1.0
        while ex.t < stop - 1e-12 * max(1.0, abs(stop)):
            H = _remaining(ex.t, stop, h)
            start = ex.get_state()
            ex.macro_step(H)
            y1 = self._outputs(ex, groups)
            ex.set_state(start)
            ex.macro_step(H / 2)
            ex.macro_step(H / 2)
            y2 = self._outputs(ex, groups)
            err = max(float(np.max(np.abs(y2 - y1) / (self._atol + self._rtol * np.abs(y2)))), 1e-10)
            accepted = err <= 1.0 or H <= self.h_min * (1 + 1e-9)
            if accepted:
                ex.accepted(H, trace=[H / 2, H / 2])
            else:
                ex.set_state(start)
                ex.rejected(ex.t, H)
            ex.free_state(start)
            h = self._next_step(H, err, accepted)


@dataclass
class _Unchecked:
    """A step taken and sampled whose error is known only once its inputs' next values are."""
    state: object          # the execution state before the step
    t: float               # its start time
    H: float
    history: dict          # the input history before it


@dataclass
class InputExtrapolationControlled(_StepSizeControl):
    """Variable communication step from the error of the inputs' extrapolation: one doStep
    per FMU and step (Schierz, Arnold & Clauss 2012's estimate, with rollback).

    ``monitor`` names inputs (slave, input variable, atol[, rtol]).  Over [t_k, t_k+1] the
    slave extrapolates each from the values it received at t_k-1 and t_k: ``order`` 1 the
    ramp u_k + (u_k - u_k-1) (t - t_k) / (t_k - t_k-1) (a hold on the first step), order 0
    u_k held; it must be the order the slave uses.  The error of step k is e = u(t_k+1) -
    extrapolation(t_k+1), known once the input's source has produced u(t_k+1): in the
    next macro step, just before the slave steps.  So a step is accepted one step late: if
    err > 1, the state saved at t_k is restored, the observers forget t_k+1 (``rollback``)
    and step k is retried smaller.  The last step before each breakpoint is checked by a
    probe: the next macro step is started up to the check and the state restored.
    """
    order: int = 1

    def __post_init__(self):
        super().__post_init__()
        if self.order not in (0, 1):
            raise ValueError(f"extrapolation order must be 0 or 1, got {self.order!r}")
        self._history: dict = {}     # destination slave -> ((t_k-1, u_k-1) | None, (t_k, u_k))

    def start(self, ex: Execution) -> None:
        """Forget the inputs of a previous run."""
        self._history = {}

    def _groups(self, ex) -> dict:
        """Destination slave -> [(value reference, atol, rtol)] of its monitored inputs."""
        for m in self.monitor:
            if not ex.is_connected(m[0], m[1]):
                raise KeyError(f"monitored input {m[0]}.{m[1]} is not connected")
        return {slave.name: [(vr, float(self._atol[i]), float(self._rtol[i])) for vr, i in zip(vrs, idx)]
                for slave, _, vrs, idx in _by_slave(ex, self.monitor)}

    def _extrapolation_error(self, monitored, u, history, t: float) -> float:
        """err of one slave's inputs u (at t) against their extrapolation from history."""
        prev, (t_k, u_k) = history
        if self.order == 1 and prev is not None:
            c = (t - t_k) / (t_k - prev[0])
            u_k = [a + (a - b) * c for a, b in zip(u_k, prev[1])]
        return max(abs(a - b) / (atol + rtol * abs(a)) for a, b, (_, atol, rtol) in zip(u, u_k, monitored))

    def advance(self, ex: Execution, stop: float) -> None:
        groups = self._groups(ex)
        last_group = [s.name for s in ex.slaves if s.name in groups][-1]
        h = self.h0
        self._err_prev = 1.0
        unchecked = None
        probe = False
        verdict = {}
        positions: dict = {}

        def check(slave, inputs) -> bool:
            """Record the slave's new inputs; judge the unchecked step by them."""
            monitored = groups.get(slave.name)
            if monitored is None:
                return True
            if slave.name not in positions:        # where each monitored input sits in ``inputs``
                at = {vr: (j, i) for j, (vrs, _) in enumerate(inputs) for i, vr in enumerate(vrs)}
                positions[slave.name] = [at[vr] for vr, _, _ in monitored]
            u = [inputs[j][1][i] for j, i in positions[slave.name]]
            history = self._history.get(slave.name)
            if unchecked is not None and history is not None:
                err = max(self._extrapolation_error(monitored, u, history, ex.t), 1e-10)
                verdict["err"] = max(verdict.get("err", 0.0), err)
                if err > 1.0 and unchecked.H > self.h_min * (1 + 1e-9):
                    verdict["rejected"] = True
                    return False
            self._history[slave.name] = (None if history is None else history[1], (ex.t, u))
            return not (probe and slave.name == last_group)

        while ex.t < stop - 1e-12 * max(1.0, abs(stop)) or unchecked is not None:
            probe = not ex.t < stop - 1e-12 * max(1.0, abs(stop))
            t, H = ex.t, (self.h0 if probe else _remaining(ex.t, stop, h))
            start = ex.get_state()
            history = dict(self._history)
            verdict = {}
            completed = ex.macro_step(H, before_step=check)
            if verdict.get("rejected"):
                ex.set_state(unchecked.state)
                ex.retract(unchecked.t)
                self._history = unchecked.history
                ex.free_state(unchecked.state)
                ex.free_state(start)
                h = self._next_step(unchecked.H, verdict["err"], False)
                unchecked = None
                continue
            if unchecked is not None:
                ex.free_state(unchecked.state)
                if "err" in verdict:
                    h = self._next_step(unchecked.H, verdict["err"], True)
            if not completed:        # the probe at the breakpoint: undo it
                ex.set_state(start)
                ex.free_state(start)
                self._history = history
                unchecked = None
                break
            ex.accepted(H)
            unchecked = _Unchecked(start, t, H, history)


class Recorder:
    """Records named outputs (Real, Integer or Boolean) at every accepted communication point."""

    def __init__(self, variables):
        self.variables = list(variables)          # (slave, variable)
        self.t: list[float] = []
        self.rows: list[list[float]] = []

    def start(self, ex):
        self._groups = _by_slave(ex, self.variables)
        # Variables listed slave by slave (and type by type): a row is the concatenation of
        # one read per slave and type.
        self._in_order = [c for *_, cols in self._groups for c in cols] == list(range(len(self.variables)))

    def sample(self, ex, t):
        if self._in_order:
            row = [v for slave, typ, vrs, _ in self._groups for v in slave.get_values(typ, vrs)]
        else:
            row = [0.0] * len(self.variables)
            for slave, typ, vrs, cols in self._groups:
                for c, value in zip(cols, slave.get_values(typ, vrs)):
                    row[c] = value
        self.t.append(t)
        self.rows.append(row)

    def rollback(self, ex, t):
        while self.t and self.t[-1] > t:
            self.t.pop()
            self.rows.pop()

    def finish(self, ex):
        pass

    def array(self) -> np.ndarray:
        return np.array(self.rows)


class Progress:
    """A text progress bar on stderr."""

    def __init__(self, t_end: float, width: int = 30, stream=None):
        import sys
        self.t_end, self.width, self.stream = t_end, width, stream or sys.stderr
        self._last = -1

    def start(self, ex):
        pass

    def sample(self, ex, t):
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        k = int(frac * 100)
        if k != self._last:
            self._last = k
            n = round(self.width * frac)
            print(f"\r[{'#' * n}{'.' * (self.width - n)}] t = {t:7.2f} s", end="", file=self.stream, flush=True)

    def rollback(self, ex, t):
        pass

    def finish(self, ex):
        print(file=self.stream)
