"""The execution: slaves, connections, the coupling scheme, time, statistics and observers.

After libcosim's ``execution``: it owns the simulation time and the bookkeeping; an algorithm
(:mod:`gsfmu.master.algorithms`) decides the steps and reports each one as a :class:`Step`
(accepted, rejected, or a step taken back), and the execution updates its statistics and
notifies its observers (:mod:`gsfmu.master.observers`) from that report.

Coupling schemes (:data:`SCHEMES`):

- Gauss-Seidel (the default): slaves in the order given; before a slave steps, its inputs
  are set from the current outputs of their sources, so a slave listed later sees the
  outputs an earlier one produced in the same macro step, and an earlier one sees the
  values at the start of the step.  (For plant and controller: list the controller first;
  it then samples the plant at t_k, and the plant is driven over [t_k, t_k + h] by the
  command computed at t_k.)
- Jacobi: every connected output is read at t_k, all inputs are set, then every slave
  steps (the order no longer matters; libcosim's fixed-step algorithm).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Connection:
    """Output ``src``.``src_var`` feeds input ``dst``.``dst_var``.

    Attributes
    ----------
    src, src_var : str
        Source slave and its output variable.
    dst, dst_var : str
        Destination slave and its input variable.
    """
    src: str
    src_var: str
    dst: str
    dst_var: str


@dataclass(frozen=True)
class Step:
    """What one move of an algorithm did, for the execution's bookkeeping.

    ``accepted``: the size of a macro step taken and kept (the execution's time is already
    its end), with ``trace``, the macro steps that made it (default: itself); ``rejected``:
    the size of a step that was tried from the execution's time and undone before it was
    kept; ``retracted``: the last kept step, which started at this time, is taken back (its
    state is already restored), and counts as rejected.

    Attributes
    ----------
    accepted : float or None
        Size of the kept step, s.
    trace : tuple of float or None
        Its macro steps, s.
    rejected : float or None
        Size of the undone step, s.
    retracted : float or None
        Size of the retracted step, s.
    """
    accepted: float | None = None
    trace: tuple | None = None
    rejected: float | None = None
    retracted: float | None = None


@dataclass
class Statistics:
    """Counts and step sizes of a run (the execution's bookkeeping).

    The smallest, mean and largest accepted step are kept as running figures, so a run of
    any length costs the same memory; the lists of every step size (``steps``, ``trace``:
    two floats a step, what a replay needs) only with ``keep_steps``.  The last accepted
    step enters the running figures only once the next one is accepted (or at the end):
    until then it may still be taken back (:class:`Step` ``retracted``).
    """
    accepted: int = 0             # accepted macro steps
    rejected: int = 0             # rejected (or retracted) macro steps
    steps: list = field(default_factory=list)      # accepted macro step sizes (keep_steps)
    trace: list = field(default_factory=list)      # the macro steps that made the kept trajectory (keep_steps)
    rejections: list = field(default_factory=list)  # (start time, size) of every rejected step, in order
    wall_time: float = 0.0        # s, elapsed real time
    sim_time: float = 0.0         # s, simulated time
    keep_steps: bool = True       # keep the steps and trace lists
    _last: tuple | None = None    # (size, trace length) of the last accepted step, not yet folded in
    _folded: list = field(default_factory=lambda: [0, 0.0, math.inf, -math.inf])   # n, sum, min, max

    def accept(self, h: float, trace) -> None:
        """Book an accepted step.

        Parameters
        ----------
        h : float
            Its size, s.
        trace : sequence of float
            The macro steps that made it, s.
        """
        self._fold()
        self.accepted += 1
        self._last = (h, len(trace))
        if self.keep_steps:
            self.steps.append(h)
            self.trace.extend(trace)

    def retract(self, t: float) -> None:
        """Take back the last accepted step: it counts as rejected.

        Parameters
        ----------
        t : float
            Its start time, s.
        """
        h, n_trace = self._last
        self._last = None
        self.accepted -= 1
        self.rejected += 1
        self.rejections.append((t, h))
        if self.keep_steps:
            self.steps.pop()
            del self.trace[len(self.trace) - n_trace:]

    def _fold(self) -> None:
        if self._last is not None:
            h = self._last[0]
            f = self._folded
            f[0], f[1], f[2], f[3] = f[0] + 1, f[1] + h, min(f[2], h), max(f[3], h)
            self._last = None

    def to_dict(self, slaves) -> dict:
        n, total, lo, hi = self._folded
        if self._last is not None:
            h = self._last[0]
            n, total, lo, hi = n + 1, total + h, min(lo, h), max(hi, h)
        out = {"accepted": self.accepted, "rejected": self.rejected,
               "dostep_calls": {s.name: s.dostep_calls for s in slaves},
               "h_min": lo if n else 0.0, "h_mean": total / n if n else 0.0, "h_max": hi if n else 0.0,
               "wall_time_s": self.wall_time,
               "rejections": [list(r) for r in self.rejections],
               "realtime_factor": self.sim_time / self.wall_time if self.wall_time > 0 else math.inf}
        if self.keep_steps:
            out["trace"] = list(self.trace)
        return out


class GaussSeidel:
    """Slaves step in order, each from the outputs its sources have now."""

    def macro_step(self, ex: Execution, h: float, inputs_set=None) -> bool:
        t = ex.t
        for s in ex.slaves:
            inputs = ex.inputs_of(s)
            ex.set_inputs(s, inputs)
            if inputs_set is not None and not inputs_set(s, inputs):
                return False
            s.do_step(t, h)
        return True


class Jacobi:
    """Every slave steps from the outputs of t_k."""

    def macro_step(self, ex: Execution, h: float, inputs_set=None) -> bool:
        t = ex.t
        values = [(s, ex.inputs_of(s)) for s in ex.slaves]
        for s, inputs in values:
            ex.set_inputs(s, inputs)
        if inputs_set is not None and not all(inputs_set(s, inputs) for s, inputs in values):
            return False
        for s in ex.slaves:
            s.do_step(t, h)
        return True


SCHEMES = {"gauss-seidel": GaussSeidel(), "jacobi": Jacobi()}


class Execution:
    """Slaves (:class:`gsfmu.master.slave.SlaveProtocol`), connections, a coupling scheme
    ("gauss-seidel" or "jacobi", see the module docstring) and observers.

    Parameters
    ----------
    slaves : list of SlaveProtocol
        In stepping order (Gauss-Seidel).
    connections : list of Connection
        Output-to-input couplings.
    observers : iterable
        Notified of every step (e.g. :class:`gsfmu.master.Recorder`).
    scheme : {"gauss-seidel", "jacobi"}
        Coupling scheme.
    keep_steps : bool
        Keep every step size in :attr:`stats` (``steps``, ``trace``; a long run does not
        need them: the smallest, mean and largest step are kept in any case).
    """

    def __init__(self, slaves: list, connections: list[Connection], observers=(), scheme: str = "gauss-seidel",
                 keep_steps: bool = True):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {tuple(SCHEMES)}, got {scheme!r}")
        self.scheme = scheme
        self.coupling = SCHEMES[scheme]
        self.slaves = list(slaves)
        self.by_name = {s.name: s for s in self.slaves}
        self.observers = list(observers)
        self.stats = Statistics(keep_steps=keep_steps)
        self.t = 0.0
        # Per destination slave: (source slave, source vrs, destination vrs), grouped per source.
        groups: dict = {}
        for c in connections:
            for end, var in ((c.src, c.src_var), (c.dst, c.dst_var)):
                if end not in self.by_name:
                    raise KeyError(f"connection {c}: no slave named '{end}'")
                self.by_name[end].vr(var)
            key = (c.dst, c.src)
            src_vrs, dst_vrs = groups.setdefault(key, ([], []))
            src_vrs.append(self.by_name[c.src].vr(c.src_var))
            dst_vrs.append(self.by_name[c.dst].vr(c.dst_var))
        self._inputs = {s.name: [(self.by_name[src], sv, dv) for (dst, src), (sv, dv) in groups.items()
                                 if dst == s.name] for s in self.slaves}
        # Each slave's connected inputs, all sources together: set in one fmi2SetReal per step.
        self._input_vrs = {name: [vr for _, _, dv in ins for vr in dv] for name, ins in self._inputs.items()}

    # ---------------------------------------------------------------- moving values
    def inputs_of(self, slave) -> list:
        """[(destination vrs, values)] of ``slave``'s connected inputs, read from their sources now."""
        return [(dst_vrs, src.get_reals(src_vrs)) for src, src_vrs, dst_vrs in self._inputs[slave.name]]

    def set_inputs(self, slave, inputs) -> None:
        """Set ``slave``'s connected inputs to ``inputs`` (as :meth:`inputs_of` gives them), in one call."""
        if len(inputs) == 1:
            slave.set_reals(*inputs[0])
        elif inputs:
            slave.set_reals(self._input_vrs[slave.name], [v for _, vals in inputs for v in vals])

    def macro_step(self, h: float, inputs_set=None) -> bool:
        """One macro step from self.t in the execution's coupling scheme.

        ``inputs_set(slave, inputs)``, if given, is called once the slave's inputs are set
        (``inputs``: [(value references, values)]) and before its doStep; returning False
        abandons the step there (some slaves may have stepped: the caller restores a saved
        state) and macro_step returns False.  On success the time advances by h."""
        if not self.coupling.macro_step(self, h, inputs_set):
            return False
        self.t = self.t + h
        return True

    def is_connected(self, slave: str, variable: str) -> bool:
        """Whether input slave.variable is fed by a connection."""
        vr = self.by_name[slave].vr(variable)
        return any(vr in dst_vrs for _, _, dst_vrs in self._inputs[slave])

    def groups(self, entries) -> list[tuple]:
        """[(slave, FMI type, value references, indices into entries)] for entries (slave name,
        variable, ...): one FMI call per slave and type reads them all."""
        out: dict = {}
        for i, (slave, variable, *_) in enumerate(entries):
            s = self.by_name[slave]
            vrs, idx = out.setdefault((slave, s.type_of(variable)), ([], []))
            vrs.append(s.vr(variable))
            idx.append(i)
        return [(self.by_name[s], typ, vrs, idx) for (s, typ), (vrs, idx) in out.items()]

    # ---------------------------------------------------------------- state
    def get_state(self):
        return [s.get_state() for s in self.slaves], self.t

    def set_state(self, state) -> None:
        states, t = state
        for s, st in zip(self.slaves, states):
            s.set_state(st, t)
        self.t = t

    def free_state(self, state) -> None:
        for s, st in zip(self.slaves, state[0]):
            s.free_state(st)

    # ---------------------------------------------------------------- running
    def initialize(self, t0: float) -> None:
        self.t = t0
        for s in self.slaves:
            s.instantiate(t0)
        for obs in self.observers:
            obs.start(self)
            obs.sample(self, t0)

    def run(self, algorithm, t0: float, t_end: float, breakpoints=()) -> Statistics:
        """Initialize, then advance to t_end, landing exactly on every breakpoint: the
        algorithm's ``steps(execution, stop)`` reports its moves, the execution books them."""
        wall0 = time.perf_counter()
        try:
            self.initialize(t0)
            if hasattr(algorithm, "start"):
                algorithm.start(self)
            stops = sorted({float(b) for b in breakpoints if t0 < b < t_end} | {float(t_end)})
            for stop in stops:
                for step in algorithm.steps(self, stop):
                    self.book(step)
        finally:
            self.stats.wall_time = time.perf_counter() - wall0
            self.stats.sim_time = self.t - t0
            for obs in self.observers:
                obs.finish(self)
        return self.stats

    def book(self, step: Step) -> None:
        """Statistics and observers after one of the algorithm's moves."""
        st = self.stats
        if step.retracted is not None:
            st.retract(step.retracted)
            for obs in self.observers:
                obs.rollback(self, step.retracted)
        if step.rejected is not None:
            st.rejected += 1
            st.rejections.append((self.t, step.rejected))
        if step.accepted is not None:
            st.accept(step.accepted, step.trace if step.trace is not None else (step.accepted,))
            for obs in self.observers:
                obs.sample(self, self.t)

    def free(self) -> None:
        for s in self.slaves:
            s.free()
