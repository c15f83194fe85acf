"""The driver of a sweep: :func:`run_sweep` (spec -> store, exports, figures, manifest).

Order of work, so that nothing runs before everything is checked and nothing finished is lost:

1. the spec is checked completely (:mod:`hydrobs.sweep.spec`), the executor is made (an
   unknown name or a missing optional dependency fails here);
2. the store ``OUT/sweep.sqlite`` is opened; runs whose hash is already stored are skipped
   (resume; with ``retry_failed`` the "failed" ones are run again and their rows replaced);
3. once-per-sweep computations (a builder's ``prepare``, e.g. chapter 3's threshold
   calibration) run in the driver, once per distinct key, and are kept in the store;
4. the runs go to the executor; each record is written to the store (one transaction) as it
   arrives, a kept run saved first as ``OUT/runs/<run_hash>.npz`` (decimated); the progress
   line shows done / failed / diverged / running and the time left;
5. Ctrl-C or SIGTERM stops the executor (runs in flight are abandoned, not stored), the rows
   already stored stay; the sweep is recorded as "interrupted" and :class:`SweepInterrupted`
   raised; SIGKILL leaves the store as it was after its last commit;
6. exports (``results.csv``; ``results.parquet`` when pyarrow is installed), the spec's
   figures and tables (:mod:`hydrobs.sweep.figures`) and, written last, ``manifest.json``.
"""

from __future__ import annotations

import hashlib
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .spec import SweepSpec, load_spec
from .store import Store

__all__ = ["run_sweep", "SweepResult", "SweepInterrupted", "make_report", "default_out"]


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the output folder, the store, the status ("complete" or
    "interrupted") and the counts of rows by status."""

    out: Path
    store_path: Path
    spec: SweepSpec
    status: str
    counts: dict
    n_points: int
    n_run: int
    n_stored_before: int
    wall_s: float
    files: dict = field(default_factory=dict)

    def store(self) -> Store:
        """The store, opened read-only."""
        return Store(self.store_path, readonly=True)


class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM; ``result`` says what was stored."""

    def __init__(self, message: str, result: SweepResult) -> None:
        super().__init__(message)
        self.result = result


class _Terminated(KeyboardInterrupt):
    pass


def default_out(spec: SweepSpec) -> Path:
    return Path("out") / "sweeps" / spec.name


def _context_hash(builder: str, key: dict) -> str:
    doc = json.dumps({"builder": builder, "key": key}, sort_keys=True)
    return hashlib.sha256(doc.encode("utf-8")).hexdigest()[:32]


def _note(msg: str, enabled: bool) -> None:
    if enabled:
        print(msg, file=sys.stderr, flush=True)


def spec_runs(spec: SweepSpec) -> set[str]:
    """The run hashes of ``spec`` as it is now: what its exports and report read from a store,
    which may also hold rows an earlier version of the spec left under the same name."""
    return {t.id for t in spec.tasks()}


def make_report(store: Store, spec: SweepSpec, out: Path, runs: set[str] | None = None
                ) -> dict:
    """Draw the spec's ``[report]`` figures and tables from the store into ``out``, from the
    rows of the spec's own runs (``runs``, default :func:`spec_runs`); returns ``{kind: [paths, values, or "not
    drawn: <reason>"]}``. A figure that cannot be drawn (e.g. no ok run has the metric) is
    reported, never fatal: the rows are the result."""
    from . import figures as F
    from ..sim.result import atomic_write_text
    rows = store.rows(sweep=spec.name, runs=spec_runs(spec) if runs is None else runs)
    done: dict[str, list] = {}
    rep = spec.report

    def draw(kind, fn):
        try:
            done.setdefault(kind, []).append(fn())
        except Exception as exc:
            done.setdefault(kind, []).append(f"not drawn: {type(exc).__name__}: {exc}"
                                             .splitlines()[0])

    for e in _entries(rep.get("box")):
        p = out / "figures" / F.slug(f"box_{e['metric']}_by_{e['by']}")
        draw("box", lambda e=e, p=p: str(F.plot_distribution(
            rows, e["metric"], by=e["by"], kind=e.get("kind", "box"), log=e.get("log", False),
            title=e.get("title"), label=e.get("label"), path=p)))
    for e in _entries(rep.get("heatmap")):
        p = out / "figures" / F.slug(f"heatmap_{e['metric']}_{e['x']}_{e['y']}")
        draw("heatmap", lambda e=e, p=p: str(F.plot_heatmap(
            rows, e["x"], e["y"], e["metric"], agg=e.get("agg", "median"),
            log=e.get("log", True), title=e.get("title"), label=e.get("label"), path=p)))
    for e in _entries(rep.get("quantiles")):
        def quant(e=e):
            q = tuple(e.get("q", F.QUANTILES))
            md = F.quantile_markdown(F.quantile_table(rows, e["metrics"], by=e.get("by"), q=q),
                                     q)
            atomic_write_text(out / "quantiles.md", md)
            return str(out / "quantiles.md")
        draw("quantiles", quant)
    for e in _entries(rep.get("wins")):
        draw("wins", lambda e=e: F.paired_wins(rows, e["metric"], by=e["by"], a=e["a"],
                                               b=e["b"], pair=e.get("pair", "params")))
    return done


def _rel(p, out: Path):
    if isinstance(p, str) and not p.startswith("not drawn"):
        try:
            return str(Path(p).relative_to(out))
        except ValueError:
            return p
    return p


def _entries(v) -> list:
    if v is None:
        return []
    return [v] if isinstance(v, dict) else list(v)


def run_sweep(spec: SweepSpec | str | Path, *, executor: str = "processes",
              jobs: int | None = None, scheduler: str | None = None,
              out: str | Path | None = None, progress: bool = True,
              retry_failed: bool = False, report: bool = True) -> SweepResult:
    """Run a sweep (module docstring) and return a :class:`SweepResult`.

    Parameters
    ----------
    spec : SweepSpec or path
        The spec, or a TOML file to load.
    executor : {"serial", "processes", "dask"}
        Where the runs execute (:mod:`hydrobs.sweep.executors`).
    jobs : int, optional
        Worker processes (processes, local Dask cluster); default all cores.
    scheduler : str, optional
        Dask scheduler address (``tcp://HOST:PORT``); only with ``executor="dask"``.
    out : path, optional
        Output folder (default ``out/sweeps/<spec name>``).
    progress : bool
        Show the progress line and notes on stderr.
    retry_failed : bool
        Run the stored "failed" runs again (their rows are replaced).
    report : bool
        Draw the spec's figures and tables at the end.

    Raises
    ------
    SpecError
        The spec does not check (before anything is written).
    SweepInterrupted
        Ctrl-C or SIGTERM; the rows stored so far stay valid.
    """
    from .. import __version__
    from ..sim.result import atomic_write_text, library_versions
    from .builders import resolve_builder
    from .executors import make_executor
    from .progress import Progress
    from .worker import git_commit

    w0 = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    tasks = spec.tasks()
    ex = make_executor(executor, jobs=jobs, scheduler=scheduler)
    out = Path(out) if out is not None else default_out(spec)
    store = Store(out / "sweep.sqlite")
    statuses = ("ok", "diverged") if retry_failed else ("ok", "diverged", "failed")
    stored = store.stored(statuses)
    todo = [t for t in tasks if t.id not in stored]
    n_before = len(tasks) - len(todo)
    sweep_id = store.begin_sweep(name=spec.name, spec_hash=spec.hash, spec=spec.to_dict(),
                                 source=spec.source, executor=ex.name,
                                 jobs=getattr(ex, "workers", 1), n_points=len(tasks),
                                 n_stored_before=n_before)
    _note(f"[sweep {spec.name}] {len(tasks)} runs, {n_before} already stored in {out}, "
          f"{len(todo)} to run on {ex.name} ({getattr(ex, 'workers', 1)} workers)", progress)
    prog = Progress(len(tasks), n_before, label=f"[sweep {spec.name}]", enabled=progress)
    status, n_run, retries = "interrupted", 0, {}
    old_term = None
    gen = None
    if threading.current_thread() is threading.main_thread():
        def _term(signum, frame):
            raise _Terminated("SIGTERM")
        old_term = signal.signal(signal.SIGTERM, _term)
    try:
        b = resolve_builder(spec.builder)
        contexts: dict[str, dict] = {}
        for t in todo:
            if t.context_key is None:
                continue
            kh = _context_hash(spec.builder, t.context_key)
            if kh in contexts:
                continue
            val = store.get_context(kh)
            if val is None:
                _note(f"[sweep {spec.name}] preparing {spec.builder} context "
                      f"{json.dumps(t.context_key, sort_keys=True)}", progress)
                c0 = time.perf_counter()
                val = b.prepare(dict(t.context_key))
                store.put_context(kh, spec.builder, t.context_key, val,
                                  time.perf_counter() - c0)
            contexts[kh] = val
        by_id = {t.id: t for t in todo}
        payload = [{"id": t.id, "builder": spec.builder, "params": t.params,
                    "seed": t.point.seed, "metrics": list(spec.metrics),
                    "context": (contexts[_context_hash(spec.builder, t.context_key)]
                                if t.context_key is not None else None),
                    "keep": spec.keep_runs, "decimate": spec.decimate} for t in todo]
        prog.update(force=True)
        gen = ex.run(payload)
        for kind, tid, info in gen:
            if kind == "start":
                prog.running = ex.running()
            elif kind == "retry":
                retries[tid] = retries.get(tid, 0) + 1
                prog.retried += 1
                prog.running = ex.running()
            elif kind == "done":
                t = by_id[tid]
                run_path = None
                res = info.pop("result", None)
                if res is not None:
                    rel = Path("runs") / f"{tid}.npz"
                    res.save(out / rel)
                    run_path = str(rel)
                store.add(info, sweep=spec.name, sweep_id=sweep_id, point=t.point.index,
                          draw=t.point.draw, seed=t.point.seed, builder=spec.builder,
                          params=t.params, attempts=1 + retries.get(tid, 0),
                          run_path=run_path)
                n_run += 1
                prog.done += 1
                prog.failed += info["status"] == "failed"
                prog.diverged += info["status"] == "diverged"
                prog.running = ex.running()
            prog.update()
        status = "complete"
    except Exception:
        status = "error"
        raise
    except KeyboardInterrupt as exc:
        why = "SIGTERM" if isinstance(exc, _Terminated) else "Ctrl-C"
        _note(f"\n[sweep {spec.name}] {why}: stopping; {n_run} runs of this session are "
              f"stored, rerun the same spec to resume", progress)
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if gen is not None:
            gen.close()              # stops the workers of a pool (runs in flight abandoned)
        close = getattr(ex, "close", None)
        if close is not None:
            close()
        prog.running = 0
        prog.close()
        counts = store.counts()
        store.end_sweep(sweep_id, status, n_run, counts)
    files: dict[str, Any] = {"store": "sweep.sqlite"}
    try:
        mine = {t.id for t in tasks}
        store.to_csv(out / "results.csv", sweep=spec.name, runs=mine)
        files["csv"] = "results.csv"
        try:
            store.to_parquet(out / "results.parquet", sweep=spec.name, runs=mine)
            files["parquet"] = "results.parquet"
        except ImportError as exc:
            files["parquet"] = f"not written: {exc}"
        if report and status == "complete" and spec.report:
            rep = make_report(store, spec, out, mine)
            files["report"] = {k: [_rel(p, out) for p in v] for k, v in rep.items()}
    finally:
        store.close()
    wall = time.perf_counter() - w0
    result = SweepResult(out, out / "sweep.sqlite", spec, status, counts, len(tasks), n_run,
                         n_before, wall, files)
    manifest = {"format": "hydrobs.sweep", "name": spec.name, "spec_hash": spec.hash,
                "source": spec.source, "builder": spec.builder, "status": status,
                "n_points": len(tasks), "n_stored_before": n_before, "n_run": n_run,
                "counts": counts, "executor": ex.name, "jobs": getattr(ex, "workers", 1),
                "wall_s": wall, "files": files, "hydrobs_version": __version__,
                "git_commit": git_commit(), "versions": library_versions()}
    text = json.dumps(manifest, indent=2, default=str)
    atomic_write_text(out / "manifest.json", text)
    _note(f"[sweep {spec.name}] {status}: {counts.get('ok', 0)} ok, "
          f"{counts.get('diverged', 0)} diverged, {counts.get('failed', 0)} failed of "
          f"{len(tasks)}; {n_run} run now in {wall:.1f} s; {out}", progress)
    if status != "complete":
        raise SweepInterrupted(f"sweep {spec.name!r} interrupted after {n_run} runs", result)
    return result
