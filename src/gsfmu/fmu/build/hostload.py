"""The native front of the gsfmu FMUs: a shim before pythonfmu's binary that starts Python.

The problem
-----------
pythonfmu 0.7.0 ships one generic native binary, copied into each FMU as
``binaries/linux64/<modelIdentifier>.so``.  It uses the stable ABI and does not link
libpython (its ``Py*`` symbols stay undefined) because it expects to run inside a Python
process.  A C/C++ host (FMUComplianceChecker, co-simulation CLIs) that ``dlopen()``s it with
``RTLD_LOCAL`` therefore fails with ``undefined symbol: _Py_NoneStruct``; and with libpython
preloaded the interpreter pythonfmu starts still finds neither a standard library nor the
packages the FMU's code imports.

The mechanism
-------------
:func:`shim_binaries` compiles a small C shim (``hostload_shim.c``, with gcc against the FMI
2.0 headers shipped with fmpy and, for a self-contained FMU, the build interpreter's
``Python.h``) that takes the place of pythonfmu's binary, which is kept as
``<modelIdentifier>_pythonfmu.so``.  At the first ``fmi2Instantiate`` the shim

1. does nothing special if the process already has an initialized Python exporting its
   symbols (fmpy, libcosimpy, ecospy...) that can run the FMU's code (CPython 3.10 or newer
   with numpy >= :data:`NUMPY_MINIMUM`): the original binary binds to that interpreter
   and the host's environment is never touched (no second libpython is loaded either).
   A self-contained FMU in a Python host that cannot (no numpy, an older one, an older
   CPython) goes into **proxy mode** (``hostload_proxy.c``, said once in the log at info
   level): each instance runs in a server process of its own (``hostload_server.c``,
   ``binaries/linux64/<modelIdentifier>_server``, started with ``posix_spawn``, connected
   by a socketpair) that loads the shim, which there, without a Python host, starts the
   bundled runtime as in step 2; every FMI call is forwarded over the socket and the log
   messages of a call reach the host's logger before it returns.  The check uses
   ``importlib.util.find_spec`` and ``importlib.metadata`` (numpy is not imported) and
   takes out of ``sys.modules`` whatever it imported; the host's ``sys.path``,
   ``sys.modules`` and environment stay as they were, and nothing of the FMU is loaded
   into it.  A server that dies makes its instance's calls return ``fmi2Error``.  A call
   costs one round trip between the processes (``benchmarks/proxy_cost.py``).  A lean FMU
   has no runtime to run elsewhere: in such a host its ``fmi2Instantiate`` fails, the log
   saying that the host needs numpy;
2. in a process without Python, in a **self-contained** FMU (the default of ``gsfmu
   build``), loads the runtime bundled in ``resources/runtime`` (:mod:`gsfmu.fmu.build.runtime`),
   found relative to the shim's own file: libpython with ``RTLD_NOW | RTLD_GLOBAL`` (global
   scope matters: with libpython only in the FMU's local scope extension modules such as
   ``math.so`` fail with ``undefined symbol: PyFloat_Type``), and initializes it with an isolated ``PyConfig``: ``home`` and the
   module search path inside the runtime, no ``site``, no environment variables (a host's
   ``PYTHONHOME``/``PYTHONPATH`` cannot break it), no signal handlers (SIGINT stays the
   host's), no byte code written; the environment is not changed.  In a **lean** FMU
   (``gsfmu build --runtime host``) it loads a shared libpython 3.X (the build's version
   first, then 3.13 down to 3.10) from the library search path and lets pythonfmu
   initialize it from the environment;
3. ``dlopen()``s the original binary (next to the shim) with ``RTLD_LOCAL`` and forwards
   every ``fmi2*`` function that the original exports (read with ``nm -D`` at build time);
4. registers an exit handler that calls pythonfmu's ``finalizePythonInterpreter`` before
   the C++ static destructors run: pythonfmu 0.7.0 otherwise destroys its static
   ``shared_ptr<PyState>`` twice at exit (static destructor, then ELF destructor), which
   aborts a C host with ``free(): corrupted unsorted chunks`` after a successful run.  The
   function is not exported; its offset is read with ``nm`` at build time and checked at
   run time against ``fmi2Instantiate``'s.  The shim is linked ``-z nodelete``
   (pythonfmu's binary is NODELETE already), so the handler runs at process exit;
5. turns errors that the Python side logs into ``fmi2Error`` returns, gives back the
   reference that pythonfmu's ``findClass`` steals from the entry module at every
   instantiation and releases the ``sys.path`` entry it leaks (see the C file);
6. passes pythonfmu the resources folder as a plain path (it only strips ``file://`` and
   decodes ``%20``; ``file:/p`` or other escapes broke it), the FMU's own ``resources/``
   when the host gives none;
7. refuses to instantiate (NULL, the reason logged) for a ``fmuGUID`` other than the FMU's
   own (its modelDescription.xml's, compiled in), a ``fmuType`` other than co-simulation,
   or a resource location of another FMU (a ``slavemodule.txt`` naming another entry
   module, or a modelDescription.xml beside it with another GUID);
8. answers the status inquiries itself (exported even where pythonfmu lacks them):
   ``fmi2GetBooleanStatus(fmi2Terminated)`` is ``fmi2False`` (tools such as
   FMUComplianceChecker and fmusim ask it after a discarded step and stop on true),
   ``fmi2GetStatus(fmi2DoStepStatus)`` is ``fmi2OK`` (no asynchronous steps),
   ``fmi2LastSuccessfulTime`` is pythonfmu's, any other kind ``fmi2Discard``;
9. hands the host FMU-state handles of its own, so that ``fmi2GetFMUstate`` and
   ``fmi2DeSerializeFMUstate`` into an existing state update it, ``fmi2FreeFMUstate``
   sets the pointer to NULL and accepts NULL, ``fmi2SetFMUstate(NULL)`` is ``fmi2Error``,
   and states the host did not free go with the instance;
10. refuses ``fmi2SetString`` values that are NULL or not UTF-8 with ``fmi2Error`` naming
    the value reference (pythonfmu would raise, i.e. ``fmi2Fatal``).

If step 2 or 3 (in proxy mode: starting the server) fails, ``fmi2Instantiate`` returns NULL
and reports the reason, with the paths it tried, through the host's logger callback (stderr
without one); other calls with a NULL component return ``fmi2Error``.  gcc and binutils are
needed at build time, not at run time.

So a self-contained FMU runs in a C/C++ host on its bundled runtime, in the same process;
in a Python host with numpy on the host's interpreter; in a Python host without a usable
numpy on its bundled runtime in server processes.  A lean FMU runs in a Python host with
numpy, or in a C host that can load a shared libpython with numpy.
"""
from __future__ import annotations

import platform
import subprocess
import sys
import sysconfig
import tempfile
from functools import partial
from pathlib import Path

from gsfmu.errors import GsfmuError
from gsfmu.fmu.build.tools import build_tool

SHIM_SOURCE = Path(__file__).with_name("hostload_shim.c")
PROXY_SOURCE = Path(__file__).with_name("hostload_proxy.c")     # linked into a self-contained shim
SERVER_SOURCE = Path(__file__).with_name("hostload_server.c")   # the proxy's server executable
PLATFORM_DIR = "binaries/linux64"
ORIGINAL_SUFFIX = "_pythonfmu"  # pythonfmu's binary becomes <id>_pythonfmu.so
SERVER_SUFFIX = "_server"       # a self-contained FMU's proxy server: <id>_server
# The oldest numpy the FMUs' code supports (pyproject's numpy>=): a Python host with an older
# one, or none, runs a self-contained FMU in proxy mode.
NUMPY_MINIMUM = (2, 0)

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


class HostLoadError(GsfmuError, RuntimeError):
    """The FMU cannot be made host-loadable (missing tool, binary or libpython)."""


_tool = partial(build_tool, error=HostLoadError, purpose="build the FMU shim")


def fmi2_headers_dir() -> Path:
    """Directory of the FMI 2.0 C headers shipped with fmpy.

    Returns
    -------
    Path
    """
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise HostLoadError(f"fmpy's FMI 2.0 headers not found in {d}")
    return d


def exported_fmi2_functions(so_path: Path) -> list[str]:
    """The fmi2* functions defined and exported by a shared library (``nm -D``).

    Parameters
    ----------
    so_path : Path
        A shared library.

    Returns
    -------
    list of str
        Sorted function names.
    """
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


def lean_sonames() -> list[str]:
    """The libpython sonames a lean FMU tries in a process without Python: the build
    interpreter's version first, then 3.13 down to 3.10.

    Returns
    -------
    list of str
    """
    own = f"libpython{sys.version_info.major}.{sys.version_info.minor}.so.1.0"
    return [own] + [f"libpython3.{m}.so.1.0" for m in (13, 12, 11, 10) if f"libpython3.{m}.so.1.0" != own]


def build_shim(original_so: Path, original_name: str, model: str, out_so: Path, runtime=None,
               guid: str | None = None, entry: str | None = None) -> None:
    """Compile the shim for pythonfmu's binary ``original_so`` (kept as ``original_name`` next
    to it); ``runtime`` (a :class:`gsfmu.fmu.build.runtime.Runtime`) for a self-contained FMU,
    None for a lean one.  With ``guid`` and ``entry`` the shim refuses to instantiate for
    another GUID or for the resources of another FMU.

    Parameters
    ----------
    original_so : Path
        pythonfmu's binary.
    original_name : str
        Its file name next to the shim.
    model : str
        FMU name.
    out_so : Path
        The shim to write.
    runtime : Runtime, optional
        The bundled runtime (None: lean).
    guid : str, optional
        The GUID of the FMU's modelDescription.xml.
    entry : str, optional
        The entry module that the FMU's ``resources/slavemodule.txt`` names.
    """
    gcc = _tool("gcc")
    functions = exported_fmi2_functions(original_so)
    finalize = _symbol_offset(original_so, "finalizePythonInterpreter", dynamic=False)
    instantiate = _symbol_offset(original_so, "fmi2Instantiate", dynamic=True)
    includes = ["-I", str(fmi2_headers_dir())]
    config = [
        f"#define GSFMU_ORIGINAL {_c_string(original_name)}",
        f"#define GSFMU_MODEL {_c_string(model)}",
        *(f"#define HAVE_{name} 1" for name in functions),
        # For the exit-time double-free workaround (see hostload_shim.c).
        f"#define GSFMU_FINALIZE_OFFSET {finalize:#x}",
        f"#define GSFMU_INSTANTIATE_OFFSET {instantiate:#x}",
    ]
    if guid is not None:
        config.append(f"#define GSFMU_GUID {_c_string(guid)}")
    if entry is not None:
        config.append(f"#define GSFMU_ENTRY {_c_string(entry)}")
    sources = [str(SHIM_SOURCE)]
    if runtime is not None:
        config += ["#define GSFMU_BUNDLED_RUNTIME 1",
                   f"#define GSFMU_LIBPYTHON {_c_string(runtime.libpython)}",
                   f"#define GSFMU_SEARCH_PATHS {_c_string(','.join(runtime.search_paths))}",
                   # proxy mode (hostload_proxy.c)
                   f"#define GSFMU_SHIM {_c_string(out_so.name)}",
                   f"#define GSFMU_SERVER {_c_string(out_so.stem + SERVER_SUFFIX)}",
                   f"#define GSFMU_NUMPY_MIN_MAJOR {NUMPY_MINIMUM[0]}",
                   f"#define GSFMU_NUMPY_MIN_MINOR {NUMPY_MINIMUM[1]}"]
        includes += ["-I", sysconfig.get_paths()["include"]]
        sources.append(str(PROXY_SOURCE))
    else:
        config.append(f"#define GSFMU_LIBPYTHON_SONAMES {_c_string(','.join(lean_sonames()))}")
    with tempfile.TemporaryDirectory(prefix="gsfmu_shim_") as tmp:
        Path(tmp, "gsfmu_shim_config.h").write_text("\n".join(config) + "\n")
        cmd = [gcc, "-shared", "-fPIC", "-O2", "-s", "-fvisibility=hidden", "-Wall",
               "-I", tmp, *includes, *sources, "-o", str(out_so), "-ldl", "-pthread",
               "-Wl,-z,nodelete"]  # never unloaded, like the original (see the C file)
        _compile(cmd, tmp, "the FMU shim")


def _compile(cmd: list[str], cwd, what: str) -> None:
    res = subprocess.run(cmd, check=False, capture_output=True, text=True, cwd=cwd)
    if res.returncode != 0:
        raise HostLoadError(f"compiling {what} failed:\n{' '.join(cmd)}\n{res.stderr}")


def build_server(out: Path) -> None:
    """Compile the proxy's server executable (``hostload_server.c``), which a self-contained
    FMU starts once per instance in a Python host that cannot run its code.

    Parameters
    ----------
    out : Path
        The executable to write.
    """
    cmd = [_tool("gcc"), "-O2", "-s", "-Wall", "-I", str(fmi2_headers_dir()), "-I", str(SHIM_SOURCE.parent),
           str(SERVER_SOURCE), "-o", str(out), "-ldl"]
    with tempfile.TemporaryDirectory(prefix="gsfmu_server_") as tmp:
        _compile(cmd, tmp, "the FMU's proxy server")


def shim_binaries(original: bytes, model_id: str, model: str, runtime=None, guid: str | None = None,
                  entry: str | None = None) -> dict[str, bytes]:
    """{archive member: bytes} of an FMU's ``binaries/linux64``: the shim as
    ``<model_id>.so``, pythonfmu's binary ``original`` as ``<model_id>_pythonfmu.so`` and, in
    a self-contained FMU, the proxy's server as ``<model_id>_server``.

    Parameters
    ----------
    original : bytes
        pythonfmu's binary.
    model_id : str
        The FMU's modelIdentifier.
    model : str
        FMU name.
    runtime : Runtime, optional
        The bundled runtime (None: lean).
    guid, entry : str, optional
        The FMU's GUID and entry module (see :func:`build_shim`).

    Returns
    -------
    dict of str to bytes
    """
    if sys.platform != "linux" or platform.machine() not in ("x86_64", "amd64"):
        raise HostLoadError(f"the FMUs' native front is built on Linux x86_64 only, not "
                            f"{sys.platform}/{platform.machine()}")
    with tempfile.TemporaryDirectory(prefix="gsfmu_hostload_") as tmp:
        orig = Path(tmp, f"{model_id}{ORIGINAL_SUFFIX}.so")
        orig.write_bytes(original)
        shim = Path(tmp, f"{model_id}.so")
        build_shim(orig, orig.name, model, shim, runtime, guid, entry)
        out = {f"{PLATFORM_DIR}/{model_id}.so": shim.read_bytes(), f"{PLATFORM_DIR}/{orig.name}": original}
        if runtime is not None:
            server = Path(tmp, f"{model_id}{SERVER_SUFFIX}")
            build_server(server)
            out[f"{PLATFORM_DIR}/{server.name}"] = server.read_bytes()
        return out
