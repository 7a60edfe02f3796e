"""Self-contained HTML reports (plotly.js embedded, nothing fetched), built from the files a
run or a campaign writes: :func:`write_report` picks the kind from the folder's files."""
from __future__ import annotations

from pathlib import Path

from gsfmu.errors import GsfmuError


class ReportError(GsfmuError, ValueError):
    """A folder without the files a report is built from."""


def write_report(results_dir, folder=None) -> Path:
    """(Re)write ``report.html`` of a run folder (summary.json, results.csv) or of a campaign
    folder (campaign.json, runs.csv); returns its path.

    Parameters
    ----------
    results_dir : str or path-like
        A run or campaign results folder.
    folder : str or path-like, optional
        The folder the page names as its own (default: ``results_dir``; a command that
        writes into a temporary folder and moves it into place names the final one).

    Returns
    -------
    Path
    """
    d = Path(results_dir)
    if (d / "summary.json").is_file() and ((d / "results.csv").is_file() or (d / "results.f64").is_file()):
        from gsfmu.report.html.run import build
    elif (d / "campaign.json").is_file() and (d / "runs.csv").is_file():
        from gsfmu.report.html.campaign import build
    else:
        raise ReportError(f"{d}: not a results folder: it needs summary.json and results.csv (a run) "
                          "or campaign.json and runs.csv (a campaign)")
    out = d / "report.html"
    out.write_text(build(d, folder).html(), encoding="utf-8")
    return out
