"""The page of a campaign's ``report.html`` (:func:`build`), from the files it wrote (runs.csv, campaign.json): what was
varied, the failure criteria, percentiles, failures by cause, each varied quantity against
the figures of merit (the most influential first, by Spearman rank correlation), the
distributions and the sortable run table."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from gsfmu.formats import readable
from gsfmu.report.html.page import Page, cell, esc, table

# The figures of merit a varied quantity is plotted against: (runs.csv column, label, unit).
MERITS = (("max_position_error_m", "max |p - p_R|", "m"),
          ("end_error_max_m", "largest end-of-segment |p - p_R|", "m"),
          ("max_saturation_s", "longest time at an actuator limit", "s"))
CRITERIA = {"max_position_error": ("failure.max_position_error_m", "m", "lost track: |p - p_R| above it at any time"),
            "end_error": ("failure.end_error_m", "m", "not back on the path: |p - p_R| at a segment end above it"),
            "max_saturation": ("failure.max_saturation_s", "s",
                               "a command at its actuator limit longer than this (unset: a warning only)")}
MAX_TABLE_ROWS = 5000
OK_COLOR = "#1f77b4"
CAUSE_COLORS = ("#e53935", "#fb8c00", "#8e24aa", "#6d4c41", "#00897b", "#c0ca33", "#3949ab")
TABLE_COLUMNS = ("status", "cause", "max_position_error_m", "end_error_max_m", "rms_position_error_m",
                 "max_saturation_s", "saturated_input", "t_reached_s", "warning", "reason")


def read_runs(path) -> list[dict]:
    """runs.csv as dicts; numbers as floats, empty cells as None.

    Parameters
    ----------
    path : str or path-like
        A runs.csv.

    Returns
    -------
    list of dict
    """
    def value(text):
        if text == "":
            return None
        try:
            return float(text)
        except ValueError:
            return text
    with open(path, newline="") as fh:
        return [{k: value(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def first_cause(row) -> str:
    """The first failure cause of a run's row ("failed" if it names none).

    Parameters
    ----------
    row : dict
        A row of runs.csv.

    Returns
    -------
    str
    """
    return str(row.get("cause") or "").split("; ")[0] or "failed"


def rank_correlations(rows, quantities) -> dict[str, dict[str, float | None]]:
    """Spearman's rho of every varied quantity with every figure of merit over the runs that
    have both (None where fewer than 3 runs do or either side is constant).

    Parameters
    ----------
    rows : list of dict
        The runs.
    quantities : iterable of str
        The varied quantities.

    Returns
    -------
    dict of str to dict of str to float or None
        {quantity: {figure of merit: rho}}.
    """
    from scipy.stats import spearmanr
    out = {}
    for q in quantities:
        out[q] = {}
        for key, _, _ in MERITS:
            pairs = [(r[q], r[key]) for r in rows if isinstance(r.get(q), float) and isinstance(r.get(key), float)
                     and math.isfinite(r[q]) and math.isfinite(r[key])]
            x, y = (np.array(v) for v in zip(*pairs)) if len(pairs) >= 3 else (np.zeros(0), np.zeros(0))
            if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                out[q][key] = None
            else:
                out[q][key] = float(spearmanr(x, y).statistic)
    return out


def influence_order(rho) -> list[str]:
    """The varied quantities, the one with the largest |rho| (over the figures of merit) first.

    Parameters
    ----------
    rho : dict
        As from :func:`rank_correlations`.

    Returns
    -------
    list of str
    """
    return sorted(rho, key=lambda q: -max((abs(v) for v in rho[q].values() if v is not None), default=-1.0))


def _side_by_side(n: int, gap: float = 0.07) -> dict:
    w = (1.0 - gap * (n - 1)) / n
    layout = {}
    for k in range(n):
        sfx = str(k + 1) if k else ""
        layout[f"xaxis{sfx}"] = {"domain": [k * (w + gap), k * (w + gap) + w], "anchor": f"y{sfx}"}
        layout[f"yaxis{sfx}"] = {"anchor": f"x{sfx}"}
    return layout


def _scatter_by_status(page, rows, x_of, key, axis: int, causes, shown: set) -> list[dict]:
    """Runs as points: ok ones in one trace, failed ones in one trace per first cause."""
    sfx = str(axis + 1) if axis else ""
    groups = [("ok", OK_COLOR, [r for r in rows if r.get("status") == "ok"])]
    groups += [(c, CAUSE_COLORS[i % len(CAUSE_COLORS)],
                [r for r in rows if r.get("status") != "ok" and first_cause(r) == c]) for i, c in enumerate(causes)]
    traces = []
    for name, color, members in groups:
        members = [r for r in members if isinstance(r.get(key), float) and math.isfinite(r[key])]
        traces.append({"type": "scatter", "mode": "markers", "name": name if name == "ok" else f"failed: {name}",
                       "legendgroup": name, "showlegend": name not in shown, "xaxis": f"x{sfx}", "yaxis": f"y{sfx}",
                       "x": [x_of(r) for r in members], "y": [r[key] for r in members],
                       "text": [f"run {int(r['index'])}" for r in members],
                       "marker": {"color": color, "size": 7 if name == "ok" else 10,
                                  "symbol": "circle" if name == "ok" else "x"}})
        shown.add(name)
    return traces


def build(results_dir, folder=None) -> Page:
    """The campaign report's page, from ``results_dir``'s campaign.json and runs.csv.

    Parameters
    ----------
    results_dir : str or path-like
        A campaign results folder.
    folder : str or path-like, optional
        The folder the page stands for (the page names no folder; accepted as for a run).

    Returns
    -------
    Page
    """
    results_dir = Path(results_dir)
    agg = json.loads((results_dir / "campaign.json").read_text())
    rows = read_runs(results_dir / "runs.csv")
    quantities = list(agg.get("grid", {})) + list(agg.get("random", {}))
    units = agg.get("quantities", {})
    causes = [c for c in agg.get("failures_by_cause", {})]
    for r in rows:                                   # causes not in campaign.json (older files)
        if r.get("status") != "ok" and first_cause(r) not in causes:
            causes.append(first_cause(r))

    page = Page(f"gsfmu campaign: {agg['campaign']}")
    page.heading(f"Campaign {agg['campaign']}", agg.get("description"),
                 f"Base scenario: {agg.get('scenario')}; campaign file: {agg.get('source')}; seed {agg.get('seed')}, "
                 f"{agg.get('samples')} random draw(s) per grid point.")
    status = "failed" if agg["failed"] else "ok"
    page.add(f'<div class="banner {status}" id="status">{agg["runs"]} runs: {agg["ok"]} ok, '
             f'<strong>{agg["failed"]} failed</strong>, {agg["completed"]} reached the stop time; '
             f'{agg.get("warnings", 0)} with a saturation warning.</div>')
    page.add("<h2>What was varied</h2>" + _varied_table(agg, units))
    page.add("<h2>When a run fails</h2>" + _criteria_table(agg))
    page.add("<h2>Percentiles over the runs that reached the stop time</h2>" + _percentile_table(agg))
    _failures(page, agg, rows, quantities, causes)
    _influence(page, rows, quantities, units, causes)
    _distributions(page, rows, agg, causes)
    shown = sorted(rows, key=lambda r: -(r.get("max_position_error_m") or 0))[:MAX_TABLE_ROWS] \
        if len(rows) > MAX_TABLE_ROWS else rows
    columns = ["index"] + quantities + list(TABLE_COLUMNS)
    body = [[cell(int(r["index"]))] + [cell(r.get(c), cls="text" if c in ("warning", "reason", "cause") else "")
                                       for c in columns[1:]] for r in shown]
    page.add("<h2>Runs</h2><p class=\"note\">Click a column header to sort." + (
        f" The {MAX_TABLE_ROWS} worst of {len(rows)} runs by max |p - p_R|; all are in runs.csv."
        if len(rows) > MAX_TABLE_ROWS else "") + "</p>"
        + '<div class="scroll">' + table(columns, body, "runs", sortable=True) + "</div>")
    return page


def _varied_table(agg, units) -> str:
    rows = []
    for q, values in agg.get("grid", {}).items():
        rows.append([f'<td class="text">{esc(q)}</td>', cell(units.get(q, "")), cell("grid"),
                     f'<td class="text wrap">{esc(", ".join(readable(v) for v in values))}</td>'])
    for q, dist in agg.get("random", {}).items():
        kind, (a, b) = next(iter(dist.items()))
        text = f"uniform on [{readable(a)}, {readable(b)}]" if kind == "uniform" else f"normal, mean {readable(a)}, std {readable(b)}"
        rows.append([f'<td class="text">{esc(q)}</td>', cell(units.get(q, "")), cell("random"),
                     f'<td class="text">{esc(text)}</td>'])
    if not rows:
        return "<p>Nothing: every run is the base scenario.</p>"
    return table(["quantity", "unit", "how", "values"], rows, "varied")


def _criteria_table(agg) -> str:
    rows = []
    for field, value in agg.get("failure_criteria", {}).items():
        key, unit, meaning = CRITERIA.get(field, (field, "", ""))
        rows.append([f'<td class="text">{esc(key)}</td>', cell(value, 1, unit, f"failure_criteria.{field}"),
                     f'<td class="text wrap">{esc(meaning)}</td>'])
    return table(["criterion", "value", "a run fails when"], rows, "failure-criteria") + \
        '<p class="note">A run also fails when an FMU call fails or a value becomes non-finite.</p>'


def _percentile_table(agg) -> str:
    stats = agg.get("errors_over_completed_runs", {})
    labels = [("max_position_error_m", "max |p - p_R| (m)"), ("rms_position_error_m", "RMS |p - p_R| (m)"),
              ("end_error_max_m", "largest end-of-segment |p - p_R| (m)"),
              ("max_saturation_s", "longest time at an actuator limit (s)")]
    rows = [(label, f"errors_over_completed_runs.{key}", stats.get(key)) for key, label in labels]
    rows += [(f"end of segment {k} |p - p_R| (m)", f"errors_over_completed_runs.end_error_by_segment_m.{k}", s)
             for k, s in enumerate(stats.get("end_error_by_segment_m", []))]
    cols = ("n", "min", "mean", "p50", "p90", "p95", "p99", "max")
    body = [[f'<td class="text">{esc(label)}</td>'] + [cell(s.get(c) if s else None, key=f"{key}.{c}") for c in cols]
            for label, key, s in rows]
    return table(["figure of merit"] + list(cols), body, "percentiles")


def _failures(page, agg, rows, quantities, causes) -> None:
    page.add("<h2>Failures</h2>")
    failed = [r for r in rows if r.get("status") != "ok"]
    if not failed:
        page.add('<p id="no-failures">No run failed.</p>')
        return
    labels = agg.get("causes", {})
    counts = agg.get("failures_by_cause") or {c: sum(first_cause(r) == c for r in failed) for c in causes}
    page.plot("plot-failure-causes", "Failed runs by cause (a run can fail for several)", [
        {"type": "bar", "orientation": "h", "name": "failed runs", "y": [labels.get(c, c) for c in counts],
         "x": list(counts.values()), "text": list(counts), "textposition": "auto", "width": 0.6,
         "hovertemplate": "%{y}: %{x} runs<extra></extra>",
         "marker": {"color": [CAUSE_COLORS[causes.index(c) % len(CAUSE_COLORS)] if c in causes else "#999"
                              for c in counts]}}],
        {"height": 140 + 50 * len(counts), "margin": {"l": 420, "r": 20, "t": 20, "b": 50},
         "xaxis": {"title": {"text": "runs"}, "dtick": 1}, "yaxis": {"automargin": True}})
    body = [[cell(int(r["index"])), cell(r.get("cause"), cls="text"),
             f'<td class="text wrap">{esc(r.get("reason") or "")}</td>']
            + [cell(r.get(q)) for q in quantities] for r in failed]
    page.add('<div class="scroll">' + table(["run", "cause", "reason"] + quantities, body, "failures", sortable=True)
             + "</div>")


def _influence(page, rows, quantities, units, causes) -> None:
    page.add("<h2>What the varied quantities do</h2>")
    if not quantities:
        page.add("<p>The campaign varies nothing.</p>")
        return
    rho = rank_correlations(rows, quantities)
    order = influence_order(rho)
    body = [[f'<td class="text">{esc(q)}</td>'] + [cell(rho[q][k], digits=2) for k, _, _ in MERITS] for q in order]
    page.add("<p>Spearman rank correlation of each varied quantity with the figures of merit (+1: the figure "
             "grows with the quantity; 0: no monotone relation), most influential first.</p>"
             + table(["quantity"] + [label for _, label, _ in MERITS], body, "rank-correlations"))
    for q in order:
        shown: set = set()
        data = []
        for k, (key, label, unit) in enumerate(MERITS):
            data += _scatter_by_status(page, rows, lambda r, q=q: r.get(q), key, k, causes, shown)
        layout = _side_by_side(len(MERITS))
        for k, (key, label, unit) in enumerate(MERITS):
            sfx = str(k + 1) if k else ""
            r = rho[q][key]
            layout[f"xaxis{sfx}"]["title"] = {"text": f"{q} ({units.get(q, '')})"}
            layout[f"yaxis{sfx}"]["title"] = {"text": f"{label} ({unit})"}
            layout.setdefault("annotations", []).append(
                {"xref": f"x{sfx} domain", "yref": f"y{sfx} domain", "x": 0.02, "y": 1.0, "showarrow": False,
                 "text": f"rho = {readable(r, 2)}", "yanchor": "bottom"})
        layout.update(height=360, legend={"orientation": "h", "y": -0.3}, margin={"l": 70, "r": 20, "t": 30, "b": 90})
        page.plot(f"plot-vs-{q}", f"{q} against the figures of merit", data, layout)


def _distributions(page, rows, agg, causes) -> None:
    page.add("<h2>Distributions</h2>")
    data = []
    for k, (key, label, unit) in enumerate(MERITS):
        sfx = str(k + 1) if k else ""
        values = [r[key] for r in rows if isinstance(r.get(key), float) and math.isfinite(r[key])]
        data.append({"type": "histogram", "name": label, "x": values, "nbinsx": max(5, min(40, len(values) // 2)), "xaxis": f"x{sfx}", "yaxis": f"y{sfx}",
                     "showlegend": False, "marker": {"color": OK_COLOR}})
    layout = _side_by_side(len(MERITS))
    for k, (key, label, unit) in enumerate(MERITS):
        sfx = str(k + 1) if k else ""
        layout[f"xaxis{sfx}"]["title"] = {"text": f"{label} ({unit})"}
        layout[f"yaxis{sfx}"]["title"] = {"text": "runs"}
    layout["height"] = 340
    page.plot("plot-distributions", "Distributions over all runs that have the figure", data, layout)
    n_seg = len(agg.get("errors_over_completed_runs", {}).get("end_error_by_segment_m", []))
    boxes = [{"type": "box", "name": f"segment {k}", "boxpoints": "all", "jitter": 0.4, "pointpos": 0,
              "y": [100 * r[f"end_error_seg{k}_m"] for r in rows if isinstance(r.get(f"end_error_seg{k}_m"), float)],
              "marker": {"color": OK_COLOR, "size": 4}, "showlegend": False} for k in range(n_seg)]
    page.plot("plot-segment-ends", "End-of-segment |p - p_R| per segment", boxes,
              {"height": 380, "yaxis": {"title": {"text": "|p - p_R| at the segment end (cm)"}}})

