"""The thesis's claims as checked predicates on our runs.

A *claim* is one ranking or qualitative statement of a results section of the thesis (for
example "after the faults, the proposed controller tracks better than BC2", sec. 3.5.3). A
chapter's report turns each claim into a predicate on its own runs and records the outcome
with :func:`claim`: whether it holds in the chapter's default (thesis) configuration, and,
where the chapter runs named variants (another reading of the thesis, an improvement),
whether it holds in each of them. The verdict is

* ``"holds"``: it holds in the default configuration;
* ``"fails"``: it fails there and in every variant checked;
* ``"variant only"``: it fails (or cannot be checked) in the default configuration but holds
  in at least one named variant (the verdict text names them);
* ``"not checked"``: no run gave the numbers it needs (for example a run that stopped before
  the window the claim is about).

A claim that does not hold in the default configuration carries a *study* (:func:`study`,
attached by :func:`explain`): the cause its chapter's evidence shows, the numbers behind it
and the figure. The chapter keeps one study function per claim id; a claim that holds has
``"study": None``.

The claims of a chapter go into ``metrics.json`` as a top-level ``"claims"`` block (see
:func:`claims_block`, checked by :func:`validate_claims`), into ``tables.md`` as a table
(:func:`claims_markdown`), and ``hydrobs reproduce`` prints their count per chapter
(:func:`count_line`).

A predicate's outcome is True, False or None (not checked); numpy booleans are accepted.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

from ..errors import ParameterError

#: the verdicts, in the order tables and counts list them
VERDICTS = ("holds", "fails", "variant only", "not checked")
#: the keys of one claim entry (:func:`claim`)
CLAIM_KEYS = ("id", "claim", "source", "predicate", "holds", "variants", "verdict",
              "evidence", "figure", "study")
#: the keys of one study (:func:`study`)
STUDY_KEYS = ("cause", "evidence", "figure")


def _outcome(name: str, v: Any) -> bool | None:
    if v is None:
        return None
    if isinstance(v, bool):
        return v
    import numpy as np
    if isinstance(v, np.bool_):
        return bool(v)
    raise ParameterError(f"{name} = {v!r} must be True, False or None (not checked)")


def verdict(holds: bool | None, variants: Mapping[str, bool | None] | None = None) -> str:
    """The verdict of a claim from its default outcome and its variants' (module docstring)."""
    holds = _outcome("holds", holds)
    variants = {k: _outcome(f"variants[{k!r}]", v) for k, v in dict(variants or {}).items()}
    if holds:
        return "holds"
    if any(variants.values()):
        return "variant only"
    if holds is None and all(v is None for v in variants.values()):
        return "not checked"
    return "fails"


def _figure(where: str, figure: Any) -> str | None:
    if figure is not None and (not isinstance(figure, str) or not figure):
        raise ParameterError(f"{where}: figure = {figure!r} must be a file name or None")
    return figure


def study(cause: str, evidence: str = "", figure: str | None = None) -> dict:
    """Why a claim fails: ``cause``, the explanation in a sentence or two (what the runs show,
    not a guess); ``evidence``, the numbers of the runs or of the model behind it; ``figure``,
    the file (relative to the chapter's folder) that shows it."""
    if not isinstance(cause, str) or not cause.strip():
        raise ParameterError(f"study cause = {cause!r} must be a non-empty string")
    if not isinstance(evidence, str):
        raise ParameterError(f"study evidence = {evidence!r} must be a string")
    return {"cause": cause, "evidence": evidence, "figure": _figure("study", figure)}


def _check_study(where: str, s: Any) -> None:
    """Raise :class:`ParameterError` unless ``s`` is None or a :func:`study` entry."""
    if s is not None and (not isinstance(s, Mapping) or set(s) != set(STUDY_KEYS)
                          or not isinstance(s["cause"], str) or not s["cause"].strip()):
        raise ParameterError(f"{where} is not a study() entry or None: a dict with the keys "
                             f"{list(STUDY_KEYS)} and a non-empty cause, got {s!r}")


def explain(items: Iterable[Mapping[str, Any]], studies: Mapping[str, Any], *args) -> list[dict]:
    """``items`` with the study of each claim that does not hold attached:
    ``studies[claim id](*args)`` returns a :func:`study` entry, or None when the runs it needs
    are not there (for example in a quick run). A claim that holds, or whose id has no study,
    keeps ``"study": None``."""
    out = []
    for c in items:
        c = dict(c)
        fn = studies.get(c["id"])
        if c["verdict"] != "holds" and fn is not None:
            s = fn(*args)
            _check_study(f"the study of claim {c['id']!r}", s)
            c["study"] = None if s is None else dict(s)
        out.append(c)
    return out


def claim(id: str, claim: str, source: str, predicate: str, holds: bool | None, *,
          variants: Mapping[str, bool | None] | None = None, evidence: str = "",
          figure: str | None = None) -> dict:
    """One claim entry.

    ``id``: a short stable key (``"healthy.ftc_beats_bca"``); ``claim``: the thesis's statement
    in a sentence; ``source``: where the thesis makes it (``"sec. 3.5.3, Table 3-6"``);
    ``predicate``: what is checked on our runs, in words; ``holds``: its outcome in the
    default configuration (True / False / None = not checked); ``variants``: ``{variant name:
    outcome}``; ``evidence``: the numbers behind the outcome (``"RMSE 1.14 vs 1.07 deg"``);
    ``figure``: the figure file (relative to the chapter's folder) that shows it. The entry's
    ``"study"`` is None; :func:`explain` fills it in for a claim that does not hold."""
    for name, v in (("id", id), ("claim", claim), ("source", source),
                    ("predicate", predicate)):
        if not isinstance(v, str) or not v.strip():
            raise ParameterError(f"claim {name} = {v!r} must be a non-empty string")
    if not isinstance(evidence, str):
        raise ParameterError(f"claim {id!r}: evidence = {evidence!r} must be a string")
    _figure(f"claim {id!r}", figure)
    var = {str(k): _outcome(f"claim {id!r} variants[{k!r}]", v)
           for k, v in dict(variants or {}).items()}
    h = _outcome(f"claim {id!r} holds", holds)
    return {"id": id, "claim": claim, "source": source, "predicate": predicate, "holds": h,
            "variants": var, "verdict": verdict(h, var), "evidence": evidence,
            "figure": figure, "study": None}


def count(claims: Iterable[Mapping[str, Any]]) -> dict:
    """``{"holds": n, "fails": n, "variant only": n, "not checked": n, "total": n}``."""
    out = {v: 0 for v in VERDICTS}
    for c in claims:
        out[c["verdict"]] += 1
    out["total"] = sum(out[v] for v in VERDICTS)
    return out


def claims_block(claims: Iterable[Mapping[str, Any]]) -> dict:
    """The ``metrics.json`` block: ``{"count": count(claims), "items": [claim, ...]}``; ids
    must be unique."""
    items = [dict(c) for c in claims]
    ids = [c.get("id") for c in items]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ParameterError(f"claim ids must be unique within a chapter; repeated: {dup}")
    block = {"count": count(items), "items": items}
    validate_claims(block)
    return block


def validate_claims(block: Any, where: str = "claims") -> None:
    """Raise :class:`ParameterError` naming the first place where ``block`` departs from the
    claims block of :func:`claims_block`."""
    if not isinstance(block, Mapping) or set(block) != {"count", "items"}:
        raise ParameterError(f"{where} must be a dict {{'count': {{...}}, 'items': [...]}}")
    items = block["items"]
    if not isinstance(items, list):
        raise ParameterError(f"{where}['items'] must be a list of claim entries")
    for i, c in enumerate(items):
        w = f"{where}['items'][{i}]"
        if not isinstance(c, Mapping) or set(c) != set(CLAIM_KEYS):
            got = sorted(c) if isinstance(c, Mapping) else type(c).__name__
            raise ParameterError(f"{w} must have exactly the keys {list(CLAIM_KEYS)}, got {got}")
        if c["verdict"] not in VERDICTS:
            raise ParameterError(f"{w}['verdict'] = {c['verdict']!r}; one of {list(VERDICTS)}")
        if c["verdict"] != verdict(c["holds"], c["variants"]):
            raise ParameterError(f"{w} ({c['id']!r}): verdict {c['verdict']!r} does not follow "
                                 f"from holds = {c['holds']!r} and variants = {c['variants']!r}")
        s = c["study"]
        _check_study(f"{w}['study'] ({c['id']!r})", s)
        if s is not None and c["verdict"] == "holds":
            raise ParameterError(f"{w} ({c['id']!r}) holds, so it has no study; got {s!r}")
    n = block["count"]
    if not isinstance(n, Mapping) or dict(n) != count(items):
        raise ParameterError(f"{where}['count'] = {n!r} does not count the items "
                             f"({count(items)})")


def yes_no(v: bool | None) -> str:
    """A check's outcome as a table word: "yes", "no" or "not checked" (None)."""
    return "not checked" if v is None else ("yes" if v else "no")


def _cell(v: bool | None) -> str:
    return "–" if v is None else ("yes" if v else "no")


def claims_markdown(claims: Iterable[Mapping[str, Any]], *, title: str = "Thesis claims"
                    ) -> str:
    """A Markdown section: the count, then one row per claim (verdict, the statement and its
    source, what is checked, the default outcome, each variant's, the evidence, the
    figure)."""
    from .tables import markdown_table
    items = list(claims)
    n = count(items)
    head = (f"## {title}\n\n{n['total']} claims: {n['holds']} hold, {n['fails']} fail, "
            f"{n['variant only']} hold only in a named variant, {n['not checked']} not "
            "checked. \"Default\" is the chapter's thesis configuration; a variant column "
            "gives the outcome in that named configuration (– = not checked there).\n\n")
    if not items:
        return head
    names = []
    for c in items:
        names += [v for v in c["variants"] if v not in names]
    rows = [[c["verdict"], f"{c['claim']} ({c['source']})", c["predicate"], _cell(c["holds"])]
            + [_cell(c["variants"].get(v)) for v in names]
            + [c["evidence"] or "", f"`{c['figure']}`" if c["figure"] else ""]
            for c in items]
    return (head + markdown_table(["verdict", "thesis claim", "checked on our runs", "default",
                                   *names, "evidence", "figure"], rows) + "\n"
            + studies_markdown(items))


def _unexplained(items: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [c for c in items if c["verdict"] != "holds" and not c.get("study")]


def studies_markdown(items: Iterable[Mapping[str, Any]]) -> str:
    """The section under the claims table: for every claim that does not hold in the default
    configuration, its verdict, the cause its study shows, the numbers and the figure (or that
    it has no study)."""
    items = [c for c in items if c["verdict"] != "holds"]
    if not items:
        return ""
    n_open = len(_unexplained(items))
    lines = [f"### Why the claims that do not hold fail\n\n{len(items)} claims do not hold in the "
             f"default configuration; a study shows the cause of {len(items) - n_open} of them"
             + (f" ({n_open} without one: the runs it needs are not in this run)" if n_open
                else "") + ".\n"]
    for c in items:
        s = c.get("study")
        if not s:
            lines.append(f"- **{c['claim']}** ({c['verdict']}; `{c['id']}`): no study in this "
                         "run.")
            continue
        ev = f" Evidence: {s['evidence']}." if s["evidence"] else ""
        fig = f" Figure: `{s['figure']}`." if s["figure"] else ""
        cause = s["cause"].rstrip()
        cause += "" if cause.endswith(".") else "."
        lines.append(f"- **{c['claim']}** ({c['verdict']}; `{c['id']}`): {cause}{ev}{fig}")
    return "\n".join(lines) + "\n"


def count_line(doc: Mapping[str, Any]) -> str | None:
    """One line for the end of ``hydrobs reproduce``: ``"claims: 9 hold, 3 fail, 1 only in a
    variant, 0 not checked (of 13)"``; None when ``doc`` (a metrics.json document) has no
    claims block."""
    block = doc.get("claims") if isinstance(doc, Mapping) else None
    if not block:
        return None
    n = block["count"]
    not_holding = n["total"] - n["holds"]
    open_ = len(_unexplained(block["items"]))
    return (f"claims: {n['holds']} hold, {n['fails']} fail, {n['variant only']} only in a "
            f"variant, {n['not checked']} not checked (of {n['total']})"
            + (f"; {not_holding - open_} of {not_holding} not holding explained by a study"
               if not_holding else ""))


def num(x: float | None, digits: int = 3) -> str:
    """A number of an evidence string with ``digits`` significant digits; "–" for None or a
    non-finite value."""
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def versus(a: float | None, b: float | None, unit: str = "", digits: int = 3) -> str:
    """``"1.14 vs 1.07 deg"`` for evidence strings (:func:`num` for each side)."""
    return f"{num(a, digits)} vs {num(b, digits)}" + (f" {unit}" if unit else "")
