"""The ``gsfmu`` command line's arguments: every subcommand, its options, defaults and help
(the subcommands themselves are :mod:`gsfmu.cli`'s)."""
from __future__ import annotations

import argparse

from . import __version__
from .cli_args import _finite_float, _float_list, _Formatter, _open_unit_float, _Parser, _positive_float, _positive_int
from .cli_output import SCHEDULER_TIMEOUT_S
from .cli_text import DEFAULT_GRID, GRIDS, _grid_text


def build_parser(commands: dict) -> argparse.ArgumentParser:
    """The ``gsfmu`` argument parser with its subcommands.

    Parameters
    ----------
    commands : dict of str to callable
        Subcommand name -> ``function(args, parser)`` returning the exit status.

    Returns
    -------
    argparse.ArgumentParser
    """
    common = argparse.ArgumentParser(add_help=False)
    talk = common.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity", default=0,
                      help="no progress bars or notes on stderr, only errors")
    talk.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity",
                      help="also say which files are used (gain table, FMUs) and how far each step got")
    kw = dict(formatter_class=_Formatter, parents=[common])

    parser = _Parser(prog="gsfmu", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"gsfmu {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("trim", help="trim the vehicle on a helix eta = [V, yaw rate, gamma]",
                       description="Trim on a helix with roll = 0 and bow planes = 0 (paper section 3.2). "
                                   "Paper units: m/s, deg/s, deg; gamma > 0 climbs.", **kw)
    req = p.add_argument_group("required arguments (unless --table-i)")
    req.add_argument("--speed", type=_finite_float, help="total speed V, m/s (> 0)")
    req.add_argument("--yaw-rate", type=_finite_float, help="yaw rate, deg/s")
    req.add_argument("--gamma", type=_finite_float, help="flight-path angle, deg (|gamma| < 90, > 0 climbs)")
    p.add_argument("--table-i", action="store_true",
                   help="trim the six design points of the paper instead (V = 2 m/s; yaw rate -4.6, 0, 4.6 "
                        "deg/s; gamma 0, 19.5 deg)")
    p.add_argument("--json", action="store_true", help="print SI values as JSON (default: a table in paper units)")
    p.add_argument("-o", "--output", help="also write the JSON to this file (default: none)")
    p.set_defaults(func=commands["trim"], parser=p)

    d = sub.add_parser("design", help="synthesize the H-infinity gain table over an eta grid",
                       description="Trim, linearize and synthesize (LMIs, cvxpy + CVXOPT or Clarabel) at every node of "
                                   "a rectangular grid V x yaw rate x gamma; write one gain-table file. "
                                   "Every point is trimmed before any synthesis starts. "
                                   "Lists override the chosen --grid axis (paper units). Grids: "
                                   + "; ".join(_grid_text(g) for g in sorted(GRIDS)) + ".", **kw)
    d.add_argument("--grid", choices=sorted(GRIDS), default=DEFAULT_GRID,
                   help="; ".join(_grid_text(g) for g in sorted(GRIDS)))
    d.add_argument("--speed", type=_float_list, help="comma-separated speeds, m/s (default: the grid's)")
    d.add_argument("--yaw-rate", type=_float_list,
                   help="comma-separated yaw rates, deg/s, e.g. -4.6,0,4.6 (default: the grid's)")
    d.add_argument("--gamma", type=_float_list, help="comma-separated flight-path angles, deg (default: the grid's)")
    d.add_argument("--workers", type=_positive_int, help="processes to design points in (default: up to 2)")
    d.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://scheduler.example:8786, "
                                       "whose workers (with gsfmu installed) design the points (default: none, "
                                       "local worker processes)")
    d.add_argument("--solver", choices=("cvxopt", "clarabel"), default="cvxopt",
                   help="LMI solver (default: cvxopt, with clarabel at a point where it fails; the table "
                        "records which solver made each point)")
    d.add_argument("-o", "--output", default="gain_table.json", help="gain-table file")
    d.add_argument("--actuators", metavar="SCENARIO",
                   help="design for the plant with the actuator dynamics of this scenario's [plant.actuators] "
                        "(must be enabled there); the table records them and the controller accepts it only "
                        "for that plant (default: no actuator dynamics, the paper's plant)")
    d.add_argument("--plots", metavar="DIR", help="also write the command responses of every design point "
                                                  "(the paper's Figure 10) as PNGs into DIR (default: none)")
    d.set_defaults(func=commands["design"], parser=d)

    b = sub.add_parser("build", help="build AuvPlant.fmu, GainScheduledController.fmu, TrajectoryReference.fmu",
                       description="Build the three FMI 2.0 co-simulation FMUs (pythonfmu). By default "
                                   "they are self-contained: each carries its code and a CPython runtime "
                                   "with numpy, and runs on Linux x86_64 in C hosts without Python "
                                   "installed, in Python hosts (CPython 3.10-3.13 with numpy) on the host's "
                                   "interpreter, and in Python hosts without numpy on their own runtime in a "
                                   "server process.", **kw)
    b.add_argument("-o", "--output", default="fmus", help="output folder")
    b.add_argument("--gain-table", help="gain table to embed in the controller "
                                        "(default: OUTPUT/gain_table.json, the shipped reference if missing)")
    b.add_argument("--docs", help="also write the variable tables to this file, e.g. docs/fmus.md (default: none)")
    b.add_argument("--runtime", choices=("bundled", "host"), default="bundled",
                   help="bundled: self-contained FMUs (about 20 MB each); host: lean FMUs "
                        "(about 0.5 MB) that need a Python host with numpy, or a shared libpython "
                        "3.10-3.13 that the process can find")
    b.set_defaults(func=commands["build"], parser=b)

    r = sub.add_parser("run", help="co-simulate a scenario (FMUs + fmpy master), write results, figures, report",
                       description="Co-simulate a scenario file with the three FMUs and the fmpy master. "
                                   "Takes the shipped reference gain table (or designs one where none matches) "
                                   "and builds the FMUs when missing or stale; FMUs "
                                   "given with --fmus that were built from another table run with theirs. "
                                   "The results folder is written atomically: an interrupted run (Ctrl-C, "
                                   "status 130) leaves the previous one as it was; a run whose FMU failed "
                                   "writes the results up to then, with completed false and why in summary.json "
                                   "(status 1).", **kw)
    req = r.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    step = r.add_mutually_exclusive_group()
    step.add_argument("--fixed-step", type=_positive_float("s"),
                      help="fixed communication step, s, > 0 (default: the file's master settings)")
    step.add_argument("--rtol", type=_open_unit_float,
                      help="variable step with this relative tolerance, 0 < rtol < 1 (default: the file's "
                           "master settings)")
    r.add_argument("--gain-table", help="gain-table file for the controller, overriding the scenario's "
                                        "controller.gain_table (default: the scenario's; \"auto\": the table "
                                        "of the FMUs in --fmus, or the default grid's shipped reference table, copied into --fmus)")
    r.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "summary.json (default: results/NAME, with -fixed-STEP, -rtol-RTOL, "
                                          "-table-STEM appended for --fixed-step, --rtol, --gain-table)")
    r.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    r.set_defaults(func=commands["run"], parser=r)

    rp = sub.add_parser("report", help="(re)write report.html of a run's or a campaign's results folder",
                        description="Write RESULTS/report.html, one self-contained HTML page (works offline: "
                                    "plotly.js is embedded, nothing is fetched), from the files `gsfmu run` "
                                    "(summary.json, results.csv, steps.csv) or `gsfmu campaign` (campaign.json, "
                                    "runs.csv) wrote there.", **kw)
    req = rp.add_argument_group("required arguments")
    req.add_argument("results", help="results folder, e.g. results/s_manoeuvre")
    rp.set_defaults(func=commands["report"], parser=rp)

    x = sub.add_parser("export", help="write SSP, OSP and FMI cross-check files for third-party tools",
                       description="For a scenario, write OUT/NAME.ssp (SSP 1.0: SystemStructure.ssd with the "
                                   "scenario's connections and parameter bindings, the FMUs under resources/), "
                                   "OUT/fmus/, OUT/osp/fixed/ and OUT/osp/ecco/OspSystemStructure.xml (libcosim "
                                   "fixed step and ECCO) and OUT/cross-check/ (FMI cross-check layout). "
                                   "Takes the shipped reference gain table (or designs one where none matches) "
                                   "and builds the FMUs when missing or stale.", **kw)
    req = x.add_argument_group("required arguments")
    req.add_argument("scenario", help="scenario file (TOML), e.g. scenarios/s_manoeuvre.toml")
    x.add_argument("-o", "--output", help="output folder (default: dist/NAME)")
    x.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    x.add_argument("--step", type=_positive_float("s"),
                   help="fixed communication step of the SSD and the fixed-step OSP file, s (default: 0.01)")
    x.set_defaults(func=commands["export"], parser=x)

    c = sub.add_parser("campaign", help="run a robustness campaign (many co-simulations) on Dask",
                       description="Run the co-simulations of a campaign file (varied currents, plant "
                                   "perturbations, initial offsets, master settings) in parallel on Dask "
                                   "distributed: a local cluster of worker processes by default, a running "
                                   "scheduler with --scheduler.  Writes runs.csv, campaign.json, figures/, "
                                   "report.html (atomically).  Exit status 1 when any run failed (the count "
                                   "on stderr).", **kw)
    req = c.add_argument_group("required arguments")
    req.add_argument("file", help="campaign file (TOML), e.g. scenarios/currents.toml")
    c.add_argument("-o", "--output", help="results folder; an existing one is replaced only if it holds a "
                                          "campaign.json (default: results/NAME)")
    c.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://scheduler.example:8786; "
                                       f"checked first (it must answer within {SCHEDULER_TIMEOUT_S:g} s) "
                                       "(default: start a LocalCluster on this machine)")
    c.add_argument("--workers", type=_positive_int,
                   help="local worker processes, one run at a time each (default: up to 2)")
    c.add_argument("--fmus", default="fmus", help="folder of the FMUs and the auto gain table")
    c.set_defaults(func=commands["campaign"], parser=c)
    return parser
