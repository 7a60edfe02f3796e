"""``gsfmu export``: files with which third-party tools run the scenario's FMUs.

For one scenario this writes, into ``OUT`` (default ``dist/NAME``):

- ``NAME.ssp``: an SSP 1.0 archive, ``SystemStructure.ssd`` plus the three FMUs under
  ``resources/``.  The SSD holds the connections of :func:`gsfmu.cosim.wiring.connections`, the
  scenario's parameters as inline ``ssd:ParameterBinding``s (segment table into
  TrajectoryReference, initial state and current into AuvPlant, initial commands and
  settings into GainScheduledController) and, in the default experiment, the OSP
  annotation for libcosim's fixed-step algorithm.  The three components' bindings are
  one parameter set, ``ssv:ParameterSet name="NAME"`` in each: ecos groups an SSD's
  parameter sets by name across components and applies the one named at
  ``init(parameter_set=NAME)`` (``ecos simulate --parameterSet NAME``), so one name is
  all of the scenario (:func:`run_ecos`); libcosim applies each component's first set
  whatever its name.
- ``fmus/``: the three FMUs, and ``osp/fixed/OspSystemStructure.xml`` (libcosim fixed step)
  and ``osp/ecco/OspSystemStructure.xml`` (libcosim's ECCO variable step, with power bonds
  and working ECCO parameters, see :data:`ECCO`), which refer to ``../../fmus/``.
- ``cross-check/``: one folder per FMU laid out by the FMI cross-check rules
  (``fmus/2.0/cs/linux64/gsfmu/VERSION/MODEL/`` with ``MODEL.fmu`` (the lean build of the
  FMU, :func:`gsfmu.fmu.build.build.without_runtime`: the rules limit an FMU to 10 MB), ``MODEL_ref.csv``,
  ``MODEL_in.csv`` (FMUs with inputs), ``MODEL_ref.opt`` and ``ReadMe.md``).  Each FMU's
  inputs and reference results are taken from a closed-loop run of the scenario with the
  gsfmu master (Jacobi, fixed step :data:`XC_STEP` over the first :data:`XC_STOP` s: every
  FMU steps from the others' outputs at t_k), so an importer that drives one FMU alone with
  ``MODEL_in.csv`` (the row at t_k set before the doStep from t_k) reproduces
  ``MODEL_ref.csv``.  And the importer side, FMPy's results for these FMUs
  (``results/2.0/cs/linux64/FMPy/FMPY_VERSION/gsfmu/VERSION/MODEL/``: ``MODEL_out.csv``,
  ``passed`` or ``failed``, ``ReadMe.md``), so that ``python -m
  fmpy.cross_check.validate_vendor_repo cross-check`` validates results too.

Every file is written with mode :data:`FILE_MODE` (0644), the SSP's members too: the FMUs
and the tools that load them may run under another user.

Coupling schemes: libcosim's fixed-step algorithm is Jacobi (every FMU steps from the
outputs at t_k; the plant is driven by the command computed at t_(k-1)); the gsfmu master
is Gauss-Seidel by default (``gsfmu.master.Execution(..., scheme="jacobi")`` matches
libcosim).  ECCO is Jacobi with a step size controlled from the power bonds.

Power bonds (ECCO): a bond pairs an output and an input of one FMU with an input and an
output of another, and ECCO's error indicator is the mismatch of the two "powers"
``y_a u_a`` and ``y_b u_b`` over a step (Sadjina & Pedersen 2020).  The AUV's plant and
controller exchange signals, not physical power, so there is no true power port; the bond
``plant.nu.u`` (surge velocity, to the controller) with ``controller.cmd.n`` (propeller
speed, to the plant) is used: its "power" u n is what the propeller does to the vehicle
(thrust ~ n^2 at a given advance ratio), it is large and smooth in quiet flight and changes
at every manoeuvre (the speed drops in turns and the propeller answers), so the mismatch of
u n over a step measures how fast the coupled signals move.  libcosim sums the powers of all
bonds before comparing them, so bonds with other units (rudder x yaw rate, about 1e-6 of
it) would add nothing and are left out; the lateral dynamics are covered by the maximum
step instead (:class:`EccoSettings`).

libcosim's ECCO algorithm, unlike its fixed-step one, transfers no values after the FMUs
leave Initialization Mode: the first step's inputs are the outputs read in Initialization
Mode, which is why the FMUs compute their outputs there (``GsfmuSlave._initial_outputs``).
"""
from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from gsfmu.cosim.wiring import MODELS
from gsfmu.export.cross_check import write_cross_check, write_cross_check_results
from gsfmu.export.osp import ECCO, POWER_BONDS, EccoSettings, osp_system_structure
from gsfmu.export.ssp import system_structure_description, write_ssp
from gsfmu.export.values import (
    FILE_MODE,
    FIXED_STEP,
    TOOL,
    ExportError,
    check_steps_below_h_max,
    h_max_floor,
    scenario_parameters,
    variable_types,
)

__all__ = ["ECCO", "FILE_MODE", "FIXED_STEP", "POWER_BONDS", "TOOL", "EccoSettings", "ExportError", "export",
           "h_max_floor", "osp_system_structure", "scenario_parameters", "system_structure_description", "variable_types",
           "write_cross_check", "write_cross_check_results", "write_ssp"]


def export(scenario, fmus: dict, out_dir, step: float = FIXED_STEP, cross_check: bool = True) -> dict:
    """Write everything for ``scenario`` into ``out_dir``; returns {what: path}.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    fmus : dict of str to path
        FMU files by model name (``AuvPlant``, ...).
    out_dir : str or path-like
        Output folder (created).
    step : float
        Fixed communication step of the SSP and OSP files, s.
    cross_check : bool
        Also write the FMI cross-check trees (runs the co-simulation and FMPy).

    Returns
    -------
    dict of str to path
        What was written (``"ssp"``, ``"osp_fixed"``, ``"osp_ecco"``, ...).

    Raises
    ------
    ExportError
        A missing FMU, an invalid step, or a step above the controller's max_step
        (:func:`h_max_floor`).
    """
    from gsfmu import __version__ as version
    for model in MODELS.values():
        if not Path(fmus[model]).is_file():
            raise ExportError(f"no FMU at {fmus[model]} (gsfmu build)")
    if not (math.isfinite(step) and step > 0):
        raise ExportError(f"step must be > 0, got {step!r}")
    params = scenario_parameters(scenario)
    check_steps_below_h_max(params, fmus, {"the fixed step (SSD, osp/fixed)": step,
                                           "ECCO's MaximumStepSize (osp/ecco)": ECCO.max_step_size})
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    types = {s: variable_types(fmus[m]) for s, m in MODELS.items()}
    written: dict = {}
    ssd = system_structure_description(scenario.name, params, types,
                                       {s: f"resources/{m}.fmu" for s, m in MODELS.items()}, step=step,
                                       stop_time=scenario.stop_time, description=scenario.description)
    written["ssp"] = write_ssp(out / f"{scenario.name}.ssp", ssd, fmus)
    fdir = out / "fmus"
    fdir.mkdir(exist_ok=True)
    for model in MODELS.values():
        shutil.copyfile(fmus[model], fdir / f"{model}.fmu")
    rel = {s: f"../../fmus/{m}.fmu" for s, m in MODELS.items()}
    for key, algorithm in (("osp_fixed", "fixedStep"), ("osp_ecco", "ecco")):
        d = out / "osp" / ("fixed" if algorithm == "fixedStep" else "ecco")
        d.mkdir(parents=True, exist_ok=True)
        (d / "OspSystemStructure.xml").write_bytes(osp_system_structure(params, types, rel, algorithm, step))
        written[key] = d / "OspSystemStructure.xml"
    if cross_check:
        written["cross_check"] = out / "cross-check"
        written["cross_check_models"] = write_cross_check(out / "cross-check", scenario, fmus, version,
                                                          params=params)
        written["cross_check_results"] = write_cross_check_results(out / "cross-check",
                                                                   written["cross_check_models"], params, version)
    for top in (written["ssp"], fdir, out / "osp", out / "cross-check"):
        for f in [top] if top.is_file() else top.rglob("*"):
            if f.is_file():
                os.chmod(f, FILE_MODE)
    return written


# --------------------------------------------------------------------------- running the files
