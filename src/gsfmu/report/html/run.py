"""The page of one run's ``report.html`` (:func:`build`), from the files the run wrote (results.csv, summary.json,
steps.csv): the scenario, the figures of merit, where and why a failed run stopped, and
the interactive plots (the paper's Figures 11-19, the master's step sizes)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.formats import exact, readable
from gsfmu.model.params import InputLimits
from gsfmu.report.html.page import Page, axis_ref, cell, esc, table, time_axes
from gsfmu.results.files import read_results
from gsfmu.results.names import by_input
from gsfmu.results.saturation import at_limit
from gsfmu.results.targets import segment_ends

SURFACES = INPUT_NAMES[:4]
COMMAND_ORDER = ("delta_r", "delta_s", "delta_d", "delta_b", "n")      # as the paper's Figs. 17, 18, 19
COMMAND_LABELS = {"delta_r": "rudder delta_r", "delta_s": "stern planes delta_s",
                  "delta_d": "differential planes delta_d", "delta_b": "bow planes delta_b",
                  "n": "propeller n"}
MASTER_UNITS = {"step_s": "s", "min_step_s": "s", "max_step_s": "s", "atol_m": "m", "atol_rad": "rad",
                "atol_m_s": "m/s", "atol_rad_s": "rad/s", "atol_cmd_rad": "rad", "atol_cmd_rpm": "rpm"}
VEHICLE, REFERENCE, JOINT, FAIL = "#1f77b4", "#333333", "#8e24aa", "#e53935"


def read_steps(results_dir: Path, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(start, size) of the accepted and of the rejected steps; from steps.csv, or, where a
    run has none, the accepted steps from the communication points.

    Parameters
    ----------
    results_dir : Path
        A run's results folder.
    t : (n,) array
        Its communication points, s.

    Returns
    -------
    accepted_start, accepted_size, rejected_start, rejected_size : array
        s.
    """
    path = results_dir / "steps.csv"
    if not path.exists():
        return np.asarray(t[:-1]), np.diff(t), np.zeros(0), np.zeros(0)
    with open(path) as fh:
        fh.readline()
        rows = [line.strip().split(",") for line in fh if line.strip()]
    acc = [(float(a), float(h)) for a, h, o in rows if o == "accepted"]
    rej = [(float(a), float(h)) for a, h, o in rows if o == "rejected"]
    a, r = np.array(acc).reshape(-1, 2), np.array(rej).reshape(-1, 2)
    return a[:, 0], a[:, 1], r[:, 0], r[:, 1]


def _limits(summary) -> dict[str, tuple[float, float]]:
    lim = summary.get("input_limits")
    if lim:
        return {k: (float(v[0]), float(v[1])) for k, v in by_input(lim).items()}
    d = InputLimits()
    return dict(zip(INPUT_NAMES, zip(d.lower, d.upper)))


def _display(name: str, values):
    """A command in display units: deg for the surfaces, rpm for the propeller."""
    return np.degrees(values) if name in SURFACES else np.asarray(values)


def _unit(name: str) -> str:
    return "deg" if name in SURFACES else "rpm"


def _joint_shapes(joints, t_stop=None) -> list[dict]:
    """Dotted verticals at the segment joints (and a red one where a failed run stopped)
    across every stacked axis of a time plot."""
    shapes = [{"type": "line", "xref": "x", "yref": "paper", "x0": tj, "x1": tj, "y0": 0, "y1": 1,
               "line": {"color": JOINT, "width": 1, "dash": "dot"}, "name": f"joint {k + 1}"}
              for k, tj in enumerate(joints)]
    if t_stop is not None:
        shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": t_stop, "x1": t_stop, "y0": 0, "y1": 1,
                       "line": {"color": FAIL, "width": 2}, "name": "run stopped"})
    return shapes


def _joint_labels(joints) -> list[dict]:
    return [{"x": tj, "y": 1.0, "xref": "x", "yref": "paper", "text": f"seg {k + 1}", "showarrow": False,
             "yanchor": "bottom", "font": {"size": 10, "color": JOINT}} for k, tj in enumerate(joints)]


def _time_plot(page: Page, plot_id, caption, paper, t_col, series, joints, t_stop, titles, extra=()):
    """Stacked time series: ``series`` [(label, column ref)], one axis each; ``extra`` traces
    (with their own ``yaxis``) drawn over them, with a legend."""
    n = len(series)
    data = [{"type": "scatter", "mode": "lines", "name": label, "x": t_col, "y": y, "xaxis": "x",
             "yaxis": axis_ref(k), "line": {"width": 1.5}} for k, (label, y) in enumerate(series)]
    layout = time_axes(n, titles)
    layout.update(height=150 * n + 90, shapes=_joint_shapes(joints, t_stop), annotations=_joint_labels(joints),
                  showlegend=bool(extra))
    page.plot(plot_id, caption, data + list(extra), layout, paper)


def _failure_banner(summary, t) -> str:
    if summary.get("completed", True):
        reached = summary.get("t_reached_s")
        return (f'<div class="banner ok" id="status">Completed: the run reached the stop time t = '
                f'{readable(reached if reached is not None else summary.get("stop_time_s"))} s.</div>')
    f = summary.get("failure") or {}
    where = []
    if f.get("time") is not None:
        where.append(f"at t = {readable(f['time'], 6)} s")
        seg = _segment_of(summary, f["time"])
        if seg is not None:
            where.append(f"in segment {seg} ({readable(f['time'] - summary['segments'][seg]['t_start_s'], 4)} s after "
                         "its start)")
    if f.get("fmu"):
        where.append(f"in the {f['fmu']} FMU, in {f['function']}, which returned {f['status']}")
    why = f.get("detail") or summary.get("error") or "no reason recorded"
    shown = (f"Results up to t = {readable(float(t[-1]), 6)} s are shown" if len(t) else
             "Nothing was recorded: the run stopped before its first communication point (in initialization)")
    return (f'<div class="banner failed" id="failure"><strong>The run stopped before its end.</strong> '
            f'Where: {esc(", ".join(where) or "unknown")}.<br>Why: <span id="failure-reason">{esc(why)}</span>'
            f'<br>{esc(shown)}; the stop time was {readable(summary.get("stop_time_s"))} s.</div>')


def _provenance(summary) -> str:
    """What the run was made from (summary.json's ``provenance``): the gsfmu version, the
    scenario file and the gain table with their SHA-256, the FMUs' GUIDs."""
    made = summary.get("provenance")
    if not made:
        return '<p class="note" id="provenance">Made from: not recorded in summary.json.</p>'
    scenario, gains = made.get("scenario") or {}, made.get("gain_table") or {}
    if gains.get("embedded"):
        gains_text = f"embedded in {gains.get('path')} ({gains.get('member')})"
    else:
        gains_text = gains.get("path")
    rows = [("gsfmu version", made.get("gsfmu_version"), "provenance.gsfmu_version"),
            ("scenario file", scenario.get("path"), "provenance.scenario.path"),
            ("scenario file SHA-256", scenario.get("sha256"), "provenance.scenario.sha256"),
            ("gain table", gains_text, "provenance.gain_table"),
            ("gain table SHA-256", gains.get("sha256"), "provenance.gain_table.sha256")]
    for name, fmu in (made.get("fmus") or {}).items():
        rows.append((f"{name} FMU GUID ({fmu.get('path')})", fmu.get("guid"), f"provenance.fmus.{name}.guid"))
    return table(["made from", ""], [[f'<td class="text">{esc(what)}</td>', cell(value, key=key)]
                                     for what, value, key in rows], "provenance")


def _segment_of(summary, time) -> int | None:
    segs = summary.get("segments") or []
    for k, s in enumerate(segs):
        if "t_start_s" in s and s["t_start_s"] <= time <= s["t_end_s"]:
            return k
    return None


def _auto_trim(seg, limits) -> dict | None:
    """|command - trim| at a segment's end per input, and the largest as % of its range."""
    if not seg.get("commands_end"):
        return None
    end, trim = by_input(seg["commands_end"]), by_input(seg["trim_commands"])
    diff = {n: end[n] - trim[n] for n in INPUT_NAMES}
    pct = max(abs(diff[n]) / (limits[n][1] - limits[n][0]) for n in INPUT_NAMES) * 100
    return {"diff": diff, "pct": pct}


def _figures_of_merit(summary, sat_time, limits) -> str:
    st = summary["steps"]
    segs = summary["segments"]
    ends = segment_ends(summary)
    reached, met = sum(end.reached for end in ends), sum(end.met for end in ends)
    trims = [a["pct"] for a in (_auto_trim(s, limits) for s in segs) if a]
    rows = [
        ["max |p - p_R|", cell(summary["max_position_error_m"], 1, "m", "max_position_error_m")],
        ["  at time", cell(summary["max_position_error_time_s"], 1, "s", "max_position_error_time_s")],
        ["RMS |p - p_R| over time", cell(summary["rms_position_error_m"], 1, "m", "rms_position_error_m")],
        ["segment ends within their target", cell(f"{met} of {len(segs)}" + (
            f" ({len(segs) - reached} not reached)" if reached < len(segs) else ""))],
        ["largest auto-trim error at a segment end (% of the input's range)",
         cell(max(trims) if trims else None, 1, "%")],
    ]
    rows += [[f"doStep calls, {name}", cell(n, 1, "", f"steps.dostep_calls.{name}")]
             for name, n in st["dostep_calls"].items()]
    rows += [["accepted steps", cell(st["accepted"], 1, "", "steps.accepted")],
             ["rejected steps", cell(st["rejected"], 1, "", "steps.rejected")],
             ["communication step min / mean / max",
              "<td>" + " / ".join(f'<span data-key="steps.{k}" data-value="{esc(exact(st[k]))}">'
                                  f"{readable(st[k])}</span>" for k in ("h_min_s", "h_mean_s", "h_max_s")) + " s</td>"],
             ["wall time", cell(summary["wall_time_s"], 1, "s", "wall_time_s")],
             ["real-time factor", cell(summary["realtime_factor"], 1, "x", "realtime_factor", digits=3)]]
    rows += [[f"time at a limit, {COMMAND_LABELS[n]}", cell(sat_time[n], 1, "s")] for n in COMMAND_ORDER]
    return table(["figure of merit", "value"], [[f'<td class="text">{esc(r[0])}</td>', r[1]] for r in rows],
                 "figures-of-merit")


def _segment_table(summary, limits) -> str:
    rows = []
    for (k, s), end in zip(enumerate(summary["segments"]), segment_ends(summary)):
        e, target = end.error, end.target
        verdict = "not reached" if not end.reached else "met" if end.met else "missed"
        trim = _auto_trim(s, limits)
        trim_text = "-" if trim is None else ", ".join(
            f"{n} {readable(_display(n, trim['diff'][n]), 2)}" for n in INPUT_NAMES) + f" ({readable(trim['pct'], 2)} %)"
        rows.append([f'<td class="text">{k}</td>', cell(s.get("t_start_s"), 1, "s"), cell(s["t_end_s"], 1, "s"),
                     cell(s.get("speed_m_s"), 1, "m/s"), cell(s.get("yaw_rate_deg_s"), 1, "deg/s"),
                     cell(s.get("gamma_deg"), 1, "deg"),
                     cell(e, 100, "cm", f"segments.{k}.position_error_end_m"),
                     cell(target, 100, "cm", f"segments.{k}.end_error_target_m"),
                     f'<td class="{"met" if verdict == "met" else "miss"}">{verdict}</td>',
                     f'<td class="text wrap">{esc(trim_text)}</td>'])
    return table(["segment", "start", "end", "V", "yaw rate", "gamma", "|p - p_R| at the end", "target",
                  "", "auto-trim error at the end: command - trim (deg, rpm)"], rows, "segments")


def _settings_tables(summary) -> str:
    master = summary.get("master", {})
    m_rows = [[f'<td class="text">{esc(k)}</td>', cell(v, 1, MASTER_UNITS.get(k, ""))] for k, v in master.items()]
    out = "<h3>Master settings</h3>" + table(["setting", "value"], m_rows, "master-settings")
    params = summary.get("fmu_parameters") or {}
    for fmu in ("plant", "controller"):
        if fmu in params:
            rows = [[f'<td class="text">{esc(k)}</td>', cell(v)] for k, v in params[fmu].items()]
            out += (f"<details><summary>{'Plant' if fmu == 'plant' else 'Controller'} FMU parameters "
                    f"({len(rows)})</summary>" + table(["parameter", "value (SI)"], rows, f"{fmu}-parameters")
                    + "</details>")
    return out


def build(results_dir, folder=None) -> Page:
    """The run report's page, from ``results_dir``'s summary.json, results.csv and steps.csv.

    Parameters
    ----------
    results_dir : str or path-like
        A run's results folder.
    folder : str or path-like, optional
        The folder the page names (default: ``results_dir``).

    Returns
    -------
    Page
    """
    results_dir = Path(results_dir)
    summary = json.loads((results_dir / "summary.json").read_text())
    from gsfmu.results.files import decimated, results_path
    full = read_results(results_path(results_dir))
    # Plots of long runs: <= ~20k points a trace, |p - p_R|'s extremes kept; the actuator
    # limit intervals are taken from every row.
    d = decimated(full)
    t = d["time"]
    limits = _limits(summary)
    t_last = float(t[-1]) if len(t) else 0.0
    joints = [s["t_start_s"] for s in summary["segments"][1:] if "t_start_s" in s and s["t_start_s"] <= t_last]
    failed = not summary.get("completed", True)
    f = summary.get("failure") or {}
    t_stop = (f.get("time") if f.get("time") is not None else (float(t[-1]) if len(t) else 0.0)) if failed else None

    page = Page(f"gsfmu run: {summary['scenario']}")
    page.heading(f"Run of {summary['scenario']}", summary.get("description"),
                 f"Scenario file: {summary.get('source', '-')}; results folder: {Path(folder or results_dir).resolve()}.")
    page.add(_provenance(summary))
    page.add(_failure_banner(summary, t))

    commands = {n: d[f"controller.cmd.{n}"] for n in INPUT_NAMES}
    intervals = {n: at_limit(full["time"], full[f"controller.cmd.{n}"], *limits[n], n) for n in INPUT_NAMES}
    del full
    sat_time = {n: sum(a.duration for a in intervals[n]) for n in INPUT_NAMES}
    page.add("<h2>Figures of merit</h2>" + _figures_of_merit(summary, sat_time, limits))
    page.add("<h2>Scenario: segments (Table I of the paper)</h2>" + _segment_table(summary, limits))
    page.add('<p class="note">Auto-trim error: the controller is never given the trim inputs; its integrators '
             "must find them. Shown: command minus the trim solver's input at each segment end.</p>")
    page.add(_settings_tables(summary))
    page.add("<h2>Plots</h2><p class=\"note\">Drag to rotate (3-D) or zoom; double-click to reset. Dotted "
             "verticals: segment joints" + ("; red: where the run stopped" if failed else "") + ".</p>")
    _plots(page, d, t, summary, joints, t_stop, commands, intervals, limits, results_dir)
    return page


def _plots(page, d, t, summary, joints, t_stop, commands, intervals, limits, results_dir) -> None:
    tc = page.column("t", t)
    i_joint = [int(np.argmin(np.abs(t - tj))) for tj in joints if len(t) and tj <= t[-1]]

    def joints_marker(x, y, z=None):
        m = {"mode": "markers", "name": "segment joints", "marker": {"color": JOINT, "size": 6},
             "x": [float(x[i]) for i in i_joint], "y": [float(y[i]) for i in i_joint],
             "text": [f"joint {k + 1}" for k in range(len(i_joint))]}
        if z is not None:
            m.update(type="scatter3d", z=[float(z[i]) for i in i_joint])
        else:
            m["type"] = "scatter"
        return m

    ry, rx, rz = d["reference.ref.p.y"], d["reference.ref.p.x"], -d["reference.ref.p.z"]
    vy, vx, vz = d["plant.p.y"], d["plant.p.x"], -d["plant.p.z"]
    line3 = {"type": "scatter3d", "mode": "lines"}
    page.plot("plot-3d", "Reference and observed trajectory, 3-D, true scale (east, north, up)", [
        {**line3, "name": "reference", "x": page.column("ref.y", ry), "y": page.column("ref.x", rx),
         "z": page.column("ref.up", rz), "line": {"color": REFERENCE, "width": 3, "dash": "dash"}},
        {**line3, "name": "vehicle", "x": page.column("p.y", vy), "y": page.column("p.x", vx),
         "z": page.column("p.up", vz), "line": {"color": VEHICLE, "width": 4}},
        joints_marker(ry, rx, rz)],
        {"height": 650, "scene": {"aspectmode": "data", "xaxis": {"title": {"text": "east y (m)"}},
                                  "yaxis": {"title": {"text": "north x (m)"}},
                                  "zaxis": {"title": {"text": "up -z (m)"}}}}, "Fig. 12",
        "Equal scale on all three axes: a metre is a metre in every direction.")
    line = {"type": "scatter", "mode": "lines"}
    page.plot("plot-horizontal", "Reference and observed trajectory, horizontal plane", [
        {**line, "name": "reference", "x": page.column("ref.y", ry), "y": page.column("ref.x", rx),
         "line": {"color": REFERENCE, "dash": "dash"}},
        {**line, "name": "vehicle", "x": page.column("p.y", vy), "y": page.column("p.x", vx),
         "line": {"color": VEHICLE}},
        joints_marker(ry, rx)],
        {"height": 600, "xaxis": {"title": {"text": "east y (m)"}},
         "yaxis": {"title": {"text": "north x (m)"}, "scaleanchor": "x", "scaleratio": 1}}, "Fig. 11")

    col = page.column
    _time_plot(page, "plot-errors", "Position errors (vehicle - reference, NED)", "Fig. 13", tc,
               [(f"{a} error", col(f"error.{a}", d[f"error.{a}"])) for a in "xyz"]
               + [("|p - p_R|", col("error.position", d["error.position"]))], joints, t_stop,
               ["x error (m)", "y error (m)", "z error (m)", "|p - p_R| (m)"])
    _time_plot(page, "plot-linear-velocities", "Linear velocities (body)", "Fig. 14", tc,
               [(a, col(f"nu.{a}", d[f"plant.nu.{a}"])) for a in "uvw"], joints, t_stop,
               [f"{a} (m/s)" for a in "uvw"])
    _time_plot(page, "plot-angular-velocities", "Angular velocities (body)", "Fig. 15", tc,
               [(a, col(f"nu.{a}", np.degrees(d[f"plant.nu.{a}"]))) for a in "pqr"], joints, t_stop,
               [f"{a} (deg/s)" for a in "pqr"])
    psi_ref = np.unwrap(d["reference.ref.psi"]) if len(t) else np.zeros(0)
    psi = psi_ref + (np.angle(np.exp(1j * (d["plant.lambda.psi"] - psi_ref))) if len(t) else 0.0)
    _time_plot(page, "plot-angles", "Euler angles", "Fig. 16", tc,
               [("roll", col("phi", np.degrees(d["plant.lambda.phi"]))),
                ("pitch", col("theta", np.degrees(d["plant.lambda.theta"]))), ("yaw", col("psi", np.degrees(psi)))],
               joints, t_stop, ["roll (deg)", "pitch (deg)", "yaw (deg)"],
               extra=[{"type": "scatter", "mode": "lines", "name": "reference yaw", "x": tc,
                       "y": col("ref.psi", np.degrees(psi_ref)), "xaxis": "x", "yaxis": axis_ref(2),
                       "line": {"width": 1, "dash": "dash", "color": REFERENCE}}])
    _commands_plot(page, tc, float(t[-1]) if len(t) else 0.0, summary, commands, intervals, limits, joints, t_stop)
    _steps_plot(page, results_dir, t, summary, joints, t_stop)


def _commands_plot(page, tc, t_last, summary, commands, intervals, limits, joints, t_stop) -> None:
    n = len(COMMAND_ORDER)
    data, shapes = [], _joint_shapes(joints, t_stop)
    for k, name in enumerate(COMMAND_ORDER):
        ax = axis_ref(k)
        data.append({"type": "scatter", "mode": "lines", "name": COMMAND_LABELS[name], "x": tc,
                     "y": page.column(f"cmd.{name}", _display(name, commands[name])), "xaxis": "x", "yaxis": ax,
                     "line": {"width": 1.5, "color": VEHICLE}})
        xs, ys = [], []
        for s in summary["segments"]:
            if "t_start_s" in s and s["t_start_s"] <= t_last:
                v = float(_display(name, by_input(s["trim_commands"])[name]))
                xs += [s["t_start_s"], min(s["t_end_s"], t_last), None]
                ys += [v, v, None]
        data.append({"type": "scatter", "mode": "lines", "name": f"trim {name}", "x": xs, "y": ys, "xaxis": "x",
                     "yaxis": ax, "line": {"width": 1, "dash": "dash", "color": "#ff9800"}})
        for limit in limits[name]:
            v = float(_display(name, limit))
            shapes.append({"type": "line", "xref": "x domain", "yref": ax, "x0": 0, "x1": 1, "y0": v, "y1": v,
                           "line": {"color": FAIL, "width": 1, "dash": "dash"}, "name": f"{name} limit"})
        for a in intervals[name]:
            shapes.append({"type": "rect", "xref": "x", "yref": f"{ax} domain", "x0": a.start, "x1": a.end,
                           "y0": 0, "y1": 1, "fillcolor": FAIL, "opacity": 0.18, "line": {"width": 0},
                           "layer": "below", "name": f"{name} at its {a.side} limit"})
    layout = time_axes(n, [f"{name} ({_unit(name)})" for name in COMMAND_ORDER])
    layout.update(height=150 * n + 90, shapes=shapes, annotations=_joint_labels(joints), showlegend=False)
    page.plot("plot-commands", "Commands (blue), their trims per segment (orange dashes) and actuator limits "
              "(red dashes); shaded: time at a limit", data, layout, "Figs. 17-19")


def _steps_plot(page, results_dir, t, summary, joints, t_stop) -> None:
    a_t, a_h, r_t, r_h = read_steps(results_dir, t)
    from gsfmu.results.files import decimation_indices
    keep = decimation_indices(len(a_t), a_h)             # long runs: the step sizes' extremes kept
    a_t, a_h = a_t[keep], a_h[keep]
    keep = decimation_indices(len(r_t), r_h)
    r_t, r_h = r_t[keep], r_h[keep]
    data = [{"type": "scatter", "mode": "lines+markers", "name": f"accepted ({len(a_t)})",
             "x": page.column("steps.accepted.t", a_t), "y": page.column("steps.accepted.h", a_h),
             "marker": {"size": 3}, "line": {"width": 1, "shape": "hv"}},
            {"type": "scatter", "mode": "markers", "name": f"rejected ({len(r_t)})",
             "x": page.column("steps.rejected.t", r_t), "y": page.column("steps.rejected.h", r_h),
             "marker": {"symbol": "x", "size": 7, "color": FAIL}}]
    layout = {"height": 380, "xaxis": {"title": {"text": "time (s): start of the step"}},
              "yaxis": {"title": {"text": "communication step (s)"}, "type": "log"},
              "shapes": _joint_shapes(joints, t_stop), "annotations": _joint_labels(joints)}
    mode = summary.get("master", {}).get("mode", "")
    page.plot("plot-steps", f"Communication step size over time (master: {mode})", data, layout,
              note="A rejected step was tried from its start time with the size shown, undone and retried smaller.")

