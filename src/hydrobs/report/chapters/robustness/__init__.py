"""The reports of the robustness studies (:mod:`hydrobs.scenarios.robustness`), one module per
chapter: ``report(robustness_dir, results, *, quick) -> dict`` (the chapter's
``robustness_report`` hook, ``"hydrobs.report.chapters.robustness.ch3:report"``), its README
table, figures and headline. Shared here: :func:`write_study` (JSON, CSV) and :func:`fmt`."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path


def fmt(v, spec: str = ".3g") -> str:
    """A table cell: ``v`` formatted, "–" for a missing value."""
    return "–" if v is None else format(v, spec)


def write_study(d, name: str, doc: dict, rows: list[dict]) -> dict:
    """Write ``d/<name>.json`` (``doc`` with ``rows``) and ``d/<name>.csv`` (one line per row)
    atomically; returns the document."""
    from ....sim.result import atomic_write_text, jsonable
    d = Path(d)
    d.mkdir(parents=True, exist_ok=True)
    doc = {**doc, "rows": rows}
    text = json.dumps(jsonable(doc), indent=1) + "\n"
    atomic_write_text(d / f"{name}.json", text)
    if rows:
        fields = list(dict.fromkeys(k for r in rows for k in r))
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(d / f"{name}.csv", buf.getvalue())
    return doc
