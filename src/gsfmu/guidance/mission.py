"""Mission scenarios: survey patterns written as scenario files.

:func:`lawnmower` writes a lawnmower survey: ``legs`` straight legs of ``leg_length_m``,
``spacing_m`` apart, flown at ``speed_m_s``, joined by 180 deg turns of radius
``spacing_m / 2`` (yaw rate speed / radius), alternately to starboard and to port, every
joint ramped over ``transition_s`` (:class:`gsfmu.guidance.reference.SegmentReference`).  The turn
segments last pi / yaw rate, so the course turns by exactly 180 deg whatever the ramps
(a linear ramp in and out of a turn turns half its duration at the turn's rate each: the
course turned over segment and ramps is yaw rate x the segment's duration).  The ramps
widen each turn a little: with the defaults the legs are 50.48 m apart, not 50 m
(tests/guidance/test_mission.py integrates the ramped turn); a sharper turn to make up for it
would leave the gain envelope.

``scenarios/survey_lawnmower.toml`` is ``lawnmower()`` with its defaults (40 legs of 1 km,
50 m apart, 2 m/s: 79 segments, 21,532 s, about 6 h)::

    gsfmu mission lawnmower -o scenarios/survey_lawnmower.toml
    gsfmu mission lawnmower --legs 10 --current-speed 0.2 --current-direction 90 -o short.toml

(the command is :mod:`gsfmu.cli.mission`).

The yaw rate must stay in the gain table's envelope: 25 m at 2 m/s is 4.58 deg/s, inside
the paper grid's +-4.6 deg/s (the scenario loader's :func:`gsfmu.scenario.envelope.check_envelope`,
run by ``gsfmu run``, refuses a tighter turn with the segment and the range).
"""
from __future__ import annotations

import math


def lawnmower(legs: int = 40, leg_length_m: float = 1000.0, spacing_m: float = 50.0, speed_m_s: float = 2.0,
              depth_m: float = 10.0, course_deg: float = 0.0, transition_s: float = 6.0,
              current_speed_m_s: float = 0.0, current_direction_deg: float = 0.0, output_interval_s: float = 0.5,
              output_format: str = "binary", name: str = "survey_lawnmower") -> str:
    """The TOML text of a lawnmower survey scenario (see the module docstring).

    Parameters
    ----------
    legs : int
        Number of straight legs (>= 1); a 180 deg turn joins two legs.
    leg_length_m : float
        Length of each leg, m (> 0).
    spacing_m : float
        Distance between neighbouring legs, m (> 0): the turn diameter.
    speed_m_s : float
        Speed V on legs and turns, m/s (> 0).
    depth_m : float
        Depth of the survey (NED z), m.
    course_deg : float
        Course of the first leg, deg.
    transition_s : float
        Ramp duration at every joint, s (>= 0, at most the shortest segment).
    current_speed_m_s : float
        Ocean current speed, m/s (>= 0).
    current_direction_deg : float
        Direction the current flows to, deg.
    output_interval_s : float
        Least time between two results rows, s (>= 0; 0: every communication point).
    output_format : str
        "csv" or "binary".
    name : str
        The scenario's name.

    Returns
    -------
    str
        The scenario file's text.

    Raises
    ------
    ValueError
        Naming the argument and its allowed range.
    """
    checks = (("legs", legs, legs >= 1 and int(legs) == legs, "an integer >= 1"),
              ("leg_length_m", leg_length_m, leg_length_m > 0, "> 0"),
              ("spacing_m", spacing_m, spacing_m > 0, "> 0"),
              ("speed_m_s", speed_m_s, speed_m_s > 0, "> 0"),
              ("transition_s", transition_s, transition_s >= 0, ">= 0"),
              ("current_speed_m_s", current_speed_m_s, current_speed_m_s >= 0, ">= 0"),
              ("output_interval_s", output_interval_s, output_interval_s >= 0, ">= 0"),
              ("output_format", output_format, output_format in ("csv", "binary"), '"csv" or "binary"'))
    for arg, value, ok, allowed in checks:
        if not ok or (isinstance(value, float) and not math.isfinite(value)):
            raise ValueError(f"lawnmower: {arg} must be {allowed}, got {value!r}")
    yaw_rate = speed_m_s / (spacing_m / 2.0)                 # rad/s
    leg_time, turn_time = leg_length_m / speed_m_s, math.pi / yaw_rate
    if transition_s > min(leg_time, turn_time):
        raise ValueError(f"lawnmower: transition_s must be <= {min(leg_time, turn_time)!r} s (the shortest "
                         f"segment: a ramp may not run into the next joint), got {transition_s!r}")
    starts, t = [], 0.0
    for k in range(2 * legs - 1):
        starts.append(t)
        t += leg_time if k % 2 == 0 else turn_time
    stop = t
    rate_deg = math.degrees(yaw_rate)
    lines = [
        f"# Lawnmower survey, written by gsfmu.guidance.mission.lawnmower({legs}, {leg_length_m!r}, {spacing_m!r}, "
        f"{speed_m_s!r}, ...).",
        "# Schema, units and defaults: the docstring of src/gsfmu/scenario/scenario.py.",
        f'name = "{name}"',
        f'description = """{legs} legs of {leg_length_m:g} m, {spacing_m:g} m apart, at {speed_m_s:g} m/s and '
        f"{depth_m:g} m depth, joined by 180 deg turns of radius {spacing_m / 2:g} m ({rate_deg:.4g} deg/s), "
        f"alternately to starboard and to port, every joint ramped over {transition_s:g} s"
        + (f"; in a current of {current_speed_m_s:g} m/s to {current_direction_deg:g} deg" if current_speed_m_s
           else "") + f' ({stop / 3600:.2f} h)."""',
        f"stop_time_s = {stop!r}",
        "",
    ]
    for k, t0 in enumerate(starts):
        leg = k % 2 == 0
        r = 0.0 if leg else (rate_deg if (k // 2) % 2 == 0 else -rate_deg)
        what = f"leg {k // 2 + 1}" if leg else f"turn {k // 2 + 1} to {'starboard' if r > 0 else 'port'}"
        lines += [f"[[segment]]                 # {k}: {what}", f"start_s = {t0!r}", f"speed_m_s = {speed_m_s!r}",
                  f"yaw_rate_deg_s = {r!r}", "gamma_deg = 0.0", ""]
    lines += ["[initial]", f"position_m = [0.0, 0.0, {depth_m!r}]", "",
              "[reference]", f"position_m = [0.0, 0.0, {depth_m!r}]", f"course_deg = {course_deg!r}",
              f"transition_s = {transition_s!r}", ""]
    if current_speed_m_s:
        lines += ["[current]", f"speed_m_s = {current_speed_m_s!r}", f"direction_deg = {current_direction_deg!r}", ""]
    # A digital controller at its longest stable sampling period: every step is the controller's
    # max_step for held commands (its gain table's h_max, ~0.25 s), one RK4 step of the plant
    # each; on the 6 h survey 2.4x faster than the variable step, the same max and RMS errors
    # (0.2 mm apart), the trajectories within 6.4 mm (docs/benchmarks.md).
    lines += ["[master]", 'mode = "limit"                # each step the controller\'s max_step (held commands)',
              'input_extrapolation = "hold"  # commands held between communication points, as a digital controller',
              "max_step_s = 0.5", "", "[plant]", "max_substep_s = 0.3           # one RK4 step per communication step",
              "",
              "[output]", f'format = "{output_format}"       # long run: results.f64 (gsfmu.results.files)',
              f"interval_s = {output_interval_s!r}", ""]
    return "\n".join(lines)
