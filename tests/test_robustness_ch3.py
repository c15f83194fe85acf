"""The chapter-3 robustness study (:mod:`hydrobs.scenarios.robustness.ch3`) on a tiny grid: the
rows' fields, the claims its README states, the sensor plumbing of chapter 3 (a sensor set
whose effects never start changes nothing) and the report's files."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hydrobs
from hydrobs.report.chapters.robustness import ch3 as study_report
from hydrobs.scenarios import ch3
from hydrobs.scenarios.robustness import ch3 as study
from hydrobs.sim import Sensor, SensorFault, SensorSet

#: a short case with both onsets after the detection is armed (T_ARM = 1 s)
TINY = ch3.Ch3Case("tiny", 1.6, (1.2, 1.3), windows={"healthy": (1.0, 1.2),
                                                     "faulty": (1.5, 1.6)}, thesis=False)
TINY_CAL_T = 1.5


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def test_sensors_whose_effects_never_start_change_nothing(robot):
    case = ch3.Ch3Case("plumb", 0.3, (0.1, 0.15), windows={"healthy": (0.0, 0.1),
                                                           "faulty": (0.25, 0.3)}, thesis=False)
    never = SensorSet({"q": Sensor(faults=(SensorFault("bias", 1e9, 1.0),)),
                       "P1": Sensor(faults=(SensorFault("stuck", 1e9),))}, seed=3)
    rho = np.array([1e3, 1e3])                # detects at once: identification runs too
    runs = {}
    for key, s in (("ideal", None), ("never", never)):
        res = ch3.run_case(robot, case, rho, modes=("FTC",), sensors=s)
        runs[key] = res
    for mode in ("FTC",):
        a, b = runs["ideal"][mode], runs["never"][mode]
        assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
        for k in a.logs:
            assert np.array_equal(a.logs[k], b.logs[k]), k
        assert ch3.case_metrics({mode: a}, case) == ch3.case_metrics({mode: b}, case)
        assert "sensors" in b.meta
    assert ch3.fault_report(runs["ideal"]["FTC"], case) == \
        ch3.fault_report(runs["never"]["FTC"], case)
    # the calibration (BC2) too
    rho_a, _ = ch3.calibrate_thresholds(robot, t_end=0.1, t_arm=0.0)
    rho_b, _ = ch3.calibrate_thresholds(robot, t_end=0.1, t_arm=0.0, sensors=never)
    assert np.array_equal(rho_a, rho_b)


def test_jobs_names_and_grid():
    for quick in (True, False):
        js = study.jobs(quick)
        assert all(j.name.startswith("robustness-") for j in js)
        assert len({j.name for j in js}) == len(js)
        g = study._grid(quick)
        assert g["case"].onsets[1] < g["case"].windows["faulty"][0] < g["case"].t_end
        assert g["case"].windows["healthy"][1] <= g["case"].onsets[0]
    full = study._grid(False)
    assert {(0.0, 1.0), (0.0, -1.0), (0.1, 0.0), (0.3, 0.0), (1.0, 0.0)} <= set(full["settings"])
    # every job runs after the chapter's compile job, directly or through a calibration
    names = {j.name: j for j in study.jobs(False)}
    for j in names.values():
        assert all(d == ch3.COMPILE_JOB or d in names for d in j.deps)


@pytest.fixture(scope="module")
def tiny_rows(robot):
    """A bias and a noise setting with both threshold kinds on the tiny case."""
    rho_p = ch3.calibrate_thresholds(robot, t_end=TINY_CAL_T)[0]
    rows = []
    for n, b in ((0.0, 1.0), (0.3, 0.0)):
        rows += study.setting_rows(robot, TINY, TINY_CAL_T, n, b, rho_p)
    return rho_p, rows


def test_rows_have_the_declared_fields(tiny_rows):
    _, rows = tiny_rows
    assert len(rows) == 4
    for r in rows:
        assert set(r) == set(study.DETECTION_FIELDS)
        assert r["seed"] == study.SEED and r["cal_seed"] == study.CAL_SEED
        json.dumps(r)


def test_bias_claims(tiny_rows):
    """README: with a +1 bar pressure offset the perfect-sensor thresholds raise false alarms
    and the thresholds recalibrated on the biased sensors do not (and still detect)."""
    rho_p, rows = tiny_rows
    by = {(r["noise_bar"], r["bias_bar"], r["thresholds"]): r for r in rows}
    re, pf = by[(0.0, 1.0, "recalibrated")], by[(0.0, 1.0, "perfect-sensor")]
    assert pf["false_alarm_1"] or pf["false_alarm_2"]
    assert not (re["false_alarm_1"] or re["false_alarm_2"])
    assert re["rho_1"] > rho_p[0] and re["rho_2"] > rho_p[1]
    assert pf["rho_1"] == rho_p[0]


def test_noise_claims(tiny_rows):
    """README headline: with 0.3 bar noise and recalibrated thresholds both faults are
    detected after their onsets, no false alarm; the noise raises the thresholds."""
    rho_p, rows = tiny_rows
    re = next(r for r in rows if r["noise_bar"] == 0.3 and r["thresholds"] == "recalibrated")
    assert not (re["false_alarm_1"] or re["false_alarm_2"])
    assert re["delay_1_s"] is not None and re["delay_2_s"] is not None
    assert 0.0 <= re["delay_1_s"] < TINY.t_end - TINY.onsets[0]
    assert re["rho_1"] > rho_p[0] and re["rho_2"] > rho_p[1]


def test_report_files_and_headline(tiny_rows, tmp_path):
    _, rows = tiny_rows
    trk = [{"kind": "tracking", "sensors": s, "controller": c, "seed": study.SEED,
            **{k: 0.1 * (i + 1) for i, k in enumerate(study.TRACKING_FIELDS[4:])}}
           for s in ("perfect", "realistic") for c in ch3.CONTROLLERS]
    doc = study_report.report(tmp_path, {"robustness-x": rows, "robustness-t": trk,
                                         "robustness-calibration-perfect": {"rho": [1.0, 1.0]}},
                              quick=True)
    for f in ("ch3_robustness.json", "ch3_robustness.csv", "README.md",
              "ch3_robustness_detection.png", "ch3_robustness_tracking.png"):
        assert (tmp_path / f).exists(), f
    text = (tmp_path / "README.md").read_text()
    assert text.count("Quick mode") == 1 and doc["headline"] in text
    assert "beyond the thesis" in text
    assert doc["summary"]["perfect_threshold_false_alarms"] == ["bias +1 bar"]
    saved = json.loads((tmp_path / "ch3_robustness.json").read_text())
    assert saved["headline"] == doc["headline"] and len(saved["rows"]) == 10


def test_which_settings_fool_the_perfect_sensor_thresholds(robot, tiny_rows):
    """README: the perfect-sensor thresholds raise false alarms with a -1 bar offset and with
    3 bar noise, and not with 1 bar noise. The healthy BC2 run on the test run's noise (seed
    SEED) is the FTC run before its first detection, so a false alarm before t_end is exactly
    a healthy peak of |x5_hat| above the threshold."""
    rho_p, _ = tiny_rows
    peak = {}
    for n, b in ((0.0, -1.0), (3.0, 0.0), (1.0, 0.0)):
        _, info = ch3.calibrate_thresholds(robot, t_end=TINY_CAL_T,
                                           sensors=study.pressure_sensors(n, b, study.SEED))
        peak[(n, b)] = np.asarray(info["peak_N_per_s"])
    assert np.any(peak[(0.0, -1.0)] > rho_p)
    assert np.any(peak[(3.0, 0.0)] > rho_p)
    assert np.all(peak[(1.0, 0.0)] < rho_p)
