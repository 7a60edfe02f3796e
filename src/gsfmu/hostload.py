"""Make pythonfmu FMUs loadable by non-Python (C/C++) FMI hosts.

The problem
-----------
pythonfmu 0.7.0 ships one generic native binary, copied into each FMU as
``binaries/linux64/<modelIdentifier>.so``.  It does not link libpython (its
``Py*`` symbols, e.g. ``_Py_NoneStruct``, stay undefined) because it expects to
run inside a Python process.  A C/C++ host (FMUComplianceChecker, co-simulation
CLIs) that ``dlopen()``s it with ``RTLD_LOCAL`` therefore fails with
``undefined symbol: _Py_NoneStruct``.  Preloading libpython is not enough
either: the interpreter that pythonfmu starts lazily in the first
``fmi2Instantiate`` then finds neither its standard library (no ``PYTHONHOME``)
nor the packages of the virtual environment the FMU was built in.

The mechanism
-------------
:func:`make_host_loadable` post-processes the ``.fmu`` in place:

* pythonfmu's binary is renamed ``<modelIdentifier>_pythonfmu.so`` and a small C
  shim (``hostload_shim.c``, compiled here with gcc against the FMI 2.0 headers
  shipped with fmpy) takes its place.  On the first FMI call the shim

  1. does nothing special if the process already has an initialized Python
     exporting its symbols (fmpy, libcosimpy...): the original binary binds to
     that interpreter exactly as before, and the host's environment is never
     touched (no second libpython is loaded either);
  2. otherwise ``dlopen()``s libpython (absolute path recorded at build time)
     with ``RTLD_NOW | RTLD_GLOBAL``.  Global scope matters: with libpython only
     in the FMU's local scope (e.g. ``patchelf --add-needed``) the original
     binary loads but extension modules such as ``math.so`` fail with
     ``undefined symbol: PyFloat_Type``.  It must happen before Python imports
     any extension module, hence before the original binary runs;
  3. if that Python is not initialized yet and ``PYTHONHOME`` is unset, sets
     ``PYTHONHOME`` to the build interpreter's ``sys.base_prefix`` so that the
     embedded interpreter finds its standard library;
  4. ``dlopen()``s the original binary (next to the shim, located with
     ``dladdr``) with ``RTLD_LOCAL`` and forwards every ``fmi2*`` function that
     the original exports (the list is read with ``nm -D`` at build time).

  5. registers an exit handler that calls pythonfmu's
     ``finalizePythonInterpreter`` before the C++ static destructors run:
     pythonfmu 0.7.0 otherwise destroys its static ``shared_ptr<PyState>``
     twice at exit (static destructor, then ELF destructor), which aborts a
     C host with ``free(): corrupted unsorted chunks`` after a successful run.
     The function is not exported; its offset is read with ``nm`` at build
     time and checked at run time against ``fmi2Instantiate``'s.  This is done
     in Python hosts too (a second FMU in a C host also sees an initialized
     Python); there it only drops an idle object after ``Py_FinalizeEx``.
     The shim is linked ``-z nodelete`` (pythonfmu's binary is NODELETE
     already), so the handler runs at process exit, not at ``dlclose``.

  If step 2 or 4 fails, ``fmi2Instantiate`` returns NULL and reports the reason
  through the host's logger callback; other calls with a NULL component return
  ``fmi2Error``.
* ``resources/python_env.json`` records ``base_prefix``, ``libpython`` and
  ``site_dirs`` (the build interpreter's site-packages directories).  The FMU
  scripts call ``site.addsitedir()`` on each ``site_dirs`` entry when their
  imports fail, which makes the venv (and its ``.pth``-based editable installs)
  visible inside the embedded interpreter.

Limits
------
* The FMU runs only on a machine where the build interpreter (its libpython,
  standard library and site-packages) exists at the recorded absolute paths,
  i.e. the machine where the project is installed.
* Linux x86_64 only (``binaries/linux64``); Windows/macOS binaries are left
  untouched and the Windows case is out of scope.
* CPython must have been built with a shared libpython (``--enable-shared``,
  e.g. pyenv's builds here).  Debian's ``/usr/bin/python3`` is linked
  statically although its sysconfig advertises a libpython: building with it
  records Debian's separate ``libpython3.X.so`` package (which must then be
  installed), and mixing the two is a known hazard.  For Python hosts the shim
  avoids the clash by reusing an already-initialized interpreter.
* gcc and nm (binutils) are needed at build time, not at run time.
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import site
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

SHIM_SOURCE = Path(__file__).with_name("hostload_shim.c")
PLATFORM_DIR = "binaries/linux64"
ORIGINAL_SUFFIX = "_pythonfmu"  # pythonfmu's binary becomes <id>_pythonfmu.so
ENV_JSON = "resources/python_env.json"

# Every function of fmi2Functions.h (common, model exchange, co-simulation).
FMI2_FUNCTIONS = (
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging",
    "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetupExperiment",
    "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset",
    "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
    "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
    "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep", "fmi2SetTime", "fmi2SetContinuousStates",
    "fmi2GetDerivatives", "fmi2GetEventIndicators", "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
)


class HostLoadError(RuntimeError):
    """The FMU cannot be made host-loadable (missing tool, binary or libpython)."""


def libpython_path() -> str:
    """Absolute path of the shared libpython of the running interpreter."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    path = os.path.join(libdir, soname)
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not soname or not os.path.isfile(path):
        raise HostLoadError(
            f"no shared libpython for {sys.executable} (looked for {path!r}); "
            "a CPython built with --enable-shared is required"
        )
    return path


def python_env() -> dict:
    """What the FMU needs to know about the build interpreter (python_env.json)."""
    site_dirs = list(site.getsitepackages())
    user = site.getusersitepackages()
    if user and os.path.isdir(user):
        site_dirs.append(user)
    return {
        "base_prefix": sys.base_prefix,
        "libpython": libpython_path(),
        "site_dirs": site_dirs,
        "prefix": sys.prefix,
        "version": platform.python_version(),
    }


def fmi2_headers_dir() -> Path:
    """Directory of the FMI 2.0 C headers shipped with fmpy."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise HostLoadError(f"fmpy's FMI 2.0 headers not found in {d}")
    return d


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise HostLoadError(f"{name!r} not found on PATH; it is needed to build the FMU shim")
    return path


def exported_fmi2_functions(so_path: Path) -> list[str]:
    """The fmi2* functions defined and exported by a shared library (``nm -D``)."""
    out = subprocess.run([_tool("nm"), "-D", "--defined-only", str(so_path)],
                         check=True, capture_output=True, text=True).stdout
    names = {line.split()[-1] for line in out.splitlines() if line.split()[-1:]}
    found = sorted(n for n in names if n.startswith("fmi2"))
    unknown = set(found) - set(FMI2_FUNCTIONS)
    if unknown:
        raise HostLoadError(f"{so_path} exports unknown FMI functions {sorted(unknown)}")
    if "fmi2Instantiate" not in found:
        raise HostLoadError(f"{so_path} does not export fmi2Instantiate")
    return found


def _symbol_offset(so_path: Path, name: str, dynamic: bool) -> int:
    """Offset of a defined text symbol (``nm``, or ``nm -D``), 0 if absent."""
    cmd = [_tool("nm"), *(["-D"] if dynamic else []), "--defined-only", str(so_path)]
    res = subprocess.run(cmd, check=False, capture_output=True, text=True)
    for line in res.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[1] == "T" and parts[2] == name:
            return int(parts[0], 16)
    return 0


def _c_string(s: str) -> str:
    """A C string literal for s."""
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def build_shim(original_so: Path, original_name: str, out_so: Path, env: dict) -> None:
    """Compile the shim that loads libpython, then ``original_name`` (next to it)."""
    gcc = _tool("gcc")
    functions = exported_fmi2_functions(original_so)
    finalize = _symbol_offset(original_so, "finalizePythonInterpreter", dynamic=False)
    instantiate = _symbol_offset(original_so, "fmi2Instantiate", dynamic=True)
    with tempfile.TemporaryDirectory(prefix="gsfmu_shim_") as tmp:
        config = [
            f"#define GSFMU_LIBPYTHON {_c_string(env['libpython'])}",
            f"#define GSFMU_PYTHONHOME {_c_string(env['base_prefix'])}",
            f"#define GSFMU_ORIGINAL {_c_string(original_name)}",
            *(f"#define HAVE_{name} 1" for name in functions),
            # For the exit-time double-free workaround (see hostload_shim.c).
            f"#define GSFMU_FINALIZE_OFFSET {finalize:#x}",
            f"#define GSFMU_INSTANTIATE_OFFSET {instantiate:#x}",
        ]
        Path(tmp, "gsfmu_shim_config.h").write_text("\n".join(config) + "\n")
        cmd = [gcc, "-shared", "-fPIC", "-O2", "-s", "-fvisibility=hidden",
               "-I", tmp, "-I", str(fmi2_headers_dir()),
               str(SHIM_SOURCE), "-o", str(out_so), "-ldl", "-pthread",
               "-Wl,-z,nodelete"]  # never unloaded, like the original (see the C file)
        res = subprocess.run(cmd, check=False, capture_output=True, text=True)
        if res.returncode != 0:
            raise HostLoadError(f"compiling the FMU shim failed:\n{' '.join(cmd)}\n{res.stderr}")


def _model_identifiers(model_description: bytes) -> list[str]:
    root = ET.fromstring(model_description)
    ids = {el.get("modelIdentifier") for tag in ("CoSimulation", "ModelExchange")
           for el in root.findall(tag)}
    return sorted(i for i in ids if i)


def make_host_loadable(fmu_path: str | os.PathLike) -> Path:
    """Post-process a pythonfmu-built FMU in place so that C/C++ hosts can run it.

    Replaces ``binaries/linux64/<modelIdentifier>.so`` by the shim (keeping
    pythonfmu's binary as ``<modelIdentifier>_pythonfmu.so``) and writes
    ``resources/python_env.json``.  Idempotent: on an already processed FMU the
    kept pythonfmu binary is re-wrapped, never the shim.  Returns the FMU path.
    Raises :class:`HostLoadError` if gcc/nm, a shared libpython or the linux64
    binary is missing.
    """
    fmu_path = Path(fmu_path)
    if sys.platform != "linux" or platform.machine() not in ("x86_64", "amd64"):
        raise HostLoadError(f"host-loadable FMUs are built on Linux x86_64 only, not "
                            f"{sys.platform}/{platform.machine()}")
    env = python_env()
    _tool("gcc")

    with zipfile.ZipFile(fmu_path) as zf:
        infos = zf.infolist()
        data = {i.filename: zf.read(i) for i in infos}
    if "modelDescription.xml" not in data:
        raise HostLoadError(f"{fmu_path} has no modelDescription.xml")
    ids = _model_identifiers(data["modelDescription.xml"])
    if not ids:
        raise HostLoadError(f"{fmu_path}: no modelIdentifier in modelDescription.xml")

    replaced: dict[str, bytes] = {}
    for mid in ids:
        shim_name = f"{PLATFORM_DIR}/{mid}.so"
        orig_name = f"{PLATFORM_DIR}/{mid}{ORIGINAL_SUFFIX}.so"
        # An already processed FMU keeps pythonfmu's binary under orig_name.
        original = data.get(orig_name, data.get(shim_name))
        if original is None:
            raise HostLoadError(f"{fmu_path} has no {shim_name} (no Linux x86_64 binary)")
        with tempfile.TemporaryDirectory(prefix="gsfmu_hostload_") as tmp:
            orig_file = Path(tmp, Path(orig_name).name)
            orig_file.write_bytes(original)
            shim_file = Path(tmp, Path(shim_name).name)
            build_shim(orig_file, orig_file.name, shim_file, env)
            replaced[shim_name] = shim_file.read_bytes()
        replaced[orig_name] = original
    replaced[ENV_JSON] = (json.dumps(env, indent=2) + "\n").encode()

    # Rewrite atomically: a temp file in the same directory, then os.replace.
    # New entries reuse the timestamp of the modelDescription so that a second
    # run gives the same archive.
    stamp = next(i.date_time for i in infos if i.filename == "modelDescription.xml")
    fd, tmp_path = tempfile.mkstemp(dir=fmu_path.parent, prefix=fmu_path.name, suffix=".tmp")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as out:
            for info in infos:
                if info.filename not in replaced:
                    out.writestr(info, data[info.filename])
            for name in sorted(replaced):
                zi = zipfile.ZipInfo(name, date_time=stamp)
                zi.compress_type = zipfile.ZIP_DEFLATED
                zi.external_attr = (0o755 if name.endswith(".so") else 0o644) << 16
                out.writestr(zi, replaced[name])
        os.chmod(tmp_path, fmu_path.stat().st_mode & 0o777)
        os.replace(tmp_path, fmu_path)
    except BaseException:
        os.unlink(tmp_path)
        raise
    return fmu_path
