"""Chapter 3 scenario: the thesis tables as transcribed, the reading of the matched
disturbance, tracking with everything off, detection + identification on a short faulty run,
and a short-horizon regression of the metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.report.chapters import ch3 as ch3_report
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
    err = np.degrees(np.abs(res.logs["z1"][m]))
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


#: a short case for the run that stops: onset 1 before the stop, onset 2 and the faulty window
#: after it (step faults, detection armed from T_ARM = 1 s)
STOPS = ch3.Ch3Case("stops", 1.6, (1.1, 1.45), rate=math.inf,
                    windows={"healthy": (0.5, 1.0), "faulty": (1.5, 1.6)})
T_STOP = 1.3


def test_a_run_that_stops_is_reported_with_its_time_not_as_completed(robot, monkeypatch,
                                                                    tmp_path):
    """An FTC run that stops (the reference turns NaN at 1.3 s, so the controller output is
    non-finite) keeps its partial result in the chapter's job: its health says where it
    stopped, its metrics keep only the healthy window (the faulty one was not reached), the
    rankings and ratios that need its faulty window are not computed, the fault it stopped
    before is "not reached", and the tables print "Proposed control (<status> at t = 1.3 s)"
    with "–" for the cells it did not reach. BC2 and BCA complete. The chapter's report
    (figures, metrics.json, tables.md) is built from these jobs' values."""
    from dataclasses import replace
    from types import SimpleNamespace

    from hydrobs.report.tables import health_markdown
    saved = []
    ctx = SimpleNamespace(deps={"cal": {"rho": np.array([2e4, 2e4])}}, progress=False,
                          save_run=lambda res, name: saved.append((name, res.status)))
    runs = {m: ch3._case_job(ctx, case=STOPS, mode=m, calibration=None, run_file=f"{m}.npz",
                             figures=True) for m in ("BC2", "BCA")}
    orig = ch3.SinusoidalReference.into
    t_nan = [0.02]

    def broken(self, t, out):
        orig(self, t, out)
        if t >= t_nan[0]:
            out[0] = math.nan
        return out

    monkeypatch.setattr(ch3.SinusoidalReference, "into", broken)
    with pytest.raises(hydrobs.errors.SimulationError):      # without keep_partial: raises
        ch3.run_case(robot, replace(STOPS, t_end=0.05), None, modes=("BC2",))
    t_nan[0] = T_STOP
    runs["FTC"] = ch3._case_job(ctx, case=STOPS, mode="FTC", calibration="cal",
                                run_file="FTC.npz", figures=True)
    monkeypatch.undo()
    h = runs["FTC"]["health"]
    status = h["status"]
    assert status != "completed" and abs(h["t_final_s"] - T_STOP) < 2e-3, h
    assert ("FTC.npz", status) in saved and ("BC2.npz", "completed") in saved
    assert all(runs[m]["health"]["status"] == "completed" for m in ("BC2", "BCA"))
    # metrics: the healthy window only, equal to BC2's (FTC = BC2 before a detection)
    ours = {m: r["ours"] for m, r in runs.items()}
    for j in ("joint1", "joint2"):
        assert set(ours["FTC"][j]) == {"healthy"} and set(ours["BC2"][j]) == {"healthy",
                                                                              "faulty"}
        assert ours["FTC"][j]["healthy"] == ours["BC2"][j]["healthy"]
        assert set(runs["FTC"]["signed"][j]) == {"healthy"}
    # rankings / ratios needing FTC's faulty window: not computed; the healthy ones are
    checks = ch3_report.ranking_checks(ours)
    for v in checks.values():
        assert v["faulty_FTC_beats_BC2"] is None and v["faulty_FTC_matches_BCA"] is None
        assert v["healthy_FTC_matches_BC2"] is True and isinstance(v["healthy_FTC_beats_BCA"],
                                                                  bool)
    ratio = ch3_report.ratio_to_thesis(ours)
    assert ratio["FTC"]["joint1"]["faulty"]["rmse"] is None
    assert ratio["BC2"]["joint1"]["faulty"]["rmse"] == pytest.approx(
        ours["BC2"]["joint1"]["faulty"]["rmse"] / ch3.THESIS_TABLES["BC2"]["joint1"]["faulty"][
            "rmse"])
    # faults: the first reached (onset 1.1 s, detected with rho 2e4 against ~1e5 N/s), the
    # second (1.45 s) and the faulty window not
    f = runs["FTC"]["faults"]
    assert f["fault_status"][1] == "not reached" and f["detection_delay_s"][1] is None
    assert f["false_alarm"][1] is None
    assert f["fault_status"][0] == "detected" and 0.0 <= f["detection_delay_s"][0] < 0.1, f
    assert f["identification"]["max_rel_error"] is None
    assert abs(f["stopped_at_s"] - T_STOP) < 2e-3
    # the tables' text
    health = {m: r["health"] for m, r in runs.items()}
    label = f"Proposed control ({status} at t = 1.3 s)"
    md = ch3_report._table_md(ours, "stops", "", health)
    rows = [ln for ln in md.splitlines() if ln.startswith("| ")]
    ftc_rows = [ln for ln in rows if ln.startswith(f"| {label} |")]
    assert len(ftc_rows) == 4, md                      # one per table (max, mean, std, rmse)
    for ln in ftc_rows:
        cells = [c.strip() for c in ln.strip("|").split("|")][1:]
        assert cells[0][0].isdigit() and cells[2][0].isdigit()         # healthy: numbers
        assert cells[1].startswith("– / ") and cells[3].startswith("– / ")   # faulty: "–"
    assert all(not c.strip().startswith("–") for ln in rows if ln.startswith("| BC2 |")
               for c in ln.strip("|").split("|"))
    assert "did not reach" in md
    assert f"| FTC | {status} at t = 1.3 s |" in health_markdown(health)
    rank = ch3_report.ranking_text("stops", checks)
    assert "Not checked" in rank and "faulty_FTC_beats_BC2" in rank.split("Not checked")[1]
    assert "faulty_FTC_beats_BC2" not in rank.split("Not checked")[0]
    text = ch3_report.fault_text("stops", np.array([2e4, 2e4]), f)
    assert "'not reached']" in text and "stopped at t = 1.3 s" in text and "–" in text, text
    # the whole report from the jobs' values (this case as the quick one): figures of runs of
    # different lengths, metrics.json valid, tables.md with the stopped run's label
    import json

    from hydrobs.report.tables import validate_metrics
    assert len(runs["FTC"]["figure_run"].t) < len(runs["BC2"]["figure_run"].t)
    monkeypatch.setattr(ch3, "_cases", lambda quick: {"quick": STOPS})
    results = {"calibration": {"rho": np.array([2e4, 2e4]), "info": {}, "health": None},
               **{f"quick-{m}": r for m, r in runs.items()}}
    ch3_report.report(tmp_path, results, quick=True)
    validate_metrics(json.loads((tmp_path / "metrics.json").read_text()))
    doc = json.loads((tmp_path / "metrics.json").read_text())["cases"]["quick"]
    assert doc["health"]["FTC"]["status"] == status
    assert doc["extra"]["ranking"]["joint1.rmse"]["faulty_FTC_beats_BC2"] is None
    tables = (tmp_path / "tables.md").read_text()
    assert f"| {label} |" in tables and "'not reached']" in tables
    assert len(list((tmp_path / "figures").glob("fig3-*_stops.png"))) == 9


@pytest.mark.parametrize("kw", [dict(t_end=0.5), dict(t_end=2.0, t_arm=2.0),
                                dict(t_end=math.nan), dict(t_end=2.0, t_arm=-0.1)])
def test_calibration_window_must_be_inside_the_run(robot, kw):
    """A window [t_arm, t_end] that is empty or not finite is refused before the run, naming
    the values and the thesis's window (it failed inside numpy before)."""
    from hydrobs.errors import ParameterError
    with pytest.raises(ParameterError, match=r"0 <= t_arm < t_end.*t_arm = 1 s to t_end = 9 s"):
        ch3.calibrate_thresholds(robot, **kw)
