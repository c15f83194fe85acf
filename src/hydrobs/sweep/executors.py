"""Executors: where the runs of a sweep execute. All three give the same records.

Each executor's :meth:`run` takes the task dicts and yields events as runs start and finish:
``("start", task_id, info)``, ``("retry", task_id, info)`` when a run is sent again after its
worker was lost, and exactly one ``("done", task_id, record)`` per task, in the order they
finish; the driver writes each record to the store as it arrives (the workers only
return values). :meth:`running` is the number of runs in flight.

``serial``
    In the driver's process, one after the other (Ctrl-C stops the run in progress).
``processes`` (default)
    A pool of ``jobs`` worker processes (default: all cores), started with the "spawn" method
    (no state inherited from the driver; each loads the robot and the compiled kernels once and
    keeps them for its later runs). Each worker has its own pipe and holds one task at a
    time, so the driver always knows which run a worker had: a worker that dies (killed, out
    of memory, a crash in compiled code) is replaced and its run is retried, up to
    ``max_retries`` times, after which the run is a "failed" row saying so. Workers ignore
    SIGINT (the driver decides) and exit when the driver's end of their pipe closes.
``dask``
    ``dask.distributed``: a :class:`~distributed.LocalCluster` of ``jobs`` single-threaded
    worker processes when no ``scheduler`` address is given, else the cluster at that
    address (``tcp://HOST:PORT``; its workers need ``pip install hydrobs[dask]``). Dask's
    scheduler re-runs the task of a lost worker on another one (up to its
    ``distributed.scheduler.allowed-failures``, 3 by default); a task lost more often is a
    "failed" row (``KilledWorker``).
"""

from __future__ import annotations

import collections
import os
import signal
import time
from typing import Iterable, Iterator

from .worker import execute, failed_record

__all__ = ["SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor", "EXECUTORS",
           "default_jobs"]

EXECUTORS = ("serial", "processes", "dask")


def default_jobs() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                  # not on Linux
        return max(1, os.cpu_count() or 1)


class SerialExecutor:
    """Runs every task in this process (module docstring)."""

    name = "serial"

    def __init__(self) -> None:
        self._running = 0
        self.workers = 1

    def running(self) -> int:
        return self._running

    def run(self, tasks: Iterable[dict]) -> Iterator[tuple]:
        for t in tasks:
            self._running = 1
            yield ("start", t["id"], {"pid": os.getpid()})
            rec = execute(t)
            self._running = 0
            yield ("done", t["id"], rec)


# ---------------------------------------------------------------------------- processes
def _worker_main(conn) -> None:
    """Loop of a pool worker: receive a task, announce it, execute it, send the record."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        try:
            conn.send(("start", task["id"], {"pid": os.getpid()}))
            rec = execute(task)
            try:
                conn.send(("done", task["id"], rec))
            except (EOFError, OSError, BrokenPipeError):
                return
            except Exception as exc:         # the record would not pickle
                rec = failed_record(task, f"the run's record could not be sent to the driver "
                                          f"({type(exc).__name__}: {exc})", "PicklingError",
                                    rec.get("wall_s") or 0.0)
                conn.send(("done", task["id"], rec))
        except (EOFError, OSError, BrokenPipeError):
            return


class _Slot:
    __slots__ = ("proc", "conn", "task", "started")

    def __init__(self, proc, conn) -> None:
        self.proc, self.conn, self.task, self.started = proc, conn, None, 0.0


class ProcessExecutor:
    """A pool of worker processes with per-worker pipes (module docstring).

    Parameters
    ----------
    jobs : int, optional
        Number of worker processes (default: all cores of this process).
    max_retries : int
        How many times a run whose worker died is retried before it becomes a failed row.
    start_method : str
        multiprocessing start method ("spawn" by default; "forkserver" also works).
    """

    name = "processes"

    def __init__(self, jobs: int | None = None, *, max_retries: int = 2,
                 start_method: str = "spawn") -> None:
        from ..errors import ParameterError
        self.workers = default_jobs() if jobs is None else int(jobs)
        if self.workers < 1:
            raise ParameterError(f"jobs = {jobs!r} must be >= 1")
        self.max_retries = int(max_retries)
        self.start_method = start_method
        self._slots: list[_Slot] = []
        self.lost: collections.Counter = collections.Counter()

    def running(self) -> int:
        return sum(1 for s in self._slots if s.task is not None)

    def worker_pids(self) -> list[int]:
        """Process ids of the live workers (for tests and monitoring)."""
        return [s.proc.pid for s in self._slots if s.proc.is_alive()]

    def _spawn(self, ctx) -> _Slot:
        parent, child = ctx.Pipe(duplex=True)
        p = ctx.Process(target=_worker_main, args=(child,), daemon=True,
                        name="hydrobs-sweep-worker")
        p.start()
        child.close()
        return _Slot(p, parent)

    def _dispatch(self, pending) -> None:
        for s in self._slots:
            if s.task is None and pending and s.proc.is_alive():
                t = pending.popleft()
                try:
                    s.conn.send(t)
                except (OSError, BrokenPipeError):
                    pending.appendleft(t)        # the worker is gone: replaced when seen dead
                    continue
                s.task, s.started = t, time.time()

    def run(self, tasks: Iterable[dict]) -> Iterator[tuple]:
        import multiprocessing as mp
        from multiprocessing.connection import wait
        ctx = mp.get_context(self.start_method)
        pending = collections.deque(tasks)
        if not pending:
            return
        self._slots = [self._spawn(ctx) for _ in range(min(self.workers, len(pending)))]
        try:
            while pending or any(s.task is not None for s in self._slots):
                for i, s in enumerate(self._slots):       # a worker that died while idle
                    if s.task is None and pending and not s.proc.is_alive():
                        self._slots[i] = self._spawn(ctx)
                self._dispatch(pending)
                busy = [s for s in self._slots if s.task is not None]
                if not busy:
                    continue
                ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy]))
                events = []
                for i, s in enumerate(self._slots):
                    if s.task is None or (s.conn not in ready and s.proc.sentinel not in ready):
                        continue
                    try:
                        while s.task is not None and s.conn.poll():
                            kind, tid, payload = s.conn.recv()
                            if kind == "start":
                                events.append(("start", tid, payload))
                            elif kind == "done" and tid == s.task["id"]:
                                s.task = None
                                events.append(("done", tid, payload))
                    except (EOFError, OSError):
                        pass
                    if s.task is not None and not s.proc.is_alive():
                        s.proc.join(0.1)
                        t, code = s.task, s.proc.exitcode
                        s.task = None
                        try:
                            s.conn.close()
                        except OSError:
                            pass
                        self.lost[t["id"]] += 1
                        n = self.lost[t["id"]]
                        if n > self.max_retries:
                            events.append(("done", t["id"], failed_record(
                                t, f"worker process died (exit code {code}) in each of "
                                   f"{n} attempts; the run was given up", "WorkerLost",
                                time.time() - s.started)))
                        else:
                            events.append(("retry", t["id"], {"exitcode": code,
                                                              "attempt": n + 1}))
                            pending.appendleft(t)
                        if pending:
                            self._slots[i] = self._spawn(ctx)
                # the freed workers get their next run before the driver stores the results
                self._dispatch(pending)
                yield from events
        finally:
            self._shutdown()

    def _shutdown(self) -> None:
        for s in self._slots:
            try:
                if s.proc.is_alive() and s.task is None:
                    s.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        deadline = time.time() + 2.0
        for s in self._slots:
            if s.task is not None and s.proc.is_alive():
                s.proc.terminate()               # a run in flight is abandoned (not stored)
            s.proc.join(max(0.0, deadline - time.time()))
            if s.proc.is_alive():
                s.proc.kill()
                s.proc.join(1.0)
            try:
                s.conn.close()
            except OSError:
                pass
        self._slots = []


# ---------------------------------------------------------------------------- dask
def _import_distributed():
    from .._optional import require
    return require("distributed", "dask", "the dask executor of hydrobs.sweep")


class DaskExecutor:
    """Runs the tasks on a Dask cluster (module docstring).

    Parameters
    ----------
    jobs : int, optional
        Workers of the LocalCluster started when ``scheduler`` is None (default: all cores).
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    """

    name = "dask"

    def __init__(self, jobs: int | None = None, *, scheduler: str | None = None) -> None:
        _import_distributed()
        self.scheduler = scheduler
        self.workers = default_jobs() if jobs is None else int(jobs)
        self._inflight = 0
        self.client = None
        self.cluster = None

    def running(self) -> int:
        return min(self._inflight, self.workers)

    def _connect(self):
        import logging
        distributed = _import_distributed()
        if self.scheduler is None:
            self.cluster = distributed.LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster)
        else:
            self.client = distributed.Client(self.scheduler, timeout="30s")
            n = sum(w.get("nthreads", 1) for w in
                    self.client.scheduler_info().get("workers", {}).values())
            self.workers = max(1, n)
        return self.client

    def run(self, tasks: Iterable[dict]) -> Iterator[tuple]:
        distributed = _import_distributed()
        tasks = list(tasks)
        if not tasks:
            return
        client = self.client or self._connect()
        futs = []
        try:
            by_key = {}
            for t in tasks:
                f = client.submit(execute, t, key=f"hydrobs-sweep-{t['id']}", pure=False)
                by_key[f.key] = t
                futs.append(f)
            self._inflight = len(futs)
            for f in distributed.as_completed(futs):
                t = by_key[f.key]
                try:
                    rec = f.result()
                except distributed.KilledWorker as exc:
                    rec = failed_record(t, f"the run's worker was lost in each attempt "
                                           f"(KilledWorker: {exc})".splitlines()[0])
                except Exception as exc:
                    rec = failed_record(t, f"{type(exc).__name__}: {exc}".splitlines()[0],
                                        type(exc).__name__)
                self._inflight -= 1
                f.release()
                yield ("done", t["id"], rec)
        finally:
            if futs:
                try:
                    client.cancel(futs)
                except Exception:
                    pass
            self.close()

    def close(self) -> None:
        if self.client is not None:
            try:
                self.client.close()
            except Exception:
                pass
        if self.cluster is not None:
            try:
                self.cluster.close()
            except Exception:
                pass
        self.client = self.cluster = None


def make_executor(name: str = "processes", *, jobs: int | None = None,
                  scheduler: str | None = None):
    """An executor by name (module docstring)."""
    from ..errors import ParameterError
    if name not in EXECUTORS:
        raise ParameterError(f"executor = {name!r} is not valid; use one of {list(EXECUTORS)}")
    if scheduler is not None and name != "dask":
        raise ParameterError(f"a scheduler address ({scheduler}) is only used by the dask "
                             f"executor; add --executor dask")
    if name == "serial":
        return SerialExecutor()
    if name == "processes":
        return ProcessExecutor(jobs)
    return DaskExecutor(jobs, scheduler=scheduler)
