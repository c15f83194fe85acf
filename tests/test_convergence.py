"""Convergence of every chapter's tables in the plant step (hydrobs.report.convergence).

The slow tests run each chapter at its plant step and at half of it and require every table
metric to move by less than 1 %. The default selection checks the comparison itself and the
step refinement on a short run."""

from __future__ import annotations

import json

import pytest

from hydrobs.errors import ParameterError
from hydrobs.report import convergence
from hydrobs.scenarios import ch2


def _doc(x):
    return {"chapter": "chX", "cases": {"a": {"controllers": {"C": {"joint1": {"w": {
        "max": x, "mean": 0.5 * x, "std": 0.0, "rmse": x, "unit": "deg"}}}}}}}


def test_compare_reports_the_largest_relative_change():
    c = convergence.compare(_doc(1.0), _doc(1.02))
    assert c["cells"] == 4
    assert c["max_rel_change"] == pytest.approx(0.02 / 1.02)
    assert c["worst_cell"] in ("a/C/joint1/w/max", "a/C/joint1/w/rmse")
    assert set(c["over_tolerance"]) == {"a/C/joint1/w/max", "a/C/joint1/w/mean",
                                        "a/C/joint1/w/rmse"}
    same = convergence.compare(_doc(1.0), _doc(1.0))
    assert same["max_rel_change"] == 0.0 and same["over_tolerance"] == {}
    with pytest.raises(ParameterError, match="different tables"):
        other = _doc(1.0)
        other["cases"]["b"] = other["cases"].pop("a")
        convergence.compare(_doc(1.0), other)


def test_plant_step_divided_restores_the_step_and_checks_the_factor():
    dt = ch2.DT_PLANT
    with convergence.plant_step_divided(ch2, 2) as fine:
        assert fine == dt / 2 and ch2.DT_PLANT == dt / 2
    assert ch2.DT_PLANT == dt
    with pytest.raises(ParameterError, match="factor"):
        with convergence.plant_step_divided(ch2, 0.5):
            pass
    with pytest.raises(ParameterError, match="factor"):
        with convergence.plant_step_divided(ch2, True):
            pass


def test_a_base_folder_without_metrics_is_refused_before_any_run(tmp_path):
    with pytest.raises(ParameterError, match="holds no metrics.json"):
        convergence.check("ch2", tmp_path / "out", base=tmp_path / "nothing")
    assert not (tmp_path / "out").exists()


def test_refined_step_reaches_the_simulation():
    """The refined constant is what a chapter's run uses: twice the plant steps per tick."""
    res, *_ = ch2.run_case("hyq_leg", t_end=0.01)
    with convergence.plant_step_divided(ch2, 2):
        fine, *_ = ch2.run_case("hyq_leg", t_end=0.01)
    assert fine.counters["plant_steps"] == 2 * res.counters["plant_steps"]


@pytest.mark.slow
def test_check_on_a_quick_chapter_runs_the_refined_step(tmp_path):
    """The refined run really runs at the refined step (its saved runs hold twice the plant
    steps), the base at the chapter's; the comparison covers every table cell."""
    import json as _json
    c = convergence.check("ch2", tmp_path, quick=True, workers=1)
    assert c["dt_plant_refined_s"] == ch2.DT_PLANT / 2 and c["cells"] > 100
    man = {k: _json.loads((tmp_path / k / "ch2" / "manifest.json").read_text())
           for k in ("base", "refined")}
    assert man["base"]["overrides"] == []
    assert man["refined"]["overrides"] == [["hydrobs.scenarios.ch2", "DT_PLANT",
                                             ch2.DT_PLANT / 2]]
    assert ch2.DT_PLANT == 1e-4          # restored in this process


def test_statement_quotes_the_record():
    rec = json.loads(convergence.RECORD.read_text(encoding="utf-8"))
    for cid in ("ch2", "ch3", "ch4", "ch5"):
        text = convergence.statement(cid)
        assert f"{100 * rec[cid]['max_rel_change']:.3g} %" in text, text
        assert rec[cid]["worst_cell"] in text


SWITCHING = pytest.mark.xfail(strict=True, reason=(
    "the discontinuous ESMO (eq. 2.13) and the SMO of chapter 2 chatter at the sample rate; "
    "their step-window statistics change by 20-80 % at half the plant step and again at a "
    "quarter (not a converged function of the integration); the other four observers "
    "converge to 1e-6"))


@pytest.mark.slow
@pytest.mark.parametrize("chapter", [pytest.param("ch2", marks=SWITCHING), "ch3", "ch4", "ch5"])
def test_tables_change_less_than_one_percent_at_half_the_plant_step(chapter, tmp_path):
    c = convergence.check(chapter, tmp_path, workers=2)
    if chapter == "ch2":       # the claim that does hold there: every continuous observer
        assert all(k.split("/")[1] in ("ESMO", "SMO") for k in c["over_tolerance"])
    assert c["max_rel_change"] < convergence.TOLERANCE, (
        f"{chapter}: {len(c['over_tolerance'])} of {c['cells']} table metrics move by 1 % or "
        f"more at half the plant step; the largest {c['worst_cell']} {c['worst_values']}")
