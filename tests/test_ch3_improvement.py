"""Chapter 3's named improvement (``ch3.IMPROVED_GAINS``, module docstring "Beyond the
thesis"): its two design rules, the report's verdicts on it both ways, and (slow) its headline
numbers on the 100 s table run and the evidence for its second rule."""

from __future__ import annotations

import numpy as np
import pytest

import hydrobs
from hydrobs.report.chapters import ch3 as ch3_report
from hydrobs.scenarios import ch3


def test_the_improved_gains_are_the_thesis_gains_with_the_two_rules():
    g, t = ch3.IMPROVED_GAINS, ch3.BacksteppingFTCGains()
    assert g.omega_e1 * ch3.DT_CTRL == pytest.approx(0.2)       # chapter 5's omega_e dt
    assert g.k_3 == ch3.SEPARATION * g.k_2 == 140.0              # the pressure loop 2x faster
    for k in ("k_1", "k_2", "omega_e2", "Gamma", "u_max"):
        assert getattr(g, k) == getattr(t, k), k


def _block(rmse_scale=0.5, delays=(0.05, 0.1), false_alarm=(False, False), ident=0.02):
    thesis = ch3.THESIS_TABLES["FTC"]
    ours = {j: {w: {k: v * rmse_scale if isinstance(v, float) else v
                    for k, v in thesis[j][w].items()}
                for w in ("healthy", "faulty")} for j in ("joint1", "joint2")}
    return {"controllers": {"FTC": ours}, "thesis": {"FTC": thesis},
            "extra": {"label": ch3.IMPROVED_LABEL, "case": "tables",
                      "fault_onsets_s": [40.0, 60.0],
                      "thresholds": {"rho_N_per_s": [5368.3, 4885.6]},
                      "fault_detection": {"detection_delay_s": list(delays),
                                          "false_alarm": list(false_alarm),
                                          "false_alarm_samples": [0, 0],
                                          "identification": {"max_rel_error": [ident, ident]}}}}


def test_the_report_checks_the_improvement_both_ways():
    ok = ch3_report.improvement_checks(_block())
    assert ok["all"] is True and all(c["below"] for c in ok["cells"].values())
    md = ch3_report.improvement_markdown(_block(), ok, None)
    assert "## Named improvement" in md and ch3.IMPROVED_LABEL in md
    assert "Verdict: below the thesis's proposed controller in every cell" in md
    one_cell = _block()
    one_cell["controllers"]["FTC"]["joint2"]["faulty"]["rmse"] = 0.31     # thesis 0.307
    c = ch3_report.improvement_checks(one_cell)
    assert c["cells"]["joint2/faulty"]["below"] is False and c["all"] is False
    assert "Verdict: NOT below" in ch3_report.improvement_markdown(one_cell, c, None)
    for bad in (_block(delays=(0.05, 0.8)), _block(false_alarm=(True, False)),
                _block(ident=0.08)):
        assert ch3_report.improvement_checks(bad)["all"] is False
    quick = _block()
    quick["thesis"] = {}
    assert ch3_report.improvement_checks(quick)["all"] is None


#: BCA's RMSE [deg] (hip, knee) with IMPROVED_GAINS, no fault, 10-16 s (module docstring)
FLOOR_K3_140 = [0.055993, 0.193369]


@pytest.mark.slow
def test_improved_gains_on_the_table_run():
    """Values of the run that chose the configuration (module docstring), rtol 1e-3: all four
    of Table 3-6's FTC cells beaten, both detections, no false alarm, identification kept."""
    robot = hydrobs.load_robot("hyq_leg")
    rho, _ = ch3.calibrate_thresholds(robot, gains=ch3.IMPROVED_GAINS)
    np.testing.assert_allclose(rho, [5368.31, 4885.60], rtol=1e-4)
    case = ch3.CASES["tables"]
    res = ch3.run_case(robot, case, rho, modes=("FTC",), gains=ch3.IMPROVED_GAINS)
    ours, _ = ch3.case_metrics(res, case)
    rmse = {(j, w): ours["FTC"][j][w]["rmse"] for j in ("joint1", "joint2")
            for w in ("healthy", "faulty")}
    expect = {("joint1", "healthy"): 0.0072062, ("joint2", "healthy"): 0.0530668,
              ("joint1", "faulty"): 0.0620168, ("joint2", "faulty"): 0.2308204}
    for k, v in expect.items():
        assert rmse[k] == pytest.approx(v, rel=1e-3), k
    thesis = ch3.THESIS_TABLES["FTC"]
    for j, w in rmse:
        assert rmse[(j, w)] < thesis[j][w]["rmse"], (j, w)
    rep = ch3.fault_report(res["FTC"], case)
    assert rep["false_alarm"] == [False, False]
    assert all(d is not None and d < 0.5 for d in rep["detection_delay_s"])
    assert max(rep["identification"]["max_rel_error"]) < 0.05


@pytest.mark.slow
def test_without_the_matched_observer_the_knee_floor_falls_with_k3():
    """The evidence for the second rule: with no fault, BCA (no matched observer, what FTC is
    after a detection) tracks the knee at 0.39 deg RMS with omega_e1 = 2000 alone, and about
    half that with k_3 doubled; BC2 (10-16 s)."""
    robot = hydrobs.load_robot("hyq_leg")
    out = {}
    for g in (ch3.BacksteppingFTCGains(omega_e1=2000.0), ch3.IMPROVED_GAINS):
        for mode in ("BCA", "BC2"):
            plant = ch3.build_plant(robot, None, faults=False)
            ctrl = ch3.build_controller(robot, mode, gains=g)
            res = ch3._simulate(plant, ctrl, 16.0)
            e = np.degrees(res.logs["z1"][res.t >= 10.0])
            out[(g.k_3, mode)] = np.sqrt(np.mean(e ** 2, axis=0))
    np.testing.assert_allclose(out[(70.0, "BCA")], [0.11282, 0.39174], rtol=1e-3)
    np.testing.assert_allclose(out[(70.0, "BC2")], [0.011323, 0.080583], rtol=1e-3)
    np.testing.assert_allclose(out[(140.0, "BCA")], FLOOR_K3_140, rtol=1e-3)
    assert out[(140.0, "BCA")][1] < 0.6 * out[(70.0, "BCA")][1]
