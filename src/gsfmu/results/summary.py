"""A co-simulation run's ``summary.json`` (its figures of merit, :class:`gsfmu.results.metrics.Merit`,
and the description of the run a report shows) and its files: results.csv (or results.f64),
summary.json and steps.csv, written by :class:`gsfmu.results.files.ResultsWriter` for a run
held in memory (:func:`write_results`) or as it runs (:func:`run_streamed`)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.cosim.run import RunResult, run
from gsfmu.cosim.wiring import RECORDED, parameters
from gsfmu.results.files import BINARY, ResultsWriter, StreamingRecorder
from gsfmu.results.metrics import Merit, command_columns, segment_end_times, tracking
from gsfmu.results.names import with_units


def _failure(error) -> dict | None:
    """Where and why a run stopped: time, FMU, FMI function, status and the FMU's message."""
    from gsfmu.master.slave import STATUS, CosimError
    if error is None:
        return None
    if isinstance(error, CosimError):
        return {"time": error.time, "fmu": error.fmu, "function": error.function,
                "status": STATUS.get(error.status, str(error.status)), "detail": error.detail}
    return {"time": None, "fmu": None, "function": None, "status": type(error).__name__, "detail": str(error)}


def summarize(result: RunResult) -> dict:
    """The figures of merit of a run (the ``summary.json`` of :func:`write_results`), no files,
    with what a report needs to show the run: the segments (Table I) and their targets,
    the FMU parameters set (``overrides`` as given to :func:`gsfmu.cosim.run.run`), the
    actuator limits, what the run was made from (``provenance``: the gsfmu version, the
    scenario file, the gain table and the FMUs' GUIDs, :mod:`gsfmu.results.provenance`) and,
    for a run that stopped, where and why.  End-of-segment values are
    taken at the communication point on the segment end (the master lands on every switch
    time); None where the run did not get there.

    Parameters
    ----------
    result : RunResult
        A finished or stopped run.

    Returns
    -------
    dict
        JSON-safe; every quantity's key ends in its unit, the scenario file's (``stop_time_s``,
        ``yaw_rate_deg_s``, ``max_position_error_m``; the master settings under their
        ``[master]`` keys; commands ``delta_d_rad`` ... ``n_rpm``), except ``fmu_parameters``,
        which are the FMUs' own variables (SI, as in their modelDescription.xml).
    """
    t, col, err = tracking(result.recorder)
    merit = Merit(segment_end_times(result.scenario))
    merit.add(t, err, command_columns(col))
    return summary_dict(result, merit.to_dict())


def summary_dict(result: RunResult, merit: dict) -> dict:
    """:func:`summarize`'s dict from the figures of merit ``merit``, however they were
    gathered (:class:`gsfmu.results.metrics.Merit`: from the recorder's arrays, or streamed
    by :class:`gsfmu.results.files.ResultsWriter`).

    Parameters
    ----------
    result : RunResult
        The run (its recorder is not read).
    merit : dict
        ``t_reached`` (s), ``max_error`` (m), ``max_error_time`` (s), ``rms`` (m) and ``ends``:
        per segment end (|p - p_R| in m, {input: command}) or None where the run did not get there.

    Returns
    -------
    dict
        As :func:`summarize`.
    """
    from gsfmu.model.params import InputLimits
    scenario, setup, stats, master, error = result.scenario, result.setup, result.stats, result.master, result.error
    segs = []
    for k, (t_end, end, tr, seg) in enumerate(zip(segment_end_times(scenario), merit["ends"], setup.trims, setup.segments)):
        segs.append({"t_start_s": seg.t_start, "t_end_s": t_end, "speed_m_s": seg.eta.speed,
                     "yaw_rate_deg_s": math.degrees(seg.eta.yaw_rate), "gamma_deg": math.degrees(seg.eta.gamma),
                     "course_offset_deg": math.degrees(seg.course_offset),
                     "position_error_end_m": end[0] if end is not None else None,
                     "end_error_target_m": scenario.end_error_target(k),
                     "commands_end": with_units(end[1]) if end is not None else None,
                     "trim_commands": with_units(dict(zip(INPUT_NAMES, map(float, tr.inputs))))})
    params = parameters(setup, master)
    for name, values in result.overrides.items():
        params[name].update(values)
    limits = InputLimits()
    current = scenario.current
    return {
        "scenario": scenario.name, "description": scenario.description, "source": scenario.source,
        "stop_time_s": scenario.stop_time, "segments": segs,
        "completed": error is None, "error": None if error is None else str(error),
        "failure": _failure(error), "t_reached_s": merit["t_reached"],
        "max_position_error_m": merit["max_error"],
        "max_position_error_time_s": merit["max_error_time"],
        "rms_position_error_m": merit["rms"],
        "steps": {"accepted": stats["accepted"], "rejected": stats["rejected"], "dostep_calls": stats["dostep_calls"],
                  "h_min_s": stats["h_min"], "h_mean_s": stats["h_mean"], "h_max_s": stats["h_max"]},
        "wall_time_s": stats["wall_time_s"], "realtime_factor": stats["realtime_factor"],
        "master": master.as_toml(),
        "initial": {"position_m": scenario.initial.position,
                    "heading_deg": None if scenario.initial.heading is None else math.degrees(scenario.initial.heading),
                    "speed_m_s": scenario.initial.speed},
        "reference": {"position_m": scenario.reference_start.position,
                      "course_deg": math.degrees(scenario.reference_start.course),
                      "transition_s": scenario.reference_start.transition},
        "current": {"speed_m_s": current.speed, "direction_deg": math.degrees(current.direction),
                    "w_body_m_s": current.w},
        "fmu_parameters": params,
        "input_limits": with_units({n: [lo, hi] for n, lo, hi in zip(INPUT_NAMES, limits.lower, limits.upper)}),
        "provenance": result.provenance,
    }


def write_results(out: Path, result: RunResult) -> dict:
    """results.csv, summary.json (:func:`summarize`) and steps.csv (the master's steps: start
    time, size and whether it was accepted, in time order) in ``out``, written by the
    :class:`gsfmu.results.files.ResultsWriter` a streamed run writes them with, the whole run
    as one chunk; the figures and the HTML report are :mod:`gsfmu.report.figures`'s and
    :mod:`gsfmu.report.html`'s.

    Parameters
    ----------
    out : str or path-like
        Output folder (created).
    result : RunResult
        The run.

    Returns
    -------
    dict
        The summary written.
    """
    out = Path(out)
    rec = result.recorder
    writer = ResultsWriter(out, rec.variables, "csv", 0.0, segment_end_times(result.scenario))
    if rec.t:
        writer(np.array(rec.t, float), rec.array())
    writer.close(result.stats)
    summary = summary_dict(result, writer.merit())
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def run_streamed(scenario, fmus: dict, out_dir, master=None, progress: bool = True, overrides=None,
                 fmt: str | None = None, interval: float | None = None, chunk: int = 4096,
                 observers=()):
    """Co-simulate ``scenario`` writing its results as they come (memory independent of the
    run length): results.csv or results.f64, summary.json and steps.csv in ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    fmus : dict
        Model name -> FMU path, as :func:`gsfmu.cosim.run.run` takes.
    out_dir : str or path-like
        The results folder (created).
    master : MasterSettings, optional
        Default: the scenario's.
    progress : bool
        Show progress on stderr.
    overrides : dict, optional
        Extra FMU parameters per slave, as :func:`gsfmu.cosim.run.run` takes.
    fmt : str, optional
        "csv" or "binary"; default the scenario's ``[output] format``.
    interval : float, optional
        Output interval, s; default the scenario's ``[output] interval_s``.
    chunk : int
        Rows handed to the writer at a time.
    observers : sequence, optional
        Further observers of the execution (e.g. the command line's interrupt check).

    Returns
    -------
    summary : dict
        What summary.json holds (:func:`summary_dict`, with ``results_file`` and
        ``output_interval_s``).
    result : RunResult
        The run; its recorder holds only the last rows (the others are in the results file).
    """
    out = Path(out_dir)
    fmt = fmt or scenario.output.format
    interval = scenario.output.interval if interval is None else interval
    writer = ResultsWriter(out, RECORDED, fmt, interval, segment_end_times(scenario))
    rec = StreamingRecorder(RECORDED, writer, chunk=chunk)
    result = run(scenario, fmus, master, progress=progress, overrides=overrides, recorder=rec,
                 observers=observers, keep_steps=False)
    writer.close(result.stats)
    summary = summary_dict(result, writer.merit())
    summary["results_file"] = "results.csv" if fmt == "csv" else BINARY
    summary["output_interval_s"] = interval
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary, result
