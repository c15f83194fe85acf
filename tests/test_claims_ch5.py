"""Chapter 5's thesis claims (hydrobs.report.chapters.ch5.claims) on small synthetic ``cases``
dicts: every predicate holds on a body built to satisfy it and fails when one number is moved
across its threshold; missing data gives "not checked"; the block validates. No simulation."""

from __future__ import annotations

import copy
import re
from types import SimpleNamespace

import numpy as np
import pytest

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
