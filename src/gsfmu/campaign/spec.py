"""Campaign files: the schema (the package docstring), parsing and validation into a :class:`Campaign`."""
from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gsfmu.model.params import NPS_AUV, PERTURBABLE
from gsfmu.scenario.scenario import MASTER_KEYS, NAME_RE, MasterSettings, ScenarioError, load_scenario, parse_master
from gsfmu.scenario.schema import Reader, read_utf8, show, toml_document

_TOP_KEYS = ("name", "description", "scenario", "stop_time_s", "seed", "samples", "master", "grid", "random",
             "failure")
_FAILURE_KEYS = ("max_position_error_m", "end_error_m", "max_saturation_s")
MAX_RUNS = 100_000
TRAJECTORY_POINTS = 401          # the trajectory a task returns (for the worst-runs figure)


class CampaignError(ScenarioError):
    """A campaign file cannot be read or breaks the schema (``source``, ``key`` say where)."""


@dataclass(frozen=True)
class Quantity:
    """A quantity a campaign may vary, with its unit and allowed range."""
    name: str                             # "group.key", e.g. "current.speed_m_s"
    unit: str                             # its unit, e.g. "m/s"
    low: float = -math.inf        # allowed range
    high: float = math.inf                # allowed range
    low_open: bool = False        # low excluded
    high_open: bool = False               # high excluded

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
    max_position_error: float = NPS_AUV.L  # m
    end_error: float = NPS_AUV.L / 10     # m
    max_saturation: float | None = None   # s, or None (not checked)


# The failure causes of a run (runs.csv column "cause"), in the order they are checked.
CAUSES = {"fmu_error": "an FMU call failed", "run_error": "the run could not start or record",
          "task_error": "the task itself failed (e.g. its worker died)",
          "non_finite": "non-finite values (diverged)",
          "max_position_error": "lost track: |p - p_R| > failure.max_position_error_m",
          "end_error": "not back on the path: |p - p_R| at a segment end > failure.end_error_m",
          "saturation": "a command at its limit > failure.max_saturation_s"}
# The causes of a run that could not be carried out (``gsfmu campaign`` exits with status 1);
# the others are what a finished run did under the failure criteria.
ERROR_CAUSES = ("fmu_error", "run_error", "task_error")


@dataclass(frozen=True)
class Campaign:
    """A loaded campaign: the base scenario, the varied quantities and the failure criteria."""
    name: str                             # campaign name (output folder)
    description: str                      # free text
    source: str                           # campaign file path or "<string>"
    scenario_path: Path                   # the base scenario file
    scenario: object                       # gsfmu.scenario.scenario.Scenario: stop time and [master] overrides applied
    seed: int                             # numpy default_rng seed
    samples: int                          # random draws per grid point
    grid: dict = field(default_factory=dict)       # quantity -> tuple of values (file order)
    random: dict = field(default_factory=dict)     # quantity -> Distribution (file order)
    failure: Failure = Failure()          # failure criteria

    @property
    def master(self) -> MasterSettings:
        """The master settings of the runs: the scenario's, [master] applied."""
        return self.scenario.master

    @property
    def varied(self) -> list[str]:
        return list(self.grid) + list(self.random)

    def n_runs(self) -> int:
        return _n_runs(self.grid, self.samples)


def _n_runs(grid: dict, samples: int) -> int:
    """Runs of a campaign: every grid point, once per random sample (once without [random])."""
    return math.prod(len(v) for v in grid.values()) * max(1, samples)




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
    :class:`ScenarioError`).

    Parameters
    ----------
    text_or_dict : str or Mapping
        TOML text or a parsed document.
    source : str
        File name for messages and relative paths.

    Returns
    -------
    Campaign
    """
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
    master = settings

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
        variable = master.mode == "variable"
        lim = (master.min_step, master.max_step) if variable else (0.0, stop)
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
    """Read and validate the campaign file ``path`` (schema: the module docstring).

    Parameters
    ----------
    path : str or path-like
        A TOML campaign file.

    Returns
    -------
    Campaign
    """
    return parse_campaign(read_utf8(path, "campaign file", CampaignError), str(path))
