"""Co-simulation algorithms: they decide the communication steps and report each move.

An algorithm has ``steps(execution, stop)``, a generator that moves the execution from its
time to ``stop`` (exactly) and yields a :class:`gsfmu.master.execution.Step` for every
accepted, rejected or retracted step; the execution does the bookkeeping (statistics,
observers).  Optionally ``start(execution)``, called once after initialization.

- :class:`FixedStep`, :class:`Replay`: given steps; :class:`AtStepLimit`: the steps the slaves
  announce they accept (no error estimate).
- Variable steps with rollback through get/set FMU state and PI step-size control, which
  differ in their local error estimate: :class:`InputExtrapolationControlled` (the error of
  the coupled inputs' extrapolation, one doStep per step) and :class:`ErrorControlled`
  (step doubling, three).  Every ``steps`` call (a run's start or a breakpoint, where the
  inputs may switch) restarts at h0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gsfmu.master.execution import Execution, Step
from gsfmu.master.slave import CosimError


def _remaining(t: float, stop: float, h: float) -> float:
    """h, shortened to land on stop (and stretched slightly to avoid a sliver step)."""
    left = stop - t
    return left if h >= left * (1 - 1e-9) or left - h < 1e-6 * h else h


def _before(t: float, stop: float) -> bool:
    """t is (numerically) before stop."""
    return t < stop - 1e-12 * max(1.0, abs(stop))


def _announced(groups) -> float:
    """The smallest step limit the slaves announce now (outputs of ``groups``, as
    :meth:`Execution.groups` gives them; values <= 0 announce none), inf if none does."""
    limit = math.inf
    for slave, typ, vrs, _ in groups:
        limit = min([limit] + [v for v in slave.get_values(typ, vrs) if v > 0])
    return limit


def _capped(t: float, groups, stop: float, h: float) -> float:
    """h, capped by the slaves' announced limits (:func:`_announced`), landing on stop."""
    limit = _announced(groups)
    H = _remaining(t, stop, min(h, limit))
    return min(H, limit)           # _remaining may stretch a step by up to 1e-6 to avoid a sliver


@dataclass
class FixedStep:
    """Constant communication step h (the last step before a breakpoint is shortened)."""
    h: float                      # s, > 0

    def __post_init__(self):
        if not (math.isfinite(self.h) and self.h > 0):
            raise ValueError(f"fixed step must be > 0, got {self.h}")

    def steps(self, ex: Execution, stop: float):
        while _before(ex.t, stop):
            h = _remaining(ex.t, stop, self.h)
            ex.macro_step(h)
            yield Step(accepted=h)


@dataclass
class Replay:
    """Replays a given sequence of macro steps (e.g. the accepted steps of another run)."""
    sequence: list                # macro step sizes, s, consumed from the front

    def steps(self, ex: Execution, stop: float):
        while _before(ex.t, stop):
            h = self.sequence.pop(0)
            ex.macro_step(h)
            yield Step(accepted=h)


@dataclass
class AtStepLimit:
    """Every communication step as long as the slaves allow: the smallest limit announced
    through ``step_limits`` ((slave, output) pairs, e.g. the controller's ``max_step``, the
    step at which its sampled loop is still stable with margin at the current operating
    point), capped by ``h_max`` and landing on breakpoints; no error estimate, no rollback.
    A digital controller run at its longest stable sampling period: for long missions whose
    accuracy was checked against an error-controlled run (docs/benchmarks.md, the survey)."""
    step_limits: tuple            # (slave, output) pairs announcing the largest next step (s; <= 0: none)
    h_max: float = 0.5            # s, largest step (also where no slave announces a limit)

    def __post_init__(self):
        if not (self.step_limits and math.isfinite(self.h_max) and self.h_max > 0):
            raise ValueError("AtStepLimit needs step_limits and a largest step h_max > 0, "
                             f"got {self.step_limits!r}, {self.h_max!r}")

    def start(self, ex: Execution) -> None:
        """Refuse to start when no slave announces a limit (the steps would be h_max, unchecked)."""
        if math.isinf(_announced(ex.groups(self.step_limits))):
            raise CosimError(ex.t, self.step_limits[0][0], f"reading {self.step_limits[0][1]} (limit mode)", 3,
                             "no slave announces a step limit (every limit <= 0): limit mode has nothing to follow")

    def steps(self, ex: Execution, stop: float):
        groups = ex.groups(self.step_limits)
        while _before(ex.t, stop):
            h = _capped(ex.t, groups, stop, self.h_max)
            ex.macro_step(h)
            yield Step(accepted=h)


@dataclass
class _StepSizeControl:
    """Monitored signals, tolerances and the PI step-size controller shared by the
    error-controlled algorithms.

    ``monitor`` lists (slave, variable, atol) or (slave, variable, atol, rtol_i) entries;
    rtol_i defaults to ``rtol`` (use 0 for signals whose size says nothing about their
    accuracy, e.g. positions); the error of a step is err = max_i |e_i| / (atol_i + rtol_i
    |y_i|), err <= 1 accepts.  PI controller (Gustafsson): H_new = H * safety * err^-kI *
    (err_prev / err)^kP, limited to [min_factor, max_factor] and [h_min, h_max].

    ``step_limits`` lists (slave, output) pairs through which slaves announce the largest
    next step they accept (e.g. the controller's ``max_step``: the step at which its sampled
    loop is still stable with margin, at the current operating point); they are read before
    every step and cap it (a value <= 0 announces no limit).  The cap is not an error
    estimate: a step at the cap is neither grown beyond it nor counted as rejected.
    """
    monitor: list                 # (slave, variable, atol[, rtol_i]) entries, atol in the variable's unit
    rtol: float = 1e-3            # default relative tolerance
    h0: float = 0.01              # s, first step
    h_min: float = 1e-3           # s, smallest step (accepted whatever its error)
    h_max: float = 0.5            # s, largest step
    # PI gains and change limits: the starting values of Kyllingstad et al. (2025) for
    # co-simulation step control; on the S-manoeuvre they halve the rejections of
    # k_i = 0.3, max_factor = 2 at the same accuracy (docs/benchmarks.md).
    safety: float = 0.9           # safety factor of the PI controller
    k_i: float = 0.15             # integral exponent kI
    k_p: float = 0.2              # proportional exponent kP
    min_factor: float = 0.2       # smallest step change H_new / H
    max_factor: float = 1.5       # largest step change H_new / H
    step_limits: tuple = ()       # (slave, output) pairs announcing the largest next step (s; <= 0: none)
    _err_prev: float = 1.0

    def __post_init__(self):
        if not (self.monitor and self.rtol >= 0 and 0 < self.h_min <= self.h0 <= self.h_max):
            raise ValueError(f"{type(self).__name__} needs monitored signals, rtol >= 0 and "
                             "0 < h_min <= h0 <= h_max")
        self._atol = np.array([m[2] for m in self.monitor], float)
        self._rtol = np.array([m[3] if len(m) > 3 else self.rtol for m in self.monitor], float)

    def _next_step(self, H: float, err: float, accepted: bool) -> float:
        factor = self.safety * err ** -self.k_i
        if accepted:
            factor *= (self._err_prev / err) ** self.k_p
            self._err_prev = err
        factor = min(self.max_factor, max(self.min_factor, factor))
        return min(self.h_max, max(self.h_min, H * factor))

    def _at_minimum(self, H: float) -> bool:
        return H <= self.h_min * (1 + 1e-9)

    def _limit_groups(self, ex: Execution) -> list:
        return ex.groups(self.step_limits) if self.step_limits else []


@dataclass
class ErrorControlled(_StepSizeControl):
    """Variable communication step with rollback (step doubling) and PI step-size control.

    From the state at t: one step of size H gives y1; rollback; two steps of H/2 give y2
    (kept); the monitored outputs' error is e = y2 - y1 (three doSteps per FMU and step).
    A rejected step restores the state and retries with a smaller H.
    """

    def _outputs(self, groups):
        y = np.empty(len(self.monitor))
        for slave, typ, vrs, idx in groups:
            y[idx] = slave.get_values(typ, vrs)
        return y

    def steps(self, ex: Execution, stop: float):
        groups = ex.groups(self.monitor)
        limits = self._limit_groups(ex)
        h = self.h0
        self._err_prev = 1.0
        while _before(ex.t, stop):
            H = _capped(ex.t, limits, stop, h)
            start = ex.get_state()
            ex.macro_step(H)
            y1 = self._outputs(groups)
            ex.set_state(start)
            ex.macro_step(H / 2)
            ex.macro_step(H / 2)
            y2 = self._outputs(groups)
            err = max(float(np.max(np.abs(y2 - y1) / (self._atol + self._rtol * np.abs(y2)))), 1e-10)
            accepted = err <= 1.0 or self._at_minimum(H)
            if not accepted:
                ex.set_state(start)
            ex.free_state(start)
            yield Step(accepted=H, trace=(H / 2, H / 2)) if accepted else Step(rejected=H)
            h = self._next_step(H, err, accepted)


@dataclass
class _Unchecked:
    """A step taken and sampled whose error is known only once its inputs' next values are."""
    state: object          # the execution state before the step
    t: float               # its start time
    H: float
    history: dict          # the input history before it


@dataclass
class InputExtrapolationControlled(_StepSizeControl):
    """Variable communication step from the error of the inputs' extrapolation: one doStep
    per FMU and step (Schierz, Arnold & Clauss 2012's estimate, with rollback).

    ``monitor`` names inputs (slave, input variable, atol[, rtol]).  Over [t_k, t_k+1] the
    slave extrapolates each from the values it received at t_k-1 and t_k: ``order`` 1 the
    ramp u_k + (u_k - u_k-1) (t - t_k) / (t_k - t_k-1) (a hold on the first step), order 0
    u_k held; it must be the order the slave uses.  The error of step k is e = u(t_k+1) -
    extrapolation(t_k+1), known once the input's source has produced u(t_k+1): in the
    next macro step, just before the slave steps.  So a step is accepted one step late: if
    err > 1, the state saved at t_k is restored, the step is retracted (the observers forget
    t_k+1) and step k is retried smaller.  The last step before each breakpoint is checked
    by a probe: the next macro step is started up to the check and the state restored.
    """
    order: int = 1                # the slave's input extrapolation order, 0 or 1

    def __post_init__(self):
        super().__post_init__()
        if self.order not in (0, 1):
            raise ValueError(f"extrapolation order must be 0 or 1, got {self.order!r}")
        self._history: dict = {}     # destination slave -> ((t_k-1, u_k-1) | None, (t_k, u_k))

    def start(self, ex: Execution) -> None:
        """Forget the inputs of a previous run."""
        self._history = {}

    def _monitored(self, ex) -> dict:
        """Destination slave -> [(value reference, atol, rtol)] of its monitored inputs."""
        for m in self.monitor:
            if not ex.is_connected(m[0], m[1]):
                raise KeyError(f"monitored input {m[0]}.{m[1]} is not connected")
        return {slave.name: [(vr, float(self._atol[i]), float(self._rtol[i])) for vr, i in zip(vrs, idx)]
                for slave, _, vrs, idx in ex.groups(self.monitor)}

    def _extrapolation_error(self, monitored, u, history, t: float) -> float:
        """err of one slave's inputs u (at t) against their extrapolation from history."""
        prev, (t_k, u_k) = history
        if self.order == 1 and prev is not None:
            c = (t - t_k) / (t_k - prev[0])
            u_k = [a + (a - b) * c for a, b in zip(u_k, prev[1])]
        return max(abs(a - b) / (atol + rtol * abs(a)) for a, b, (_, atol, rtol) in zip(u, u_k, monitored))

    def _inputs_set(self, slave, inputs) -> bool:
        """Called by the execution before ``slave`` steps: record its new inputs and judge the
        unchecked step by them; False stops the macro step (a rejection, or the probe done)."""
        monitored = self._groups.get(slave.name)
        if monitored is None:
            return True
        if slave.name not in self._positions:        # where each monitored input sits in ``inputs``
            at = {vr: (j, i) for j, (vrs, _) in enumerate(inputs) for i, vr in enumerate(vrs)}
            self._positions[slave.name] = [at[vr] for vr, _, _ in monitored]
        u = [inputs[j][1][i] for j, i in self._positions[slave.name]]
        history = self._history.get(slave.name)
        if self._unchecked is not None and history is not None:
            err = max(self._extrapolation_error(monitored, u, history, self._t), 1e-10)
            self._err = max(self._err, err)
            if err > 1.0 and not self._at_minimum(self._unchecked.H):
                self._rejected = True
                return False
        self._history[slave.name] = (None if history is None else history[1], (self._t, u))
        return not (self._probe and slave.name == self._last_group)

    def steps(self, ex: Execution, stop: float):
        self._groups = self._monitored(ex)
        self._positions: dict = {}
        self._last_group = [s.name for s in ex.slaves if s.name in self._groups][-1]
        self._unchecked = None
        self._err_prev = 1.0
        limits = self._limit_groups(ex)
        h = self.h0
        while _before(ex.t, stop) or self._unchecked is not None:
            self._probe = not _before(ex.t, stop)
            t = ex.t
            H = _capped(ex.t, limits, math.inf, self.h0) if self._probe else _capped(ex.t, limits, stop, h)
            start = ex.get_state()
            history = dict(self._history)
            self._t, self._err, self._rejected = t, 0.0, False
            completed = ex.macro_step(H, inputs_set=self._inputs_set)
            unchecked = self._unchecked
            if self._rejected:                       # step k fails its check: back to t_k
                ex.set_state(unchecked.state)
                self._history = unchecked.history
                ex.free_state(unchecked.state)
                ex.free_state(start)
                h = self._next_step(unchecked.H, self._err, False)
                self._unchecked = None
                yield Step(retracted=unchecked.t)
                continue
            if unchecked is not None:
                ex.free_state(unchecked.state)
                if self._err > 0.0:
                    h = self._next_step(unchecked.H, self._err, True)
            if not completed:                        # the probe at the breakpoint: undo it
                ex.set_state(start)
                ex.free_state(start)
                self._history = history
                self._unchecked = None
                return
            self._unchecked = _Unchecked(start, t, H, history)
            yield Step(accepted=H)
