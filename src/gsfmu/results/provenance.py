"""What a run was made from, for summary.json's ``provenance`` block: the gsfmu version, the
scenario file (path and SHA-256 of the bytes loaded), the gain table the controller reads
(a file's path and SHA-256, or the table embedded in the controller FMU and the SHA-256 of
those bytes) and the three FMUs (path, model name and the GUID of their modelDescription.xml).

:func:`gsfmu.cosim.run.run` gathers it as the run starts (:func:`inputs` before the FMUs are
loaded, :func:`fmus` once they are), so that it describes what was run even if a file is
replaced while the run goes on.
"""
from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_bytes(data: bytes) -> str:
    """The SHA-256 of ``data``, as 64 lowercase hexadecimal digits.

    Parameters
    ----------
    data : bytes
        The bytes.

    Returns
    -------
    str
    """
    return hashlib.sha256(data).hexdigest()


def sha256_file(path) -> str | None:
    """The SHA-256 of the file ``path`` (64 hexadecimal digits), or None if it cannot be read.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    str or None
    """
    try:
        return sha256_bytes(Path(path).read_bytes())
    except OSError:
        return None


def _absolute(path) -> str:
    return str(Path(path).resolve())


def scenario_file(scenario) -> dict:
    """The scenario's file: its absolute path and the SHA-256 of the bytes it was loaded from
    (both None for a scenario parsed from text or a mapping, whose ``source`` starts with "<").

    Parameters
    ----------
    scenario : Scenario
        The scenario (:func:`gsfmu.scenario.scenario.load_scenario` records the hash).

    Returns
    -------
    dict
        ``path``, ``sha256``.
    """
    from_file = not scenario.source.startswith("<")
    return {"path": _absolute(scenario.source) if from_file else None,
            "sha256": scenario.source_sha256 if from_file else None}


def gain_table(table_parameter: str, controller_fmu) -> dict:
    """The gain table the controller FMU reads: the file its ``gain_table`` parameter names
    or, when the parameter is empty, the table embedded in the FMU
    (``resources/gain_table.json``, as :class:`gsfmu.fmu.controller.GainScheduledController`
    reads it).

    Parameters
    ----------
    table_parameter : str
        The controller's ``gain_table`` parameter ("" for the embedded table).
    controller_fmu : str or path-like
        The controller FMU.

    Returns
    -------
    dict
        ``embedded`` (bool), ``path`` (the table file's, or for an embedded table the FMU's,
        absolute), ``member`` (the file inside the FMU; None for a table file) and ``sha256``
        (of the table's bytes; None where they cannot be read).
    """
    from gsfmu.cosim.artifacts import embedded_gain_table
    from gsfmu.fmu.controller import EMBEDDED_TABLE
    if table_parameter:
        return {"embedded": False, "path": _absolute(table_parameter), "member": None,
                "sha256": sha256_file(table_parameter)}
    data = embedded_gain_table(controller_fmu)
    return {"embedded": True, "path": _absolute(controller_fmu), "member": f"resources/{EMBEDDED_TABLE}",
            "sha256": None if data is None else sha256_bytes(data)}


def inputs(scenario, controller_fmu, table_parameter: str) -> dict:
    """The ``provenance`` block without its FMUs: the gsfmu version, the scenario file and the
    gain table (:func:`scenario_file`, :func:`gain_table`).

    Parameters
    ----------
    scenario : Scenario
        The scenario run.
    controller_fmu : str or path-like
        The controller FMU.
    table_parameter : str
        The controller's ``gain_table`` parameter as the run sets it ("": the embedded table).

    Returns
    -------
    dict
        ``gsfmu_version``, ``scenario``, ``gain_table``.
    """
    from gsfmu import __version__
    return {"gsfmu_version": __version__, "scenario": scenario_file(scenario),
            "gain_table": gain_table(table_parameter, controller_fmu)}


def fmus(slaves) -> dict:
    """The loaded FMUs by slave name: absolute path, model name and the GUID their
    modelDescription.xml declares.

    Parameters
    ----------
    slaves : sequence of Slave
        The execution's slaves (:class:`gsfmu.master.slave.Slave`).

    Returns
    -------
    dict
        {slave name: {``path``, ``model``, ``guid``}}.
    """
    return {s.name: {"path": _absolute(s.path), "model": s.md.modelName, "guid": s.md.guid} for s in slaves}
