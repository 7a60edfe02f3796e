"""A scenario against its gain table: the table it names (``controller.gain_table``) and
whether every segment's eta lies inside the table's designed grid."""
from __future__ import annotations

import json
import math
from pathlib import Path

from gsfmu.scenario.scenario import Scenario, ScenarioError
from gsfmu.scenario.schema import show

ENVELOPE_RTOL = 1e-9         # relative tolerance of check_envelope at the grid box faces


def check_envelope(scenario: Scenario, table) -> None:
    """Raise :class:`ScenarioError` if a segment's eta lies outside the grid box of the gain
    table (``table.bounds()``, SI), naming the first such segment and component.  The faces
    count as inside with a relative tolerance of 1e-9, so single-value axes match exactly
    equal values.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    table : GainTable
        The gain table.
    """
    bounds = table.bounds()
    components = (("speed_m_s", "speed", "m/s", 1.0), ("yaw_rate_deg_s", "yaw_rate", "deg/s", math.degrees(1.0)),
                  ("gamma_deg", "gamma", "deg", math.degrees(1.0)))
    for k, seg in enumerate(scenario.segments):
        for (key, attr, unit, scale), (lo, hi) in zip(components, bounds):
            v = getattr(seg.eta, attr)
            tol = ENVELOPE_RTOL * max(abs(lo), abs(hi), abs(v))
            if not lo - tol <= v <= hi + tol:
                path = f"segment[{k}].{key}"
                raise ScenarioError(f"{scenario.source}: {path} = {_rounded(v * scale)} is outside the designed "
                                    f"gain envelope [{_rounded(lo * scale)}, {_rounded(hi * scale)}] {unit}",
                                    scenario.source, path)


def _rounded(x: float) -> str:
    """x with the round-off of a deg -> rad -> deg trip removed: 4.6000000000000005 -> 4.6."""
    return repr(round(x, 9) + 0.0)


def read_gain_table(path):
    """A gain-table file loaded, or why it cannot be (one line naming the file): missing, a
    folder, unreadable, not JSON, JSON that is not a gsfmu gain table.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    table : GainTable or None
    problem : str or None
    """
    from gsfmu.control.schedule import GainTable
    path = Path(path)
    if path.is_dir():
        return None, f"{path} is a folder, not a gain-table file"
    if not path.exists():
        return None, f"no such file: {path}"
    try:
        data = json.loads(path.read_bytes())
    except OSError as exc:
        return None, f"cannot read {path}: {exc.strerror or exc}"
    except ValueError as exc:
        return None, f"{path} is not a gain table: not JSON ({exc})"
    if not isinstance(data, dict):
        return None, f"{path} is not a gain table: it holds a JSON {type(data).__name__}, not a gsfmu gain table"
    try:
        if data.get("kind", "state_feedback") == "output_feedback":
            from gsfmu.control.dynamic_controller import ControllerTable
            return ControllerTable.from_dict(data), None
        return GainTable.from_dict(data), None
    except KeyError as exc:
        return None, f"{path} is not a gain table: it has no {exc}"
    except Exception as exc:          # wrong format or version, malformed arrays
        return None, f"{path} is not a gain table: {exc}"


def load_gain_table(scenario: Scenario):
    """The scenario's gain table (:class:`gsfmu.control.schedule.GainTable`, or with
    ``controller.feedback = "output"`` a :class:`gsfmu.control.dynamic_controller.ControllerTable`),
    or None for "auto"; a missing or invalid file, or one of the other kind, raises
    :class:`ScenarioError` naming ``controller.gain_table``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    GainTable, ControllerTable or None
    """
    path = scenario.controller.gain_table
    if path is None:
        return None
    table, problem = read_gain_table(path)
    if not problem:
        if table.feedback != scenario.controller.feedback:
            problem = (f"it holds a {table.feedback}-feedback controller, but controller.feedback = "
                       f"{scenario.controller.feedback!r}")
    if problem:
        raise ScenarioError(f"{scenario.source}: controller.gain_table = {show(str(path), 200)}: {problem}",
                            scenario.source, "controller.gain_table")
    return table
