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

Optional parts (documents without them stay valid):

* a top-level ``"quick": true | false``: whether the chapter ran with ``--quick`` (shortened
  horizons: its numbers and rankings are not the thesis's);
* a top-level ``"claims"`` block: the thesis's claims checked on the chapter's runs (see
  :mod:`hydrobs.report.claims`);
* per case a ``"health"`` block ``{"<run label>": run_health}``: the dict of
  :func:`hydrobs.sim.metrics.run_health` of each run (``status``, ``flagged``, ``reason``,
  clamp and saturation shares, ...), with ``t_final_s`` [s] (the time the run reached; for a
  diverged or failed run, where it stopped).

Markdown (:func:`tables_markdown`): a quick-mode banner at the top (:data:`QUICK_BANNER`),
under each table a "Key" list (every case and run label in words, with the thesis's name) and
a "Run health" table; a flagged run is marked in the main table with a dagger (the reason is
under the table), a run that did not complete reads "diverged at t = X s" (or "failed at").
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ..errors import ParameterError
from ..sim.result import atomic_write, atomic_write_text, jsonable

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


#: keys every health block entry carries (the rest of :func:`hydrobs.sim.metrics.run_health`
#: is optional here, so that older or hand-written blocks stay valid)
HEALTH_KEYS = ("status", "flagged", "reason")


def _check_health(where: str, block: Any) -> None:
    if not isinstance(block, Mapping):
        raise ParameterError(f"{where} must be a dict {{run label: run_health(res)}}, got "
                             f"{type(block).__name__}")
    for label, h in block.items():
        w = f"{where}[{label!r}]"
        if not isinstance(h, Mapping):
            raise ParameterError(f"{w} must be the dict of hydrobs.sim.metrics.run_health, got "
                                 f"{type(h).__name__}")
        missing = [k for k in HEALTH_KEYS if k not in h]
        if missing:
            raise ParameterError(f"{w} lacks {missing}; a health entry gives at least "
                                 f"{list(HEALTH_KEYS)} (see run_health)")
        if not isinstance(h["status"], str) or not isinstance(h["reason"], str):
            raise ParameterError(f"{w}: 'status' and 'reason' must be strings")
        if not isinstance(h["flagged"], bool):
            raise ParameterError(f"{w}['flagged'] = {h['flagged']!r} must be true or false")
        t = h.get("t_final_s")
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float))
                              or not math.isfinite(t)):
            raise ParameterError(f"{w}['t_final_s'] = {t!r} must be a finite time [s] or null")


def validate_metrics(doc: Mapping[str, Any]) -> None:
    """Raise :class:`ParameterError` naming the first place where ``doc`` departs from the
    metrics.json schema (module docstring)."""
    if (not isinstance(doc, Mapping) or set(doc) - {"chapter", "cases", "quick", "claims"}
            or "cases" not in doc):
        raise ParameterError("a metrics document is {'chapter': str, 'cases': {...}} with an "
                             "optional 'quick': bool and an optional 'claims' block")
    if "claims" in doc:
        from .claims import validate_claims
        validate_claims(doc["claims"])
    if "quick" in doc and not isinstance(doc["quick"], bool):
        raise ParameterError(f"metrics 'quick' = {doc['quick']!r} must be true or false")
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
        if "health" in body:
            _check_health(f"cases[{case!r}]['health']", body["health"])


def metrics_document(chapter: str, cases: Mapping[str, Any], *,
                     quick: bool | None = None, claims: Iterable[Mapping] | None = None
                     ) -> dict:
    """The validated, JSON-clean metrics document for ``chapter``; ``quick`` (True/False)
    adds the top-level quick flag (None: left out, as in older documents); ``claims`` (the
    entries of :func:`hydrobs.report.claims.claim`) adds the claims block."""
    doc: dict = {"chapter": chapter}
    if quick is not None:
        doc["quick"] = bool(quick)
    doc["cases"] = jsonable(cases)
    if claims is not None:
        from .claims import claims_block
        doc["claims"] = jsonable(claims_block(claims))
    validate_metrics(doc)
    return doc


def write_metrics_json(path: str | Path, chapter: str, cases: Mapping[str, Any], *,
                       quick: bool | None = None, claims: Iterable[Mapping] | None = None
                       ) -> dict:
    """Validate and write ``metrics.json`` atomically; return the document (``quick``,
    ``claims``: see :func:`metrics_document`)."""
    doc = metrics_document(chapter, cases, quick=quick, claims=claims)
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    atomic_write_text(Path(path), text)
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


#: the banner that opens tables.md of a ``--quick`` run
QUICK_BANNER = ("> **Quick mode**: shortened horizons; the numbers and rankings are not the "
                "thesis's; run without `--quick` for them.")

#: the mark of a flagged run in the main tables (the reason is printed under the table)
FLAG_MARK = "\u2020"


def quick_banner(contains: str = "") -> str:
    """:data:`QUICK_BANNER`, with ``contains`` (which of the chapter's key transients the
    shortened horizon still holds) as a second line."""
    return QUICK_BANNER + (f"\n> The quick horizon still contains {contains}." if contains
                           else "") + "\n"


def stopped_text(h: Mapping[str, Any] | None) -> str:
    """"diverged at t = X s" (or failed / interrupted) for a run that did not complete, ""
    otherwise."""
    if not h or h.get("status", "completed") == "completed":
        return ""
    t = h.get("t_final_s")
    return f"{h['status']} at t = {t:.4g} s" if t is not None else f"{h['status']}"


def run_label(label: str, h: Mapping[str, Any] | None) -> str:
    """A run's label as the main tables print it: "X (diverged at t = 0.53 s)" for a run that
    did not complete, "X \u2020" for a completed but flagged one, plain otherwise."""
    stop = stopped_text(h)
    if stop:
        return f"{label} ({stop})"
    if h and h.get("flagged"):
        return f"{label} {FLAG_MARK}"
    return label


def health_markdown(health: Mapping[str, Mapping[str, Any]]) -> str:
    """The "Run health" table of one case: status (with where it stopped), share of ticks
    with a saturated input, clamped entries per plant step, flagged, reason; then a footnote
    per flagged run (the reason of its dagger)."""
    rows = []
    for label, h in health.items():
        sat, clamp = h.get("saturated_share"), h.get("clamped_per_step")
        rows.append([label, stopped_text(h) or h["status"],
                     "–" if sat is None else f"{100 * sat:.3g} %",
                     "–" if clamp is None else f"{clamp:.3g}",
                     "YES" if h["flagged"] else "no", h["reason"] or "–"])
    from ..sim.metrics import CLAMP_SHARE_LIMIT, SATURATION_SHARE_LIMIT
    out = ["Run health (hydrobs.sim.metrics.run_health: flagged when the run did not "
           f"complete, clamps exceed {100 * CLAMP_SHARE_LIMIT:g} % of the plant steps or the "
           f"input is saturated in more than {100 * SATURATION_SHARE_LIMIT:g} % of the "
           "ticks):\n",
           markdown_table(["Run", "Status", "Saturated ticks", "Clamped per step", "Flagged",
                           "Reason"], rows)]
    flagged = [(k, h) for k, h in health.items() if h["flagged"]]
    if flagged:
        out.append("")
        for k, h in flagged:
            out.append(f"{FLAG_MARK} {k}: {h['reason']}  ")
    return "\n".join(out) + "\n"


def keys_markdown(labels: Iterable[str], keys: Mapping[str, str]) -> str:
    """"Key:" and one line per label, ``label`` = its meaning (``keys[label]``)."""
    lines = ["Key:\n"]
    seen = []
    for lab in labels:
        if lab in seen:
            continue
        seen.append(lab)
        lines.append(f"- `{lab}` = {keys.get(lab, '(no description)')}")
    return "\n".join(lines) + "\n"


def _rows(case: Mapping[str, Any], digits: int):
    ours = case.get("controllers", {})
    theirs = case.get("thesis", {}) or {}
    health = case.get("health", {}) or {}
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
        yield [run_label(c, health.get(c)), s, w, *cells, unit]
    for c, h in health.items():
        if c not in ours and stopped_text(h):
            yield [run_label(c, h), "(no statistics: the run did not complete)", "–",
                   *(["–"] * len(STAT_KEYS)), ""]


def table_labels(name: str, case: Mapping[str, Any]) -> list[str]:
    """The case name and every run label that :func:`tables_markdown` prints for this case
    (controllers, thesis rows, health entries), in order."""
    out = [name]
    for block in (case.get("controllers", {}), case.get("thesis", {}) or {},
                  case.get("health", {}) or {}):
        out += [c for c in block if c not in out]
    return out


def tables_markdown(chapter: str, cases: Mapping[str, Any], *, title: str | None = None,
                    digits: int = 4, notes: Mapping[str, str] | None = None,
                    preamble: str = "", quick: bool = False, quick_contains: str = "",
                    keys: Mapping[str, str] | None = None) -> str:
    """Markdown of every case: one row per (controller, signal, window), each statistic as
    ``ours / thesis`` ("–" where a value is absent). ``notes``: optional text per case (e.g.
    why a number differs from the thesis), printed under its table; ``preamble``: text for
    the whole chapter, printed before the first table. ``quick``: the quick-mode banner
    (:func:`quick_banner` with ``quick_contains``) right under the title; ``keys``: label ->
    meaning, a "Key" list under each table (module docstring); a case's ``health`` block
    adds its "Run health" table and marks its runs in the main table (:func:`run_label`)."""
    out = [f"# {title or chapter}\n"]
    if quick:
        out.append(quick_banner(quick_contains))
    out.append("Statistics of the error over each window: max |e|, mean |e|, std of |e| "
               "(population, as the thesis's tables: RMSE^2 = mean^2 + std^2), RMSE. Cells read "
               "`ours / thesis`; `–` = not given.\n")
    if preamble:
        out.append(preamble.rstrip("\n") + "\n")
    for name, case in cases.items():
        headers = ["Controller", "Signal", "Window", "Max", "Mean", "Std", "RMSE", "Unit"]
        health = case.get("health") or {}
        # a case whose runs all share one run (e.g. an observer bank) keys its health by the
        # case name: the heading then carries the run's mark
        out.append(f"## {run_label(name, health.get(name))}\n")
        out.append(markdown_table(headers, _rows(case, digits)))
        if keys is not None:
            out.append(keys_markdown(table_labels(name, case), keys))
        if case.get("health"):
            out.append(health_markdown(case["health"]))
        if notes and name in notes:
            out.append(f"\n{notes[name]}\n")
        out.append("")
    return "\n".join(out)


def write_tables_md(path: str | Path, chapter: str, cases: Mapping[str, Any], *,
                    title: str | None = None, digits: int = 4,
                    notes: Mapping[str, str] | None = None, preamble: str = "",
                    quick: bool = False, quick_contains: str = "",
                    keys: Mapping[str, str] | None = None) -> Path:
    """Write :func:`tables_markdown` to ``path`` (atomically); return the path."""
    validate_metrics({"chapter": chapter, "cases": jsonable(cases)})
    text = tables_markdown(chapter, cases, title=title, digits=digits, notes=notes,
                           preamble=preamble, quick=quick, quick_contains=quick_contains,
                           keys=keys)
    return atomic_write_text(Path(path), text)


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


def signals_markdown(signals) -> str:
    """The declared signals of a run (:attr:`hydrobs.sim.SimResult.signals`, a
    :class:`~hydrobs.contracts.signals.SignalSet`) as one Markdown table: group, name, shape,
    unit, thesis symbol, role and meaning; the recorded keys nothing declares follow with unit
    "?". ``None`` (a run file without declarations) gives a one-line note."""
    if signals is None:
        return "No signal declarations (a run file of format version 1 or 2).\n"
    rows = []
    for group in ("inputs", "measurements", "truth", "logs"):
        for s in signals.signals(group):
            shape = "(" + ", ".join(str(d) for d in s.shape) + ("," if len(s.shape) == 1
                                                                 else "") + ")"
            rows.append([group, f"`{s.name}`", shape, s.unit, f"`{s.symbol}`" if s.symbol
                         else "", s.role or "", s.doc])
        for k in signals.undeclared.get(group, ()):
            rows.append([group, f"`{k}`", "", "?", "", "", "(not declared)"])
    return markdown_table(["Group", "Name", "Shape", "Unit", "Symbol", "Role", "Meaning"], rows)
