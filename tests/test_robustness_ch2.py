"""The robustness layer: a chapter with a study runs it with ``--robustness`` into
``<out>/<id>/robustness/`` in the same run and folder; a later run without it is refused
(it would drop the study); and chapter 2's study says what its README states: on a coarse
encoder the best ESO bandwidth is below the thesis's 150 rad/s, on a fine one it is not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.report.chapters.robustness import ch2 as study_report
from hydrobs.report.chapters.robustness import write_study
from hydrobs.runner import Job, reproduce
from hydrobs.scenarios.registry import Chapter, with_robustness
from hydrobs.scenarios.robustness import ch2 as study
from hydrobs.scenarios.robustness import leg_sensors


# ----------------------------------------------------------------- a toy chapter with a study
def _job(ctx, value):
    return value


def _report(out_dir, results, *, quick=False):
    from hydrobs.report.tables import write_metrics_json
    assert all(not k.startswith("robustness-") for k in results)
    leaf = {"max": results["main"], "mean": 1.0, "std": 0.5, "rmse": 1.0, "unit": "m"}
    write_metrics_json(out_dir / "metrics.json", "toy",
                       {"a": {"controllers": {"x": {"e": {"all": leaf}}}, "thesis": {}}})
    return {}


def _rjobs(quick=False):
    return [Job("robustness-a", _job, (1.5,)), Job("robustness-b", _job, (2.5,))]


def _rreport(d, results, *, quick=False):
    assert sorted(results) == ["robustness-a", "robustness-b"]
    write_study(d, "toy_robustness", {"headline": "sum", "quick": quick},
                [{"job": k, "value": v} for k, v in sorted(results.items())])
    return {}


def _jobs(quick=False):
    return [Job("main", _job, (3.0,))]


TOY = Chapter(id="toy", title="toy", run=lambda *a, **k: {}, jobs=_jobs, report=_report,
              robustness_jobs=_rjobs, robustness_report=_rreport)


def test_the_study_runs_with_the_chapter_into_its_folder_and_a_plain_rerun_is_refused(tmp_path):
    rows = reproduce([with_robustness(TOY)], tmp_path)
    assert rows[0][1] == "ok", rows
    d = tmp_path / "toy"
    doc = json.loads((d / "robustness" / "toy_robustness.json").read_text())
    assert [r["value"] for r in doc["rows"]] == [1.5, 2.5]
    assert (d / "robustness" / "toy_robustness.csv").read_text().splitlines()[1:] == [
        "robustness-a,1.5", "robustness-b,2.5"]
    man = json.loads((d / "manifest.json").read_text())
    assert {"robustness-a", "robustness-b", "main"} <= set(man["jobs"])
    assert "robustness/toy_robustness.json" in man["files"]
    with pytest.raises(ParameterError, match="robustness-a"):
        reproduce([TOY], tmp_path)                      # would drop the study
    assert reproduce([TOY], tmp_path, force=True)[0][1] == "ok"
    assert not (d / "robustness").exists()
    assert reproduce([TOY], tmp_path)[0][1] == "ok"     # the same plain run again: fine


def test_robustness_declarations_are_checked():
    with pytest.raises(ParameterError, match="robustness"):
        Chapter(id="x", title="x", run=lambda *a, **k: {}, jobs=_jobs, report=_report,
                robustness_jobs=_rjobs)
    with pytest.raises(ParameterError, match="no robustness study"):
        with_robustness(Chapter(id="x", title="x", run=lambda *a, **k: {}, jobs=_jobs,
                                report=_report))
    bad = Chapter(id="x", title="x", run=lambda *a, **k: {}, jobs=_jobs, report=_report,
                  robustness_jobs=lambda q=False: [Job("extra", _job, (1,))],
                  robustness_report=_rreport)
    with pytest.raises(ParameterError, match="robustness-"):
        with_robustness(bad).jobs(False)


def test_every_real_chapter_with_a_study_declares_robustness_jobs():
    from hydrobs.scenarios import registry
    ch2 = registry.get("ch2")
    names = [j.name for j in ch2.robustness_jobs(True)]
    assert names and all(n.startswith("robustness-") for n in names)
    assert len(names) == len(set(names))


def test_leg_sensor_set_figures():
    s = leg_sensors(seed=3)
    assert s.seed == 3 and set(s.sensors) == {"q", "P1", "P2", "F"}
    assert s.sensors["q"].step == pytest.approx(2 * np.pi / 2 ** 17)
    assert s.sensors["P1"].noise_std == pytest.approx(0.0025 * 250e5 / 2)
    assert leg_sensors(pressure_noise=1e4, pressure_bias=2e5).sensors["P2"].bias == 2e5


# ----------------------------------------------------------------- chapter 2's study
@pytest.fixture(scope="module")
def coarse_and_fine():
    omegas = (50.0, 150.0, 450.0)
    return (study._rows_for("hyq_leg", 12, [0.0], omegas, 0.8),
            study._rows_for("hyq_leg", 20, [0.0], omegas, 0.8))


def test_rows_have_their_fields_and_every_estimator(coarse_and_fine):
    rows = coarse_and_fine[0]
    assert {r["estimator"] for r in rows} == set(study.ESTIMATORS)
    for r in rows:
        assert set(r) == {"robot", "bits", "noise_rad", "estimator", "omega", "status",
                          "v_rmse", "tau_d_rmse"}
        assert r["status"] in ("ok", "unstable", "diverged")
        assert (r["v_rmse"] is None) == (r["status"] != "ok")
    fd = [r for r in rows if r["estimator"] == "backward diff."]
    assert all(r["tau_d_rmse"] is None for r in fd)          # velocity only


def test_coarse_encoders_want_a_lower_eso_bandwidth_than_fine_ones(coarse_and_fine):
    coarse, fine = (study_report.best_bandwidths(r) for r in coarse_and_fine)
    eso_c = next(b for b in coarse if b["estimator"] == "ESO")
    eso_f = next(b for b in fine if b["estimator"] == "ESO")
    assert eso_c["best_omega"] < 150.0 <= eso_f["best_omega"]
    assert eso_c["v_rmse"] > 3 * eso_f["v_rmse"]              # 12 bits cost accuracy
    assert eso_c["v_rmse"] < eso_c["v_rmse_at_150"]           # and the thesis's omega more


def test_the_kalman_filter_beats_the_backward_difference_on_coarse_encoders(coarse_and_fine):
    best = {b["estimator"]: b for b in study_report.best_bandwidths(coarse_and_fine[0])}
    assert best["Kalman"]["v_rmse"] < best["backward diff."]["v_rmse"]


def test_report_writes_json_csv_readme_and_figure(tmp_path, coarse_and_fine):
    results = {"robustness-hyq_leg-12bit": coarse_and_fine[0],
               "robustness-hyq_leg-20bit": coarse_and_fine[1]}
    doc = study_report.report(tmp_path, results, quick=True)
    assert doc["headline"].startswith("12 bits: best omega")
    for f in ("ch2_robustness.json", "ch2_robustness.csv", "README.md", "ch2_hyq_leg_best.png"):
        assert (tmp_path / f).is_file(), f
    text = (tmp_path / "README.md").read_text()
    assert "Quick mode" in text and "| ESO |" in text.replace("  ", " ")


def test_chapter_2_with_sensors_whose_effects_never_start_is_bit_identical():
    from hydrobs.scenarios import ch2
    from hydrobs.sim import Sensor, SensorFault, SensorSet
    never = SensorSet({"q": Sensor(faults=(SensorFault("bias", 1e9, 1.0),)),
                       "v": Sensor(faults=(SensorFault("gain", 1e9, 2.0),))}, seed=4)
    a_res, a_truth, case, _ = ch2.run_case("hyq_leg", t_end=0.8)
    b_res, b_truth, _, _ = ch2.run_case("hyq_leg", t_end=0.8, sensors=never)
    assert b_res.meta["sensors"]["seed"] == 4 and "sensors" not in a_res.meta
    assert np.array_equal(a_res.x, b_res.x) and np.array_equal(a_res.u, b_res.u)
    assert all(np.array_equal(a_res.logs[k], b_res.logs[k]) for k in a_res.logs)
    assert ch2.case_metrics(a_res, a_truth, case) == ch2.case_metrics(b_res, b_truth, case)
