"""Metrics against hand-computed values; settling/peak helpers; metrics.json, Markdown, CSV."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hydrobs.errors import NonFiniteError, ParameterError, ShapeError
from hydrobs.report import tables
from hydrobs.sim import metrics as M

T = np.array([0.0, 1.0, 2.0, 3.0])
E = np.array([1.0, -1.0, 2.0, 0.0])


def test_error_metrics_hand_computed():
    m = M.error_metrics(T, E, unit="deg")
    # max|e| = 2; mean|e| = (1+1+2+0)/4 = 1; |e| deviations from 1: (0, 0, 1, -1), population
    # variance of |e| = 2/4; rmse = sqrt((1+1+4+0)/4)
    assert m == {"max": 2.0, "mean": 1.0, "std": math.sqrt(0.5), "rmse": math.sqrt(1.5),
                 "unit": "deg"}
    # the signed form: mean e = 0.5, deviations (0.5, -1.5, 1.5, -0.5), variance 5/4
    assert M.error_metrics(T, E, std_of="signed")["std"] == math.sqrt(1.25)
    w = M.error_metrics(T, E, window=(1.0, 2.0))          # closed window: e = (-1, 2)
    assert w["max"] == 2.0 and w["mean"] == 1.5 and w["std"] == 0.5
    assert M.error_metrics(T, E, window=(1.0, 2.0), std_of="signed")["std"] == 1.5
    assert w["rmse"] == pytest.approx(math.sqrt(2.5), rel=1e-15)
    s = M.error_metrics(T, E, scale=180 / math.pi, unit="deg")
    assert s["max"] == pytest.approx(2 * 180 / math.pi) and s["unit"] == "deg"
    open_end = M.error_metrics(T, E, window=(2.0, None))   # e = (2, 0)
    assert open_end["mean"] == 1.0 and open_end["std"] == 1.0
    with pytest.raises(ParameterError, match="std_of"):
        M.error_metrics(T, E, std_of="abs ")


def test_std_is_of_the_absolute_error_as_in_the_thesis_tables():
    """The thesis's rows satisfy RMSE^2 = mean^2 + std^2: the identity of mean and std of |e|
    (it fails for the std of the signed error of a biased signal)."""
    rng = np.random.default_rng(3)
    t = np.arange(500) * 1e-3
    e = 0.3 + rng.standard_normal(500)
    m = M.error_metrics(t, e)
    assert m["rmse"] ** 2 == pytest.approx(m["mean"] ** 2 + m["std"] ** 2, rel=1e-12)
    sd = M.error_metrics(t, e, std_of="signed")["std"]
    assert abs(m["rmse"] ** 2 - (m["mean"] ** 2 + sd ** 2)) > 0.1


def test_error_metrics_per_component_and_errors():
    e2 = np.column_stack((E, -2 * E))
    out = M.error_metrics(T, e2, unit="mm")
    assert isinstance(out, list) and len(out) == 2
    assert out[1]["max"] == 4.0 and out[1]["mean"] == 2.0 and out[1]["std"] == 2 * math.sqrt(0.5)
    with pytest.raises(ParameterError, match="no sample"):
        M.error_metrics(T, E, window=(5.0, 6.0))
    with pytest.raises(ParameterError):
        M.error_metrics(T, E, window=(2.0, 1.0))
    with pytest.raises(ShapeError):
        M.error_metrics(T, E[:3])
    with pytest.raises(NonFiniteError):
        M.error_metrics(T, np.array([1.0, np.nan, 0.0, 0.0]))
    # NaN outside the window does not matter
    assert M.error_metrics(T, np.array([np.nan, 1.0, 1.0, 1.0]), window=(1, 3))["max"] == 1.0


def test_metrics_table_builds_the_signal_window_level():
    t = np.linspace(0, 2, 201)
    e = np.column_stack((np.sin(t), np.cos(t)))
    tab = M.metrics_table(t, e, {"all": None, "late": (1.0, 2.0)}, ["joint1", "joint2"],
                          unit="rad")
    assert set(tab) == {"joint1", "joint2"} and set(tab["joint1"]) == {"all", "late"}
    assert tab["joint2"]["late"] == M.error_metrics(t, e[:, 1], window=(1.0, 2.0), unit="rad")


def test_time_to_band_first_order_step():
    tau = 0.2
    t = np.arange(0, 3, 1e-3)
    err = np.where(t < 0.5, 1.0, np.exp(-(t - 0.5) / tau))        # step at 0.5 s, height 1
    ts = M.time_to_band(t, err, ref_level=1.0, band=0.05, after=0.5)
    assert ts == pytest.approx(tau * math.log(20), abs=1e-3)
    assert M.time_to_band(t, err, 1.0, band=1e-9, after=0.5) is None      # never settles
    wobble = err.copy()
    wobble[2500] = 0.5                                           # leaves the band again at 2.5 s
    assert M.time_to_band(t, wobble, 1.0, 0.05, after=0.5) == pytest.approx(2.501 - 0.5)
    assert M.time_to_band(t, wobble, 1.0, 0.05, after=0.5, stay=False) == pytest.approx(ts)
    with pytest.raises(ParameterError):
        M.time_to_band(t, err, ref_level=0.0)


def test_peak_overshoot_first_crossing():
    t = np.linspace(0, 1, 11)
    e = np.array([0, 1, 3, -4, 2, 0, 0, 0, 0, 0, 0], dtype=float)
    assert M.peak(t, e) == (pytest.approx(0.3), -4.0)
    assert M.peak(t, e, window=(0.35, 1.0)) == (pytest.approx(0.4), 2.0)
    y = np.array([0, 0.5, 1.2, 1.1, 1.0, 1.0, 1, 1, 1, 1, 1], dtype=float)
    assert M.overshoot(t, y, y_final=1.0, y_initial=0.0) == pytest.approx(0.2)
    assert M.overshoot(t, np.minimum(y, 1.0), 1.0, 0.0) == 0.0
    assert M.first_crossing(t, y, 1.0) == pytest.approx(0.2)
    assert M.first_crossing(t, y, 1.15, after=0.25, direction="down") == pytest.approx(0.3)
    assert M.first_crossing(t, y, 5.0) is None


def _cases():
    leaf = {"max": 1.0, "mean": 0.5, "std": 0.25, "rmse": 0.6, "unit": "deg"}
    return {"case1": {"controllers": {"Proposed": {"joint1": {"healthy": leaf}},
                                      "BC2": {"joint1": {"healthy": dict(leaf, max=2.0)}}},
                      "thesis": {"Proposed": {"joint1": {"healthy": {"max": 0.9, "unit": "deg",
                                                                      "mean": None}}}},
                      "extra": {"detection_time_s": 0.12}}}


def test_metrics_json_round_trip_and_validation(tmp_path):
    doc = tables.write_metrics_json(tmp_path / "metrics.json", "ch3", _cases())
    back = tables.load_metrics_json(tmp_path / "metrics.json")
    assert back == doc == json.loads(json.dumps(doc))
    assert back["cases"]["case1"]["extra"]["detection_time_s"] == 0.12
    bad = _cases()
    del bad["case1"]["controllers"]["BC2"]["joint1"]["healthy"]["rmse"]
    with pytest.raises(ParameterError, match="rmse"):
        tables.write_metrics_json(tmp_path / "m2.json", "ch3", bad)
    bad = _cases()
    bad["case1"]["controllers"]["BC2"]["joint1"]["healthy"]["max"] = float("nan")
    with pytest.raises(ParameterError, match="finite"):
        tables.write_metrics_json(tmp_path / "m2.json", "ch3", bad)
    with pytest.raises(ParameterError, match="controllers"):
        tables.write_metrics_json(tmp_path / "m2.json", "ch3", {"c": {"thesis": {}}})
    with pytest.raises(ParameterError, match="unit"):
        tables.validate_metrics({"chapter": "ch3", "cases": {"c": {"controllers": {
            "X": {"s": {"w": {"max": 1, "mean": 1, "std": 1, "rmse": 1}}}}}}})
    assert not (tmp_path / "m2.json").exists()


def test_markdown_and_csv(tmp_path):
    p = tables.write_tables_md(tmp_path / "tables.md", "ch3", _cases(), title="Chapter 3",
                               notes={"case1": "BC2 differs because ..."})
    text = p.read_text()
    assert text.startswith("# Chapter 3")
    assert "| Proposed | joint1 | healthy | 1 / 0.9 | 0.5 / – | 0.25 / – | 0.6 / – | deg |" in text
    assert "| BC2 | joint1 | healthy | 2 / – |" in text and "BC2 differs" in text
    rows = tables.metrics_rows("ch3", _cases())
    assert len(rows) == 4 + 4 + 1
    c = tables.write_metrics_csv(tmp_path / "metrics.csv", "ch3", _cases()).read_text()
    assert c.splitlines()[0] == "chapter,case,source,controller,signal,window,stat,value,unit"
    assert "ch3,case1,thesis,Proposed,joint1,healthy,max,0.9,deg" in c
    assert tables.markdown_table(["a", "b"], [[1, "x|y"]]).splitlines()[2] == "| 1 | x\\|y |"
