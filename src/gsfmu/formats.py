"""How gsfmu writes values as text, each way written once.

- :func:`exact`: a number as Python's round-trip repr, read back to the same float (the
  results and steps files, the cross-check CSV, the SSP/OSP and modelDescription.xml values).
- :func:`fmi_text`: a value as an FMI 2.0 XML attribute of its type (Real exact, Integer,
  Boolean ``true``/``false``, String as is).
- :func:`formatted`: a figure in a given format spec, "-" when the run has none (the console).
- :func:`plain`: a table cell or shown value: empty for None, floats exact, the rest ``str``
  (runs.csv, the data values of the HTML reports, the scenario checker's messages).
- :func:`readable`: a number for people to read, ``digits`` significant digits, "-" where there
  is none (the HTML reports).

The numerical core (:mod:`gsfmu.model`, :mod:`gsfmu.control`, :mod:`gsfmu.guidance`) imports
only itself, :mod:`gsfmu.errors` and :mod:`gsfmu.conventions`; the reference's segment table
text (:func:`gsfmu.guidance.reference.segment_table_text`) writes its numbers with ``repr``
as :func:`exact` does.
"""
from __future__ import annotations

import math

import numpy as np


def exact(x) -> str:
    """A number as the shortest text that reads back to the same float64.

    Parameters
    ----------
    x : float or int or numpy scalar
        The number.

    Returns
    -------
    str
        ``repr(float(x))`` (``nan``, ``inf`` and ``-inf`` as Python writes them).
    """
    return repr(float(x))


def fmi_text(typ: str, value) -> str:
    """A value as the text of an FMI 2.0 attribute of type ``typ``.

    Parameters
    ----------
    typ : str
        "Real", "Integer", "Boolean" or "String".
    value : object
        The value.

    Returns
    -------
    str
        Real: :func:`exact`; Integer: the integer; Boolean: ``true`` or ``false``; otherwise ``str``.
    """
    if typ == "Real":
        return exact(value)
    if typ == "Integer":
        return str(int(value))
    if typ == "Boolean":
        return "true" if value else "false"
    return str(value)


def formatted(value, spec: str, none: str = "-") -> str:
    """``value`` in the format ``spec``, or ``none`` when it is None (a figure a run may lack).

    Parameters
    ----------
    value : object or None
        The value.
    spec : str
        Its format spec, e.g. ``".4f"``.
    none : str
        What None reads as.

    Returns
    -------
    str
    """
    return none if value is None else format(value, spec)


def plain(value) -> str:
    """A value as a cell of a text table: nothing for None, a float :func:`exact`, anything
    else ``str``.

    Parameters
    ----------
    value : object
        The value.

    Returns
    -------
    str
    """
    if value is None:
        return ""
    if isinstance(value, float):
        return exact(value)
    return str(value)


def readable(value, digits: int = 4) -> str:
    """A value for people to read: a number with ``digits`` significant digits, an integer
    whole, a boolean yes or no, "-" for None or a non-finite float.

    Parameters
    ----------
    value : number or None
        The value.
    digits : int
        Significant digits.

    Returns
    -------
    str
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.{digits}g}"
