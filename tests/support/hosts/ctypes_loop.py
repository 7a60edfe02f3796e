"""The closed loop of tests/support/c_host/fmi2_loop.c in a Python host that has nothing but the
standard library: the FMUs' shims driven with ctypes.  ``python ctypes_loop.py SPEC
[options]`` prints the same lines as ``fmi2_loop SPEC``, then ``#name=value`` lines:

- ``#sys.path-unchanged``, ``#sys.modules-unchanged``, ``#environ-unchanged`` (os.environ
  and the C environment), compared with before the FMUs were loaded;
- ``#numpy-importable`` (find_spec, then an import attempt) after the FMUs ran;
- ``#bundled-runtime-mapped``: whether a file of an FMU's resources/runtime is mapped here;
- ``#children``: how many child processes this host has once the FMUs are instantiated;
- ``#seconds-instantiate`` (all FMUs) and ``#seconds-per-step`` (the loop);
- with ``--rollback K``: after K steps each slave's FMU state is taken and serialized, the
  run goes to its end, the state is restored and the remaining steps are run again
  (``#rollback-identical``), then the same with the deserialized state
  (``#deserialized-identical``);
- with ``--long-step SLAVE``: before the run, a doStep of 10 s on SLAVE (the controller
  refuses it: longer than its max_step): its status (``#long-step-status``) and the
  warning logged in this thread during the call (``#long-step-warning``);
- with ``--kill-server-after K``: after K steps SIGKILL the oldest child process of this
  host (the first FMU's server in proxy mode), then step once more and print each slave's
  doStep status (``#status-after-kill``) and the next call's (``#status-next-call``).

The FMUs' log messages go to stderr.  Standalone on purpose: it is run by interpreters of
other versions, in virtual environments without any package."""
import ctypes as C
import importlib.util
import os
import signal
import sys
import threading
import time

OK, ERROR = 0, 3


class Callbacks(C.Structure):
    pass


# The shims log with the format "%s" and the text as the one variadic argument, which the
# x86-64 calling convention passes like a sixth fixed one.
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.c_char_p)
Callbacks._fields_ = [("logger", LOGGER), ("allocateMemory", C.c_void_p), ("freeMemory", C.c_void_p),
                      ("stepFinished", C.c_void_p), ("componentEnvironment", C.c_void_p)]


LOGGED = []                          # (thread id, status, text) of every message


@LOGGER
def _log(env, name, status, category, message, arg):
    text = (arg if message == b"%s" else message or b"").decode(errors="replace")
    LOGGED.append((threading.get_ident(), status, text))
    sys.stderr.write(f"[{status}] {(name or b'').decode()} {(category or b'').decode()}: {text}\n")


_libc = C.CDLL(None)
CALLBACKS = Callbacks(_log, C.cast(_libc.calloc, C.c_void_p), C.cast(_libc.free, C.c_void_p), None, None)


def c_environment() -> list:
    env = C.POINTER(C.c_char_p).in_dll(_libc, "environ")
    out, i = [], 0
    while env[i] is not None:
        out.append(env[i])
        i += 1
    return sorted(out)


class Fmu:
    """One instance, through the FMU's shim."""

    def __init__(self, name, unzipped, model_id, guid):
        self.lib = lib = C.CDLL(os.path.join(unzipped, "binaries", "linux64", model_id + ".so"))
        vrs, size = C.POINTER(C.c_uint), C.c_size_t
        sig = {
            "fmi2Instantiate": (C.c_void_p, [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.POINTER(Callbacks),
                                             C.c_int, C.c_int]),
            "fmi2FreeInstance": (None, [C.c_void_p]),
            "fmi2SetupExperiment": (C.c_int, [C.c_void_p, C.c_int, C.c_double, C.c_double, C.c_int, C.c_double]),
            "fmi2EnterInitializationMode": (C.c_int, [C.c_void_p]),
            "fmi2ExitInitializationMode": (C.c_int, [C.c_void_p]),
            "fmi2Terminate": (C.c_int, [C.c_void_p]),
            "fmi2GetReal": (C.c_int, [C.c_void_p, vrs, size, C.POINTER(C.c_double)]),
            "fmi2SetReal": (C.c_int, [C.c_void_p, vrs, size, C.POINTER(C.c_double)]),
            "fmi2SetInteger": (C.c_int, [C.c_void_p, vrs, size, C.POINTER(C.c_int)]),
            "fmi2SetBoolean": (C.c_int, [C.c_void_p, vrs, size, C.POINTER(C.c_int)]),
            "fmi2SetString": (C.c_int, [C.c_void_p, vrs, size, C.POINTER(C.c_char_p)]),
            "fmi2DoStep": (C.c_int, [C.c_void_p, C.c_double, C.c_double, C.c_int]),
            "fmi2GetFMUstate": (C.c_int, [C.c_void_p, C.POINTER(C.c_void_p)]),
            "fmi2SetFMUstate": (C.c_int, [C.c_void_p, C.c_void_p]),
            "fmi2FreeFMUstate": (C.c_int, [C.c_void_p, C.POINTER(C.c_void_p)]),
            "fmi2SerializedFMUstateSize": (C.c_int, [C.c_void_p, C.c_void_p, C.POINTER(C.c_size_t)]),
            "fmi2SerializeFMUstate": (C.c_int, [C.c_void_p, C.c_void_p, C.c_char_p, C.c_size_t]),
            "fmi2DeSerializeFMUstate": (C.c_int, [C.c_void_p, C.c_char_p, C.c_size_t, C.POINTER(C.c_void_p)]),
        }
        for fn, (res, args) in sig.items():
            f = getattr(lib, fn)
            f.restype, f.argtypes = res, args
        uri = "file://" + os.path.join(os.path.abspath(unzipped), "resources")
        self.c = lib.fmi2Instantiate(name.encode(), 1, guid.encode(), uri.encode(), C.byref(CALLBACKS), 0, 1)
        if not self.c:
            raise RuntimeError(f"fmi2Instantiate of {name} returned NULL")

    def check(self, status, what):
        if status != OK:
            raise RuntimeError(f"{what} returned {status}")

    def call(self, fn, *args):
        self.check(getattr(self.lib, fn)(self.c, *args), fn)

    def get_real(self, vr):
        v = C.c_double()
        self.call("fmi2GetReal", (C.c_uint * 1)(vr), 1, C.byref(v))
        return v.value

    def set(self, kind, vr, value):
        ref = (C.c_uint * 1)(vr)
        if kind == "real":
            self.call("fmi2SetReal", ref, 1, (C.c_double * 1)(float(value)))
        elif kind in ("integer", "boolean"):
            v = int(value) if kind == "integer" else int(value == "1")
            self.call("fmi2SetInteger" if kind == "integer" else "fmi2SetBoolean", ref, 1, (C.c_int * 1)(v))
        else:
            self.call("fmi2SetString", ref, 1, (C.c_char_p * 1)(value.encode()))

    def get_state(self):
        s = C.c_void_p()
        self.call("fmi2GetFMUstate", C.byref(s))
        return s

    def serialize(self, s):
        n = C.c_size_t()
        self.call("fmi2SerializedFMUstateSize", s, C.byref(n))
        buf = C.create_string_buffer(n.value)
        self.call("fmi2SerializeFMUstate", s, buf, n)
        return buf.raw

    def deserialize(self, blob):
        s = C.c_void_p()
        self.call("fmi2DeSerializeFMUstate", blob, len(blob), C.byref(s))
        return s

    def free_state(self, s):
        self.call("fmi2FreeFMUstate", C.byref(s))
        assert not s.value, "fmi2FreeFMUstate left the state pointer set"


def children() -> list:
    """This process's child processes, oldest first."""
    me, out = str(os.getpid()), []
    for pid in sorted((p for p in os.listdir("/proc") if p.isdigit()), key=int):
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me:
            out.append(int(pid))
    return out


def main(argv):
    spec = argv[0]
    opts = dict(zip(argv[1::2], argv[2::2]))
    rollback = int(opts.get("--rollback", -1))
    kill_after = int(opts.get("--kill-server-after", -1))
    before = (list(sys.path), set(sys.modules), dict(os.environ), c_environment())
    slaves, order, conns, recs, steps, out = {}, [], [], [], [], []
    t0 = 0.0
    w0 = time.perf_counter()
    for line in open(spec):
        f = line.rstrip("\n").split("\t")
        kind = f[0]
        if not kind or kind.startswith("#"):
            continue
        if kind == "fmu":
            s = Fmu(f[1], f[2], f[3], f[4])
            s.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0)
            s.call("fmi2EnterInitializationMode")
            slaves[f[1]] = s
            order.append(f[1])
        elif kind in ("real", "integer", "boolean", "string"):
            slaves[f[1]].set(kind, int(f[2]), f[3] if len(f) > 3 else "")
        elif kind == "conn":
            conns.append((f[1], int(f[2]), f[3], int(f[4])))
        elif kind == "record":
            recs.append((f[1], int(f[2])))
        elif kind == "start":
            t0 = float(f[1])
        elif kind == "step":
            steps.append(float(f[1]))
        else:
            raise ValueError(f"bad spec line {line!r}")
    seconds_instantiate = time.perf_counter() - w0
    n_children = len(children())
    for name in order:
        slaves[name].call("fmi2ExitInitializationMode")

    def run(t, hs):
        rows = []
        for h in hs:
            for name in order:
                for src, svr, dst, dvr in conns:
                    if dst == name:
                        slaves[dst].set("real", dvr, slaves[src].get_real(svr))
                slaves[name].call("fmi2DoStep", t, h, 0)
            t += h
            rows.append(",".join(["%.17g" % t] + ["%.17g" % slaves[n].get_real(vr) for n, vr in recs]))
        return t, rows

    extra = []
    if "--long-step" in opts:
        # a doStep longer than the controller's max_step: refused (fmi2Discard) with a warning,
        # which must have reached the logger in this thread before the call returned
        s, n = slaves[opts["--long-step"]], len(LOGGED)
        status = s.lib.fmi2DoStep(s.c, t0, 10.0, 0)
        during = [text for tid, st, text in LOGGED[n:] if tid == threading.get_ident() and st == 1]
        extra.append(f"#long-step-status={status}")
        extra.append(f"#long-step-warning={during[0] if during else ''}")
    w1 = time.perf_counter()
    if kill_after >= 0:
        t, out = run(t0, steps[:kill_after])
        os.kill(children()[0], signal.SIGKILL)
        time.sleep(0.2)
        statuses = [slaves[n].lib.fmi2DoStep(slaves[n].c, t, steps[kill_after], 0) for n in order]
        extra.append(f"#status-after-kill={','.join(map(str, statuses))}")
        extra.append(f"#status-next-call={slaves[order[0]].lib.fmi2Terminate(slaves[order[0]].c)}")
    elif rollback >= 0:
        t, out = run(t0, steps[:rollback])
        states = {n: slaves[n].get_state() for n in order}
        blobs = {n: slaves[n].serialize(states[n]) for n in order}
        _, rest = run(t, steps[rollback:])
        out += rest
        for n in order:
            slaves[n].call("fmi2SetFMUstate", states[n])
        _, again = run(t, steps[rollback:])
        extra.append(f"#rollback-identical={again == rest}")
        restored = {n: slaves[n].deserialize(blobs[n]) for n in order}
        for n in order:
            slaves[n].call("fmi2SetFMUstate", restored[n])
        _, again = run(t, steps[rollback:])
        extra.append(f"#deserialized-identical={again == rest}")
        for n in order:
            slaves[n].free_state(states[n])
            slaves[n].free_state(restored[n])
    else:
        t, out = run(t0, steps)
    seconds_per_step = (time.perf_counter() - w1) / max(1, len(out))
    if kill_after < 0:
        for s in slaves.values():
            s.call("fmi2Terminate")
    for s in slaves.values():
        s.lib.fmi2FreeInstance(s.c)
    after = (list(sys.path), set(sys.modules), dict(os.environ), c_environment())
    print("\n".join(out))
    print(f"#sys.path-unchanged={after[0] == before[0]}")
    print(f"#sys.modules-unchanged={after[1] == before[1]}")
    print(f"#environ-unchanged={after[2:] == before[2:]}")
    maps = open("/proc/self/maps").read()
    print(f"#bundled-runtime-mapped={'/resources/runtime/' in maps}")
    print(f"#children={n_children}")
    print(f"#seconds-instantiate={seconds_instantiate!r}")
    print(f"#seconds-per-step={seconds_per_step!r}")
    print("\n".join(extra))
    importable = importlib.util.find_spec("numpy") is not None
    try:
        import numpy  # noqa: F401
        imported = True
    except BaseException:            # ImportError; anything a stand-in numpy raises
        imported = False
    print(f"#numpy-importable={importable or imported}")


if __name__ == "__main__":
    main(sys.argv[1:])
