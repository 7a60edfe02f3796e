"""What every exported file shares: the tool name, the fixed step, the file mode, and the
scenario's FMU parameters typed by the FMUs' own variable types."""
from __future__ import annotations

from ..cosim import MODELS, parameters, prepare
from ..errors import GsfmuError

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
    exactly those :func:`gsfmu.cosim.run` sets.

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


def _value_text(typ: str, value) -> str:
    if typ == "Real":
        return repr(float(value))
    if typ == "Integer":
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(value)
