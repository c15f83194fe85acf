"""Chapter 3 scenario: the thesis tables as transcribed, the reading of the matched
disturbance, tracking with everything off, detection + identification on a short faulty run,
and a short-horizon regression of the metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.scenarios import ch3


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def test_thesis_sigma_is_the_std_of_the_absolute_error():
    """Every row of Tables 3-4..3-6 satisfies RMSE^2 = mu^2 + sigma^2 to the printed digits:
    sigma is the std of |e| (this fixes our "std"). Also guards the transcription."""
    for c, joints in ch3.THESIS_TABLES.items():
        for j, wins in joints.items():
            for w, v in wins.items():
                assert math.hypot(v["mean"], v["std"]) == pytest.approx(v["rmse"], abs=2.5e-4), \
                    (c, j, w)
                assert v["max"] > v["rmse"] > v["mean"] > 0


def test_thesis_tables_transcription_spot_values():
    t = ch3.THESIS_TABLES
    assert t["BC2"]["joint2"]["faulty"]["max"] == 1.8136
    assert t["FTC"]["joint1"]["healthy"]["rmse"] == 0.1490
    assert t["BCA"]["joint2"]["healthy"]["std"] == 0.1580
    assert t["BCA"]["joint1"]["faulty"]["mean"] == 0.1555


def test_matched_disturbance_reading_is_within_control_authority(robot):
    a = ch3.control_authority(robot)
    # as pressure-rate error per chamber: a few percent of what the valve delivers at 12 V
    assert max(a["ratio"]) < 0.05
    # read as a force rate in N/s it would exceed the valve's authority many times over
    assert min(a["f_as_N_per_s_ratio"]) > 5.0


def test_reference_derivatives():
    r = ch3.SinusoidalReference()
    h = 1e-6
    for t in (0.0, 0.37, 1.2):
        q, v, a, j = r(t)
        np.testing.assert_allclose(v, (r(t + h)[0] - r(t - h)[0]) / (2 * h), rtol=1e-6)
        np.testing.assert_allclose(a, (r(t + h)[1] - r(t - h)[1]) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(j, (r(t + h)[2] - r(t - h)[2]) / (2 * h), rtol=1e-6, atol=1e-6)


def test_tracks_within_0p05_deg_with_disturbances_and_faults_off(robot):
    """FTC at the thesis gains (no detection possible: huge thresholds), every disturbance and
    fault off: after the start-up transient (the reference starts at 2.1 rad/s with the leg
    at rest) the error stays below 0.05 deg."""
    plant = ch3.build_plant(robot, None, faults=False, joint_friction=False,
                            cylinder_friction=False, foot_load=False, matched=False)
    ctrl = ch3.build_controller(robot, "FTC", rho=[1e12, 1e12])
    res = ch3._simulate(plant, ctrl, 1.5)
    assert res.status == "completed"
    m = res.t >= 1.0
    err = np.degrees(np.abs(res.logs["z_1"][m]))
    assert np.max(err) < 0.05, np.max(err, axis=0)


#: short faulty run shared by the detection/identification test and the regression:
#: step faults (rate = inf) at 1.5 s and 2.0 s, 4.5 s horizon, thresholds from a 3 s healthy run
SHORT = ch3.Ch3Case("short", 4.5, (1.5, 2.0), rate=math.inf,
                    windows={"healthy": (1.0, 1.5), "faulty": (4.0, 4.5)})


@pytest.fixture(scope="module")
def short_faulty(robot):
    rho, cal = ch3.calibrate_thresholds(robot, t_end=3.0)
    res = ch3.run_case(robot, SHORT, rho, modes=("FTC",))["FTC"]
    return rho, res


def test_detection_and_identification_on_a_short_faulty_run(short_faulty):
    rho, res = short_faulty
    rep = ch3.fault_report(res, SHORT)
    assert rep["false_alarm"] == [False, False], rep
    # both faults detected, quickly (a step of f_3 C_t ~ 1e5 N/s against rho ~ 5e3 N/s)
    for d in rep["detection_delay_s"]:
        assert d is not None and 0.0 <= d < 0.1, rep["detection_delay_s"]
    # identified coefficients within 20 % of the truth in the last 0.5 s
    assert max(rep["identification"]["max_rel_error"]) < 0.2, rep["identification"]
    # before detection the identification is off: C_hat stays exactly 0
    t_det = np.array(SHORT.onsets) + np.array(rep["detection_delay_s"])
    for i in range(2):
        assert np.all(res.logs["C_hat"][res.t < t_det[i] - 1e-9, i] == 0.0)


# Regression of the short faulty run. Provenance: values printed by this test (`pytest -s
# tests/test_ch3_scenario.py -k regression`) at commit 230c6bf (law, scenario) on the project
# venv (numpy 2, pin 4.1), 2026-12-12. Tolerance rtol 1e-3: the run is deterministic, the
# tolerance only absorbs platform round-off. Checked: k_3 = 70.7 instead of 70 (+1 %) moves
# every error statistic by 0.66-0.89 %, i.e. 7-9 times the tolerance.
REGRESSION = {
    "joint1.healthy.max": 0.3047355535484904, "joint1.healthy.rmse": 0.21073315913172733,
    "joint1.faulty.max": 0.8630816054449867, "joint1.faulty.rmse": 0.6495721742834984,
    "joint2.healthy.max": 2.1173157038290564, "joint2.healthy.rmse": 1.5140385004081154,
    "joint2.faulty.max": 3.686705908587076, "joint2.faulty.rmse": 2.8109540760588625,
    "C_hat1_end": 1.439671974884039e-09, "C_hat2_end": 6.917331754606002e-10,
}


def _regression_values(res):
    ours, _ = ch3.case_metrics({"FTC": res}, SHORT)
    vals = {}
    for j in ("joint1", "joint2"):
        for w in ("healthy", "faulty"):
            for k in ("max", "rmse"):
                vals[f"{j}.{w}.{k}"] = ours["FTC"][j][w][k]
    vals["C_hat1_end"] = float(res.logs["C_hat"][-1, 0])
    vals["C_hat2_end"] = float(res.logs["C_hat"][-1, 1])
    return vals


def test_short_run_regression(short_faulty):
    rho, res = short_faulty
    vals = _regression_values(res)
    print(vals)
    for k, v in REGRESSION.items():
        assert vals[k] == pytest.approx(v, rel=1e-3), (k, vals[k], v)


def test_shared_prefixes_are_bit_identical(robot):
    """The prefixes the chapter's module docstring ("Runs") counts as reusable: the healthy
    calibration is the table run's BC2, the figure case is the table case before its first
    onset, and FTC without a detection is BC2 (the leakage is exactly 0 before its onset)."""
    from dataclasses import replace
    T = 0.05
    tables = replace(ch3.CASES["tables"], t_end=T)
    figures = replace(ch3.CASES["figures"], t_end=T)
    _, cal = ch3.calibrate_thresholds(robot, t_end=T, t_arm=0.0)
    runs = {"calibration": cal["run"],
            "tables BC2": ch3.run_case(robot, tables, None, modes=("BC2",))["BC2"],
            "figures BC2": ch3.run_case(robot, figures, None, modes=("BC2",))["BC2"],
            "tables FTC": ch3.run_case(robot, tables, np.array([1e12, 1e12]),
                                       modes=("FTC",))["FTC"]}
    ref = runs["tables BC2"]
    for name, r in runs.items():
        for k in ("t", "x", "u", "u_cmd"):
            assert np.array_equal(getattr(r, k), getattr(ref, k)), (name, k)
        for k in ref.logs:
            assert np.array_equal(r.logs[k], ref.logs[k]), (name, k)
    # the faults differ only after the onsets: the recorded leakage is 0 in every run
    assert not np.any(runs["figures BC2"].truth["C_t"]) and not np.any(ref.truth["C_t"])
