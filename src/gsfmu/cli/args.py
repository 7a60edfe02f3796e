"""The command line's argument types and its parser that ends a mistake in one line
(status 2), for :mod:`gsfmu.cli.main`."""
from __future__ import annotations

import argparse
import math
import re

from gsfmu.cli.output import output_dir_problem, output_file_problem


class _Parser(argparse.ArgumentParser):
    """Errors in one line (``gsfmu run: error: argument --rtol: ...``), status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to an option's help unless the help says its default itself or
    there is none to show (a flag, an option that is off unless given)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, True, argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


def _positive_float(unit: str):
    def parse(text: str) -> float:
        value = _finite_float(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0 {unit}, got {text}")
        return value
    return parse


def _open_unit_float(text: str) -> float:
    value = _finite_float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must satisfy 0 < rtol < 1, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


_NEGATIVE = re.compile(r"^-(\d|\.\d)")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--yaw-rate -4.6,0,4.6`` -> ``--yaw-rate=-4.6,0,4.6``: argparse takes a token that
    starts with '-' and is not a plain negative number for an option, so a comma list with a
    negative first value would be "expected one argument"."""
    out: list[str] = []
    for tok in argv:
        prev = out[-1] if out else ""
        if _NEGATIVE.match(tok) and prev.startswith("--") and "=" not in prev and prev != "--":
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _float_list(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"must be finite numbers, got {text!r}")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"repeated value in {text!r}")
    return values


def _check_output_file(parser, text, option="-o/--output"):
    problem = output_file_problem(text) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")


def _check_output_dir(parser, text, markers, option="-o/--output"):
    problem = output_dir_problem(str(text), markers) if text is not None else None
    if problem:
        parser.error(f"argument {option}: {problem}")
