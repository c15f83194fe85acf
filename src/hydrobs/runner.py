"""Running the chapters' simulation jobs: independent runs in parallel worker processes.

A chapter declares its work as a list of :class:`Job` (``Chapter.jobs(quick)``) and a report
function that assembles ``metrics.json``, ``tables.md`` and the figures from the jobs' returned
values (``Chapter.report(out_dir, results, quick=...)``). This module runs such jobs.

Jobs
----
A job is picklable data: a unique ``name``, a module-level function ``fn`` with its ``args`` and
``kwargs``, the ``deps`` (names of the jobs whose results it needs) and an estimated ``cost``
(seconds on one core, used to start the longest work first and for the time estimate). The
runner calls ``fn(ctx, *args, **kwargs)`` where ``ctx`` is a :class:`JobContext`: the chapter's
output folder (``ctx.out_dir``, with ``runs/`` and ``figures/``), ``ctx.deps`` (``{dependency
name: its returned value}``), ``ctx.quick``, ``ctx.progress(t_sim, t_end)`` (to pass as
:func:`hydrobs.sim.simulate`'s ``progress``) and ``ctx.save_run(result, filename)``. The function
returns a small picklable summary (metrics, a path to the run it saved, the few series a figure
needs): never many full-rate runs, which stay in the worker that computed them.

Scheduling
----------
:func:`run_tasks` runs jobs of several chapters together on ``workers`` processes. A job starts
when all its dependencies have finished; among the ready jobs the one with the longest
remaining chain (its cost plus the longest chain of costs that depends on it, the "upward
rank" of list scheduling) starts first, except that a chapter's report starts as soon as it
is ready (its chapter is then complete on disk early). At most ``workers`` jobs are in flight,
so the runner knows exactly which ones run. A job that raises is failed; every job depending
on it is skipped; :func:`reproduce` fails that job's chapter (its remaining waiting jobs are
not started) and lets the other chapters complete.

Compiled kernels: numba compiles a kernel in the first process that calls it and caches it on
disk (:mod:`hydrobs._jit`); workers started together would each compile the same kernels. So a
chapter whose runs use compiled kernels starts with a short ``compile`` job (each of its
configurations for a few ticks) that its runs depend on: the runs then load the kernels from
the cache, and the compile jobs of different chapters run side by side.

Processes: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``"spawn"`` start method
(each worker is a fresh interpreter: no forked copy of the parent's Pinocchio, numba or
matplotlib state; the workers ignore SIGINT and SIGHUP, the parent stops them on Ctrl-C,
SIGTERM or SIGHUP: module docstring, "Interrupts"). ``workers == 1``
runs every job in the calling process, one after another, through the same code path: a job
computes the same numbers in any process (the simulations are deterministic), so serial and
parallel runs write identical metrics. Results reach the report in the order the chapter
declared its jobs, never in completion order.

Progress
--------
Workers send ``("start" | "progress", ...)`` messages through a :class:`multiprocessing.Queue`
given to each worker at start-up; ``ctx.progress(t_sim, t_end)`` (the callable a job hands to
:func:`hydrobs.sim.simulate`) sends at most one message per :data:`PROGRESS_PERIOD_S` of wall
time. The parent's display (:func:`make_display`): on a terminal, one line per running job
(name, percent, simulated t / t_end, speed in simulated seconds per wall second) and a total
line (jobs done / failed / running / waiting, elapsed, estimated time left), redrawn in place
with ANSI cursor movement at most :data:`REDRAW_HZ` times a second; elsewhere (logs, CI, tests)
one plain line when a job starts and one when it ends (name, wall time, status), nothing else.

Overrides
---------
``reproduce(..., overrides={module: {attribute: value}})`` sets module constants in every job,
in whichever process runs it, and restores them after the job: the way to rerun a chapter
with one of its declared constants changed, for example its plant step ``DT_PLANT`` (the
convergence check, :mod:`hydrobs.scenarios.convergence`). Only existing attributes can be
overridden (checked before any job starts); the manifest records the overrides.

Outputs (:func:`reproduce`)
---------------------------
A job saves its run with ``ctx.save_run(result, filename)``: ``runs/<filename>``, compressed,
keeping at most ``runs_hz`` samples per second (:data:`RUNS_HZ` by default, the CLI's
``--runs-hz``; None keeps every sample). It computes its metrics from every recorded sample
before that, in its own process. A chapter writes into a fresh folder
``<out>/.<id>.partial-<pid>/`` beside its final folder; every file in it is written atomically
(:func:`hydrobs.sim.result.atomic_write`: a hidden ``.<name>.<hex>.tmp`` renamed over the
final name). When its report has written ``metrics.json``, the runner writes
``manifest.json``, atomically and last: the chapter, ``quick``, the ``hydrobs`` version, the
git ``commit`` of the source checkout (:func:`source_commit`, read from ``.git``; null for an
installed package), the ``command`` line (the CLI's argv; null from a library call), the
``options`` (quick, workers, runs_hz, overrides, force), ``started`` (ISO-8601 UTC), the
``files`` (each with its ``size`` [bytes] and ``sha256``) and the jobs with wall time, CPU time,
peak memory and worker pid (every wall-clock number of the chapter lives here, never in
``metrics.json``). Then it swaps the folder in: the previous ``<out>/<id>`` is renamed aside,
the new one renamed to ``<out>/<id>`` (the two renames with the stop signals blocked) and the
old one removed. So ``<out>/<id>`` never mixes files of two invocations, and its manifest lists
exactly its files. A failed chapter's partial folder becomes ``<out>/<id>.failed/`` (with
``errors.txt``); the previous good ``<out>/<id>`` is left as it was. A chapter's run that ends
replaces the ``<id>.failed`` / ``<id>.interrupted`` of earlier runs (so at most one of them,
from the latest run, is there).

Before any job starts, for every requested chapter:

* :func:`check_output`: a regular file, a symbolic link or a folder this user cannot write
  where hydrobs writes (``<out>`` or its nearest existing parent, ``<out>/<id>``,
  ``<id>/runs``, ``<id>/figures``, ``<id>.failed``, ``<id>.interrupted``, the lock file) is
  refused with a ParameterError naming the path, what it is and the fix. ``<out>`` itself may
  be a link to a folder (the user typed it); links under it are never followed.
* the lock (:class:`output_lock`): ``<out>/.hydrobs.lock``, held with
  ``fcntl.flock(LOCK_EX | LOCK_NB)`` for the whole call and holding the pid; a second writer
  into the same ``<out>`` gets a ParameterError naming that pid. The operating system releases
  the lock of a process that dies (SIGKILL included); the file is removed on release. Without
  :mod:`fcntl` (not a POSIX system) the run goes unlocked.
* :func:`clean_stale`: the partial and old folders of processes that no longer exist and the
  ``.tmp`` files of dead writers under ``<id>``, ``<id>.failed``, ``<id>.interrupted`` are
  removed (under the lock, no writer is alive there).
* the rerun policy (:func:`check_rerun`).

Reruns
------
An existing ``<out>/<id>`` is replaced whole by the same kind of run (same quick flag, hydrobs
version and overrides: the same command again). It is refused, with a ParameterError naming
the folder, what differs ("holds a --quick run, this is a full run") and the fix ("pass
--force to replace it whole, or choose another --out"), when it holds no ``manifest.json``
(not written by hydrobs) or its manifest records another quick flag, another hydrobs version
or other overrides; ``reproduce(..., force=True)`` (``--force``) replaces it anyway.

Interrupts
----------
Ctrl-C (SIGINT, KeyboardInterrupt), and SIGTERM and SIGHUP (:class:`stop_signals_raise` makes
them raise :class:`Interrupted`, a KeyboardInterrupt; :func:`reproduce` and the CLI install it)
stop the run: the workers are terminated and waited for (they ignore SIGINT and SIGHUP, which a
terminal sends to the whole process group), each unfinished chapter's partial folder is set
aside as ``<out>/<id>.interrupted/`` with ``errors.txt`` (its first line: the signal, the jobs
finished and not) and without the temporary files of the writes that were cut off; the
previous good ``<out>/<id>`` is untouched; the lock is released; the :class:`Interrupted`
raised on lists what was kept (``kept``). The CLI prints one line and exits with 128 + the
signal's number (130, 143, 129). A process killed outright (SIGKILL) leaves its
``.<id>.partial-<pid>/`` (and the ``.tmp`` of a write it was in) and the lock file: the next
run removes the first and reuses the second. Its workers notice within about a second that the
parent is gone and exit.
"""

from __future__ import annotations

import concurrent.futures as cf
import gc
import importlib
import json
import math
import multiprocessing
import os
import queue as queue_mod
import re
import shutil
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .errors import ParameterError

__all__ = ["Job", "JobContext", "Outcome", "Task", "run_tasks", "run_serially", "reproduce",
           "make_display", "PlainDisplay", "LiveDisplay", "QuietDisplay", "decimate", "save_run",
           "START_METHOD", "PROGRESS_PERIOD_S", "REDRAW_HZ", "RUNS_HZ", "Interrupted",
           "check_output", "check_rerun", "output_lock", "stop_signals_raise", "clean_stale",
           "source_commit", "LOCK_NAME"]

#: start method of the worker processes (module docstring, "Processes")
START_METHOD = "spawn"
#: least wall time between two progress messages of one job [s]
PROGRESS_PERIOD_S = 0.1
#: most redraws per second of the terminal display
REDRAW_HZ = 4.0
#: default rate of the saved runs ``runs/*.npz`` [Hz] (``--runs-hz``; the metrics always use
#: every recorded sample): enough for the viewer, and the outputs of all chapters stay small
RUNS_HZ = 100.0

_NAME_RE = re.compile(r"[A-Za-z0-9_.+\-]+")


# =============================================================================== jobs
@dataclass(frozen=True)
class Job:
    """One independent unit of work of a chapter (module docstring, "Jobs").

    Attributes
    ----------
    name : str
        Unique within the chapter; letters, digits and ``_.+-`` (it names the job in the
        progress lines and in ``manifest.json``).
    fn : callable
        A module-level function ``fn(ctx, *args, **kwargs) -> picklable value``.
    args, kwargs
        Its arguments (picklable).
    deps : tuple of str
        Names of the jobs whose returned values ``fn`` reads from ``ctx.deps``.
    cost : float
        Estimated wall time on one core [s] (order of the start and time estimate only).
    t_end : float or None
        Simulated horizon [s] of the job's main run, for the progress display.
    """

    name: str
    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    deps: tuple = ()
    cost: float = 1.0
    t_end: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.fullmatch(self.name):
            raise ParameterError(f"Job name {self.name!r} must be a non-empty word of letters, "
                                 "digits and _.+- (e.g. 'tables-FTC')")
        if not callable(self.fn):
            raise ParameterError(f"Job {self.name!r}: fn must be callable, got "
                                 f"{type(self.fn).__name__}")
        qual = getattr(self.fn, "__qualname__", "")
        if "<locals>" in qual or "<lambda>" in qual or not getattr(self.fn, "__module__", None):
            raise ParameterError(f"Job {self.name!r}: fn {qual or self.fn!r} must be a "
                                 "module-level function (a worker process imports it by name); "
                                 "move it out of the enclosing function")
        object.__setattr__(self, "deps", tuple(self.deps))
        object.__setattr__(self, "args", tuple(self.args))
        object.__setattr__(self, "kwargs", dict(self.kwargs))
        for d in self.deps:
            if not isinstance(d, str):
                raise ParameterError(f"Job {self.name!r}: deps must be job names (str), got "
                                     f"{d!r}")
        if self.name in self.deps:
            raise ParameterError(f"Job {self.name!r} depends on itself")
        c = float(self.cost)
        if not (c >= 0.0) or c == float("inf"):
            raise ParameterError(f"Job {self.name!r}: cost = {self.cost!r} must be a finite "
                                 "number >= 0 (estimated seconds)")
        object.__setattr__(self, "cost", c)


class JobContext:
    """What a job function receives as its first argument (module docstring, "Jobs").

    Attributes: ``name`` (the job's name, chapter-local), ``out_dir`` (the chapter's output
    folder), ``deps`` ({dependency name: returned value}), ``quick`` (bool), ``runs_hz`` (rate
    of the saved runs [Hz], None: every recorded sample)."""

    def __init__(self, name: str, out_dir: Path, deps: Mapping[str, Any], quick: bool,
                 emit: Callable[[tuple], None] | None = None, label: str | None = None,
                 runs_hz: float | None = RUNS_HZ) -> None:
        self.name = name
        self.out_dir = Path(out_dir)
        self.deps = dict(deps)
        self.quick = bool(quick)
        self.runs_hz = runs_hz
        self._emit = emit
        self._label = label or name
        self._last = -1.0e9

    def save_run(self, res, filename: str) -> Path:
        """Save ``res`` as ``out_dir/runs/<filename>`` at :attr:`runs_hz`
        (:func:`save_run`)."""
        return save_run(res, self.out_dir / "runs" / filename, self.runs_hz)

    def progress(self, t_sim: float, t_end: float) -> None:
        """Report that the job's run reached ``t_sim`` of ``t_end`` simulated seconds (sent
        to the display at most every :data:`PROGRESS_PERIOD_S` of wall time; the final
        ``t_sim == t_end`` always)."""
        if self._emit is None:
            return
        now = time.perf_counter()
        if now - self._last < PROGRESS_PERIOD_S and t_sim < t_end:
            return
        self._last = now
        self._emit(("progress", self._label, float(t_sim), float(t_end), time.time()))

def decimate(res, every: int):
    """An in-memory copy of the :class:`~hydrobs.sim.SimResult` ``res`` keeping every
    ``every``-th recorded sample (rows 0, every, 2 every, ...; the plant-rate record dropped;
    the same rows as ``res.save(path, every=every)`` writes)."""
    from dataclasses import replace
    every = int(every)
    if every <= 1:
        return res
    sl = slice(None, None, every)
    return replace(res, t=res.t[sl], x=res.x[sl], u=res.u[sl], u_cmd=res.u_cmd[sl],
                   y={k: v[sl] for k, v in res.y.items()},
                   logs={k: v[sl] for k, v in res.logs.items()},
                   truth={k: v[sl] for k, v in res.truth.items()}, t_plant=None, x_plant=None,
                   every=res.every * every)


def every_for(res, hz: float | None) -> int:
    """The decimation factor that brings ``res``'s sample rate down to at most ``hz``
    (1 for None or a run already at or below it)."""
    if not hz or len(res.t) < 2:
        return 1
    dt = float(res.t[1] - res.t[0])
    return max(1, int(math.floor(1.0 / (hz * dt) + 1e-9))) if dt > 0 else 1


def save_run(res, path: str | Path, hz: float | None = RUNS_HZ) -> Path:
    """Save ``res`` (:meth:`~hydrobs.sim.SimResult.save`, compressed) keeping at most ``hz``
    samples per second (None: all)."""
    return res.save(path, every=every_for(res, hz), compress=True)


@dataclass
class Outcome:
    """The record of one finished (or failed, or skipped) job."""

    name: str
    status: str                     # "ok", "failed", "skipped"
    value: Any = None
    error: str = ""                 # traceback text
    summary: str = ""               # one line: "RuntimeError: ..."
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mb: float | None = None
    pid: int | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# ------------------------------------------------------------------------- worker side
_QUEUE = None


def _worker_init(q) -> None:
    """Initializer of each worker process: keep the progress queue, ignore Ctrl-C and SIGHUP
    (sent to the whole process group by a terminal; the parent stops the workers, with
    SIGTERM) and exit when the parent is gone (killed without stopping them)."""
    global _QUEUE
    _QUEUE = q
    for s in (signal.SIGINT, getattr(signal, "SIGHUP", None)):
        try:
            if s is not None:
                signal.signal(s, signal.SIG_IGN)
        except (ValueError, OSError):  # pragma: no cover
            pass
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=watch, name="hydrobs-parent-watch", daemon=True).start()


def _queue_emit(msg: tuple) -> None:
    if _QUEUE is not None:
        try:
            _QUEUE.put_nowait(msg)
        except Exception:  # pragma: no cover - a full or closed queue only loses a line
            pass


def _release_memory() -> None:
    """Before a job: a full garbage collection, then, when the process holds more than
    :data:`TRIM_ABOVE_MB` resident, glibc's ``malloc_trim(0)`` gives back the heap pages
    earlier jobs freed, so that a worker's footprint does not grow from job to job (skipped where there is no glibc or no ``/proc``). Below the limit the
    freed pages are kept for the next job: giving them back costs page faults when it
    allocates again, about 1 CPU s per GB."""
    gc.collect()
    global _TRIM
    if _TRIM is None:
        try:
            import ctypes
            _TRIM = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _TRIM = False
    if _TRIM and _rss_mb() > TRIM_ABOVE_MB:
        _TRIM(0)


def _rss_mb() -> float:
    """Resident memory of this process now [MB] (0 where ``/proc`` is missing)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError, IndexError):
        return 0.0


#: resident memory [MB] above which a worker gives freed heap pages back before a job
TRIM_ABOVE_MB = 1024.0
_TRIM = None


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS counter of this process (Linux ``clear_refs``)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _peak_rss_mb() -> float | None:
    """Peak resident memory of this process [MB] since the last reset (``VmHWM``), else the
    lifetime peak (``getrusage``)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    try:
        import resource
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    except Exception:  # pragma: no cover
        return None


def _check_overrides(overrides) -> tuple:
    """``{module: {attribute: value}}`` as a tuple of (module, attribute, value), each module
    importable and each attribute existing (ParameterError otherwise)."""
    import importlib
    out = []
    for mod, attrs in dict(overrides or {}).items():
        try:
            m = importlib.import_module(mod)
        except ImportError as exc:
            raise ParameterError(f"override of {mod!r}: the module cannot be imported "
                                 f"({exc})") from None
        for attr, value in dict(attrs).items():
            if not hasattr(m, attr):
                raise ParameterError(f"override {mod}.{attr}: {mod} has no attribute "
                                     f"{attr!r}; an override replaces an existing module "
                                     "constant (e.g. a chapter's DT_PLANT)")
            out.append((mod, attr, value))
    return tuple(out)


class _Overridden:
    """Within the block, each (module, attribute, value) of ``overrides`` is set (restored on
    exit, so a serial run leaves the calling process as it was)."""

    def __init__(self, overrides: tuple) -> None:
        self.overrides, self.saved = overrides, []

    def __enter__(self):
        import importlib
        for mod, attr, value in self.overrides:
            m = importlib.import_module(mod)
            self.saved.append((m, attr, getattr(m, attr)))
            setattr(m, attr, value)
        return self

    def __exit__(self, *exc) -> None:
        for m, attr, value in reversed(self.saved):
            setattr(m, attr, value)
        self.saved = []


def execute(job: Job, out_dir: str | Path, deps: Mapping[str, Any], quick: bool,
            label: str | None = None, emit: Callable[[tuple], None] | None = None,
            runs_hz: float | None = RUNS_HZ, overrides: tuple = ()) -> Outcome:
    """Run one job (in a worker or in the calling process) and return its :class:`Outcome`;
    an exception of the job becomes a failed outcome carrying the traceback. ``overrides``
    ((module, attribute, value), ...) are set for the job's duration (module docstring,
    "Overrides")."""
    emit = emit or _queue_emit
    label = label or job.name
    _release_memory()
    _reset_peak_rss()
    emit(("start", label, os.getpid(), time.time()))
    ctx = JobContext(job.name, Path(out_dir), deps, quick, emit, label, runs_hz)
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        with _Overridden(overrides):
            value = job.fn(ctx, *job.args, **job.kwargs)
        status, err, summary = "ok", "", ""
    except Exception as exc:
        value, status = None, "failed"
        err = traceback.format_exc()
        summary = (f"{type(exc).__name__}: {exc}".splitlines() or [type(exc).__name__])[0]
    return Outcome(label, status, value, err, summary, time.perf_counter() - w0,
                   time.process_time() - c0, _peak_rss_mb(), os.getpid())


# =============================================================================== scheduling
@dataclass
class Task:
    """A job placed in a run of several chapters: ``key`` is unique over the run
    ("ch3:tables-FTC"), ``group`` the chapter id, ``deps`` the keys it waits for and
    ``dep_names`` the chapter-local names under which their values reach ``ctx.deps``."""

    key: str
    job: Job
    group: str
    out_dir: Path
    quick: bool
    deps: tuple = ()
    dep_names: tuple = ()
    rank: float = 0.0
    first: bool = False          # start before any other ready job (the chapters' reports)
    runs_hz: float | None = RUNS_HZ
    overrides: tuple = ()        # ((module, attribute, value), ...) set while the job runs


def _ranks(tasks: Mapping[str, Task]) -> None:
    """Upward rank (cost + longest dependent chain) of every task; ParameterError on an
    unknown dependency or a cycle."""
    succ: dict[str, list[str]] = {k: [] for k in tasks}
    for k, t in tasks.items():
        for d in t.deps:
            if d not in tasks:
                raise ParameterError(f"job {k!r} depends on {d!r}, which is not a job of the "
                                     f"run; jobs: {sorted(tasks)}")
            succ[d].append(k)
    state: dict[str, int] = {}
    order: list[str] = []

    def visit(k, path):
        s = state.get(k)
        if s == 2:
            return
        if s == 1:
            cyc = path[path.index(k):] + [k]
            raise ParameterError(f"job dependencies form a cycle: {' -> '.join(cyc)}")
        state[k] = 1
        for d in tasks[k].deps:
            visit(d, path + [k])
        state[k] = 2
        order.append(k)

    for k in tasks:
        visit(k, [])
    for k in reversed(order):            # dependents before their dependencies
        t = tasks[k]
        t.rank = t.job.cost + max((tasks[s].rank for s in succ[k]), default=0.0)


def _dependents(tasks: Mapping[str, Task], key: str) -> set[str]:
    out, stack = set(), [key]
    while stack:
        k = stack.pop()
        for kk, t in tasks.items():
            if k in t.deps and kk not in out:
                out.add(kk)
                stack.append(kk)
    return out


_DIED = ("a worker process ended abruptly (killed, out of memory, a crash in compiled code; a "
         "script that starts the runner needs `if __name__ == '__main__':`)")


def _stop_workers(ex, wait_s: float = 10.0) -> None:
    """Terminate the pool's workers and wait (up to ``wait_s``, then SIGKILL) until they are
    gone: nothing writes into the chapters' folders after this returns."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    for p in procs:
        try:
            p.terminate()
        except Exception:  # pragma: no cover
            pass
    t_end = time.monotonic() + wait_s
    for p in procs:
        try:
            p.join(max(0.0, t_end - time.monotonic()))
            if p.is_alive():                         # pragma: no cover
                p.kill()
                p.join(1.0)
        except Exception:  # pragma: no cover
            pass
    try:
        ex.shutdown(wait=False, cancel_futures=True)
    except Exception:  # pragma: no cover
        pass


def run_tasks(tasks: Sequence[Task], *, workers: int = 1, display=None,
              on_done: Callable[[Task, Outcome], Iterable[str]] | None = None,
              keep_values: bool = True) -> dict:
    """Run ``tasks`` (module docstring, "Scheduling") on ``workers`` processes (1: in this
    process). ``on_done(task, outcome)`` is called in this process as each task ends and may
    return keys of waiting tasks to skip (a failed chapter's remaining jobs). Returns
    ``{key: Outcome}`` in the order of ``tasks``; with ``keep_values=False`` a task's value is
    dropped as soon as every task depending on it has ended (the parent then never holds a
    finished chapter's runs)."""
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParameterError(f"workers = {workers!r} must be an integer >= 1")
    display = display or QuietDisplay()
    by_key: dict[str, Task] = {}
    for t in tasks:
        if t.key in by_key:
            raise ParameterError(f"two jobs named {t.key!r} in one run; job names must be "
                                 "unique within a chapter")
        by_key[t.key] = t
    _ranks(by_key)
    outcomes: dict[str, Outcome] = {}
    waiting = dict(by_key)
    users = {k: [kk for kk, t in by_key.items() if k in t.deps] for k in by_key}
    display.begin(list(by_key.values()), workers)

    def release(task: Task) -> None:
        for k in (task.key, *task.deps):
            if k in outcomes and users[k] and all(u in outcomes for u in users[k]):
                outcomes[k].value = None

    def finish(task: Task, out: Outcome) -> None:
        outcomes[task.key] = out
        display.job_finished(task, out)
        if not keep_values:
            release(task)
        skip = set(on_done(task, out) or ()) if on_done else set()
        if not out.ok:
            skip |= _dependents(by_key, task.key)
        for k in sorted(skip, key=lambda k: list(by_key).index(k)):
            if k in waiting:
                del waiting[k]
                reason = (f"skipped: {task.key} failed" if k in _dependents(by_key, task.key)
                          else f"skipped: its chapter failed ({task.key})")
                so = Outcome(k, "skipped", summary=reason)
                outcomes[k] = so
                display.job_finished(by_key[k], so)

    def ready() -> list[Task]:
        r = [t for t in waiting.values()
             if all(d in outcomes and outcomes[d].ok for d in t.deps)]
        return sorted(r, key=lambda t: (not t.first, -t.rank))

    def deps_of(t: Task) -> dict:
        return {n: outcomes[d].value for n, d in zip(t.dep_names, t.deps)}

    if workers == 1:
        while waiting:
            r = ready()
            if not r:                  # pragma: no cover - only after a skip of everything
                break
            t = r[0]
            del waiting[t.key]
            out = execute(t.job, t.out_dir, deps_of(t), t.quick, label=t.key,
                          emit=display.message, runs_hz=t.runs_hz, overrides=t.overrides)
            finish(t, out)
        display.end()
        return {k: outcomes[k] for k in by_key if k in outcomes}

    ctx = multiprocessing.get_context(START_METHOD)
    q = ctx.Queue()
    running: dict[cf.Future, Task] = {}

    def new_pool():
        return cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                      initializer=_worker_init, initargs=(q,))

    ex = new_pool()
    handlers = stop_signals_raise().__enter__()         # SIGTERM, SIGHUP: stop the workers too

    def drain() -> None:
        while True:
            try:
                msg = q.get_nowait()
            except (queue_mod.Empty, OSError, EOFError, ValueError):
                return
            display.message(msg)

    try:
        while waiting or running:
            for t in ready():
                if len(running) >= workers:
                    break
                del waiting[t.key]
                fut = ex.submit(execute, t.job, str(t.out_dir), deps_of(t), t.quick, t.key,
                                None, t.runs_hz, t.overrides)
                running[fut] = t
                display.job_submitted(t)
            if not running:            # pragma: no cover - nothing can start
                break
            done, _ = cf.wait(list(running), timeout=1.0 / REDRAW_HZ,
                              return_when=cf.FIRST_COMPLETED)
            drain()
            broken = False
            for fut in done:
                t = running.pop(fut)
                try:
                    out = fut.result()
                except cf.process.BrokenProcessPool as exc:
                    broken = True
                    out = Outcome(t.key, "failed", error=f"{type(exc).__name__}: {exc}\n",
                                  summary=_DIED)
                except Exception as exc:   # e.g. an unpicklable return value
                    out = Outcome(t.key, "failed", error="".join(traceback.format_exception(
                        type(exc), exc, exc.__traceback__)),
                        summary=f"{type(exc).__name__}: {exc}".splitlines()[0])
                finish(t, out)
            if broken:
                for fut, t in list(running.items()):
                    running.pop(fut)
                    finish(t, Outcome(t.key, "failed", summary=_DIED))
                ex.shutdown(wait=False, cancel_futures=True)
                ex = new_pool()
            display.tick()
    except BaseException:
        with _signals_deferred():          # a second Ctrl-C does not cut the stopping short
            _stop_workers(ex)
            display.end()
        raise
    finally:
        handlers.__exit__()
    drain()
    ex.shutdown(wait=True)
    q.close()
    display.end()
    return {k: outcomes[k] for k in by_key if k in outcomes}


def run_serially(jobs: Sequence[Job], report, out_dir: str | Path, *,
                 quick: bool = False, progress: bool = False,
                 runs_hz: float | None = RUNS_HZ) -> dict:
    """Run a chapter's ``jobs`` one after another in this process, then ``report(out_dir,
    results, quick=quick)`` (a callable or a ``"module:function"`` hook,
    :func:`resolve_hook`, resolved before any job runs); returns the report's value.
    ``out_dir`` is written directly
    (``runs/`` and ``figures/`` created). The first failing job raises RuntimeError with its
    traceback."""
    report = resolve_hook(report)
    out_dir = Path(out_dir)
    for sub in ("runs", "figures"):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
    tasks = [Task(j.name, j, "chapter", out_dir, quick, j.deps, j.deps, runs_hz=runs_hz)
             for j in jobs]
    disp = PlainDisplay(sys.stderr) if progress else QuietDisplay()
    outs = run_tasks(tasks, workers=1, display=disp)
    bad = [o for o in outs.values() if not o.ok]
    if bad:
        raise RuntimeError(f"job {bad[0].name!r} {bad[0].status}: {bad[0].summary}\n"
                           f"{bad[0].error}")
    return report(out_dir, {k: o.value for k, o in outs.items()}, quick=quick)


# =============================================================================== display
def _fmt_dur(s: float | None) -> str:
    if s is None or s != s or s == float("inf"):
        return "?"
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f} s"
    m, sec = divmod(int(round(s)), 60)
    if m < 60:
        return f"{m}:{sec:02d}"
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}"


class QuietDisplay:
    """No progress output (``--no-progress``)."""

    def begin(self, tasks, workers):
        pass

    def job_submitted(self, task):
        pass

    def message(self, msg):
        pass

    def job_finished(self, task, outcome):
        pass

    def log(self, text):
        pass

    def tick(self):
        pass

    def end(self):
        pass


class PlainDisplay(QuietDisplay):
    """One line when a job starts and one when it ends (not a terminal)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self._started: set[str] = set()

    def _print(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def message(self, msg):
        if msg and msg[0] == "start" and msg[1] not in self._started:
            self._started.add(msg[1])
            self._print(f"start  {msg[1]}")

    def job_finished(self, task, outcome):
        if outcome.status == "skipped":
            self._print(f"skip   {task.key}  ({outcome.summary})")
            return
        if task.key not in self._started:     # its start message is still on its way
            self.message(("start", task.key))
        tail = "ok" if outcome.ok else f"FAILED  {outcome.summary}"
        self._print(f"end    {task.key}  {outcome.wall_s:.1f} s  {tail}")

    def log(self, text):
        self._print(text)


class LiveDisplay(QuietDisplay):
    """The terminal display: a line per running job and a total line, redrawn in place."""

    def __init__(self, stream=None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()
        self.tasks: dict[str, Task] = {}
        self.workers = 1
        self.running: dict[str, dict] = {}
        self.done: dict[str, Outcome] = {}
        self._lines = 0
        self._last_draw = 0.0
        self._speed: list[tuple] = []          # (wall, cost) of finished jobs
        self._live = True

    def begin(self, tasks, workers):
        self.tasks.update({t.key: t for t in tasks})
        self.workers = workers
        self.t0 = time.perf_counter()

    def job_submitted(self, task):
        self.running.setdefault(task.key, {"t0": time.perf_counter(), "t": None,
                                           "t_end": task.job.t_end, "wall0": None})

    def message(self, msg):
        kind, key = msg[0], msg[1]
        if key in self.done:                  # a late message of a finished job
            return
        st = self.running.setdefault(key, {"t0": time.perf_counter(), "t": None,
                                           "t_end": None, "wall0": None})
        if kind == "start":
            st["t0"] = time.perf_counter()
        elif kind == "progress":
            st["t"], st["t_end"] = msg[2], msg[3]
        self.tick()

    def job_finished(self, task, outcome):
        self.running.pop(task.key, None)
        self.done[task.key] = outcome
        if outcome.ok and task.job.cost > 0:
            self._speed.append((outcome.wall_s, task.job.cost))
        if outcome.status == "skipped":
            self.log(f"  skip   {task.key}  ({outcome.summary})")
        else:
            tail = "ok" if outcome.ok else f"FAILED  {outcome.summary}"
            self.log(f"  end    {task.key}  {outcome.wall_s:.1f} s  {tail}")

    def _clear(self) -> None:
        if self._lines:
            self.stream.write(f"\x1b[{self._lines}F\x1b[J")
            self._lines = 0

    def log(self, text):
        self._clear()
        self.stream.write(text + "\n")
        if self._live:
            self._draw()
        else:
            self.stream.flush()

    def tick(self):
        now = time.perf_counter()
        if self._live and now - self._last_draw >= 1.0 / REDRAW_HZ:
            self._clear()
            self._draw()

    def end(self):
        self._clear()
        self._live = False
        self.stream.flush()

    def _factor(self) -> float:
        """Measured wall seconds per unit of declared cost (finished jobs, else the running
        ones' progress)."""
        if self._speed:
            return sum(w for w, _ in self._speed) / max(1e-9, sum(c for _, c in self._speed))
        fs = []
        for key, st in self.running.items():
            task = self.tasks.get(key)
            if task and st["t"] and st["t_end"] and task.job.cost > 0:
                frac = st["t"] / st["t_end"]
                if frac > 0.02:
                    fs.append((time.perf_counter() - st["t0"]) / frac / task.job.cost)
        return sorted(fs)[len(fs) // 2] if fs else 1.0

    def eta(self) -> float:
        """Estimated wall time left [s]: the larger of the longest running job's rest and
        all remaining work spread over the workers."""
        f = self._factor()
        now = time.perf_counter()
        rest_running = []
        for key, st in self.running.items():
            task = self.tasks.get(key)
            el = now - st["t0"]
            if st["t"] and st["t_end"] and st["t"] / st["t_end"] > 0.02:
                frac = min(1.0, st["t"] / st["t_end"])
                rest_running.append(el * (1.0 - frac) / frac)
            else:
                rest_running.append(max(0.0, (task.job.cost if task else 0.0) * f - el))
        waiting = [t for k, t in self.tasks.items()
                   if k not in self.running and k not in self.done]
        rest_wait = sum(t.job.cost * f for t in waiting)
        chain = max((t.rank * f for t in waiting), default=0.0)
        return max(max(rest_running, default=0.0), chain,
                   (sum(rest_running) + rest_wait) / max(1, self.workers))

    def _draw(self) -> None:
        now = time.perf_counter()
        self._last_draw = now
        width = shutil.get_terminal_size((100, 20)).columns
        lines = []
        for key, st in self.running.items():
            el = now - st["t0"]
            if st["t"] is not None and st["t_end"]:
                pct = 100.0 * st["t"] / st["t_end"]
                speed = st["t"] / el if el > 0 else 0.0
                lines.append(f"  {key:32s} {pct:5.1f} %  t = {st['t']:7.2f} / {st['t_end']:g} s"
                             f"  {speed:6.3f} sim-s/s  ({_fmt_dur(el)})")
            else:
                lines.append(f"  {key:32s}   ...    ({_fmt_dur(el)})")
        n_ok = sum(1 for o in self.done.values() if o.ok)
        n_skip = sum(1 for o in self.done.values() if o.status == "skipped")
        n_bad = len(self.done) - n_ok - n_skip
        n_wait = len(self.tasks) - len(self.done) - len(self.running)
        lines.append(f"jobs: {n_ok} done, {n_bad} failed, {len(self.running)} running, "
                     f"{n_wait} waiting" + (f", {n_skip} skipped" if n_skip else "")
                     + f"  |  elapsed {_fmt_dur(now - self.t0)}, about "
                     f"{_fmt_dur(self.eta())} left")
        text = "".join(line[:width - 1] + "\n" for line in lines)
        self.stream.write(text)
        self.stream.flush()
        self._lines = len(lines)


def make_display(enabled: bool = True, stream=None):
    """:class:`LiveDisplay` on a terminal, :class:`PlainDisplay` otherwise,
    :class:`QuietDisplay` when ``enabled`` is False."""
    stream = stream if stream is not None else sys.stderr
    if not enabled:
        return QuietDisplay()
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty() and os.environ.get("TERM", "") != "dumb":
        return LiveDisplay(stream)
    return PlainDisplay(stream)


# =============================================================================== output safety
class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal: Ctrl-C (SIGINT), SIGTERM or SIGHUP (module docstring,
    "Interrupts"). ``signum`` is the signal's number; ``kept`` lists, after :func:`reproduce`
    set the interrupted chapters aside, ``(chapter id, folder kept, jobs finished, jobs)``."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal_name(signum))
        self.signum = int(signum)
        self.kept: list[tuple[str, Path, int, int]] = []


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15 (the name of a signal number)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def signal_of(exc: BaseException) -> int:
    """The signal number behind a KeyboardInterrupt (SIGINT for a plain Ctrl-C)."""
    return getattr(exc, "signum", signal.SIGINT)


#: the signals a run handles like Ctrl-C (the CLI installs handlers for them; so does
#: :func:`run_tasks` with workers, to stop them)
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


class stop_signals_raise:
    """Within the block (main thread only), SIGTERM and SIGHUP raise :class:`Interrupted`
    like Ctrl-C raises KeyboardInterrupt; the previous handlers are restored on exit."""

    def __enter__(self):
        self.saved = []
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                try:
                    self.saved.append((s, signal.signal(s, _raise_interrupted)))
                except (ValueError, OSError):  # pragma: no cover
                    pass
        return self

    def __exit__(self, *exc) -> None:
        for s, h in reversed(self.saved):
            signal.signal(s, h)


class _signals_deferred:
    """Within the block the stop signals (SIGINT, SIGTERM, SIGHUP) are blocked: a rename
    pair or the setting aside of a partial folder is never cut in half; a signal that arrives
    meanwhile takes effect when the block ends."""

    def __enter__(self):
        self.old = None
        if (hasattr(signal, "pthread_sigmask")
                and threading.current_thread() is threading.main_thread()):
            self.old = signal.pthread_sigmask(signal.SIG_BLOCK,
                                              {signal.SIGINT, *STOP_SIGNALS})
        return self

    def __exit__(self, *exc) -> None:
        if self.old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.old)


LOCK_NAME = ".hydrobs.lock"
_HELD_LOCKS: dict[str, list] = {}          # real path of an --out: [fd, depth]


class output_lock:
    """Hold ``<out_root>/.hydrobs.lock`` (``fcntl.flock(LOCK_EX | LOCK_NB)``, the file holding
    this pid) for the block: a second writer into the same folder gets a ParameterError
    naming the holder's pid. Re-entrant within a process (the CLI holds it around
    :func:`reproduce`, which takes it again). The file is removed on release; a process that
    dies (even by SIGKILL) loses the lock with it, the file it leaves is reused. Without
    :mod:`fcntl` (not POSIX) the block runs unlocked."""

    def __init__(self, out_root: str | Path) -> None:
        self.out_root = Path(out_root)
        self.key = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:                                 # pragma: no cover - Windows
            return self
        self.out_root.mkdir(parents=True, exist_ok=True)
        self.key = os.path.realpath(self.out_root)
        held = _HELD_LOCKS.get(self.key)
        if held is not None:
            held[1] += 1
            return self
        path = self.out_root / LOCK_NAME
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
        for _ in range(20):
            fd = os.open(path, flags, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except (BlockingIOError, PermissionError):
                try:
                    other = os.read(fd, 32).decode("ascii", "replace").strip() or "unknown"
                finally:
                    os.close(fd)
                self.key = None
                raise ParameterError(
                    f"{self.out_root} is being written by another hydrobs run (pid {other}, "
                    f"lock {path}); wait for it to end (or stop it), or choose another "
                    "--out") from None
            try:                 # the file may have been removed by its releasing holder
                same = os.fstat(fd).st_ino == os.lstat(path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        else:                                                # pragma: no cover
            raise ParameterError(f"could not take the lock {path}; retry")
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        _HELD_LOCKS[self.key] = [fd, 1]
        return self

    def __exit__(self, *exc) -> None:
        if self.key is None:
            return
        held = _HELD_LOCKS[self.key]
        held[1] -= 1
        if held[1] > 0:
            return
        del _HELD_LOCKS[self.key]
        with _signals_deferred():
            try:
                os.unlink(self.out_root / LOCK_NAME)        # while still holding it
            except OSError:
                pass
            os.close(held[0])                               # releases the flock


def _what(p: Path) -> str | None:
    """What stands at ``p`` that hydrobs may not write through (None: nothing, or a folder
    it can write)."""
    if p.is_symlink():
        return "a symbolic link (hydrobs does not follow links under --out)"
    if not p.exists():
        return None
    if not p.is_dir():
        return "a regular file" if p.is_file() else "not a folder"
    if not os.access(p, os.W_OK | os.X_OK):
        return "a folder this user cannot write"
    return None


def check_output(out_root: str | Path, chapter_ids: Iterable[str]) -> None:
    """ParameterError, before anything is written, when a path hydrobs writes under
    ``out_root`` (module docstring, "Outputs") cannot be written safely: ``out_root`` itself
    (or its nearest existing parent) a regular file or a folder this user cannot write;
    ``<id>``, ``<id>/runs``, ``<id>/figures``, ``<id>.failed``, ``<id>.interrupted`` or the
    lock file a symbolic link, a regular file where a folder goes, or a folder this user
    cannot write. ``out_root`` itself may be a link to a folder (the user typed it)."""
    root = Path(out_root)
    probe = root
    while not probe.exists() and not probe.is_symlink() and probe.parent != probe:
        probe = probe.parent
    if probe.is_symlink() and not probe.exists():
        raise ParameterError(f"--out {str(out_root)!r}: {probe} is a broken symbolic link; "
                             "fix the link or choose another --out")
    if probe.exists() and not probe.is_dir():
        raise ParameterError(f"--out {str(out_root)!r}: {probe} is a regular file, not a "
                             "folder; choose another --out (or move the file away)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ParameterError(f"--out {str(out_root)!r}: {probe} is a folder this user cannot "
                             "write; choose another --out or fix its permissions")
    lock = root / LOCK_NAME
    if lock.is_symlink() or (lock.exists() and not lock.is_file()):
        raise ParameterError(f"{lock} is {_what(lock) or 'not a regular file'}; remove it "
                             "(hydrobs recreates its lock file) or choose another --out")
    for cid in chapter_ids:
        final = root / cid
        paths = [final, final / "runs", final / "figures", root / f"{cid}.failed",
                 root / f"{cid}.interrupted"]
        for p in paths:
            what = _what(p)
            if what is not None:
                fix = ("fix its permissions" if "cannot write" in what else
                       "remove or rename it")
                raise ParameterError(f"{p} is {what}; hydrobs writes chapter {cid!r} there: "
                                     f"{fix}, or choose another --out")


def check_rerun(out_root: str | Path, chapter_ids: Iterable[str], *, quick: bool,
                overrides: tuple = (), force: bool = False,
                jobs: Mapping[str, Iterable[str]] | None = None) -> None:
    """The rerun policy (module docstring, "Reruns"): ParameterError when an existing
    ``<out_root>/<id>`` was not written by hydrobs (no ``manifest.json``) or by a run
    another one would not simply redo (other quick flag, hydrobs version or overrides, or
    results of jobs this run does not make, e.g. a robustness study: ``jobs`` gives this run's
    job names per chapter), unless ``force``."""
    if force:
        return
    from . import __version__
    problems = []
    want_ov = _ov_json(overrides)
    for cid in chapter_ids:
        final = Path(out_root) / cid
        if not final.exists():
            continue
        try:
            doc = json.loads((final / "manifest.json").read_text(encoding="utf-8"))
            if not isinstance(doc, dict):
                raise ValueError("not an object")
        except (OSError, ValueError):
            problems.append(f"{final} holds no readable manifest.json (not written by "
                            "`hydrobs reproduce`)")
            continue
        diff = []
        if bool(doc.get("quick")) != bool(quick):
            diff.append("holds a --quick run, this is a full run" if doc.get("quick") else
                        "holds a full run, this is a --quick run")
        if doc.get("hydrobs") != __version__:
            diff.append(f"holds a run of hydrobs {doc.get('hydrobs')}, this is hydrobs "
                        f"{__version__}")
        if _ov_json(doc.get("overrides") or ()) != want_ov:
            diff.append(f"holds a run with overrides {_ov_text(doc.get('overrides') or ())}, "
                        f"this one has {_ov_text(overrides)}")
        if jobs is not None and cid in jobs and isinstance(doc.get("jobs"), dict):
            lost = sorted(set(doc["jobs"]) - set(jobs[cid]) - {REPORT_JOB})
            if lost:
                more = f" and {len(lost) - 3} more" if len(lost) > 3 else ""
                diff.append(f"holds results of jobs this run does not make ({', '.join(lost[:3])}"
                            f"{more})")
        if diff:
            problems.append(f"{final} " + " and ".join(diff))
    if problems:
        raise ParameterError("; ".join(problems) + ": pass --force to replace it whole, or "
                             "choose another --out")


def _ov_json(overrides) -> str:
    from .sim.result import jsonable
    return json.dumps([[m, a, jsonable(v)] for m, a, v in overrides], sort_keys=True)


def _ov_text(overrides) -> str:
    items = [f"{m}.{a}={v!r}" for m, a, v in overrides]
    return "(" + ", ".join(items) + ")" if items else "(none)"


_TMP_RE = re.compile(r"\..+\.[0-9a-f]{16}\.tmp")


def _is_tmp(name: str) -> bool:
    """A temporary file of :func:`hydrobs.sim.result.atomic_write` (``.<name>.<hex>.tmp``)."""
    return bool(_TMP_RE.fullmatch(name))


def _remove_tmp_files(root: Path) -> list[Path]:
    """Remove the temporary files of atomic writes under ``root`` (links not followed);
    return them."""
    gone = []
    if root.is_symlink() or not root.is_dir():
        return gone
    for dirpath, _dirs, names in os.walk(root):
        for n in names:
            if _is_tmp(n):
                p = Path(dirpath) / n
                try:
                    p.unlink()
                    gone.append(p)
                except OSError:
                    pass
    return gone


def _sha256(p: Path) -> str:
    import hashlib
    h = hashlib.sha256()
    with open(p, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def source_commit() -> str | None:
    """The git commit (40 hex digits) of the source checkout this package is imported from,
    read from ``.git`` without running git; None when it is not in a checkout (an installed
    package) or anything is unusual."""
    try:
        pkg = Path(__file__).resolve().parent
        for root in [pkg, *pkg.parents][:6]:
            if "site-packages" in root.parts or "dist-packages" in root.parts:
                return None
            dot = root / ".git"
            if dot.is_file():                   # a worktree: "gitdir: <path>"
                text = dot.read_text(encoding="utf-8").strip()
                if not text.startswith("gitdir:"):
                    return None
                gd = Path(text.split(":", 1)[1].strip())
                gd = gd if gd.is_absolute() else root / gd
            elif dot.is_dir():
                gd = dot
            else:
                continue
            head = (gd / "HEAD").read_text(encoding="utf-8").strip()
            if not head.startswith("ref:"):
                return head if re.fullmatch(r"[0-9a-f]{40}", head) else None
            ref = head.split(":", 1)[1].strip()
            common = gd
            if (gd / "commondir").is_file():
                common = (gd / (gd / "commondir").read_text(encoding="utf-8").strip())
            for base in (gd, common):
                f = base / ref
                if f.is_file():
                    sha = f.read_text(encoding="utf-8").strip()
                    return sha if re.fullmatch(r"[0-9a-f]{40}", sha) else None
            packed = common / "packed-refs"
            if packed.is_file():
                for line in packed.read_text(encoding="utf-8").splitlines():
                    parts = line.split()
                    if len(parts) == 2 and parts[1] == ref and re.fullmatch(r"[0-9a-f]{40}",
                                                                            parts[0]):
                        return parts[0]
            return None
    except Exception:
        return None
    return None


# =============================================================================== chapters
def _files(root: Path) -> dict[str, dict]:
    """``{relative path: {"size": bytes, "sha256": hex}}`` of the files under ``root``
    (temporary files of atomic writes and links excluded, links not followed)."""
    out = {}
    for dirpath, dirs, names in os.walk(root):
        dirs.sort()
        for n in sorted(names):
            p = Path(dirpath) / n
            if _is_tmp(n) or p.is_symlink() or not p.is_file():
                continue
            out[str(p.relative_to(root))] = {"size": p.stat().st_size, "sha256": _sha256(p)}
    return dict(sorted(out.items()))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:                    # exists, owned by someone else
        return True
    return True


def clean_stale(out_root: Path, chapter_id: str) -> None:
    """Remove what a killed run of the chapter left (module docstring, "Outputs"):
    ``.<id>.partial-<pid>`` / ``.<id>.old-<pid>`` folders of processes that no longer exist,
    and the temporary files of atomic writes (``.<name>.<hex>.tmp``) under ``<id>``,
    ``<id>.failed`` and ``<id>.interrupted`` (the caller holds the output lock: no writer is
    alive there)."""
    out_root = Path(out_root)
    for p in list(out_root.glob(f".{chapter_id}.partial-*")) + list(
            out_root.glob(f".{chapter_id}.old-*")):
        try:
            pid = int(p.name.rsplit("-", 1)[1])
        except ValueError:
            continue
        if pid == os.getpid() or not _pid_alive(pid):
            if p.is_symlink():
                p.unlink()
            else:
                shutil.rmtree(p, ignore_errors=True)
    for name in (chapter_id, f"{chapter_id}.failed", f"{chapter_id}.interrupted"):
        _remove_tmp_files(out_root / name)


def _remove_tree(p: Path) -> None:
    if p.is_symlink() or p.is_file():
        p.unlink()
    elif p.exists():
        shutil.rmtree(p)


def _swap_in(tmp: Path, final: Path) -> None:
    """Move ``tmp`` to ``final``; an existing ``final`` is renamed aside first, then removed
    (signals deferred over the two renames: ``final`` is never missing)."""
    old = None
    with _signals_deferred():
        if final.exists() or final.is_symlink():
            old = final.with_name(f".{final.name}.old-{os.getpid()}")
            if old.exists():
                shutil.rmtree(old)
            os.rename(final, old)
        os.rename(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _timing(o: Outcome) -> dict:
    return {"status": o.status, "wall_s": round(o.wall_s, 3), "cpu_s": round(o.cpu_s, 3),
            "peak_rss_mb": None if o.peak_rss_mb is None else round(o.peak_rss_mb, 1),
            "pid": o.pid}


def _write_manifest(d: Path, chapter, quick: bool, outcomes: Mapping[str, Outcome],
                    workers: int, wall: float, overrides: tuple = (),
                    run: Mapping[str, Any] | None = None) -> None:
    """``d/manifest.json`` (module docstring, "Outputs"), written atomically and last.
    ``run``: ``{"command", "options", "started", "commit"}`` of the :func:`reproduce`
    call."""
    from . import __version__
    from .sim.result import atomic_write_text, jsonable
    run = dict(run or {})
    _remove_tmp_files(d)
    doc = {"chapter": chapter.id, "title": chapter.title, "quick": bool(quick),
           "hydrobs": __version__, "commit": run.get("commit"),
           "command": run.get("command"), "options": jsonable(run.get("options")),
           "started": run.get("started"),
           "workers": workers, "start_method": START_METHOD,
           "overrides": [[m, a, jsonable(v)] for m, a, v in overrides],
           "finished_after_s": round(wall, 3),
           "jobs": {k.split(":", 1)[-1]: _timing(o) for k, o in outcomes.items()},
           "files": _files(d)}
    text = json.dumps(doc, indent=2) + "\n"
    atomic_write_text(d / "manifest.json", text)


def previous_costs(out_root: Path, chapter_id: str, quick: bool) -> dict[str, float]:
    """Measured wall times [s] of the jobs of the last run of this chapter in the same mode
    (``manifest.json``), used as better cost estimates."""
    p = Path(out_root) / chapter_id / "manifest.json"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict) or bool(doc.get("quick")) != bool(quick):
        return {}
    try:
        return {k: float(v["wall_s"]) for k, v in doc.get("jobs", {}).items()
                if isinstance(v, dict) and v.get("status") == "ok" and "wall_s" in v}
    except (AttributeError, TypeError, ValueError):
        return {}


def resolve_hook(hook, what: str = "report") -> Callable[..., Any]:
    """A chapter's hook as a callable: a callable as it is, or a ``"module:function"`` string
    (``"hydrobs.report.chapters.ch3:report"``) imported here, at run time, so that a scenario
    module names its report without importing it (``docs/ARCHITECTURE.md``, "Layers").
    ParameterError naming the hook when the string is malformed, the module does not import or
    the function is missing or not callable."""
    if callable(hook):
        return hook
    if not isinstance(hook, str) or hook.count(":") != 1 or not all(hook.split(":")):
        raise ParameterError(f"{what} hook {hook!r} must be a callable or a 'module:function' "
                             "string such as 'hydrobs.report.chapters.ch3:report'")
    modname, attr = hook.split(":")
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise ParameterError(f"{what} hook {hook!r}: module {modname!r} does not import "
                             f"({type(exc).__name__}: {exc}); fix the module path") from exc
    fn = mod
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            break
    if fn is None or not callable(fn):
        raise ParameterError(f"{what} hook {hook!r}: {modname} has no callable {attr!r}; "
                             "fix the function name")
    return fn


def _report_job(ctx: JobContext, report, names: tuple) -> dict:
    """The chapter's report as a job: ``report(out_dir, {job: value}, quick=...)``; ``report``
    a callable or a ``"module:function"`` hook (:func:`resolve_hook`)."""
    results = {n: ctx.deps[n] for n in names}
    resolve_hook(report)(ctx.out_dir, results, quick=ctx.quick)
    if not (ctx.out_dir / "metrics.json").is_file():
        raise RuntimeError(f"the report finished without writing "
                           f"{ctx.out_dir / 'metrics.json'}")
    return {"metrics": str(ctx.out_dir / "metrics.json")}


REPORT_JOB = "report"
#: estimated wall time of a chapter's report (tables and figures) [s]
REPORT_COST_S = 15.0


def _utc_now() -> str:
    import datetime
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def reproduce(chapters: Sequence, out_root: str | Path, *, quick: bool = False,
              workers: int = 1, display=None, runs_hz: float | None = RUNS_HZ,
              overrides: Mapping[str, Mapping[str, Any]] | None = None,
              force: bool = False, command: Sequence[str] | None = None,
              ) -> list[tuple[str, str, float, str]]:
    """Run the jobs of every chapter (``Chapter.jobs`` / ``Chapter.report``) together on
    ``workers`` processes, each chapter into ``out_root/<id>`` (module docstring, "Outputs").
    ``overrides``: ``{module: {attribute: value}}`` set in every job (module docstring,
    "Overrides"). Before any job starts: the output checks (:func:`check_output`), the lock
    ``out_root/.hydrobs.lock`` (held for the whole call) and the rerun policy
    (:func:`check_rerun`; ``force=True`` replaces any existing chapter folder whole), each a
    ParameterError. ``command``: the command line recorded in the manifests (the CLI's; None
    from a library call). Returns one summary row per chapter: ``(id, "ok" | "FAILED", wall
    [s], info)``. A signal (Ctrl-C; SIGTERM, SIGHUP where handled) sets the unfinished
    chapters aside as ``<id>.interrupted`` and raises on (module docstring, "Interrupts")."""
    from ._optional import require
    display = display or QuietDisplay()
    ov = _check_overrides(overrides)
    out_root = Path(out_root)
    chapters = list(chapters)
    check_output(out_root, [ch.id for ch in chapters])
    # the reports draw figures: a missing [plots] extra fails here, before any simulation
    require("matplotlib", "plots", "hydrobs reproduce (the chapters' figures)")
    run_info = {"command": None if command is None else [str(a) for a in command],
                "options": {"quick": bool(quick), "workers": workers, "runs_hz": runs_hz,
                            "overrides": {m: dict(a) for m, a in dict(overrides or {}).items()},
                            "force": bool(force)},
                "started": _utc_now(), "commit": source_commit()}
    with output_lock(out_root), stop_signals_raise():
        return _reproduce_locked(chapters, out_root, quick, workers, display, runs_hz, ov,
                                 force, run_info)


def _reproduce_locked(chapters, out_root, quick, workers, display, runs_hz, ov, force,
                      run_info):
    tasks: list[Task] = []
    chap: dict[str, dict] = {}
    t_start = time.perf_counter()
    early: dict[str, tuple] = {}
    listed = []
    for ch in chapters:
        try:
            jobs = list(ch.jobs(quick))
            for j in jobs:
                if not isinstance(j, Job):
                    raise ParameterError(f"chapter {ch.id!r}: jobs() must return Job objects, "
                                         f"got {type(j).__name__}")
        except Exception as exc:
            early[ch.id] = (ch.id, "FAILED", 0.0, f"jobs(): {type(exc).__name__}: {exc}")
            display.log(f"==> {ch.id}: cannot list its jobs\n{traceback.format_exc().rstrip()}")
            continue
        names = [j.name for j in jobs]
        if REPORT_JOB in names:
            raise ParameterError(f"chapter {ch.id!r}: a job may not be named {REPORT_JOB!r}")
        listed.append((ch, jobs, names))
    for ch, _, _ in listed:
        clean_stale(out_root, ch.id)
    check_rerun(out_root, [ch.id for ch, _, _ in listed], quick=quick, overrides=ov,
                force=force, jobs={ch.id: names for ch, _, names in listed})
    summary: dict[str, tuple] = {}
    try:
        for ch, jobs, names in listed:
            tmp = out_root / f".{ch.id}.partial-{os.getpid()}"
            chap[ch.id] = {"chapter": ch, "tmp": tmp, "keys": [], "failed": None,
                           "t0": None, "t1": None, "outcomes": {}}
            for sub in ("runs", "figures"):
                (tmp / sub).mkdir(parents=True)
            known = previous_costs(out_root, ch.id, quick)
            keys = []
            for j in jobs:
                if j.name in known:
                    j = Job(j.name, j.fn, j.args, j.kwargs, j.deps, known[j.name], j.t_end)
                key = f"{ch.id}:{j.name}"
                tasks.append(Task(key, j, ch.id, tmp, quick,
                                  tuple(f"{ch.id}:{d}" for d in j.deps), j.deps,
                                  runs_hz=runs_hz, overrides=ov))
                keys.append(key)
            rj = Job(REPORT_JOB, _report_job, (ch.report, tuple(names)), deps=tuple(names),
                     cost=known.get(REPORT_JOB, REPORT_COST_S))
            rkey = f"{ch.id}:{REPORT_JOB}"
            tasks.append(Task(rkey, rj, ch.id, tmp, quick, tuple(keys), tuple(names),
                              first=True, runs_hz=runs_hz, overrides=ov))
            chap[ch.id]["keys"] = keys + [rkey]

        def on_done(task: Task, out: Outcome):
            c = chap[task.group]
            c["outcomes"][task.key] = out
            skip = []
            if not out.ok and c["failed"] is None:
                c["failed"] = out               # the chapter fails: start none of its other jobs
                skip = [k for k in c["keys"] if k not in c["outcomes"]]
            if task.key == f"{task.group}:{REPORT_JOB}" and out.ok:
                _finish_ok(c, out_root, quick, workers, t_start, ov, run_info)
                summary[task.group] = (task.group, "ok", time.perf_counter() - t_start,
                                       str(out_root / task.group))
            return skip

        outs = run_tasks(tasks, workers=workers, display=display, on_done=on_done,
                         keep_values=False)
        rows = list(early.values())
        for cid, c in chap.items():
            if cid in summary:
                rows.append(summary[cid])
                continue
            bad = c["failed"] or next((o for k, o in outs.items()
                                       if k in c["keys"] and not o.ok), None)
            dest = _finish_failed(c, out_root, outs)
            c["done"] = True
            info = bad.summary if bad is not None else "not run"
            if bad is not None and bad.error:
                display.log(f"==> {cid}: job {bad.name} failed\n{bad.error.rstrip()}")
            rows.append((cid, "FAILED", time.perf_counter() - t_start,
                         f"{bad.name if bad else ''}: {info} (partial output: {dest})"))
        return rows
    except KeyboardInterrupt as exc:
        with _signals_deferred():
            display.end()
            stop = exc if isinstance(exc, Interrupted) else Interrupted(signal.SIGINT)
            for cid, c in chap.items():
                _remove_tree(out_root / f".{cid}.old-{os.getpid()}")
                if cid in summary or c.get("done"):
                    continue
                dest = _finish_interrupted(c, out_root, stop.signum)
                if dest is not None:
                    n_ok = sum(1 for o in c["outcomes"].values() if o.ok)
                    stop.kept.append((cid, dest, n_ok, len(c["keys"])))
        if stop is exc:
            raise
        raise stop from None
    except BaseException:
        # an error of the runner itself (an I/O error while finishing a chapter, ...): the
        # unfinished chapters' partial folders are set aside as <id>.failed, as far as the
        # error lets us
        text = traceback.format_exc()
        with _signals_deferred():
            for cid, c in chap.items():
                try:
                    _remove_tree(out_root / f".{cid}.old-{os.getpid()}")
                    if cid not in summary and not c.get("done") and c["tmp"].exists():
                        _set_aside(c["tmp"], out_root / f"{cid}.failed",
                                   f"the runner stopped with an error:\n{text}", out_root, cid)
                except Exception:
                    pass
        raise


def _finish_ok(c: dict, out_root: Path, quick: bool, workers: int, t_start: float,
               overrides: tuple = (), run_info: Mapping[str, Any] | None = None) -> None:
    ch = c["chapter"]
    _write_manifest(c["tmp"], ch, quick, {k: c["outcomes"][k] for k in c["keys"]},
                    workers, time.perf_counter() - t_start, overrides, run_info)
    _swap_in(c["tmp"], out_root / ch.id)
    c["done"] = True
    for name in (f"{ch.id}.failed", f"{ch.id}.interrupted"):     # of earlier runs
        _remove_tree(out_root / name)


def _set_aside(tmp: Path, dest: Path, text: str, out_root: Path, cid: str) -> None:
    """Write ``errors.txt`` into the partial folder ``tmp`` and move it to ``dest`` (the
    chapter's other set-aside folder of an earlier run is removed)."""
    _remove_tmp_files(tmp)
    (tmp / "errors.txt").write_text(text, encoding="utf-8")
    with _signals_deferred():
        for name in (f"{cid}.failed", f"{cid}.interrupted"):
            _remove_tree(out_root / name)
        os.rename(tmp, dest)


def _finish_failed(c: dict, out_root: Path, outs: Mapping[str, Outcome]) -> Path:
    ch = c["chapter"]
    dest = out_root / f"{ch.id}.failed"
    tmp = c["tmp"]
    if not tmp.exists():
        return dest
    lines = []
    for k in c["keys"]:
        o = outs.get(k)
        if o is None:
            lines.append(f"{k}: not run")
        elif not o.ok:
            lines.append(f"{k}: {o.status}: {o.summary}\n{o.error}")
    _set_aside(tmp, dest, "\n".join(lines) + "\n", out_root, ch.id)
    return dest


def _finish_interrupted(c: dict, out_root: Path, signum: int) -> Path | None:
    """Set the partial folder of a chapter stopped by a signal aside as
    ``<id>.interrupted`` with ``errors.txt`` (the signal, the jobs finished and not)."""
    ch = c["chapter"]
    tmp = c["tmp"]
    if not tmp.exists():
        return None
    dest = out_root / f"{ch.id}.interrupted"
    done = [k.split(":", 1)[1] for k in c["keys"] if c["outcomes"].get(k, Outcome(k, "")).ok]
    rest = [k.split(":", 1)[1] for k in c["keys"] if k.split(":", 1)[1] not in done]
    text = (f"interrupted by {signal_name(signum)} at {_utc_now()}; finished jobs: "
            f"{', '.join(done) or 'none'}; not finished: {', '.join(rest) or 'none'}\n"
            f"the previous {out_root / ch.id} (if any) is unchanged\n")
    _set_aside(tmp, dest, text, out_root, ch.id)
    return dest
