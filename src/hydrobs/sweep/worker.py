"""One run of a sweep, as a worker executes it: :func:`execute` (task dict -> record dict).

The same function runs in every executor (in the driver, in a process of the pool, on a Dask
worker): it builds the run with the task's builder, simulates, computes the metrics and
returns a plain record; it never writes to the store (the driver does). A run that raises is
a record with status "failed" (its exception type, one-line message and traceback), a run
whose state diverges is status "diverged" with the simulated time of the first bad value (its
metrics are those of the partial result, windows it did not reach left out); a
:class:`~hydrobs.errors.SimulationError` raised by a part inside the loop is "failed" ("diverged"
when it is a non-finite value: a controller's own state turned NaN and a law refused it), with
its time and partial result; a non-finite start value refused by ``simulate``'s checks before
the run is "failed" at t = 0. Only a KeyboardInterrupt (Ctrl-C in a serial sweep) propagates.

Record keys: ``id`` (run hash), ``status`` ("ok", "diverged", "failed"), ``message``,
``error_type``, ``traceback``, ``t_sim_s`` (simulated time reached [s]), ``t_end_s``,
``wall_s`` (whole task [s]), ``cpu_s`` (CPU time of the worker process over the task [s]),
``build_s``, ``sim_s``, ``metrics_s``, ``metrics`` (flat dict),
``metric_errors``, ``resolved`` (derived parameter values used), ``worker`` ("host:pid"),
``hydrobs_version``, ``git_commit``, ``result`` (the SimResult decimated by
:func:`hydrobs.runner.decimate`, its ``every`` the task's factor, when the task asks to keep
it, else None).
"""

from __future__ import annotations

import functools
import os
import socket
import subprocess
import time
import traceback
from pathlib import Path

__all__ = ["execute", "git_commit", "failed_record"]


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the hydrobs sources of this process (``<sha>`` or ``<sha>-dirty``), or
    None when they are not in a git checkout."""
    src = Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10)
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain",
                                "--untracked-files=no", "--", "."], capture_output=True,
                               text=True, timeout=10)
        return sha.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _identity() -> dict:
    from .. import __version__
    return {"worker": f"{socket.gethostname()}:{os.getpid()}", "hydrobs_version": __version__,
            "git_commit": git_commit()}


def failed_record(task: dict, message: str, error_type: str = "WorkerLost",
                  wall_s: float = 0.0) -> dict:
    """The record of a task that produced no result of its own (its worker was lost)."""
    return {"id": task["id"], "status": "failed", "message": message, "error_type": error_type,
            "traceback": "", "t_sim_s": None, "t_end_s": None, "wall_s": wall_s,
            "build_s": None, "sim_s": None, "metrics_s": None, "metrics": {},
            "metric_errors": {}, "resolved": {}, "result": None, "worker": None,
            "hydrobs_version": None, "git_commit": None}


def execute(task: dict) -> dict:
    """Run one task (module docstring). ``task`` keys: ``id``, ``builder`` (reference),
    ``params`` (full), ``seed``, ``metrics`` (references), ``context`` (or None), ``keep``
    ("none", "failed": runs not ok, "all") and ``decimate`` (keep every n-th sample)."""
    from ..errors import NonFiniteError, SimulationDivergedError, SimulationError
    from .builders import resolve_builder
    from .metrics import compute_metrics

    w0, c0 = time.perf_counter(), time.process_time()
    rec = {"id": task["id"], "status": "ok", "message": "", "error_type": None,
           "traceback": "", "t_sim_s": None, "t_end_s": None, "build_s": None, "sim_s": None,
           "metrics_s": None, "metrics": {}, "metric_errors": {}, "resolved": {},
           "result": None, **_identity()}
    res = None
    try:
        b = resolve_builder(task["builder"])
        setup = b.make(dict(task["params"]), int(task["seed"]), task.get("context"))
        rec["resolved"] = dict(setup.resolved or {})
        opts = dict(setup.options)
        rec["t_end_s"] = float(opts["t_end"])
        w1 = time.perf_counter()
        rec["build_s"] = w1 - w0
        from ..sim import simulate
        try:
            res = simulate(setup.plant, setup.controller, x0=setup.x0, **opts)
        except SimulationDivergedError as err:
            res = err.partial_result
            rec["status"] = "diverged"
            rec["message"] = str(err).splitlines()[0]
            rec["error_type"] = type(err).__name__
            rec["t_sim_s"] = float(err.time)
        except SimulationError as err:        # a part's own code raised inside the loop
            res = err.partial_result
            # a NaN in a controller's or a user signal's state is the loop diverging
            rec["status"] = "diverged" if isinstance(err, NonFiniteError) else "failed"
            rec["message"] = str(err).splitlines()[0]
            rec["error_type"] = type(err).__name__
            rec["t_sim_s"] = float(err.time)
        except NonFiniteError as err:         # refused by simulate's checks before the run
            rec["status"] = "failed"
            rec["message"] = (f"refused before the run: {err}").splitlines()[0]
            rec["error_type"] = type(err).__name__
            rec["t_sim_s"] = 0.0
        w2 = time.perf_counter()
        rec["sim_s"] = w2 - w1
        if res is not None and setup.finalize is not None:
            res = setup.finalize(res)
        if res is not None:
            if rec["t_sim_s"] is None:
                rec["t_sim_s"] = float(res.t_final)
            vals, errs = compute_metrics(res, task["metrics"])
            rec["metrics"], rec["metric_errors"] = vals, errs
            if errs and rec["status"] == "ok":
                rec["status"] = "failed"
                ref, msg = next(iter(errs.items()))
                rec["message"] = f"metric {ref!r} raised {msg}"
                rec["error_type"] = "MetricError"
        rec["metrics_s"] = time.perf_counter() - w2
    except Exception as exc:                 # a failing run is a row, not a crashed sweep
        rec["status"] = "failed"
        rec["error_type"] = type(exc).__name__
        rec["message"] = (f"{type(exc).__name__}: {exc}".splitlines() or [""])[0]
        rec["traceback"] = traceback.format_exc()[-4000:]
    keep = task.get("keep", "none")
    if res is not None and (keep == "all" or (keep == "failed" and rec["status"] != "ok")):
        from ..runner import decimate
        rec["result"] = decimate(res, int(task.get("decimate", 1)))
    rec["wall_s"] = time.perf_counter() - w0
    rec["cpu_s"] = time.process_time() - c0
    return rec
