"""A run's row (its figures of merit, status, failed criteria and warnings, from :mod:`gsfmu.results.metrics`), and the campaign's aggregates and files (runs.csv, campaign.json)."""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from gsfmu.campaign.figures import figures
from gsfmu.campaign.spec import _GROUPS, CAUSES, ERROR_CAUSES, TRAJECTORY_POINTS, Campaign, Failure
from gsfmu.conventions import INPUT_NAMES
from gsfmu.formats import plain
from gsfmu.model.params import InputLimits
from gsfmu.results.metrics import Merit, positions, segment_end_times, tracking
from gsfmu.results.saturation import commands_at_limits

SUMMARY_KEYS = ("status", "reason", "t_reached_s", "max_position_error_m", "max_position_error_time_s",
                "rms_position_error_m", "end_error_max_m", "final_position_error_m", "max_saturation_s",
                "saturated_input", "accepted_steps", "rejected_steps", "plant_dostep_calls", "cause", "warning")
TIMING_KEYS = ("run_wall_s", "task_wall_s", "task_cpu_s", "worker_pid")

def _blank_summary(n_seg: int) -> dict:
    """Every figure of merit of a run (SUMMARY_KEYS and the per-segment end errors), unset."""
    return {**{k: None for k in SUMMARY_KEYS}, **{f"end_error_seg{k}_m": None for k in range(n_seg)}}



def _limit_text(name: str, a) -> str:
    """'n at its upper limit (2500 rpm) for 36.4 s from t = 41.2 s'."""
    value = f"{math.degrees(a.limit):g} deg" if name != "n" else f"{a.limit:g} rpm"
    return f"{name} at its {a.side} limit ({value}) for {a.duration:.3g} s from t = {a.start:.1f} s"


def summarize(scenario, result, failure: Failure = Failure(), error: Exception | None = None) -> dict:
    """The row of a run's figures of merit, no files.

    Parameters
    ----------
    scenario : Scenario
        The run's scenario (its segments give the end-of-segment errors).
    result : RunResult or None
        What :func:`gsfmu.cosim.run.run` returned; None for a run that could not start.
    failure : Failure
        The campaign's failure criteria.
    error : Exception, optional
        Why a run could not start (``result`` None); a run's own failure is ``result.error``.

    Returns
    -------
    dict
        :mod:`gsfmu.results.metrics`'s definitions (|p - p_R|, and its figures of merit as
        :class:`~gsfmu.results.metrics.Merit` gathers them: peak, end-of-segment errors at the
        segment ends' communication points, time RMS) plus the actuator saturation, the status, the
        failed criteria (``cause``: codes of :data:`CAUSES`; ``reason``: what, where and
        when) and the warning (every command that reached a limit, its longest time there).
    """
    rec, stats = (result.recorder, result.stats) if result is not None else (None, None)
    error = result.error if result is not None else error
    n_seg = len(scenario.segments)
    out = _blank_summary(n_seg)
    reasons, causes = [], []

    def fail(cause, reason):
        causes.append(cause)
        reasons.append(reason)
    if error is not None:
        from gsfmu.master.slave import CosimError
        if isinstance(error, CosimError):
            fail("fmu_error", f"fmu error: {error}")
        else:
            fail("run_error", f"run error: {type(error).__name__}: {error}")
    traj = None
    if rec is not None and rec.t:
        t, col, err = tracking(rec)
        p, pr = positions(col)
        out["t_reached_s"] = float(t[-1])
        row_finite = np.isfinite(rec.array()).all(1)
        finite = bool(row_finite.all())
        if not finite:
            fail("non_finite", f"diverged: non-finite values from t = {float(t[np.argmin(row_finite)]):.3f} s")
        merit = Merit(segment_end_times(scenario))
        merit.add(t, err)
        m = merit.to_dict()
        out["max_position_error_m"], out["max_position_error_time_s"] = m["max_error"], m["max_error_time"]
        out["rms_position_error_m"] = m["rms"]
        out["final_position_error_m"] = m["final_error"]
        if finite and m["max_error"] > failure.max_position_error:
            fail("max_position_error", f"lost track: |p - p_R| = {m['max_error']:.3g} m at t = "
                 f"{m['max_error_time']:.1f} s > failure.max_position_error_m = {failure.max_position_error:g} m")
        seg_errors = []
        for k, (t_end, end) in enumerate(zip(segment_end_times(scenario), m["ends"])):
            if end is not None:
                out[f"end_error_seg{k}_m"] = end[0]
                seg_errors.append((end[0], k, t_end))
        out["end_error_max_m"] = max(seg_errors)[0] if len(seg_errors) == n_seg else None
        above = [e for e in seg_errors if e[0] > failure.end_error]
        if finite and above:
            e, k, t_end = max(above)
            fail("end_error", f"not back on the path: |p - p_R| = {e:.3g} m at the end of segment {k} "
                 f"(t = {t_end:g} s) > failure.end_error_m = {failure.end_error:g} m"
                 + (f" ({len(above)} segment ends above it)" if len(above) > 1 else ""))
        at = commands_at_limits(t, {n: col[f"controller.cmd.{n}"] for n in INPUT_NAMES}, InputLimits())
        worst = sorted((max(runs, key=lambda a: a.duration) for runs in at.values() if runs),
                       key=lambda a: -a.duration)
        out["max_saturation_s"] = worst[0].duration if worst else 0.0
        out["saturated_input"] = worst[0].command if worst else None
        out["warning"] = "; ".join(_limit_text(a.command, a) for a in worst)
        if failure.max_saturation is not None and worst and worst[0].duration > failure.max_saturation:
            fail("saturation", f"saturated: {_limit_text(worst[0].command, worst[0])} > "
                 f"failure.max_saturation_s = {failure.max_saturation:g} s")
        tg = np.linspace(t[0], t[-1], TRAJECTORY_POINTS) if t[-1] > t[0] else t[:1]
        traj = {"t": tg.tolist()}
        for k, axis in enumerate("xyz"):
            traj[f"p.{axis}"] = np.interp(tg, t, p[:, k]).tolist()
            traj[f"ref.{axis}"] = np.interp(tg, t, pr[:, k]).tolist()
    elif error is None:
        fail("run_error", "run error: nothing recorded")
    if stats:
        out["accepted_steps"], out["rejected_steps"] = stats["accepted"], stats["rejected"]
        out["plant_dostep_calls"] = stats["dostep_calls"].get("plant")
    out["status"] = "failed" if reasons else "ok"
    out["reason"] = "; ".join(reasons)
    out["cause"] = "; ".join(causes)
    out["trajectory"] = traj
    return out

def _columns(campaign: Campaign) -> list[str]:
    n_seg = len(campaign.scenario.segments)
    first = ["status", "cause", "reason", "warning"]
    figures = [k for k in SUMMARY_KEYS if k not in first]
    return (["index"] + campaign.varied + first + figures[:5] + [f"end_error_seg{k}_m" for k in range(n_seg)]
            + figures[5:] + list(TIMING_KEYS))


def _stats(values) -> dict | None:
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not len(x):
        return None
    q = np.percentile(x, [50, 90, 95, 99])
    return {"n": int(len(x)), "min": float(x.min()), "mean": float(x.mean()), "p50": float(q[0]),
            "p90": float(q[1]), "p95": float(q[2]), "p99": float(q[3]), "max": float(x.max())}


def aggregate(campaign: Campaign, rows: list[dict], engine: dict | None = None) -> dict:
    """campaign.json: percentiles of the max and end-of-segment errors and of the longest
    saturation over the runs that reached the stop time, the failures with causes and
    reasons (their count per cause, and ``run_errors``: the runs that could not be carried
    out, a cause in :data:`gsfmu.campaign.spec.ERROR_CAUSES`), the runs with a warning, the
    worst runs.

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    rows : list of dict
        The runs' rows.
    engine : dict, optional
        As from :func:`gsfmu.campaign.engine.execute`.

    Returns
    -------
    dict
        JSON-safe; errors in m, times in s.
    """
    n_seg = len(campaign.scenario.segments)
    done = [r for r in rows if r["t_reached_s"] is not None
            and abs(r["t_reached_s"] - campaign.scenario.stop_time) < 1e-9 * max(1.0, campaign.scenario.stop_time)]
    failed = [r for r in rows if r["status"] != "ok"]
    worst = sorted((r for r in rows if r["max_position_error_m"] is not None),
                   key=lambda r: -r["max_position_error_m"])[:5]
    out = {
        "campaign": campaign.name, "description": campaign.description, "source": campaign.source,
        "scenario": str(campaign.scenario_path), "stop_time_s": campaign.scenario.stop_time,
        "master": dataclasses.asdict(campaign.master), "seed": campaign.seed, "samples": campaign.samples,
        "grid": {k: list(v) for k, v in campaign.grid.items()},
        "random": {k: {v.kind: [v.a, v.b]} for k, v in campaign.random.items()},
        "failure_criteria": dataclasses.asdict(campaign.failure),
        "runs": len(rows), "ok": len(rows) - len(failed), "failed": len(failed), "completed": len(done),
        "failures": [{"index": r["index"], "cause": r.get("cause") or "", "reason": r["reason"]} for r in failed],
        "failures_by_cause": {c: sum(c in (r.get("cause") or "").split("; ") for r in failed) for c in CAUSES
                              if any(c in (r.get("cause") or "").split("; ") for r in failed)},
        "causes": CAUSES,
        "run_errors": sum(bool(set(ERROR_CAUSES) & set((r.get("cause") or "").split("; "))) for r in failed),
        "warnings": sum(bool(r.get("warning")) for r in rows),
        "quantities": {q: _GROUPS[q.split(".", 1)[0]][q.split(".", 1)[1]].unit for q in campaign.varied},
        "errors_over_completed_runs": {
            "max_position_error_m": _stats(r["max_position_error_m"] for r in done),
            "rms_position_error_m": _stats(r["rms_position_error_m"] for r in done),
            "end_error_max_m": _stats(r["end_error_max_m"] for r in done),
            "end_error_by_segment_m": [_stats(r[f"end_error_seg{k}_m"] for r in done) for k in range(n_seg)],
            "max_saturation_s": _stats(r["max_saturation_s"] for r in done),
        },
        "worst_runs": [{"index": r["index"], "max_position_error_m": r["max_position_error_m"],
                        "status": r["status"], "inputs": {k: r.get(k) for k in campaign.varied}} for r in worst],
    }
    walls = [r["run_wall_s"] for r in rows if r.get("run_wall_s") is not None]
    if engine:
        out["engine"] = dict(engine)
        if engine.get("wall_s"):
            out["engine"]["runs_per_minute"] = 60.0 * len(rows) / engine["wall_s"]
    out["mean_run_wall_s"] = float(np.mean(walls)) if walls else None
    return out


def write_results(out: Path, campaign: Campaign, rows: list[dict], engine: dict | None = None) -> dict:
    """runs.csv, campaign.json and figures/ in ``out``; returns the aggregates.

    Parameters
    ----------
    out : str or path-like
        Output folder (created).
    campaign : Campaign
        The campaign.
    rows : list of dict
        The runs' rows.
    engine : dict, optional
        As from :func:`gsfmu.campaign.engine.execute`.

    Returns
    -------
    dict
        The aggregates (:func:`aggregate`) with the figures' paths.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = _columns(campaign)
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([plain(r.get(c)) for c in cols])
    agg = aggregate(campaign, rows, engine)
    agg["figures"] = [str(p.relative_to(out)) for p in figures(out / "figures", campaign, rows)]
    (out / "campaign.json").write_text(json.dumps(agg, indent=2) + "\n")
    return agg
