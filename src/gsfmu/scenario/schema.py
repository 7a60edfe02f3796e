"""Reading TOML files against a schema, with messages a user can act on: one line naming the
file, the key path, the value written and what is allowed (with "did you mean" for a
misspelt key).  Shared by scenario files (:mod:`gsfmu.scenario.scenario`) and campaign files
(:mod:`gsfmu.campaign`), each raising its own subclass of :class:`SchemaError`."""
from __future__ import annotations

import datetime
import difflib
import json
import math
import numbers
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

from gsfmu.errors import GsfmuError
from gsfmu.formats import plain

REQUIRED = object()            # the default of a key that must be present


class SchemaError(GsfmuError, ValueError):
    """A file cannot be read or breaks its schema; ``source`` and ``key`` name where."""

    def __init__(self, message: str, source: str = "", key: str = ""):
        super().__init__(message)
        self.source = source
        self.key = key


def show(value, limit: int = 60, depth: int = 0) -> str:
    """The value as it would be written in TOML, shortened.

    Parameters
    ----------
    value : object
        A TOML value.
    limit : int
        Longest text, characters.
    depth : int
        Nesting level (deeper containers are shown as "...").

    Returns
    -------
    str
    """
    if depth > 3 and isinstance(value, (list, tuple, Mapping)):
        return "..."
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = json.dumps(value, ensure_ascii=False)
    elif isinstance(value, numbers.Real):
        try:
            text = plain(value)
        except (OverflowError, ValueError):
            text = str(value)
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v, limit, depth + 1) for v in value[:8]) + (", ...]" if len(value) > 8 else "]")
    elif isinstance(value, Mapping):
        items = list(value.items())
        text = "{" + ", ".join(f"{show_key(k)} = {show(v, limit, depth + 1)}" for k, v in items[:4]) \
            + (", ...}" if len(items) > 4 else "}")
    elif isinstance(value, (datetime.date, datetime.time)):
        text = value.isoformat()
    else:
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def show_key(key) -> str:
    """A table key as written in TOML: bare if it can be, else quoted.

    Parameters
    ----------
    key : object
        The key.

    Returns
    -------
    str
    """
    return key if isinstance(key, str) and re.fullmatch(r"[A-Za-z0-9_-]+", key) else show(key, 40)


def kind(value) -> str:
    """The kind of a TOML value for messages ("a number", "a table", ...).

    Parameters
    ----------
    value : object
        A TOML value.

    Returns
    -------
    str
    """
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, datetime.datetime):
        return "a date-time"
    if isinstance(value, datetime.date):
        return "a date"
    if isinstance(value, datetime.time):
        return "a time"
    return f"a {type(value).__name__}"


class Reader:
    """Validating reads from one table of the document, with its key path for messages.

    Parameters
    ----------
    source : str
        File name, for messages.
    table : Mapping
        The table read.
    path : str
        Its key path ("" at the top level).
    allowed : tuple of str
        The keys it may have.
    error : type, optional
        Exception raised by ``fail`` (default :class:`SchemaError`).
    """

    def __init__(self, source: str, table: Mapping, path: str, allowed: tuple[str, ...], error=None):
        self.source, self.table, self.path = source, table, path
        self.error = error or SchemaError            # what fail() raises (ScenarioError, CampaignError)
        for key in table:
            if not isinstance(key, str) or key not in allowed:
                hint = difflib.get_close_matches(key, allowed, n=1) if isinstance(key, str) else []
                where = ("in [[segment]]" if path.startswith("segment[") else f"in [{path}]") if path \
                    else "at the top level"
                self.fail(key, "unknown key" + (f" (did you mean {hint[0]!r}?)" if hint else "")
                          + f"; allowed {where}: {', '.join(allowed)}", table[key])

    def key(self, key) -> str:
        return f"{self.path}.{show_key(key)}" if self.path else show_key(key)

    def fail(self, key, message: str, value=REQUIRED):
        """Raise the message for ``key``; the value shown is the one written in the file (the
        default, marked, when the key is absent)."""
        if value is REQUIRED:
            text = self.key(key)
        elif isinstance(self.table, Mapping) and key in self.table:
            text = f"{self.key(key)} = {show(self.table[key])}"
        else:
            text = f"{self.key(key)} = {show(value)} (default)"
        raise self.error(f"{self.source}: {text}: {message}", self.source, self.key(key))

    def get(self, key, default):
        if key in self.table:
            return self.table[key]
        if default is REQUIRED:
            self.fail(key, "missing required key")
        return default

    def number(self, key, default=REQUIRED, unit: str = "") -> float:
        value = self.get(key, default)
        return self.as_number(key, value, unit)

    def as_number(self, key, value, unit: str = "") -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            self.fail(key, f"must be a number{f' ({unit})' if unit else ''}, got {kind(value)}", value)
        try:
            x = float(value)
        except (OverflowError, ValueError, TypeError):
            x = math.inf
        if not math.isfinite(x):
            self.fail(key, "must be a finite number", value)
        return x

    def string(self, key, default=REQUIRED) -> str:
        value = self.get(key, default)
        if not isinstance(value, str):
            self.fail(key, f"must be a string, got {kind(value)}", value)
        return value

    def choice(self, key, default, allowed: tuple[str, ...]) -> str:
        value = self.string(key, default)
        if value not in allowed:
            self.fail(key, "must be one of " + ", ".join(json.dumps(a) for a in allowed), value)
        return value

    def boolean(self, key, default=REQUIRED) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"must be true or false, got {kind(value)}", value)
        return value

    def vector3(self, key, default=REQUIRED) -> tuple[float, float, float]:
        value = self.get(key, default)
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            got = f"{len(value)} elements" if isinstance(value, (list, tuple)) else kind(value)
            self.fail(key, f"must be an array of 3 finite numbers [x, y, z] (m, NED), got {got}", value)
        for v in value:
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                self.fail(key, f"must be an array of 3 finite numbers [x, y, z] (m, NED), got {kind(v)} "
                          "in it", value)
            try:
                finite = math.isfinite(float(v))
            except (OverflowError, ValueError, TypeError):
                finite = False
            if not finite:
                self.fail(key, "must be an array of 3 finite numbers [x, y, z] (m, NED)", value)
        return tuple(float(v) for v in value)

    def subtable(self, key, allowed: tuple[str, ...]) -> "Reader":
        value = self.get(key, {})
        if not isinstance(value, Mapping):
            self.fail(key, f"must be a table ([{key}]), got {kind(value)}", value)
        return Reader(self.source, value, self.key(key), allowed, self.error)


def toml_document(text_or_dict, source: str, error=None) -> Mapping:
    """The mapping of TOML text (or the mapping itself); bad TOML raises ``error`` (default
    :class:`SchemaError`) naming ``source``, a value of another type TypeError.

    Parameters
    ----------
    text_or_dict : str or Mapping
        TOML text or a parsed document.
    source : str
        File name, for messages.
    error : type, optional
        Exception for bad TOML.

    Returns
    -------
    Mapping
    """
    error = error or SchemaError
    if isinstance(text_or_dict, str):
        try:
            return tomllib.loads(text_or_dict)
        except tomllib.TOMLDecodeError as exc:
            raise error(f"{source}: invalid TOML: {exc}", source) from None
        except RecursionError:
            raise error(f"{source}: invalid TOML: arrays or tables nested too deeply", source) from None
    if isinstance(text_or_dict, Mapping):
        return text_or_dict
    raise TypeError(f"expected TOML text or a mapping, got {type(text_or_dict).__name__}")


def read_utf8(path, what: str = "file", error=None) -> str:
    """The text of ``path``; an unreadable or non-UTF-8 file raises ``error`` (default
    :class:`SchemaError`) naming the file.

    Parameters
    ----------
    path : str or path-like
        The file.
    what : str
        What it is, for messages.
    error : type, optional
        Exception for an unreadable file.

    Returns
    -------
    str
    """
    error = error or SchemaError
    source = str(path)
    try:
        return Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise error(f"{source}: cannot read {what}: {exc.strerror or exc}", source) from None
    except UnicodeDecodeError as exc:
        raise error(f"{source}: not UTF-8 text: {exc}", source) from None
