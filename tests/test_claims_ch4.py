"""Chapter 4's claims table (hydrobs.report.chapters.ch4.claims) on small synthetic ``cases``
dicts: every predicate both ways, the not-checked path (a diverged run), the named variants and
the block's validity; plus the control-signal statistics the Fig. 4-5 claims read. No
simulation."""

import copy
from types import SimpleNamespace

import numpy as np
import pytest

from hydrobs.report.claims import claims_block, validate_claims
from hydrobs.report.tables import metrics_document
from hydrobs.report.chapters import ch4 as ch4_report
from hydrobs.scenarios import ch4

W1, W2, W2S = "1-25 s", "0-8 s", "0.5-8 s"
C1_CTRLS = ("Proposed", "ESOLCC", "ESOC", "Proposed-eta5")


def _leaf(mx, mean, std):
    return {"max": mx, "mean": mean, "std": std, "rmse": float(np.hypot(mean, std)),
            "unit": "mm"}


def _case1m():
    """Case 1 where every claim holds: Proposed (and eta5) < ESOLCC < ESOC everywhere."""
    level = {"Proposed": 1.0, "Proposed-eta5": 1.5, "ESOLCC": 2.0, "ESOC": 3.0}
    ctrl = {c: {f"p_{a} - p_ideal": {W1: _leaf(10 * v, 0.5 * v, 2 * v)} for a in "xy"}
            for c, v in level.items()}
    for c, v in level.items():
        for a in "xy":
            ctrl[c][f"p_{a} - p_c"] = {W1: _leaf(5 * v, 0.2 * v, v)}
    rms = {"Proposed": 0.5, "Proposed-eta5": 0.55, "ESOLCC": 0.8, "ESOC": 1.0}
    t5 = {"Proposed": 0.3, "Proposed-eta5": 0.35, "ESOLCC": 0.5, "ESOC": 0.9}
    fe = {c: {a: {"rms_N": rms[c], "peak_N": 10.0, "t5_after_5s": t5[c],
                  "t5_after_15s": t5[c]} for a in "xy"} for c in C1_CTRLS}
    sd = {c: {"window_s": [14.0, 15.0], "deflection_mm": [-100.0, 100.0],
              "K_d^-1 F_c_mm": [-100.0, 100.0], "F_c_N": [-10.0, 10.0],
              "difference_mm": [0.0, 0.0]} for c in C1_CTRLS}
    peak = {"Proposed": 5.0, "Proposed-eta5": 5.5, "ESOLCC": 4.0, "ESOC": 3.0}
    rdiff = {"Proposed": 0.1, "Proposed-eta5": 0.12, "ESOLCC": None, "ESOC": 0.5}
    steady = {"Proposed": 0.2, "Proposed-eta5": 0.201, "ESOLCC": 0.2, "ESOC": 0.25}
    cs = {c: {v: {"peak_abs_V_after_5s": peak[c], "peak_abs_V_after_15s": peak[c],
                  "steady_mean_V": steady[c], "rms_diff_vs_ESOLCC_V": rdiff[c]}
              for v in ch4_report.VALVES} for c in C1_CTRLS}
    return {"controllers": ctrl, "thesis": {},
            "extra": {"status": {c: "completed" for c in C1_CTRLS}, "diverged_at_s": {},
                      "force_estimation": fe, "steady_deflection": sd, "control_signals": cs,
                      "setup": {"t_on": 5.0, "t_off": 15.0}, "window_s": [1.0, 25.0]}}


def _case2():
    """Case 2 where every claim holds (the mean order as printed: ESOLCC < Proposed)."""
    stats = {"Proposed": (0.17, 0.015, 0.020), "Proposed-eta5": (0.16, 0.016, 0.021),
             "ESOLCC": (0.19, 0.013, 0.028), "ESOC": (8.0, 1.7, 2.7)}
    ctrl = {c: {"p_y - p_ideal": {W2: _leaf(*s), W2S: _leaf(*s)},
                "p_y - p_c": {W2: _leaf(*s), W2S: _leaf(*s)}} for c, s in stats.items()}
    free = {"Proposed": 0.01, "Proposed-eta5": 0.01, "ESOLCC": 0.01, "ESOC": 1.0}
    cont = {"Proposed": 0.04, "Proposed-eta5": 0.05, "ESOLCC": 0.1, "ESOC": 0.3}
    fe = {c: {"y": {"rms_N": 0.1, "peak_N": 1.0},
              "y_free_motion": {"rms_N": free[c], "peak_N": 1.0},
              "y_contact": {"rms_N": cont[c], "peak_N": 1.0}} for c in stats}
    sd = {c: {"window_s": [7.0, 8.0], "deflection_mm": [0.0, 20.0],
              "K_d^-1 F_c_mm": [0.0, 20.0], "F_c_N": [0.0, 2.0],
              "difference_mm": [0.0, 0.0]} for c in stats}
    return {"controllers": ctrl, "thesis": {},
            "extra": {"status": {c: "completed" for c in stats}, "diverged_at_s": {},
                      "force_estimation": fe, "steady_deflection": sd, "control_signals": {},
                      "setup": {}, "window_s": [0.0, 8.0]}}


def base():
    return {"case1m": _case1m(), "case2": _case2()}


def by_id(cases, quick=False):
    return {c["id"]: c for c in ch4_report.claims(cases, quick=quick)}


def diverge(cases, case, ctrl, at=7.4):
    ex = cases[case]["extra"]
    ex["status"][ctrl] = "diverged"
    ex["diverged_at_s"][ctrl] = at
    cases[case]["controllers"].pop(ctrl, None)
    for k in ("force_estimation", "steady_deflection", "control_signals"):
        ex[k].pop(ctrl, None)
    return cases


def _set(path):
    """A mutation: set ``cases[path[0]][path[1]]...[path[-2]] = path[-1]``."""
    def f(cases):
        d = cases
        for k in path[:-2]:
            d = d[k]
        d[path[-2]] = path[-1]
    return f


F1, F2 = ("case1m", "extra", "force_estimation"), ("case2", "extra", "force_estimation")
C1, C2 = ("case1m", "controllers"), ("case2", "controllers")
U1 = ("case1m", "extra", "control_signals")

#: claim id -> a mutation of the all-holds cases that makes exactly that predicate false in
#: the default configuration
BREAK = {
    "c1.force.loadcell_observers_good": _set(F1 + ("Proposed", "x", "t5_after_5s", 1.5)),
    "c1.force.esmo_fastest_at_steps": _set(F1 + ("ESOLCC", "y", "t5_after_15s", 0.2)),
    "c1.force.esoc_worst": _set(F1 + ("ESOC", "x", "rms_N", 0.7)),
    "c1.force.esoc_converges_in_steady_state": _set(F1 + ("ESOC", "y", "t5_after_5s", None)),
    "c1.admittance.steady_deflection": _set(("case1m", "extra", "steady_deflection", "ESOLCC",
                                             "difference_mm", [0.0, 2.0])),
    "c1.tracking.proposed_best": _set(C1 + ("Proposed", "p_x - p_ideal", W1, "mean", 2.5)),
    "c1.tracking.esoc_worst": _set(C1 + ("ESOC", "p_y - p_ideal", W1, "std", 1.5)),
    "c1.control.loadcell_signals_similar": _set(U1 + ("Proposed", "hip",
                                                      "rms_diff_vs_ESOLCC_V", 0.6)),
    "c1.control.proposed_larger_in_transient": _set(U1 + ("Proposed", "knee",
                                                          "peak_abs_V_after_15s", 3.0)),
    "c1.control.same_in_steady_state": _set(U1 + ("Proposed", "hip", "steady_mean_V", 0.3)),
    "c2.force.esoc_error_in_free_motion": _set(F2 + ("ESOC", "y_free_motion", "rms_N", 0.05)),
    "c2.force.all_track_contact": _set(F2 + ("ESOC", "y_contact", "rms_N", 0.5)),
    "c2.force.esmo_best_in_contact": _set(F2 + ("Proposed", "y_contact", "rms_N", 0.2)),
    "c2.tracking.proposed_best": _set(C2 + ("Proposed", "p_y - p_ideal", W2, "std", 0.03)),
    "c2.table4_4.max_order": _set(C2 + ("ESOLCC", "p_y - p_ideal", W2, "max", 0.16)),
    "c2.table4_4.mean_order": _set(C2 + ("Proposed", "p_y - p_ideal", W2, "mean", 0.012)),
    "c2.table4_4.std_order": _set(C2 + ("ESOC", "p_y - p_ideal", W2, "std", 0.025)),
}


def test_every_claim_has_a_breaking_case():
    assert set(by_id(base())) == set(BREAK)


def test_all_hold_on_the_all_holds_cases():
    got = by_id(base())
    for cid, c in got.items():
        assert c["holds"] is True, (cid, c["evidence"])
        assert c["verdict"] == "holds"
        assert all(v is True for v in c["variants"].values()), (cid, c["variants"])


@pytest.mark.parametrize("cid", sorted(BREAK))
def test_each_predicate_fails_when_broken(cid):
    cases = base()
    BREAK[cid](cases)
    c = by_id(cases)[cid]
    assert c["holds"] is False, c["evidence"]


def test_esmo_fastest_needs_proposed_to_settle_but_not_the_others():
    cases = base()
    _set(F1 + ("ESOC", "x", "t5_after_5s", None))(cases)     # ESOC never settles: still fine
    assert by_id(cases)["c1.force.esmo_fastest_at_steps"]["holds"] is True
    _set(F1 + ("Proposed", "x", "t5_after_5s", None))(cases)
    assert by_id(cases)["c1.force.esmo_fastest_at_steps"]["holds"] is False


def test_loadcell_good_threshold_is_inclusive_at_the_bound():
    cases = base()
    _set(F1 + ("ESOLCC", "y", "t5_after_15s", ch4_report.T5_GOOD_S))(cases)
    assert by_id(cases)["c1.force.loadcell_observers_good"]["holds"] is True
    _set(F1 + ("ESOLCC", "y", "t5_after_15s", ch4_report.T5_GOOD_S * 1.01))(cases)
    assert by_id(cases)["c1.force.loadcell_observers_good"]["holds"] is False


def test_diverged_proposed_is_not_checked_and_the_variant_decides():
    cases = diverge(base(), "case1m", "Proposed")
    got = by_id(cases)
    for cid, c in got.items():
        if not cid.startswith("c1."):
            assert c["holds"] is True
            continue
        if cid == "c1.force.esoc_converges_in_steady_state":     # ESOC only
            assert c["holds"] is True and c["variants"] == {}
            continue
        assert c["holds"] is None, cid
        assert "Proposed diverged at 7.4 s" in c["evidence"]
        assert c["variants"] == {"Proposed-eta5": True}, (cid, c["variants"])
        assert c["verdict"] == "variant only"
    # the variant failing too: "fails"; the variant diverged as well: "not checked"
    BREAK["c1.tracking.esoc_worst"](cases)       # ESOC's y std below eta5's
    assert by_id(cases)["c1.tracking.esoc_worst"]["verdict"] == "fails"
    cases = diverge(cases, "case1m", "Proposed-eta5", at=3.0)
    got = by_id(cases)
    assert got["c1.tracking.proposed_best"]["verdict"] == "not checked"
    assert "Proposed-eta5 diverged at 3 s" in got["c1.tracking.proposed_best"]["evidence"]


def test_esolcc_diverged_is_not_checked_in_every_configuration():
    cases = diverge(base(), "case2", "ESOLCC")
    got = by_id(cases)
    for cid, c in got.items():
        if cid.startswith("c2."):
            assert c["verdict"] == "not checked", cid
            assert all(v is None for v in c["variants"].values())


def test_missing_case_is_not_checked():
    cases = base()
    del cases["case2"]
    got = by_id(cases)
    assert all(c["verdict"] == "not checked" for k, c in got.items() if k.startswith("c2."))
    assert all(c["verdict"] == "holds" for k, c in got.items() if k.startswith("c1."))


def test_case2_window_variant():
    """The whole-run maximum set by the start-up transient: fails by default, holds from
    CASE2_SETTLE on (the "after start-up" variant)."""
    cases = base()
    _set(C2 + ("Proposed", "p_y - p_ideal", W2, "max", 0.25))(cases)
    _set(C2 + ("Proposed-eta5", "p_y - p_ideal", W2, "max", 0.25))(cases)
    got = by_id(cases)
    for cid in ("c2.tracking.proposed_best", "c2.table4_4.max_order"):
        c = got[cid]
        assert c["holds"] is False
        assert c["variants"] == {"Proposed-eta5": False, "after start-up": True}
        assert c["verdict"] == "variant only"
        assert W2S in c["evidence"]
    # the force claims do not depend on the window: no window variant
    assert set(got["c2.force.esmo_best_in_contact"]["variants"]) == {"Proposed-eta5"}
    assert set(got["c1.tracking.proposed_best"]["variants"]) == {"Proposed-eta5"}


def test_eta5_variant_replaces_the_proposed_controller():
    cases = base()
    _set(F2 + ("Proposed-eta5", "y_contact", "rms_N", 0.2))(cases)
    c = by_id(cases)["c2.force.esmo_best_in_contact"]
    assert c["holds"] is True and c["variants"]["Proposed-eta5"] is False
    assert "Proposed-eta5 0.2" in c["evidence"]


def test_quick_runs_without_steady_windows_are_not_checked():
    cases = base()
    for c in C1_CTRLS:
        cases["case1m"]["extra"]["steady_deflection"][c] = None
        for v in ch4_report.VALVES:
            cases["case1m"]["extra"]["control_signals"][c][v]["steady_mean_V"] = None
    got = by_id(cases, quick=True)
    assert got["c1.admittance.steady_deflection"]["verdict"] == "not checked"
    assert got["c1.control.same_in_steady_state"]["verdict"] == "not checked"
    assert all("[quick horizons]" in c["evidence"] for c in got.values())
    assert "[quick horizons]" not in by_id(base())["c1.tracking.proposed_best"]["evidence"]


def test_old_metrics_without_control_signals_are_not_checked():
    cases = base()
    del cases["case1m"]["extra"]["control_signals"]
    got = by_id(cases)
    for cid in ("c1.control.loadcell_signals_similar", "c1.control.proposed_larger_in_transient",
                "c1.control.same_in_steady_state"):
        assert got[cid]["verdict"] == "not checked"


def test_block_validates_and_entries_are_complete():
    for cases in (base(), diverge(base(), "case1m", "Proposed")):
        items = ch4_report.claims(cases)
        block = claims_block(items)
        validate_claims(block)
        doc = metrics_document("ch4", cases, quick=False, claims=items)
        assert doc["claims"]["count"]["total"] == len(BREAK)
        for c in items:
            assert c["source"].startswith("sec. 4.4.3.")
            assert c["figure"] is None or c["figure"] in ch4_report.FIGURE_TITLES
            assert c["evidence"]


def test_claims_do_not_modify_the_cases():
    cases = base()
    before = copy.deepcopy(cases)
    ch4_report.claims(cases)
    assert cases == before


# ------------------------------------------------------- the control-signal statistics
def _run(t, u, status="completed"):
    return SimpleNamespace(t=np.asarray(t), u=np.asarray(u), status=status)


def test_control_signal_report_numbers():
    case = ch4.build_case("case1m")          # steps at 5 s and 15 s, window 1-25 s
    t = np.arange(0.0, 25.0 + 1e-9, 0.01)
    u_ref = np.zeros((t.size, 2))
    u_ref[:, 0] = 1.0
    u = u_ref.copy()
    u[(t >= 5.0) & (t < 5.2), 1] = -3.0        # inside the transient window after 5 s
    u[(t >= 5.6) & (t < 5.7), 1] = 9.0         # after it: not counted
    u[(t >= 14.0) & (t < 15.0), 0] = 2.0       # the steady window (last second before 15 s)
    rep = ch4_report.control_signal_report(case, {"ESOLCC": _run(t, u_ref),
                                                  "Proposed": _run(t, u),
                                                  "ESOC": _run(t[:10], u[:10], "diverged")})
    assert set(rep) == {"ESOLCC", "Proposed"}
    knee = rep["Proposed"]["knee"]
    assert knee["peak_abs_V_after_5s"] == pytest.approx(3.0)
    assert knee["peak_abs_V_after_15s"] == pytest.approx(0.0)
    assert rep["Proposed"]["hip"]["steady_mean_V"] == pytest.approx(2.0)
    assert rep["ESOLCC"]["hip"]["steady_mean_V"] == pytest.approx(1.0)
    assert rep["ESOLCC"]["hip"]["rms_diff_vs_ESOLCC_V"] is None
    win = (t >= 1.0) & (t <= 25.0)
    d = u[win, 1] - u_ref[win, 1]
    assert knee["rms_diff_vs_ESOLCC_V"] == pytest.approx(np.sqrt(np.mean(d ** 2)))
    assert rep["Proposed"]["hip"]["rms_diff_vs_ESOLCC_V"] == pytest.approx(
        np.sqrt(np.mean((u[win, 0] - 1.0) ** 2)))


def test_control_signal_report_quick_and_no_steps():
    q = ch4.build_case("case1m", quick=True)      # 0.7 s of force: no steady window
    t = np.arange(0.0, q.t_end + 1e-9, 0.001)
    u = np.ones((t.size, 2))
    rep = ch4_report.control_signal_report(q, {"ESOLCC": _run(t, u),
                                               "Proposed": _run(t[:-1], u[:-1])})
    assert rep["Proposed"]["hip"]["steady_mean_V"] is None
    assert rep["Proposed"]["hip"]["rms_diff_vs_ESOLCC_V"] is None     # different time axes
    assert rep["Proposed"]["hip"]["peak_abs_V_after_0.3s"] == pytest.approx(1.0)
    assert ch4_report.control_signal_report(ch4.build_case("case2", quick=True), {}) == {}


def test_the_claims_section_is_keyed_for_a_first_reader():
    from test_first_contact import key_entries_in, table_labels_in
    from hydrobs.report.claims import claims_markdown
    from hydrobs.report.tables import keys_markdown
    text = claims_markdown(ch4_report.claims(base())) + "\n" + keys_markdown(
        ["Thesis claims", *ch4_report.CLAIM_VARIANTS], ch4_report.KEYS)
    keyed = key_entries_in(text)
    assert "Thesis claims" in table_labels_in(text)
    for lab in ["Thesis claims", *ch4_report.CLAIM_VARIANTS]:
        assert keyed.get(lab, "(no description)") != "(no description)", lab
