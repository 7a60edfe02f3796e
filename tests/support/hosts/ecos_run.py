"""An exported SSP run by ecos (ecospy) in a Python host that holds nothing but ecospy: the
fixed-step loop of tests/support/thirdparty.run_ecos without numpy.  ``python ecos_run.py SSP
PARAMETER_SET STEP N_STEPS SLAVE::VAR...`` prints one line "t,v1,..." per communication
point (the start first), then ``#numpy-importable=<bool>`` after the run.  Standalone on
purpose: it is run by interpreters of other versions."""
import importlib.util
import sys

from ecospy.EcosSimulation import EcosSimulation
from ecospy.lib import EcosLib


def main(argv):
    ssp, parameter_set, step, n_steps, ids = argv[0], argv[1], float(argv[2]), int(argv[3]), argv[4:]
    with EcosSimulation(step_size=step, ssp_path=ssp) as sim:
        if not sim.init(start_time=0.0, parameter_set=parameter_set):
            raise SystemExit(f"ecos: initialization failed: {EcosLib.get_last_error()}")
        rows = [[sim.get_time()] + [sim.get_real(i) for i in ids]]
        for _ in range(n_steps):
            t = sim.step(1)
            rows.append([t] + [sim.get_real(i) for i in ids])
        sim.terminate()
    print("\n".join(",".join("%.17g" % v for v in row) for row in rows))
    print(f"#numpy-importable={importlib.util.find_spec('numpy') is not None}")


if __name__ == "__main__":
    main(sys.argv[1:])
