"""Tracking study on the S-manoeuvre: anti-windup variants and shaped references.

In-process sampled loop (closed_loop.simulate_discrete), fixed 10 ms communication step,
RK4 substep 10 ms, input extrapolation 1 (linear), gain table fmus/gain_table.json
(override with --table).  For each variant it prints the position error |p - p_R| at the
seven segment ends (cm; p_R is the variant's own reference), the max error (m) and the
fraction of samples with any actuator command at its limit.  About 3 s per variant, one
process.

Variant sets (``--set``):
- ``antiwindup``: the step reference (Table I) with anti-windup variants of the incremental
  law (:class:`StudyController`), scheduling on the measured and on the reference eta;
- ``shaping``: ramped joints (the library's ``transition``) and two smooth steps
  (:class:`ShapedStudyReference`), psi_dot_R = d psi_R/dt or the course rate, T = 2-8 s;
- ``final``: ramps of 3-10 s, ramps with the better anti-windups, ramps centred on the
  joints, and the trim feed-forward option (:func:`trim_feedforward`).

    PYTHONPATH=src python benchmarks/tracking_study.py --set final [--only LABEL ...] [--table PATH]

The tables in docs/design.md were measured with the law of that day, which sampled
psi_dot_R; the law now takes the increment of the reference's yaw integral, so the
"course rate" variants (which replace psi_dot_R alone) no longer change the sampled loop.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

from gsfmu.conventions import INPUT_NAMES
from gsfmu.cosim.run import run as cosim_run
from gsfmu.cosim.wiring import STATE_NAMES, prepare
from gsfmu.results.summary import summarize
from gsfmu.control.closed_loop import simulate_discrete
from gsfmu.control.controller import DiscreteController
from gsfmu.control.schedule import GainSchedule, GainTable
from gsfmu.guidance.reference import SegmentReference
from gsfmu.model.vehicle import Vehicle
from gsfmu.scenario.scenario import load_scenario

H = 0.01
ENDS = (40.0, 60.0, 80.0, 120.0, 140.0, 160.0, 200.0)


class StudyController(DiscreteController):
    """DiscreteController with anti-windup variants (study only).

    ``feedforward`` (a function u_ff(t)): add u_ff(t_k) - u_ff(t_k-1) to the command.
    mode "clamp": the library law (clamp the accumulated command).
    mode "freeze_all": if the clamped command differs from the unclamped one in any channel,
        drop the integrator-path term h K3 e_I of ALL channels for that step.
    mode "freeze_own": drop h K3 e_I only in the channels that clip (conditional integration).
    mode "split": keep the derivative-path increments P (unclamped) apart from the integrator
        path I; u = sat(P + I); I is frozen (all channels, or own channel with split_own)
        while the output is saturated and pushing outwards.
    mode "backcalc": internal unsaturated accumulator w; u = sat(w);
        w_k = w_{k-1} + increments + (h / Tt) (u_{k-1} - w_{k-1}).
    mode "condition": minimal change of the integrator input e_I (normalised) such that
        the clipped channels land on their limits; unsaturated channels get the same change.
    """

    def __init__(self, *a, mode="clamp", Tt=1.0, feedforward=None, **kw):
        self.mode, self.Tt, self.ff = mode, Tt, feedforward
        super().__init__(*a, **kw)

    def reset(self, u0):
        super().reset(u0)
        self.w = self.u.copy()          # backcalc internal state
        self.P = np.zeros(5)            # split: derivative-path accumulator
        self.I = self.u.copy()          # split: integrator-path accumulator

    def step(self, t, nu, p, lam, ref):
        if self.ff is not None:
            # Feed-forward option: add the change of the trim inputs since the last sample to
            # the accumulated command (all accumulators) before the law's own increment.
            if self._prev is not None:
                du = self.ff(t) - self.ff(self._prev[0])
                self.u, self.w, self.I = self.u + du, self.w + du, self.I + du
        if self.mode == "clamp":
            return super().step(t, nu, p, lam, ref)
        inc = self.increments(t, nu, p, lam, ref)
        if inc is None:
            return self.u.copy()
        h, dP, dI = inc
        lo, hi = self.lower, self.upper
        m = self.mode
        if m in ("freeze_all", "freeze_own"):
            raw = self.u + dP + dI
            out = (raw > hi) | (raw < lo)
            if out.any():
                dI = np.zeros(5) if m == "freeze_all" else np.where(out, 0.0, dI)
            u = np.clip(self.u + dP + dI, lo, hi)
        elif m in ("split", "split_own"):
            raw = self.P + dP + self.I + dI
            push = ((raw > hi) & (dI > 0)) | ((raw < lo) & (dI < 0))
            if push.any():
                dI = np.zeros(5) if m == "split" else np.where(push, 0.0, dI)
            self.P = self.P + dP
            self.I = self.I + dI
            u = np.clip(self.P + self.I, lo, hi)
        elif m == "backcalc":
            self.w = self.w + dP + dI + (h / self.Tt) * (self.u - self.w)
            u = np.clip(self.w, lo, hi)
        elif m == "condition":
            raw = self.u + dP + dI
            u = np.clip(raw, lo, hi)
            sat = raw != u
            if sat.any():
                # e_I + delta with h K3 delta = (u - raw) on the saturated rows, min |delta / scale|
                scale = np.array([1.0, 1.0, 1.0, 0.05, math.radians(20.0)])
                K = self.schedule.gains(self.eta_k)
                A = h * K[:, 12:][sat] * scale
                d = np.linalg.lstsq(A, (u - raw)[sat], rcond=None)[0] * scale
                u = np.clip(raw + h * K[:, 12:] @ d, lo, hi)
        else:
            raise ValueError(m)
        self.u = u
        return u.copy()


class ShapedStudyReference(SegmentReference):
    """The library's ramped reference with another transition shape or psi_dot_R (study only):
    shape "cubic" 3x^2 - 2x^3, "quintic" 10x^3 - 15x^4 + 6x^5; yaw_rate_of "course": psi_dot_R
    = the ramped course rate (ignoring the course offset's rate)."""

    SHAPES = {"ramp": SegmentReference._shape,
              "cubic": lambda x: (x * x * (3.0 - 2.0 * x), x ** 3 * (1.0 - 0.5 * x), 6.0 * x * (1.0 - x)),
              "quintic": lambda x: (x ** 3 * (10.0 + x * (-15.0 + 6.0 * x)), x ** 4 * (2.5 + x * (-3.0 + x)),
                                    30.0 * x * x * (1.0 - x) ** 2)}

    def __init__(self, *a, shape="ramp", yaw_rate_of="heading", **kw):
        self._shape = self.SHAPES[shape]
        self.yaw_rate_of = yaw_rate_of
        super().__init__(*a, **kw)

    def __call__(self, t):
        r = super().__call__(t)
        return dataclasses.replace(r, yaw_rate=r.eta[1]) if self.yaw_rate_of == "course" else r


def trim_feedforward(setup, transition):
    """u_ff(t): the segments' trim inputs, moved from one segment's to the next's like the
    reference (a step at t_k, or the ramp over the transition).  Study option only: the
    paper's point is that no trim value reaches the controller."""
    starts = [s.t_start for s in setup.segments]
    trims = [np.asarray(tr.inputs, float) for tr in setup.trims]

    def u_ff(t):
        i = max(0, int(np.searchsorted(starts, t, side="right")) - 1)
        if i == 0:
            return trims[0]
        x = 1.0 if transition == 0 else min(1.0, (t - starts[i]) / transition)
        return trims[i - 1] + (trims[i] - trims[i - 1]) * x
    return u_ff


def run(sc, table, *, mode="clamp", Tt=1.0, schedule_on="measured", transition=0.0, shape="ramp",
        yaw_rate_of="heading", feedforward=False, centered=False, label=""):
    sc2 = sc
    if transition:
        sc2 = dataclasses.replace(sc, reference_start=dataclasses.replace(sc.reference_start, transition=transition))
    setup = prepare(sc2)
    ref = setup.reference
    if shape != "ramp" or yaw_rate_of != "heading":
        ref = ShapedStudyReference(setup.segments, p0=sc.reference_position, course0=sc.reference_course,
                                   transition=transition, shape=shape, yaw_rate_of=yaw_rate_of)
    if centered:
        # Study only: the ramps centred on the joints (start T/2 before t_k), built as the
        # library's ramps on a table whose joints are moved T/2 earlier.
        segs = [setup.segments[0]] + [dataclasses.replace(s, t_start=s.t_start - transition / 2)
                                      for s in setup.segments[1:]]
        ref = SegmentReference(segs, p0=sc.reference_position, course0=sc.reference_course, transition=transition)
    x0 = np.array([setup.plant[f"initial.{n}"] for n in STATE_NAMES])
    u0 = [setup.controller[f"u0.{n}"] for n in INPUT_NAMES]
    ctl = StudyController(GainSchedule(table), u0=u0, mode=mode, Tt=Tt, schedule_on=schedule_on,
                          feedforward=trim_feedforward(setup, transition) if feedforward else None)
    t, x, u = simulate_discrete(Vehicle(), ctl, ref, x0, sc.stop_time, H, max_substep=0.01, extrapolation=1)
    pr = np.array([ref(tk).p for tk in t])
    e = np.linalg.norm(x[:, 6:9] - pr, axis=1)
    lo, hi = ctl.lower, ctl.upper
    sat = np.any((u >= hi - 1e-12) | (u <= lo + 1e-12), axis=1)
    ends = [e[int(round(te / H))] * 100 for te in ENDS]
    return {"label": label, "ends_cm": ends, "max_m": float(e.max()), "sat_pct": 100 * float(sat.mean()),
            "worst20_cm": max(ends[1], ends[2], ends[4], ends[5]), "worst40_cm": max(ends[0], ends[3], ends[6])}


def variants():
    V = []
    for so in ("measured", "reference"):
        V.append(dict(label=f"clamp (library), {so}", schedule_on=so))
        for m in ("freeze_all", "freeze_own", "split", "split_own", "condition"):
            V.append(dict(label=f"{m}, {so}", mode=m, schedule_on=so))
        for Tt in (0.3, 1.0, 3.0):
            V.append(dict(label=f"backcalc Tt={Tt}, {so}", mode="backcalc", Tt=Tt, schedule_on=so))
    return V


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--table", default="fmus/gain_table.json")
    ap.add_argument("--scenario", default="scenarios/s_manoeuvre.toml")
    ap.add_argument("--only", nargs="*", help="substrings of variant labels to run")
    ap.add_argument("--set", default="antiwindup", help="variant set: antiwindup, shaping, final")
    ap.add_argument("--fmus", help="instead: the scenario's own (variable-step) master on the FMUs in this "
                    "directory (built from this source: gsfmu build), ramps of 0 / 4 / 6 / 8 s")
    a = ap.parse_args(argv)
    sc = load_scenario(a.scenario)
    if a.fmus:
        return fmu_runs(sc, a.fmus)
    table = GainTable.load(a.table)
    vs = {"antiwindup": variants, "shaping": shaping_variants, "final": final_variants}[a.set]()
    if a.only:
        vs = [v for v in vs if any(s in v["label"] for s in a.only)]
    print("| variant | 40 | 60 | 80 | 120 | 140 | 160 | 200 (cm) | max (m) | saturated % |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for v in vs:
        t0 = time.time()
        try:
            r = run(sc, table, **v)
        except Exception as exc:           # a variant that blows up is a result too
            print(f"| {v['label']} | failed: {exc} |")
            continue
        ends = " | ".join(f"{x:.2f}" for x in r["ends_cm"])
        print(f"| {r['label']} | {ends} | {r['max_m']:.3f} | {r['sat_pct']:.1f} |", flush=True)
        print(f"  ({time.time() - t0:.1f} s)", file=sys.stderr)


def fmu_runs(sc, fmu_dir):
    """End errors of the FMU co-simulation (gsfmu.cosim.run.run, the scenario's master settings)."""
    from pathlib import Path
    fmus = {p.stem: p for p in Path(fmu_dir).glob("*.fmu")}
    master = sc.master
    for T in (0.0, 4.0, 6.0, 8.0):
        s = dataclasses.replace(sc, reference_start=dataclasses.replace(sc.reference_start, transition=T))
        result = cosim_run(s, fmus, master, progress=False)
        stats = result.stats
        summ = summarize(result)
        ends = " | ".join(f"{100 * g['position_error_end_m']:.2f}" for g in summ["segments"])
        print(f"| FMUs, {sc.master.mode} master, ramp T={T:g} s | {ends} | {summ['max_position_error_m']:.3f} | "
              f"steps {stats['accepted']} + {stats['rejected']} rejected |", flush=True)


def shaping_variants():
    V = []
    for so in ("measured", "reference"):
        for shape in ("ramp", "cubic", "quintic"):
            for yr in ("course", "heading"):
                for T in (2.0, 4.0, 6.0, 8.0):
                    V.append(dict(label=f"shaped {shape} T={T:g} s, psi_dot_R={yr}, {so}", transition=T, shape=shape,
                                  yaw_rate_of=yr, schedule_on=so))
    return V


def final_variants():
    V = [dict(label="steps (library default)")]
    for T in (3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0):
        V.append(dict(label=f"ramp T={T:g} s (committed), measured", transition=T))
    for T in (4.0, 6.0):
        V.append(dict(label=f"ramp T={T:g} s + split_own, reference", transition=T, mode="split_own",
                      schedule_on="reference"))
        V.append(dict(label=f"ramp T={T:g} s + backcalc Tt=1, measured", transition=T, mode="backcalc"))
    for T in (2.0, 4.0, 6.0):
        V.append(dict(label=f"ramp T={T:g} s centred on the joints, measured", transition=T, centered=True))
    V.append(dict(label="steps + trim feed-forward (option), measured", feedforward=True))
    V.append(dict(label="steps + trim feed-forward (option), reference", feedforward=True, schedule_on="reference"))
    for T in (2.0, 4.0, 6.0):
        V.append(dict(label=f"ramp T={T:g} s + trim feed-forward (option), measured", transition=T, feedforward=True))
    return V


if __name__ == "__main__":
    main()
