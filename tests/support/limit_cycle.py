"""The no-limit-cycle check, shared by the tests that run an S-manoeuvre."""
import numpy as np

from gsfmu.cosim.wiring import CMD_NAMES
from gsfmu.model.params import InputLimits


def assert_no_limit_cycle(sc, t, cmd, label) -> None:
    """In the last 20 s of each 40 s segment of ``sc`` no command alternates from step to
    step: at most 30 % sign reversals of its step-to-step change, and its period-2 component
    |u_k+1 - 2 u_k + u_k-1| / 4 at most 1e-4 of the actuator's range.  ``cmd``: (len(t), 5)
    commands in CMD_NAMES order; ``label`` names the run in the messages."""
    lim = InputLimits()
    span = np.array(lim.upper) - np.array(lim.lower)
    t = np.asarray(t)
    ends = [s.t_start for s in sc.segments[1:]] + [sc.stop_time]
    windows = [(t1 - 20.0, t1) for s, t1 in zip(sc.segments, ends) if t1 - s.t_start >= 40.0]
    assert len(windows) == 3
    for t0, t1 in windows:
        u = cmd[(t >= t0 - 1e-9) & (t <= t1 + 1e-9)]
        assert len(u) >= 20, (label, t0, len(u))                  # enough steps to judge
        d = np.diff(u, axis=0)
        reversals = np.mean(d[1:] * d[:-1] < 0, axis=0)
        alternating = np.abs(np.diff(u, 2, axis=0)).max(axis=0) / 4 / span
        for j, name in enumerate(CMD_NAMES):
            assert reversals[j] <= 0.3, (label, t0, name, reversals[j])
            assert alternating[j] <= 1e-4, (label, t0, name, alternating[j])
