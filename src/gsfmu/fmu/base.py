"""The common FMI 2.0 adapter of gsfmu's FMUs, over pythonfmu's ``Fmi2Slave``.

What it adds to pythonfmu (see shared/reference/cosim-fmi-notes.md section 1):

- **The variables come from** :mod:`gsfmu.fmu.interface` (the FMU's table, keyed by the
  class name), values live in one dict, ``self.values``, and a set value is checked
  against the table (finite, in range, allowed).
- **No exception ever leaves the Python side.**  pythonfmu turns any Python exception into
  fmi2Fatal and then frees the instance, after which the host's next call crashes.  Bad
  input (NaN/inf, a value out of its range, unknown value reference, setting an output, a
  parameter after initialization, a step <= 0, a call in the wrong state) is instead
  logged with status fmi2Error, naming the variable or call, and the offending value is
  ignored.  The loader shim of :mod:`gsfmu.hostload` turns such a log message into the
  call's fmi2Error return.
- **The FMU state holds all state**, hidden Python state included (``_core_state`` of each
  FMU), as JSON-safe plain values, so get/set/serialize FMU state is exact.
"""
from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.enums import Fmi2Initial, Fmi2Status
from pythonfmu.variables import Boolean, Integer, Real, String

from .interface import INTERFACES

_KINDS = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


class GsfmuSlave(Fmi2Slave):
    """Base of the gsfmu FMUs (variables: the interface table of the class name);
    subclasses implement ``_initialize`` (after parameters are set), ``_step(t, h)``,
    ``_core_state`` and ``_set_core_state``."""

    author = "gsfmu"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, object] = {}
        self._phase = "instantiated"        # -> initialization -> stepping -> terminated
        self.time = 0.0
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
        fmi_var = kind(var.name, getter=lambda n=var.name: self.values[n], setter=setter, **kw)
        if var.causality != "output":
            fmi_var.start = start
        self.register_variable(fmi_var, nested=False)

    def _make_setter(self, var):
        values, name, causality = self.values, var.name, var.causality
        if causality == "input" and var.type == "Real" and not var.checked:
            def set_input(value):            # the per-step hot path: keep it minimal
                if value - value == 0.0:     # False for NaN and +-inf
                    values[name] = value
                else:
                    self._error(f"input '{name}' must be a finite number, got {value!r}; value ignored")
            return set_input

        def setter(value):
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

    def _get(self, call: str, kind, vrs):
        if self._phase == "initialization":
            self._initial_outputs()
        table, out = self._table(kind), []
        for vr in vrs:
            var = table.get(vr)
            if var is None:
                self._error(f"{call}: no {kind.__name__} variable with value reference {vr}")
                out.append({Real: 0.0, Integer: 0, Boolean: False, String: ""}[kind])
            else:
                out.append(var.getter())
        return out

    def _set(self, call: str, kind, vrs, values):
        table = self._table(kind)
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
        try:
            msg = self._step(float(current_time), float(step_size))
        except Exception as exc:
            msg = f"fmi2DoStep failed at t = {current_time}: {type(exc).__name__}: {exc}"
        if msg:
            self._error(msg)
            return True
        self.time = float(current_time) + float(step_size)
        return True

    def terminate(self):
        self._phase = "terminated"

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
    # below (fresh objects out, nothing kept in) makes copying the core unnecessary.
    def _get_fmu_state(self):
        return {"values": dict(self.values), "phase": self._phase, "time": self.time,
                "core": self._core_state()}

    def _set_fmu_state(self, state):
        try:
            restored = state["values"]
            self.values.clear()                  # in place: the setters hold this dict
            self.values.update(restored)
            self._phase = state["phase"]
            self.time = state["time"]
            self._set_core_state(state["core"])
        except Exception as exc:
            self._error(f"fmi2SetFMUstate: invalid FMU state ({type(exc).__name__}: {exc})")

    # ------------------------------------------------------------------ subclass API
    def _initialize(self) -> str | None:
        return None

    def _step(self, t: float, h: float) -> str | None:
        raise NotImplementedError

    def _core_state(self) -> dict:
        """The hidden state as JSON-safe plain values, in objects not shared with the live
        instance (a saved state must not change when the instance steps on)."""
        return {}

    def _set_core_state(self, core: dict) -> None:
        """Restore from ``_core_state``'s output without keeping references into it (the
        same saved state may be restored again)."""
