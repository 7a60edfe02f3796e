"""One self-contained HTML page: text, tables and plotly plots, plotly.js embedded.

Plot data travel once per signal: every array is a little-endian float32 column, base64 in
one JSON object, and the traces refer to it as ``{"$col": name}`` (:meth:`Page.column`); a
few lines of script decode each column once and hand the same typed array to every trace
that uses it.  Nothing is fetched: no ``src`` or ``href`` leaves the file.
"""
from __future__ import annotations

import base64
import html
import json
from importlib import resources

import numpy as np

from gsfmu.formats import plain, readable

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; white-space: nowrap; }
td.wrap { white-space: normal; min-width: 22em; }
th { background: #f2f2f2; } td.text, th.text { text-align: left; }
table.sortable th { cursor: pointer; } table.sortable th:after { content: " \\2195"; color: #999; }
.banner { padding: 0.8em 1em; margin: 1em 0; border-radius: 4px; font-size: 1.05em; }
.banner.ok { background: #e8f5e9; border: 1px solid #66bb6a; }
.banner.failed { background: #ffebee; border: 2px solid #e53935; }
.miss { color: #c62828; font-weight: bold; } .met { color: #2e7d32; }
figure.plot { margin: 1.5em 0; } figure.plot figcaption { font-weight: bold; margin-bottom: 0.3em; }
.paper { background: #e3f2fd; border-radius: 3px; padding: 0 0.4em; font-weight: normal; }
.note { color: #555; font-size: 0.9em; }
.scroll { max-height: 32em; overflow: auto; }
"""

# Decodes the columns once, resolves {"$col": name} in every plot, draws the plots, makes
# tables with class "sortable" sortable by a click on a header (numbers by data-value).
SCRIPT = """
(function () {
  const cache = {};
  function column(name) {
    if (!(name in cache)) {
      const bin = atob(COLUMNS[name]);
      const bytes = new Uint8Array(bin.length);
      for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
      cache[name] = new Float32Array(bytes.buffer);
    }
    return cache[name];
  }
  function resolve(o) {
    if (Array.isArray(o)) return o.map(resolve);
    if (o !== null && typeof o === "object") {
      if ("$col" in o) return column(o["$col"]);
      const r = {};
      for (const k in o) r[k] = resolve(o[k]);
      return r;
    }
    return o;
  }
  for (const p of PLOTS) Plotly.newPlot(p.id, resolve(p.data), resolve(p.layout), CONFIG);
  for (const table of document.querySelectorAll("table.sortable")) {
    table.querySelectorAll("th").forEach(function (th, col) {
      th.addEventListener("click", function () {
        const body = table.tBodies[0];
        const rows = Array.from(body.rows);
        const up = th.dataset.sorted !== "up";
        table.querySelectorAll("th").forEach(function (h) { delete h.dataset.sorted; });
        th.dataset.sorted = up ? "up" : "down";
        function key(row) {
          const cell = row.cells[col];
          const v = cell.dataset.value !== undefined ? parseFloat(cell.dataset.value) : NaN;
          return isNaN(v) ? cell.textContent : v;
        }
        rows.sort(function (a, b) {
          const x = key(a), y = key(b);
          const c = (typeof x === "number" && typeof y === "number") ? x - y
                  : (typeof x === "number") ? -1 : (typeof y === "number") ? 1 : String(x).localeCompare(String(y));
          return up ? c : -c;
        });
        rows.forEach(function (r) { body.appendChild(r); });
      });
    });
  }
})();
"""

CONFIG = {"responsive": True, "displaylogo": False}


def esc(text) -> str:
    """Text escaped for HTML (quotes too).

    Parameters
    ----------
    text : object
        Converted with ``str``.

    Returns
    -------
    str
    """
    return html.escape(str(text), quote=True)


def cell(value, scale: float = 1.0, unit: str = "", key: str | None = None, digits: int = 4,
         cls: str = "") -> str:
    """A table cell showing ``value * scale`` with its unit; the unscaled value (as written in
    the result files) in ``data-value``, its place in them in ``data-key``.

    Parameters
    ----------
    value : object
        The value (numbers are formatted).
    scale : float
        Display factor (e.g. degrees per radian).
    unit : str
        Display unit.
    key : str, optional
        Its place in the result files.
    digits : int
        Significant digits.
    cls : str
        CSS class.

    Returns
    -------
    str
        A ``<td>`` element.
    """
    attrs = ""
    if key is not None:
        attrs += f' data-key="{esc(key)}"'
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        attrs += f' data-value="{esc(plain(value))}"'
        shown = readable(value * scale if scale != 1.0 else value, digits)
    else:
        shown = "-" if value is None else esc(value)
        cls = cls or "text"
    if cls:
        attrs += f' class="{cls}"'
    return f"<td{attrs}>{shown}{' ' + esc(unit) if unit and shown != '-' else ''}</td>"


def table(headers, rows, table_id: str | None = None, sortable: bool = False, raw: bool = True) -> str:
    """An HTML table; ``rows`` are lists of ready ``<td>`` strings (``raw``) or of values.

    Parameters
    ----------
    headers : list of str
        Column titles.
    rows : list of list
        Cells.
    table_id : str, optional
        HTML id.
    sortable : bool
        Sortable by clicking a header.
    raw : bool
        Cells are ready ``<td>`` strings.

    Returns
    -------
    str
    """
    cls = ' class="sortable"' if sortable else ""
    tid = f' id="{esc(table_id)}"' if table_id else ""
    head = "".join(f'<th class="text">{esc(h)}</th>' if i == 0 else f"<th>{esc(h)}</th>"
                   for i, h in enumerate(headers))
    body = "\n".join("<tr>" + "".join(c if raw else cell(c) for c in row) + "</tr>" for row in rows)
    return f"<table{tid}{cls}><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>"


def plotly_js() -> str:
    """The plotly.js bundle shipped with the plotly package (no CDN), safe inside <script>.

    Returns
    -------
    str
    """
    text = (resources.files("plotly") / "package_data" / "plotly.min.js").read_text(encoding="utf-8")
    return text.replace("</script", "<\\/script")


def time_axes(n: int, titles, x_title: str = "time (s)", gap: float = 0.04) -> dict:
    """A layout of ``n`` stacked y axes over one shared time axis (``y``, ``y2``, ...).

    Parameters
    ----------
    n : int
        Number of y axes.
    titles : sequence of str
        Their titles.
    x_title : str
        Time axis title.
    gap : float
        Vertical gap, fraction of the height.

    Returns
    -------
    dict
        Plotly layout.
    """
    h = (1.0 - gap * (n - 1)) / n
    layout = {"xaxis": {"title": {"text": x_title}, "anchor": f"y{n if n > 1 else ''}"}}
    for k in range(n):
        top = 1.0 - k * (h + gap)
        layout[f"yaxis{k + 1 if k else ''}"] = {"domain": [max(0.0, top - h), top], "title": {"text": titles[k]},
                                                 "anchor": "x", "zeroline": False}
    return layout


def axis_ref(k: int) -> str:
    """The trace axis name of the k-th stacked y axis (0: "y").

    Parameters
    ----------
    k : int
        Axis index.

    Returns
    -------
    str
    """
    return f"y{k + 1}" if k else "y"


class Page:
    """A report page being built: sections of HTML, plots, and the data columns they use.

    Parameters
    ----------
    title : str
        The HTML title.
    """

    def __init__(self, title: str):
        self.title = title
        self.parts: list[str] = []
        self.plots: list[dict] = []
        self.columns: dict[str, str] = {}

    def add(self, html_text: str) -> None:
        self.parts.append(html_text)

    def heading(self, title: str, description: str | None, note: str) -> None:
        """The page's title, its description (if any) and a note on where it comes from."""
        self.add(f"<h1>{esc(title)}</h1>" + (f"<p>{esc(description)}</p>" if description else "")
                 + f'<p class="note">{esc(note)}</p>')

    def column(self, name: str, values) -> dict:
        """Register a data column (float32 on the page); returns its reference for a trace."""
        if name not in self.columns:
            a = np.ascontiguousarray(np.asarray(values, dtype="<f4"))
            self.columns[name] = base64.b64encode(a.tobytes()).decode("ascii")
        return {"$col": name}

    def plot(self, plot_id: str, caption: str, data: list[dict], layout: dict, paper: str = "",
             note: str = "") -> None:
        """A plot container with its caption (``paper``: the paper's figure number)."""
        tag = f' <span class="paper">{esc(paper)} of the paper</span>' if paper else ""
        self.add(f'<figure class="plot"><figcaption>{esc(caption)}{tag}</figcaption>'
                 f'<div class="plotly-plot" id="{esc(plot_id)}" data-caption="{esc(caption)}"></div>'
                 + (f'<p class="note">{esc(note)}</p>' if note else "") + "</figure>")
        layout = {"margin": {"l": 70, "r": 20, "t": 20, "b": 50}, "legend": {"orientation": "h", "y": -0.12},
                  "hovermode": "closest", **layout}
        self.plots.append({"id": plot_id, "data": data, "layout": layout})

    def html(self) -> str:
        def js(obj) -> str:
            return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
        body = "\n".join(self.parts)
        return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                f'<meta name="viewport" content="width=device-width, initial-scale=1">'
                f"<title>{esc(self.title)}</title><style>{CSS}</style>\n"
                f"<script>{plotly_js()}</script></head>\n<body>\n{body}\n"
                f"<script>const COLUMNS = {js(self.columns)};\nconst PLOTS = {js(self.plots)};\n"
                f"const CONFIG = {js(CONFIG)};\n{SCRIPT}</script>\n</body></html>\n")
