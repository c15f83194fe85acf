"""The job runner (hydrobs.runner) and `hydrobs reproduce --jobs`: parallel and serial runs write
identical metrics, a dependent job gets its dependency's value, a failing job fails only its
chapter, the progress output off a terminal is one line per job start and end, the chapter
folder is replaced as a whole; and a real chapter gives the same metrics.json on 1 and 2
workers."""

from __future__ import annotations

import io
import json
import os
import re

import numpy as np
import pytest

from hydrobs import cli, runner
from hydrobs.errors import ParameterError
from hydrobs.report import tables
from hydrobs.runner import Job, Task
from hydrobs.scenarios import registry
from hydrobs.scenarios.registry import Chapter
from hydrobs.sim import SimResult, metrics, simulate
from toy_loop import PD, Osc


# ------------------------------------------------------------------ a small job chapter



def _pd_job(ctx, kp, t_end):
    import toy_loop
    res = simulate(Osc(), PD(kp * toy_loop.KP_SCALE), t_end=t_end, x0=[0.0, 0.0], progress=ctx.progress,
                   name=ctx.name)
    ctx.save_run(res, f"{ctx.name}.npz")
    return {"stats": metrics.error_metrics(res.t, 1.0 - res.x[:, 0], unit="rad"),
            "pid": os.getpid(), "wall": res.counters.get("wall_time_s")}


def _scaled_job(ctx, factor):
    """Depends on "low": its value, scaled."""
    base = ctx.deps["low"]["stats"]
    return {"stats": {k: (v * factor if k != "unit" else v) for k, v in base.items()}}


def _failing_job(ctx):
    raise RuntimeError("this job fails on purpose")


def _jobs(quick):
    t_end = 0.2 if quick else 1.0
    return [Job("low", _pd_job, (20.0, t_end), cost=1.0, t_end=t_end),
            Job("high", _pd_job, (80.0, t_end), cost=2.0, t_end=t_end),
            Job("scaled", _scaled_job, kwargs={"factor": 3.0}, deps=("low",), cost=0.1)]


def _report(out_dir, results, *, quick):
    assert list(results) == ["low", "high", "scaled"]          # declaration order
    cases = {"step": {"controllers": {k: {"joint1": {"all": v["stats"]}}
                                      for k, v in results.items()}}}
    tables.write_tables_md(out_dir / "tables.md", "chjobs", cases)
    return tables.write_metrics_json(out_dir / "metrics.json", "chjobs", cases)


def _run(out_dir, *, quick=False, progress=False):
    return runner.run_serially(_jobs(quick), _report, out_dir, quick=quick, progress=progress)


def _bad_jobs(quick):
    return [Job("fine", _pd_job, (20.0, 0.1)), Job("boom", _failing_job),
            Job("after_boom", _scaled_job, kwargs={"factor": 2.0}, deps=("boom",))]


GOOD = Chapter(id="chjobs", title="Job chapter", run=_run, jobs=_jobs, report=_report)
def _run_bad(out_dir, *, quick=False, progress=False):
    return runner.run_serially(_bad_jobs(quick), _report, out_dir, quick=quick,
                               progress=progress)


BAD = Chapter(id="chbad", title="Failing job chapter", run=_run_bad, jobs=_bad_jobs,
              report=_report)


@pytest.fixture()
def fake_registry(monkeypatch):
    chs = {"chjobs": GOOD, "chbad": BAD}
    monkeypatch.setattr(registry, "_discover", lambda: (dict(chs), {}))
    return chs


# ------------------------------------------------------------------ tests
def test_parallel_and_serial_write_identical_metrics(tmp_path):
    rows1 = runner.reproduce([GOOD], tmp_path / "s", quick=True, workers=1)
    rows2 = runner.reproduce([GOOD], tmp_path / "p", quick=True, workers=2)
    assert [r[1] for r in rows1 + rows2] == ["ok", "ok"]
    a = (tmp_path / "s" / "chjobs" / "metrics.json").read_bytes()
    b = (tmp_path / "p" / "chjobs" / "metrics.json").read_bytes()
    assert a == b
    assert (tmp_path / "s" / "chjobs" / "tables.md").read_bytes() == \
        (tmp_path / "p" / "chjobs" / "tables.md").read_bytes()
    man = json.loads((tmp_path / "p" / "chjobs" / "manifest.json").read_text())
    assert set(man["jobs"]) == {"low", "high", "scaled", "report"}
    assert all(j["status"] == "ok" and j["wall_s"] >= 0 for j in man["jobs"].values())
    assert man["workers"] == 2 and man["start_method"] == runner.START_METHOD
    # the parallel run ran its jobs in other processes, the serial one in this one
    pids_p = {j["pid"] for j in man["jobs"].values()}
    assert os.getpid() not in pids_p
    man_s = json.loads((tmp_path / "s" / "chjobs" / "manifest.json").read_text())
    assert {j["pid"] for j in man_s["jobs"].values()} == {os.getpid()}
    assert "runs/low.npz" in man["files"] and "metrics.json" in man["files"]


def test_dependent_job_gets_its_dependency_value(tmp_path):
    runner.reproduce([GOOD], tmp_path, quick=True, workers=2)
    doc = tables.load_metrics_json(tmp_path / "chjobs" / "metrics.json")
    c = doc["cases"]["step"]["controllers"]
    for k in ("max", "mean", "rmse"):
        assert c["scaled"]["joint1"]["all"][k] == pytest.approx(3.0 * c["low"]["joint1"]["all"][k],
                                                                rel=1e-15)


def test_failing_job_fails_its_chapter_and_the_others_complete(tmp_path, fake_registry,
                                                                capsys):
    import hydrobs
    (tmp_path / "chbad").mkdir()
    (tmp_path / "chbad" / "metrics.json").write_text("previous good result")
    (tmp_path / "chbad" / "manifest.json").write_text(json.dumps(    # a quick run of hydrobs
        {"chapter": "chbad", "quick": True, "hydrobs": hydrobs.__version__, "overrides": []}))
    rc = cli.main(["reproduce", "all", "--quick", "--out", str(tmp_path), "--jobs", "2"])
    err = capsys.readouterr().err
    assert rc == 1
    assert tables.load_metrics_json(tmp_path / "chjobs" / "metrics.json")["chapter"] == "chjobs"
    assert "fails on purpose" in err and "1 ok, 1 failed" in err
    assert re.search(r"chbad\s+FAILED", err)
    # the dependent job was skipped, the previous folder kept, the partial one set aside
    assert "skip   chbad:after_boom" in err
    assert (tmp_path / "chbad" / "metrics.json").read_text() == "previous good result"
    errors = (tmp_path / "chbad.failed" / "errors.txt").read_text()
    assert "fails on purpose" in errors
    assert not list(tmp_path.glob(".chbad.partial-*")) and not list(tmp_path.glob(".chjobs*"))


def test_progress_off_a_terminal_is_one_line_per_job_start_and_end(tmp_path, fake_registry,
                                                                   capsys):
    rc = cli.main(["reproduce", "chjobs", "--quick", "--out", str(tmp_path), "--jobs", "2"])
    err = capsys.readouterr().err
    assert rc == 0, err
    lines = err.split("\nsummary:")[0].strip().splitlines()
    names = ["low", "high", "scaled", "report"]
    starts = [ln for ln in lines if ln.startswith("start")]
    ends = [ln for ln in lines if ln.startswith("end")]
    assert len(lines) == 2 * len(names) == len(starts) + len(ends), lines
    for n in names:
        assert f"start  chjobs:{n}" in starts
        assert any(re.fullmatch(rf"end    chjobs:{n}  \d+\.\d s  ok", ln) for ln in ends), ends
    # a dependent job starts after its dependency ended
    assert lines.index("start  chjobs:scaled") > next(
        i for i, ln in enumerate(lines) if ln.startswith("end    chjobs:low"))
    # --no-progress: nothing before the summary
    rc = cli.main(["reproduce", "chjobs", "--quick", "--out", str(tmp_path), "--jobs", "1",
                   "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0 and err.lstrip().startswith("summary:")


def test_bad_options(tmp_path, fake_registry, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["reproduce", "chjobs", "--out", str(tmp_path), "--jobs", "0"])
    assert e.value.code == 2 and "whole number >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        cli.main(["reproduce", "chjobs", "--out", str(tmp_path), "--runs-hz", "-1"])
    assert e.value.code == 2 and "rate >= 0" in capsys.readouterr().err


def test_saved_runs_rate(tmp_path, fake_registry):
    """Metrics from every sample; runs/*.npz at --runs-hz (default 100 Hz, 0 = all)."""
    for hz, n in (("0", 1000), ("100", 100), ("250", 250)):
        d = tmp_path / hz
        assert cli.main(["reproduce", "chjobs", "--out", str(d), "--jobs", "1",
                         "--no-progress"] + (["--runs-hz", hz] if hz != "100" else [])) == 0
        run = SimResult.load(d / "chjobs" / "runs" / "low.npz")
        assert len(run.t) == n and run.t[1] == pytest.approx(1.0 / n, rel=1e-12)
        assert run.t_final == 1.0
    a, b = ((tmp_path / h / "chjobs" / "metrics.json").read_bytes() for h in ("0", "100"))
    assert a == b


def test_workers_send_progress(tmp_path):
    seen = []

    class Rec(runner.QuietDisplay):
        def message(self, msg):
            seen.append(msg)

    (tmp_path / "runs").mkdir()
    tasks = [Task(f"g:{j.name}", j, "g", tmp_path, False, tuple(f"g:{d}" for d in j.deps),
                  j.deps) for j in _jobs(True)]
    outs = runner.run_tasks(tasks, workers=2, display=Rec())
    assert all(o.ok for o in outs.values()), outs
    assert os.getpid() not in {o.pid for o in outs.values()}
    assert {m[1] for m in seen if m[0] == "start"} == {"g:low", "g:high", "g:scaled"}
    final = {m[1] for m in seen if m[0] == "progress" and m[2] == m[3] == 0.2}
    assert final == {"g:low", "g:high"}                      # the last call of each run


def test_chapter_folder_replaced_as_a_whole(tmp_path):
    d = tmp_path / "chjobs"
    (d / "runs").mkdir(parents=True)
    (d / "runs" / "stale.npz").write_bytes(b"old")
    (tmp_path / ".chjobs.partial-999999999").mkdir()      # left by a killed run
    # a folder without manifest.json is not replaced unless forced (tests/test_output_safety.py)
    with pytest.raises(ParameterError, match="no readable manifest.json"):
        runner.reproduce([GOOD], tmp_path, quick=True, workers=1)
    assert (d / "runs" / "stale.npz").exists()
    runner.reproduce([GOOD], tmp_path, quick=True, workers=1, force=True)
    assert not (d / "runs" / "stale.npz").exists()
    assert sorted(p.name for p in (d / "runs").iterdir()) == ["high.npz", "low.npz"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chjobs"]


def test_run_serially_raises_on_a_failing_job(tmp_path):
    with pytest.raises(RuntimeError, match="fails on purpose"):
        BAD.run(tmp_path, quick=True)


def test_schedule_order_and_checks():
    def task(name, cost, deps=()):
        return Task(name, Job(name, _failing_job, cost=cost, deps=deps), "g", None, False,
                    tuple(deps), tuple(deps))
    ts = {t.key: t for t in (task("cal", 1.0), task("ftc", 10.0, ("cal",)), task("bc2", 10.0),
                             task("short", 2.0))}
    runner._ranks(ts)
    # the calibration carries the long FTC run behind it: it starts first
    assert ts["cal"].rank == 11.0 and ts["bc2"].rank == 10.0 and ts["short"].rank == 2.0
    with pytest.raises(ParameterError, match="cycle"):
        runner._ranks({"a": task("a", 1.0, ("b",)), "b": task("b", 1.0, ("a",))})
    with pytest.raises(ParameterError, match="not a job"):
        runner._ranks({"a": task("a", 1.0, ("zz",))})
    with pytest.raises(ParameterError, match="module-level"):
        Job("x", lambda ctx: 0)
    with pytest.raises(ParameterError, match="name"):
        Job("a b", _failing_job)
    with pytest.raises(ParameterError, match="both jobs"):
        Chapter(id="chx", title="x", run=_run, jobs=_jobs)


def test_serial_order_is_longest_chain_first():
    order = []

    class Rec(runner.QuietDisplay):
        def message(self, msg):
            if msg[0] == "start":
                order.append(msg[1])

    jobs = [Job("short", _failing_job, cost=1.0), Job("cal", _failing_job, cost=1.0),
            Job("long", _failing_job, cost=5.0), Job("ftc", _failing_job, cost=10.0,
                                                    deps=("cal",))]
    tasks = [Task(j.name, j, "g", "/nonexistent", False, j.deps, j.deps) for j in jobs]
    outs = runner.run_tasks(tasks, workers=1, display=Rec())
    assert order == ["cal", "long", "short"]          # ftc skipped: its dependency failed
    assert outs["ftc"].status == "skipped" and outs["cal"].status == "failed"


def test_live_display_redraws_in_place():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    disp = runner.make_display(True, s)
    assert isinstance(disp, runner.LiveDisplay)
    assert isinstance(runner.make_display(True, io.StringIO()), runner.PlainDisplay)
    jobs = [Job("a", _failing_job, cost=10.0, t_end=100.0), Job("b", _failing_job, cost=10.0)]
    tasks = [Task(f"ch:{j.name}", j, "ch", None, False) for j in jobs]
    for t in tasks:
        t.rank = t.job.cost
    disp.begin(tasks, 2)
    disp.job_submitted(tasks[0])
    disp.message(("start", "ch:a", 1, 0.0))
    disp._last_draw = 0.0
    disp.message(("progress", "ch:a", 25.0, 100.0, 0.0))
    out = s.getvalue()
    assert "ch:a" in out and "25.0 %" in out and "t =   25.00 / 100 s" in out
    assert "0 done, 0 failed, 1 running, 1 waiting" in out and "left" in out
    n = len(s.getvalue())
    disp.message(("progress", "ch:a", 26.0, 100.0, 0.0))      # within 1/REDRAW_HZ: no redraw
    assert len(s.getvalue()) == n
    disp.job_finished(tasks[0], runner.Outcome("ch:a", "ok", wall_s=3.0))
    out = s.getvalue()[n:]
    assert out.startswith("\x1b[2F\x1b[J")                  # up over the 2 live lines, clear
    assert "end    ch:a  3.0 s  ok" in out and "1 done, 0 failed, 0 running" in out
    disp.end()
    assert s.getvalue().endswith("\x1b[J")


def test_real_chapter_parallel_equals_serial(tmp_path):
    """ch3 quick (calibration, then FTC depending on it, BC2, BCA) on 1 and 2 workers."""
    ch = registry.get("ch3")
    r1 = runner.reproduce([ch], tmp_path / "s", quick=True, workers=1)
    r2 = runner.reproduce([ch], tmp_path / "p", quick=True, workers=2)
    assert [r[1] for r in r1 + r2] == ["ok", "ok"], (r1, r2)
    a = (tmp_path / "s" / "ch3" / "metrics.json").read_bytes()
    b = (tmp_path / "p" / "ch3" / "metrics.json").read_bytes()
    assert a == b
    assert b"wall" not in a                    # wall-clock numbers live in manifest.json


@pytest.mark.parametrize("workers", [1, 2])
def test_overrides_reach_every_job_and_are_restored(tmp_path, workers):
    """An override of a module constant acts in every job (in workers too), is recorded in the
    manifest and leaves the calling process as it was; an unknown attribute is refused before
    any job starts."""
    import toy_loop
    runner.reproduce([GOOD], tmp_path / "a", quick=True, workers=workers)
    runner.reproduce([GOOD], tmp_path / "b", quick=True, workers=workers,
                     overrides={"toy_loop": {"KP_SCALE": 4.0}})
    assert toy_loop.KP_SCALE == 1.0
    a, b = (tables.load_metrics_json(tmp_path / k / "chjobs" / "metrics.json")["cases"]["step"]
            ["controllers"] for k in ("a", "b"))
    assert b["low"] != a["low"]
    assert b["low"] == a["high"]           # kp 20 x 4 = the high job's 80
    man = json.loads((tmp_path / "b" / "chjobs" / "manifest.json").read_text())
    assert man["overrides"] == [["toy_loop", "KP_SCALE", 4.0]]
    with pytest.raises(ParameterError, match="no attribute 'KP_SCALES'"):
        runner.reproduce([GOOD], tmp_path / "c", quick=True, workers=workers,
                         overrides={"toy_loop": {"KP_SCALES": 4.0}})
    assert not (tmp_path / "c" / "chjobs").exists()


_rss_mb = runner._rss_mb


_KEPT: list = []


def _fragmenting_job(ctx):
    """Leaves the heap fragmented: many small arrays (8 kB, below the mmap threshold) freed,
    one in 64 kept between them."""
    a = [np.ones(1000) for _ in range(50_000)]
    _KEPT[:] = a[::64]
    return _rss_mb()


def _rss_job(ctx):
    return _rss_mb()


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_memory_freed_by_a_job_goes_back_before_the_next(tmp_path, monkeypatch):
    """A job that leaves its heap fragmented does not raise the next job's footprint: the
    runner gives the freed pages back before a job starts (about 390 MB here) when the
    process holds more than TRIM_ABOVE_MB, and keeps them below it."""
    monkeypatch.setattr(runner, "TRIM_ABOVE_MB", _rss_mb() + 10_000)
    peak = runner.execute(runner.Job("fragment", _fragmenting_job), tmp_path, {}, True,
                          emit=lambda m: None).value
    kept = runner.execute(runner.Job("measure", _rss_job), tmp_path, {}, True,
                          emit=lambda m: None).value
    assert kept > peak - 50, (peak, kept)
    monkeypatch.setattr(runner, "TRIM_ABOVE_MB", 0.0)
    peak = runner.execute(runner.Job("fragment", _fragmenting_job), tmp_path, {}, True,
                          emit=lambda m: None).value
    after = runner.execute(runner.Job("measure", _rss_job), tmp_path, {}, True,
                           emit=lambda m: None).value
    assert len(_KEPT) == 782
    _KEPT.clear()
    assert after < peak - 200, (peak, after)
