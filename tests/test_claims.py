"""The claims layer (hydrobs.report.claims): verdicts, the metrics.json block, its checks, the
tables.md section and the count line of ``hydrobs reproduce``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.report import claims as C
from hydrobs.report.tables import load_metrics_json, metrics_document, write_metrics_json

LEAF = {"max": 1.0, "mean": 0.5, "std": 0.2, "rmse": 0.6, "unit": "deg"}
CASES = {"a": {"controllers": {"FTC": {"joint1": {"healthy": LEAF}}}}}


@pytest.mark.parametrize("holds, variants, expected", [
    (True, {}, "holds"),
    (True, {"v": False}, "holds"),
    (False, {}, "fails"),
    (False, {"v": False, "w": None}, "fails"),
    (False, {"v": True}, "variant only"),
    (None, {"v": True}, "variant only"),
    (None, {"v": False}, "fails"),
    (None, {}, "not checked"),
    (None, {"v": None}, "not checked"),
    (np.bool_(True), None, "holds"),
    (np.bool_(False), {"v": np.bool_(True)}, "variant only"),
])
def test_verdict(holds, variants, expected):
    assert C.verdict(holds, variants) == expected
    assert C.claim("x", "a claim", "sec. 1", "a check", holds,
                   variants=variants)["verdict"] == expected


@pytest.mark.parametrize("bad", [1, 0.0, "yes", [True]])
def test_outcomes_are_true_false_or_none(bad):
    with pytest.raises(ParameterError, match="True, False or None"):
        C.claim("x", "a claim", "sec. 1", "a check", bad)
    with pytest.raises(ParameterError, match="variants"):
        C.claim("x", "a claim", "sec. 1", "a check", True, variants={"v": bad})


@pytest.mark.parametrize("field", ["id", "claim", "source", "predicate"])
def test_claim_texts_are_required(field):
    kw = {"id": "x", "claim": "c", "source": "s", "predicate": "p"}
    kw[field] = " "
    with pytest.raises(ParameterError, match=field):
        C.claim(kw["id"], kw["claim"], kw["source"], kw["predicate"], True)


def _items():
    return [C.claim("a", "A beats B", "sec. 3.5.3", "RMSE A < B", True, evidence="1 vs 2 deg",
                    figure="figures/x.png"),
            C.claim("b", "B beats C", "sec. 3.5.3", "RMSE B < C", False, variants={"v": True}),
            C.claim("c", "C is bounded", "sec. 3.5.3", "max C < 1", False, variants={"v": False,
                                                                                      "w": None}),
            C.claim("d", "D detected", "sec. 3.5.3", "delay < 1 s", None)]


def test_count_block_and_round_trip(tmp_path):
    n = C.count(_items())
    assert n == {"holds": 1, "fails": 1, "variant only": 1, "not checked": 1, "total": 4}
    doc = write_metrics_json(tmp_path / "metrics.json", "ch3", CASES, quick=True,
                             claims=_items())
    assert list(doc) == ["chapter", "quick", "cases", "claims"]
    back = load_metrics_json(tmp_path / "metrics.json")
    assert back["claims"]["count"] == n and back["claims"]["items"][1]["variants"] == {"v": True}
    assert C.count_line(back) == ("claims: 1 hold, 1 fail, 1 only in a variant, 1 not checked "
                                  "(of 4); 0 of 3 not holding explained by a study")
    assert C.count_line(metrics_document("ch3", CASES)) is None
    assert "claims" not in metrics_document("ch3", CASES)


def test_block_refuses_what_does_not_add_up():
    with pytest.raises(ParameterError, match="unique"):
        C.claims_block(_items() + _items()[:1])
    block = C.claims_block(_items())
    bad = json.loads(json.dumps(block))
    bad["items"][0]["verdict"] = "fails"           # does not follow from holds = True
    with pytest.raises(ParameterError, match="does not follow"):
        C.validate_claims(bad)
    bad = json.loads(json.dumps(block))
    bad["count"]["holds"] = 3
    with pytest.raises(ParameterError, match="does not count"):
        C.validate_claims(bad)
    bad = json.loads(json.dumps(block))
    del bad["items"][2]["evidence"]
    with pytest.raises(ParameterError, match="exactly the keys"):
        C.validate_claims(bad)
    bad = json.loads(json.dumps(block))
    bad["items"][3]["verdict"] = "maybe"
    with pytest.raises(ParameterError, match="one of"):
        C.validate_claims(bad)
    doc = metrics_document("ch3", CASES, claims=_items())
    doc["claims"]["count"]["total"] = 5
    from hydrobs.report.tables import validate_metrics
    with pytest.raises(ParameterError, match="does not count"):
        validate_metrics(doc)


def test_markdown_lists_every_claim_with_its_variants():
    md = C.claims_markdown(_items())
    assert md.startswith("## Thesis claims\n\n4 claims: 1 hold, 1 fail, 1 hold only in a named "
                         "variant, 1 not checked.")
    header = next(line for line in md.splitlines() if line.startswith("| verdict"))
    assert [h.strip() for h in header.strip("|").split("|")] == [
        "verdict", "thesis claim", "checked on our runs", "default", "v", "w", "evidence",
        "figure"]
    rows = [line for line in md.splitlines() if line.startswith("| ") and "sec. 3.5.3" in line]
    assert len(rows) == 4
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert cells[0][:4] == ["holds", "A beats B (sec. 3.5.3)", "RMSE A < B", "yes"]
    assert cells[0][-2:] == ["1 vs 2 deg", "`figures/x.png`"]
    assert cells[1][0] == "variant only" and cells[1][3:6] == ["no", "yes", "–"]
    assert cells[2][3:6] == ["no", "no", "–"] and cells[3][3] == "–"
    assert C.claims_markdown([]).startswith("## Thesis claims\n\n0 claims")


def test_versus_and_num():
    assert C.versus(1.1423, 1.07, "deg") == "1.14 vs 1.07 deg"
    assert C.versus(None, float("nan")) == "– vs –"
    assert C.num(0.000123456) == "0.000123" and C.num(12345.6, 2) == "1.2e+04"
    assert C.num(None) == "–" and C.num(float("inf")) == "–"


def test_reproduce_prints_the_claims_count(tmp_path):
    from hydrobs.cli import _claims_line
    write_metrics_json(tmp_path / "metrics.json", "ch3", CASES, claims=_items())
    assert _claims_line(tmp_path).startswith("claims: 1 hold, 1 fail")
    assert _claims_line(tmp_path / "nowhere") is None
    (tmp_path / "metrics.json").write_text("{not json")
    assert _claims_line(tmp_path) is None


# ----------------------------------------------------------------------------- studies
def _studies():
    return {"b": lambda k: C.study(f"cause of b ({k})", "3 vs 4 deg", "figures/b.png"),
            "c": lambda k: None,                       # its runs are not there
            "a": lambda k: pytest.fail("a holds: its study must not run")}


def test_explain_attaches_a_study_to_each_claim_that_does_not_hold():
    items = C.explain(_items(), _studies(), "k")
    by = {c["id"]: c for c in items}
    assert by["a"]["study"] is None                    # holds
    assert by["b"]["study"] == {"cause": "cause of b (k)", "evidence": "3 vs 4 deg",
                                "figure": "figures/b.png"}
    assert by["c"]["study"] is None and by["d"]["study"] is None     # none given / no fn
    assert all(c["study"] is None for c in _items())   # explain copies, never mutates
    block = C.claims_block(items)
    assert C.count_line({"claims": block}).endswith("; 1 of 3 not holding explained by a study")
    md = C.claims_markdown(items)
    sec = md.split("### Why the claims that do not hold fail", 1)[1]
    assert ("3 claims do not hold in the default configuration; a study shows the cause of 1 "
            "of them (2 without one") in sec
    assert ("- **B beats C** (variant only; `b`): cause of b (k). Evidence: 3 vs 4 deg. "
            "Figure: `figures/b.png`.") in sec
    assert "- **C is bounded** (fails; `c`): no study in this run." in sec
    assert "A beats B" not in sec
    only_holding = [_items()[0]]
    assert "Why the claims" not in C.claims_markdown(only_holding)
    assert C.count_line({"claims": C.claims_block(only_holding)}).endswith("(of 1)")


def test_studies_are_checked():
    with pytest.raises(ParameterError, match="cause"):
        C.study(" ")
    with pytest.raises(ParameterError, match="evidence"):
        C.study("a cause", evidence=3)
    with pytest.raises(ParameterError, match="figure"):
        C.study("a cause", figure="")
    with pytest.raises(ParameterError, match="not a study"):
        C.explain(_items(), {"b": lambda: "a bare string"})
    block = C.claims_block(C.explain(_items(), _studies(), "k"))
    bad = json.loads(json.dumps(block))
    bad["items"][0]["study"] = {"cause": "x", "evidence": "", "figure": None}
    with pytest.raises(ParameterError, match="holds, so it has no study"):
        C.validate_claims(bad)
    bad = json.loads(json.dumps(block))
    bad["items"][1]["study"] = {"cause": "", "evidence": "", "figure": None}
    with pytest.raises(ParameterError, match="non-empty cause"):
        C.validate_claims(bad)
    bad = json.loads(json.dumps(block))
    del bad["items"][1]["study"]
    with pytest.raises(ParameterError, match="exactly the keys"):
        C.validate_claims(bad)
