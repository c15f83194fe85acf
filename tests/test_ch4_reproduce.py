"""Chapter 4 end to end in quick mode (what `hydrobs reproduce ch4 --quick` runs): files,
schema, and a short-horizon regression of the metrics.

Regression values: from `run_chapter(quick=True)` at commit 7f8f31f (2026-12-12), plant RK4
1e-4 s, case 1m at 1 kHz, case 2 at 5 kHz. They change only if a law, the plant or the
scenario changes: then re-derive them and say why in the commit.
"""

import json

import numpy as np
import pytest

from hydrobs.report.tables import load_metrics_json
from hydrobs.report.chapters import ch4 as ch4_report
from hydrobs.scenarios import ch4

from test_first_contact import assert_first_contact

# (case, controller, signal, window) -> max [mm]
REGRESSION_MAX_MM = {
    ("case1m", "ESOLCC", "p_x - p_ideal", "0.1-1.5 s"): 25.89,
    ("case1m", "ESOLCC", "p_y - p_ideal", "0.1-1.5 s"): 25.4582,
    ("case1m", "ESOLCC", "p_x - p_c", "0.1-1.5 s"): 17.7299,
    ("case1m", "ESOC", "p_y - p_ideal", "0.1-1.5 s"): 22.3996,
    ("case1m", "Proposed-eta5", "p_x - p_ideal", "0.1-1.5 s"): 17.9004,
    ("case1m", "Proposed-eta5", "p_y - p_c", "0.1-1.5 s"): 8.2532,
    ("case2", "Proposed", "p_y - p_ideal", "0-1.6 s"): 0.25,
    ("case2", "ESOLCC", "p_y - p_ideal", "0-1.6 s"): 0.2974,
    ("case2", "ESOC", "p_y - p_ideal", "0-1.6 s"): 32.0642,
}


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch4_quick")
    doc = ch4.run_chapter(out, quick=True, progress=False)
    return out, doc


def test_files_and_schema(quick_out):
    out, doc = quick_out
    assert doc["chapter"] == "ch4"
    assert load_metrics_json(out / "metrics.json") == doc
    md = (out / "tables.md").read_text()
    assert "p_y - p_ideal" in md and "p_y - p_c" in md
    assert "(quick mode)" in md.splitlines()[0]
    figs = {p.name for p in (out / "figures").glob("*.png")}
    for name in ("case1_contact_force.png", "case1_position.png", "case1_control.png",
                 "case2_contact_force.png", "case2_position.png", "case2_reference.png"):
        assert name in figs
    runs = {p.name for p in (out / "runs").glob("*.npz")}
    assert "case1m_esolcc.npz" in runs and "case2_proposed.npz" in runs
    ex = doc["cases"]["case1m"]["extra"]
    assert set(ex["force_estimation"]) >= {"ESOLCC", "ESOC", "Proposed-eta5"}
    json.dumps(ex)                                   # plain JSON


@pytest.mark.parametrize("key", sorted(REGRESSION_MAX_MM), ids=lambda k: "/".join(k))
def test_short_horizon_regression(quick_out, key):
    _, doc = quick_out
    case, ctrl, sig, win = key
    got = doc["cases"][case]["controllers"][ctrl][sig][win]["max"]
    assert got == pytest.approx(REGRESSION_MAX_MM[key], rel=2e-3)


def test_quick_rankings_and_thesis_eta(quick_out):
    _, doc = quick_out
    c1 = doc["cases"]["case1m"]
    # the thesis's eta = 1 loses sliding on the 10 N step: far worse than every other observer
    mx = {c: v["p_y - p_ideal"]["0.1-1.5 s"]["max"] for c, v in c1["controllers"].items()}
    # (its wind-up is chaotic: depending on round-off it diverges inside the short horizon or
    # ends far off; either way it is not a usable estimate)
    if c1["extra"]["status"]["Proposed"] == "completed":
        assert mx["Proposed"] > 3 * max(mx["ESOLCC"], mx["ESOC"], mx["Proposed-eta5"])
    else:
        assert c1["extra"]["status"]["Proposed"] == "diverged"
    rk = c1["extra"]["rankings"]["p - p_ideal | Proposed-eta5 as the proposed | 0.1-1.5 s"]
    # the proposed observer (eta = 5) has the smallest maximum on both axes (the ESOC/ESOLCC
    # order on x is within 3 % and not the thesis's, see the report)
    assert rk["x"]["order_by_max"][0] == rk["y"]["order_by_max"][0] == "Proposed-eta5"
    # case 2: ESOC (no load cells: friction read as contact force) is by far the worst
    c2 = doc["cases"]["case2"]["controllers"]
    e2 = {c: v["p_y - p_ideal"]["0-1.6 s"]["max"] for c, v in c2.items()}
    assert e2["ESOC"] > 20 * max(e2["Proposed"], e2["ESOLCC"])


def test_first_contact(quick_out):
    """Quick flag and banner, metrics.csv, keys, run health (the flagged eta = 1 run is marked
    or shown diverged), numbered figure titles."""
    out, _ = quick_out
    doc = assert_first_contact(out, ch4_report.KEYS, ch4_report.FIGURE_TITLES)
    md = (out / "tables.md").read_text()
    for cname in ("case1m", "case2"):
        h = doc["cases"][cname]["health"]
        assert set(h) == set(ch4.CONTROLLERS) | set(ch4.VARIANTS)
        for c, hc in h.items():
            if hc["status"] != "completed":
                assert f"| {c} (diverged at t = " in md
            elif hc["flagged"]:
                assert f"| {c} \u2020 |" in md


@pytest.mark.slow
def test_full_horizon_against_the_thesis(tmp_path):
    """Full runs (minutes): ours within a factor 2 of Tables 4-3 / 4-4 where the report says
    so, and the steady-contact deflection K_d^-1 F_c."""
    case = ch4.build_case("case1m")
    res = ch4.run_one(case, "Proposed-eta5")
    m = ch4.case_metrics(case, res)
    for a in "xy":
        ours = m[f"p_{a} - p_ideal"]["1-25 s"]
        mx, mu, sd = ch4.THESIS_TABLE_4_3["Proposed"][a]
        for o, t in ((ours["max"], mx), (ours["mean"], mu), (ours["std"], sd)):
            assert 0.5 < o / t < 2.0
    sd = ch4_report.steady_deflection_check(case, res)
    assert np.max(np.abs(sd["difference_mm"])) < 0.01
