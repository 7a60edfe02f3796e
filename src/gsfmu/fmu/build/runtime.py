"""The relocatable CPython a self-contained FMU carries (its code: :mod:`gsfmu.fmu.build.frozen`).

Written into an FMU's ``resources/`` by :mod:`gsfmu.fmu.build.build`.

**The runtime** (:func:`collect_runtime`), unless the FMU is built lean (``--runtime host``).
Layout under ``resources/runtime/`` (``X.Y`` the build interpreter's version)::

    lib/libpythonX.Y.so.1.0       the build interpreter's shared libpython, stripped, no run path
    lib/deps/*.so*                non-glibc libraries that the bundled extension modules link
                                  (zlib, bzip2, xz, libffi, libuuid), found through run paths
    lib/pythonXY.zip              the standard library as byte code (no tests, GUI, packaging,
                                  build tools), compiled with relative source paths
    lib/pythonX.Y/lib-dynload/    the standard extension modules whose libraries are bundled
                                  or part of glibc (stripped, no run path)
    lib/pythonX.Y/site-packages/  numpy and numpy.libs (its wheel's own BLAS/gfortran, found
                                  through $ORIGIN run paths), byte code only, without tests,
                                  build tools and the optional subpackages the FMUs' code does
                                  not import
    licenses/                     the licences of CPython and numpy

The shim (:mod:`gsfmu.fmu.build.hostload`) loads it relative to its own file, so the FMU runs on a
Linux x86_64 machine with no Python installed, for any user, from any folder.  What the
runtime needs of the machine (:func:`elf_requirements`): glibc of at least the highest symbol
version its ELF files reference, libstdc++ and libgcc_s (pythonfmu's binary is C++).

Nothing here imports FMI code; gsfmu.fmu.build.build puts the parts into the FMU.
"""
from __future__ import annotations

import os
import py_compile
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy

from gsfmu.fmu.build.frozen import BundleError, byte_code, loaded_modules
from gsfmu.fmu.build.tools import build_tool

_tool = partial(build_tool, error=BundleError,
                purpose="bundle the Python runtime (readelf and strip: binutils; patchelf: pip install patchelf)")

RUNTIME_DIR = "runtime"                                     # under resources/

# The standard library without what an FMU's code never needs (tests, GUI, packaging and
# build tools, terminal and database front ends).
STDLIB_EXCLUDE = {"test", "idlelib", "tkinter", "turtledemo", "ensurepip", "lib2to3", "distutils",
                  "pydoc_data", "venv", "msilib", "sqlite3", "dbm", "curses", "site-packages",
                  "lib-dynload", "__pycache__", "turtle.py", "pydoc.py", "tabnanny.py"}
# Extension modules not bundled: tests, and those linking libraries that are neither glibc nor
# bundled (OpenSSL, ncurses, readline, Tk, sqlite, NIS, libcrypt) or big and unused (_decimal
# has the pure-Python _pydecimal as fallback; the CJK codecs).
DYNLOAD_EXCLUDE = re.compile(r"^(_test.*|xx.*|_xx.*|_ctypes_test|_curses.*|readline|_tkinter|_sqlite3|_ssl|"
                             r"_hashlib|nis|_crypt|_decimal|_codecs_(cn|hk|iso2022|jp|kr|tw)|_dbm|_gdbm|"
                             r"ossaudiodev|audioop|spwd)\.")
# Libraries the target machine provides (glibc and the C++ runtime pythonfmu's binary needs).
SYSTEM_LIBS = re.compile(r"^(libc|libm|libpthread|libdl|librt|libutil|libresolv|ld-linux-x86-64|"
                         r"libstdc\+\+|libgcc_s|linux-vdso)\.so")
# numpy: never tests, build tools or headers; of its optional subpackages only those the FMUs'
# code imports (measured by importing the adapters, :func:`collect_runtime`).
NUMPY_EXCLUDE = {"tests", "f2py", "distutils", "_pyinstaller", "typing", "doc", "include", "__pycache__"}
NUMPY_OPTIONAL = {"random", "fft", "polynomial", "ma", "testing", "ctypeslib", "matrixlib", "rec", "char",
                  "strings", "linalg"}
NUMPY_SKIP_SUFFIXES = (".pyi", ".pxd", ".h", ".c", ".pyc", ".typed", ".txt", ".md")

# The pythonfmu modules its Fmi2Slave needs (the builder and CSV/deploy tools are not needed
# at run time and import much more).




# --------------------------------------------------------------------------- the runtime
@dataclass
class Runtime:
    """A collected runtime: files under ``root`` (to be copied to resources/runtime) and what the
    shim needs to start it (paths relative to resources/runtime).

    Attributes
    ----------
    root : Path
        The collected files.
    python_version : str
    libpython : str
    search_paths : list of str
        sys.path entries, relative to resources/runtime.
    """
    root: Path
    python_version: str                      # e.g. "3.11.7"
    libpython: str                           # e.g. "lib/libpython3.11.so.1.0"
    search_paths: list[str] = field(default_factory=list)


def libpython_file() -> Path:
    """The running (build) interpreter's shared libpython.

    Returns
    -------
    Path

    Raises
    ------
    BundleError
        The interpreter has no shared libpython.
    """
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    path = Path(libdir, soname)
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not soname or not path.is_file():
        raise BundleError(f"no shared libpython for {sys.executable} (looked for {path}); a self-contained FMU "
                          "bundles the build interpreter's, so build with a CPython configured --enable-shared "
                          "(pyenv's builds are), or build lean FMUs with --runtime host")
    return path


def _relocatable(elf: Path, run_path: str) -> None:
    """Strip an ELF file of debug and symbol tables (keeping its dynamic symbols) and set its
    run path to ``run_path`` (relative to ``$ORIGIN``), in place of the build interpreter's
    (patchelf overwrites the old string when the new one fits)."""
    subprocess.run([_tool("strip"), "--strip-unneeded", str(elf)], check=True)
    subprocess.run([_tool("patchelf"), "--set-rpath", run_path, str(elf)], check=True)
    os.chmod(elf, 0o755)


def _needed(elf: Path) -> list[str]:
    """DT_NEEDED entries of an ELF file (readelf -d)."""
    out = subprocess.run([_tool("readelf"), "-d", str(elf)], capture_output=True, text=True, check=True).stdout
    return re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", out)


def _resolve(soname: str) -> Path | None:
    """Where the dynamic linker finds ``soname`` on this machine (ldconfig's cache)."""
    out = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True, check=False).stdout
    for line in out.splitlines():
        parts = line.strip().split(" => ")
        if len(parts) == 2 and parts[0].split()[0] == soname and "x86-64" in parts[0]:
            return Path(parts[1])
    return None


def _version_needs(elf: Path, prefix: str) -> list[tuple[int, ...]]:
    out = subprocess.run([_tool("readelf"), "-V", "-W", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    return [tuple(int(p) for p in v.split(".")) for v in re.findall(rf"Name: {prefix}_([0-9.]+)", out)]


def _tree(src_root: Path, skip):
    """(relative path, file) of every file under ``src_root`` that ``skip(path parts)`` keeps."""
    for dirpath, dirnames, filenames in os.walk(src_root):
        rel_dir = Path(dirpath).relative_to(src_root)
        dirnames[:] = sorted(d for d in dirnames if not skip(rel_dir.parts + (d,)))
        for fn in sorted(filenames):
            if not skip(rel_dir.parts + (fn,)):
                yield rel_dir / fn, Path(dirpath, fn)


def collect_runtime(dest: Path, adapters=()) -> Runtime:
    """Collect the build interpreter's runtime into ``dest`` (see the module docstring), with
    the numpy subpackages that importing ``adapters`` loads.

    Parameters
    ----------
    dest : Path
        Destination folder.
    adapters : iterable of str
        Dotted module names of the FMU adapters.

    Returns
    -------
    Runtime
    """
    if sys.platform != "linux" or os.uname().machine != "x86_64":
        raise BundleError(f"self-contained FMUs are built on Linux x86_64 only, not {sys.platform}/"
                          f"{os.uname().machine}; build lean FMUs with --runtime host")
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    stdlib = Path(sysconfig.get_paths()["stdlib"])
    np_dir = Path(numpy.__file__).parent
    lib = dest / "lib"
    (lib / "deps").mkdir(parents=True, exist_ok=True)

    # libpython, stripped of its symbol tables but not of its dynamic symbols
    lp = libpython_file()
    shutil.copy2(lp, lib / lp.name)
    _relocatable(lib / lp.name, "$ORIGIN/deps")

    stdlib_zip = lib / f"python{sys.version_info.major}{sys.version_info.minor}.zip"
    _write_stdlib_zip(stdlib, stdlib_zip, dest / "scratch.pyc")
    dyn_dest = lib / f"python{ver}" / "lib-dynload"
    _copy_extension_modules(stdlib / "lib-dynload", dyn_dest)
    _copy_numpy(np_dir, lib / f"python{ver}" / "site-packages", adapters)
    _copy_needed_libraries([lib / lp.name, *sorted(dyn_dest.glob("*.so"))], lib / "deps", lp.name)
    _copy_licenses(dest / "licenses", stdlib, np_dir)

    return Runtime(root=dest, python_version=".".join(map(str, sys.version_info[:3])),
                   libpython=f"lib/{lp.name}",
                   search_paths=[f"lib/{stdlib_zip.name}", f"lib/python{ver}/lib-dynload",
                                 f"lib/python{ver}/site-packages"])


def _write_stdlib_zip(stdlib: Path, stdlib_zip: Path, scratch: Path) -> None:
    """The standard library as a zip of legacy sourceless byte code (importable from the zip)."""
    skip_std = lambda parts: (parts[0] in STDLIB_EXCLUDE or "tests" in parts           # noqa: E731
                              or parts[0].startswith("config-"))
    with zipfile.ZipFile(stdlib_zip, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for rel, path in _tree(stdlib, skip_std):
            if rel.suffix != ".py":
                continue
            try:
                byte_code(path, str(rel), scratch, checked=False)
            except py_compile.PyCompileError:  # test data of the standard library, never imported
                continue
            zi = zipfile.ZipInfo(str(rel.with_suffix(".pyc")), date_time=(2020, 1, 1, 0, 0, 0))
            zf.writestr(zi, scratch.read_bytes(), compress_type=zipfile.ZIP_DEFLATED)
    scratch.unlink()


def _copy_extension_modules(dynload: Path, dyn_dest: Path) -> None:
    """The standard library's extension modules, less DYNLOAD_EXCLUDE, made relocatable."""
    dyn_dest.mkdir(parents=True)
    for so in sorted(dynload.iterdir()):
        if so.suffix == ".so" and not DYNLOAD_EXCLUDE.match(so.name):
            shutil.copy2(so, dyn_dest / so.name)
            _relocatable(dyn_dest / so.name, "$ORIGIN/../../deps")


def _copy_numpy(np_dir: Path, site: Path, adapters) -> None:
    """numpy as byte code, without the optional subpackages importing ``adapters`` does not load."""
    used = {m.split(".")[1] for m in loaded_modules(*adapters) if m.startswith("numpy.")}
    unused = NUMPY_OPTIONAL - used
    skip_np = lambda parts: (any(p in NUMPY_EXCLUDE for p in parts) or parts[0] in unused   # noqa: E731
                             or parts[-1].endswith(NUMPY_SKIP_SUFFIXES) or parts[-1] == "conftest.py")
    for rel, path in _tree(np_dir, skip_np):
        out = site / "numpy" / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        if rel.suffix == ".py":
            byte_code(path, str(rel), out.with_suffix(".pyc"), checked=False)
        elif ".so" in rel.name:                    # extension modules
            shutil.copy2(path, out)
    np_libs = np_dir.parent / "numpy.libs"
    if np_libs.is_dir():
        shutil.copytree(np_libs, site / "numpy.libs")


def _copy_needed_libraries(todo: list, deps: Path, libpython_name: str) -> None:
    """The non-glibc libraries the ELF files in ``todo`` need, found through their run paths,
    copied into ``deps`` (and what those need in turn)."""
    seen: set = set()
    while todo:
        for soname in _needed(todo.pop()):
            if SYSTEM_LIBS.match(soname) or soname in seen or soname == libpython_name:
                continue
            seen.add(soname)
            found = _resolve(soname)
            if found is None:
                raise BundleError(f"the bundled runtime needs {soname}, which is not on this machine")
            target = deps / soname
            shutil.copy2(found.resolve(), target)
            _relocatable(target, "$ORIGIN")
            todo.append(target)


def _copy_licenses(lic: Path, stdlib: Path, np_dir: Path) -> None:
    """CPython's and numpy's licence files."""
    lic.mkdir()
    for src, name in ((stdlib / "LICENSE.txt", "CPython-LICENSE.txt"),):
        if src.is_file():
            shutil.copy2(src, lic / name)
    for dist in np_dir.parent.glob("numpy-*.dist-info"):
        for f in dist.rglob("LICENSE*"):
            shutil.copy2(f, lic / f"numpy-{f.name}")


def version_key(v: str) -> tuple[int, ...]:
    """A dotted version as a tuple of ints, for comparison ("" gives ()).

    Parameters
    ----------
    v : str
        e.g. ``"2.34"``.

    Returns
    -------
    tuple of int
    """
    return tuple(int(p) for p in v.split(".")) if v else ()


def elf_requirements(members: dict[str, bytes]) -> tuple[str, str]:
    """(highest GLIBC, highest GLIBCXX symbol version) referenced by the shared objects among
    ``members`` ({archive name: bytes}): what the machine must provide.

    Parameters
    ----------
    members : dict of str to bytes
        Archive members.

    Returns
    -------
    glibc, glibcxx : str
        Dotted versions ("" if none).
    """
    glibc: list[tuple[int, ...]] = []
    glibcxx: list[tuple[int, ...]] = []
    with tempfile.TemporaryDirectory(prefix="gsfmu_elf_") as tmp:
        for k, (name, data) in enumerate(members.items()):
            if data[:4] == b"\x7fELF":                  # shared objects and the proxy's server
                path = Path(tmp, str(k))
                path.write_bytes(data)
                glibc += _version_needs(path, "GLIBC")
                glibcxx += _version_needs(path, "GLIBCXX")
    fmt = lambda v: ".".join(map(str, max(v))) if v else ""                 # noqa: E731
    return fmt(glibc), fmt(glibcxx)


def tree_files(root: Path) -> dict[str, Path]:
    """{posix relative path: file} of every file under ``root``.

    Parameters
    ----------
    root : Path
        A folder.

    Returns
    -------
    dict of str to Path
    """
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*")) if p.is_file()}
