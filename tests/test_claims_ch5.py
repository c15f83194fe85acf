"""Chapter 5's thesis claims (hydrobs.report.chapters.ch5.claims) on small synthetic ``cases``
dicts: every predicate holds on a body built to satisfy it and fails when one number is moved
across its threshold; missing data gives "not checked"; the block validates. No simulation."""

from __future__ import annotations

import copy
import re
from types import SimpleNamespace

import numpy as np
import pytest

from hydrobs.control.task_frame import task_transform
from hydrobs.report.claims import claims_block, claims_markdown
from hydrobs.report.chapters import ch5 as ch5_report

P = "Proposed controller"
V = "Proposed [omega_e = 400]"
WINDOWS = ("whole run", "t >= 1 s", "t >= 2.5 s")
# RMSEs (t >= 1 s) per controller: contouring [mm], tangential [mm], orientation [deg]
RMSE = {P: (0.2, 1.0, 0.2), "ESO-DCC": (0.5, 1.01, 0.201), "DCC": (2.0, 2.0, 0.4),
        "PD-CCC": (3.0, 3.0, 0.5)}
# claim data: overshoot, settled before, settled end [mm]
EPS = {P: (1.0, 0.001, 0.001), "ESO-DCC": (2.0, 0.002, 0.01), "DCC": (3.0, 0.05, 1.0),
       "PD-CCC": (4.0, 3.0, 3.0)}


def _leaf(rmse, unit):
    return {"max": 2 * rmse, "mean": 0.0, "std": rmse, "rmse": rmse, "unit": unit}


def _run(lbl, rmse, eps, *, violated, eso):
    sigs = {"contouring error": "mm", "tangential error": "mm", "orientation error": "deg"}
    ctrl = {s: {w: _leaf(r, u) for w in WINDOWS} for (s, u), r in zip(sigs.items(), rmse)}
    bound = {"min_margin_mm": -1.0 if violated else 1.9, "t_min_margin_s": 2.512,
             "violated": violated, "n_samples_outside": 5 if violated else 0,
             "min_margin_after_onset_mm": -1.0 if violated else 1.9,
             "peak_eps_n_after_onset_mm": eps[0], "min_margin_over_bound_pct": 38.0,
             "status": "completed", "samples": 5000}
    cd = {"t_end_s": 4.999, "peak_eps_n_overshoot_mm": eps[0], "mean_abs_eps_n_before_mm": eps[1],
          "mean_abs_eps_n_end_mm": eps[2],
          "force_jump_N": {"1": {"after": 1e4, "before": 10.0},
                           "2.5": {"after": 2e4, "before": 10.0}},
          "boom_force_before_N": 3000.0, "boom_force_max_3_5s_N": 100.0,
          "boom_force_min_3_5s_N": -100.0}
    e = {}
    if eso:
        cd.update({"eso_start_settle_s": 0.005,
                   "eso_q_err_peak_deg": {"before": 1e-5, "after": 0.1},
                   "eso_v_err_peak_deg_s": {"before": 0.01, "after": 60.0},
                   "tau_f_rms_before_Nm": [2.4, 10.2, 4.6],
                   "tau_f_hat_rms_before_Nm": [2.8, 10.1, 4.6]})
        e = {"x_e3_step": [6.3, 101.8, 297.6], "unit": "rad/s^2",
             "time_to_10pct_s": [0.022, 0.030, 0.029], "error_integral_0.2s": [0, 0, 0]}
    return ctrl, bound, cd, e


def _body(variant=False):
    body = {k: {} for k in ("controllers", "bound", "claim_data", "eso")}
    runs = dict(RMSE)
    eps = dict(EPS)
    if variant:
        runs[V], eps[V] = RMSE[P], EPS[P]
    for lbl in runs:
        ctrl, bound, cd, e = _run(lbl, runs[lbl], eps[lbl], violated=lbl in ch5_report.BASELINES,
                                  eso=lbl not in ("PD-CCC", "DCC"))
        body["controllers"][lbl], body["bound"][lbl] = ctrl, bound
        body["claim_data"][lbl], body["eso"][lbl] = cd, e
    body["horizon_s"] = 5.0
    return body


def _cases(variant=False):
    return {"case1": _body(variant), "case2": _body(variant)}


def _verdicts(cases, **kw):
    return {c["id"]: c["verdict"] for c in ch5_report.claims(cases, **kw)}


IDS = [spec[1] for spec in ch5_report._claim_specs()]


def test_all_hold_on_a_body_built_to_satisfy_them():
    v = _verdicts(_cases())
    assert v == {i: "holds" for i in IDS}
    assert len(IDS) == len(set(IDS)) >= 15


def _set_rmse(c, lbl, sig, x):
    for w in WINDOWS:
        c["controllers"][lbl][sig][w]["rmse"] = x


def _cd(lbl, key, value):
    def f(c):
        c["claim_data"][lbl][key] = value
    return f


def _sub(lbl, key, sub, value):
    def f(c):
        c["claim_data"][lbl][key][sub] = value
    return f


# (case, claim id, mutation that moves one number across the claim's threshold)
FAILS = [
    ("case1", "case1.proposed_best_contouring",
     lambda c: _set_rmse(c, P, "contouring error", 0.6)),
    # a tie is not "the highest accuracy"
    ("case1", "case1.proposed_best_contouring",
     lambda c: _set_rmse(c, P, "contouring error", 0.5)),
    ("case1", "case1.proposed_keeps_bound",
     lambda c: c["bound"][P].update(violated=True, n_samples_outside=1)),
    ("case1", "case1.pdccc_largest_overshoot", _cd("DCC", "peak_eps_n_overshoot_mm", 5.0)),
    ("case1", "case1.pdccc_largest_overshoot", _cd(P, "peak_eps_n_overshoot_mm", 4.5)),
    ("case1", "case1.pdccc_largest_error_before_load", _cd("ESO-DCC", "mean_abs_eps_n_before_mm",
                                                            3.5)),
    ("case1", "case1.pdccc_largest_error_after_load", _cd("DCC", "mean_abs_eps_n_end_mm", 3.1)),
    ("case1", "case1.same_ranking_tangential_orientation",
     lambda c: _set_rmse(c, "DCC", "tangential error", 3.5)),
    ("case1", "case1.same_ranking_tangential_orientation",
     lambda c: _set_rmse(c, P, "orientation error", 0.21)),   # 4.5 % above ESO-DCC: no tie
    ("case1", "case1.esodcc_same_tangential_orientation",
     lambda c: _set_rmse(c, "ESO-DCC", "orientation error", 0.23)),   # 13 % apart
    ("case1", "case1.pdccc_dcc_poor_contour",
     lambda c: _set_rmse(c, "DCC", "contouring error", 0.4)),
    ("case1", "case1.eso_converges_in_ms", _cd(P, "eso_start_settle_s", 0.03)),
    ("case1", "case1.eso_overshoot_at_load", _sub(P, "eso_q_err_peak_deg", "after", 1.5e-5)),
    ("case1", "case1.eso_overshoot_at_load", _sub(P, "eso_v_err_peak_deg_s", "after", 0.015)),
    ("case1", "case1.eso_recovers_after_load",
     lambda c: c["eso"][P].update(time_to_10pct_s=[0.02, 0.06, 0.03])),
    ("case1", "case1.eso_nonzero_before_load", _cd(P, "tau_f_hat_rms_before_Nm", [0.1, 0.5, 0.9])),
    ("case1", "case1.forces_jump_at_1s_and_load", _sub(P, "force_jump_N", "2.5",
                                                       {"after": 25.0, "before": 10.0})),
    ("case1", "case1.forces_jump_at_1s_and_load", _sub(P, "force_jump_N", "1",
                                                       {"after": 25.0, "before": 10.0})),
    ("case2", "case2.proposed_keeps_bound",
     lambda c: c["bound"][P].update(violated=True, n_samples_outside=1)),
    ("case2", "case2.only_proposed_keeps_bound",
     lambda c: c["bound"]["ESO-DCC"].update(violated=False, n_samples_outside=0,
                                            min_margin_mm=0.3, min_margin_after_onset_mm=0.3)),
    ("case2", "case2.proposed_best_tangential_orientation",
     lambda c: _set_rmse(c, P, "tangential error", 1.04)),
    ("case2", "case2.eso_overshoot_at_load", _sub(P, "eso_q_err_peak_deg", "before", 0.06)),
    ("case2", "case2.eso_recovers_after_load",
     lambda c: c["eso"][P].update(time_to_10pct_s=[0.051, 0.03, 0.03])),
    ("case2", "case2.boom_force_changes_sign", _cd(P, "boom_force_min_3_5s_N", 50.0)),
    ("case2", "case2.boom_force_changes_sign", _cd(P, "boom_force_before_N", -10.0)),
]


@pytest.mark.parametrize("case, cid, mutate", FAILS,
                         ids=[f"{c}-{i}-{n}" for n, (c, i, _) in enumerate(FAILS)])
def test_each_predicate_fails_when_its_number_crosses(case, cid, mutate):
    cases = _cases()
    mutate(cases[case])
    v = _verdicts(cases)
    assert v[cid] == "fails"
    # the mutation touches only its claim's data ("proposed keeps the bound" also feeds "only
    # the proposed controller keeps the bound")
    others = {i for i, x in v.items() if x != "holds"} - {cid}
    assert others == ({"case2.only_proposed_keeps_bound"}
                      if cid == "case2.proposed_keeps_bound" else set())


def test_every_claim_has_a_failing_case():
    assert {cid for _, cid, _ in FAILS} == set(IDS)


@pytest.mark.parametrize("case, cid, mutate", [
    ("case1", "case1.proposed_best_contouring",
     lambda c: c["bound"]["DCC"].update(status="diverged")),
    ("case1", "case1.proposed_keeps_bound",
     lambda c: c["bound"][P].update(min_margin_after_onset_mm=None)),
    ("case1", "case1.pdccc_largest_overshoot", _cd("DCC", "peak_eps_n_overshoot_mm", None)),
    ("case1", "case1.pdccc_largest_error_after_load", _cd(P, "mean_abs_eps_n_end_mm", None)),
    ("case1", "case1.eso_converges_in_ms", _cd(P, "eso_start_settle_s", None)),
    ("case1", "case1.eso_recovers_after_load", lambda c: c["eso"].update({P: {}})),
    ("case1", "case1.forces_jump_at_1s_and_load", _sub(P, "force_jump_N", "2.5", None)),
    ("case1", "case1.esodcc_same_tangential_orientation",
     lambda c: c["controllers"]["ESO-DCC"]["tangential error"].pop("t >= 1 s")),
    ("case2", "case2.only_proposed_keeps_bound",
     lambda c: c["bound"]["PD-CCC"].update(violated=False, min_margin_after_onset_mm=None)),
    ("case2", "case2.boom_force_changes_sign", _cd(P, "boom_force_min_3_5s_N", None)),
])
def test_missing_data_is_not_checked(case, cid, mutate):
    cases = _cases()
    mutate(cases[case])
    assert _verdicts(cases, quick=True)[cid] == "not checked"


def test_a_violation_beats_missing_data():
    # a bound left before the run stopped is a failure, not "not checked"
    cases = _cases()
    cases["case1"]["bound"][P].update(violated=True, status="diverged",
                                      min_margin_after_onset_mm=None)
    assert _verdicts(cases)["case1.proposed_keeps_bound"] == "fails"


def test_no_cases_no_runs_all_not_checked_and_the_block_validates():
    items = ch5_report.claims({})
    assert [c["verdict"] for c in items] == ["not checked"] * len(IDS)
    claims_block(items)
    cases = _cases()
    del cases["case2"]["bound"][P]
    v = _verdicts(cases)
    assert all(v[i] == "not checked" for i in IDS if i.startswith("case2."))
    assert all(v[i] == "holds" for i in IDS if i.startswith("case1."))


def test_variants_replace_the_proposed_controller():
    cases = _cases(variant=True)
    items = {c["id"]: c for c in ch5_report.claims(cases)}
    assert items["case1.proposed_best_contouring"]["variants"] == {V: True}
    # the decoupling claim compares ESO-DCC with the thesis configuration only
    assert items["case1.esodcc_same_tangential_orientation"]["variants"] == {}
    _set_rmse(cases["case1"], P, "contouring error", 0.6)
    c = {c["id"]: c for c in ch5_report.claims(cases)}["case1.proposed_best_contouring"]
    assert c["verdict"] == "variant only" and V in c["evidence"]
    _set_rmse(cases["case1"], V, "contouring error", 0.55)
    assert _verdicts(cases)["case1.proposed_best_contouring"] == "fails"


def test_block_and_markdown():
    items = ch5_report.claims(_cases(variant=True))
    block = claims_block(items)
    assert block["count"]["holds"] == len(IDS)
    figs = set(ch5_report.figure_titles())
    for c in items:
        assert c["figure"] is None or c["figure"].removeprefix("figures/") in figs
        assert re.match(r"sec\. 5\.5\.3\.[12], Figs?\. 5-", c["source"])
        assert c["evidence"]
    md = claims_markdown(items)
    assert md.count("\n| holds |") == len(IDS) and V in md
    # pure: the input is not changed
    cases = _cases()
    before = copy.deepcopy(cases)
    ch5_report.claims(cases)
    assert cases == before


def _fake_run(t_end=2.6, dt=1e-3):
    """A result-like object: eps_n 1 mm, 3 mm peak 10 ms after the load step; forces step at
    1 s and 2.5 s; ESO errors decaying from the start, bumping at the load step."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    n = len(t)
    eps = np.zeros((n, 3))
    eps[:, 0] = -1e-3
    eps[np.argmin(np.abs(t - 2.51)), 0] = 3e-3
    u = np.ones((n, 3)) * 1000.0
    u[t >= 1.0] += 500.0
    u[t >= 2.5, 0] -= 2000.0
    e3 = np.exp(-t / 0.004)[:, None] * np.ones(3)
    x = np.zeros((n, 6))
    x[(t >= 2.5) & (t < 2.55), :] = np.radians(0.1)
    logs = {"eps": eps, "x3_hat": e3, "q_hat": np.zeros((n, 3)), "v_hat": np.zeros((n, 3)),
            "tau_f_hat": np.ones((n, 3)) * 2.0}
    truth = {"x_e3": np.zeros((n, 3)), "tau_f": np.ones((n, 3))}
    return SimpleNamespace(t=t, u=u, x=x, logs=logs, truth=truth,
                           params={"controller": {"velocity": "eso"}})


def test_claim_data_windows():
    d = ch5_report.claim_data(_fake_run(), 2.5)
    assert d["peak_eps_n_overshoot_mm"] == pytest.approx(3.0)
    assert d["mean_abs_eps_n_before_mm"] == pytest.approx(1.0)
    assert d["mean_abs_eps_n_end_mm"] is None          # 5 s window not reached at 2.6 s
    assert d["boom_force_min_3_5s_N"] is None and d["boom_force_before_N"] == pytest.approx(1500)
    assert d["force_jump_N"]["1"] == {"after": pytest.approx(500.0), "before": 0.0}
    assert d["force_jump_N"]["2.5"]["after"] == pytest.approx(2000.0)
    # exp(-t / 4 ms) falls below 10 % of its peak after 4 ms * ln 10 = 9.2 ms
    assert d["eso_start_settle_s"] == pytest.approx(0.010, abs=1.5e-3)
    assert d["eso_q_err_peak_deg"]["after"] == pytest.approx(0.1)
    assert d["eso_q_err_peak_deg"]["before"] == 0.0
    assert d["tau_f_hat_rms_before_Nm"] == pytest.approx([2.0] * 3)
    full = ch5_report.claim_data(_fake_run(t_end=5.0), 2.5)
    assert full["mean_abs_eps_n_end_mm"] == pytest.approx(1.0)
    assert full["boom_force_min_3_5s_N"] == pytest.approx(-500.0)
    no_eso = _fake_run()
    no_eso.params = {"controller": {"velocity": "filtered difference"}}
    assert "eso_start_settle_s" not in ch5_report.claim_data(no_eso, 2.5)


# ---------------------------------------------------------------------------- studies
def _w(measured, parts):
    """A settled_error_model window: parts (gravity, damping, load) [mm, mm, deg]."""
    p = dict(zip(("gravity", "damping", "load"), parts))
    return {"measured": list(measured), "predicted": list(np.sum(parts, axis=0)), "parts": p}


def _study_cases():
    """Synthetic cases carrying the studies' numbers, shaped like the full run's (case 1:
    PD-CCC's gravity sag +3.4 mm against the load's -5.5 mm; DCC settled at the load's
    -7.7 mm; the ESO's own settling 25 ms against 48 ms measured; case 2: the boom load 1.5 x
    short of flipping the force)."""
    cases = _cases(variant=True)
    for c in cases.values():
        cd = c["claim_data"]
        z = [0.0, 0.0, 0.0]
        cd["PD-CCC"]["settled_error_model"] = {
            "before": _w([3.37, 2.09, 0.03], [[3.41, 1.99, 0.03], [-0.02, 0.12, 0.0], z]),
            "overshoot_end": _w([-1.6, 2.3, -0.6], [[3.59, 2.0, 0.04], [0.0, 0.1, 0.0],
                                                    [-5.55, 0.0, -0.64]]),
            "end": _w([-2.82, 2.0, -0.55], [[4.52, 2.48, 0.04], [0.02, 0.06, 0.0],
                                            [-7.33, -0.51, -0.59]])}
        cd["DCC"]["settled_error_model"] = {
            "before": _w([-0.06, 0.4, -0.01], [z, [-0.06, 0.4, -0.01], z]),
            "overshoot_end": _w([-5.92, 14.0, -0.8], [z, [0.0, 0.1, 0.0], [-6.0, 22.5, -1.5]]),
            "end": _w([-7.68, 24.1, -1.67], [z, [0.03, 0.09, 0.01], [-7.73, 24.05, -1.69]])}
        cd[P]["eso_lag"] = {"d_n_peak_m_s2": -109.0, "stiffness_per_s2": 79301.0,
                            "quasi_static_peak_mm": 1.37, "model_settle_s": 0.025}
        cd[V]["eso_lag"] = dict(cd[P]["eso_lag"], model_settle_s=0.012)
        cd["ESO-DCC"]["eso_lag"] = {"d_n_peak_m_s2": -80.5, "stiffness_per_s2": 18001.0,
                                    "quasi_static_peak_mm": 4.47, "model_settle_s": 0.025}
        cd[P]["eso_start_settle_s"], cd[V]["eso_start_settle_s"] = 0.048, 0.028
        cd[P]["boom_force_model"] = {"t_s": 3.0, "total_N": 1019.0, "load_N": -2083.0,
                                     "damping_N": 13.0, "rigid_N": 3089.0,
                                     "load_components_N": [185.0, -838.0, -1430.0],
                                     "load_scale_to_flip": 1.49}
        c["setup"] = {"k_n": {"k_inf": 0.005}, "F_d": [-150.0, -100.0, -300.0]}
    return cases


def _fail_all(cases):
    """Move every claim's number across its threshold (each FAILS mutation once)."""
    done = set()
    for case, cid, mutate in FAILS:
        if cid not in done:
            mutate(cases[case])
            done.add(cid)
    return cases


def _study(cases, cid):
    return ch5_report.STUDIES[cid](cases)


def test_studies_cover_real_claims_and_every_failing_claim_of_the_default_run():
    assert set(ch5_report.STUDIES) <= set(IDS)
    # the six claims that do not hold in the default configuration (tables.md)
    assert set(ch5_report.STUDIES) == {
        "case1.pdccc_largest_overshoot", "case1.pdccc_largest_error_after_load",
        "case1.same_ranking_tangential_orientation", "case1.eso_converges_in_ms",
        "case2.only_proposed_keeps_bound", "case2.boom_force_changes_sign"}
    items = ch5_report.claims(_fail_all(_study_cases()))
    failing = {c["id"] for c in items if c["verdict"] != "holds"}
    assert set(ch5_report.STUDIES) <= failing
    for c in items:
        if c["id"] in ch5_report.STUDIES:
            assert c["study"] and c["study"]["cause"] and c["study"]["evidence"], c["id"]
        else:
            assert c["study"] is None
    claims_block(items)
    assert "### Why the claims that do not hold fail" in claims_markdown(items)


def test_studies_attach_only_to_claims_that_do_not_hold():
    items = {c["id"]: c for c in ch5_report.claims(_study_cases())}
    # the study cases' ESO settles in 48 ms: that claim alone does not hold
    assert {i for i, c in items.items() if c["verdict"] != "holds"} == {
        "case1.eso_converges_in_ms"}
    assert items["case1.eso_converges_in_ms"]["study"]["cause"]
    assert all(c["study"] is None for i, c in items.items() if i != "case1.eso_converges_in_ms")


def test_studies_need_their_numbers():
    cases = _cases()          # no study numbers (a quick run, an old metrics.json)
    for cid, fn in ch5_report.STUDIES.items():
        if cid == "case2.only_proposed_keeps_bound":
            continue          # reads the bound block only
        assert fn(cases) is None, cid
    assert ch5_report.STUDIES["case2.only_proposed_keeps_bound"]({}) is None


def test_overshoot_study_numbers_and_reaction():
    cases = _study_cases()
    for lbl, pk in ((P, 3.09), ("PD-CCC", 3.5), ("DCC", 5.92), ("ESO-DCC", 6.45)):
        cases["case1"]["claim_data"][lbl]["peak_eps_n_overshoot_mm"] = pk
    s = _study(cases, "case1.pdccc_largest_overshoot")
    assert "PD-CCC does not overshoot" in s["cause"] and "ESO-DCC's" in s["cause"]
    assert "exceed every other peak" in s["cause"]
    # quasi-static at 2.6 s +3.59 - 5.55 = -1.96 mm; load reversed 3.59 + 5.55 = 9.14 mm
    assert "+3.37 / -1.6 mm" in s["evidence"] and "-1.96 mm" in s["evidence"]
    assert "9.14 mm" in s["evidence"] and "18001 / 79301" in s["evidence"]
    # the cause absent: the load adds to the gravity sag
    sem = cases["case1"]["claim_data"]["PD-CCC"]["settled_error_model"]["overshoot_end"]
    sem["parts"]["load"][0] = 5.55
    assert "does overshoot" in _study(cases, "case1.pdccc_largest_overshoot")["cause"]


def test_after_load_study_numbers_and_reaction():
    cases = _study_cases()
    s = _study(cases, "case1.pdccc_largest_error_after_load")
    assert "opposite signs" in s["cause"] and "be the largest" in s["cause"]
    assert "DCC -7.68 / -7.7 mm" in s["evidence"]
    assert "PD-CCC -2.82 / -2.79 mm" in s["evidence"]
    assert "load reversed: DCC 7.76, PD-CCC 11.9 mm" in s["evidence"]
    # the model misses the measured error: no cause claimed
    cases["case1"]["claim_data"]["DCC"]["settled_error_model"]["end"]["measured"][0] = -3.0
    assert "no cause established" in _study(cases,
                                            "case1.pdccc_largest_error_after_load")["cause"]


def test_tangential_rank_study_numbers_and_reaction():
    cases = _study_cases()
    _set_rmse(cases["case1"], "DCC", "tangential error", 18.1)
    _set_rmse(cases["case1"], "DCC", "orientation error", 1.23)
    s = _study(cases, "case1.same_ranking_tangential_orientation")
    assert s["cause"].startswith("DCC, not PD-CCC, tracks worst")
    assert "k_pt = 5000" in s["cause"] and "DCC 18.1, ESO-DCC" in s["evidence"]
    assert "DCC +24.1 / +24.1 mm (load +24.1 mm)" in s["evidence"]
    # PD-CCC worst in tangential error: not this cause
    _set_rmse(cases["case1"], "PD-CCC", "tangential error", 20.0)
    s = _study(cases, "case1.same_ranking_tangential_orientation")
    assert "does not explain it" in s["cause"] and "DCC, PD-CCC" in s["cause"]
    del cases["case1"]["claim_data"]["DCC"]["settled_error_model"]
    assert _study(cases, "case1.same_ranking_tangential_orientation") is None


def test_eso_study_numbers_and_reaction():
    cases = _study_cases()
    s = _study(cases, "case1.eso_converges_in_ms")
    assert "cannot settle" in s["cause"] and "25 ms" in s["cause"] and "1.9 x" in s["cause"]
    assert "thesis configuration 25 / 48 ms" in s["evidence"]
    assert f"{V} 12 / 28 ms" in s["evidence"]
    assert "meets it" not in s["cause"]          # 28 ms: the variant does not meet 20 ms
    cases["case1"]["claim_data"][V]["eso_start_settle_s"] = 0.015
    assert f"{V} meets it" in _study(cases, "case1.eso_converges_in_ms")["cause"]
    cases["case1"]["claim_data"][P]["eso_lag"]["model_settle_s"] = 0.005
    assert "within the limit" in _study(cases, "case1.eso_converges_in_ms")["cause"]


def test_bound_study_numbers_and_reaction():
    cases = _study_cases()
    b = cases["case2"]["bound"]
    for lbl, mm, pct in (("PD-CCC", 2.94, 58.8), ("ESO-DCC", 0.286, 5.7)):
        b[lbl].update(violated=False, n_samples_outside=0, min_margin_mm=mm,
                      min_margin_over_bound_pct=pct)
    s = _study(cases, "case2.only_proposed_keeps_bound")
    assert "ESO-DCC shares the proposed controller's ESO" in s["cause"]
    assert "PD-CCC's settled errors" in s["cause"] and "only DCC" in s["cause"]
    assert "ESO-DCC 0.286 mm (5.7 %)" in s["evidence"] and "= 4.47 mm" in s["evidence"]
    assert "thin margin: 5.7 % of k_n" in s["cause"]
    # every baseline leaves the bound: the cause is not on the baselines' side
    for lbl in ("PD-CCC", "ESO-DCC"):
        b[lbl].update(violated=True, n_samples_outside=3)
    assert "every baseline leaves" in _study(cases, "case2.only_proposed_keeps_bound")["cause"]


def test_boom_study_numbers_and_reaction():
    cases = _study_cases()
    s = _study(cases, "case2.boom_force_changes_sign")
    assert "too small" in s["cause"] and "1.5 x" in s["cause"]
    assert "1019 N = rigid body (gravity, inertia) +3089 + damping +13 + tip load -2083 N" \
        in s["evidence"] and "scaled by 1.49" in s["evidence"]
    bf = cases["case2"]["claim_data"][P]["boom_force_model"]
    bf["load_scale_to_flip"] = None
    assert "does not pull the boom force down" in _study(
        cases, "case2.boom_force_changes_sign")["cause"]
    bf["load_scale_to_flip"] = 0.8
    assert "does not explain it" in _study(cases, "case2.boom_force_changes_sign")["cause"]


# ------------------------------------------------------- the studies' numbers on known signals
def test_eso_step_settle_time_against_the_continuous_error():
    # dt -> 0: exp(-w t)(1 + w t + (w t)^2 / 2) = 0.1 at w t = 5.3223
    # (horizons of 1.5x the settling time: the same answer, 40 000 steps instead of millions)
    for w, dt in ((200.0, 1e-6), (2000.0, 1e-7)):
        t5 = ch5_report.eso_step_settle_time(w, dt, horizon=8.0 / w)
        assert t5 * w == pytest.approx(5.3223, abs=2e-3)
    # sampled at 1 ms (Euler, the thesis's period): 25 ms at 200 rad/s
    assert ch5_report.eso_step_settle_time(200.0, 1e-3) == pytest.approx(0.025)
    from hydrobs.errors import ParameterError
    with pytest.raises(ParameterError, match="too high"):
        ch5_report.eso_step_settle_time(2500.0, 1e-3)


def _model_run(name, q, tau_f, F_d, gains, u=None, n=20, **ctrl):
    """A held configuration q for n samples of 1 ms with a constant lumped disturbance."""
    from hydrobs.actuators import presets
    from dataclasses import asdict
    r = _fake_run(t_end=(n - 1) * 1e-3)
    t = r.t
    r.x = np.tile(np.concatenate([q, np.zeros(3)]), (len(t), 1))
    r.truth = {"tau_f": np.tile(tau_f, (len(t), 1)), "F_d": np.tile(F_d, (len(t), 1)),
               "x_e3": np.zeros((len(t), 3))}
    r.logs["eps"] = np.zeros((len(t), 3))
    r.logs["tau_f_hat"] = np.zeros((len(t), 3))
    if u is not None:
        r.u = np.tile(u, (len(t), 1))
    lk = asdict(presets.excavator_linkage())
    r.params = {"plant": {"robot": "mini_excavator", "linkage": lk},
                "controller": dict({"name": name, "theta": 0.0, "gains": gains}, **ctrl)}
    return r


Q0 = np.array([-0.2231, -1.9361, 3.2064])      # case 1's start pose [rad]
DCC_GAINS = {"k1": 120.0, "k2": 150.0, "k_pt": 5000.0, "k_dt": 500.0, "k_pphi": 15000.0,
             "k_dphi": 2000.0}


def test_settled_error_model_dcc_is_the_disturbance_over_the_gains():
    import hydrobs
    robot = hydrobs.load_robot("mini_excavator")
    J, M = robot.task_jacobian(Q0), robot.M(Q0)
    F_d = np.array([-300.0, -100.0, -300.0])
    damp = np.array([50.0, -20.0, 10.0])
    r = _model_run("DCC", Q0, J.T @ F_d + damp, F_d, DCC_GAINS, compensate=False)
    w = ch5_report.settled_error_model(r, np.ones(len(r.t), bool))
    T = task_transform(0.0)                               # eq. 5.14: swaps x and y at 0
    d = T @ J @ np.linalg.solve(M, J.T @ F_d + damp)
    want = d / np.array([1.0 + 120.0 * 150.0, 5000.0, 15000.0]) * [1e3, 1e3, 180 / np.pi]
    assert w["predicted"] == pytest.approx(want, rel=1e-9)
    assert w["parts"]["gravity"] == [0.0, 0.0, 0.0]       # DCC compensates gravity
    load = T @ J @ np.linalg.solve(M, J.T @ F_d) / np.array([18001.0, 5000.0, 15000.0])
    assert w["parts"]["load"] == pytest.approx(load * [1e3, 1e3, 180 / np.pi], rel=1e-9)
    assert w["measured"] == [0.0, 0.0, 0.0]
    # with a disturbance observer (ESO-DCC, the proposed controller) there is no such model
    r.params["controller"]["compensate"] = True
    assert ch5_report.settled_error_model(r, np.ones(len(r.t), bool)) is None


def test_settled_error_model_pdccc_without_cross_coupling_is_the_joint_pd():
    import hydrobs
    robot = hydrobs.load_robot("mini_excavator")
    J = robot.task_jacobian(Q0)
    K_p = np.array([250000.0, 100000.0, 25000.0])
    gains = {"K_p": K_p.tolist(), "K_D": [0.0] * 3, "K_cc": [0.0] * 3}
    r = _model_run("PD-CCC", Q0, np.zeros(3), np.zeros(3), gains)
    w = ch5_report.settled_error_model(r, np.ones(len(r.t), bool))
    G = robot.rnea(Q0, np.zeros(3), np.zeros(3))            # at rest: gravity only
    want = task_transform(0.0) @ J @ (G / K_p) * [1e3, 1e3, 180 / np.pi]
    assert w["parts"]["gravity"] == pytest.approx(want, rel=1e-9)
    # the cross-coupling gain stiffens the normal direction only: a smaller normal error
    gains["K_cc"] = [50000.0, 0.0, 50000.0]
    w2 = ch5_report.settled_error_model(r, np.ones(len(r.t), bool))
    assert abs(w2["predicted"][0]) < abs(w["predicted"][0])


def test_boom_force_model_balances_and_flips():
    import hydrobs
    from hydrobs.actuators import presets
    robot = hydrobs.load_robot("mini_excavator")
    J, ja = robot.task_jacobian(Q0), presets.excavator_linkage().jacobian(Q0)[0, 0]
    F_d = np.array([-150.0, -100.0, -300.0])
    load = (J.T @ F_d)[0] / ja
    u = np.array([abs(load) + 500.0, 0.0, 0.0])           # rigid part 500 N + |load| above
    r = _model_run("Proposed controller", Q0, J.T @ F_d, F_d, DCC_GAINS, u=u)
    b = ch5_report.boom_force_model(r, np.ones(len(r.t), bool))
    assert b["load_N"] == pytest.approx(load) and b["damping_N"] == pytest.approx(0.0, abs=1e-9)
    assert sum(b["load_components_N"]) == pytest.approx(load)
    assert b["rigid_N"] == pytest.approx(u[0] - load)
    assert b["total_N"] + (b["load_scale_to_flip"] - 1.0) * b["load_N"] == pytest.approx(0.0)
    # a rest that is negative already: no positive scale flips it
    r.u[:, 0] = load - 10.0
    assert ch5_report.boom_force_model(r, np.ones(len(r.t), bool))["load_scale_to_flip"] is None


def test_eso_lag_data_is_the_uncompensated_disturbance_over_the_stiffness():
    import hydrobs
    robot = hydrobs.load_robot("mini_excavator")
    J, M = robot.task_jacobian(Q0), robot.M(Q0)
    tau = np.array([500.0, -200.0, 100.0])
    r = _model_run("ESO-DCC", Q0, tau, np.zeros(3), DCC_GAINS, n=2700, velocity="eso",
                   omega_e=200.0, dt=1e-3, discretization="euler")
    r.logs["eps"][:, 0] = 1e-3
    lag = ch5_report.eso_lag_data(r, 2.5)
    d = (task_transform(0.0) @ J @ np.linalg.solve(M, tau))[0]
    assert lag["d_n_peak_m_s2"] == pytest.approx(d, rel=1e-9)
    assert lag["stiffness_per_s2"] == 1.0 + 120.0 * 150.0
    assert lag["quasi_static_peak_mm"] == pytest.approx(abs(d) / 18001.0 * 1e3)
    assert lag["model_settle_s"] == pytest.approx(0.025)
    # the estimate removes it
    r.logs["tau_f_hat"][:] = tau
    assert ch5_report.eso_lag_data(r, 2.5)["d_n_peak_m_s2"] == pytest.approx(0.0, abs=1e-9)
