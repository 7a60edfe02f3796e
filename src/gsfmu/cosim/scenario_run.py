"""One scenario run from start to finish, what ``gsfmu run`` does: the gain table and FMUs
made where missing or stale (:func:`gsfmu.cosim.artifacts.ensure_artifacts`), the
co-simulation streamed into a results folder that is written atomically
(:class:`gsfmu.results.folder.AtomicFolder`), its figures and its report.html.

A Ctrl-C (or SIGTERM, SIGHUP) while the FMUs run stops the master at the next communication
point; one then or while the results are written leaves the previous results folder as it was
(:class:`gsfmu.results.folder.Interrupted`, naming it).  A run whose FMU failed is written up to
then (summary.json: ``completed`` false) and returned, not raised: :attr:`ScenarioRun.result`
holds the error.  What is being done is logged (logger ``gsfmu.cosim.scenario_run``: DEBUG,
and INFO as the figures and the report are written).
"""
from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path

from gsfmu.cosim import artifacts
from gsfmu.errors import InputError
from gsfmu.results.folder import AtomicFolder, DeferredInterrupt, FolderLock, InterruptCheck, Interrupted, signal_of

_LOG = logging.getLogger(__name__)


@dataclass
class ScenarioRun:
    """What :func:`run_scenario` returns."""
    summary: dict               # summary.json's content
    result: object              # the co-simulation's result (its ``error`` is None for a completed run)
    folder: Path                # the results folder written
    scenario: object            # the scenario run (with "auto" and actuators: pointed at their table)
    master: object              # the MasterSettings it ran with


def master_settings(master, fixed_step: float | None = None, rtol: float | None = None):
    """``master`` with a fixed step or a variable step's tolerance put in, as ``gsfmu run
    --fixed-step`` and ``--rtol`` do.

    Parameters
    ----------
    master : MasterSettings
        The scenario's master settings.
    fixed_step : float, optional
        Fixed communication step, s: mode "fixed".
    rtol : float, optional
        Relative tolerance: mode "variable".

    Returns
    -------
    MasterSettings
    """
    if fixed_step is not None:
        master = dataclasses.replace(master, mode="fixed", step=fixed_step)
    if rtol is not None:
        master = dataclasses.replace(master, mode="variable", rtol=rtol)
    return master


MAX_STEPS = 1_000_000          # fixed steps a run may take (300 s at 0.3 ms): beyond it a typo, not a study


class StepError(InputError):
    """A fixed step the run would refuse: above the controller's max_step, or too many steps."""


def coupling(master) -> str:
    """The coupling the controller's h_max is taken for: "extrapolated" when the plant
    extrapolates its inputs linearly (``master.input_extrapolation`` "linear"), else "held".

    Parameters
    ----------
    master : MasterSettings
        The master settings.

    Returns
    -------
    str
    """
    from gsfmu.scenario.scenario import INPUT_EXTRAPOLATION
    return "extrapolated" if INPUT_EXTRAPOLATION[master.input_extrapolation] == 1 else "held"


def check_step_count(stop_time: float, step: float) -> None:
    """Raise :class:`StepError` if a fixed ``step`` over ``stop_time`` means more than
    :data:`MAX_STEPS` steps.

    Parameters
    ----------
    stop_time : float
        The scenario's stop time, s.
    step : float
        The fixed step, s.
    """
    n = math.ceil(stop_time / step * (1 - 1e-12))
    if n > MAX_STEPS:
        raise StepError(f"a fixed step of {step:g} s is {n:,} steps over the scenario's {stop_time:g} s, more "
                        f"than the {MAX_STEPS:,} a run may take: use a step >= {stop_time / MAX_STEPS:.3g} s")


def check_step_h_max(step: float, table, how: str) -> None:
    """Raise :class:`StepError` if a fixed ``step`` is above the smallest h_max of ``table``
    for the coupling ``how``: the controller's max_step, which refuses longer steps.

    Parameters
    ----------
    step : float
        The fixed step, s.
    table : GainTable
        The gain table the controller will use.
    how : str
        "extrapolated" or "held" (:func:`coupling`).
    """
    try:
        floor = float(table.h_max_grid(how).min())
    except ValueError:              # a table without h_max (format version 1): no limit known
        return
    if step > floor:
        raise StepError(f"a fixed step of {step:g} s is above the controller's max_step: the gain table's "
                        f"smallest h_max is {floor:.4g} s for the {how} coupling (the controller refuses "
                        f"longer steps); use a step <= {floor:.4g} s")


def check_master(scenario, master, table=None) -> None:
    """Raise :class:`StepError` if a fixed-step ``master`` would be refused: too many steps
    over the scenario's stop time, or (with ``table``) a step above the table's h_max.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    master : MasterSettings
        The master settings the run will use.
    table : GainTable, optional
        The gain table the controller will use.
    """
    if master.mode != "fixed":
        return
    check_step_count(scenario.stop_time, master.step)
    if table is not None:
        check_step_h_max(master.step, table, coupling(master))


def run_scenario(scenario, out, fmu_dir="fmus", *, fixed_step: float | None = None, rtol: float | None = None,
                 progress: bool = True) -> ScenarioRun:
    """Co-simulate ``scenario`` with the FMUs in ``fmu_dir`` (made where missing or stale) and
    write the results folder ``out``: the results file, summary.json, steps.csv, figures/ and
    report.html, all or nothing (an existing ``out`` is replaced at the end).

    Parameters
    ----------
    scenario : Scenario
        The scenario (e.g. :func:`gsfmu.scenario.scenario.load_scenario`'s).
    out : str or path-like
        The results folder.
    fmu_dir : str or path-like
        Folder of the FMUs and of the automatic gain table.
    fixed_step : float, optional
        Run with this fixed communication step, s, instead of the scenario's master settings.
    rtol : float, optional
        Run with a variable step of this relative tolerance instead.
    progress : bool
        Show the master's progress on stderr.

    Returns
    -------
    ScenarioRun

    Raises
    ------
    ScenarioError
        The scenario's gain table cannot be read or does not cover it.
    StepError
        A fixed step above the gain table's h_max, or more than :data:`MAX_STEPS` steps
        (found before anything is built).
    FolderBusy
        Another process is writing ``out`` (:class:`gsfmu.results.folder.FolderLock`).
    ArtifactError
        The gain table could not be designed or the FMUs not built.
    Interrupted
        Ctrl-C, SIGTERM or SIGHUP: ``out`` is as it was.
    """
    out = Path(out)
    master = master_settings(scenario.master, fixed_step, rtol)
    check_master(scenario, master)
    with FolderLock(out):
        made = artifacts.ensure_artifacts(scenario, fmu_dir, check=lambda sc, table: check_master(sc, master, table))
        scenario = made.scenario or scenario
        try:
            with AtomicFolder(out) as folder:
                summary, result = _cosimulate(scenario, made.fmus, folder.path, master, out, fmu_dir, progress)
                _LOG.debug(f"writing the results into {folder.path}, then moving it to {out}")
                _write_figures_and_report(folder.path, out)
                folder.commit()
        except KeyboardInterrupt as exc:
            raise Interrupted(target=out, writing=True, signum=signal_of(exc)) from None
    return ScenarioRun(summary, result, out, scenario, master)


def _cosimulate(scenario, fmus, path: Path, master, out: Path, fmu_dir, progress: bool):
    """The co-simulation streamed into ``path``, Ctrl-C deferred to the next communication
    point (then :class:`Interrupted` naming ``out``)."""
    from gsfmu.results.summary import run_streamed
    with DeferredInterrupt(swallow=True) as guard:
        check = InterruptCheck(guard)              # FMUs running: Ctrl-C stops at the next point
        _LOG.debug(f"co-simulating {scenario.name} ({master.mode} step) with the FMUs in {fmu_dir}")
        try:
            summary, result = run_streamed(scenario, fmus, path, master, progress=progress, observers=[check])
        except Interrupted as exc:
            raise Interrupted(exc.time, out, signum=exc.signum) from None
    if guard.requested:
        raise Interrupted(check.t, out, signum=guard.signum)
    return summary, result


def _write_figures_and_report(path: Path, out: Path) -> None:
    """figures/ and report.html in ``path``, each announced (INFO) as it starts: they take
    seconds for a short run and minutes for a long one, with nothing else said meanwhile."""
    import gsfmu.report.figures as report
    from gsfmu.report.html import write_report
    from gsfmu.results.files import results_path
    _LOG.info(f"writing the figures into {out / 'figures'}")
    report.figures(results_path(path), path / "figures")
    _LOG.info(f"writing {out / 'report.html'}")
    write_report(path, folder=out)
