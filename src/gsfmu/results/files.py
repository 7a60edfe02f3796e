"""Results of long runs with memory independent of the run length.

:class:`StreamingRecorder` is a :class:`gsfmu.master.Recorder` that keeps only a short tail
of samples in memory (rollback takes back only samples after the last accepted point, so a
tail of a few rows is enough) and hands older rows, in chunks, to a :class:`ResultsWriter`.
The writer adds the derived ``error.*`` columns (:func:`gsfmu.results.metrics.tracking_columns`),
updates the summary's figures of merit incrementally (max and time-RMS of |p - p_R|, the
values at every segment end), keeps at most one row per ``[output] interval_s`` and writes
them as they come:

- ``format = "csv"``: ``results.csv``, as :func:`gsfmu.cosim.run.write_results` (a header of
  column names, then one row per kept point, numbers as Python's round-trip repr).
- ``format = "binary"``: ``results.f64``, the rows as little-endian float64, row after row,
  no header, and ``results.columns.json`` ``{"format": "gsfmu-results-f64", "version": 1,
  "dtype": "<f8", "columns": [...]}`` naming the columns (the first is ``time``)::

      cols = json.load(open("results.columns.json"))["columns"]
      data = np.fromfile("results.f64", dtype="<f8").reshape(-1, len(cols))
      df = pandas.DataFrame(data, columns=cols)

  (``np.memmap(..., dtype="<f8", mode="r").reshape(-1, len(cols))`` reads a large file
  without loading it).  8 bytes a value against about 20 in the CSV, and appendable, so
  it streams.

Which to use: CSV for short runs (minutes; readable everywhere, the default); binary for
long ones (hours), with ``interval_s`` of 0.1..1 s when every communication point is not
needed: a 6 h survey at every point is about 40 MB binary against 100 MB CSV.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from gsfmu.master.observers import Recorder

BINARY = "results.f64"
BINARY_COLUMNS = "results.columns.json"
BINARY_FORMAT = "gsfmu-results-f64"


class StreamingRecorder(Recorder):
    """A :class:`Recorder` of bounded memory: once ``chunk + keep`` samples are held, all but
    the last ``keep`` go to ``sink(t, rows)`` (numpy arrays); :meth:`finish` hands over the
    rest.  ``t`` and ``rows`` hold only the tail; ``t_last`` is the last sample's time.
    A rollback behind the samples already handed over raises RuntimeError (the master
    never takes back more than its last step).

    Parameters
    ----------
    variables : list of (str, str)
        The (slave, variable) pairs recorded.
    sink : callable
        ``sink(t, rows)`` with t (k,) in s and rows (k, len(variables)).
    chunk : int
        Samples handed over at a time.
    keep : int
        Samples kept in memory for a rollback.
    """

    def __init__(self, variables, sink, chunk: int = 4096, keep: int = 8):
        super().__init__(variables)
        self.sink, self.chunk, self.keep = sink, int(chunk), int(keep)
        self.flushed_until = -np.inf     # time of the last sample handed over
        self.count = 0                   # samples handed over
        self.t_last = None

    def sample(self, ex, t):
        super().sample(ex, t)
        self.t_last = t
        if len(self.t) >= self.chunk + self.keep:
            self._flush(len(self.t) - self.keep)

    def rollback(self, ex, t):
        if t < self.flushed_until:
            raise RuntimeError(f"StreamingRecorder: rollback to t = {t!r} s behind the samples already written "
                               f"(up to {self.flushed_until!r} s); keep more than {self.keep} samples")
        super().rollback(ex, t)
        self.t_last = self.t[-1] if self.t else self.flushed_until

    def finish(self, ex):
        self._flush(len(self.t))

    def _flush(self, n: int) -> None:
        if n <= 0:
            return
        t = np.array(self.t[:n], float)
        rows = np.array(self.rows[:n], float).reshape(n, len(self.variables))
        del self.t[:n], self.rows[:n]
        self.flushed_until = float(t[-1])
        self.count += n
        self.sink(t, rows)


class ResultsWriter:
    """The sink of a :class:`StreamingRecorder`: results file, steps and figures of merit.

    Every point enters the figures of merit, whatever the interval.

    Parameters
    ----------
    out_dir : str or path-like
        The results folder (created).
    variables : list of (str, str)
        The recorder's (slave, variable) pairs.
    fmt : str
        "csv" (results.csv) or "binary" (results.f64 + results.columns.json).
    interval : float
        Least time between two written rows, s (0: all).
    segment_ends : sequence of float
        Times at which the summary wants |p - p_R| and the commands, s (the master lands on them).
    """

    def __init__(self, out_dir, variables, fmt: str = "csv", interval: float = 0.0, segment_ends=()):
        if fmt not in ("csv", "binary"):
            raise ValueError(f"results format must be 'csv' or 'binary', got {fmt!r}")
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.variables = list(variables)
        self.format, self.interval = fmt, float(interval)
        self.columns = None
        self.ends = sorted(float(t) for t in segment_ends)
        self.at_end: dict[int, tuple[float, dict]] = {}          # segment k -> (error, commands)
        self.max_error, self.max_error_time = -np.inf, None
        self._sq_integral, self._prev = 0.0, None                # trapezoid of e^2; the last (t, e)
        self.t_first = self.t_last = None
        self.rows_written = 0
        self._next_row_time = -np.inf
        # Every accepted step's start time, for steps.csv (8 bytes a step, on disk).
        self._times_path = self.out / ".steps.t.tmp"
        self._times = open(self._times_path, "wb")
        self._fh = None

    # ------------------------------------------------------------------ the stream
    def __call__(self, t: np.ndarray, rows: np.ndarray) -> None:
        from gsfmu.results.metrics import tracking_columns
        col, err = tracking_columns(rows, self.variables)
        if self.columns is None:
            self.columns = ["time"] + list(col)
            self._open()
        self._merit(t, col, err)
        t.astype("<f8").tofile(self._times)
        keep = self._kept(t)
        if keep.any():
            data = np.column_stack([t] + [np.asarray(col[c], float) for c in self.columns[1:]])[keep]
            self._write(data)

    def _merit(self, t, col, err) -> None:
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        i = int(np.argmax(err))
        if err[i] > self.max_error:
            self.max_error, self.max_error_time = float(err[i]), float(t[i])
        tt, ee = (t, err) if self._prev is None else (np.r_[self._prev[0], t], np.r_[self._prev[1], err])
        if len(tt) > 1:
            self._sq_integral += float(np.trapezoid(ee ** 2, tt))
        self._prev = (float(t[-1]), float(err[-1]))
        from gsfmu.conventions import INPUT_NAMES
        from gsfmu.fmu.interface import COMMANDS
        for k, t_end in enumerate(self.ends):
            if k in self.at_end or not t[0] - 1e-6 <= t_end <= t[-1] + 1e-6:
                continue
            j = int(np.argmin(np.abs(t - t_end)))
            if abs(t[j] - t_end) < 1e-9 * max(1.0, t_end):
                self.at_end[k] = (float(err[j]), dict(zip(INPUT_NAMES, (float(col[f"controller.{c}"][j])
                                                                          for c in COMMANDS))))

    def _kept(self, t) -> np.ndarray:
        if self.interval <= 0.0:
            return np.ones(len(t), bool)
        keep = np.zeros(len(t), bool)
        nxt = self._next_row_time
        tol = 1e-9 * self.interval
        for i, ti in enumerate(t):              # a Python loop over a chunk: cheap next to the FMUs
            if ti >= nxt - tol:
                keep[i] = True
                nxt = ti + self.interval
        self._next_row_time = nxt
        return keep

    def _open(self) -> None:
        if self.format == "csv":
            self._fh = open(self.out / "results.csv", "w", newline="")
            self._fh.write(",".join(self.columns) + "\r\n")
        else:
            self._fh = open(self.out / BINARY, "wb")
            header = {"format": BINARY_FORMAT, "version": 1, "dtype": "<f8", "columns": self.columns,
                      "layout": "row-major: one row of len(columns) values per kept communication point"}
            (self.out / BINARY_COLUMNS).write_text(json.dumps(header, indent=1) + "\n")

    def _write(self, data: np.ndarray) -> None:
        if self.format == "csv":
            self._fh.write("".join(",".join(map(repr, row)) + "\r\n" for row in data.tolist()))
        else:
            data.astype("<f8").tofile(self._fh)
        self.rows_written += len(data)

    # ------------------------------------------------------------------ the end
    def close(self, stats: dict | None = None) -> None:
        """Close the results file (an empty one if no sample came) and write steps.csv."""
        from gsfmu.cosim.run import RECORDED_COLUMNS
        if self.columns is None:
            self.columns = ["time"] + RECORDED_COLUMNS
            self._open()
        self._fh.close()
        self._times.close()
        self._write_steps(stats or {})
        os.unlink(self._times_path)

    def _write_steps(self, stats: dict) -> None:
        """steps.csv as :func:`gsfmu.cosim.run.write_results` writes it, from the step start
        times on disk, merged chunk by chunk with the rejections."""
        import csv
        times = np.memmap(self._times_path, dtype="<f8", mode="r") if self._times_path.stat().st_size else np.zeros(0)
        rejected = sorted((float(a), float(h)) for a, h in stats.get("rejections", []))
        j = 0
        with open(self.out / "steps.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_start_s", "step_s", "outcome"])
            n, size = len(times), 65536
            for a in range(0, max(n - 1, 0), size):
                b = min(a + size + 1, n)
                ts = np.array(times[a:b])
                for t0, t1 in zip(ts[:-1].tolist(), ts[1:].tolist()):
                    while j < len(rejected) and rejected[j][0] <= t0:     # a rejected try before the step taken
                        w.writerow([repr(rejected[j][0]), repr(rejected[j][1]), "rejected"])
                        j += 1
                    w.writerow([repr(t0), repr(t1 - t0), "accepted"])
            for a, h in rejected[j:]:
                w.writerow([repr(a), repr(h), "rejected"])
        del times

    def merit(self) -> dict:
        """The figures of merit :func:`gsfmu.cosim.run.summary_dict` takes."""
        span = (self.t_last - self.t_first) if self.t_first is not None else 0.0
        rms = None
        if self.t_first is not None:
            rms = float(np.sqrt(self._sq_integral / span)) if span > 0 else abs(self._prev[1])
        return {"t_reached": self.t_last, "max_error": None if self.max_error_time is None else self.max_error,
                "max_error_time": self.max_error_time, "rms": rms,
                "ends": [self.at_end.get(k) for k in range(len(self.ends))]}


def run_streamed(scenario, fmus: dict, out_dir, master=None, progress: bool = True, overrides=None,
                 fmt: str | None = None, interval: float | None = None, chunk: int = 4096,
                 observers=()):
    """Co-simulate ``scenario`` writing its results as they come (memory independent of the
    run length): results.csv or results.f64, summary.json and steps.csv in ``out_dir``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    fmus : dict
        Model name -> FMU path, as :func:`gsfmu.cosim.run.run` takes.
    out_dir : str or path-like
        The results folder (created).
    master : MasterSettings, optional
        Default: the scenario's.
    progress : bool
        Show progress on stderr.
    overrides : dict, optional
        Extra FMU parameters per slave, as :func:`gsfmu.cosim.run.run` takes.
    fmt : str, optional
        "csv" or "binary"; default the scenario's ``[output] format``.
    interval : float, optional
        Output interval, s; default the scenario's ``[output] interval_s``.
    chunk : int
        Rows handed to the writer at a time.
    observers : sequence, optional
        Further observers of the execution (e.g. the command line's interrupt check).

    Returns
    -------
    summary : dict
        What summary.json holds (:func:`gsfmu.cosim.run.summary_dict`, with ``results_file`` and
        ``output_interval_s``).
    result : RunResult
        The run; its recorder holds only the last rows (the others are in the results file).
    """
    import gsfmu.cosim.run as cosim
    out = Path(out_dir)
    fmt = fmt or scenario.output.format
    interval = scenario.output.interval if interval is None else interval
    ends = [s.t_start for s in scenario.segments[1:]] + [scenario.stop_time]
    writer = ResultsWriter(out, cosim.RECORDED, fmt, interval, ends)
    rec = StreamingRecorder(cosim.RECORDED, writer, chunk=chunk)
    result = cosim.run(scenario, fmus, master, progress=progress, overrides=overrides, recorder=rec,
                       observers=observers, keep_steps=False)
    writer.close(result.stats)
    summary = cosim.summary_dict(result, writer.merit())
    summary["results_file"] = "results.csv" if fmt == "csv" else BINARY
    summary["output_interval_s"] = interval
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary, result


def results_path(results_dir) -> Path:
    """The results file of a run folder: results.csv, else results.f64.

    Parameters
    ----------
    results_dir : str or path-like
        A run's folder.

    Returns
    -------
    Path
    """
    d = Path(results_dir)
    return d / "results.csv" if (d / "results.csv").is_file() or not (d / BINARY).is_file() else d / BINARY


def read_binary(path, mmap: bool = False) -> dict[str, np.ndarray]:
    """The columns of a results.f64 (its results.columns.json beside it) by name;
    ``mmap``: memory-mapped, read only, not loaded.

    Parameters
    ----------
    path : str or path-like
        The results.f64.
    mmap : bool
        Map the file instead of reading it.

    Returns
    -------
    dict of str to (n,) array
        Columns in the recorded units (s, m, m/s, rad, rad/s, rpm).
    """
    path = Path(path)
    header = json.loads((path.parent / BINARY_COLUMNS).read_text())
    if header.get("format") != BINARY_FORMAT:
        raise ValueError(f"{path.parent / BINARY_COLUMNS}: not a {BINARY_FORMAT} header")
    cols = header["columns"]
    if path.stat().st_size == 0:
        return {c: np.zeros(0) for c in cols}
    raw = np.memmap(path, dtype="<f8", mode="r") if mmap else np.fromfile(path, dtype="<f8")
    if raw.size % len(cols):
        raise ValueError(f"{path}: {raw.size} values are not whole rows of {len(cols)} columns")
    data = raw.reshape(-1, len(cols))
    return {c: data[:, i] for i, c in enumerate(cols)}


def decimation_indices(n: int, key: np.ndarray | None = None, max_points: int = 20000) -> np.ndarray:
    """At most about ``max_points`` sorted row indices of n for plotting: the first and last
    row, per bucket of rows its first row and, where ``key`` is given (e.g. |p - p_R|), the
    rows of the key's minimum and maximum, so the key's extremes survive exactly.

    Parameters
    ----------
    n : int
        Number of rows.
    key : (n,) array, optional
        The column whose extremes are kept.
    max_points : int
        About the most rows returned.

    Returns
    -------
    (k,) int array
    """
    if n <= max_points:
        return np.arange(n)
    per = 3 if key is not None else 1
    buckets = max(1, max_points // per)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    idx = [edges[:-1], np.array([n - 1])]
    if key is not None:
        key = np.asarray(key)
        lo = np.minimum.reduceat(key, edges[:-1])
        hi = np.maximum.reduceat(key, edges[:-1])
        # first index in each bucket attaining the bucket's min / max
        bucket_of = np.repeat(np.arange(buckets), np.diff(edges))
        for ext in (lo, hi):
            hit = np.flatnonzero(key == ext[bucket_of])
            first = np.unique(bucket_of[hit], return_index=True)[1]
            idx.append(hit[first])
    return np.unique(np.concatenate(idx))


def decimated(d: dict[str, np.ndarray], max_points: int = 20000, key: str = "error.position") -> dict:
    """The columns of ``d`` at :func:`decimation_indices` (keeping ``key``'s extremes).

    Parameters
    ----------
    d : dict of str to (n,) array
        Columns of a run (``time`` among them).
    max_points : int
        About the most rows kept.
    key : str
        The column whose extremes are kept.

    Returns
    -------
    dict of str to (k,) array
    """
    n = len(d["time"]) if "time" in d else len(next(iter(d.values())))
    idx = decimation_indices(n, d.get(key), max_points)
    if len(idx) == n:
        return d
    return {c: np.asarray(v)[idx] for c, v in d.items()}
