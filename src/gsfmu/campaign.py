"""Robustness campaigns: many co-simulations of one scenario, in parallel on Dask distributed.

A campaign file (TOML) names a base scenario and the quantities it varies, on a grid
and/or as seeded random samples; every run is the base scenario's co-simulation (the
three FMUs, the fmpy master of :mod:`gsfmu.cosim`) with plant parameter overrides.  The
controller keeps its nominal design: perturbations reach the plant FMU only (its
``perturbation`` parameter), which is the point of a robustness study.

Schema (units in the key names, like scenario files; key paths in messages are written
as here)::

    ======================  =======  =====  ===========  ==========================================
    key                     type     unit   default      allowed
    ======================  =======  =====  ===========  ==========================================
    name                    string   -      file stem    letters, digits, ``_ . -``; <= 64 chars
    description             string   -      ""           any
    scenario                string   -      required     path of the base scenario file, relative to
                                                         the campaign file
    stop_time_s             number   s      scenario's   > 0; a shorter (or longer) run: the segments
                                                         starting at or after it are dropped
    seed                    integer  -      0            >= 0; numpy ``default_rng(seed)``
    samples                 integer  -      0            0 .. 100000 random draws per grid point;
                                                         >= 1 when [random] is not empty
    [master]                table    -      scenario's   overrides of the scenario's [master] keys
                                                         (mode, step_s, rtol, atol_m, atol_rad,
                                                         min_step_s, max_step_s), same rules
    [grid]                  table    -      {}           QUANTITY = [values, ...] (1 .. 10000 values):
                                                         the full factorial product, the key written
                                                         last varying fastest
    [random]                table    -      {}           QUANTITY = {uniform = [low, high]} or
                                                         {normal = [mean, std]} (std >= 0); drawn
                                                         for every run, quantity by quantity in the
                                                         order written (reordering changes draws)
    [failure]               table    -      {}           when a run counts as failed (criteria
                                                         tied to the vehicle of gsfmu.params: its
                                                         body length L = 5.3 m)
    failure.max_position_error_m   number  m  L = 5.3    > 0; lost track: |p - p_R| above it at any
                                                         time (a non-finite value always fails)
    failure.end_error_m            number  m  L/10       > 0; not back on the path: |p - p_R| at a
                                                         segment's end above it
    failure.max_saturation_s       number  s  (unset)    > 0; also fail a run whose command stays
                                                         at its actuator limit (gsfmu.params.
                                                         InputLimits) longer than this without
                                                         interruption; unset: saturation is a
                                                         warning only (column ``warning``)
    ======================  =======  =====  ===========  ==========================================

QUANTITY (a quantity may be in [grid] or in [random], not both; TOML dotted keys, e.g.
``current.direction_deg = [0, 90]`` or ``plant.Zds = {uniform = [0.9, 1.1]}``)::

    current.speed_m_s         m/s  horizontal current speed, >= 0 (replaces the scenario's)
    current.direction_deg     deg  NED direction the current flows to (replaces the scenario's)
    current.w_body_m_s        m/s  vertical body-axis component (replaces the scenario's)
    initial.north_offset_m    m    added to the vehicle's initial position (NED x)
    initial.east_offset_m     m    added to the initial position (NED y)
    initial.down_offset_m     m    added to the initial position (NED z, > 0 deeper)
    initial.heading_offset_deg deg added to the initial heading
    master.step_s             s    > 0: fixed step (fixed mode) or initial step (variable mode,
                                   within [min_step_s, max_step_s])
    master.rtol               -    0 < rtol < 1 (variable mode)
    plant.NAME                -    relative factor > 0 on the plant only: a hydrodynamic
                                   coefficient of gsfmu.params (Zds, Nr, Yv, ...), ``mass`` (W
                                   and B together: the vehicle stays neutrally buoyant),
                                   ``buoyancy`` (B alone), ``Ix``, ``Iy``, ``Iz``

The runs: every grid point (one point when [grid] is empty) times ``samples`` draws (one
run per grid point when ``samples`` is 0).  Random bounds are checked against the
quantity's range (a normal distribution of a bounded quantity must keep mean - 5 std in
range; a draw outside it still fails that run, with its reason).

Every problem raises :class:`CampaignError` (a :class:`gsfmu.scenario.ScenarioError`)
naming the file, the key path, the value and what is allowed.

Results (:func:`write_results`): ``runs.csv`` (a row per run: index, the varied inputs,
status, cause (the failed criteria, codes of :data:`CAUSES`), reason, warning (every
command that reached an actuator limit: which limit, when, how long) and the summary
figures), ``campaign.json`` (aggregates) and ``figures/``.  An unknown quantity name is an
error that lists the valid names and suggests the closest.
"""
from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import math
import numbers
import os
import sys
import threading
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .conventions import INPUT_NAMES
from .fmu.interface import PERTURBABLE
from .params import NPS_AUV, InputLimits
from .saturation import commands_at_limits
from .scenario import MASTER_KEYS, NAME_RE, ScenarioError, load_scenario, parse_master
from .toml_schema import Reader, read_utf8, show, toml_document

_TOP_KEYS = ("name", "description", "scenario", "stop_time_s", "seed", "samples", "master", "grid", "random",
             "failure")
_FAILURE_KEYS = ("max_position_error_m", "end_error_m", "max_saturation_s")
MAX_RUNS = 100_000
TRAJECTORY_POINTS = 401          # the trajectory a task returns (for the worst-runs figure)


class CampaignError(ScenarioError):
    """A campaign file cannot be read or breaks the schema (``source``, ``key`` say where)."""


@dataclass(frozen=True)
class Quantity:
    name: str
    unit: str
    low: float = -math.inf        # allowed range
    high: float = math.inf
    low_open: bool = False        # low excluded
    high_open: bool = False

    def allowed(self) -> str:
        if self.low == -math.inf and self.high == math.inf:
            return "any finite number"
        if self.high == math.inf:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        return f"{self.low:g} {'<' if self.low_open else '<='} value {'<' if self.high_open else '<='} {self.high:g}"

    def contains(self, x: float) -> bool:
        lo = x > self.low if self.low_open else x >= self.low
        hi = x < self.high if self.high_open else x <= self.high
        return lo and hi


_GROUPS: dict[str, dict[str, Quantity]] = {
    "current": {q.name: q for q in (Quantity("speed_m_s", "m/s", 0.0), Quantity("direction_deg", "deg"),
                                    Quantity("w_body_m_s", "m/s"))},
    "initial": {q.name: q for q in (Quantity("north_offset_m", "m"), Quantity("east_offset_m", "m"),
                                    Quantity("down_offset_m", "m"), Quantity("heading_offset_deg", "deg"))},
    "master": {q.name: q for q in (Quantity("step_s", "s", 0.0, low_open=True),
                                   Quantity("rtol", "-", 0.0, 1.0, True, True))},
    "plant": {n: Quantity(n, "-", 0.0, low_open=True) for n in PERTURBABLE},
}


@dataclass(frozen=True)
class Distribution:
    kind: str            # "uniform" or "normal"
    a: float             # low / mean
    b: float             # high / std

    def draw(self, rng, n: int) -> np.ndarray:
        return rng.uniform(self.a, self.b, n) if self.kind == "uniform" else rng.normal(self.a, self.b, n)


@dataclass(frozen=True)
class Failure:
    """When a run fails: |p - p_R| above ``max_position_error`` (m; default one body length)
    at any time, or above ``end_error`` (m; default a tenth of it) at a segment's end, or
    (only if set) a command at its limit for longer than ``max_saturation`` (s)."""
    max_position_error: float = NPS_AUV.L
    end_error: float = NPS_AUV.L / 10
    max_saturation: float | None = None


# The failure causes of a run (runs.csv column "cause"), in the order they are checked.
CAUSES = {"fmu_error": "an FMU call failed", "run_error": "the run could not start or record",
          "task_error": "the task itself failed (e.g. its worker died)",
          "non_finite": "non-finite values (diverged)",
          "max_position_error": "lost track: |p - p_R| > failure.max_position_error_m",
          "end_error": "not back on the path: |p - p_R| at a segment end > failure.end_error_m",
          "saturation": "a command at its limit > failure.max_saturation_s"}


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    source: str
    scenario_path: Path
    scenario: object                       # gsfmu.scenario.Scenario: stop time and [master] overrides applied
    seed: int
    samples: int
    grid: dict = field(default_factory=dict)       # quantity -> tuple of values (file order)
    random: dict = field(default_factory=dict)     # quantity -> Distribution (file order)
    failure: Failure = Failure()

    @property
    def master(self) -> dict:
        """The cosim master dict (SI) of the runs: the scenario's settings, [master] applied."""
        return dataclasses.asdict(self.scenario.master)

    @property
    def varied(self) -> list[str]:
        return list(self.grid) + list(self.random)

    def n_runs(self) -> int:
        return _n_runs(self.grid, self.samples)


def _n_runs(grid: dict, samples: int) -> int:
    """Runs of a campaign: every grid point, once per random sample (once without [random])."""
    return math.prod(len(v) for v in grid.values()) * max(1, samples)


def _blank_summary(n_seg: int) -> dict:
    """Every figure of merit of a run (SUMMARY_KEYS and the per-segment end errors), unset."""
    return {**{k: None for k in SUMMARY_KEYS}, **{f"end_error_seg{k}_m": None for k in range(n_seg)}}


# --------------------------------------------------------------------------- parsing

def _integer(r: Reader, key, default, low, high) -> int:
    value = r.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        r.fail(key, f"must be an integer, got {type(value).__name__}", value)
    if not low <= value <= high:
        r.fail(key, f"must satisfy {low} <= {key} <= {high}", value)
    return value


def _unknown_name(name, allowed, what: str) -> str:
    """"unknown WHAT (did you mean 'X'?); allowed: ..." naming every allowed name."""
    hint = difflib.get_close_matches(str(name), allowed, n=1, cutoff=0.5)
    return (f"unknown {what}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
            + f"; allowed: {', '.join(allowed)}")


def _quantities(top: Reader, section: str):
    """[(quantity path, Quantity, raw value, reader, key)] of [grid] or [random]."""
    sec = top.subtable(section, tuple(_GROUPS))
    out = []
    for group, items in sec.table.items():
        if not isinstance(items, Mapping):
            sec.fail(group, f"must be a table of quantities, e.g. {section}.{group}."
                  f"{next(iter(_GROUPS[group]))} = ...", items)
        allowed = tuple(_GROUPS[group])
        if group == "plant":                      # 90+ names: do not list them all
            sub = Reader(top.source, {}, f"{section}.plant", allowed, CampaignError)
            sub.table = items
            for k in items:
                if k not in allowed:
                    sub.fail(k, _unknown_name(k, allowed, "plant parameter"), items[k])
        else:
            sub = sec.subtable(group, allowed)
        for k, v in items.items():
            out.append((f"{group}.{k}", _GROUPS[group][k], v, sub, k))
    return out


def _grid(top: Reader) -> dict:
    grid = {}
    for name, q, value, r, key in _quantities(top, "grid"):
        if not isinstance(value, (list, tuple)) or not value:
            r.fail(key, "must be a non-empty array of values, e.g. [0, 90, 180]", value)
        if len(value) > 10_000:
            r.fail(key, f"{len(value)} values; at most 10000 per quantity", value)
        xs = []
        for v in value:
            x = r.as_number(key, v, q.unit) if not isinstance(v, (list, tuple, Mapping)) else None
            if x is None:
                r.fail(key, "must be an array of numbers", value)
            if not q.contains(x):
                r.fail(key, f"value {show(v)} out of range; allowed: {q.allowed()}", value)
            xs.append(x)
        if len(set(xs)) != len(xs):
            r.fail(key, "repeated value", value)
        grid[name] = tuple(xs)
    return grid


def _random(top: Reader) -> dict:
    out = {}
    for name, q, value, r, key in _quantities(top, "random"):
        if not isinstance(value, Mapping) or len(value) != 1 or next(iter(value)) not in ("uniform", "normal"):
            r.fail(key, "must be {uniform = [low, high]} or {normal = [mean, std]}", value)
        kind, pair = next(iter(value.items()))
        if not isinstance(pair, (list, tuple)) or len(pair) != 2 \
                or any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in pair):
            r.fail(key, f"{kind} takes an array of 2 numbers", value)
        a, b = (float(v) for v in pair)
        if not (math.isfinite(a) and math.isfinite(b)):
            r.fail(key, f"{kind} takes finite numbers", value)
        if kind == "uniform":
            if not a < b:
                r.fail(key, "uniform = [low, high] needs low < high", value)
            lo, hi = a, b
        else:
            if b < 0:
                r.fail(key, "normal = [mean, std] needs std >= 0", value)
            lo, hi = a - 5 * b, a + 5 * b
        if not (q.contains(lo) and q.contains(hi)):
            r.fail(key, f"the {'bounds' if kind == 'uniform' else 'range mean +- 5 std'} must lie in the "
                  f"allowed range ({q.allowed()})", value)
        out[name] = Distribution(kind, a, b)
    return out


def parse_campaign(text_or_dict, source: str = "<string>") -> Campaign:
    """A :class:`Campaign` from TOML text or a parsed mapping; loads the base scenario
    (relative to ``source``'s folder).  Raises :class:`CampaignError` (or the scenario's
    :class:`ScenarioError`)."""
    source = str(source)
    doc = toml_document(text_or_dict, source, CampaignError)
    top = Reader(source, doc, "", _TOP_KEYS, CampaignError)
    stem = Path(source).stem if not source.startswith("<") else "campaign"
    name = top.string("name", stem if NAME_RE.fullmatch(stem) else "campaign")
    if not NAME_RE.fullmatch(name):
        top.fail("name", "must be 1..64 letters, digits, '_', '.' or '-', starting with a letter or digit", name)
    description = top.string("description", "")
    spath = top.string("scenario")
    path = Path(spath)
    if not path.is_absolute() and not source.startswith("<"):
        path = Path(source).parent / path
    if not path.is_file():
        top.fail("scenario", f"no such scenario file: {path}", spath)
    scenario = load_scenario(path)

    stop = scenario.stop_time
    if "stop_time_s" in doc:
        stop = top.number("stop_time_s", unit="s")
        if stop <= 0:
            top.fail("stop_time_s", "must be > 0 s", stop)
        # A shorter run drops the segments that would start at or after the stop time.
        scenario = dataclasses.replace(scenario, stop_time=stop,
                                       segments=tuple(s for s in scenario.segments if s.t_start < stop))
    seed = _integer(top, "seed", 0, 0, 2 ** 63 - 1)
    samples = _integer(top, "samples", 0, 0, MAX_RUNS)

    # [master]: the scenario's settings with the campaign's keys over them, validated by the
    # scenario rules (messages name the campaign file and master.KEY).
    raw_master = top.subtable("master", MASTER_KEYS).table
    base_master = toml_document(read_utf8(path, "scenario file", ScenarioError), str(path), ScenarioError).get("master", {})     # as written in the scenario
    merged = {**base_master, **raw_master}
    settings = parse_master(Reader(source, {"master": merged}, "", ("master",), CampaignError), stop)
    master = dataclasses.asdict(settings)

    grid, rnd = _grid(top), _random(top)
    both = set(grid) & set(rnd)
    if both:
        q = sorted(both)[0]
        raise CampaignError(f"{source}: random.{q}: {q} is also in [grid]; vary a quantity in one of them",
                            source, f"random.{q}")
    if rnd and samples < 1:
        top.fail("samples", "must be >= 1 when [random] is not empty", samples)
    # A varied step must satisfy the mode's rules with the other master settings.
    for section, values in (("grid", grid), ("random", rnd)):
        v = values.get("master.step_s")
        if v is None:
            continue
        xs = list(v) if isinstance(v, tuple) else [v.a, v.b] if v.kind == "uniform" else [v.a - 5 * v.b, v.a + 5 * v.b]
        variable = master["mode"] == "variable"
        lim = (master["min_step"], master["max_step"]) if variable else (0.0, stop)
        if min(xs) < lim[0] or max(xs) > lim[1]:
            where = "[min_step_s, max_step_s] of variable mode" if variable else "(0, stop_time_s]"
            raise CampaignError(f"{source}: {section}.master.step_s: values must lie in {where} = "
                                f"[{lim[0]!r}, {lim[1]!r}] s", source, f"{section}.master.step_s")
    n = _n_runs(grid, samples)
    if n > MAX_RUNS:
        raise CampaignError(f"{source}: {n} runs; at most {MAX_RUNS} are allowed", source, "grid")

    f = top.subtable("failure", _FAILURE_KEYS)
    d = Failure()
    failure = Failure(f.number("max_position_error_m", d.max_position_error, "m"),
                      f.number("end_error_m", d.end_error, "m"),
                      f.number("max_saturation_s", unit="s") if "max_saturation_s" in f.table else None)
    for key, value in (("max_position_error_m", failure.max_position_error), ("end_error_m", failure.end_error),
                       ("max_saturation_s", failure.max_saturation)):
        if value is not None and value <= 0:
            f.fail(key, "must be > 0", value)
    return Campaign(name, description, source, path, dataclasses.replace(scenario, master=settings), seed, samples,
                    grid, rnd, failure)


def load_campaign(path) -> Campaign:
    """Read and validate the campaign file ``path`` (schema: the module docstring)."""
    return parse_campaign(read_utf8(path, "campaign file", CampaignError), str(path))


# --------------------------------------------------------------------------- runs

def sample_inputs(campaign: Campaign) -> list[dict]:
    """The varied inputs of every run, in run order: the grid product (last key fastest)
    times ``samples`` draws of numpy ``default_rng(seed)``, quantity by quantity in file
    order.  Same file, same list."""
    points = [dict(zip(campaign.grid, combo)) for combo in itertools.product(*campaign.grid.values())]
    reps = max(1, campaign.samples)
    runs = [dict(p) for p in points for _ in range(reps)]
    rng = np.random.default_rng(campaign.seed)
    for q, dist in campaign.random.items():
        for run, x in zip(runs, dist.draw(rng, len(runs))):
            run[q] = float(x)
    return runs


def tasks(campaign: Campaign, base_plant: dict | None = None) -> list[dict]:
    """One task per run: ``{"index", "inputs", "overrides", "master"}``; ``overrides`` are
    the plant FMU's parameter values (absolute), computed from the scenario's plant
    parameters (``cosim.prepare``) so the worker only co-simulates."""
    if base_plant is None:
        from .cosim import prepare
        base_plant = prepare(campaign.scenario).plant
    out = []
    for i, inputs in enumerate(sample_inputs(campaign)):
        plant, master, factors = {}, dict(campaign.master), {}
        for q, x in inputs.items():
            group, name = q.split(".", 1)
            if group == "current":
                key = {"speed_m_s": "current.speed", "direction_deg": "current.direction",
                       "w_body_m_s": "current.w"}[name]
                plant[key] = math.radians(x) if name == "direction_deg" else x
            elif group == "initial":
                key = {"north_offset_m": "initial.p.x", "east_offset_m": "initial.p.y",
                       "down_offset_m": "initial.p.z", "heading_offset_deg": "initial.lambda.psi"}[name]
                plant[key] = base_plant[key] + (math.radians(x) if name == "heading_offset_deg" else x)
            elif group == "master":
                master[{"step_s": "step", "rtol": "rtol"}[name]] = x
            else:
                factors[name] = x
        if factors:
            plant["perturbation"] = json.dumps(factors, sort_keys=True)
        out.append({"index": i, "inputs": inputs, "overrides": {"plant": plant}, "master": master})
    return out


_FMU_LOCK = threading.Lock()      # one co-simulation per process at a time (pythonfmu: one interpreter)

SUMMARY_KEYS = ("status", "reason", "t_reached_s", "max_position_error_m", "max_position_error_time_s",
                "rms_position_error_m", "end_error_max_m", "final_position_error_m", "max_saturation_s",
                "saturated_input", "accepted_steps", "rejected_steps", "plant_dostep_calls", "cause", "warning")
TIMING_KEYS = ("run_wall_s", "task_wall_s", "task_cpu_s", "worker_pid")


def run_one(task: dict, scenario, fmus: dict, failure: Failure = Failure()) -> dict:
    """Co-simulate one run in this process and return its row (summary figures, status,
    reason, a decimated trajectory under "trajectory").  Never raises for a failing run."""
    from . import cosim
    t_task, cpu_task = time.perf_counter(), time.thread_time()
    with _FMU_LOCK:                                       # (cosim.run removes the FMUs' extraction folders)
        try:
            setup, rec, stats, error = cosim.run(scenario, fmus, task["master"], progress=False,
                                                 overrides=task["overrides"])
        except Exception as exc:                          # a run that cannot even start (bad FMU, ...)
            setup, rec, stats, error = None, None, None, exc
    row = {"index": task["index"], **task["inputs"]}
    row.update(summarize(scenario, setup, rec, stats, error, failure))
    row["run_wall_s"] = stats["wall_time_s"] if stats else None
    row["task_wall_s"] = time.perf_counter() - t_task
    row["task_cpu_s"] = time.thread_time() - cpu_task         # this thread's CPU time: immune to other load
    row["worker_pid"] = os.getpid()
    return row


def _limit_text(name: str, a) -> str:
    """'n at its upper limit (2500 rpm) for 36.4 s from t = 41.2 s'."""
    value = f"{math.degrees(a.limit):g} deg" if name != "n" else f"{a.limit:g} rpm"
    return f"{name} at its {a.side} limit ({value}) for {a.duration:.3g} s from t = {a.start:.1f} s"


def summarize(scenario, setup, rec, stats, error, failure: Failure = Failure()) -> dict:
    """The summary figures of a run, no files: the same definitions as
    :func:`gsfmu.cosim.write_results` (|p - p_R|, end-of-segment errors at the sample
    nearest each segment end) plus the actuator saturation, the status, the failed criteria
    (``cause``: codes of :data:`CAUSES`; ``reason``: what, where and when) and the warning
    (every command that reached a limit, its longest time there)."""
    n_seg = len(scenario.segments)
    out = _blank_summary(n_seg)
    reasons, causes = [], []

    def fail(cause, reason):
        causes.append(cause)
        reasons.append(reason)
    if error is not None:
        from .master import CosimError
        if isinstance(error, CosimError):
            fail("fmu_error", f"fmu error: {error}")
        else:
            fail("run_error", f"run error: {type(error).__name__}: {error}")
    traj = None
    if rec is not None and rec.t:
        from .cosim import segment_ends, time_rms, tracking
        t, col, err = tracking(rec)
        p = np.column_stack([col[f"plant.p.{a}"] for a in "xyz"])
        pr = np.column_stack([col[f"reference.ref.p.{a}"] for a in "xyz"])
        out["t_reached_s"] = float(t[-1])
        row_finite = np.isfinite(rec.array()).all(1)
        finite = bool(row_finite.all())
        if not finite:
            fail("non_finite", f"diverged: non-finite values from t = {float(t[np.argmin(row_finite)]):.3f} s")
        i_max = int(np.nanargmax(err)) if np.isfinite(err).any() else 0
        out["max_position_error_m"] = float(err[i_max])
        out["max_position_error_time_s"] = float(t[i_max])
        out["rms_position_error_m"] = time_rms(t, err)
        out["final_position_error_m"] = float(err[-1])
        if finite and err[i_max] > failure.max_position_error:
            fail("max_position_error", f"lost track: |p - p_R| = {err[i_max]:.3g} m at t = {t[i_max]:.1f} s > "
                 f"failure.max_position_error_m = {failure.max_position_error:g} m")
        seg_errors = []
        for k, (t_end, i) in enumerate(segment_ends(scenario, t)):
            if i is not None:
                out[f"end_error_seg{k}_m"] = float(err[i])
                seg_errors.append((float(err[i]), k, t_end))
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


# --------------------------------------------------------------------------- engine

class _Bar:
    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.total, self.stream, self.enabled = total, stream or sys.stderr, enabled
        self.t0 = time.perf_counter()
        self.done = self.failed = 0

    def update(self, row):
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.enabled:
            w = 30
            n = round(w * self.done / self.total) if self.total else w
            el = time.perf_counter() - self.t0
            print(f"\r[{'#' * n}{'.' * (w - n)}] {self.done}/{self.total} runs, {self.failed} failed, "
                  f"{el:6.1f} s", end="", file=self.stream, flush=True)

    def close(self):
        if self.enabled:
            print(file=self.stream)


def _task_failed(task: dict, n_seg: int, exc: BaseException) -> dict:
    """The row of a run whose task itself failed (not the co-simulation: that is a row from
    :func:`run_one`), e.g. a worker process that died every time it ran it."""
    row = {"index": task["index"], **task["inputs"], **_blank_summary(n_seg), **{k: None for k in TIMING_KEYS}}
    row.update(status="failed", cause="task_error", reason=f"task error: {type(exc).__name__}: {exc}",
               trajectory=None)
    return row


def run_serial(campaign: Campaign, fmus: dict, task_list=None, progress: bool = False) -> list[dict]:
    """All runs one after another in this process (the reference for the parallel engine)."""
    task_list = tasks(campaign) if task_list is None else task_list
    bar = _Bar(len(task_list), enabled=progress)
    rows = []
    for t in task_list:
        rows.append(run_one(t, campaign.scenario, fmus, campaign.failure))
        bar.update(rows[-1])
    bar.close()
    return rows


KILLED_WORKER_RETRIES = 1      # resubmissions of a run whose workers died under it (see execute)


def execute(campaign: Campaign, fmus: dict, *, scheduler: str | None = None, workers: int | None = None,
            client=None, progress: bool = True, task_list=None, function=None) -> tuple[list[dict], dict]:
    """Run the campaign on Dask; returns (rows sorted by index, engine info).

    ``client`` (a ``distributed.Client``) is used as given; otherwise ``scheduler`` (an
    address such as ``tcp://host:8786``) is connected to, or a LocalCluster of ``workers``
    single-threaded worker processes (default: up to 2) is started and closed afterwards.
    ``function`` replaces :func:`run_one` (same signature; for instrumentation)."""
    from distributed import Client, LocalCluster, as_completed
    task_list = tasks(campaign) if task_list is None else task_list
    fmus = {k: str(Path(v).resolve()) for k, v in fmus.items()}   # same path on every worker
    cluster = own = None
    t_start = time.perf_counter()
    if client is None:
        if scheduler:
            client = own = Client(scheduler)
        else:
            n = workers or min(os.cpu_count() or 1, 2)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
            client = own = Client(cluster)
    try:
        info = client.scheduler_info()
        wk = info.get("workers", {})
        threads = [w.get("nthreads", 1) for w in wk.values()]
        if any(t > 1 for t in threads):
            print(f"gsfmu campaign: warning: workers with {max(threads)} threads run one co-simulation at a "
                  "time (pythonfmu shares one interpreter per process); start them with --nthreads 1",
                  file=sys.stderr)
        engine = {"scheduler": scheduler or ("local" if cluster else info.get("address")),
                  "workers": len(wk), "threads": sum(threads), "startup_s": time.perf_counter() - t_start}
        fn = function or run_one
        t_submit = time.perf_counter()
        tag = uuid.uuid4().hex[:10]
        def submit(t, attempt=0):
            suffix = f"-retry{attempt}" if attempt else ""
            return client.submit(fn, t, campaign.scenario, fmus, campaign.failure,
                                 key=f"gsfmu-{campaign.name}-{tag}-run-{t['index']}{suffix}", pure=False)

        # At most one run in flight per worker thread: a run is never queued behind another on
        # a worker, so a worker that dies takes down (and blames) only the run it was running;
        # results are taken and released at once, so nothing finished is lost with a worker.
        # (The slots follow the cluster: workers that join later get runs too.)
        todo = iter(task_list)
        futures = {}
        pending = as_completed([])

        def top_up():
            threads = sum(w.get("nthreads", 1) for w in client.scheduler_info().get("workers", {}).values())
            for t in itertools.islice(todo, max(0, max(1, threads) - len(futures))):
                fut = submit(t)
                futures[fut] = (t, 0)
                pending.add(fut)

        top_up()
        bar = _Bar(len(task_list), enabled=progress)
        rows = []
        for fut in pending:
            t, attempt = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:       # e.g. KilledWorker: its workers died while it was on them
                row = None
                # A worker can also die of another cause while a run is on it (the run is blamed
                # for it); a fresh submission gives such a run its own chance (once).
                if type(exc).__name__ == "KilledWorker" and attempt < KILLED_WORKER_RETRIES:
                    again = submit(t, attempt + 1)
                    futures[again] = (t, attempt + 1)
                    pending.add(again)
                else:
                    row = _task_failed(t, len(campaign.scenario.segments), exc)
            fut.release()
            if row is None:
                continue
            rows.append(row)
            bar.update(row)
            top_up()
        bar.close()
        engine["wall_s"] = time.perf_counter() - t_submit
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: r["index"])
    return rows, engine


# --------------------------------------------------------------------------- results

def _columns(campaign: Campaign) -> list[str]:
    n_seg = len(campaign.scenario.segments)
    first = ["status", "cause", "reason", "warning"]
    figures = [k for k in SUMMARY_KEYS if k not in first]
    return (["index"] + campaign.varied + first + figures[:5] + [f"end_error_seg{k}_m" for k in range(n_seg)]
            + figures[5:] + list(TIMING_KEYS))


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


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
    reasons (and their count per cause), the runs with a warning, the worst runs."""
    n_seg = len(campaign.scenario.segments)
    done = [r for r in rows if r["t_reached_s"] is not None
            and abs(r["t_reached_s"] - campaign.scenario.stop_time) < 1e-9 * max(1.0, campaign.scenario.stop_time)]
    failed = [r for r in rows if r["status"] != "ok"]
    worst = sorted((r for r in rows if r["max_position_error_m"] is not None),
                   key=lambda r: -r["max_position_error_m"])[:5]
    out = {
        "campaign": campaign.name, "description": campaign.description, "source": campaign.source,
        "scenario": str(campaign.scenario_path), "stop_time_s": campaign.scenario.stop_time,
        "master": campaign.master, "seed": campaign.seed, "samples": campaign.samples,
        "grid": {k: list(v) for k, v in campaign.grid.items()},
        "random": {k: {v.kind: [v.a, v.b]} for k, v in campaign.random.items()},
        "failure_criteria": dataclasses.asdict(campaign.failure),
        "runs": len(rows), "ok": len(rows) - len(failed), "failed": len(failed), "completed": len(done),
        "failures": [{"index": r["index"], "cause": r.get("cause") or "", "reason": r["reason"]} for r in failed],
        "failures_by_cause": {c: sum(c in (r.get("cause") or "").split("; ") for r in failed) for c in CAUSES
                              if any(c in (r.get("cause") or "").split("; ") for r in failed)},
        "causes": CAUSES,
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
    """runs.csv, campaign.json and figures/ in ``out``; returns the aggregates."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = _columns(campaign)
    import csv
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    agg = aggregate(campaign, rows, engine)
    agg["figures"] = [str(p.relative_to(out)) for p in figures(out / "figures", campaign, rows)]
    (out / "campaign.json").write_text(json.dumps(agg, indent=2) + "\n")
    return agg


def _current(campaign: Campaign, r: dict) -> tuple[float, float]:
    c = campaign.scenario.current
    speed = r.get("current.speed_m_s", c.speed)
    direction = r.get("current.direction_deg", math.degrees(c.direction))
    return speed, direction


def _error_vs_current(path: Path, campaign: Campaign, ok: list[dict], bad: set, plt) -> Path:
    """Max and largest end-of-segment error against the current's direction and speed."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    cur = [_current(campaign, r) for r in ok]
    err = [r["max_position_error_m"] for r in ok]
    end = [r["end_error_max_m"] if r["end_error_max_m"] is not None else np.nan for r in ok]
    sc = ax[0].scatter([c[1] % 360 for c in cur], err, c=[c[0] for c in cur], cmap="viridis", label="max")
    ax[0].scatter([c[1] % 360 for c in cur], end, marker="x", color="C3", label="largest end-of-segment")
    fig.colorbar(sc, ax=ax[0], label="current speed (m/s)")
    ax[0].set_xlabel("current direction (deg, NED, flowing to)")
    ax[0].set_ylabel("|p - p_R| (m)")
    ax[0].set_xticks(range(0, 361, 45))
    ax[0].legend()
    sc = ax[1].scatter([c[0] for c in cur], err, c=[c[1] % 360 for c in cur], cmap="twilight", label="max")
    ax[1].scatter([c[0] for c in cur], end, marker="x", color="C3", label="largest end-of-segment")
    fig.colorbar(sc, ax=ax[1], label="current direction (deg)")
    ax[1].set_xlabel("current speed (m/s)")
    ax[1].legend()
    for r, c in zip(ok, cur):
        if r["index"] in bad:
            for a, x in ((ax[0], c[1] % 360), (ax[1], c[0])):
                a.scatter([x], [r["max_position_error_m"]], s=160, facecolors="none", edgecolors="red")
                a.annotate(r.get("cause") or "failed", (x, r["max_position_error_m"]), color="red", fontsize=7,
                           xytext=(6, 4), textcoords="offset points")
    fig.suptitle(f"{campaign.name}: tracking error against the ocean current")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(out_dir: Path, campaign: Campaign, rows: list[dict], n_worst: int = 3) -> list[Path]:
    """error_distributions.png, worst_trajectories.png and, for a campaign that varies the
    current, error_vs_current.png (failed runs ringed and labelled with their cause)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    ok = [r for r in rows if r["max_position_error_m"] is not None and math.isfinite(r["max_position_error_m"])]
    bad = {r["index"] for r in rows if r["status"] != "ok"}
    n_seg = len(campaign.scenario.segments)

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    bins = max(5, min(40, len(ok) // 2 or 1))
    ax[0].hist([r["max_position_error_m"] for r in ok], bins=bins, color="C0")
    ax[0].set_xlabel("max |p - p_R| (m)")
    ax[0].set_ylabel("runs")
    ends = [r["end_error_max_m"] for r in ok if r["end_error_max_m"] is not None]
    ax[1].hist(ends, bins=bins, color="C1")
    ax[1].set_xlabel("largest end-of-segment |p - p_R| (m)")
    from matplotlib.ticker import MaxNLocator
    for a in ax[:2]:
        a.yaxis.set_major_locator(MaxNLocator(integer=True))
    data = [[r[f"end_error_seg{k}_m"] * 100 for r in ok if r[f"end_error_seg{k}_m"] is not None]
            for k in range(n_seg)]
    ax[2].boxplot([d if d else [np.nan] for d in data])
    ax[2].set_xticks(range(1, n_seg + 1), [str(k) for k in range(n_seg)])
    ax[2].set_xlabel("segment")
    ax[2].set_ylabel("end-of-segment |p - p_R| (cm)")
    fig.suptitle(f"{campaign.name}: error distributions over {len(ok)} runs ({len(bad)} failed)")
    fig.tight_layout()
    written.append(out_dir / "error_distributions.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)

    if any(q.startswith("current.") for q in campaign.varied):
        written.append(_error_vs_current(out_dir / "error_vs_current.png", campaign, ok, bad, plt))

    worst = sorted((r for r in rows if r.get("trajectory")), key=lambda r: -(r["max_position_error_m"] or 0))
    worst = worst[:n_worst]
    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    for k, r in enumerate(worst):
        tr = r["trajectory"]
        label = f"run {r['index']}: max {r['max_position_error_m']:.2f} m" + (
            f" (failed: {r.get('cause') or '?'})" if r["index"] in bad else "")
        if k == 0:
            ax[0].plot(tr["ref.y"], tr["ref.x"], "k--", lw=1, label="reference")
        ax[0].plot(tr["p.y"], tr["p.x"], color=f"C{k}", label=label)
        e = np.linalg.norm(np.array([tr["p.x"], tr["p.y"], tr["p.z"]]) - np.array([tr["ref.x"], tr["ref.y"], tr["ref.z"]]),
                           axis=0)
        ax[1].plot(tr["t"], e, color=f"C{k}", label=label)
    ax[0].set_xlabel("east (m)")
    ax[0].set_ylabel("north (m)")
    ax[0].axis("equal")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("|p - p_R| (m)")
    ax[1].legend(fontsize=8)
    fig.suptitle(f"{campaign.name}: the {len(worst)} worst runs")
    fig.tight_layout()
    written.append(out_dir / "worst_trajectories.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    return written
