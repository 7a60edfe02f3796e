"""The code a self-contained FMU carries under a private name (:mod:`gsfmu.fmu.build.build` writes it).

The ``gsfmu`` modules an FMU's Python side
imports (found by importing its adapter in a clean subprocess, :func:`project_modules`), and
the part of pythonfmu's Python package the adapters use, are copied under a name private to
that FMU build, ``gsfmu_<Model>_<digest>`` (the digest covers every copied byte and the FMU's
data).  pythonfmu FMUs share one interpreter and one ``sys.modules`` per process, so two FMUs
built from different versions of the code, loaded side by side, each run their own code.
The copy is the source (pure Python, for hosts of any CPython 3.10-3.13) plus byte code of
the build interpreter's version, compiled with the source path relative (as ``compileall -d``
does) and hash-checked (PEP 552), since unzipping does not keep modification times.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import py_compile
import re
import subprocess
import sys
from pathlib import Path

from gsfmu.errors import GsfmuError

PACKAGE_ROOT = Path(__file__).resolve().parents[2]          # src/gsfmu
PYTHONFMU_MODULES = ("fmi2slave", "enums", "variables", "logmsg", "default_experiment", "_version")
VENDORED_PYTHONFMU = "_pythonfmu"                           # inside the private package


class BundleError(GsfmuError, RuntimeError):
    """A self-contained FMU cannot be assembled (missing libpython, tool or module)."""


def loaded_modules(*adapters: str) -> list[str]:
    """The modules (dotted names) loaded by importing the ``adapters`` in a fresh interpreter
    of this source tree: the closure of what the FMUs' code imports.

    Parameters
    ----------
    *adapters : str
        Dotted module names.

    Returns
    -------
    list of str
        Sorted module names.

    Raises
    ------
    BundleError
        The import failed.
    """
    code = ("import sys, importlib, json\nfor a in sys.argv[1:]: importlib.import_module(a)\n"
            "print(json.dumps(sorted(sys.modules)))")
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_ROOT.parent)}
    res = subprocess.run([sys.executable, "-c", code, *adapters], capture_output=True, text=True, env=env,
                         check=False)
    if res.returncode != 0:
        raise BundleError(f"importing {adapters} to find their modules failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout)


def project_modules(adapter: str) -> list[str]:
    """The ``gsfmu`` modules that importing ``adapter`` loads.

    Parameters
    ----------
    adapter : str
        Dotted module name.

    Returns
    -------
    list of str
    """
    return [m for m in loaded_modules(adapter) if m == "gsfmu" or m.startswith("gsfmu.")]


def _module_file(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise BundleError(f"module {name} not found")
    return Path(spec.origin)


def _pythonfmu_dir() -> Path:
    return _module_file("pythonfmu").parent


_ABSOLUTE_PYTHONFMU = re.compile(r"^(\s*)from pythonfmu(\.\w+)? import", re.M)
_FROM_GSFMU = re.compile(r"^(\s*)from gsfmu((?:\.\w+)*) import", re.M)
_IMPORT_GSFMU_AS = re.compile(r"^(\s*)import gsfmu((?:\.\w+)*)\.(\w+) as (\w+)\s*$", re.M)


def _vendor_imports(source: str, depth: int) -> str:
    """Absolute imports -> relative ones inside the private package (``depth`` = the module's
    package depth below it): ``from gsfmu.a import x`` and ``import gsfmu.a.b as c`` of the
    package's own modules, and ``from pythonfmu[.mod] import`` of the vendored copy."""
    dots = "." * (depth + 1)
    source = _ABSOLUTE_PYTHONFMU.sub(
        lambda m: f"{m.group(1)}from {dots}{VENDORED_PYTHONFMU}{m.group(2) or ''} import", source)
    source = _FROM_GSFMU.sub(lambda m: f"{m.group(1)}from {dots}{m.group(2)[1:]} import", source)
    return _IMPORT_GSFMU_AS.sub(lambda m: f"{m.group(1)}from {dots}{m.group(2)[1:]} import {m.group(3)} as {m.group(4)}",
                                source)


def freeze_package(modules: list[str]) -> dict[str, bytes]:
    """{relative path: source bytes} of the private package: the ``gsfmu`` ``modules`` (their
    package ``__init__``s among them) and the vendored pythonfmu, written by
    :func:`write_package`.

    Parameters
    ----------
    modules : list of str
        Dotted ``gsfmu`` module names.

    Returns
    -------
    dict of str to bytes
    """
    files: dict[str, bytes] = {}
    for name in modules:
        path = _module_file(name)
        rel = Path(*name.split(".")[1:])
        rel = rel / "__init__.py" if path.name == "__init__.py" else rel.with_suffix(".py")
        depth = len(rel.parts) - 1
        text = _vendor_imports(path.read_text(encoding="utf-8"), depth)
        if re.search(r"^\s*(import|from)\s+(pythonfmu|gsfmu)\b", text, re.M):
            raise BundleError(f"{path} imports pythonfmu or gsfmu in a way the freezer does not rewrite")
        files[str(rel)] = text.encode()
    pfmu = _pythonfmu_dir()
    files[f"{VENDORED_PYTHONFMU}/__init__.py"] = (
        b'"""The part of pythonfmu (https://github.com/NTNU-IHB/PythonFMU, MIT licence) that an FMU '
        b'runs, vendored by gsfmu build."""\n')
    for mod in PYTHONFMU_MODULES:
        files[f"{VENDORED_PYTHONFMU}/{mod}.py"] = (pfmu / f"{mod}.py").read_bytes()
    for lic in sorted(pfmu.parent.glob("pythonfmu-*.dist-info/**/LICENSE*"), key=str)[:1]:
        files[f"{VENDORED_PYTHONFMU}/LICENSE"] = lic.read_bytes()
    return files


def package_digest(model: str, files: dict[str, bytes], data: dict[str, bytes]) -> str:
    """12 hex digits of SHA-256 over the model name, the package files and the FMU's data.

    Parameters
    ----------
    model : str
        FMU name.
    files : dict of str to bytes
        Package files by relative path.
    data : dict of str to bytes
        The FMU's data files by archive name.

    Returns
    -------
    str
    """
    h = hashlib.sha256(model.encode())
    for group in (files, data):
        for rel in sorted(group):
            h.update(rel.encode() + b"\0" + hashlib.sha256(group[rel]).digest())
    return h.hexdigest()[:12]


def byte_code(source_file: Path, display_name: str, out: Path, checked: bool = True) -> Path:
    """Write the byte code of ``source_file`` for the running interpreter to ``out``, with
    ``co_filename`` = ``display_name`` (a relative path) and hash-based invalidation (PEP 552:
    unzipping does not keep modification times; ``checked``: against the source next to it).

    Parameters
    ----------
    source_file : Path
        The ``.py`` file.
    display_name : str
        Relative path recorded as ``co_filename``.
    out : Path
        The ``.pyc`` to write.
    checked : bool
        Checked (True) or unchecked hash-based invalidation.

    Returns
    -------
    Path
        ``out``.
    """
    mode = py_compile.PycInvalidationMode.CHECKED_HASH if checked else py_compile.PycInvalidationMode.UNCHECKED_HASH
    py_compile.compile(str(source_file), str(out), dfile=display_name, doraise=True, invalidation_mode=mode)
    return out


def write_package(files: dict[str, bytes], dest: Path, name: str) -> None:
    """Write the private package ``name`` into ``dest/name``: sources and their byte code.

    Parameters
    ----------
    files : dict of str to bytes
        As from :func:`freeze_package`.
    dest : Path
        Parent folder.
    name : str
        Package name.
    """
    tag = sys.implementation.cache_tag
    for rel, src in files.items():
        path = dest / name / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(src)
        if rel.endswith(".py"):
            pyc = path.parent / "__pycache__" / f"{path.stem}.{tag}.pyc"
            byte_code(path, f"{name}/{rel}", pyc)
