"""The S-manoeuvre's pinned segment ends and how they are measured, shared by the tests that
run it through the FMUs (tests/cosim/test_cosim.py, tests/export/test_export.py,
tests/control/test_reference_tables.py)."""
import numpy as np

import gsfmu.results.metrics as metrics


def segment_end_errors(sc, setup, rec):
    """[(segment duration, |p - p_R| at its end)], checking that the master landed there."""
    p = rec.array()[:, [rec.variables.index(("plant", f"p.{a}")) for a in "xyz"]]
    out = []
    for s, (t1, i) in zip(sc.segments, metrics.segment_ends(sc, np.array(rec.t))):
        assert i is not None
        out.append((t1 - s.t_start, float(np.linalg.norm(p[i] - setup.reference(t1).p))))
    return out


def segment_ends_and_peak(result):
    """([|p - p_R| at each segment end], peak |p - p_R|) of a :class:`gsfmu.cosim.run.RunResult`, m."""
    sc, setup, rec = result.scenario, result.setup, result.recorder
    p = rec.array()[:, [rec.variables.index(("plant", f"p.{a}")) for a in "xyz"]]
    ends = [e for _, e in segment_end_errors(sc, setup, rec)]
    return ends, max(float(np.linalg.norm(p[k] - setup.reference(tk).p)) for k, tk in enumerate(rec.t))


# The paper's step joints with the reference paper table (gsfmu.control.reference_tables), as pinned:
# every segment end and the peak error, m.  Measured with that table on an AMD EPYC; the
# simulation's own arithmetic moves them by 3e-12 m (tests/control/test_reference_tables.py), so the
# bound PIN_TOL_M holds on any machine, while a change of the method, the master or the FMUs
# shows.  A fresh design moves them by up to about 1 cm (test_reference_tables.py).
PIN_TOL_M = 1e-6
PINNED_STEP_JOINT = {
    "scenario": {"ends": [0.0, 0.07183209351008997, 0.06898869518778894, 5.582511304722705e-06,
                          0.025413068730701375, 0.05563595036343587, 7.122149977776428e-06], "peak": 2.0145711613078277},
    "step-doubling": {"ends": [0.0, 0.07109552506336558, 0.06791564541572377, 3.313014477233166e-06,
                               0.02395918249320898, 0.05405698971680591, 4.6554057971221965e-06], "peak": 2.0146682685265493},
}


# What a run's figures/ holds (README "What a run writes"): the paper's Figures 11-19, Figure 13
# also in the vehicle's body axes.
RUN_FIGURES = ("fig11_horizontal.png", "fig12_3d.png", "fig13_position_errors.png",
               "fig13b_position_errors_body.png", "fig14_linear_velocities.png", "fig15_angular_velocities.png",
               "fig16_euler_angles.png", "fig17_rudder_stern.png", "fig18_differential_bow.png",
               "fig19_thrust.png")
