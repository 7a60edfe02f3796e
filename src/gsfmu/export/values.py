"""What every exported file shares: the tool name, the fixed step, the file mode, and the
scenario's FMU parameters typed by the FMUs' own variable types."""
from __future__ import annotations

import json
import zipfile

from gsfmu.cosim.wiring import MODELS, parameters, prepare
from gsfmu.errors import GsfmuError

TOOL = "gsfmu"
FIXED_STEP = 0.01            # s, the fixed communication step of the SSD and the fixed OSP file
FILE_MODE = 0o644            # of every file export writes (also inside the SSP): any user and host can read it


class ExportError(GsfmuError, ValueError):
    """A problem with the export's inputs, naming what is wrong."""


# --------------------------------------------------------------------------- parameters

def variable_types(fmu_path) -> dict[str, str]:
    """{variable name: type} from an FMU's modelDescription.xml.

    Parameters
    ----------
    fmu_path : str or path-like
        An FMU.

    Returns
    -------
    dict of str to str
    """
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path))
    return {v.name: v.type for v in md.modelVariables}


def scenario_parameters(scenario) -> dict[str, dict]:
    """The scenario's FMU parameters per slave name ("plant", "controller", "reference"),
    exactly those :func:`gsfmu.cosim.run.run` sets.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    dict of str to dict
    """
    return parameters(prepare(scenario), scenario.master)


def _typed(params: dict, types: dict, slave: str) -> list[tuple[str, str, object]]:
    out = []
    for name, value in params.items():
        if name not in types:
            raise ExportError(f"{MODELS[slave]}.fmu has no variable '{name}' (FMUs older than the scenario "
                              "parameters? rebuild them with gsfmu build)")
        out.append((name, types[name], value))
    return out


def h_max_floor(params: dict, fmus: dict) -> float | None:
    """The smallest h_max of the gain table the controller will use, for the coupling it is
    set to (``max_step.coupling``).  Every step a third-party master takes must stay at or
    below it: the controller refuses longer ones (``max_step``, fmi2Discard).

    Parameters
    ----------
    params : dict
        FMU parameters per slave (:func:`scenario_parameters`); the controller's
        ``gain_table`` names the table's file, else the one embedded in the controller FMU.
    fmus : dict of str to path
        FMU files by model name.

    Returns
    -------
    float or None
        s; None if the table has no h_max (version 1).
    """
    from gsfmu.control.dynamic_controller import ControllerTable
    from gsfmu.control.schedule import GainTable
    ctl = params["controller"]
    coupling = ctl.get("max_step.coupling", "extrapolated")
    if ctl.get("gain_table"):
        table = (ControllerTable if ctl.get("feedback") == "output" else GainTable).load(ctl["gain_table"])
    else:
        with zipfile.ZipFile(fmus[MODELS["controller"]]) as zf:
            table = GainTable.from_dict(json.loads(zf.read("resources/gain_table.json")))
    try:
        return float(table.h_max_grid(coupling).min())
    except ValueError:
        return None


def check_steps_below_h_max(params: dict, fmus: dict, steps: dict) -> None:
    """Raise :class:`ExportError` naming the first of ``steps`` above :func:`h_max_floor`.

    Parameters
    ----------
    params : dict
        FMU parameters per slave (:func:`scenario_parameters`).
    fmus : dict of str to path
        FMU files by model name.
    steps : dict of str to float
        What the step is (e.g. "the fixed step (SSD, osp/fixed)") -> its size, s.
    """
    floor = h_max_floor(params, fmus)
    for what, h in steps.items():
        if floor is not None and h > floor:
            raise ExportError(f"{what} is {h:g} s, above the controller's max_step: the gain table's smallest "
                              f"h_max is {floor:.4g} s for coupling {params['controller'].get('max_step.coupling')!r} "
                              f"(the sampled loop is not stable with margin beyond it, and the controller refuses "
                              f"such steps); use a step <= {floor:.4g} s")
