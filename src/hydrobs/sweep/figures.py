"""Figures and tables from a sweep store: a metric's distribution per group (box or violin),
a heat map over two parameters with the diverged and failed region marked, a table of
quantiles, and paired comparisons ("a beats b in N of M draws").

Every function takes the store's rows (``Store.rows()``: dicts with ``p.<name>`` parameter and
``m.<key>`` metric columns) and names parameters and metrics without their prefix. Statistics
use the "ok" runs only; the diverged and failed runs are counted and shown, never dropped
silently. matplotlib is imported inside the plotting functions (``import hydrobs.sweep``
stays light); pandas is not needed.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ["plot_distribution", "plot_heatmap", "quantile_table", "quantile_markdown",
           "paired_wins", "values", "slug", "QUANTILES"]

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def slug(s: str) -> str:
    return re.sub(r"[^0-9A-Za-z_.-]+", "_", s).strip("_")


def _key(rows: list[dict], name: str, prefer: str) -> str:
    cols = set().union(*(r.keys() for r in rows)) if rows else set()
    for c in (f"{prefer}.{name}", f"{'m' if prefer == 'p' else 'p'}.{name}", name):
        if c in cols:
            return c
    from .params import SpecError
    known = sorted(c[2:] for c in cols if c.startswith(prefer + "."))
    raise SpecError(f"no {'parameter' if prefer == 'p' else 'metric'} {name!r} in the store; "
                    f"it has: {', '.join(known) or 'none'}")


def _num(v) -> float | None:
    if v is None or isinstance(v, str):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def values(rows: list[dict], metric: str, where: dict | None = None) -> np.ndarray:
    """The metric's values over the ok rows (optionally those whose parameters equal
    ``where``)."""
    k = _key(rows, metric, "m")
    out = []
    for r in rows:
        if r["status"] != "ok":
            continue
        if where and any(r.get(_key(rows, p, "p")) != v for p, v in where.items()):
            continue
        x = _num(r.get(k))
        if x is not None:
            out.append(x)
    return np.array(out)


def _groups(rows: list[dict], by: str | None) -> dict:
    if by is None:
        return {"all": rows}
    k = _key(rows, by, "p")
    out: dict[Any, list] = {}
    for r in rows:
        out.setdefault(r.get(k), []).append(r)
    return out


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def plot_distribution(rows: list[dict], metric: str, *, by: str | None = None,
                      kind: str = "box", log: bool = False, title: str | None = None,
                      label: str | None = None, path: str | Path | None = None, ax=None):
    """Box (``kind="box"``) or violin plot of ``metric`` over the ok runs of each value of the
    parameter ``by``; each label gives the ok / diverged / failed counts. Saves to ``path``
    (PNG) and returns it, else returns the figure."""
    from ..report.figures import new_figure, save_figure
    mk = _key(rows, metric, "m")
    groups = _groups(rows, by)
    data, labels = [], []
    for g, rs in groups.items():
        v = [x for x in (_num(r.get(mk)) for r in rs if r["status"] == "ok") if x is not None]
        nd = sum(r["status"] == "diverged" for r in rs)
        nf = sum(r["status"] == "failed" for r in rs)
        data.append(np.array(v))
        extra = "".join(s for s in (f"\n{nd} diverged" if nd else "",
                                    f"\n{nf} failed" if nf else ""))
        labels.append(f"{_fmt(g)}\nn = {len(v)}{extra}")
    fig = None
    if ax is None:
        fig, axes = new_figure(1, 1, size=(max(4.0, 1.3 * len(data) + 2.0), 3.6), sharex=False)
        ax = axes[0]
    pos = np.arange(1, len(data) + 1)
    if kind == "violin":
        ok = [i for i, d in enumerate(data) if d.size > 1]
        if ok:
            parts = ax.violinplot([data[i] for i in ok], positions=pos[ok], showmedians=True)
            for b in parts["bodies"]:
                b.set_alpha(0.5)
        for i, d in enumerate(data):
            if d.size:
                ax.plot(np.full(d.size, pos[i]) + 0.06 * np.random.default_rng(i).standard_normal(
                    d.size), d, ".", ms=2, color="0.3", alpha=0.6)
    elif kind == "box":
        ax.boxplot([d if d.size else [np.nan] for d in data], positions=pos, widths=0.5,
                   showfliers=True, flierprops={"markersize": 3})
    else:
        from ..errors import ParameterError
        raise ParameterError(f"kind = {kind!r}: use 'box' or 'violin'")
    ax.set_xticks(pos)
    ax.set_xticklabels(labels)
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(label or metric)
    if by:
        ax.set_xlabel(by)
    n = sum(len(rs) for rs in groups.values())
    ax.set_title(title or f"{metric} by {by} ({n} runs)" if by else f"{metric} ({n} runs)")
    if path is None:
        return fig if fig is not None else ax
    return save_figure(fig if fig is not None else ax.figure, path)


def plot_heatmap(rows: list[dict], x: str, y: str, metric: str, *, agg: str = "median",
                 log: bool = True, title: str | None = None, label: str | None = None,
                 path: str | Path | None = None, annotate: bool | None = None):
    """Heat map of ``metric`` (aggregated over the ok runs of each cell: ``median``, ``mean``,
    ``max`` or ``min``) over the parameters ``x`` and ``y`` (each value a column or row, in
    increasing order). A cell with a diverged run is hatched and marked "D", one with a failed
    run "F" (no ok run: grey). Saves to ``path`` and returns it, else returns the figure."""
    from .._optional import require
    from ..errors import ParameterError
    LogNorm = require("matplotlib.colors", "plots", "hydrobs.sweep.figures").LogNorm
    Rectangle = require("matplotlib.patches", "plots", "hydrobs.sweep.figures").Rectangle
    from ..report.figures import new_figure, save_figure
    fn = {"median": np.median, "mean": np.mean, "max": np.max, "min": np.min}.get(agg)
    if fn is None:
        raise ParameterError(f"agg = {agg!r}: use median, mean, max or min")
    kx, ky, km = _key(rows, x, "p"), _key(rows, y, "p"), _key(rows, metric, "m")

    def order(vals):
        vals = list(dict.fromkeys(vals))
        try:
            return sorted(vals)
        except TypeError:
            return vals
    xs, ys = order(r.get(kx) for r in rows), order(r.get(ky) for r in rows)
    Z = np.full((len(ys), len(xs)), np.nan)
    nd = np.zeros(Z.shape, int)
    nf = np.zeros(Z.shape, int)
    cells: dict = {}
    for r in rows:
        cells.setdefault((ys.index(r.get(ky)), xs.index(r.get(kx))), []).append(r)
    for (i, j), rs in cells.items():
        v = [z for z in (_num(r.get(km)) for r in rs if r["status"] == "ok") if z is not None]
        if v:
            Z[i, j] = fn(v)
        nd[i, j] = sum(r["status"] == "diverged" for r in rs)
        nf[i, j] = sum(r["status"] == "failed" for r in rs)
    fig, axes = new_figure(1, 1, size=(max(4.5, 0.75 * len(xs) + 2.5),
                                       max(3.2, 0.5 * len(ys) + 1.8)), sharex=False)
    ax = axes[0]
    ax.grid(False)
    finite = Z[np.isfinite(Z)]
    norm = None
    if log and finite.size and finite.min() > 0 and finite.max() > finite.min():
        norm = LogNorm(finite.min(), finite.max())
    masked = np.ma.masked_invalid(Z)
    ax.set_facecolor("0.85")
    mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, masked,
                         cmap="viridis", norm=norm, shading="flat")
    fig.colorbar(mesh, ax=ax, label=label or f"{agg} {metric}")
    if annotate is None:
        annotate = len(xs) * len(ys) <= 120
    for i in range(len(ys)):
        for j in range(len(xs)):
            mark = ("D" if nd[i, j] else "") + ("F" if nf[i, j] else "")
            if mark:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                       edgecolor="red" if nd[i, j] else "black", lw=0))
                ax.text(j, i, mark, ha="center", va="center", fontsize=9, fontweight="bold",
                        color="red" if nd[i, j] else "black")
            elif annotate and np.isfinite(Z[i, j]):
                r, g, b_, _ = mesh.cmap(mesh.norm(Z[i, j]))
                dark = 0.299 * r + 0.587 * g + 0.114 * b_ < 0.55
                ax.text(j, i, f"{Z[i, j]:.2g}", ha="center", va="center", fontsize=6.5,
                        color="white" if dark else "black")
    ax.set_xticks(range(len(xs)))
    ax.set_xticklabels([_fmt(v) for v in xs], rotation=45 if len(xs) > 6 else 0)
    ax.set_yticks(range(len(ys)))
    ax.set_yticklabels([_fmt(v) for v in ys])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_ylim(-0.5, len(ys) - 0.5)
    legend = f"D: diverged ({int(nd.sum())} runs), F: failed ({int(nf.sum())} runs)"
    ax.set_title(title or f"{agg} {metric}\n{legend}", fontsize=9)
    if path is None:
        return fig
    return save_figure(fig, path)


def quantile_table(rows: list[dict], metrics: Sequence[str], *, by: str | None = None,
                   q: Iterable[float] = QUANTILES) -> list[dict]:
    """One row per (group of ``by``, metric): ``n`` ok values, ``diverged`` and ``failed``
    run counts of the group, ``mean`` and the quantiles ``q`` of the ok values."""
    q = tuple(q)
    out = []
    for g, rs in _groups(rows, by).items():
        nd = sum(r["status"] == "diverged" for r in rs)
        nf = sum(r["status"] == "failed" for r in rs)
        for m in metrics:
            mk = _key(rows, m, "m")
            v = np.array([z for z in (_num(r.get(mk)) for r in rs if r["status"] == "ok")
                          if z is not None])
            row = {"group": g, "metric": m, "n": int(v.size), "diverged": nd, "failed": nf,
                   "mean": float(v.mean()) if v.size else None}
            for qq in q:
                row[f"q{qq:g}"] = float(np.quantile(v, qq)) if v.size else None
            out.append(row)
    return out


def quantile_markdown(table: list[dict], q: Iterable[float] = QUANTILES) -> str:
    """The quantile table as Markdown."""
    q = tuple(q)
    head = ["group", "metric", "n ok", "diverged", "failed", "mean"] + [f"q{qq:g}" for qq in q]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def f(v):
        return "" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
    for r in table:
        cells = [r["group"], r["metric"], r["n"], r["diverged"], r["failed"], r["mean"]]
        cells += [r[f"q{qq:g}"] for qq in q]
        lines.append("| " + " | ".join(f(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def paired_wins(rows: list[dict], metric: str, *, by: str, a: Any, b: Any,
                pair: str = "params") -> dict:
    """Compare ``a`` and ``b`` (two values of the parameter ``by``) run by run: pairs are runs
    whose other parameters and seed are equal (``pair="params"``) or share a column value
    (e.g. ``pair="draw"``). Counts the pairs where a's metric is smaller (better), larger,
    equal, and those where either run is not ok."""
    kb, km = _key(rows, by, "p"), _key(rows, metric, "m")

    def pkey(r):
        if pair == "params":
            p = json.loads(r["params_json"])
            p.pop(by, None)
            return json.dumps(p, sort_keys=True) + f"|{r['seed']}"
        return r.get(pair)
    A = {pkey(r): r for r in rows if r.get(kb) == a}
    B = {pkey(r): r for r in rows if r.get(kb) == b}
    keys = [k for k in A if k in B]
    res = {"metric": metric, "by": by, "a": a, "b": b, "pairs": len(keys), "a_better": 0,
           "b_better": 0, "equal": 0, "not_ok": 0, "median_ratio": None}
    ratios = []
    for k in keys:
        ra, rb = A[k], B[k]
        va, vb = _num(ra.get(km)), _num(rb.get(km))
        if ra["status"] != "ok" or rb["status"] != "ok" or va is None or vb is None:
            res["not_ok"] += 1
            continue
        if va < vb:
            res["a_better"] += 1
        elif va > vb:
            res["b_better"] += 1
        else:
            res["equal"] += 1
        if vb > 0:
            ratios.append(va / vb)
    if ratios:
        res["median_ratio"] = float(np.median(ratios))
    return res
