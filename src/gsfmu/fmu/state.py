"""The FMU-state format of gsfmu's FMUs: what a state holds, how bytes that are no state
are represented, and the checks of decoded JSON (used by :mod:`gsfmu.fmu.base`)."""
from __future__ import annotations

import math

from gsfmu.fmu.interface import TYPES

PHASES = ("instantiated", "initialization", "stepping", "terminated", "error")
STATE_FORMAT = 1                  # version of the FMU-state layout of _get_fmu_state
STATE_KEYS = frozenset(("format", "model", "build", "values", "phase", "time", "core"))
# Serialized form of an InvalidFmuState, followed by the reason (UTF-8); hostload_shim.c
# recognizes it after fmi2DeSerializeFMUstate.
INVALID_STATE_MARK = b"gsfmu-invalid-fmu-state:"


class FmuState(dict):
    """An FMU state: made by ``_get_fmu_state`` (``parameters``: the instance's parameter
    values then, the very tuple while they stay the same), or deserialized and checked
    (``serialized`` keeps its bytes: serializing it again, as the shim's check does, is free)."""
    __slots__ = ("parameters", "serialized")


class InvalidFmuState:
    """What bytes that are not a serialized state of the FMU deserialize into.

    Parameters
    ----------
    reason : str
        Why the bytes are not a state (kept to 400 characters).
    """
    __slots__ = ("reason",)

    def __init__(self, reason: str):
        self.reason = reason[:400]           # hostload_shim.c reads at most 2 kB of it


def is_numbers(value, n: int) -> bool:
    """Whether value is a list of n finite numbers (JSON ints or floats, not booleans).

    Parameters
    ----------
    value : object
        Decoded JSON.
    n : int
        Required length.

    Returns
    -------
    bool
    """
    return (isinstance(value, list) and len(value) == n
            and all(type(a) in (int, float) and math.isfinite(a) for a in value))


def is_number(value) -> bool:
    """Whether value is one finite number (a JSON int or float, not a boolean).

    Parameters
    ----------
    value : object
        Decoded JSON.

    Returns
    -------
    bool
    """
    return type(value) in (int, float) and math.isfinite(value)


def state_problem(state, model: str, table, core_problem) -> str | None:
    """What is wrong with decoded JSON as a state of ``model``, or None (the build is checked
    when the state is set: it is the instance's).

    Parameters
    ----------
    state : object
        Decoded JSON.
    model : str
        The FMU's model (class) name.
    table : tuple of Variable
        Its interface (gsfmu.fmu.interface.INTERFACES).
    core_problem : callable
        ``core_problem(core)``: what is wrong with the hidden state, or None.

    Returns
    -------
    str or None
    """
    if not isinstance(state, dict) or set(state) != STATE_KEYS:
        return f"expected a JSON object with the keys {', '.join(sorted(STATE_KEYS))}"
    if state["format"] != STATE_FORMAT:
        return f"state format {state['format']!r}; this FMU reads format {STATE_FORMAT}"
    if state["model"] != model:
        return f"it is a state of {state['model']!r}"
    if not (state["build"] is None or isinstance(state["build"], str)):
        return f"build {state['build']!r} is not a GUID"
    if state["phase"] not in PHASES or not is_number(state["time"]):
        return f"phase {state['phase']!r} / time {state['time']!r} invalid"
    values = state["values"]
    if not isinstance(values, dict) or set(values) != {v.name for v in table}:
        names = {v.name for v in table}
        got = set(values) if isinstance(values, dict) else set()
        return (f"its values are not this FMU's variables (missing {sorted(names - got)[:3]}, "
                f"unknown {sorted(got - names)[:3]})")
    for var in table:
        value = values[var.name]
        if type(value) is not TYPES[var.type] and not (var.type == "Real" and type(value) is int):
            return f"value of '{var.name}' is not a {var.type}: {value!r}"
        msg = None if var.causality == "output" else var.problem(value)
        if msg or (var.type == "Real" and var.causality != "output" and not math.isfinite(value)):
            return f"value of '{var.name}': {msg or 'not finite'}"
    return core_problem(state["core"])
