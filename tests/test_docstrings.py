"""Every public parameter of gsfmu is documented in numpydoc style (after python-control's
``control/tests/docstrings_test.py``; our own, smaller checker, no numpydoc dependency).

Which objects: every module of the package except ``__main__``; in each, the names without a
leading underscore whose object is defined in that module (not re-exported imports).

What is checked:

- a public function: each parameter of its signature (``*args`` and ``**kwargs`` under
  those names, with or without the stars) has an entry in its ``Parameters`` section;
  if it returns something (a return annotation other than ``None``, or, without an
  annotation, a ``return <value>`` in its body) it has a ``Returns`` (or ``Yields``) section.
- a public class with its own ``__init__``, or one inherited from a private base: each
  ``__init__`` parameter (but ``self``) has an entry in the ``Parameters`` section of the
  class docstring (an ``__init__`` inherited from a public class, or from outside gsfmu,
  such as a ``typing.Protocol``'s, is documented there). Public methods are not checked.
- a dataclass: each public field is documented either by an entry in the ``Parameters``
  or ``Attributes`` section of the docstring of the class (or of the base that declares
  it), or by a ``#`` comment on the line that declares it.
- exceptions (subclasses of ``BaseException``) are exempt: their argument is the message.

An entry is a line of the section at the section's indentation, ``name : type`` or ``name``
(several names may share one entry: ``x, y : float``). The failure names module, object and
parameter for every miss.
"""
import ast
import dataclasses
import importlib
import inspect
import pkgutil
import re
import textwrap

import gsfmu

SECTION_RE = re.compile(r"^(\w[\w ]*)\n-{3,}\s*$", re.M)
ENTRY_RE = re.compile(r"^(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(?::.*)?$")


def sections(doc):
    """The numpydoc sections of a docstring.

    Parameters
    ----------
    doc : str or None
        The docstring (raw, as in ``__doc__``).

    Returns
    -------
    dict
        Section title (``"Parameters"``, ``"Returns"``...) to its body, dedented.
    """
    doc = inspect.cleandoc(doc or "")
    heads = list(SECTION_RE.finditer(doc))
    out = {}
    for i, m in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(doc)
        out[m.group(1).strip()] = textwrap.dedent(doc[m.end():end].strip("\n"))
    return out


def documented(doc, titles=("Parameters",)):
    """The names with an entry in the given sections of a docstring (stars stripped).

    Parameters
    ----------
    doc : str or None
        The docstring.
    titles : tuple of str
        The sections to read.

    Returns
    -------
    set of str
    """
    names = set()
    for title, body in sections(doc).items():
        if title not in titles:
            continue
        for line in body.splitlines():
            if line[:1].isspace() or not line.strip():
                continue
            m = ENTRY_RE.match(line.strip())
            if m:
                names |= {n.strip().lstrip("*") for n in m.group(1).split(",")}
    return names


def _returns_value(func):
    """Whether ``func`` returns something other than None (annotation, else its body)."""
    ann = inspect.signature(func).return_annotation
    if ann is not inspect.Signature.empty:
        return ann not in (None, "None", "NoReturn", "Never")
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError, SyntaxError):
        return False
    fdef = tree.body[0]

    def own_nodes(node):   # the function's body, without nested functions and classes
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            yield child
            yield from own_nodes(child)
    return any(isinstance(n, ast.Return) and n.value is not None
               and not (isinstance(n.value, ast.Constant) and n.value.value is None)
               for n in own_nodes(fdef))


def _commented_fields(cls):
    """The dataclass fields of ``cls`` declared on a line that carries a ``#`` comment."""
    if cls is object or not dataclasses.is_dataclass(cls):
        return set()
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return set()
    out = set()
    for line in lines:
        m = re.match(r"^\s+(\w+)\s*:[^#]*#\s*\S", line)
        if m:
            out.add(m.group(1))
    return out


def _init_owner(cls):
    """The class in ``cls``'s MRO that defines the ``__init__`` it uses (object if none)."""
    return next(c for c in cls.__mro__ if "__init__" in vars(c))


def problems(obj, where):
    """What is undocumented in one public function or class.

    Parameters
    ----------
    obj : function or class
        The object to check.
    where : str
        Its dotted name, for the messages.

    Returns
    -------
    list of str
        One message per undocumented parameter or missing section.
    """
    out = []
    if inspect.isclass(obj):
        if issubclass(obj, BaseException):
            return out
        if dataclasses.is_dataclass(obj):
            have = set()
            for c in obj.__mro__:            # a field may be declared and documented by a base
                have |= documented(c.__doc__, ("Parameters", "Attributes")) | _commented_fields(c)
            names = [f.name for f in dataclasses.fields(obj) if not f.name.startswith("_")]
            kind = "field"
        elif (_init_owner(obj) is obj or _init_owner(obj).__name__.startswith("_")) \
                and obj.__init__.__module__ == _init_owner(obj).__module__:
            have = documented(obj.__doc__)
            names = [p for p in inspect.signature(obj.__init__).parameters if p != "self"]
            kind = "parameter"
        else:
            return out
        return [f"{where}: {kind} {n!r} not documented" for n in names if n not in have]
    have = documented(obj.__doc__)
    out += [f"{where}: parameter {n!r} not documented"
            for n in inspect.signature(obj).parameters if n not in have]
    if _returns_value(obj) and not {"Returns", "Yields"} & set(sections(obj.__doc__)):
        out.append(f"{where}: returns a value but has no Returns section")
    return out


def public_objects():
    """Every public function and class defined in a gsfmu module.

    Returns
    -------
    list of (str, object)
        Dotted name and object.
    """
    out = []
    for info in pkgutil.walk_packages(gsfmu.__path__, "gsfmu."):
        if info.name.rsplit(".", 1)[-1] == "__main__":
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if getattr(obj, "__module__", None) == mod.__name__:
                out.append((f"{mod.__name__}.{name}", obj))
    return out


def test_every_public_parameter_is_documented():
    objs = public_objects()
    assert len(objs) > 100          # the walk found the package
    missing = [msg for where, obj in objs for msg in problems(obj, where)]
    assert not missing, f"{len(missing)} undocumented:\n" + "\n".join(missing)


# The checker can fail: synthetic objects with and without their documentation.

def _good(x, n=3, *args, **kwargs):
    """Summary.

    Parameters
    ----------
    x : (12,) array
        State, SI units.
    n : int, optional
    *args, **kwargs
        Passed on.

    Returns
    -------
    float
    """
    return 1.0


def _bad(x, y) -> float:
    """Summary.

    Parameters
    ----------
    x : float
        Only x; the description mentions y : float, which is not an entry.
    """


class _Bad:
    """A class whose __init__ parameter ``a`` is only named in prose."""

    def __init__(self, a):
        self.a = a


@dataclasses.dataclass
class _Fields:
    """A dataclass.

    Attributes
    ----------
    a : float
    """
    a: float = 0.0
    b: int = 1        # documented inline
    c: str = ""


@dataclasses.dataclass
class _Base:
    a: float = 0.0    # documented where declared
    _private: int = 0


@dataclasses.dataclass
class _Derived(_Base):
    """Fields of a base count as documented by the base; private fields are skipped."""
    b: float = 1.0


def test_checker_accepts_a_documented_function():
    assert problems(_good, "_good") == []


def test_checker_names_each_undocumented_parameter_and_missing_returns():
    assert problems(_bad, "m._bad") == ["m._bad: parameter 'y' not documented",
                                        "m._bad: returns a value but has no Returns section"]
    assert problems(_Bad, "m._Bad") == ["m._Bad: parameter 'a' not documented"]
    assert problems(_Fields, "m._Fields") == ["m._Fields: field 'c' not documented"]
    assert problems(_Derived, "m._Derived") == ["m._Derived: field 'b' not documented"]


def test_checker_reads_returns_from_the_body_without_annotation():
    def f():
        """No sections."""
        def inner():
            return 1
        return None
    def g():
        """No sections."""
        return 2
    assert problems(f, "f") == []
    assert problems(g, "g") == ["g: returns a value but has no Returns section"]


if __name__ == "__main__":
    for where, obj in public_objects():
        for msg in problems(obj, where):
            print(msg)
