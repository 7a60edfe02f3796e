"""The command line's argument types and checks, and its parser that ends a mistake in one line
(status 2): what every subcommand module of :mod:`gsfmu.cli` builds its options with."""
from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from gsfmu.cli.output import output_dir_problem, output_file_problem


class Parser(argparse.ArgumentParser):
    """Errors in one line (``gsfmu run: error: argument --rtol: ...``), status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to an option's help unless the help says its default itself or
    there is none to show (a flag, an option that is off unless given)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, True, argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


def _verbosity_options() -> argparse.ArgumentParser:
    """-q/--quiet and -v/--verbose, the options every subcommand has (``verbosity``: -1, 0, 1)."""
    common = argparse.ArgumentParser(add_help=False)
    talk = common.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_const", const=-1, dest="verbosity", default=0,
                      help="no progress bars or notes on stderr, only errors")
    talk.add_argument("-v", "--verbose", action="store_const", const=1, dest="verbosity",
                      help="also say which files are used (gain table, FMUs) and how far each step got")
    return common


def add_global_verbosity(parser) -> None:
    """-q/--quiet and -v/--verbose before the subcommand (``gsfmu -q run ...``): stored as
    ``global_verbosity``, for :func:`verbosity` to combine with the subcommand's own.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``gsfmu`` parser.
    """
    talk = parser.add_mutually_exclusive_group()
    talk.add_argument("-q", "--quiet", action="store_const", const=-1, dest="global_verbosity", default=0,
                      help="no progress bars or notes on stderr, only errors (also accepted after COMMAND)")
    talk.add_argument("-v", "--verbose", action="store_const", const=1, dest="global_verbosity",
                      help="also say which files are used and how far each step got (also accepted after COMMAND)")


def verbosity(parser, args) -> int:
    """The verbosity asked for before or after the subcommand (-1, 0, 1); -q on one side and
    -v on the other is a mistake (status 2).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``gsfmu`` parser.
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
    """
    before, after = getattr(args, "global_verbosity", 0), args.verbosity
    if before and after and before != after:
        parser.error("argument -q/--quiet: not allowed with argument -v/--verbose")
    return after or before


def add_command(subparsers, name: str, run, **kw) -> argparse.ArgumentParser:
    """A subcommand's parser: -q/-v, defaults in the help, and ``run(args)`` (with the parser as
    ``args.parser``) to call.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``add_subparsers`` returned.
    name : str
        The subcommand.
    run : callable
        ``run(args)`` -> exit status.
    **kw
        ``help``, ``description`` and the like, as ``add_parser`` takes them.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = subparsers.add_parser(name, formatter_class=Formatter, parents=[_verbosity_options()], **kw)
    parser.set_defaults(run=run, parser=parser)
    return parser


def finite_float(text: str) -> float:
    """A finite number.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(unit: str):
    """The argument type of a finite number > 0.

    Parameters
    ----------
    unit : str
        Named in the message, e.g. "s".

    Returns
    -------
    callable
        ``parse(text) -> float``.
    """
    def parse(text: str) -> float:
        value = finite_float(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0 {unit}, got {text}")
        return value
    return parse


def open_unit_float(text: str) -> float:
    """A relative tolerance: 0 < value < 1.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
    """
    value = finite_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must satisfy 0 < rtol < 1, got {text}")
    return value


def int_at_least(low: int):
    """The argument type of an integer >= ``low``.

    Parameters
    ----------
    low : int
        The smallest value allowed.

    Returns
    -------
    callable
        ``parse(text) -> int``.
    """
    def parse(text: str) -> int:
        """An integer >= ``low``.

        Parameters
        ----------
        text : str
            The argument.

        Returns
        -------
        int
        """
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value
    return parse


positive_int = int_at_least(1)
non_negative_int = int_at_least(0)


def float_list(text: str) -> tuple[float, ...]:
    """A comma-separated list of distinct finite numbers.

    Parameters
    ----------
    text : str
        The argument, e.g. "-4.6,0,4.6".

    Returns
    -------
    tuple of float
    """
    items = text.split(",")
    empty = [i + 1 for i, v in enumerate(items) if not v.strip()]
    if empty:
        raise argparse.ArgumentTypeError(f"item {empty[0]} of {text!r} is empty (give numbers separated by "
                                         f"single commas, e.g. -4.6,0,4.6)")
    try:
        values = tuple(float(v) for v in items)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"repeated value in {text!r}")
    return values


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--yaw-rate -4.6,0,4.6`` -> ``--yaw-rate=-4.6,0,4.6``: argparse takes a token that
    starts with '-' and is not a plain negative number for an option, so a comma list with a
    negative first value would be "expected one argument".

    Parameters
    ----------
    argv : list of str
        The arguments.

    Returns
    -------
    list of str
    """
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if _NEGATIVE.match(tok) and prev.startswith("--") and "=" not in prev and prev != "--":
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def check_output_file(parser, text, option="-o/--output"):
    """Ends the command (status 2) if ``text`` cannot be written as a file.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    text : str or None
        The argument (None: not given).
    option : str
        The option named in the message.
    """
    problem = output_file_problem(text) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")


def check_output_dir(parser, text, markers, option="-o/--output"):
    """Ends the command (status 2) if ``text`` cannot be (re)written as a results folder.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    text : str or path-like or None
        The argument (None: not given).
    markers : tuple of str
        Files that mark a folder this command wrote.
    option : str
        The option named in the message.
    """
    problem = output_dir_problem(str(text), markers) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")


DEFAULT_FMUS = "fmus"


def add_fmus_options(parser) -> None:
    """``--fmus DIR`` and ``--build`` (a missing DIR other than the default may be created).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("--fmus", default=DEFAULT_FMUS,
                        help=f"folder of the FMUs and the auto gain table (default: {DEFAULT_FMUS}); another "
                             "one must exist unless --build is given")
    parser.add_argument("--build", action="store_true",
                        help=f"create a missing --fmus folder and build the FMUs there (the default "
                             f"{DEFAULT_FMUS}/ is created when missing without it)")


def check_fmu_folder(parser, text, build: bool = True):
    """Ends the command (status 2) if ``--fmus`` names a file, or a missing folder other than
    the default without ``build`` (a typo would otherwise start a design and a build).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    text : str
        The --fmus argument.
    build : bool
        --build: a missing folder may be created.
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        parser.error(f"argument --fmus: {text} is a file, not a folder")
    if not path.exists() and not build and path != Path(DEFAULT_FMUS):
        parser.error(f"argument --fmus: no such folder: {text} (give --build to create it and build the FMUs there)")
