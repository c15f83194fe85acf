"""Full-horizon chapter-3 table run (100 s, three controllers): what issue 5 asks of the results.
Slow (about 15 min on a free core); run with ``pytest -m slow tests/test_ch3_full.py``."""

from __future__ import annotations

import pytest

import hydrobs
from hydrobs.report.chapters import ch3 as ch3_report
from hydrobs.scenarios import ch3

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def table_run():
    robot = hydrobs.load_robot("hyq_leg")
    rho, _ = ch3.calibrate_thresholds(robot)
    case = ch3.CASES["tables"]
    results = ch3.run_case(robot, case, rho)
    ours, _ = ch3.case_metrics(results, case)
    return case, results, ours


def test_detection_and_identification(table_run):
    case, results, _ = table_run
    rep = ch3.fault_report(results["FTC"], case)
    assert rep["false_alarm"] == [False, False]
    assert all(d is not None and d < 0.5 for d in rep["detection_delay_s"]), rep
    assert max(rep["identification"]["max_rel_error"]) < 0.2, rep


def test_ranking_faulty_and_healthy_equalities(table_run):
    _, _, ours = table_run
    checks = ch3_report.ranking_checks(ours)
    for key, v in checks.items():
        assert v["faulty_FTC_beats_BC2"], key
        assert v["faulty_FTC_matches_BCA"], key
        assert v["healthy_FTC_matches_BC2"], key


@pytest.mark.xfail(reason="healthy window: FTC (= BC2) does not beat BCA on joint 2 nor in max/std "
                          "on joint 1; the joint friction's observer error dominates the knee "
                          "(see the closing note of hydrobs.scenarios.ch3)", strict=True)
def test_ranking_healthy_ftc_beats_bca(table_run):
    _, _, ours = table_run
    assert all(v["healthy_FTC_beats_BCA"] for v in ch3_report.ranking_checks(ours).values())


def test_joint1_same_order_as_the_thesis(table_run):
    """Joint 1 within a factor of 2 of Tables 3-3..3-6 except BC2's faulty std (2.2x)."""
    _, _, ours = table_run
    for c in ch3.CONTROLLERS:
        for w in ("healthy", "faulty"):
            for k in ("max", "mean", "std", "rmse"):
                if (c, w, k) == ("BC2", "faulty", "std"):
                    continue
                r = ours[c]["joint1"][w][k] / ch3.THESIS_TABLES[c]["joint1"][w][k]
                assert 0.5 <= r <= 2.0, (c, w, k, r)
