"""The executors: the same spec gives identical rows serially, in processes and on a 2-worker
Dask LocalCluster; a worker killed mid-run is retried and the store is complete; a sweep
stopped with SIGINT (or SIGKILL) and restarted finishes with each run exactly once."""

from __future__ import annotations

import json
import logging
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hydrobs.sweep import SweepSpec, run_sweep

HERE = Path(__file__).resolve().parent
TOY = "test_sweep_toy:build"


@pytest.fixture(scope="module", autouse=True)
def _toy_on_path():
    """Worker processes (the pool's spawned ones, Dask's) import the toy builder."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(HERE)] + ([old] if old else []))
    sys.path.insert(0, str(HERE))
    yield
    sys.path.remove(str(HERE))
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


@pytest.fixture(scope="module")
def dask_cluster(_toy_on_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as c:
        yield c


def _metric_rows(res) -> list[tuple]:
    with res.store() as st:
        rows = st.rows()
    return [(r["run_hash"], r["status"], r["seed"],
             tuple(sorted((k, v) for k, v in r.items() if k.startswith(("p.", "m.")))))
            for r in rows]


def ch3_tiny() -> SweepSpec:
    """Four chapter-3 runs of 0.02 s (both faults, both windows, thresholds given)."""
    return SweepSpec.from_dict({
        "sweep": {"name": "ch3_tiny", "builder": "ch3", "seed": 3},
        "parameters": {"t_end": 0.02, "healthy_window": [0.004, 0.01], "onset1": 0.01,
                       "onset2": 0.012, "faulty_window": [0.015, 0.02], "leak_rate": 1000.0,
                       "rho1": 2e3, "rho2": 2e3, "t_arm": 0.002},
        "grid": {"controller": ["FTC", "BC2"]},
        "random": {"n": 2, "method": "lhs",
                   "beta_e": {"dist": "uniform", "low": 0.875e9, "high": 1.625e9},
                   "leak_scale": {"dist": "loguniform", "low": 0.5, "high": 2.0}}})


def toy_noisy() -> SweepSpec:
    """Six toy runs whose controller draws measurement noise from the run's seed."""
    return SweepSpec.from_dict({
        "sweep": {"name": "toy_noisy", "builder": TOY, "seed": 5,
                  "metrics": ["basic", "test_sweep_toy:final_error"]},
        "parameters": {"t_end": 0.1, "noise": 0.01},
        "grid": {"kd": [20.0, 40.0]},
        "random": {"n": 3, "method": "random",
                   "k": {"dist": "uniform", "low": 50.0, "high": 150.0}}})


def _same_everywhere(spec, tmp_path, cluster):
    serial = run_sweep(spec, executor="serial", out=tmp_path / "s", progress=False)
    procs = run_sweep(spec, executor="processes", jobs=2, out=tmp_path / "p", progress=False)
    dask = run_sweep(spec, executor="dask", scheduler=cluster.scheduler_address,
                     out=tmp_path / "d", progress=False)
    a, b, c = _metric_rows(serial), _metric_rows(procs), _metric_rows(dask)
    assert len(a) == len(spec) and a == b == c
    workers = {x["worker"] for x in procs.store().rows()}
    assert len(workers) == 2 and os.getpid() not in {int(w.split(":")[1]) for w in workers}
    return serial


def test_same_rows_serially_in_processes_and_on_dask(tmp_path, dask_cluster):
    res = _same_everywhere(toy_noisy(), tmp_path, dask_cluster)
    assert res.counts == {"ok": 6, "diverged": 0, "failed": 0}
    with res.store() as st:
        rows = st.rows()
    # the noise comes from the run's seed: the draws differ, equal seeds give equal runs
    assert len({r["m.final_error.rms"] for r in rows}) == 6


@pytest.mark.slow
def test_same_chapter3_rows_serially_in_processes_and_on_dask(tmp_path, dask_cluster):
    res = _same_everywhere(ch3_tiny(), tmp_path, dask_cluster)
    assert res.counts == {"ok": 4, "diverged": 0, "failed": 0}, res.counts
    with res.store() as st:
        r = st.rows()[0]
    assert r["m.joint1.faulty.rmse"] > 0 and r["p.controller"] == "FTC"
    assert 0.875e9 <= r["p.beta_e"] <= 1.625e9 and r["p.rho1"] == 2e3


def _killer(path: Path, stop: threading.Event, killed: list) -> None:
    while not stop.is_set():
        if path.is_file():
            pid = int(path.read_text())
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            return
        time.sleep(0.05)


def _hang_spec(hang: Path, name: str) -> SweepSpec:
    return SweepSpec.from_dict({
        "sweep": {"name": name, "builder": TOY, "seed": 1},
        "parameters": {"t_end": 0.05, "sleep_s": 0.2},
        "grid": {"kp": [300.0, 400.0, 500.0], "hang_file": ["", str(hang)]}})


@pytest.mark.parametrize("executor", ["processes",
                                      pytest.param("dask", marks=pytest.mark.slow)])
def test_a_killed_worker_means_a_retry_not_a_hole(tmp_path, executor, request):
    hang = tmp_path / "hang"
    kw = {"jobs": 2}
    if executor == "dask":
        kw = {"scheduler": request.getfixturevalue("dask_cluster").scheduler_address}
    stop, killed = threading.Event(), []
    th = threading.Thread(target=_killer, args=(hang, stop, killed), daemon=True)
    th.start()
    try:
        res = run_sweep(_hang_spec(hang, f"kill_{executor}"), executor=executor,
                        out=tmp_path / "o", progress=False, **kw)
    finally:
        stop.set()
        th.join(5)
    assert len(killed) == 1                     # the test killed one worker mid-run
    assert res.status == "complete" and res.counts == {"ok": 6, "diverged": 0, "failed": 0}
    with res.store() as st:
        rows = st.rows()
    assert len(rows) == 6 == len({r["run_hash"] for r in rows})
    if executor == "processes":                 # the pool knows which run it retried
        assert sorted(r["attempts"] for r in rows) == [1, 1, 1, 1, 1, 2]
        retried = [r for r in rows if r["attempts"] == 2][0]
        assert retried["p.hang_file"] == str(hang)
        assert str(killed[0]) not in retried["worker"]


def _sweep_cmd(spec_path: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "hydrobs.sweep", str(spec_path), "--executor", "processes",
            "--jobs", "2", "--out", str(out), "--no-progress"]


def _rows(db: Path) -> int:
    try:
        c = sqlite3.connect(str(db), timeout=10)
        try:
            return int(c.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        finally:
            c.close()
    except sqlite3.OperationalError:
        return 0


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGKILL,
                                                              marks=pytest.mark.slow)],
                         ids=["SIGINT", "SIGKILL"])
def test_stopped_sweep_resumes_with_each_run_once(tmp_path, sig):
    """Stopped after 3 rows are stored, the sweep keeps them and stops; run again it runs each
    of the others once. The runs of kp > 300 wait for a gate that opens only before the
    second sweep, so the stop always lands mid-way (a sweep that raced to its end under load
    once made the stop miss)."""
    gate = tmp_path / "gate"
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nname = "stop"\nbuilder = "test_sweep_toy:build"\nseed = 2\n'
                    f'[parameters]\nt_end = 0.05\nsleep_s = 0.25\ngate_kp = 300.0\n'
                    f'gate_file = "{gate.as_posix()}"\n'
                    '[grid]\nkp = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0]\n'
                    'c = [1.0, 2.0]\n')
    out, db = tmp_path / "out", tmp_path / "out" / "sweep.sqlite"
    proc = subprocess.Popen(_sweep_cmd(spec, out), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while _rows(db) < 3 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, sig)                   # Ctrl-C reaches the whole process group
    stdout, stderr = proc.communicate(timeout=60)
    first = _rows(db)
    # the rows stored when it stopped and both streams, to diagnose a stop that did not act
    assert proc.returncode == (130 if sig == signal.SIGINT else -signal.SIGKILL), (
        proc.returncode, first, stdout[-2000:], stderr[-2000:])
    assert 3 <= first <= 6                      # the gated runs never ran
    c = sqlite3.connect(str(db))
    assert c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    c.close()
    gate.write_text("open")
    r = subprocess.run(_sweep_cmd(spec, out), capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    c = sqlite3.connect(str(db))
    rows = c.execute("SELECT run_hash, sweep_id, status FROM runs").fetchall()
    sweeps = c.execute("SELECT sweep_id, status, n_stored_before, n_run FROM sweeps "
                       "ORDER BY sweep_id").fetchall()
    c.close()
    assert len(rows) == 16 == len({h for h, _, _ in rows})
    assert all(st == "ok" for _, _, st in rows)
    assert sweeps[0][1] == ("interrupted" if sig == signal.SIGINT else "running")
    assert sweeps[1][1:] == ("complete", first, 16 - first)
    assert sum(1 for _, sid, _ in rows if sid == sweeps[0][0]) == first
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and man["n_run"] == 16 - first
