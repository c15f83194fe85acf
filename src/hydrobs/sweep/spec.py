"""Sweep specs: the TOML file (or dict) that names a run builder, a parameter space, the metrics
to keep and the figures to draw, checked completely before any run.

Layout (every table but ``[sweep]`` optional; units SI, as in the builder's table)::

    [sweep]
    name = "ch3_robustness"        # the store's name for these rows
    builder = "ch3"                # a hydrobs.sweep.BUILDERS name or "package.module:function"
    seed = 20261213                # the one seed every draw and run seed derives from
    seed_per = "draw"              # "draw" (runs of a draw share their seed) or "run"
    metrics = ["ch3", "basic"]     # metric sets or "package.module:function" (default: the
                                   # builder's)
    keep_runs = "failed"           # save runs as .npz: "none", "failed" (not ok) or "all"
    decimate = 10                  # keep every n-th sample of a saved run
    description = "..."

    [parameters]                   # fixed values, the same in every run
    case = "quick"

    [grid]                         # every combination of these lists
    controller = ["FTC", "BC2", "BCA"]
    omega = { logspace = [25.0, 3200.0, 8] }

    [random]                       # n draws, each combined with every grid point
    n = 100
    method = "lhs"                 # "random" or "lhs" (Latin hypercube)
    beta_e = { dist = "uniform", low = 0.875e9, high = 1.625e9 }
    leak_scale = { dist = "loguniform", low = 0.5, high = 2.0 }

    [[report.box]]                 # figures drawn from the store after the sweep
    metric = "joint2.faulty.rmse"  # a metric key (without "m.")
    by = "controller"              # a parameter name
    label = "RMSE [deg]"           # axis label (default: the metric key); also kind =
                                   # "violin", log = true, title = "..."
    [[report.heatmap]]
    x = "omega"
    y = "dt_ctrl"
    metric = "tau_d.after_transient.rms"
    [report.quantiles]
    metrics = ["joint1.faulty.rmse", "joint2.faulty.rmse"]
    by = "controller"
    [[report.wins]]                # paired comparison: a beats b in how many draws
    metric = "joint2.faulty.rmse"
    by = "controller"
    a = "FTC"
    b = "BC2"

Checks (all before any run; each failure is a :class:`~hydrobs.sweep.params.SpecError` with
one line naming the entry): unknown tables and keys (listing the valid ones); every parameter
name against the builder's table (listing the valid names); every value, grid entry and
distribution range against the parameter's kind and valid range; then the builder's own check
of every point's full parameter set (e.g. a metric window that ends after the horizon).

Identity: a run's hash is the SHA-256 of its builder, full parameters (defaults filled in),
seed and metric sets (canonical JSON); the store keys its row by it, so the same spec resumes
and an edited spec reruns only the runs that changed.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .params import SpecError, check_names
from .space import Point, Space

__all__ = ["SweepSpec", "Task", "load_spec", "read_toml", "run_hash", "KEEP"]

KEEP = ("none", "failed", "all")
_TOP = ("sweep", "parameters", "grid", "random", "report")
_SWEEP_KEYS = ("name", "builder", "seed", "seed_per", "metrics", "keep_runs", "decimate",
               "description")
_REPORT = {"box": ("metric", "by", "kind", "log", "title", "label"),
           "heatmap": ("x", "y", "metric", "agg", "log", "title", "label"),
           "quantiles": ("metrics", "by", "q"),
           "wins": ("metric", "by", "a", "b", "pair")}


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file (``tomllib``; ``tomli`` on Python 3.10)."""
    try:
        import tomllib
    except ImportError:                       # Python 3.10
        try:
            import tomli as tomllib
        except ImportError:
            raise ImportError("reading a sweep spec on Python 3.10 needs tomli: pip install "
                              "tomli") from None
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"no sweep spec {str(path)!r}")
    with open(path, "rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{path}: not valid TOML ({exc})") from None


def _canon(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _canon(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    return obj


def run_hash(builder: str, params: Mapping[str, Any], seed: int, metrics) -> str:
    """The identity of one run (module docstring), 32 hex digits."""
    doc = json.dumps({"builder": builder, "params": _canon(params), "seed": int(seed),
                      "metrics": list(metrics)}, sort_keys=True, allow_nan=True)
    return hashlib.sha256(doc.encode("utf-8")).hexdigest()[:32]


@dataclass(frozen=True)
class Task:
    """One run of the plan: its identity, point and full parameters."""

    id: str
    point: Point
    params: dict
    context_key: dict | None


def _merge(base: dict, over: Mapping) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


@dataclass
class SweepSpec:
    """A checked sweep spec (module docstring); make it with :func:`load_spec` or
    :meth:`from_dict`."""

    name: str
    builder: str
    space: Space
    metrics: tuple
    keep_runs: str = "none"
    decimate: int = 1
    description: str = ""
    report: dict = field(default_factory=dict)
    source: str | None = None
    raw: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, source: str | None = None) -> "SweepSpec":
        from .builders import resolve_builder
        from .metrics import resolve_metric
        where = f"{source}: " if source else ""
        try:
            d = dict(d)
            for k in d:
                if k not in _TOP:
                    raise SpecError(f"unknown table [{k}]; valid tables: "
                                    f"{', '.join('[' + t + ']' for t in _TOP)}")
            sw = dict(d.get("sweep") or {})
            for k in sw:
                if k not in _SWEEP_KEYS:
                    raise SpecError(f"unknown key {k!r} in [sweep]; valid keys: "
                                    f"{', '.join(_SWEEP_KEYS)}")
            for k in ("name", "builder"):
                if not isinstance(sw.get(k), str) or not sw[k]:
                    raise SpecError(f"[sweep] needs {k} = \"...\" (a non-empty string)")
            b = resolve_builder(sw["builder"])
            table = b.table()
            metrics = sw.get("metrics", list(b.metrics))
            if isinstance(metrics, str):
                metrics = [metrics]
            if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
                raise SpecError(f"[sweep] metrics = {metrics!r} must be a list of names")
            for m in metrics:
                resolve_metric(m)
            keep = sw.get("keep_runs", "none")
            if keep not in KEEP:
                raise SpecError(f"[sweep] keep_runs = {keep!r} is not valid; use one of "
                                f"{list(KEEP)}")
            dec = sw.get("decimate", 1)
            if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
                raise SpecError(f"[sweep] decimate = {dec!r} must be an integer >= 1")
            rnd = dict(d.get("random") or {})
            n = rnd.pop("n", None)
            method = rnd.pop("method", "random")
            space = Space.from_spec(table, fixed=d.get("parameters"), grid=d.get("grid"),
                                    random=rnd, n=n, method=method, seed=sw.get("seed", 0),
                                    seed_per=sw.get("seed_per", "draw"))
            report = dict(d.get("report") or {})
            cls._check_report(report, table)
            return cls(sw["name"], sw["builder"], space, tuple(metrics), keep, dec,
                       str(sw.get("description", "")), report, source, _canon(d))
        except SpecError as exc:
            raise SpecError(f"{where}{exc}") from None

    @staticmethod
    def _check_report(report: dict, table) -> None:
        for k, v in report.items():
            if k not in _REPORT:
                raise SpecError(f"unknown table [report.{k}]; valid: {', '.join(_REPORT)}")
            entries = [v] if isinstance(v, Mapping) else v
            if not isinstance(entries, list):
                raise SpecError(f"[report.{k}] must be a table or a list of tables")
            for e in entries:
                if not isinstance(e, Mapping):
                    raise SpecError(f"[report.{k}] entries must be tables, got {e!r}")
                for key in e:
                    if key not in _REPORT[k]:
                        raise SpecError(f"unknown key {key!r} in [report.{k}]; valid keys: "
                                        f"{', '.join(_REPORT[k])}")
                if table is not None:
                    names = [e[x] for x in ("by", "x", "y") if x in e]
                    check_names(names, table, f"[report.{k}]")

    def to_dict(self) -> dict:
        """The spec as given (canonical JSON types)."""
        return copy.deepcopy(self.raw)

    @property
    def hash(self) -> str:
        doc = json.dumps({"name": self.name, "builder": self.builder,
                          "space": _canon(self.space.to_dict()), "metrics": list(self.metrics)},
                         sort_keys=True)
        return hashlib.sha256(doc.encode("utf-8")).hexdigest()[:32]

    def __len__(self) -> int:
        return len(self.space)

    def tasks(self) -> list[Task]:
        """Every run with its full parameters, after the builder's check of each point
        (raises :class:`SpecError` naming the first point that cannot run)."""
        from ..errors import ParameterError
        from .builders import resolve_builder
        b = resolve_builder(self.builder)
        table = b.table()
        out = []
        checked: dict[str, None] = {}
        for pt in self.space.points(table):
            full = b.full_params(pt.params)
            key = json.dumps(_canon(full), sort_keys=True)
            if b.check is not None and key not in checked:
                try:
                    b.check(full)
                except ParameterError as exc:
                    shown = ", ".join(f"{k}={v!r}" for k, v in pt.params.items())
                    where = f"{self.source}: " if self.source else ""
                    raise SpecError(f"{where}point {pt.index} ({shown}) cannot run: "
                                    f"{str(exc).splitlines()[0]}") from None
                checked[key] = None
            ctx = b.context_key(full) if b.context_key is not None else None
            out.append(Task(run_hash(self.builder, full, pt.seed, self.metrics), pt, full, ctx))
        return out


def load_spec(path: str | Path, *, overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read and check a TOML spec; ``overrides`` is merged into it table by table first
    (e.g. ``{"random": {"n": 4}, "parameters": {"t_end": 0.5}}`` for a short mode)."""
    d = read_toml(path)
    if overrides:
        d = _merge(d, overrides)
    return SweepSpec.from_dict(d, source=str(path))
