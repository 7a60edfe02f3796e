"""Running a campaign: one run in this process (:func:`run_one`), all runs in series, or on Dask distributed (:func:`execute`)."""
from __future__ import annotations

import itertools
import os
import sys
import threading
import time
import uuid
from pathlib import Path

from gsfmu.campaign.results import TIMING_KEYS, _blank_summary, summarize
from gsfmu.campaign.spec import Campaign, Failure
from gsfmu.campaign.tasks import tasks

_FMU_LOCK = threading.Lock()      # one co-simulation per process at a time (pythonfmu: one interpreter)


def run_one(task: dict, scenario, fmus: dict, failure: Failure = Failure()) -> dict:
    """Co-simulate one run in this process and return its row (summary figures, status,
    reason, a decimated trajectory under "trajectory").  Never raises for a failing run.

    Parameters
    ----------
    task : dict
        One of :func:`gsfmu.campaign.tasks.tasks`.
    scenario : Scenario
        The base scenario.
    fmus : dict of str to path
        FMU files by slave name.
    failure : Failure
        The failure criteria.

    Returns
    -------
    dict
        The run's row (errors in m, times in s).
    """
    from gsfmu.cosim.run import run
    t_task, cpu_task = time.perf_counter(), time.thread_time()
    with _FMU_LOCK:                                       # (run removes the FMUs' extraction folders)
        try:
            result, error = run(scenario, fmus, task["master"], progress=False,
                                overrides=task["overrides"]), None
        except Exception as exc:                          # a run that cannot even start (bad FMU, ...)
            result, error = None, exc
    row = {"index": task["index"], **task["inputs"]}
    row.update(summarize(scenario, result, failure, error))
    row["run_wall_s"] = result.stats["wall_time_s"] if result else None
    row["task_wall_s"] = time.perf_counter() - t_task
    row["task_cpu_s"] = time.thread_time() - cpu_task         # this thread's CPU time: immune to other load
    row["worker_pid"] = os.getpid()
    return row


class _Bar:
    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.total, self.stream, self.enabled = total, stream or sys.stderr, enabled
        self.t0 = time.perf_counter()
        self.done = self.failed = 0

    def update(self, row):
        self.done += 1
        self.failed += row["status"] != "ok"
        if self.enabled:
            w = 30
            n = round(w * self.done / self.total) if self.total else w
            el = time.perf_counter() - self.t0
            print(f"\r[{'#' * n}{'.' * (w - n)}] {self.done}/{self.total} runs, {self.failed} failed, "
                  f"{el:6.1f} s", end="", file=self.stream, flush=True)

    def close(self):
        if self.enabled:
            print(file=self.stream)


def _task_failed(task: dict, n_seg: int, exc: BaseException) -> dict:
    """The row of a run whose task itself failed (not the co-simulation: that is a row from
    :func:`run_one`), e.g. a worker process that died every time it ran it."""
    row = {"index": task["index"], **task["inputs"], **_blank_summary(n_seg), **{k: None for k in TIMING_KEYS}}
    row.update(status="failed", cause="task_error", reason=f"task error: {type(exc).__name__}: {exc}",
               trajectory=None)
    return row


def run_serial(campaign: Campaign, fmus: dict, task_list=None, progress: bool = False) -> list[dict]:
    """All runs one after another in this process (the reference for the parallel engine).

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    fmus : dict of str to path
        FMU files by slave name.
    task_list : list of dict, optional
        Default: :func:`gsfmu.campaign.tasks.tasks` of the campaign.
    progress : bool
        Show a progress bar.

    Returns
    -------
    list of dict
        Rows in run order.
    """
    task_list = tasks(campaign) if task_list is None else task_list
    bar = _Bar(len(task_list), enabled=progress)
    rows = []
    for t in task_list:
        rows.append(run_one(t, campaign.scenario, fmus, campaign.failure))
        bar.update(rows[-1])
    bar.close()
    return rows


KILLED_WORKER_RETRIES = 1      # resubmissions of a run whose workers died under it (see execute)


def execute(campaign: Campaign, fmus: dict, *, scheduler: str | None = None, workers: int | None = None,
            client=None, progress: bool = True, task_list=None, function=None) -> tuple[list[dict], dict]:
    """Run the campaign on Dask; returns (rows sorted by index, engine info).

    ``client`` (a ``distributed.Client``) is used as given; otherwise ``scheduler`` (an
    address such as ``tcp://host:8786``) is connected to, or a LocalCluster of ``workers``
    single-threaded worker processes (default: up to 2) is started and closed afterwards.
    ``function`` replaces :func:`run_one` (same signature; for instrumentation).

    Parameters
    ----------
    campaign : Campaign
        The campaign.
    fmus : dict of str to path
        FMU files by slave name (resolved to absolute paths).
    scheduler : str, optional
        Dask scheduler address.
    workers : int, optional
        Local worker processes.
    client : distributed.Client, optional
        A client to use as given.
    progress : bool
        Show a progress bar.
    task_list : list of dict, optional
        Default: :func:`gsfmu.campaign.tasks.tasks` of the campaign.
    function : callable, optional
        Replaces :func:`run_one`.

    Returns
    -------
    rows : list of dict
        Sorted by run index.
    engine : dict
        Scheduler, workers, threads and timings (s).
    """
    from distributed import Client, LocalCluster, as_completed
    task_list = tasks(campaign) if task_list is None else task_list
    fmus = {k: str(Path(v).resolve()) for k, v in fmus.items()}   # same path on every worker
    cluster = own = None
    t_start = time.perf_counter()
    if client is None:
        if scheduler:
            client = own = Client(scheduler)
        else:
            n = workers or min(os.cpu_count() or 1, 2)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
            client = own = Client(cluster)
    try:
        info = client.scheduler_info()
        wk = info.get("workers", {})
        threads = [w.get("nthreads", 1) for w in wk.values()]
        if any(t > 1 for t in threads):
            print(f"gsfmu campaign: warning: workers with {max(threads)} threads run one co-simulation at a "
                  "time (pythonfmu shares one interpreter per process); start them with --nthreads 1",
                  file=sys.stderr)
        engine = {"scheduler": scheduler or ("local" if cluster else info.get("address")),
                  "workers": len(wk), "threads": sum(threads), "startup_s": time.perf_counter() - t_start}
        fn = function or run_one
        t_submit = time.perf_counter()
        tag = uuid.uuid4().hex[:10]
        def submit(t, attempt=0):
            suffix = f"-retry{attempt}" if attempt else ""
            return client.submit(fn, t, campaign.scenario, fmus, campaign.failure,
                                 key=f"gsfmu-{campaign.name}-{tag}-run-{t['index']}{suffix}", pure=False)

        # At most one run in flight per worker thread: a run is never queued behind another on
        # a worker, so a worker that dies takes down (and blames) only the run it was running;
        # results are taken and released at once, so nothing finished is lost with a worker.
        # (The slots follow the cluster: workers that join later get runs too.)
        todo = iter(task_list)
        futures = {}
        pending = as_completed([])

        def top_up():
            threads = sum(w.get("nthreads", 1) for w in client.scheduler_info().get("workers", {}).values())
            for t in itertools.islice(todo, max(0, max(1, threads) - len(futures))):
                fut = submit(t)
                futures[fut] = (t, 0)
                pending.add(fut)

        top_up()
        bar = _Bar(len(task_list), enabled=progress)
        rows = []
        for fut in pending:
            t, attempt = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:       # e.g. KilledWorker: its workers died while it was on them
                row = None
                # A worker can also die of another cause while a run is on it (the run is blamed
                # for it); a fresh submission gives such a run its own chance (once).
                if type(exc).__name__ == "KilledWorker" and attempt < KILLED_WORKER_RETRIES:
                    again = submit(t, attempt + 1)
                    futures[again] = (t, attempt + 1)
                    pending.add(again)
                else:
                    row = _task_failed(t, len(campaign.scenario.segments), exc)
            fut.release()
            if row is None:
                continue
            rows.append(row)
            bar.update(row)
            top_up()
        bar.close()
        engine["wall_s"] = time.perf_counter() - t_submit
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()
    rows.sort(key=lambda r: r["index"])
    return rows, engine
