"""The sweep store: one row per run in an SQLite file (standard library, no server).

Why SQLite: every finished run is committed in its own transaction (write-ahead log,
``synchronous = FULL``), so a sweep killed at any moment (Ctrl-C, SIGTERM, SIGKILL, a power
cut after the commit returned) leaves every row already written valid and the file
consistent; the next open rolls back whatever was not committed. A run's row is keyed by its
``run_hash`` (:mod:`hydrobs.sweep.spec`), so rerunning a spec skips the runs already stored and
a run is never stored twice. Only the driver writes (one writer); readers (figures, a
notebook) can read while a sweep runs. Columnar files are exports: :meth:`Store.to_parquet`,
:meth:`Store.to_csv`, :meth:`Store.to_dataframe`.

Tables
------
``runs``: one row per finished run. Fixed columns:

================  ==========================================================================
column            meaning
================  ==========================================================================
run_hash          hash of (builder, full parameters, seed, metric sets): the run's identity
sweep             name of the spec that produced it; ``sweep_id``: the invocation (``sweeps``)
point, draw       index in the spec's space, draw index (runs of one draw share the plant)
seed              the run's own seed
builder           builder reference
status            "ok", "diverged" or "failed"
message           one line: the divergence (time, subsystem, state) or the exception
error_type        exception class (SimulationDivergedError, ParameterError, WorkerLost ...)
traceback         last lines of the traceback of a failed run
t_sim_s           simulated time reached [s] (= t_end_s when ok; the divergence time else)
t_end_s           horizon [s]
wall_s            wall time of the task in its worker [s] (build_s + sim_s + metrics_s + ..);
                  ``cpu_s`` its CPU time
attempts          1 + the number of times its worker was lost and the run sent again
worker            "host:pid" of the worker; ``hydrobs_version``, ``git_commit`` of the worker
finished_at       UTC time the driver stored it (ISO 8601)
run_path          the saved run (.npz, relative to the store's folder) if kept, else null
params_json       the parameters exactly as run (JSON), with ``resolved_json`` (derived values)
metric_errors     JSON {metric set: message} of metrics that raised
================  ==========================================================================

then one column per parameter, ``p.<name>`` (lists flattened: ``p.healthy_window.0``;
derived values filled in from ``resolved``) and one per metric, ``m.<dotted key>``, added as
they first appear.

``sweeps``: one row per invocation (spec, executor, host, start and end, counts, status).
``contexts``: once-per-sweep computations (e.g. calibrated thresholds) by key hash.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import socket
import sqlite3
from pathlib import Path
from typing import Any, Iterable

__all__ = ["Store", "FIXED_COLUMNS", "STATUSES"]

STATUSES = ("ok", "diverged", "failed")
FIXED_COLUMNS = ("run_hash", "sweep", "sweep_id", "point", "draw", "seed", "builder", "status",
                 "message", "error_type", "traceback", "t_sim_s", "t_end_s", "wall_s",
                 "cpu_s", "build_s", "sim_s", "metrics_s", "attempts", "worker", "hydrobs_version",
                 "git_commit", "finished_at", "run_path", "params_json", "resolved_json",
                 "metric_errors")
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS sweeps (
    sweep_id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT, spec_hash TEXT, spec_json TEXT,
    source TEXT, executor TEXT, jobs INTEGER, host TEXT, hydrobs_version TEXT, git_commit TEXT,
    started_at TEXT, finished_at TEXT, status TEXT, n_points INTEGER, n_stored_before INTEGER,
    n_run INTEGER, counts_json TEXT);
CREATE TABLE IF NOT EXISTS contexts (
    key_hash TEXT PRIMARY KEY, builder TEXT, key_json TEXT, value_json TEXT, wall_s REAL,
    created_at TEXT);
CREATE TABLE IF NOT EXISTS runs (
    run_hash TEXT PRIMARY KEY, sweep TEXT, sweep_id INTEGER, point INTEGER, draw INTEGER,
    seed INTEGER, builder TEXT, status TEXT, message TEXT, error_type TEXT, traceback TEXT,
    t_sim_s REAL, t_end_s REAL, wall_s REAL, cpu_s REAL, build_s REAL, sim_s REAL, metrics_s REAL,
    attempts INTEGER, worker TEXT, hydrobs_version TEXT, git_commit TEXT, finished_at TEXT,
    run_path TEXT, params_json TEXT, resolved_json TEXT, metric_errors TEXT);
CREATE INDEX IF NOT EXISTS runs_status ON runs(status);
"""
FORMAT = "hydrobs.sweep.store"
FORMAT_VERSION = 1


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _q(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _scalar(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else repr(v)
    if v is None or isinstance(v, (int, float, str)):
        return v
    return json.dumps(v)


def _flat_params(params: dict) -> dict:
    from .metrics import flatten
    out = {}
    for k, v in params.items():
        if isinstance(v, (list, tuple)):
            out.update(flatten(list(v), k))
        else:
            out[k] = v
    return out


class Store:
    """An SQLite sweep store at ``path`` (created with its folder if missing; see the module
    docstring). Use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, *, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        if readonly:
            if not self.path.is_file():
                raise FileNotFoundError(f"no sweep store {str(self.path)!r}; run the sweep "
                                        f"first (hydrobs sweep SPEC.toml --out DIR)")
            self.conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.conn = sqlite3.connect(str(self.path), timeout=30)
            self.conn.execute("PRAGMA journal_mode=WAL")
            self.conn.execute("PRAGMA synchronous=FULL")
            with self.conn:
                self.conn.executescript(_SCHEMA)
                self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?)", (FORMAT,))
                self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('format_version', ?)",
                                  (str(FORMAT_VERSION),))
        self.conn.row_factory = sqlite3.Row
        self._cols = self._columns()

    # ------------------------------------------------------------------ basics
    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _columns(self) -> list[str]:
        return [r[1] for r in self.conn.execute("PRAGMA table_info(runs)")]

    def columns(self) -> list[str]:
        """Column names of ``runs``: the fixed ones, then ``p.*`` and ``m.*``."""
        self._cols = self._columns()
        return list(self._cols)

    def _ensure(self, names: Iterable[str]) -> None:
        have = set(self._cols)
        for n in names:
            if n not in have:
                self.conn.execute(f"ALTER TABLE runs ADD COLUMN {_q(n)}")
                self._cols.append(n)
                have.add(n)

    # ------------------------------------------------------------------ sweeps and contexts
    def begin_sweep(self, *, name: str, spec_hash: str, spec: dict, source: str | None,
                    executor: str, jobs: int, n_points: int, n_stored_before: int) -> int:
        from .. import __version__
        from .worker import git_commit
        with self.conn:
            cur = self.conn.execute(
                "INSERT INTO sweeps (name, spec_hash, spec_json, source, executor, jobs, host, "
                "hydrobs_version, git_commit, started_at, status, n_points, n_stored_before) "
                "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (name, spec_hash, json.dumps(spec, sort_keys=True), source, executor, jobs,
                 socket.gethostname(), __version__, git_commit(), _now(), "running",
                 n_points, n_stored_before))
        return int(cur.lastrowid)

    def end_sweep(self, sweep_id: int, status: str, n_run: int, counts: dict) -> None:
        with self.conn:
            self.conn.execute("UPDATE sweeps SET finished_at = ?, status = ?, n_run = ?, "
                              "counts_json = ? WHERE sweep_id = ?",
                              (_now(), status, n_run, json.dumps(counts), sweep_id))

    def sweeps(self) -> list[dict]:
        return [dict(r) for r in self.conn.execute("SELECT * FROM sweeps ORDER BY sweep_id")]

    def get_context(self, key_hash: str) -> dict | None:
        r = self.conn.execute("SELECT value_json FROM contexts WHERE key_hash = ?",
                              (key_hash,)).fetchone()
        return None if r is None else json.loads(r[0])

    def put_context(self, key_hash: str, builder: str, key: dict, value: dict,
                    wall_s: float) -> None:
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO contexts VALUES (?,?,?,?,?,?)",
                              (key_hash, builder, json.dumps(key, sort_keys=True),
                               json.dumps(value), wall_s, _now()))

    # ------------------------------------------------------------------ runs
    def stored(self, statuses: Iterable[str] = STATUSES) -> set[str]:
        """Run hashes stored with one of ``statuses``."""
        st = tuple(statuses)
        q = f"SELECT run_hash FROM runs WHERE status IN ({','.join('?' * len(st))})"
        return {r[0] for r in self.conn.execute(q, st)}

    def add(self, record: dict, *, sweep: str, sweep_id: int, point: int, draw: int,
            seed: int, builder: str, params: dict, attempts: int = 1,
            run_path: str | None = None) -> None:
        """Store one finished run (one transaction; a run stored before with the same hash,
        e.g. a failed one being retried, is replaced)."""
        resolved = dict(record.get("resolved") or {})
        full = dict(params)
        for k, v in resolved.items():
            if full.get(k) is None:
                full[k] = v
        row: dict[str, Any] = {
            "run_hash": record["id"], "sweep": sweep, "sweep_id": sweep_id, "point": point,
            "draw": draw, "seed": seed, "builder": builder, "status": record["status"],
            "message": record.get("message") or "", "error_type": record.get("error_type"),
            "traceback": record.get("traceback") or "", "t_sim_s": record.get("t_sim_s"),
            "t_end_s": record.get("t_end_s"), "wall_s": record.get("wall_s"),
            "cpu_s": record.get("cpu_s"), "build_s": record.get("build_s"),
            "sim_s": record.get("sim_s"),
            "metrics_s": record.get("metrics_s"), "attempts": attempts,
            "worker": record.get("worker"), "hydrobs_version": record.get("hydrobs_version"),
            "git_commit": record.get("git_commit"), "finished_at": _now(),
            "run_path": run_path, "params_json": json.dumps(params, sort_keys=True),
            "resolved_json": json.dumps(resolved, sort_keys=True),
            "metric_errors": json.dumps(record.get("metric_errors") or {}),
        }
        for k, v in _flat_params(full).items():
            row[f"p.{k}"] = v
        for k, v in (record.get("metrics") or {}).items():
            row[f"m.{k}"] = v
        with self.conn:
            self._ensure(row)
            cols = list(row)
            self.conn.execute(f"INSERT OR REPLACE INTO runs ({','.join(_q(c) for c in cols)}) "
                              f"VALUES ({','.join('?' * len(cols))})",
                              [_scalar(row[c]) for c in cols])

    def counts(self) -> dict:
        """{status: number of rows}."""
        out = {s: 0 for s in STATUSES}
        for st, n in self.conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"):
            out[st] = n
        return out

    def __len__(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def rows(self, where: str = "", args: tuple = (), *, sweep: str | None = None,
             runs: Iterable[str] | None = None) -> list[dict]:
        """Rows of ``runs`` as dicts, ordered by point (optional SQL ``where`` clause with
        ``args``; ``sweep``: only rows stored under that spec name; ``runs``: only the rows of
        these run hashes, e.g. ``{t.id for t in spec.tasks()}``: the spec as it is now, not
        rows an earlier version of it left under the same name)."""
        clauses, a = [], list(args)
        if where:
            clauses.append(f"({where})")
        if sweep is not None:
            clauses.append("sweep = ?")
            a.append(sweep)
        q = "SELECT * FROM runs" + (" WHERE " + " AND ".join(clauses) if clauses else "")
        out = [dict(r) for r in self.conn.execute(q + " ORDER BY sweep_id, point", a)]
        if runs is not None:
            keep = set(runs)
            out = [r for r in out if r["run_hash"] in keep]
        return out

    # ------------------------------------------------------------------ exports
    def to_dataframe(self, *, sweep: str | None = None, runs: Iterable[str] | None = None):
        """All rows as a ``pandas.DataFrame`` (needs pandas: ``pip install 'hydrobs[parquet]'``)."""
        from .._optional import require
        pd = require("pandas", "parquet", "Store.to_dataframe()")
        return pd.DataFrame(self.rows(sweep=sweep, runs=runs), columns=self.columns())

    def to_csv(self, path: str | Path, *, sweep: str | None = None,
               runs: Iterable[str] | None = None) -> Path:
        """Write the rows (``sweep``, ``runs``: see :meth:`rows`) to a CSV file (standard
        library; written atomically)."""
        from ..sim.result import atomic_write
        rows, cols = self.rows(sweep=sweep, runs=runs), self.columns()

        def write(f):
            import io
            text = io.TextIOWrapper(f, encoding="utf-8", newline="")
            w = csv.DictWriter(text, fieldnames=cols)
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if v is None else v) for k, v in r.items()})
            text.flush()
            text.detach()
        return atomic_write(Path(path), write)

    def to_parquet(self, path: str | Path, *, sweep: str | None = None,
                   runs: Iterable[str] | None = None) -> Path:
        """Write the rows (``sweep``, ``runs``: see :meth:`rows`) to a Parquet file (needs
        pyarrow: ``pip install 'hydrobs[parquet]'``)."""
        from .._optional import require
        pa = require("pyarrow", "parquet", "Store.to_parquet()")
        pq = require("pyarrow.parquet", "parquet", "Store.to_parquet()")
        from ..sim.result import atomic_write
        rows, cols = self.rows(sweep=sweep, runs=runs), self.columns()
        data = {}
        for c in cols:
            vals = [r.get(c) for r in rows]
            kinds = {type(v) for v in vals if v is not None}
            if kinds == {int, float} or kinds == {float}:
                vals = [None if v is None else float(v) for v in vals]
            elif len(kinds) > 1:
                vals = [None if v is None else str(v) for v in vals]
            data[c] = vals
        table = pa.table(data) if rows else pa.table({c: pa.array([], pa.null()) for c in cols})
        return atomic_write(Path(path), lambda f: pq.write_table(table, f))
