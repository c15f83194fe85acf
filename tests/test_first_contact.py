"""First contact (issue 15): what a first-time reader of a chapter's outputs needs.

Fast tests on small synthetic case dicts and one tiny diverging loop: the quick flag and the
banner, metrics.csv cell for cell against metrics.json, a key for every label in the tables,
run health in metrics.json and tables.md (a flagged run marked, a diverged run shown with
where it stopped), and the thesis's figure number in every figure title. The chapter tests
(tests/test_ch2.py, test_ch3_reproduce.py, test_ch4_reproduce.py, test_ch5_reproduce.py) run
:func:`assert_first_contact` on the quick run they already make.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from hydrobs.errors import ParameterError, SimulationDivergedError
from hydrobs.report import figures, tables
from hydrobs.report.chapters import ch2 as ch2_report
from hydrobs.report.chapters import ch3 as ch3_report
from hydrobs.report.chapters import ch4 as ch4_report
from hydrobs.report.chapters import ch5 as ch5_report
from hydrobs.scenarios import ch2, ch3, ch4, ch5
from hydrobs.sim import simulate
from hydrobs.sim.metrics import health_entry

from toy_loop import PD, Osc


def _leaf(v, unit="mm"):
    return {"max": v, "mean": v / 2, "std": v / 4, "rmse": v / 1.5, "unit": unit}


def _health(status="completed", flagged=False, reason="", t_final=1.0):
    return {"status": status, "ticks": 1000, "plant_steps": 10000, "saturated_ticks": 0,
            "saturated_entries": 0, "saturated_share": 0.0, "clamped_entries": 0,
            "clamped_per_step": 0.0, "clamp_share_limit": 0.01, "saturation_share_limit": 0.5,
            "flagged": flagged, "reason": reason, "t_final_s": t_final}


def _cases():
    return {"caseA": {
        "controllers": {"Proposed": {"p_x": {"0-1 s": _leaf(2.0)}},
                        "Base": {"p_x": {"0-1 s": _leaf(3.0)}}},
        "thesis": {"Proposed": {"p_x": {"0-1 s": {"max": 1.0, "mean": None, "std": 0.5,
                                                   "rmse": None, "unit": "mm"}}}},
        "health": {"Proposed": _health(),
                   "Base": _health(flagged=True, reason="1092 clamped entries in 15000 plant "
                                                        "steps (0.0728 per step > limit 0.01)"),
                   "Wild": _health("diverged", True, "status 'diverged': state not finite",
                                   0.53)}}}


KEYS = {"caseA": "a synthetic case", "Proposed": "the proposed controller",
        "Base": "a baseline", "Wild": "a controller that diverges"}


# ------------------------------------------------------------------ quick flag and banner
def test_quick_flag_in_the_schema_and_old_documents_stay_valid(tmp_path):
    for q in (True, False):
        doc = tables.write_metrics_json(tmp_path / "m.json", "chx", _cases(), quick=q)
        assert doc["quick"] is q
        assert tables.load_metrics_json(tmp_path / "m.json")["quick"] is q
    old = tables.metrics_document("chx", _cases())          # no flag: as before
    assert "quick" not in old
    tables.validate_metrics(old)
    with pytest.raises(ParameterError, match="quick"):
        tables.validate_metrics(dict(old, quick="yes"))
    with pytest.raises(ParameterError, match="a metrics document"):
        tables.validate_metrics(dict(old, fast=True))


def test_health_block_is_validated():
    good = tables.metrics_document("chx", _cases())
    assert good["cases"]["caseA"]["health"]["Wild"]["t_final_s"] == 0.53
    bad = _cases()
    del bad["caseA"]["health"]["Base"]["flagged"]
    with pytest.raises(ParameterError, match="flagged"):
        tables.metrics_document("chx", bad)
    bad = _cases()
    bad["caseA"]["health"]["Base"]["t_final_s"] = float("nan")
    with pytest.raises(ParameterError, match="t_final_s"):
        tables.metrics_document("chx", bad)


def test_banner_opens_the_tables_in_quick_mode_only():
    text = tables.tables_markdown("chx", _cases(), title="Chapter x (quick mode)", quick=True,
                                  quick_contains="the force step at 0.3 s")
    head = text.splitlines()[:4]
    assert head[0] == "# Chapter x (quick mode)"
    assert tables.QUICK_BANNER in head
    assert "not the thesis's" in tables.QUICK_BANNER and "without `--quick`" in tables.QUICK_BANNER
    assert any("still contains the force step at 0.3 s" in h for h in head)
    full = tables.tables_markdown("chx", _cases(), title="Chapter x")
    assert "Quick mode" not in full


# ------------------------------------------------------------------------------ metrics.csv
def _json_cells(doc) -> list[tuple]:
    out = []
    for case, body in doc["cases"].items():
        for source, key in (("ours", "controllers"), ("thesis", "thesis")):
            for c, sigs in (body.get(key) or {}).items():
                for s, wins in sigs.items():
                    for w, leaf in wins.items():
                        for k in tables.STAT_KEYS:
                            if leaf.get(k) is not None:
                                out.append((doc["chapter"], case, source, c, s, w, k,
                                            float(leaf[k]), leaf["unit"]))
    return out


def _csv_cells(path) -> list[tuple]:
    with open(path, newline="", encoding="utf-8") as f:
        return [(r["chapter"], r["case"], r["source"], r["controller"], r["signal"],
                 r["window"], r["stat"], float(r["value"]), r["unit"]) for r in csv.DictReader(f)]


def test_metrics_csv_rows_equal_the_json_cells(tmp_path):
    doc = tables.write_metrics_json(tmp_path / "metrics.json", "chx", _cases(), quick=True)
    tables.write_metrics_csv(tmp_path / "metrics.csv", "chx", _cases())
    got, want = _csv_cells(tmp_path / "metrics.csv"), _json_cells(doc)
    assert got == want and len(got) == 4 + 4 + 2      # None cells of the thesis are not rows


# ------------------------------------------------------------------------------------ keys
_HEAD = re.compile(r"^## (?:Case )?`?([^`\n]+?)`?(?: \(.*\)| \u2020)?$")


def table_labels_in(text: str) -> set[str]:
    """Case headings and first-column labels of every Markdown table in ``text`` (marks of
    :func:`hydrobs.report.tables.run_label` stripped)."""
    out = set()
    rows = [ln for ln in text.splitlines() if ln.startswith("| ")]
    heads = {ln for ln in rows if ln.replace(" ", "").startswith("|Controller|")
             or ln.startswith("| Control strategies") or ln.startswith("| Run |")
             or ln.startswith("| Observer |") or ln.startswith("| Configuration |")}
    in_main = False
    for ln in text.splitlines():
        if ln.startswith("|"):
            if ln in heads:
                in_main = True
                continue
            if ln.startswith("|---"):
                continue
            if in_main:
                cell = ln.split("|")[1].strip()
                cell = re.sub(r" \((diverged|failed|interrupted) at t = .*\)$| \u2020$", "", cell)
                out.add(cell)
        else:
            in_main = False
            m = _HEAD.match(ln)
            if m:
                out.add(m.group(1))
    return out


def key_entries_in(text: str) -> dict[str, str]:
    return dict(re.findall(r"^- `([^`]+)` = (.*)$", text, flags=re.M))


def test_every_label_of_a_table_has_a_key_entry():
    text = tables.tables_markdown("chx", _cases(), keys=KEYS)
    labels, keyed = table_labels_in(text), key_entries_in(text)
    assert labels >= {"caseA", "Proposed", "Base", "Wild"}
    for lab in labels:
        assert lab in keyed and keyed[lab] != "(no description)", lab
    # a label without a description is visible, not silently dropped
    text = tables.tables_markdown("chx", _cases(), keys={})
    assert "- `Base` = (no description)" in text


@pytest.mark.parametrize("mod,labels", [
    (ch2_report, list(ch2.CASES) + [f"{c}_nostep" for c in ch2.CASES] + list(ch2.OBSERVERS)),
    (ch3_report, list(ch3.CASES) + ["quick", "calibration"] + list(ch3.CONTROLLERS)
     + list(ch3.THESIS_NAMES.values())),
    (ch4_report, ["case1", "case1m", "case2"] + list(ch4.CONTROLLERS) + list(ch4.VARIANTS)),
    (ch5_report, list(ch5.CASES) + list(ch5.CONTROLLERS) + list(ch5.VARIANTS)),
], ids=["ch2", "ch3", "ch4", "ch5"])
def test_each_chapter_keys_all_its_labels(mod, labels):
    """Full mode has more labels than the quick runs the tests make: every declared one."""
    missing = [lab for lab in labels if not mod.KEYS.get(lab)]
    assert not missing


# ------------------------------------------------------------------------------ run health
def test_flagged_run_is_marked_with_its_reason():
    text = tables.tables_markdown("chx", _cases(), keys=KEYS)
    assert "| Base \u2020 | p_x | 0-1 s |" in text
    assert "| Proposed | p_x | 0-1 s |" in text                 # healthy: no mark
    assert "\u2020 Base: 1092 clamped entries" in text
    assert "| Base | completed | 0 % | 0 | YES | 1092 clamped" in text


def test_diverged_run_is_shown_diverged_with_its_time():
    text = tables.tables_markdown("chx", _cases(), keys=KEYS)
    assert "| Wild (diverged at t = 0.53 s) | (no statistics: the run did not complete) |" in text
    assert "| Wild | diverged at t = 0.53 s |" in text           # health table
    assert not re.search(r"\| Wild \| completed", text)
    # a diverged run with (partial) statistics is marked in the main table too
    cases = _cases()
    cases["caseA"]["controllers"]["Wild"] = {"p_x": {"0-1 s": _leaf(9.0)}}
    text = tables.tables_markdown("chx", cases, keys=KEYS)
    assert "| Wild (diverged at t = 0.53 s) | p_x | 0-1 s | 9 / – |" in text


def test_health_entry_of_a_real_diverged_run():
    with pytest.raises(SimulationDivergedError) as err:
        simulate(Osc(), PD(kp=1e7), t_end=1.0, x0=np.array([0.0, 0.0]), dt_plant=1e-4,
                 dt_ctrl=1e-3)
    part = err.value.partial_result
    h = health_entry(part)
    assert h["status"] == "diverged" and h["flagged"] and "diverged" in h["reason"]
    assert 0.0 <= h["t_final_s"] < 1.0
    json.dumps(h)                                                  # small, plain JSON
    assert tables.run_label("PD", h) == f"PD (diverged at t = {h['t_final_s']:.4g} s)"
    ok = simulate(Osc(), PD(kp=4.0), t_end=0.05, x0=np.array([0.0, 0.0]), dt_plant=1e-4,
                  dt_ctrl=1e-3)
    h = health_entry(ok)
    assert h["status"] == "completed" and not h["flagged"]
    assert h["t_final_s"] == pytest.approx(0.05)
    assert tables.run_label("PD", h) == "PD"


# ---------------------------------------------------------------------------- figure titles
def _declared_titles() -> dict:
    out = {}
    out.update({f"ch2/{k}": v for k, v in ch2_report.figure_titles().items()})
    out.update({f"ch3/{k}": v for k, v in ch3_report.FIGURE_TITLES.items()})
    out.update({f"ch4/{k}": v for k, v in ch4_report.FIGURE_TITLES.items()})
    out.update({f"ch5/{k}": v for k, v in ch5_report.figure_titles().items()})
    return out


def test_every_declared_figure_title_has_a_figure_number():
    titles = _declared_titles()
    assert len(titles) == 8 + 9 + 12 + 10
    for name, title in titles.items():
        assert figures.FIG_TITLE.match(title), (name, title)
    # the thesis's own numbers where it has the figure
    assert ch5_report.figure_titles()["case2_contour.png"].startswith("Fig. 5-12d:")
    assert ch4_report.FIGURE_TITLES["case2_position.png"].startswith("Fig. 4-8:")
    assert ch3_report.FIGURE_TITLES["fig3-8_detection_<case>.png"].startswith("Fig. 3-8:")


def test_saved_png_carries_its_title(tmp_path):
    fig, ax = figures.new_figure(1, 1, title="Fig. 4-6: reference and wall")
    ax[0].plot([0, 1], [0, 1], label="a")
    figures.legend_outside(ax[0])
    figures.zoom_inset(ax[0], (0.4, 0.6), (0.4, 0.6))
    assert figures.figure_title(fig) == "Fig. 4-6: reference and wall"
    p = figures.save_figure(fig, tmp_path / "f.png")
    assert figures.png_title(p) == "Fig. 4-6: reference and wall"
    fig, _ = figures.new_figure(1, 1)
    assert figures.png_title(figures.save_figure(fig, tmp_path / "g.png")) == ""


def test_distinct_styles_differ_and_keep_coinciding_traces_visible():
    st = figures.distinct_styles(["Proposed controller", "PD-CCC", "DCC", "ESO-DCC"],
                                 on_top=("Proposed controller",))
    combos = {(str(s["ls"]), s["marker"], s["color"]) for s in st.values()}
    assert len(combos) == 4
    # the emphasized trace is wider than every other and drawn beneath them: where it
    # coincides with ESO-DCC, both show
    p = st["Proposed controller"]
    others = [s for k, s in st.items() if k != "Proposed controller"]
    assert p["lw"] >= 2.5 * max(s["lw"] for s in others)
    assert p["zorder"] < min(s["zorder"] for s in others)


# ----------------------------------------------------------- the chapters' own quick outputs
def assert_first_contact(d: Path, keys: dict, titles: dict | None = None) -> dict:
    """Checks on one chapter's output folder ``d`` of a quick run: the quick flag and the
    banner, metrics.csv equal to metrics.json cell for cell, a key for every table label, a
    health block per case with runs and a Run health table, every PNG titled with a figure
    number (and, where ``titles`` declares it, exactly that title). Returns metrics.json."""
    d = Path(d)
    doc = tables.load_metrics_json(d / "metrics.json")
    assert doc["quick"] is True
    text = (d / "tables.md").read_text(encoding="utf-8")
    assert tables.QUICK_BANNER in text.splitlines()[:4]
    assert _csv_cells(d / "metrics.csv") == _json_cells(doc)
    keyed = key_entries_in(text)
    for lab in table_labels_in(text):
        assert lab in keyed and keyed[lab] != "(no description)", lab
    assert "Run health" in text
    for case, body in doc["cases"].items():
        if body.get("controllers"):
            assert body.get("health"), case
        for label, h in (body.get("health") or {}).items():
            if h["status"] != "completed":
                assert tables.stopped_text(h) in text, (case, label)
            elif h["flagged"]:
                assert f"{tables.FLAG_MARK} {label}: {h['reason']}" in text
    pngs = sorted((d / "figures").glob("*.png"))
    assert pngs
    for p in pngs:
        title = figures.png_title(p)
        assert figures.FIG_TITLE.match(title), (p.name, title)
        if titles and p.name in titles:
            assert title == titles[p.name], p.name
    return doc
