"""What the command line prints: trims, the design table, the master's summary line, the
segment ends of a run, the grids (for the subcommand modules of :mod:`gsfmu.cli`)."""
from __future__ import annotations

import math

from gsfmu.control.design import GRIDS
from gsfmu.conventions import INPUT_NAMES
from gsfmu.model.trim import Trim


def format_trim(tr: Trim) -> str:
    """A trim as ``gsfmu trim`` prints it, in paper units.

    Parameters
    ----------
    tr : Trim
        The trim.

    Returns
    -------
    str
    """
    e = tr.eta
    lines = [f"Trim of the helix V = {e.speed:g} m/s, yaw rate = {math.degrees(e.yaw_rate):g} deg/s, "
             f"gamma = {math.degrees(e.gamma):g} deg   (scaled residual {tr.residual:.1e})"]
    names = ("u", "v", "w")
    lines += [f"  {n:<8}{x:12.5f}  m/s" for n, x in zip(names, tr.v)]
    lines += [f"  {n:<8}{math.degrees(x):12.5f}  deg/s" for n, x in zip(("p", "q", "r"), tr.omega)]
    lines += [f"  {'phi':<8}{math.degrees(tr.phi):12.5f}  deg",
              f"  {'theta':<8}{math.degrees(tr.theta):12.5f}  deg",
              f"  {'alpha':<8}{math.degrees(tr.alpha):12.5f}  deg",
              f"  {'beta':<8}{math.degrees(tr.beta):12.5f}  deg"]
    for name, x in zip(INPUT_NAMES, tr.inputs):
        lines.append(f"  {name:<8}{x:12.3f}  rpm" if name == "n" else
                     f"  {name:<8}{math.degrees(x):12.5f}  deg")
    return "\n".join(lines)


def design_table_text(table) -> str:
    """The per-point table ``gsfmu design`` prints: the posterior checks, h_max per coupling,
    the implemented loop's command bandwidths (min over x, y, z; roll) and peak (max), and the
    disk margin at the plant input (multi-loop; the smallest loop-at-a-time one).

    Parameters
    ----------
    table : GainTable
        A designed table (with h_max and command responses).

    Returns
    -------
    str
    """
    head = [f"{'V':>5} {'yaw rate':>9} {'gamma':>7} {'gamma_LMI':>10} {'||T||inf':>9} {'min zeta':>9} "
            f"{'slowest':>8} {'fastest':>8} {'cond K3':>9} {'h_max':>6} {'h_max':>6} {'bw p':>6} {'bw phi':>6} "
            f"{'peak':>5} {'disk':>5} {'loop':>5} {'solve s':>8}",
            f"{'m/s':>5} {'deg/s':>9} {'deg':>7} {'':>10} {'':>9} {'':>9} {'rad/s':>8} {'rad/s':>8} {'':>9} "
            f"{'held':>6} {'extrap':>6} {'rad/s':>6} {'rad/s':>6} {'':>5} {'marg':>5} {'disk':>5} {'':>8}",
            f"{'':>5} {'':>9} {'':>7} {'':>10} {'':>9} {'':>9} {'':>8} {'':>8} {'':>9} {'s':>6} {'s':>6}"]
    rows = []
    for rec in table.points:
        V, yr, g = rec["eta"]
        hm = rec.get("h_max", {})
        cr = rec.get("command_response", {}).get("implemented")
        bw_p, bw_phi, peak = ((min(cr["bandwidth"][:3]), cr["bandwidth"][3], max(cr["peak"])) if cr
                              else (math.nan,) * 3)
        mg = rec.get("margins")
        disk, loop = ((mg["disk_margin"], min(m["disk_margin"] for m in mg["loops"])) if mg else (math.nan,) * 2)
        rows.append(f"{V:5.2f} {math.degrees(yr):9.2f} {math.degrees(g):7.2f} {rec['gamma_bound']:10.4f} "
                    f"{rec['hinf_norm']:9.4f} {rec['min_damping']:9.3f} {rec['slowest_pole']:8.3f} "
                    f"{rec['fastest_pole']:8.3f} {rec['cond_K3']:9.3g} {hm.get('held', math.nan):6.3f} "
                    f"{hm.get('extrapolated', math.nan):6.3f} {bw_p:6.2f} {bw_phi:6.2f} {peak:5.2f} "
                    f"{disk:5.2f} {loop:5.2f} {rec['solve_time']:8.1f}")
    return "\n".join(head + rows + [_solver_text(table.points)])


def _solver_text(points) -> str:
    """Which solver made the points (a record without "solver": Clarabel), and every fallback."""
    made = {}
    for rec in points:
        made[rec.get("solver", "clarabel")] = made.get(rec.get("solver", "clarabel"), 0) + 1
    text = "solved by " + ", ".join(f"{name} at {n} of {len(points)} points" for name, n in made.items())
    mirrored = sum("mirror_of" in rec for rec in points)
    if mirrored:
        text += f" ({mirrored} of them mirrored from the point at the opposite yaw rate)"
    falls = [f"{rec['index']}: {rec['fallback']}" for rec in points if rec.get("fallback") and "mirror_of" not in rec]
    return text + "".join(f"\n  fallback at {f}" for f in falls)


def point_text(V, yr, g) -> str:
    """An operating point in words.

    Parameters
    ----------
    V : float
        Speed, m/s.
    yr : float
        Yaw rate, deg/s.
    g : float
        Flight-path angle, deg.

    Returns
    -------
    str
    """
    return f"V={V:g} m/s, yaw rate={yr:g} deg/s, gamma={g:g} deg"


SEGMENT_ROWS = 12          # segment ends ``gsfmu run`` prints in full; a longer mission shows its largest


def segment_end_lines(segments: list[dict], limit: int = SEGMENT_ROWS) -> list[str]:
    """The console table of |p - p_R| at each segment end (summary.json's ``segments``): a row
    per segment for up to ``limit`` segments; for more, the ``limit`` largest errors in time
    order with their segment index, then one line on the others (how many, their largest,
    how many were not reached) pointing to summary.json for the full table.

    Parameters
    ----------
    segments : list of dict
        summary.json's ``segments`` (``t_end_s``, ``position_error_end_m``, m or None).
    limit : int
        The most rows printed.

    Returns
    -------
    list of str
    """
    def error(seg, spec: str = ".4f") -> str:
        e = seg["position_error_end_m"]
        return f"{e:10{spec}}" if e is not None else f"{'-':>10}"
    if len(segments) <= limit:
        return [f"{'segment end':>12} {'|p - p_R|':>10}   (m)"] + [f"{seg['t_end_s']:12.1f} {error(seg)}"
                                                                  for seg in segments]
    reached = [k for k, seg in enumerate(segments) if seg["position_error_end_m"] is not None]
    shown = sorted(sorted(reached, key=lambda k: -segments[k]["position_error_end_m"])[:limit])
    others = [seg for k, seg in enumerate(segments) if k not in set(shown)]
    rest = [seg["position_error_end_m"] for seg in others if seg["position_error_end_m"] is not None]
    lines = [f"the {len(shown)} largest of {len(segments)} segment-end errors:",
             f"{'segment':>8} {'end (s)':>10} {'|p - p_R|':>10}   (m)"]
    lines += [f"{k:8d} {segments[k]['t_end_s']:10.1f} {error(segments[k], '.4g')}" for k in shown]
    parts = [f"the other {len(others)} segment end{'s' if len(others) != 1 else ''}"]
    if rest:
        parts.append(f"{'at most ' if len(rest) > 1 else ''}{max(rest):.3g} m")
    if len(rest) < len(others):
        parts.append(f"{len(others) - len(rest)} not reached")
    return lines + [", ".join(parts[:2]) + "".join(f"; {p}" for p in parts[2:])
                    + " (every segment end: summary.json, \"segments\")"]


def master_line(mode: str, steps: dict, wall: float, realtime) -> str:
    """The master's statistics in words.

    Parameters
    ----------
    mode : str
        "fixed", "variable" or "limit".
    steps : dict
        summary.json's ``steps``.
    wall : float
        Wall time, s.
    realtime : float or None
        Real-time factor.

    Returns
    -------
    str
    """
    calls = ", ".join(f"{k} {v}" for k, v in steps["dostep_calls"].items())
    rt = "" if realtime is None or not math.isfinite(realtime) else f", {realtime:.0f}x real time"
    kind = {"fixed": "fixed step", "limit": "step at the controller's max_step"}.get(mode, "variable step")
    return (f"master ({kind}): {steps['accepted']} steps accepted, "
            f"{steps['rejected']} rejected; step size {steps['h_min_s']:.4g} to {steps['h_max_s']:.4g} s "
            f"(mean {steps['h_mean_s']:.4g} s); doStep calls: {calls}; wall time {wall:.1f} s{rt}")


def grid_text(name: str) -> str:
    """A named grid of :data:`gsfmu.control.design.GRIDS` in words: its size and axes.

    Parameters
    ----------
    name : str
        The grid.

    Returns
    -------
    str
    """
    speeds, yaw_rates, gammas = GRIDS[name]
    n = len(speeds) * len(yaw_rates) * len(gammas)
    join = ", ".join
    return (f"{name}: {n} points, V {join(f'{v:g}' for v in speeds)} m/s x yaw rate "
            f"{join(f'{v:g}' for v in yaw_rates)} deg/s x gamma {join(f'{v:g}' for v in gammas)} deg")


def reference_comparison_text(table) -> str:
    """How far a fresh design is from the shipped reference table designed from the same
    inputs (gsfmu.control.reference_tables), or that there is none.

    Parameters
    ----------
    table : GainTable
        The fresh design.

    Returns
    -------
    str
        One line.
    """
    from gsfmu.control.reference_tables import compare_tables, reference_for
    from gsfmu.control.schedule import GainTable
    path = reference_for(table.speeds, table.yaw_rates, table.gammas, table.spec, table.actuators)
    if path is None:
        return "no reference gain table was designed from these inputs (grid, specification, plant, vehicle)"
    ref = GainTable.load(path)
    cmp = compare_tables(table, ref)
    checks = "; ".join(f"{who}: " + ("all posterior checks pass" if not fails else "; ".join(fails[:3]))
                       for who, fails in cmp["checks"].items())
    machine = ref.meta.get("machine", {}).get("cpu", "an unrecorded machine")
    return (f"against the reference {path.name} (designed on {machine}): max relative gain difference "
            f"{cmp['max_rel_gain_difference']:.2g}, h_max {cmp['max_rel_h_max_difference']:.2g}; {checks}")


def paper_points_text() -> str:
    """The axes of the paper's six design points (section 7.1), GRIDS["paper"], in words.

    Returns
    -------
    str
    """
    speeds, yaw_rates, gammas = GRIDS["paper"]
    join = ", ".join
    return (f"V = {join(f'{v:g}' for v in speeds)} m/s; yaw rate {join(f'{v:g}' for v in yaw_rates)} deg/s; "
            f"gamma {join(f'{v:g}' for v in gammas)} deg")
