"""The artifacts a run needs, made when missing or stale: the gain table and the three FMUs.

:func:`ensure_artifacts` is the library function (it raises :class:`ArtifactError` or the
scenario's :class:`gsfmu.scenario.scenario.ScenarioError`); it designs with
:func:`gsfmu.control.design.design_table` and builds with :func:`gsfmu.fmu.build.build.build_all`,
and says what it does through ``log`` or, by default, the ``logging`` module (logger
``gsfmu.cosim.artifacts``: INFO what is being done, DEBUG which files are used).
:func:`gsfmu.cosim.scenario_run.run_scenario`, ``gsfmu export`` and ``gsfmu campaign`` call it.

Staleness: the automatic gain table (``FMU_DIR/gain_table.json``) is stale when missing or
older than a core module that shapes it; it is then the shipped reference table of the
default design (:mod:`gsfmu.control.reference_tables`: the same on every machine), designed only
when no reference matches; an FMU is stale when missing or older than any
source file of the package or than that gain table.  With the scenario's gain table "auto",
fresh FMUs carry their own table (``resources/gain_table.json``), which is then used as it is.
A scenario with ``controller.feedback = "output"`` and the gain table "auto" runs with the
observer-based output-feedback table made from that table
(``FMU_DIR/gain_table_output_feedback.json``, :func:`gsfmu.control.dynamic_design.observer_table`,
remade when older than it or than the core).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import shutil
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from gsfmu.errors import GsfmuError

CORE = ("model/vehicle.py", "model/params.py", "model/trim.py", "model/linearize.py", "control/plant.py",
        "control/synthesis.py", "control/design.py", "control/analysis.py")


_LOG = logging.getLogger(__name__)


class ArtifactError(GsfmuError):
    """The gain table could not be designed or the FMUs not built."""


def _log(message: str, level: int = 0) -> None:
    """The default ``log`` of :func:`ensure_artifacts`: level 0 as INFO, 1 as DEBUG."""
    _LOG.log(logging.INFO if level <= 0 else logging.DEBUG, message)


@dataclass
class Artifacts:
    """What :func:`ensure_artifacts` returns."""
    table: object                # GainTable the run uses
    fmus: dict                   # model name -> FMU path
    table_file: Path | None      # the file the FMUs were (or would be) built with, None if embedded only
    scenario: object = None      # the scenario to run: with "auto" and actuators, pointed at their table


def stale(target: Path, sources) -> bool:
    """True if ``target`` is missing or older than any of ``sources``.

    Parameters
    ----------
    target : Path
        The derived file.
    sources : iterable of Path
        The files it is made from.

    Returns
    -------
    bool
    """
    return not target.exists() or any(p.stat().st_mtime > target.stat().st_mtime for p in sources)


def package_files(*names) -> list[Path]:
    """Source files of the gsfmu package: ``names`` (relative to the package), or all of
    its .py and .c files.

    Parameters
    ----------
    *names : str
        File names inside the package.

    Returns
    -------
    list of Path
    """
    here = Path(__file__).resolve().parents[1]
    if not names:
        return [p for p in here.rglob("*") if p.suffix in (".py", ".c")]
    return [here / n for n in names]


def embedded_gain_table(controller_fmu) -> bytes | None:
    """The gain table a controller FMU carries (``resources/gain_table.json``), or None when
    the file is not such an FMU.

    Parameters
    ----------
    controller_fmu : str or path-like
        A GainScheduledController.fmu.

    Returns
    -------
    bytes or None
        The table's JSON.
    """
    from gsfmu.fmu.controller import EMBEDDED_TABLE
    try:
        with zipfile.ZipFile(controller_fmu) as z:
            return z.read(f"resources/{EMBEDDED_TABLE}")
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def load_table_file(path):
    """A gain-table file loaded, or the reason it cannot be.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    table : GainTable or None
    problem : str or None
    """
    from gsfmu.scenario.envelope import read_gain_table
    return read_gain_table(path)


def default_reference() -> Path | None:
    """The shipped reference table of the default design (the default grid and DesignSpec(),
    the NPS AUV without actuators), or None if none matches it (gsfmu.control.reference_tables).

    Returns
    -------
    Path or None
    """
    from gsfmu.control.design import DEFAULT_GRID
    return _grid_reference(DEFAULT_GRID)


def _grid_reference(grid: str, servos=None) -> Path | None:
    """The shipped reference table of the named grid (gsfmu.control.design.GRIDS) designed with
    DesignSpec() for ``servos`` (None: no actuator dynamics), or None."""
    from gsfmu.control.design import GRIDS
    from gsfmu.control.reference_tables import reference_for
    from gsfmu.control.spec import DesignSpec
    speeds, yaw_rates, gammas = GRIDS[grid]
    return reference_for(speeds, [math.radians(v) for v in yaw_rates], [math.radians(v) for v in gammas],
                         DesignSpec().to_dict(), None if servos is None else servos.to_dict())


def _design_grid(out: Path, grid: str, log, servos=None) -> None:
    """Design the named grid of :data:`gsfmu.control.design.GRIDS` with DesignSpec() for
    ``servos`` (None: no actuator dynamics) in up to two processes, saying how far it got
    through ``log``, and save the table to ``out``."""
    from gsfmu.control.design import GRIDS, design_table
    from gsfmu.control.spec import DesignSpec
    from gsfmu.control.synthesis import SynthesisError
    from gsfmu.model.trim import TrimError
    speeds, yaw_rates, gammas = GRIDS[grid]
    workers = min(os.cpu_count() or 1, 2)
    n = len(speeds) * len(yaw_rates) * len(gammas)
    log(f"designing {n} operating points ({len(speeds)} speeds x {len(yaw_rates)} yaw rates x "
        f"{len(gammas)} gammas) with {workers} worker(s)", 0)
    t0 = time.perf_counter()

    def progress(i, total, eta, rec):
        log(f"{i}/{total}: V={eta.speed:g} m/s, yaw rate={math.degrees(eta.yaw_rate):g} deg/s, "
            f"gamma={math.degrees(eta.gamma):g} deg ({time.perf_counter() - t0:.1f} s)", 0)

    try:
        table = design_table([float(v) for v in speeds], [math.radians(v) for v in yaw_rates],
                             [math.radians(v) for v in gammas], DesignSpec(), progress=progress,
                             workers=workers, servos=servos)
    except (SynthesisError, TrimError) as exc:
        raise ArtifactError(f"design failed: {exc}; no gain table written") from None
    table.save(out)
    log(f"wrote {out} ({n} points, {table.meta['design_time_s']:.1f} s)", 0)


ACTUATOR_TABLE = "gain_table_actuators.json"   # the automatic table for a plant with actuators, in FMU_DIR
OUTPUT_TABLE = "gain_table_output_feedback.json"   # the automatic output-feedback table, in FMU_DIR


def _reference_or_design(out: Path, reference: Path | None, design: Callable[[], None], log, why: str) -> None:
    """Write the gain table ``out``: a copy of the shipped ``reference`` if there is one, else
    what ``design()`` makes; ``log`` says which and ``why``."""
    if reference is not None:
        log(f"using the reference gain table {reference.name} shipped with gsfmu {why}; `gsfmu design -o "
            f"{out}` designs one afresh", 0)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(reference, out)
    else:
        log(f"designing the gain table {why}", 0)
        design()


def _paper_grid_reference(servos) -> Path | None:
    """The shipped reference table of the paper's grid designed for ``servos``, or None."""
    return _grid_reference("paper", servos)


def _actuator_table(scenario, fmu_dir: Path, design, log, use_reference: bool = True):
    """The scenario with ``controller.gain_table`` pointed at the automatic table designed
    for its actuators (``FMU_DIR/gain_table_actuators.json``, designed when missing, older
    than the core or made for other actuators), and that table."""
    from gsfmu.control.schedule import GainTable, plant_mismatch
    out = fmu_dir / ACTUATOR_TABLE
    table, problem = load_table_file(out)
    if table is not None and plant_mismatch(table.actuators, scenario.actuators):
        problem = "designed for other actuators"
    if table is None or problem or stale(out, package_files(*CORE, "model/actuators.py")):
        _reference_or_design(out, _paper_grid_reference(scenario.actuators) if use_reference else None,
                             lambda: design(out, scenario), log,
                             f"for the plant's actuators ({out}: {problem or 'older than the core'})")
        table = GainTable.load(out)
    log(f"using the gain table {out}", 1)
    controller = dataclasses.replace(scenario.controller, gain_table=out.resolve())
    return dataclasses.replace(scenario, controller=controller), table


def _output_table(scenario, fmu_dir: Path, state_table, state_file: Path | None, log):
    """The scenario with ``controller.gain_table`` pointed at the automatic output-feedback
    table (``FMU_DIR/gain_table_output_feedback.json``, made from ``state_table`` when missing,
    older than ``state_file`` or than the core), and that table."""
    from gsfmu.control.dynamic_controller import ControllerTable
    from gsfmu.control.dynamic_design import observer_table
    out = fmu_dir / OUTPUT_TABLE
    sources = (package_files(*CORE, "control/dynamic_controller.py", "control/dynamic_design.py")
               + ([state_file] if state_file else []))
    table, problem = load_table_file(out) if out.exists() else (None, "missing")
    if table is None or stale(out, sources):
        log(f"designing the output-feedback table {out} from the state-feedback table "
            f"({problem or 'older than its sources'})", 0)
        try:
            observer_table(state_table).save(out)
        except (ValueError, OSError) as exc:
            raise ArtifactError(f"cannot make the output-feedback table {out}: {exc}") from None
    log(f"using the gain table {out}", 1)
    controller = dataclasses.replace(scenario.controller, gain_table=out.resolve())
    return dataclasses.replace(scenario, controller=controller), ControllerTable.load(out)


def _build(fmu_dir: Path, table_file: Path, log=_log) -> None:
    from gsfmu.fmu.build.build import build_all
    try:
        fmus = build_all(fmu_dir, table_file)
    except Exception as exc:       # compiler, pythonfmu, runtime bundle: say which, do not crash
        raise ArtifactError(f"build failed: {type(exc).__name__}: {exc}") from None
    for f in fmus:
        log(f"wrote {f}", 0)


def ensure_artifacts(scenario, fmu_dir, *, design: Callable[[Path], None] | None = None,
                     build: Callable[[Path, Path], None] | None = None,
                     log: Callable[[str, int], None] | None = None,
                     design_actuators: Callable[[Path, object], None] | None = None,
                     use_reference: bool = True, check: Callable[[object, object], None] | None = None) -> Artifacts:
    """The gain table and FMUs for ``scenario``, designed and built where missing or stale.

    A scenario with ``[plant.actuators]`` and the gain table "auto" runs with the table
    designed for those actuators (``FMU_DIR/gain_table_actuators.json``, made by
    ``design_actuators``); the FMUs are the usual ones (the controller reads that table
    from its ``gain_table`` parameter), and :attr:`Artifacts.scenario` names it.  A named
    table must have been designed for the scenario's plant (ScenarioError otherwise).

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``controller.gain_table``, or "auto").
    fmu_dir : str or path-like
        Where the FMUs and the automatic gain table live.
    design : callable, optional
        ``design(out)`` writes the automatic gain table to ``out`` or raises (default: the
        default grid, gsfmu.control.design.DEFAULT_GRID, with :func:`gsfmu.control.design.design_table`).
    build : callable, optional
        ``build(fmu_dir, table_file)`` builds the three FMUs or raises (default:
        :func:`gsfmu.fmu.build.build.build_all`).
    log : callable, optional
        ``log(message, level)``: what is being done (level 0) and which files are used (1)
        (default: the ``logging`` module, logger ``gsfmu.cosim.artifacts``, INFO and DEBUG).
    design_actuators : callable, optional
        ``design_actuators(out, scenario)`` writes the table for the scenario's actuators to
        ``out`` or raises (default: the paper's grid, GRIDS["paper"], with the scenario's actuators).
    use_reference : bool
        Where the automatic table (or an actuator plant's) is missing or stale, take the
        shipped reference table designed from the same inputs (:func:`default_reference`,
        gsfmu.control.reference_tables) instead of calling ``design`` (``design_actuators``), when
        there is one.
    check : callable, optional
        ``check(scenario, table)`` with the table the run will use, as soon as it is known
        (after the envelope check, before any FMU is built; a design, where no reference
        table matches, comes first): raises to stop, e.g. on a step the table's h_max refuses.

    Returns
    -------
    Artifacts

    Raises
    ------
    ScenarioError
        The scenario's gain table cannot be read, or a segment lies outside its envelope.
    ArtifactError
        Designing or building failed.
    """
    from gsfmu.control.design import DEFAULT_GRID
    from gsfmu.cosim.wiring import MODELS
    from gsfmu.scenario.envelope import check_envelope, load_gain_table
    log = log or _log
    design = design or (lambda out: _design_grid(out, DEFAULT_GRID, log))
    design_actuators = design_actuators or (lambda out, sc: _design_grid(out, "paper", log, sc.actuators))
    build = build or (lambda d, table_file: _build(d, table_file, log))
    if scenario.controller.feedback == "output" and scenario.actuators is not None:
        from gsfmu.scenario.scenario import ScenarioError
        raise ScenarioError(f"{scenario.source}: controller.feedback = 'output' is designed for the plant without "
                            "actuator dynamics: remove [plant.actuators] or use feedback = 'state'",
                            scenario.source, "controller.feedback")
    table = load_gain_table(scenario)
    fmu_dir = Path(fmu_dir)
    run_table = None
    if scenario.actuators is not None and table is None:
        scenario, run_table = _actuator_table(scenario, fmu_dir, design_actuators, log, use_reference)
    elif table is not None:
        from gsfmu.control.schedule import plant_mismatch
        problem = plant_mismatch(table.actuators, scenario.actuators)
        if problem:
            from gsfmu.scenario.scenario import ScenarioError
            raise ScenarioError(f"{scenario.source}: controller.gain_table = {scenario.gain_table}: {problem}",
                                scenario.source, "controller.gain_table")
    auto_table = fmu_dir / "gain_table.json"
    fmus = {n: fmu_dir / f"{n}.fmu" for n in MODELS.values()}
    embedded = None
    if table is None:
        table, embedded = _auto_table(auto_table, fmus[MODELS["controller"]], design, log, use_reference)
        if scenario.controller.feedback == "output":
            scenario, run_table = _output_table(scenario, fmu_dir, table,
                                                auto_table if auto_table.exists() else None, log)
    check_envelope(scenario, table)
    if run_table is not None:
        check_envelope(scenario, run_table)
    if check is not None:
        check(scenario, run_table if run_table is not None else table)
    table_file = auto_table if auto_table.exists() or embedded is not None else Path(scenario.gain_table)
    sources = package_files() + ([auto_table] if auto_table.exists() else [])
    if any(stale(f, sources) for f in fmus.values()):
        if embedded is not None and not auto_table.exists():
            auto_table.write_bytes(embedded)      # rebuild the others with the table the controller has
        log(f"building the FMUs into {fmu_dir}", 0)
        build(fmu_dir, table_file)
    return Artifacts(run_table if run_table is not None else table, fmus, table_file, scenario)


def _auto_table(auto_table: Path, ctl_fmu: Path, design, log, use_reference: bool):
    """The automatic gain table: the one a fresh controller FMU carries (and its JSON), else
    ``auto_table`` (the shipped reference or ``design()``'s where missing or stale, and None)."""
    from gsfmu.control.schedule import GainTable
    embedded = None
    if not stale(ctl_fmu, package_files()) and \
            (not auto_table.exists() or auto_table.stat().st_mtime <= ctl_fmu.stat().st_mtime):
        embedded = embedded_gain_table(ctl_fmu)
    if embedded is not None:
        log(f"using the gain table embedded in {ctl_fmu}", 1)
        return GainTable.from_dict(json.loads(embedded)), embedded
    if stale(auto_table, package_files(*CORE)):
        _reference_or_design(auto_table, default_reference() if use_reference else None,
                             lambda: design(auto_table), log, f"({auto_table} is missing or older than the core)")
    log(f"using the gain table {auto_table}", 1)
    return GainTable.load(auto_table), None
