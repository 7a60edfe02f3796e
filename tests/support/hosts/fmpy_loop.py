"""The closed loop of tests/support/c_host/fmi2_loop.c in a Python host that has fmpy and nothing of
gsfmu: ``python fmpy_loop.py SPEC`` prints the same lines as ``fmi2_loop SPEC``, then one
line ``#sys.path-unchanged=<bool>`` (the host's sys.path after loading the FMUs, compared
with before), one ``#new-top-level-modules=a,b,...`` (what the FMUs and fmpy imported), and, with ``--import-after MODULE``, ``#imported=MODULE`` once MODULE imports
after the FMUs ran.  Standalone on purpose: it is run by interpreters of other versions."""
import importlib
import sys

from fmpy.fmi2 import FMU2Slave


def main(argv):
    spec, after = argv[0], argv[2] if len(argv) > 2 and argv[1] == "--import-after" else None
    path_before, modules_before = list(sys.path), set(sys.modules)
    slaves, order, conns, recs, out = {}, [], [], [], []
    t, initialized = 0.0, False
    for line in open(spec):
        f = line.rstrip("\n").split("\t")
        kind = f[0]
        if not kind or kind.startswith("#"):
            continue
        if kind == "fmu":
            s = FMU2Slave(guid=f[4], unzipDirectory=f[2], modelIdentifier=f[3], instanceName=f[1])
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            slaves[f[1]] = s
            order.append(f[1])
        elif kind in ("real", "integer", "boolean", "string"):
            s, vr = slaves[f[1]], int(f[2])
            value = f[3] if len(f) > 3 else ""
            {"real": lambda: s.setReal([vr], [float(value)]), "integer": lambda: s.setInteger([vr], [int(value)]),
             "boolean": lambda: s.setBoolean([vr], [value == "1"]),
             "string": lambda: s.setString([vr], [value])}[kind]()
        elif kind == "conn":
            conns.append((f[1], int(f[2]), f[3], int(f[4])))
        elif kind == "record":
            recs.append((f[1], int(f[2])))
        elif kind == "start":
            t = float(f[1])
        elif kind == "step":
            h = float(f[1])
            if not initialized:
                for name in order:
                    slaves[name].exitInitializationMode()
                initialized = True
            for name in order:
                for src, svr, dst, dvr in conns:
                    if dst == name:
                        slaves[dst].setReal([dvr], slaves[src].getReal([svr]))
                slaves[name].doStep(t, h)
            t += h
            out.append(",".join(["%.17g" % t] + ["%.17g" % slaves[n].getReal([vr])[0] for n, vr in recs]))
        else:
            raise ValueError(f"bad spec line {line!r}")
    for s in slaves.values():
        s.terminate()
        s.freeInstance()
    print("\n".join(out))
    print(f"#sys.path-unchanged={sys.path == path_before}")
    new = sorted({m.split(".")[0] for m in set(sys.modules) - modules_before} - {m.split(".")[0] for m in modules_before})
    print(f"#new-top-level-modules={','.join(new)}")
    if after:
        importlib.import_module(after)
        print(f"#imported={after}")


if __name__ == "__main__":
    main(sys.argv[1:])
