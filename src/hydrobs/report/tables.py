"""Tables: ``metrics.json`` (validated schema), Markdown tables with our numbers beside the
thesis's, and CSV.

metrics.json schema::

    {"chapter": "ch3",
     "cases": {"<case>": {
         "controllers": {"<controller name as in the thesis>": {
             "<signal, e.g. joint1>": {"<window, e.g. healthy>": {
                 "max": x, "mean": x, "std": x, "rmse": x, "unit": "deg"}}}},
         "thesis": {same shape, only the values the thesis gives (others absent or null)},
         "<any extra chapter-specific key>": ...}}}

Ours must give all four statistics as finite numbers; the thesis block may give any subset
(``null`` for "not given"). ``mean`` is the mean of |e|, ``std`` the population standard
deviation of e (see :mod:`hydrobs.sim.metrics`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..errors import ParameterError
from ..sim.result import atomic_write, jsonable

STAT_KEYS = ("max", "mean", "std", "rmse")


def _check_leaf(where: str, leaf: Any, strict: bool) -> None:
    if not isinstance(leaf, Mapping):
        raise ParameterError(f"{where} must be a dict {{'max', 'mean', 'std', 'rmse', 'unit'}}, "
                             f"got {type(leaf).__name__}")
    unknown = set(leaf) - set(STAT_KEYS) - {"unit"}
    if unknown:
        raise ParameterError(f"{where} has unknown keys {sorted(unknown)}; allowed: "
                             f"{list(STAT_KEYS) + ['unit']}")
    if "unit" not in leaf or not isinstance(leaf["unit"], str):
        raise ParameterError(f"{where} needs a 'unit' string (e.g. 'deg', 'mm')")
    for k in STAT_KEYS:
        v = leaf.get(k)
        if v is None:
            if strict:
                raise ParameterError(f"{where}['{k}'] is missing; our results give all of "
                                     f"{list(STAT_KEYS)}")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"{where}['{k}'] = {v!r} must be a finite number")


def _check_block(where: str, block: Any, strict: bool) -> None:
    if not isinstance(block, Mapping):
        raise ParameterError(f"{where} must be a dict {{controller: {{signal: {{window: "
                             f"stats}}}}}}, got {type(block).__name__}")
    for ctrl, sigs in block.items():
        if not isinstance(sigs, Mapping):
            raise ParameterError(f"{where}[{ctrl!r}] must be a dict {{signal: {{window: stats}}}}")
        for sig, wins in sigs.items():
            if not isinstance(wins, Mapping):
                raise ParameterError(f"{where}[{ctrl!r}][{sig!r}] must be a dict {{window: stats}}")
            for win, leaf in wins.items():
                _check_leaf(f"{where}[{ctrl!r}][{sig!r}][{win!r}]", leaf, strict)


def validate_metrics(doc: Mapping[str, Any]) -> None:
    """Raise :class:`ParameterError` naming the first place where ``doc`` departs from the
    metrics.json schema (module docstring)."""
    if not isinstance(doc, Mapping) or set(doc) - {"chapter", "cases"} or "cases" not in doc:
        raise ParameterError("a metrics document is {'chapter': str, 'cases': {...}}")
    if not isinstance(doc.get("chapter"), str) or not doc["chapter"]:
        raise ParameterError(f"metrics 'chapter' must be a non-empty string, got "
                             f"{doc.get('chapter')!r}")
    cases = doc["cases"]
    if not isinstance(cases, Mapping):
        raise ParameterError("metrics 'cases' must be a dict {case name: {...}}")
    for case, body in cases.items():
        if not isinstance(body, Mapping) or "controllers" not in body:
            raise ParameterError(f"cases[{case!r}] must be a dict with a 'controllers' entry")
        _check_block(f"cases[{case!r}]['controllers']", body["controllers"], strict=True)
        if "thesis" in body:
            _check_block(f"cases[{case!r}]['thesis']", body["thesis"], strict=False)


def metrics_document(chapter: str, cases: Mapping[str, Any]) -> dict:
    """The validated, JSON-clean metrics document for ``chapter``."""
    doc = {"chapter": chapter, "cases": jsonable(cases)}
    validate_metrics(doc)
    return doc


def write_metrics_json(path: str | Path, chapter: str, cases: Mapping[str, Any]) -> dict:
    """Validate and write ``metrics.json`` atomically; return the document."""
    doc = metrics_document(chapter, cases)
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    atomic_write(Path(path), lambda f: f.write(text.encode("utf-8")))
    return doc


def load_metrics_json(path: str | Path) -> dict:
    """Read and validate a metrics.json."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    validate_metrics(doc)
    return doc


# ---------------------------------------------------------------------- Markdown
def _fmt(v: Any, digits: int) -> str:
    """``digits`` significant figures ("–" for None)."""
    if v is None:
        return "–"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return f"{v:.{digits}g}"
    return str(v)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table (cells converted with ``str``; ``|`` escaped)."""
    def cell(c):
        return str(c).replace("|", "\\|").replace("\n", " ")
    lines = ["| " + " | ".join(cell(h) for h in headers) + " |",
             "|" + "|".join("---" for _ in headers) + "|"]
    for r in rows:
        r = list(r)
        if len(r) != len(headers):
            raise ParameterError(f"table row {r!r} has {len(r)} cells, expected {len(headers)}")
        lines.append("| " + " | ".join(cell(c) for c in r) + " |")
    return "\n".join(lines) + "\n"


def _rows(case: Mapping[str, Any], digits: int):
    ours = case.get("controllers", {})
    theirs = case.get("thesis", {}) or {}
    keys: list[tuple[str, str, str]] = []
    for block in (ours, theirs):
        for c, sigs in block.items():
            for s, wins in sigs.items():
                for w in wins:
                    if (c, s, w) not in keys:
                        keys.append((c, s, w))
    for c, s, w in keys:
        o = ours.get(c, {}).get(s, {}).get(w)
        th = theirs.get(c, {}).get(s, {}).get(w)
        unit = (o or th or {}).get("unit", "")
        cells = []
        for k in STAT_KEYS:
            ov = _fmt(o.get(k) if o else None, digits)
            tv = _fmt(th.get(k) if th else None, digits)
            cells.append(f"{ov} / {tv}" if theirs else ov)
        yield [c, s, w, *cells, unit]


def tables_markdown(chapter: str, cases: Mapping[str, Any], *, title: str | None = None,
                    digits: int = 4, notes: Mapping[str, str] | None = None,
                    preamble: str = "") -> str:
    """Markdown of every case: one row per (controller, signal, window), each statistic as
    ``ours / thesis`` ("–" where a value is absent). ``notes``: optional text per case (e.g.
    why a number differs from the thesis), printed under its table; ``preamble``: text for
    the whole chapter, printed before the first table."""
    out = [f"# {title or chapter}\n",
           "Statistics of the error over each window: max |e|, mean |e|, std of |e| "
           "(population, as the thesis's tables: RMSE^2 = mean^2 + std^2), RMSE. Cells read "
           "`ours / thesis`; `–` = not given.\n"]
    if preamble:
        out.append(preamble.rstrip("\n") + "\n")
    for name, case in cases.items():
        headers = ["Controller", "Signal", "Window", "Max", "Mean", "Std", "RMSE", "Unit"]
        out.append(f"## {name}\n")
        out.append(markdown_table(headers, _rows(case, digits)))
        if notes and name in notes:
            out.append(f"\n{notes[name]}\n")
        out.append("")
    return "\n".join(out)


def write_tables_md(path: str | Path, chapter: str, cases: Mapping[str, Any], *,
                    title: str | None = None, digits: int = 4,
                    notes: Mapping[str, str] | None = None, preamble: str = "") -> Path:
    """Write :func:`tables_markdown` to ``path`` (atomically); return the path."""
    validate_metrics({"chapter": chapter, "cases": jsonable(cases)})
    text = tables_markdown(chapter, cases, title=title, digits=digits, notes=notes,
                           preamble=preamble)
    return atomic_write(Path(path), lambda f: f.write(text.encode("utf-8")))


def metrics_rows(chapter: str, cases: Mapping[str, Any]) -> list[dict]:
    """Long-format rows: chapter, case, source ("ours"/"thesis"), controller, signal, window,
    stat, value, unit."""
    rows = []
    for case, body in cases.items():
        for source, key in (("ours", "controllers"), ("thesis", "thesis")):
            for c, sigs in (body.get(key) or {}).items():
                for s, wins in sigs.items():
                    for w, leaf in wins.items():
                        for k in STAT_KEYS:
                            if leaf.get(k) is not None:
                                rows.append({"chapter": chapter, "case": case, "source": source,
                                             "controller": c, "signal": s, "window": w,
                                             "stat": k, "value": leaf[k],
                                             "unit": leaf.get("unit", "")})
    return rows


def write_metrics_csv(path: str | Path, chapter: str, cases: Mapping[str, Any]) -> Path:
    """Write :func:`metrics_rows` as CSV (atomically); return the path."""
    cases = jsonable(cases)
    validate_metrics({"chapter": chapter, "cases": cases})
    buf = io.StringIO()
    fields = ["chapter", "case", "source", "controller", "signal", "window", "stat", "value",
              "unit"]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in metrics_rows(chapter, cases):
        w.writerow({**r, "value": repr(float(r["value"]))})
    data = buf.getvalue().encode("utf-8")
    return atomic_write(Path(path), lambda f: f.write(data))
