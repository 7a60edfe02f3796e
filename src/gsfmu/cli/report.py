"""``gsfmu report``: report.html of a run's or a campaign's results folder
(:func:`gsfmu.report.html.write_report`)."""
from __future__ import annotations

import json
from pathlib import Path

from gsfmu.cli.args import add_command
from gsfmu.errors import InputError

TAIL_BYTES = 1 << 16          # how much of a CSV file's end is read to check its last row


def add_parser(subparsers):
    """Add ``gsfmu report`` and its argument.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``gsfmu`` parser's subcommands.
    """
    rp = add_command(subparsers, "report", run, help="(re)write report.html of a run's or a campaign's results folder",
                     description="Write RESULTS/report.html, one self-contained HTML page (works offline: "
                                 "plotly.js is embedded, nothing is fetched), from the files `gsfmu run` "
                                 "(summary.json, results.csv, steps.csv) or `gsfmu campaign` (campaign.json, "
                                 "runs.csv) wrote there.")
    req = rp.add_argument_group("required arguments")
    req.add_argument("results", help="results folder, e.g. results/s_manoeuvre")


def run(args) -> int:
    """``gsfmu report``: a folder that is not a results folder ends it (ReportError, status 2).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    from gsfmu.report.html import write_report
    check_results_files(args.results)
    print(f"wrote {write_report(args.results)}")
    return 0


def _json_problem(path: Path) -> str | None:
    try:
        data = json.loads(path.read_bytes())
    except OSError as exc:
        return f"cannot read it ({exc.strerror or exc})"
    except ValueError as exc:
        return f"not valid JSON ({exc}): truncated or edited?"
    if not isinstance(data, dict):
        return f"holds a JSON {type(data).__name__}, not an object"
    if path.name == "summary.json" and "segments" in data and "max_position_error_m" not in data:
        return "written by an earlier gsfmu (its keys carry no units, gsfmu.results.names)"
    return None


def _csv_problem(path: Path) -> str | None:
    try:
        with open(path, "rb") as f:
            header = f.readline()
            f.seek(max(0, path.stat().st_size - TAIL_BYTES))
            tail = f.read()
    except OSError as exc:
        return f"cannot read it ({exc.strerror or exc})"
    if not header.strip():
        return "empty"
    if not tail.endswith(b"\n"):
        return "its last row is cut off (truncated?)"
    last = tail.rstrip(b"\r\n").rsplit(b"\n", 1)[-1]
    if last.count(b",") != header.count(b","):
        return (f"its last row has {last.count(b',') + 1} fields, the header {header.count(b',') + 1} "
                "(truncated?)")
    return None


def check_results_files(folder) -> None:
    """Raise :class:`gsfmu.errors.InputError` naming the first of a results folder's files
    that cannot be read as what the command wrote: summary.json or campaign.json not a JSON
    object, a CSV file (results.csv, steps.csv, runs.csv) empty or with its last row cut off.
    Files that are not there are left to the report, which says which it needs.

    Parameters
    ----------
    folder : str or path-like
        The results folder.
    """
    d = Path(folder)
    for name in ("summary.json", "campaign.json", "results.csv", "steps.csv", "runs.csv"):
        path = d / name
        if path.is_file():
            problem = (_json_problem if name.endswith(".json") else _csv_problem)(path)
            if problem:
                raise InputError(f"{path}: {problem}; rerun the command that wrote {d} (or restore the file)")
