"""Throughput of the sweep layer on a 1 s chapter-3 case: runs per minute serially, in a pool
of 2 processes and on a 2-worker local Dask cluster, the parallel efficiency, and the sweep
layer's own overhead against building and simulating the same runs by hand. Prints JSON.

Method
------
* Runs: ``--runs`` (default 6) distinct FTC runs of 1 s (bulk modulus drawn), thresholds
  given (no calibration), both faults and both windows inside the second.
* Serial: the same runs (a) built and simulated by hand (``builder.make`` + ``simulate``) and
  (b) through ``run_sweep(executor="serial")`` (spec, hashing, metrics, store with an fsync per
  row, progress), after one warm-up run in this process; overhead = (b - a) per run, as a
  fraction of one 1 s run's hand-made time, after subtracting the per-sweep fixed cost
  (measured by the same call again, which runs nothing: spec check, store, exports, manifest;
  reported apart as ``fixed_s``): ``overhead_fraction_differential`` (a difference of two
  noisy totals on a shared machine) and ``overhead_fraction`` (direct accounting: the time of
  each run outside building and simulating, in the worker, plus the driver's time outside the
  worker's, per run); (a) and (b) alternate ``--repeats`` times, medians are used.
* Processes: a 2-worker :class:`~hydrobs.sweep.executors.ProcessExecutor` given two short
  warm-up runs first (one per worker: imports and compiled kernels loaded), then the runs;
  the rate is runs / (last finish - first start of a measured run), from the pool's own
  events. Worker start-up is reported apart (``startup_s``).
* Dask: a 2-worker LocalCluster started here, each worker warmed with one short run, then the
  runs through ``run_sweep(executor="dask", scheduler=...)``, timed from submission to the
  last stored row.
* efficiency_2 = rate(2 workers) / (2 rate(serial)); target >= 0.8. overhead target < 5 %.
  On a shared machine a worker gets less than a core: ``mean_run_cpu_s`` against
  ``mean_run_wall_s`` per executor shows how much CPU each run had (equal CPU time per run in
  every executor = no work added by the parallel layer; wall time above it = waiting for a
  core).

``--quick`` (for a smoke test): 2 runs of 0.05 s, one repeat.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hydrobs.sweep import SweepSpec, run_sweep
from hydrobs.sweep.builders import resolve_builder


def spec_for(n: int, t_end: float, seed: int, name: str) -> SweepSpec:
    f = t_end
    return SweepSpec.from_dict({
        "sweep": {"name": name, "builder": "ch3", "seed": seed},
        "parameters": {"controller": "FTC", "t_end": t_end, "t_arm": 0.3 * f,
                       "healthy_window": [0.4 * f, 0.75 * f], "onset1": 0.75 * f,
                       "onset2": 0.8 * f, "faulty_window": [0.9 * f, f],
                       "leak_rate": 20.0 / f, "rho1": 5.4e3, "rho2": 4.9e3},
        "random": {"n": n, "method": "random",
                   "beta_e": {"dist": "uniform", "low": 0.875e9, "high": 1.625e9}}})


def payloads(spec: SweepSpec) -> list[dict]:
    return [{"id": t.id, "builder": spec.builder, "params": t.params, "seed": t.point.seed,
             "metrics": list(spec.metrics), "context": None, "keep": "none", "decimate": 1}
            for t in spec.tasks()]


def by_hand(spec: SweepSpec) -> float:
    """Build and simulate each run of the spec directly; wall seconds."""
    from hydrobs.sim import simulate
    b = resolve_builder(spec.builder)
    w0 = time.perf_counter()
    for t in spec.tasks():
        s = b.make(dict(t.params), t.point.seed, None)
        simulate(s.plant, s.controller, x0=s.x0, **s.options)
    return time.perf_counter() - w0


def serial(spec: SweepSpec, tmp: Path, repeats: int) -> dict:
    hand, swept, fixed, acct = [], [], [], []
    for i in range(repeats):
        hand.append(by_hand(spec))
        w0 = time.perf_counter()
        res = run_sweep(spec, executor="serial", out=tmp / f"serial{i}", progress=False)
        swept.append(time.perf_counter() - w0)
        # the same call again runs nothing: the per-sweep fixed cost (checking the spec,
        # opening the store, exports, manifest), paid once however many runs there are
        w0 = time.perf_counter()
        run_sweep(spec, executor="serial", out=tmp / f"serial{i}", progress=False)
        fixed.append(time.perf_counter() - w0)
        # direct accounting: everything but building and simulating, per run: in the worker
        # (metrics, record) and in the driver (dispatch, store row with fsync, progress)
        with res.store() as st:
            rows = st.rows()
        in_worker = sum(r["wall_s"] - r["sim_s"] - r["build_s"] for r in rows)
        in_driver = swept[-1] - fixed[-1] - sum(r["wall_s"] for r in rows)
        acct.append((in_worker + max(in_driver, 0.0)) / len(rows))
    n = len(spec)
    h, s, f = statistics.median(hand), statistics.median(swept), statistics.median(fixed)
    a = statistics.median(acct)
    return {"runs": n, "repeats": repeats, "by_hand_s": hand, "sweep_s": swept,
            "fixed_s": fixed, "s_per_run_by_hand": h / n, "s_per_run_sweep": s / n,
            "runs_per_min": 60.0 * n / s,
            "overhead_s_per_run_differential": (s - f - h) / n,
            "overhead_fraction_differential": (s - f - h) / h,
            "overhead_s_per_run": a, "overhead_fraction": a / (h / n),
            "fixed_fraction_of_run": f / (h / n)}


def processes(spec: SweepSpec, warm: SweepSpec) -> dict:
    from hydrobs.sweep.executors import ProcessExecutor
    ex = ProcessExecutor(2)
    measured = {t["id"] for t in payloads(spec)}
    w0 = time.perf_counter()
    starts, dones, first_start, recs = {}, {}, None, []
    for kind, tid, info in ex.run(payloads(warm) + payloads(spec)):
        now = time.perf_counter()
        if kind == "start" and first_start is None:
            first_start = now
        if tid in measured:
            (starts if kind == "start" else dones).setdefault(tid, now)
            if kind == "done":
                recs.append(info)
        if kind == "done" and info["status"] != "ok":
            raise RuntimeError(f"run failed: {info['message']}")
    t0, t1 = min(starts.values()), max(dones.values())
    n = len(measured)
    return {"workers": 2, "runs": n, "startup_s": first_start - w0,
            "measured_s": t1 - t0, "runs_per_min": 60.0 * n / (t1 - t0),
            "mean_run_wall_s": statistics.mean(r["wall_s"] for r in recs),
            "mean_run_cpu_s": statistics.mean(r["cpu_s"] for r in recs)}


def dask(spec: SweepSpec, warm: SweepSpec, tmp: Path) -> dict:
    import distributed
    from hydrobs.sweep.worker import execute
    w0 = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as c, \
            distributed.Client(c) as client:
        workers = list(client.scheduler_info()["workers"])
        futs = [client.submit(execute, p, workers=[w], pure=False, allow_other_workers=False)
                for p, w in zip(payloads(warm), workers)]
        for f in futs:
            if f.result()["status"] != "ok":
                raise RuntimeError("warm-up run failed")
        startup = time.perf_counter() - w0
        w1 = time.perf_counter()
        res = run_sweep(spec, executor="dask", scheduler=c.scheduler_address,
                        out=tmp / "dask", progress=False)
        dt = time.perf_counter() - w1
    if res.counts["ok"] != len(spec):
        raise RuntimeError(f"dask runs not ok: {res.counts}")
    with res.store() as st:
        rows = st.rows()
    return {"workers": 2, "runs": len(spec), "startup_s": startup, "measured_s": dt,
            "runs_per_min": 60.0 * len(spec) / dt,
            "mean_run_wall_s": statistics.mean(r["wall_s"] for r in rows),
            "mean_run_cpu_s": statistics.mean(r["cpu_s"] for r in rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--skip-dask", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.runs, a.t_end, a.repeats = 2, 0.05, 1
    spec = spec_for(a.runs, a.t_end, 1, "bench")
    warm = spec_for(2, min(0.05, a.t_end), 99, "bench_warm")
    out: dict = {"benchmark": "sweep throughput, chapter-3 FTC runs", "t_end_s": a.t_end,
                 "cpus": os.cpu_count(), "load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        by_hand(spec_for(1, min(0.05, a.t_end), 98, "bench_warm1"))   # warm this process
        out["serial"] = serial(spec, tmp, a.repeats)
        out["processes"] = processes(spec, warm)
        if not a.skip_dask:
            try:
                out["dask"] = dask(spec, warm, tmp)
            except ImportError as exc:
                out["dask"] = f"skipped: {exc}"
    with tempfile.TemporaryDirectory() as d:      # serial per-run CPU time, for comparison
        r = run_sweep(spec, executor="serial", out=Path(d), progress=False)
        with r.store() as st:
            rows = st.rows()
        out["serial"]["mean_run_wall_s"] = statistics.mean(x["wall_s"] for x in rows)
        out["serial"]["mean_run_cpu_s"] = statistics.mean(x["cpu_s"] for x in rows)
    s = out["serial"]["runs_per_min"]
    out["efficiency_2_processes"] = out["processes"]["runs_per_min"] / (2.0 * s)
    if isinstance(out.get("dask"), dict):
        out["efficiency_2_dask"] = out["dask"]["runs_per_min"] / (2.0 * s)
    out["overhead_fraction_of_run"] = out["serial"]["overhead_fraction"]
    out["targets"] = {"efficiency_2": ">= 0.8", "overhead_fraction_of_run": "< 0.05"}
    out["load_after"] = os.getloadavg()
    try:
        out["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        pass
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
