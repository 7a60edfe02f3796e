"""The scenario's ``[plant]`` table (schema: :mod:`gsfmu.scenario.scenario`'s docstring): parsed and
validated here, beside :mod:`gsfmu.scenario.scenario` (kept apart only for its size)."""
from __future__ import annotations

import math

from gsfmu.fmu.interface import MIN_SUBSTEP, MIN_TIME_CONSTANT
from gsfmu.model.actuators import ActuatorParams
from gsfmu.scenario.schema import Reader

PLANT_KEYS = ("actuators", "max_substep_s")
MAX_SUBSTEP = 0.2      # s, AuvPlant's solver.max_substep default (gsfmu.fmu.interface)
ACTUATOR_KEYS = ("enabled", "fin_time_constant_s", "fin_rate_limit_deg_s", "propeller_time_constant_s",
                 "propeller_rate_limit_rpm_s")
_UNITS = ("s", "deg/s", "s", "rpm/s")     # of ACTUATOR_KEYS[1:], in ActuatorParams' field order


def parse_plant(top: Reader) -> dict:
    """The ``[plant]`` table: ``actuators``, :class:`ActuatorParams` from ``[plant.actuators]``
    (defaults for missing keys) or None when ``enabled`` is false or absent (every key is
    validated even then), and ``max_substep``, ``plant.max_substep_s`` (the plant's largest
    internal RK4 substep, AuvPlant ``solver.max_substep``, s, in [MIN_SUBSTEP, 1]).

    Parameters
    ----------
    top : Reader
        The scenario document's top-level reader.

    Returns
    -------
    dict
        {"actuators": ActuatorParams or None, "max_substep": float}, the Scenario fields.

    Raises
    ------
    ScenarioError
        A key is unknown, of the wrong type or out of range (the message names it and the
        allowed range).
    """
    plant = top.subtable("plant", PLANT_KEYS)
    act, d = plant.subtable("actuators", ACTUATOR_KEYS), ActuatorParams()
    enabled, values = act.boolean("enabled", False), {}
    for key, name, unit in zip(ACTUATOR_KEYS[1:], ActuatorParams.__dataclass_fields__, _UNITS):
        scale = math.degrees(1.0) if unit == "deg/s" else 1.0       # the file's unit -> SI (rad/s)
        value = act.number(key, getattr(d, name) * scale, unit)
        if unit == "s" and not value >= MIN_TIME_CONSTANT:
            act.fail(key, f"must be >= {MIN_TIME_CONSTANT:g} s (a time constant; the plant's RK4 substep is at "
                     f"most half of it and at least {MIN_SUBSTEP:g} s, which bounds the work per step)", value)
        if unit != "s" and value < 0.0:
            act.fail(key, f"must be >= 0 {unit} (0: no rate limit)", value)
        values[name] = value / scale
    max_substep = plant.number("max_substep_s", MAX_SUBSTEP, "s")
    if not MIN_SUBSTEP <= max_substep <= 1.0:
        plant.fail("max_substep_s", f"must be in [{MIN_SUBSTEP:g}, 1] s (the plant's largest RK4 substep; the "
                   "lower bound bounds the work per step)", max_substep)
    return {"actuators": ActuatorParams(**values) if enabled else None, "max_substep": max_substep}
