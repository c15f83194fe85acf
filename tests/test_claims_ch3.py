"""The claims of chapter 3 (sec. 3.5.3) as predicates: :func:`hydrobs.report.chapters.ch3.claims`
on small synthetic ``cases`` dicts shaped like metrics.json's. Every predicate is checked both
ways (a case where it holds, one where it fails), the not-checked path (a run that stopped
before a window), the named variants, and that the report's document with its claims block
validates. Fast: no simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydrobs.report import claims as claims_mod
from hydrobs.report import tables
from hydrobs.report.chapters import ch3 as ch3_report
from hydrobs.scenarios import ch3

IDS = ["tracking.follows", "healthy.ftc_bc2_beat_bca", "faulty.ftc_bca_beat_bc2",
       "healthy.ftc_equals_bc2", "faulty.ftc_equals_bca", "rmse.ftc_best", "detection.fast",
       "detection.no_false_alarm", "detection.step_by_step", "identification.converges",
       "mismatched.estimated", "mismatched.unaffected_by_faults",
       "matched.estimated_after_faults", "pressures.change_after_fault",
       "pressures.other_actuator_unaffected", "controls.rise_after_faults"]
#: claims read from the figure run only (no variants)
FIGURE_ONLY = IDS[10:]


def _leaf(v):
    """Statistics of a tracking error of size ``v`` [deg]."""
    return {"max": 2.0 * v, "mean": v, "std": 0.5 * v, "rmse": 1.2 * v, "unit": "deg"}


def _case():
    """A case where every claim holds: healthy FTC = BC2 < BCA, faulty FTC = BCA < BC2,
    fast detections, no false alarm, small identification and estimation errors, pressures
    that move, the other joint unaffected, larger control signals after the faults."""
    size = {"FTC": (0.1, 0.1), "BC2": (0.1, 0.3), "BCA": (0.2, 0.1)}   # (healthy, faulty)
    ctrl = {c: {j: {"healthy": _leaf(h), "faulty": _leaf(f)} for j in ("joint1", "joint2")}
            for c, (h, f) in size.items()}
    fig = {"windows_s": {"healthy": [5.0, 15.0], "single_fault": [15.0, 25.0],
                         "faulty": [28.0, 30.0]},
           "u_rms_V": {c: {"healthy": [3.0, 3.5], "single_fault": [3.5, 3.5],
                           "faulty": [3.8, 4.2]} for c in ch3.CONTROLLERS},
           "tracking_rmse_deg": {"healthy": [0.2, 1.0], "single_fault": [0.6, 1.1],
                                 "faulty": [0.4, 2.0]},
           "tau_d_error_rel": {"healthy": [0.09, 0.08], "single_fault": [0.09, 0.08],
                               "faulty": [0.10, 0.09]},
           "x5_error_rel": {"healthy": [0.08, 0.08], "single_fault": [0.1, 0.08],
                            "faulty": [0.11, 0.06]},
           "pressure_mean_bar": {w: {"P1": [63.0 - d, 48.0 - d], "P2": [90.0 - 2 * d,
                                                                       92.0 - 2 * d]}
                                 for w, d in (("healthy", 0.0), ("single_fault", 1.0),
                                              ("faulty", 4.0))}}
    fig["by_period"] = _by_period()
    return {"controllers": ctrl, "thesis": {},
            "extra": {"t_end_s": 100.0, "fault_onsets_s": [40.0, 60.0],
                      "windows_s": {"healthy": [10.0, 40.0], "faulty": [70.0, 100.0]},
                      "fault_detection": {"detection_delay_s": [0.05, 0.1],
                                          "false_alarm": [False, False],
                                          "false_alarm_samples": [0, 0],
                                          "identification": {"window_s": [70.0, 100.0],
                                                             "max_rel_error": [0.01, 0.02]}},
                      "figure_checks": fig}}


def _by_period(j2_after_fault1=(1.9, 1.3, 1.01), knee_P2_end=90.0):
    """``figure_checks["by_period"]`` of a 30 s figure run (faults at 15 s and 25 s) over 3 s
    periods: joint 2 of FTC and BCA at 1.0 deg healthy and ``j2_after_fault1`` in the three
    periods between the onsets, with joint 1's transient 0.9, 0.5, 0.2 deg (0.2 healthy);
    BC2 at 1.0 deg throughout; chamber pressures that drop after the faults (cylinder 2's P2
    from 94 bar to ``knee_P2_end``) with the load force held."""
    t0 = [3.0 * k for k in range(10)]
    ftc = [[0.2, 1.0]] * 5 + [[a, b] for a, b in zip((0.9, 0.5, 0.2), j2_after_fault1)] + \
        [[0.6, 3.0], [0.4, 2.2]]
    P1 = [[63.4, 48.8]] * 8 + [[61.6, 47.7], [61.6, 46.3]]
    P2 = [[89.0, 94.0]] * 8 + [[86.0, 91.6], [86.1, knee_P2_end]]
    return {"period_s": 3.0, "t0_s": t0,
            "tracking_rmse_deg": {"FTC": ftc, "BCA": [list(x) for x in ftc],
                                  "BC2": [[0.2, 1.0]] * 5 + [[0.3, 1.0]] * 5},
            "pressure_mean_bar": {"P1": P1, "P2": P2},
            "load_force_mean_N": [[179.0, -175.0]] * 10,
            "leak_flow_mean_cm3_per_s": [[0.0, 0.0]] * 5 + [[-1.2, 0.0]] * 3
            + [[-1.3, -0.3], [-1.3, -1.0]]}


def _cases(**over):
    out = {"tables": _case(), "figures": _case()}
    out.update(over)
    return out


def _by_id(items):
    return {c["id"]: c for c in items}


def _one(cases, cid, quick=False):
    return _by_id(ch3_report.claims(cases, quick=quick))[cid]


# ------------------------------------------------------------- each predicate, both ways
def _set(path, value):
    def f(c):
        d = c
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value(d[path[-1]]) if callable(value) else value
    return f


CTRL = "controllers"
BREAK = {
    "tracking.follows": _set((CTRL, "FTC", "joint2", "faulty", "max"), 3.0),
    "healthy.ftc_bc2_beat_bca": _set((CTRL, "BCA", "joint2", "healthy", "std"), 0.01),
    "faulty.ftc_bca_beat_bc2": _set((CTRL, "BC2", "joint1", "faulty", "std"), 0.01),
    "healthy.ftc_equals_bc2": _set((CTRL, "FTC", "joint1", "healthy", "mean"),
                                   lambda v: 1.1 * v),
    "faulty.ftc_equals_bca": _set((CTRL, "FTC", "joint2", "faulty", "max"),
                                  lambda v: 1.1 * v),
    "rmse.ftc_best": _set((CTRL, "FTC", "joint1", "faulty", "rmse"), lambda v: 1.1 * v),
    "detection.fast": _set(("extra", "fault_detection", "detection_delay_s"), [0.05, 0.8]),
    "detection.no_false_alarm": _set(("extra", "fault_detection", "false_alarm"),
                                     [False, True]),
    "detection.step_by_step": _set(("extra", "fault_detection", "detection_delay_s"),
                                   [25.0, 0.1]),
    "identification.converges": _set(("extra", "fault_detection", "identification",
                                      "max_rel_error"), [0.01, 0.08]),
    "mismatched.estimated": _set(("extra", "figure_checks", "tau_d_error_rel", "faulty"),
                                 [0.3, 0.09]),
    "mismatched.unaffected_by_faults": _set(("extra", "figure_checks", "tau_d_error_rel",
                                             "faulty"), [0.15, 0.09]),
    "matched.estimated_after_faults": _set(("extra", "figure_checks", "x5_error_rel",
                                            "faulty"), [0.1, 0.5]),
    "pressures.change_after_fault": _set(("extra", "figure_checks", "by_period"),
                                         _by_period(knee_P2_end=93.5)),
    "pressures.other_actuator_unaffected": _set(("extra", "figure_checks",
                                                 "tracking_rmse_deg", "single_fault"),
                                                [0.6, 1.5]),
    "controls.rise_after_faults": _set(("extra", "figure_checks", "u_rms_V", "BCA",
                                        "faulty"), [3.8, 3.4]),
}


def test_the_chapter_lists_every_claim_once():
    items = ch3_report.claims(_cases())
    assert [c["id"] for c in items] == IDS
    assert set(BREAK) == set(IDS)


def test_every_claim_holds_on_the_good_case():
    for c in ch3_report.claims(_cases()):
        assert c["holds"] is True, (c["id"], c["evidence"])
        assert c["verdict"] == "holds"


@pytest.mark.parametrize("cid", IDS)
def test_each_predicate_fails_when_its_statement_is_false(cid):
    default = "figures" if cid in FIGURE_ONLY else "tables"
    cases = _cases()
    BREAK[cid](cases[default])
    c = _one(cases, cid)
    assert c["holds"] is False, c["evidence"]
    if cid in FIGURE_ONLY:
        assert c["variants"] == {} and c["verdict"] == "fails"
    else:   # the figure run, a named variant here, still satisfies it
        assert c["variants"] == {"figures": True}
        assert c["verdict"] == "variant only"


@pytest.mark.parametrize("cid", [i for i in IDS if i not in FIGURE_ONLY])
def test_a_claim_failing_everywhere_fails(cid):
    cases = _cases(tables_no_joint_friction=_case())
    for name in cases:
        BREAK[cid](cases[name])
    c = _one(cases, cid)
    assert c["holds"] is False and set(c["variants"]) == {"figures", "tables_no_joint_friction"}
    assert not any(c["variants"].values()) and c["verdict"] == "fails"


def test_tolerances_sit_where_documented():
    cases = _cases()
    rm = cases["tables"][CTRL]["FTC"]["joint1"]["faulty"]
    rm["rmse"] *= 1.0 + 0.8 * ch3_report.CLAIM_TOL             # within the tolerance: still best
    assert _one(cases, "rmse.ftc_best")["holds"] is True
    assert _one(cases, "faulty.ftc_equals_bca")["holds"] is True
    rm["rmse"] *= 1.0 + 0.5 * ch3_report.CLAIM_TOL             # now 1.09 x BCA's
    assert _one(cases, "rmse.ftc_best")["holds"] is False
    lim = np.degrees(ch3_report.FOLLOW_SHARE * 0.5)
    for v, ok in ((0.99 * lim, True), (1.01 * lim, False)):
        cases = _cases()
        cases["tables"][CTRL]["BC2"]["joint1"]["faulty"]["max"] = v
        assert _one(cases, "tracking.follows")["holds"] is ok


def test_a_completed_run_that_never_detects_fails_detection():
    cases = _cases()
    cases["tables"]["extra"]["fault_detection"]["detection_delay_s"] = [0.05, None]
    assert _one(cases, "detection.fast")["holds"] is False
    assert _one(cases, "detection.step_by_step")["holds"] is None


# ------------------------------------------------------------------------ not checked
def _stopped(case, t_stop=50.0):
    """``case`` as a run that stopped at ``t_stop`` s: no faulty window, fault 2 not
    reached, no identification, no figure numbers."""
    for c in case[CTRL].values():
        for j in c.values():
            j.pop("faulty")
    fd = case["extra"]["fault_detection"]
    fd.update(detection_delay_s=[0.05, None], false_alarm=[False, None],
              stopped_at_s=t_stop, fault_status=["detected", "not reached"])
    fd["identification"]["max_rel_error"] = None
    case["extra"].pop("figure_checks")
    return case


def test_a_stopped_run_is_not_checked_not_failed():
    cases = {"tables": _stopped(_case()), "figures": _stopped(_case())}
    by = _by_id(ch3_report.claims(cases))
    # the healthy window was reached: its claims are checked
    for cid in ("healthy.ftc_bc2_beat_bca", "healthy.ftc_equals_bc2"):
        assert by[cid]["holds"] is True, cid
    for cid in ("tracking.follows", "faulty.ftc_bca_beat_bc2", "faulty.ftc_equals_bca",
                "rmse.ftc_best", "detection.fast", "detection.no_false_alarm", "detection.step_by_step",
                "identification.converges", *FIGURE_ONLY):
        assert by[cid]["holds"] is None, (cid, by[cid]["evidence"])
        assert by[cid]["verdict"] == "not checked", cid
    # a stop inside the detection time of fault 2 is not checked either
    cases["tables"]["extra"]["fault_detection"]["stopped_at_s"] = 60.1
    assert _one(cases, "detection.fast")["holds"] is None
    # ...but a stop long after an undetected onset is a failure
    cases["tables"]["extra"]["fault_detection"]["stopped_at_s"] = 65.0
    assert _one(cases, "detection.fast")["holds"] is False
    # a false alarm seen before the stop still fails
    cases["tables"]["extra"]["fault_detection"]["false_alarm"] = [True, None]
    assert _one(cases, "detection.no_false_alarm")["holds"] is False


def test_a_missing_case_is_not_checked():
    by = _by_id(ch3_report.claims({"tables": _case()}))
    for cid in FIGURE_ONLY:
        assert by[cid]["holds"] is None and by[cid]["verdict"] == "not checked"
    assert by["detection.fast"]["variants"] == {}


# ------------------------------------------------------------------ variants and quick
def test_a_claim_true_only_without_joint_friction_is_variant_only():
    cases = _cases(tables_no_joint_friction=_case())
    for name in ("tables", "figures"):
        BREAK["healthy.ftc_bc2_beat_bca"](cases[name])
    c = _one(cases, "healthy.ftc_bc2_beat_bca")
    assert c["holds"] is False
    assert c["variants"] == {"figures": False, "tables_no_joint_friction": True}
    assert c["verdict"] == "variant only"
    assert "tables_no_joint_friction:" in c["evidence"] and "tables:" in c["evidence"]


def test_quick_mode_reads_the_quick_case_only():
    items = ch3_report.claims({"quick": _case()}, quick=True)
    assert all(c["holds"] is True and c["variants"] == {} for c in items)
    assert all(c["figure"] is None or c["figure"].endswith("_quick.png") for c in items)
    cases = {"quick": _case()}
    BREAK["detection.fast"](cases["quick"])
    assert _one(cases, "detection.fast", quick=True)["verdict"] == "fails"
    # the full-mode claims ignore a quick case
    assert _one({"quick": _case()}, "detection.fast")["verdict"] == "not checked"


# --------------------------------------------------------------- report-shaped documents
def test_figures_named_are_figures_the_report_writes():
    for quick, tag in ((False, "figures"), (True, "quick")):
        names = {k.replace("<case>", tag) for k in ch3_report.FIGURE_TITLES}
        assert tag in ch3.FIGURE_CASES
        cases = {"quick": _case()} if quick else _cases()
        for c in ch3_report.claims(cases, quick=quick):
            assert c["figure"] is None or c["figure"] in names, c["figure"]


def test_the_document_with_its_claims_validates():
    cases = _cases(tables_no_joint_friction=_case())
    BREAK["healthy.ftc_bc2_beat_bca"](cases["tables"])
    cases["figures"] = _stopped(cases["figures"])
    items = ch3_report.claims(cases)
    doc = tables.metrics_document("ch3", cases, quick=False, claims=items)
    tables.validate_metrics(doc)
    claims_mod.validate_claims(doc["claims"])
    n = doc["claims"]["count"]
    assert n["total"] == len(IDS) and n["not checked"] == len(FIGURE_ONLY)
    assert n["variant only"] == 1 and n["holds"] == len(IDS) - len(FIGURE_ONLY) - 1
    md = claims_mod.claims_markdown(items)
    assert md.startswith("## Thesis claims") and "tables_no_joint_friction" in md
    assert f"(of {len(IDS)})" in claims_mod.count_line(doc)


# ---------------------------------------------------------------------- figure_numbers
def _run(t, u, z1, d, d_hat, f, x5_hat, P1, P2, status="completed", C_t=0.0):
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    from hydrobs.sim.result import SimResult
    x = np.zeros((len(t), 8))
    x[:, 4:6], x[:, 6:8] = P1, P2
    return SimResult(t=t, x=x, u=u, u_cmd=u, status=status,
                     logs={"z1": z1, "tau_d_hat": d_hat, "x5_hat": x5_hat},
                     truth={"d": d, "f": f, "C_t": C_t * np.ones((len(t), 2))},
                     labels={"x": list(HydraulicLeg.state_labels),
                             "u": list(HydraulicLeg.input_labels)})


def test_figure_numbers_on_known_signals():
    case = ch3.Ch3Case("toy", 4.0, (1.0, 2.0), windows={"healthy": (0.0, 1.0),
                                                        "faulty": (3.0, 4.0)})
    t = np.linspace(0.0, 4.0, 4001)
    one = np.ones((len(t), 2))
    late = (t >= 2.5)[:, None] * one
    u = one * 2.0 + late * 1.0                           # |u| 2 V, then 3 V
    z1 = np.radians(0.5) * one                           # 0.5 deg everywhere
    d = 10.0 * one
    f = 100.0 * one
    r = _run(t, u, z1, d, d + 1.0, f, f - 5.0 - 15.0 * late, 50e5 * one, 80e5 * one - 2e5 * late)
    out = ch3_report.figure_numbers({"FTC": r, "BC2": r}, case)
    assert out["windows_s"]["single_fault"] == [1.0, 2.0]
    assert np.allclose(out["u_rms_V"]["BC2"]["healthy"], 2.0)
    assert np.allclose(out["u_rms_V"]["FTC"]["faulty"], 3.0)
    assert np.allclose(out["tracking_rmse_deg"]["single_fault"], 0.5)
    assert np.allclose(out["tau_d_error_rel"]["healthy"], 0.1)
    assert np.allclose(out["x5_error_rel"]["healthy"], 0.05)
    assert np.allclose(out["x5_error_rel"]["faulty"], 0.2)
    assert np.allclose(out["pressure_mean_bar"]["faulty"]["P2"], 78.0)
    assert np.allclose(out["pressure_mean_bar"]["healthy"]["P1"], 50.0)
    # a run that stopped at 2.5 s reached neither the faulty window nor gives its numbers
    cut = t <= 2.5
    s = _run(t[cut], u[cut], z1[cut], d[cut], d[cut], f[cut], f[cut], 50e5 * one[cut],
             80e5 * one[cut], status="diverged")
    out = ch3_report.figure_numbers({"FTC": s}, case)
    assert out["u_rms_V"]["FTC"]["faulty"] is None and out["x5_error_rel"]["faulty"] is None
    assert out["x5_error_rel"]["single_fault"] is not None
    json.dumps(out, allow_nan=False)                    # JSON-clean


def test_the_claims_section_is_keyed_for_a_first_reader():
    from test_first_contact import key_entries_in, table_labels_in
    text = claims_mod.claims_markdown(ch3_report.claims(_cases())) + "\n" + tables.keys_markdown(
        ["Thesis claims", *ch3_report.CLAIM_VARIANTS], ch3_report.KEYS)
    keyed = key_entries_in(text)
    assert "Thesis claims" in table_labels_in(text)
    for lab in table_labels_in(text):
        assert keyed.get(lab, "(no description)") != "(no description)", lab


def test_by_period_on_known_signals():
    """Per 3 s period: RMSE, chamber means, load force and the leakage flow of eq. 3.7."""
    from hydrobs.actuators.presets import hyq_actuators
    assert ch3_report.common_period_s() == pytest.approx(3.0)
    case = ch3.Ch3Case("toy", 6.5, (1.0, 2.0), windows={"healthy": (0.0, 1.0),
                                                        "faulty": (5.0, 6.0)})
    t = np.linspace(0.0, 6.5, 6501)
    one = np.ones((len(t), 2))
    late = (t > 3.0)[:, None] * one                          # second period: other values
    z1 = np.radians(0.5 + 0.5 * late) * one                  # 0.5 deg, then 1 deg
    P1, P2 = 50e5 * one, (80e5 - 4e5 * late) * one           # dP -30 bar, then -26 bar
    r = _run(t, one, z1, one, one, one, one, P1, P2, C_t=1e-9)
    bp = ch3_report.figure_numbers({"FTC": r, "BC2": r}, case)["by_period"]
    # 6-6.5 s is no whole period
    assert bp["period_s"] == pytest.approx(3.0) and bp["t0_s"] == [0.0, 3.0]
    assert np.allclose(bp["tracking_rmse_deg"]["BC2"][0], 0.5)
    assert np.allclose(bp["tracking_rmse_deg"]["FTC"][1], 1.0, rtol=1e-3)   # t = 3 s: 0.5
    assert np.allclose(bp["pressure_mean_bar"]["P2"][0], 80.0)
    assert np.allclose(bp["pressure_mean_bar"]["P2"][1], 76.0, atol=2e-3)
    act = hyq_actuators(3)
    assert np.allclose(bp["load_force_mean_N"][0], act.A1 * 50e5 - act.A2 * 80e5)
    # q_L = C_t sgn(dP) sqrt|dP|, from chamber 2 to 1 here: negative [cm^3/s]
    assert np.allclose(bp["leak_flow_mean_cm3_per_s"][0], -1e-9 * np.sqrt(30e5) * 1e6)
    # a run stopped at 4 s has no second period; a run without FTC no pressures
    cut = t <= 4.0
    s = _run(t[cut], one[cut], z1[cut], one[cut], one[cut], one[cut], one[cut], P1[cut],
             P2[cut], status="diverged", C_t=1e-9)
    bp = ch3_report.figure_numbers({"FTC": s}, case)["by_period"]
    assert bp["tracking_rmse_deg"]["FTC"][1] is None
    assert bp["pressure_mean_bar"]["P1"][1] is None
    assert bp["pressure_mean_bar"]["P1"][0] is not None
    bp = ch3_report.figure_numbers({"BC2": r}, case)["by_period"]
    assert bp["pressure_mean_bar"] is None and bp["tracking_rmse_deg"]["BC2"][1] is not None
    json.dumps(bp, allow_nan=False)


# ------------------------------------------------------------------------------ studies
def _study(cases, cid):
    c = _one(cases, cid)
    assert c["verdict"] != "holds", c["evidence"]
    return c["study"]


def test_every_study_is_a_claim_and_only_failing_claims_get_one():
    assert set(ch3_report.STUDIES) <= set(IDS)
    # the claims failing in the landed default run each have a study
    assert set(ch3_report.STUDIES) == {"tracking.follows", "healthy.ftc_bc2_beat_bca",
                                       "rmse.ftc_best", "pressures.change_after_fault",
                                       "pressures.other_actuator_unaffected"}
    assert all(c["study"] is None for c in ch3_report.claims(_cases()))


def test_every_failing_claim_with_a_study_gets_one():
    cases = _fig_cases()
    cases["tables_no_joint_friction"] = _case()
    for name in cases:
        for cid in IDS:
            BREAK[cid](cases[name])
    items = ch3_report.claims(cases)
    # (two BREAKs of one number overwrite each other: mismatched.estimated holds here)
    assert sum(c["verdict"] != "holds" for c in items) >= len(IDS) - 1
    for c in items:
        if c["id"] in ch3_report.STUDIES:
            assert c["verdict"] != "holds", c["id"]
            assert c["study"] is not None and c["study"]["cause"].strip(), c["id"]
    names = {k.replace("<case>", "figures") for k in ch3_report.FIGURE_TITLES}
    assert all(c["study"]["figure"] in names for c in items
               if c["study"] and c["study"]["figure"])
    block = claims_mod.claims_block(items)
    md = claims_mod.studies_markdown(block["items"])
    assert f"a study shows the cause of {len(ch3_report.STUDIES)} of them" in md
    # quick mode: no study needs its runs there
    q = {"quick": _case()}
    for cid in IDS:
        BREAK[cid](q["quick"])
    assert all(c["study"] is None for c in ch3_report.claims(q, quick=True))


def test_study_follows_names_the_cells_and_the_friction():
    cases = _cases(tables_no_joint_friction=_case())
    BREAK["tracking.follows"](cases["tables"])
    s = _study(cases, "tracking.follows")
    assert "joint friction" in s["cause"] and "under the limit" in s["cause"]
    assert "FTC joint2 faulty 3 deg (0.2 without joint friction)" in s["evidence"]
    assert "limit 2.86 deg" in s["evidence"] and "1.81 deg" in s["evidence"]
    assert "figure run" not in s["cause"]
    # the figure run's larger value: a transient its faulty window (10-40 s here) contains
    cases["figures"][CTRL]["BCA"]["joint2"]["faulty"]["max"] = 5.0
    s = _study(cases, "tracking.follows")
    assert "The figure run's larger value (joint2) is the fault transient" in s["cause"]
    assert "figure run: BCA joint2 faulty 5 deg (10-40 s after the last onset), the same cell " \
        "0.2 deg in the table run" in s["evidence"]
    # the cause absent: the run without friction is over the limit too
    BREAK["tracking.follows"](cases["tables_no_joint_friction"])
    s = _study(cases, "tracking.follows")
    assert "Not the joint friction alone" in s["cause"]
    # or not run at all
    del cases["tables_no_joint_friction"]
    assert "Not established" in _study(cases, "tracking.follows")["cause"]


def _friction_cases(nf_bca=0.2):
    """Healthy knee: FTC = BC2 at 1.0 and BCA at 0.9 (with the friction); without it BC2 at
    0.1 and BCA at ``nf_bca`` (sizes of :func:`_leaf`)."""
    cases = _cases(tables_no_joint_friction=_case())
    for name in ("tables", "figures"):
        ctrl = cases[name][CTRL]
        for c, v in (("FTC", 1.0), ("BC2", 1.0), ("BCA", 0.9)):
            ctrl[c]["joint2"]["healthy"] = _leaf(v)
    cases["tables_no_joint_friction"][CTRL]["BCA"]["joint2"]["healthy"] = _leaf(nf_bca)
    return cases


def test_study_healthy_weighs_the_friction_against_the_matched_compensation():
    s = _study(_friction_cases(), "healthy.ftc_bc2_beat_bca")
    assert "joint friction" in s["cause"] and "not the main problem" in s["cause"]
    # BC2 RMSE 1.2 with the friction, 0.12 without: adds 1.08; BCA 0.24: saves 0.12
    assert "adds 1.08 deg" in s["evidence"] and "saves BC2 0.12 deg" in s["evidence"]
    assert "joint2: max, mean, std, rmse" in s["evidence"] and "joint1" not in s["evidence"]
    # the cause absent: the matched compensation (BCA 6 deg without friction) outweighs it
    s = _study(_friction_cases(nf_bca=5.0), "healthy.ftc_bc2_beat_bca")
    assert s["cause"].startswith("Not established")
    cases = _friction_cases()
    cases["authority"] = {"controllers": {}, "thesis": {},
                          "extra": {"matched_reading": "same_sign", "f_peak_N_per_s": [3400.0],
                                    "f1_umax_N_per_s": [2.0e6], "ratio": [0.0017]}}
    assert "0.17 % of the valve authority" in _study(cases, "healthy.ftc_bc2_beat_bca")[
        "evidence"]


def test_study_rmse_best_names_the_inherited_controller_and_the_cell():
    cases = _friction_cases()
    # without the friction BC2 beats BCA (and FTC = BCA) on the faulty knee
    cases["tables_no_joint_friction"][CTRL]["BC2"]["joint2"]["faulty"] = _leaf(0.05)
    s = _study(cases, "rmse.ftc_best")
    assert "FTC is BC2 until its detection and BCA after it" in s["cause"]
    assert "matched observer switched off" in s["cause"]
    assert "tables: joint2 healthy (BCA 1.08 < BC2 1.2 deg)" in s["evidence"]
    assert "tables_no_joint_friction: joint2 faulty (BC2 0.06 < BCA 0.12 deg)" in s["evidence"]
    assert "healthy 0 %" in s["evidence"]
    # only the healthy cell: no mention of the matched observer
    cases = _friction_cases()
    s = _study(cases, "rmse.ftc_best")
    assert "matched observer" not in s["cause"] and "joint friction" in s["cause"]
    # the cause absent: FTC off the controller it inherits
    cases = _cases()
    BREAK["rmse.ftc_best"](cases["tables"])
    s = _study(cases, "rmse.ftc_best")
    assert s["cause"].startswith("Not established") and "tables joint1 faulty" in s["cause"]


def _fig_cases():
    cases = _cases()
    f = cases["figures"]["extra"]
    f["fault_onsets_s"], f["windows_s"] = [15.0, 25.0], {"healthy": [5.0, 15.0],
                                                         "faulty": [28.0, 30.0]}
    return cases


def test_the_pressure_claim_compares_whole_periods():
    cases = _fig_cases()
    c = _one(cases, "pressures.change_after_fault")
    assert c["holds"] is True
    assert "(12-15 s and 27-30 s)" in c["evidence"]
    assert "P2 cyl 2 4 bar" in c["evidence"]           # 94 -> 90 over whole periods
    assert "not whole periods: P1 cyl 1 4, P1 cyl 2 4, P2 cyl 1 8, P2 cyl 2 8 bar" in c[
        "evidence"]
    # window means that barely move do not decide: a phase-biased healthy window (the means
    # of the metric windows 0.5 bar apart) with whole periods 4 bar apart still holds
    fc = cases["figures"]["extra"]["figure_checks"]["pressure_mean_bar"]
    fc["faulty"]["P2"] = [fc["healthy"]["P2"][0] - 0.5, fc["healthy"]["P2"][1] - 0.5]
    assert _one(cases, "pressures.change_after_fault")["holds"] is True
    # the run has no whole period before the first onset: not checked
    cases["figures"]["extra"]["figure_checks"]["windows_s"]["single_fault"] = [2.0, 25.0]
    assert _one(cases, "pressures.change_after_fault")["holds"] is None


def test_study_pressures_gives_the_physics_of_a_small_shift():
    cases = _fig_cases()
    BREAK["pressures.change_after_fault"](cases["figures"])
    s = _study(cases, "pressures.change_after_fault")
    assert "P2 of cylinder 2 moves by less than 1 bar" in s["cause"]
    assert "A_2 / A_1" in s["cause"] and "P2 cyl 2 -0.5 bar" in s["evidence"]
    assert "cyl 2 -1 cm^3/s" in s["evidence"] and "A_2 / A_1 = 0.612" in s["evidence"]
    # no period numbers (the landed metrics before a rerun): no study
    cases["figures"]["extra"]["figure_checks"].pop("by_period")
    assert _study(cases, "pressures.change_after_fault") is None


def test_study_other_actuator_finds_the_transient():
    cases = _fig_cases()
    BREAK["pressures.other_actuator_unaffected"](cases["figures"])
    s = _study(cases, "pressures.other_actuator_unaffected")
    assert "transient after fault 1" in s["cause"] and "back at 1.01 x" in s["cause"]
    assert "BC2" in s["cause"] and "with BCA" in s["cause"]
    assert "FTC 1.9, 1.3, 1.01; BC2 1, 1, 1; BCA 1.9, 1.3, 1.01" in s["evidence"]
    assert "(15-18 s, 18-21 s, 21-24 s)" in s["evidence"]
    # the cause absent: joint 2 still off after joint 1 settled
    cases["figures"]["extra"]["figure_checks"]["by_period"] = _by_period((1.9, 1.6, 1.4))
    s = _study(cases, "pressures.other_actuator_unaffected")
    assert s["cause"].startswith("Not established")
    cases["figures"]["extra"]["figure_checks"].pop("by_period")
    assert _study(cases, "pressures.other_actuator_unaffected") is None
