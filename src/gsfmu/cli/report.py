"""``gsfmu report``: report.html of a run's or a campaign's results folder
(:func:`gsfmu.report.html.write_report`)."""
from __future__ import annotations

from gsfmu.cli.args import add_command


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
    print(f"wrote {write_report(args.results)}")
    return 0
