"""Chapter 4's claims table (hydrobs.report.chapters.ch4.claims) on small synthetic ``cases``
dicts: every predicate both ways, the not-checked path (a diverged run), the named variants and
the block's validity; plus the control-signal statistics the Fig. 4-5 claims read. No
simulation."""

import copy
from types import SimpleNamespace

import numpy as np
import pytest

from hydrobs.errors import ParameterError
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


# ------------------------------------------------ the studies of the claims that fail
STEP_KEYS = ("5", "15")


def _split_entry(f_tr, f_rest, share, a_max_tr, a_max_rest, a_rms_tr, a_share, mean_rest,
                 t_half=0.1, inner=10.0):
    ax = {"force_rms_N": {"transient": f_tr, "rest": f_rest},
          "force_sumsq_share_transient": share,
          "admittance_max_mm": {"transient": a_max_tr, "rest": a_max_rest},
          "admittance_rms_mm": {"transient": a_rms_tr, "rest": 1.0},
          "admittance_mean_part_mm": {"transient": 1.0, "rest": mean_rest},
          "admittance_sumsq_share_transient": a_share}
    return {"transient_s": 1.0, "steps_s": [5.0, 15.0], "x": dict(ax), "y": dict(ax),
            "after_steps": {k: {"t_half_s": {"x": t_half, "y": t_half},
                                "max_inner_mm": {"x": inner, "y": inner}} for k in STEP_KEYS}}


def failing():
    """Synthetic cases where every claim that fails in the full run fails the same way: the
    thesis's Proposed diverged on case1m, ESOC not the worst on x, the valve peaks of the
    variant below ESOLCC's, ESOC's contact-phase error large, case 2's whole-run max set at
    start-up, the mean order as in our runs; with the blocks the studies read."""
    cases = diverge(base(), "case1m", "Proposed", at=7.39)
    e1, e2 = cases["case1m"]["extra"], cases["case2"]["extra"]
    e1["sliding_condition"] = {"x4_jump_rad_per_s2": 110.26, "controllers": {
        "Proposed": {"omega_e1": 20.0, "eta": 1.0, "capacity_rad_per_s2": 40.0,
                     "satisfied": False},
        "Proposed-eta5": {"omega_e1": 20.0, "eta": 5.0, "capacity_rad_per_s2": 200.0,
                          "satisfied": True}}}
    e1["sliding"] = {"Proposed": {"max_x2_tilde_after_steps_rad_per_s": {"5": 9.65},
                                  "kept": False},
                     "Proposed-eta5": {"max_x2_tilde_rad_per_s": 2.1, "kept": True}}
    # ESOC's force RMS on x below ESOLCC's; its transient smaller, its rest 3x larger
    _set(F1 + ("ESOC", "x", "rms_N", 0.7))(cases)
    e1["step_split"] = {
        "ESOC": _split_entry(3.39, 0.0738, 0.995, 25.1, 9.07, 14.6, 0.901, 0.868,
                             t_half=0.15, inner=17.4),
        "ESOLCC": _split_entry(3.45, 0.0245, 0.999, 25.9, 10.8, 15.3, 0.941, 0.249,
                               t_half=0.16, inner=17.7),
        "Proposed-eta5": _split_entry(2.67, 0.0134, 0.999, 17.9, 6.3, 11.2, 0.96, 0.152,
                                      t_half=0.09, inner=8.55)}
    # ESOC's x max and std below ESOLCC's (its mean above)
    for s, v in (("max", 18.0), ("std", 3.9)):
        _set(C1 + ("ESOC", "p_x - p_ideal", W1, s, v))(cases)
    # the valve peaks of the variant below ESOLCC's
    for v in ch4_report.VALVES:
        for k in STEP_KEYS:
            _set(U1 + ("Proposed-eta5", v, f"peak_abs_V_after_{k}s", 3.5))(cases)
    # case 2: ESOC's contact-phase error = the friction at the foot; contact at 6.44 s
    _set(F2 + ("ESOC", "y_contact", "rms_N", 1.92))(cases)
    e2["contact_friction"] = {c: {"reference_reaches_wall_s": 4.0, "first_contact_s": 4.0,
                                  "force_rms_contact_phase_N": 0.04,
                                  "force_rms_after_first_contact_N": 0.04,
                                  "mean_estimate_before_touch_N": None,
                                  "friction_at_foot_rms_N": 1.4,
                                  "error_minus_friction_rms_N": 1.4}
                              for c in ("Proposed", "ESOLCC", "Proposed-eta5")}
    e2["contact_friction"]["ESOC"] = {
        "reference_reaches_wall_s": 4.0, "first_contact_s": 6.44,
        "force_rms_contact_phase_N": 1.92, "force_rms_after_first_contact_N": 0.288,
        "mean_estimate_before_touch_N": 2.42, "friction_at_foot_rms_N": 1.92,
        "error_minus_friction_rms_N": 0.0094}
    # case 2: Proposed's whole-run max (at start-up) above ESOLCC's; below from 0.5 s on
    for c in ("Proposed", "Proposed-eta5"):
        _set(C2 + (c, "p_y - p_ideal", W2, "max", 0.25))(cases)
        _set(C2 + (c, "p_y - p_ideal", W2S, "max", 0.08))(cases)
    _set(C2 + ("ESOLCC", "p_y - p_ideal", W2, "max", 0.248))(cases)
    _set(C2 + ("ESOLCC", "p_y - p_ideal", W2S, "max", 0.108))(cases)
    e2["peak_time_s"] = {c: {"y": 0.02} for c in ("Proposed", "ESOLCC", "Proposed-eta5")}
    e2["peak_time_s"]["ESOC"] = {"y": 5.0}
    for c, m in (("Proposed", 0.00855), ("Proposed-eta5", 0.0114), ("ESOLCC", 0.014)):
        for w in (W2, W2S):
            _set(C2 + (c, "p_y - p_ideal", w, "mean", m))(cases)
    return cases


def _study(cases, cid):
    return ch4_report.STUDIES[cid](cases)


def test_every_study_id_is_a_claim_id():
    assert set(ch4_report.STUDIES) <= set(BREAK)


def test_every_non_holding_claim_gets_a_study_and_holding_ones_none():
    got = by_id(failing())
    not_holding = {cid for cid, c in got.items() if c["verdict"] != "holds"}
    assert not_holding == set(ch4_report.STUDIES)        # the 13 of the full run
    for cid, c in got.items():
        if c["verdict"] == "holds":
            assert c["study"] is None, cid
        else:
            assert c["study"] and c["study"]["cause"].strip(), cid
    validate_claims(claims_block(list(got.values())))
    assert all(c["study"] is None for c in by_id(base()).values())


def test_sliding_study_names_the_bound_and_the_claims_own_numbers():
    cases = failing()
    first = ch4_report.SLIDING_CLAIMS[0]
    s = _study(cases, first)                        # the first carries the condition in full
    assert "diverges at 7.39 s" in s["cause"] and "= 40 rad/s^2" in s["cause"]
    assert "110 rad/s^2" in s["cause"] and "holds in Proposed-eta5" in s["cause"]
    assert "9.65 rad/s" in s["evidence"] and "2.1 vs eta 5" in s["evidence"]
    s = _study(cases, "c1.tracking.proposed_best")  # the others refer to it
    assert "diverges at 7.39 s" in s["cause"] and f"the study of `{first}`" in s["cause"]
    assert "holds in Proposed-eta5" in s["cause"] and "110 rad/s^2" not in s["cause"]
    assert "x max: Proposed-eta5 15" in s["evidence"]              # the claim's own numbers
    assert "9.65 rad/s" not in s["evidence"]
    s2 = _study(cases, "c1.control.same_in_steady_state")
    assert "mean u before the release" in s2["evidence"]
    assert "x max" not in s2["evidence"]
    # the cause absent: the thesis's Proposed completed
    cases["case1m"]["extra"]["status"]["Proposed"] = "completed"
    assert _study(cases, "c1.tracking.proposed_best") is None


def test_esoc_force_study_splits_transients_and_rest():
    cases = failing()
    s = _study(cases, "c1.force.esoc_worst")
    assert "on x" in s["cause"] and "99.5 %" in s["cause"] and "3.39 vs 3.45 N" in s["cause"]
    assert "3x ESOLCC's" in s["cause"] and "0.0738 vs 0.0245 N" in s["cause"]
    assert "on y" not in s["cause"]                   # y holds: ESOC's RMS is the largest there
    # the cause absent: ESOC's transient larger than ESOLCC's
    cases["case1m"]["extra"]["step_split"]["ESOC"]["x"]["force_rms_N"]["transient"] = 4.0
    assert "does not explain" in _study(cases, "c1.force.esoc_worst")["cause"]
    assert _study(base(), "c1.force.esoc_worst") is None          # no split in the runs


def test_esoc_tracking_study_names_the_failing_columns():
    cases = failing()
    s = _study(cases, "c1.tracking.esoc_worst")
    assert "on x the max and std" in s["cause"] and "3.5x ESOLCC's" in s["cause"]
    assert "90.1 % / 94.1 %" in s["cause"]
    assert "max 25.1 vs 25.9 mm" in s["evidence"]
    cases["case1m"]["extra"]["step_split"]["ESOC"]["x"]["admittance_mean_part_mm"]["rest"] = 0.1
    assert "does not explain" in _study(cases, "c1.tracking.esoc_worst")["cause"]


def test_valve_study_links_the_sooner_estimate_to_the_smaller_error():
    cases = failing()
    s = _study(cases, "c1.control.proposed_larger_in_transient")
    assert "smaller, not larger" in s["cause"]
    assert "0.09 vs 0.16 s" in s["evidence"] and "8.55 vs 17.7 mm" in s["evidence"]
    assert "3.5 vs 4 V" in s["evidence"]
    # the cause absent: the variant's estimate is not sooner
    split = cases["case1m"]["extra"]["step_split"]["Proposed-eta5"]
    split["after_steps"]["5"]["t_half_s"]["x"] = 0.3
    assert _study(cases, "c1.control.proposed_larger_in_transient")["cause"].startswith(
        "Not established")


def test_contact_study_shows_the_friction_and_the_late_contact():
    cases = failing()
    s = _study(cases, "c2.force.all_track_contact")
    assert "0.0094 of 1.92 N" in s["cause"] and "6.44 s, 2.44 s after" in s["cause"]
    assert "0.288 N, within the 20 %" in s["cause"]
    assert "Proposed" not in s["cause"]                    # only the controller that fails
    cases["case2"]["extra"]["contact_friction"]["ESOC"]["error_minus_friction_rms_N"] = 1.5
    assert "do not explain" in _study(cases, "c2.force.all_track_contact")["cause"]
    assert _study(base(), "c2.force.all_track_contact") is None


def test_case2_max_study_finds_the_start_up_transient():
    cases = failing()
    for cid in ("c2.tracking.proposed_best", "c2.table4_4.max_order"):
        s = _study(cases, cid)
        assert "start-up transient" in s["cause"] and "0.25 vs 0.248 mm" in s["cause"]
        assert "0.08 vs 0.108 mm" in s["cause"]
    cases["case2"]["extra"]["peak_time_s"]["Proposed"]["y"] = 3.0     # max after start-up
    assert _study(cases, "c2.table4_4.max_order")["cause"].startswith("Not established")
    _set(C2 + ("Proposed", "p_y - p_ideal", W2, "max", 0.2))(cases)    # the order holds
    assert _study(cases, "c2.table4_4.max_order") is None


def test_mean_order_study_reads_the_printed_table_against_itself():
    s = _study(failing(), "c2.table4_4.mean_order")
    assert "0.0281 vs 0.0316 mm" in s["cause"] and "0.0157 vs 0.0138 mm" in s["cause"]
    assert "0.014 vs 0.0138 mm printed" in s["cause"]
    assert "Proposed 0.00855 vs 0.014 mm ESOLCC" in s["evidence"]
    assert "possible by itself" in s["cause"]
    consistent = {"Proposed": {"y": (0.174, 0.0120, 0.0233)},
                  "ESOLCC": {"y": (0.1953, 0.0138, 0.0284)}, "ESOC": {"y": (8.4, 1.7, 2.7)}}
    assert ch4_report._study_mean_order(failing(), consistent) is None


# ---------------------------------------------- the new raw-run numbers on known signals
def _fake_run(t, p, p_c, F_hat, F_a=None, x=None):
    n = t.size
    zeros = np.zeros((n, 2))
    return SimpleNamespace(t=t, status="completed",
                           logs={"p": p, "p_c": p_c, "p_d": zeros.copy(), "F_c_hat": F_hat},
                           truth={"F_ext": zeros.copy(),
                                  "F_a": zeros.copy() if F_a is None else F_a},
                           x=np.zeros((n, 8)) if x is None else x)


@pytest.fixture
def plain_signals(monkeypatch):
    names = {"contact_force_estimate": "F_c_hat", "task_reference": "p_d"}
    monkeypatch.setattr(ch4_report, "signal", lambda res, role, group=None: res.logs[names[role]])


def test_step_split_report_numbers(plain_signals):
    case = ch4.build_case("case1m")             # steps at 5 s and 15 s, window 1-25 s
    t = np.arange(0.0, 25.0 + 1e-9, 0.01)
    F_hat = np.zeros((t.size, 2))
    F_hat[(t >= 5.045) & (t < 15.095), 0] = 10.0               # the estimate 0.05 s late on,
    F_hat[(t >= 5.0) & (t < 5.045), 0] = 4.0                  # 0.1 s late off (step 10 N)
    F_hat[(t >= 20.0), 1] = 1.0                              # a 1 N error in the rest on y
    p = np.zeros((t.size, 2))
    p[(t >= 5.0) & (t < 5.5), 0] = 0.004                    # 4 mm in the transient
    p[(t >= 10.0) & (t < 11.0), 0] = 0.001                   # 1 mm in the rest
    p_c = p.copy()
    p_c[(t >= 5.0) & (t < 5.3), 1] = 0.002                   # |p - p_c| = 2 mm after 5 s
    rep = ch4_report.step_split_report(case, _fake_run(t, p, p_c, F_hat))
    win = (t >= 1.0) & (t <= 25.0)
    tr = win & (((t >= 5.0) & (t < 6.0)) | ((t >= 15.0) & (t < 16.0)))
    x, y = rep["x"], rep["y"]
    assert x["admittance_max_mm"] == {"transient": pytest.approx(4.0),
                                      "rest": pytest.approx(1.0)}
    assert x["admittance_mean_part_mm"]["transient"] + x["admittance_mean_part_mm"]["rest"] \
        == pytest.approx(np.mean(np.abs(p[win, 0])) / 1e-3)
    assert x["admittance_rms_mm"]["transient"] == pytest.approx(
        np.sqrt(np.mean(p[tr, 0] ** 2)) / 1e-3)
    assert x["force_rms_N"]["transient"] == pytest.approx(np.sqrt(np.mean(F_hat[tr, 0] ** 2)))
    assert y["force_rms_N"]["transient"] == pytest.approx(0.0)
    assert y["force_rms_N"]["rest"] == pytest.approx(np.sqrt(np.mean(F_hat[win & ~tr, 1] ** 2)))
    assert y["force_sumsq_share_transient"] == pytest.approx(0.0)
    after = rep["after_steps"]
    assert after["5"]["t_half_s"]["x"] == pytest.approx(0.05)
    assert after["15"]["t_half_s"]["x"] == pytest.approx(0.1)
    assert after["5"]["t_half_s"]["y"] is None                # the estimate never moves on y
    assert after["5"]["max_inner_mm"]["y"] == pytest.approx(2.0)
    assert after["15"]["max_inner_mm"]["y"] == pytest.approx(0.0)
    assert ch4_report.step_split_report(ch4.build_case("case2"), _fake_run(t, p, p_c, F_hat)) \
        is None
    with pytest.raises(ParameterError, match="transient"):
        ch4_report.step_split_report(case, _fake_run(t, p, p_c, F_hat), transient=0.0)


def test_contact_friction_report_numbers(plain_signals):
    case = ch4.build_case("case2")                # the reference reaches the wall at 4 s
    t = np.arange(0.0, 8.0 + 1e-9, 0.01)
    run = _fake_run(t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros((t.size, 2)))
    F = np.zeros((t.size, 2))
    F[t >= 6.0, 1] = 2.0                         # the foot touches at 6 s
    run.truth["F_ext"] = F
    F_a = np.zeros((t.size, 2))
    F_a[t < 6.0, 1] = -3.0                        # friction while moving, none in contact
    run.truth["F_a"] = F_a
    # the estimate = F - J^-T J_a^T F_a with J = I, J_a = 0.5: 1.5 N before contact
    run.logs["F_c_hat"] = F - 0.5 * F_a
    robot = SimpleNamespace(nv=2, task_jacobian=lambda q: np.eye(2))
    act = SimpleNamespace(jacobian=lambda q: np.array([0.5, 0.5]))
    rep = ch4_report.contact_friction_report(case, run, robot, act)
    phase = t >= 4.0
    assert rep["reference_reaches_wall_s"] == pytest.approx(4.0)
    assert rep["first_contact_s"] == pytest.approx(6.0)
    assert rep["mean_estimate_before_touch_N"] == pytest.approx(1.5)
    assert rep["force_rms_after_first_contact_N"] == pytest.approx(0.0)
    assert rep["force_rms_contact_phase_N"] == pytest.approx(
        np.sqrt(np.mean(np.where(t[phase] < 6.0, 1.5, 0.0) ** 2)))
    assert rep["friction_at_foot_rms_N"] == pytest.approx(rep["force_rms_contact_phase_N"])
    assert rep["error_minus_friction_rms_N"] == pytest.approx(0.0)
    assert ch4_report.contact_friction_report(ch4.build_case("case1m"), run, robot, act) is None


def test_peak_time_and_sliding_condition():
    case = ch4.build_case("case1m")
    t = np.arange(0.0, 25.0 + 1e-9, 0.01)
    p = np.zeros((t.size, 2))
    p[np.argmin(np.abs(t - 0.5)), 0] = 0.1          # before the window (1-25 s): not counted
    p[np.argmin(np.abs(t - 7.0)), 0] = 0.01
    p[np.argmin(np.abs(t - 16.0)), 1] = -0.01
    z = np.zeros((t.size, 2))
    got = ch4_report.peak_time_report(case, _fake_run(t, p, z, z))
    assert got == {"x": pytest.approx(7.0), "y": pytest.approx(16.0)}
    cond = ch4_report.sliding_condition(case, ch4._controller_names("case1m"))
    jump = float(ch4.acceleration_jumps(case).max())
    assert cond["x4_jump_rad_per_s2"] == pytest.approx(jump)
    assert set(cond["controllers"]) == {"Proposed", "Proposed-eta5", ch4.IMPROVED}
    prop = cond["controllers"]["Proposed"]
    assert prop["capacity_rad_per_s2"] == pytest.approx(2.0 * 20.0 * 1.0)
    assert prop["satisfied"] is False and cond["controllers"]["Proposed-eta5"]["satisfied"]
    assert ch4_report.sliding_condition(ch4.build_case("case2"), ("Proposed",))[
        "x4_jump_rad_per_s2"] == 0.0
