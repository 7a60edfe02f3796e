"""The common FMI 2.0 adapter of gsfmu's FMUs, over pythonfmu's ``Fmi2Slave``.

What it adds to pythonfmu:

- **The variables come from** :mod:`gsfmu.fmu.interface` (the FMU's table, keyed by the
  class name), values live in one dict, ``self.values``, and a set value is checked
  against the table (finite, in range, allowed).
- **No exception ever leaves the Python side.**  pythonfmu turns any Python exception into
  fmi2Fatal and then frees the instance, after which the host's next call crashes.  Bad
  input (NaN/inf, a value out of its range, unknown value reference, setting an output, a
  parameter after initialization, a step <= 0, a call in the wrong state, an FMU state
  that is not this FMU's) is instead logged with status fmi2Error, naming the variable or
  call, and ignored.  The loader shim of :mod:`gsfmu.fmu.build.hostload` turns such a log message
  into the call's fmi2Error return.
- **The FMU state holds all state**, hidden Python state included (``_core_state`` of each
  FMU), as JSON-safe plain values, so get/set/serialize FMU state is exact.  A state
  names its format, model and build (the FMU's GUID); fmi2SetFMUstate checks them before it
  changes anything, so a foreign state leaves the instance as it was.  Bytes that are not a
  serialized state of this FMU deserialize into an :class:`gsfmu.fmu.state.InvalidFmuState` (an exception
  would be fmi2Fatal): the shim turns that into fmi2DeSerializeFMUstate's fmi2Error, and
  setting it fails too.
"""
from __future__ import annotations

import json
import math
import operator
import re
import weakref
from pathlib import Path

from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

from gsfmu.fmu.interface import INTERFACES
from gsfmu.fmu.state import INVALID_STATE_MARK, STATE_FORMAT, FmuState, InvalidFmuState, state_problem
from gsfmu.formats import exact


class ExactReal(Real):
    """pythonfmu's Real, with the start value in modelDescription.xml written as Python's
    shortest repr, which reads back as the same double (pythonfmu writes 16 significant
    digits, which can be one unit in the last place off)."""

    def to_xml(self):
        element = super().to_xml()
        if self.start is not None:
            element.find("Real").set("start", exact(self.start))
        return element


_KINDS = {"Real": ExactReal, "Integer": Integer, "Boolean": Boolean, "String": String}
class Discard(str):
    """What ``_step`` returns to refuse a step it cannot take: fmi2DoStep returns fmi2Discard
    (pythonfmu's answer to ``do_step`` returning False), the text is logged as a warning and
    the instance stays at the step's start."""
    __slots__ = ()


def fmu_guid(resources) -> str | None:
    """The GUID in the modelDescription.xml next to an unpacked FMU's ``resources`` folder
    (the build's identity), or None (e.g. pythonfmu's build-time instance).

    Parameters
    ----------
    resources : str or path-like or None
        The unpacked FMU's resources folder.

    Returns
    -------
    str or None
    """
    try:
        with open(Path(resources).parent / "modelDescription.xml", "rb") as fh:
            head = fh.read(8192)
    except (OSError, TypeError):
        return None
    found = re.search(rb'<fmiModelDescription\b[^>]*?\sguid="([^"]*)"', head)
    return found.group(1).decode() if found else None


class GsfmuSlave(Fmi2Slave):
    """Base of the gsfmu FMUs; subclasses implement ``_build_models`` (the objects derived
    from the parameters), ``_initialize`` (after parameters are set), ``_step(t, h)``,
    ``_core_state``, ``_set_core_state`` and ``_core_state_problem``.

    Parameters
    ----------
    **kwargs
        pythonfmu's ``Fmi2Slave`` arguments (``instance_name``, ``resources``, ``visible``),
        as the FMU binary instantiates it.
    """
    author = "gsfmu"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, object] = {}
        self._phase = "instantiated"        # -> initialization -> stepping -> terminated
        self.time = 0.0
        self._guid = fmu_guid(self.resources)
        self._parameters_now = None          # the parameter values the models were built from
        self._reads: dict = {}               # (type, value references) -> names (see _get)
        self._writes: dict = {}              # (type, value references) -> setters (see _set)
        self._core_kept = None               # _core_state() while the core is unchanged (see _core_now)
        starts = self._start_values()
        for var in self._interface():
            self._declare(var, starts.get(var.name, var.start))

    @classmethod
    def _interface(cls):
        return INTERFACES[cls.__name__]

    def _start_values(self) -> dict:
        """Start values that differ from the interface table's (computed at build time)."""
        return {}

    # ------------------------------------------------------------------ declaration
    def _declare(self, var, start) -> None:
        """Register the interface variable ``var`` (value in ``self.values[var.name]``)."""
        kind = _KINDS[var.type]
        self.values[var.name] = start
        kw = dict(causality=getattr(Fmi2Causality, var.causality), description=var.description)
        if var.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        elif kind is Real:
            kw["variability"] = Fmi2Variability.continuous
        else:
            kw["variability"] = Fmi2Variability.discrete
        if var.causality == "output":
            kw["initial"] = Fmi2Initial.calculated
        setter = None if var.causality == "output" else self._make_setter(var)
        values = self.values
        fmi_var = kind(var.name, getter=lambda n=var.name: values[n], setter=setter, **kw)
        if var.causality != "output":
            fmi_var.start = start
        self.register_variable(fmi_var, nested=False)

    def _make_setter(self, var):
        # The getters and setters refer to the instance only weakly: with no reference cycle
        # through them, an instance is freed as soon as fmi2FreeInstance drops it, not at the
        # next full garbage collection (until which its memory would stay with the process).
        values, name, causality, instance = self.values, var.name, var.causality, weakref.ref(self)
        if causality == "input" and var.type == "Real" and not var.checked:
            def set_input(value):            # the per-step hot path: keep it minimal
                if value - value == 0.0:     # False for NaN and +-inf
                    values[name] = value
                else:
                    instance()._error(f"input '{name}' must be a finite number, got {value!r}; value ignored")
            return set_input

        def setter(value):
            self = instance()
            if causality == "parameter" and self._phase not in ("instantiated", "initialization"):
                self._error(f"parameter '{name}' can only be set before the end of initialization")
                return
            if var.type == "Real" and not math.isfinite(value):
                self._error(f"{causality} '{name}' must be a finite number, got {value!r}; value ignored")
                return
            msg = var.problem(value)
            if msg:
                self._error(f"{causality} '{name}': {msg}; value ignored")
                return
            values[name] = value
        return setter

    def _error(self, msg: str) -> None:
        self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)

    # ------------------------------------------------------------------ get / set
    def _table(self, kind) -> dict:
        """{value reference: variable} of one type, built once (the hot path of every exchange)."""
        tables = self.__dict__.setdefault("_tables", {})
        if kind not in tables:
            tables[kind] = {vr: var for vr, var in self.vars.items() if isinstance(var, kind)}
        return tables[kind]

    # A host reads and writes the same lists of value references at every step: the names
    # read (every getter returns values[name]) and the setters called for a list are looked
    # up once and kept, for lists that name only known variables (the others are checked,
    # and their errors logged, at every call).
    _CALLS_KEPT = 256            # at most this many lists kept per instance and direction

    def _get(self, call: str, kind, vrs):
        if self._phase == "initialization":
            self._initial_outputs()
        reads = self._reads
        names = reads.get((kind, tuple(vrs)))
        if names is not None:
            values = self.values
            return [values[name] for name in names]
        table, out = self._table(kind), []
        for vr in vrs:
            var = table.get(vr)
            if var is None:
                self._error(f"{call}: no {kind.__name__} variable with value reference {vr}")
                out.append({Real: 0.0, Integer: 0, Boolean: False, String: ""}[kind])
            else:
                out.append(var.getter())
        if len(reads) < self._CALLS_KEPT and all(vr in table for vr in vrs):
            reads[(kind, tuple(vrs))] = tuple(table[vr].name for vr in vrs)
        return out

    def _set(self, call: str, kind, vrs, values):
        writes = self._writes
        setters = writes.get((kind, tuple(vrs)))
        if setters is not None:
            for setter, value in zip(setters, values):
                setter(value)
            return
        table = self._table(kind)
        if len(writes) < self._CALLS_KEPT and all(vr in table and table[vr].setter is not None for vr in vrs):
            writes[(kind, tuple(vrs))] = tuple(table[vr].setter for vr in vrs)
        for vr, value in zip(vrs, values):
            var = table.get(vr)
            if var is None:
                self._error(f"{call}: no {kind.__name__} variable with value reference {vr}")
            elif var.setter is None:
                self._error(f"{call}: '{var.name}' is an output and cannot be set")
            else:
                var.setter(value)

    def get_real(self, vrs):
        return self._get("fmi2GetReal", Real, vrs)

    def get_integer(self, vrs):
        return self._get("fmi2GetInteger", Integer, vrs)

    def get_boolean(self, vrs):
        return self._get("fmi2GetBoolean", Boolean, vrs)

    def get_string(self, vrs):
        return self._get("fmi2GetString", String, vrs)

    def set_real(self, vrs, values):
        self._set("fmi2SetReal", Real, vrs, [float(v) for v in values])

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", Integer, vrs, [int(v) for v in values])

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", Boolean, vrs, [bool(v) for v in values])

    def set_string(self, vrs, values):
        self._set("fmi2SetString", String, vrs, [str(v) for v in values])

    # ------------------------------------------------------------------ lifecycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if self._phase != "instantiated":
            self._error("fmi2SetupExperiment is only allowed right after instantiation")
            return
        if not math.isfinite(start_time):
            self._error(f"fmi2SetupExperiment: start time must be finite, got {start_time}")
            return
        self.time = float(start_time)

    def enter_initialization_mode(self):
        if self._phase != "instantiated":
            self._error(f"fmi2EnterInitializationMode called in state '{self._phase}'")
            return
        self._phase = "initialization"

    def exit_initialization_mode(self):
        if self._phase != "initialization":
            self._error(f"fmi2ExitInitializationMode called in state '{self._phase}'")
            return
        try:
            msg = self._initialize()
        except Exception as exc:             # never let an exception reach pythonfmu
            msg = f"initialization failed: {type(exc).__name__}: {exc}"
        if msg:
            self._error(msg)
            self._phase = "error"
            return
        self._phase = "stepping"
        self._parameters_now = self._parameter_values()(self.values)

    def do_step(self, current_time, step_size):
        if self._phase != "stepping":
            self._error(f"fmi2DoStep called in state '{self._phase}' (initialization not completed)")
            return True
        if not (math.isfinite(step_size) and step_size > 0):
            self._error(f"fmi2DoStep: communicationStepSize must be > 0, got {step_size}")
            return True
        if not math.isfinite(current_time) or abs(current_time - self.time) > 1e-9 * max(1.0, abs(self.time)):
            self._error(f"fmi2DoStep: currentCommunicationPoint {current_time} does not match the FMU time "
                        f"{self.time}")
            return True
        before = self._get_fmu_state()          # plain values: restored if an output overflows
        self._core_kept = None
        try:
            msg = self._step(float(current_time), float(step_size))
        except Exception as exc:
            msg = f"fmi2DoStep failed at t = {current_time}: {type(exc).__name__}: {exc}"
        if isinstance(msg, Discard):
            self.log(f"{self.instance_name}: {msg}", Fmi2Status.warning)
            return False
        if msg:
            self._error(msg)
            return True
        outputs = self._real_outputs()
        values = self.values
        if not math.isfinite(sum(map(values.__getitem__, outputs))):   # one test for all of them
            bad = [name for name in outputs if not math.isfinite(values[name])]
            self._set_fmu_state(before)
            self._error(f"fmi2DoStep at t = {current_time}: the outputs {', '.join(bad[:4])} would not be finite "
                        f"({', '.join(repr(values[n]) for n in bad[:4])}) after the step (an internal overflow; "
                        "are the inputs far outside their meaningful range?); the instance stays at the step's "
                        "start")
            return True
        self.time = float(current_time) + float(step_size)
        return True

    def terminate(self):
        self._phase = "terminated"

    @classmethod
    def _real_outputs(cls) -> tuple:
        """The names of the Real outputs (cached per class)."""
        if "_outputs" not in cls.__dict__:
            cls._outputs = tuple(v.name for v in cls._interface() if v.causality == "output" and v.type == "Real")
        return cls._outputs

    def _initial_outputs(self) -> None:
        """Outputs read in Initialization Mode are computed from the parameters set so far,
        as exit_initialization_mode will compute them (FMI 2.0 allows fmi2GetXXX of calculated
        outputs there; libcosim's ECCO algorithm transfers those values as the inputs of the
        first step).  Errors are reported by exit_initialization_mode."""
        try:
            self._initialize()
        except Exception:
            pass

    # ------------------------------------------------------------------ FMU state
    # Cheap on purpose (the variable-step master saves and restores every step): the values
    # are immutable scalars, so a shallow copy is a full one, and the core-state contract
    # below (fresh objects out, nothing kept in) makes copying the core unnecessary.  A
    # state is an FmuState only if this code made it (here, or from checked bytes), so
    # fmi2SetFMUstate needs to check only whose it is.
    def _get_fmu_state(self):
        state = FmuState(format=STATE_FORMAT, model=type(self).__name__, build=self._guid,
                         values=dict(self.values), phase=self._phase, time=self.time, core=self._core_now())
        state.parameters = self._parameters_now
        return state

    def _core_now(self):
        """``_core_state()``, made once while the core stays the same: while stepping, only
        doStep and fmi2SetFMUstate change it, and nothing changes a core once made (the
        contract of ``_core_state`` and ``_set_core_state``), so the states saved between two
        such calls (the master's before a step, doStep's own) can share one."""
        if self._phase != "stepping":
            return self._core_state()
        if self._core_kept is None:
            self._core_kept = self._core_state()
        return self._core_kept

    def _set_fmu_state(self, state):
        self._core_kept = None
        problem = self._not_mine(state)
        if problem:
            self._error(f"fmi2SetFMUstate: {problem}; the instance is unchanged")
            return
        # The models derived from the parameters (vehicle, law, reference) are rebuilt when
        # a stepping state brings other parameters than the ones they were built from (the
        # usual case, a state this instance saved since, needs no comparison).
        now = self._parameters_now
        if state["phase"] != "stepping":
            rebuild, parameters = False, now
        elif self._phase == "stepping" and now is not None and getattr(state, "parameters", None) is now:
            rebuild, parameters = False, now
        else:
            parameters = self._parameter_values()(state["values"])
            rebuild = self._phase != "stepping" or parameters != now
            parameters = parameters if rebuild else now
        before = (dict(self.values), self._phase, self.time, now) if rebuild else None
        self._restore(state["values"], state["phase"], state["time"])
        if rebuild:
            try:
                msg = self._build_models()
            except Exception as exc:
                msg = f"{type(exc).__name__}: {exc}"
            if msg:                          # the core and the models are still the old ones
                self._restore(*before)
                self._error(f"fmi2SetFMUstate: {msg}; the instance is unchanged")
                return
        self._parameters_now = parameters
        self._set_core_state(state["core"])

    def _restore(self, values: dict, phase: str, time: float, parameters=None) -> None:
        self.values.clear()                  # in place: the setters hold this dict
        self.values.update(values)
        self._phase = phase
        self.time = time
        self._parameters_now = parameters

    def _not_mine(self, state) -> str | None:
        """Why ``state`` is not one of this build's states, or None."""
        model = type(self).__name__
        if isinstance(state, InvalidFmuState):
            return state.reason
        if not isinstance(state, FmuState):
            return f"not an FMU state of a gsfmu FMU (got a {type(state).__name__})"
        if state["format"] != STATE_FORMAT:
            return f"a state of format {state['format']!r}; this FMU reads format {STATE_FORMAT}"
        if state["model"] != model:
            return f"a state of {state['model']}, not of {model}"
        if state["build"] != self._guid:
            return f"a state of another build of {model} (GUID {state['build']}; this FMU's is {self._guid})"
        return None

    @classmethod
    def _parameter_values(cls):
        """A function: values dict -> tuple of the parameters' values (cached per class)."""
        if "_parameters" not in cls.__dict__:
            names = [v.name for v in cls._interface() if v.causality == "parameter"]
            cls._parameters = operator.itemgetter(*names)
        return cls._parameters

    # pythonfmu calls these two on the class; an exception in them would be fmi2Fatal.
    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        if isinstance(state, InvalidFmuState):
            return INVALID_STATE_MARK + state.reason.encode()
        if getattr(state, "serialized", None) is not None:
            return state.serialized
        try:
            return json.dumps(state).encode()
        except Exception as exc:
            return INVALID_STATE_MARK + f"the state cannot be serialized ({type(exc).__name__}: {exc})".encode()

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        try:
            state = json.loads(data.decode())
        except Exception as exc:
            return InvalidFmuState(f"not a serialized {cls.__name__} state ({len(data)} bytes; "
                                   f"{type(exc).__name__}: {exc})")
        problem = cls._state_problem(state)
        if problem:
            return InvalidFmuState(f"not a serialized state of {cls.__name__}: {problem}")
        checked = FmuState(state)
        checked.serialized = bytes(data)
        return checked

    @classmethod
    def _state_problem(cls, state) -> str | None:
        """What is wrong with decoded JSON as a state of this model, or None (the build is
        checked when the state is set: it is the instance's)."""
        return state_problem(state, cls.__name__, cls._interface(), cls._core_state_problem)

    # ------------------------------------------------------------------ subclass API
    def _build_models(self) -> str | None:
        """Build the objects derived from the parameters (an error text, or None); assign
        them only once all are built, so a failure leaves the old ones in place."""
        return None

    def _initialize(self) -> str | None:
        return self._build_models()

    def _step(self, t: float, h: float) -> str | None:
        raise NotImplementedError

    def _core_state(self) -> dict:
        """The hidden state as JSON-safe plain values, in objects not shared with the live
        instance (a saved state must not change when the instance steps on)."""
        return {}

    def _set_core_state(self, core: dict) -> None:
        """Restore from ``_core_state``'s output without keeping references into it (the
        same saved state may be restored again).  Must not fail for a core that
        ``_core_state_problem`` accepts."""

    @classmethod
    def _core_state_problem(cls, core) -> str | None:
        """What is wrong with decoded JSON as this FMU's ``_core_state``, or None."""
        return None if core == {} else f"core state {core!r} is not empty"
