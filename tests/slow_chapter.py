"""A toy job chapter for tests/test_output_safety.py: job ``fast`` saves a run; job ``slow``
(after it) saves one run, then, when the environment variable :data:`SLOW_ENV` is set, writes
``runs/slow.npz`` slowly (a few bytes, then a long sleep inside the atomic write, so its
hidden ``.tmp`` file is on disk while the test sends a signal); the report writes
``metrics.json`` and ``tables.md``. ``reproduce_child.py`` runs the CLI with it registered."""

from __future__ import annotations

import os
import time

from hydrobs.report import tables
from hydrobs.runner import Job
from hydrobs.scenarios.registry import Chapter
from hydrobs.sim import metrics, simulate
from hydrobs.sim.result import atomic_write
from toy_loop import PD, Osc

#: set (to anything) to make the job ``slow`` hang in the middle of writing ``runs/slow.npz``
SLOW_ENV = "HYDROBS_TEST_SLOW"
#: proportional gain of the runs (a module constant an override can replace)
KP = 20.0
#: how long the slow write sleeps [s] (the test stops it long before)
SLEEP_S = 120.0


def _simulate(ctx):
    res = simulate(Osc(), PD(KP), t_end=0.2, x0=[0.0, 0.0], name=ctx.name)
    return res, {"stats": metrics.error_metrics(res.t, 1.0 - res.x[:, 0], unit="rad")}


def fast_job(ctx):
    res, value = _simulate(ctx)
    ctx.save_run(res, "fast.npz")
    return value


def slow_job(ctx):
    res, value = _simulate(ctx)
    ctx.save_run(res, "slow_first.npz")
    if os.environ.get(SLOW_ENV):
        def write(f):
            f.write(b"the first bytes of a run")
            f.flush()
            t_end = time.monotonic() + SLEEP_S
            while time.monotonic() < t_end:
                time.sleep(0.05)
        atomic_write(ctx.out_dir / "runs" / "slow.npz", write)
    ctx.save_run(res, "slow.npz")
    return value


def jobs(quick):
    return [Job("fast", fast_job, cost=2.0), Job("slow", slow_job, deps=("fast",), cost=1.0)]


def report(out_dir, results, *, quick):
    cases = {"step": {"controllers": {k: {"joint1": {"all": v["stats"]}}
                                      for k, v in results.items()}}}
    tables.write_tables_md(out_dir / "tables.md", "chslow", cases)
    return tables.write_metrics_json(out_dir / "metrics.json", "chslow", cases)


def _run(out_dir, *, quick=False, progress=False):  # pragma: no cover - jobs are used
    raise RuntimeError("run through the job runner")


def chapter(cid: str = "chslow") -> Chapter:
    return Chapter(id=cid, title=f"Slow toy chapter {cid}", run=_run, jobs=jobs, report=report)


CHAPTER = chapter()
CHAPTERS = {"chslow": CHAPTER, "chslow2": chapter("chslow2")}
