"""The ``gsfmu`` command line: the arguments parsed (:func:`gsfmu.cli.parser.build_parser`),
the subcommand's module run, and every exception it ends with mapped to a line on stderr and
an exit status, here.

Exit status: 0 success; 1 the work failed (a trim, design, build or co-simulation error, or,
for ``campaign``, at least one failed run); 2 bad arguments or input files (one line on stderr
naming the argument, checked before any work starts); 3 ``run --check``: the run completed
and a segment end missed its target; 130 interrupted (Ctrl-C), 143 stopped
by SIGTERM, 129 by SIGHUP (128 + the signal; each ends the work as Ctrl-C does: one line,
a results folder being written removed, the previous one kept); 141 the reader of stdout
went away (e.g. ``| head``)."""
from __future__ import annotations

import os
import signal
import sys

from gsfmu.cli.args import join_negative_values, verbosity
from gsfmu.cli.output import stderr_logging
from gsfmu.cli.parser import build_parser


def _bad_input(exc: BaseException) -> bool:
    """An input that is not what it must be (status 2): a scenario or campaign file, a folder
    without results, a step the work would refuse, an output folder in use."""
    from gsfmu.errors import InputError
    from gsfmu.report.html import ReportError
    from gsfmu.scenario.scenario import ScenarioError
    return isinstance(exc, (ScenarioError, ReportError, InputError))


def _ended(prog: str, exc: BaseException) -> int:
    """The line on stderr for ``exc`` and the exit status."""
    from gsfmu.results.folder import Interrupted, signal_of
    if isinstance(exc, Interrupted):
        # With a results folder named, the run's progress line has ended; without, the line
        # may be a progress bar's, so the message starts a new one.
        lead = "" if exc.target is not None else "\n"
        print(f"{lead}{prog}: {exc}", file=sys.stderr)
        return 128 + signal_of(exc)
    if isinstance(exc, KeyboardInterrupt):
        signum = signal_of(exc)
        word = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
        print(f"\n{prog}: {word}", file=sys.stderr)
        return 128 + signum
    print(f"{prog}: error: {exc}", file=sys.stderr)
    return 2 if _bad_input(exc) else 1


def main(argv=None) -> int:
    """Run the ``gsfmu`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code.
    """
    from gsfmu.errors import GsfmuError
    from gsfmu.results.folder import stop_signals_raise
    argv = join_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    args = parser.parse_args(argv)
    args.verbosity = verbosity(parser, args)
    prog = f"gsfmu {args.command}"
    with stderr_logging(prog, args.verbosity), stop_signals_raise():
        try:
            rc = args.run(args)
            sys.stdout.flush()
            return rc
        except BrokenPipeError:
            # The reader went away (e.g. `| head`): stop quietly, and keep Python from
            # complaining again when it flushes stdout at exit.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 141
        except (GsfmuError, KeyboardInterrupt) as exc:
            return _ended(prog, exc)


if __name__ == "__main__":
    sys.exit(main())
