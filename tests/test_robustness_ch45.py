"""The robustness studies of chapters 4 and 5 under real sensors
(:mod:`hydrobs.scenarios.robustness.ch4`, :mod:`hydrobs.scenarios.robustness.ch5`): rows,
reports, the claims their READMEs state, and that a sensor set whose effects never start
changes nothing (bit for bit) against ideal sensors."""

import json
import math

import numpy as np
import pytest

from hydrobs.control.admittance import AdmittanceControllerParams
from hydrobs.report.chapters.robustness import ch4 as r4
from hydrobs.report.chapters.robustness import ch5 as r5
from hydrobs.scenarios import ch4, ch5
from hydrobs.scenarios.registry import get
from hydrobs.scenarios.robustness import ch4 as s4
from hydrobs.scenarios.robustness import ch5 as s5
from hydrobs.sim import Sensor, SensorFault, SensorSet


def _never(key):
    """A non-ideal sensor set whose only effect (a bias fault) starts after every run."""
    return SensorSet({key: Sensor(faults=(SensorFault("bias", 1e9, 1.0),))}, seed=3)


def _from_now(key):
    """A bias of 1000 (signal units) on ``key`` from t = 0."""
    return SensorSet({key: Sensor(faults=(SensorFault("bias", 0.0, 1000.0),))})


# ------------------------------------------------------------------------------ chapter 4
T4 = (0.15, 0.75, 0.85)       # force on, off, horizon [s]: both steps and a late contact


@pytest.fixture(scope="module")
def ch4_rows():
    return (s4._rows_for("Proposed-eta5", 12, (0.0, 20.0), *T4)
            + s4._rows_for("ESOC", 12, (0.0, 20.0), *T4))


def test_ch4_registered():
    ch = get("ch4")
    assert ch.robustness_jobs is not None and ch.robustness_report is not None
    js = ch.robustness_jobs(True)
    assert js and all(j.name.startswith("robustness-") for j in js)
    assert all(j.deps == (ch4.COMPILE_JOB,) for j in js)
    assert len({j.name for j in s4.jobs(False)}) == len(s4.jobs(False))


def test_ch4_rows_have_the_declared_fields(ch4_rows):
    assert len(ch4_rows) == 3                    # ESOC reads no load cell: one run
    for r in ch4_rows:
        assert set(r) == set(s4.FIELDS)
        assert r["status"] == "completed"
        for k in ("force_rms_N", "force_rms_contact_N", "force_peak_N", "adm_max_mm",
                  "adm_rms_mm", "adm_rms_contact_mm"):
            assert r[k] is not None and math.isfinite(r[k]) and r[k] >= 0.0
    assert [r["load_cells"] for r in ch4_rows] == [True, True, False]
    assert ch4_rows[2]["lc_noise_N"] is None
    json.dumps(ch4_rows)                         # small, plain rows


def test_ch4_sensor_set_that_never_acts_is_bit_identical():
    case = s4.study_case(*T4)
    a = ch4.run_one(case, "Proposed-eta5", t_end=0.4)
    b = ch4.run_one(case, "Proposed-eta5", t_end=0.4, sensors=_never("F"))
    assert "sensors" in b.meta and "sensors" not in a.meta
    assert s4.run_metrics(case, a) == s4.run_metrics(case, b)
    for k in ("F_c_hat", "p", "p_c"):
        assert np.array_equal(np.asarray(a.logs[k]), np.asarray(b.logs[k]))
    assert np.array_equal(a.u, b.u) and np.array_equal(a.x, b.x)


def test_ch4_readme_claim_which_controller_reads_the_load_cells():
    """README: the proposed controller and ESOLCC read the load cells, ESOC does not; the
    study puts sensors on q (all) and F (load-cell controllers), pressures ideal."""
    assert AdmittanceControllerParams.by_name("Proposed").load_cells
    assert AdmittanceControllerParams.by_name("ESOLCC").load_cells
    assert not AdmittanceControllerParams.by_name("ESOC").load_cells
    case = s4.study_case(*T4)
    a = ch4.run_one(case, "ESOC", t_end=0.1)
    b = ch4.run_one(case, "ESOC", t_end=0.1, sensors=_from_now("F"))
    assert np.array_equal(a.u, b.u)              # ESOC ignores a 1 kN load-cell bias
    a = ch4.run_one(case, "Proposed-eta5", t_end=0.1)
    b = ch4.run_one(case, "Proposed-eta5", t_end=0.1, sensors=_from_now("F"))
    assert not np.array_equal(a.u, b.u)          # the proposed controller does not
    assert set(s4.sensors_for("Proposed-eta5", 17, 1.0).sensors) == {"q", "F"}
    assert set(s4.sensors_for("ESOC", 17, 1.0).sensors) == {"q"}


def test_ch4_report_and_headline(ch4_rows, tmp_path):
    results = {"robustness-a": ch4_rows[:2], "robustness-b": ch4_rows[2:]}
    doc = r4.report(tmp_path, results, quick=True)
    text = (tmp_path / "README.md").read_text()
    assert "beyond the thesis" in text and "**Quick mode**" in text
    assert f"Headline: {doc['headline']}" in text
    saved = json.loads((tmp_path / "ch4_robustness.json").read_text())
    assert saved["headline"] == doc["headline"] and len(saved["rows"]) == 3
    assert (tmp_path / "ch4_robustness.csv").read_text().splitlines()[0].split(",") == \
        list(s4.FIELDS)
    assert (tmp_path / "ch4_robustness.png").stat().st_size > 10_000
    # the headline's numbers are the rows': the finest sensors (12 bits, no noise) and the
    # worst setting of the grid
    p0, p20, esoc = ch4_rows
    h = doc["headline"]
    assert h.startswith(f"Proposed-eta5: contact-force RMS error {p0['force_rms_N']:.3g} N "
                        "with the finest sensors, at most "
                        f"{max(p0['force_rms_N'], p20['force_rms_N']):.3g} N")
    assert f"max p - p_ideal {p0['adm_max_mm']:.3g} mm with the finest sensors" in h
    assert (f"ESOC (no load cells): contact-force RMS error {esoc['force_rms_N']:.3g} N with "
            f"the finest sensors, at most {esoc['force_rms_N']:.3g} N (12 bits)") in h
    assert "did not complete" not in h
    # one line in the table per row
    assert text.count("| Proposed-eta5 |") == 2 and text.count("| ESOC |") == 1


# ------------------------------------------------------------------------------ chapter 5
@pytest.fixture(scope="module")
def ch5_rows():
    # delay 5 makes the proposed controller leave the bound in the first second
    return s5._rows_for("case1", "Proposed controller", 17, (0, 5), 1.2)


def test_ch5_registered():
    ch = get("ch5")
    assert ch.robustness_jobs is not None and ch.robustness_report is not None
    js = ch.robustness_jobs(True)
    assert js and all(j.name.startswith("robustness-") for j in js)
    assert all(j.deps == (ch5.COMPILE_JOB,) for j in js)
    assert len({j.name for j in s5.jobs(False)}) == len(s5.jobs(False))


def test_ch5_rows_have_the_declared_fields(ch5_rows):
    assert len(ch5_rows) == 2
    for r in ch5_rows:
        assert set(r) == set(s5.FIELDS)
    ok, bad = ch5_rows
    assert not ok["violated"] and ok["first_violation_s"] is None and ok["min_margin_mm"] > 0
    assert ok["n_samples_outside"] == 0
    assert bad["violated"] and bad["first_violation_s"] is not None
    assert bad["min_margin_mm"] is None or bad["min_margin_mm"] < 0.0
    assert bad["n_samples_outside"] > 0
    json.dumps(ch5_rows)


def test_ch5_readme_claims_sensors_and_true_margin():
    """README: the plant measures "q" only; the margin is k_n - |eps_n| from the true tip, the
    controller's own (sensed) margin beside it (equal with ideal sensors)."""
    setup = ch5.build_case("case1", t_end=0.3)
    assert set(setup.plant.measure(0.0, setup.x0)) == {"q"}
    velocity = {c: ch5.make_controller(setup, c).params()["velocity"] for c in s5.CONTROLLERS}
    assert velocity == {"Proposed controller": "eso", "ESO-DCC": "eso", "DCC": "difference"}
    res = ch5.run_one(setup, "Proposed controller", t_end=0.3)
    np.testing.assert_allclose(s5.true_margin(setup, res), res.logs["margin"], rtol=0,
                               atol=1e-12)
    res = ch5.run_one(setup, "Proposed controller", t_end=0.3, sensors=s5.sensors_for(12, 0))
    # a 12-bit encoder: the sensed and true margins differ, by at most a few quantization steps
    d = np.abs(s5.true_margin(setup, res) - res.logs["margin"])
    assert d.max() > 0.0 and d.max() < 5e-3


def test_ch5_sensor_set_that_never_acts_is_bit_identical():
    setup = ch5.build_case("case1", t_end=0.3)
    a = ch5.run_one(setup, "Proposed controller", t_end=0.3)
    b = ch5.run_one(setup, "Proposed controller", t_end=0.3, sensors=_never("q"))
    assert "sensors" in b.meta and "sensors" not in a.meta
    assert s5.margin_metrics(setup, a) == s5.margin_metrics(setup, b)
    for k in ("eps", "margin", "x3_hat"):
        assert np.array_equal(np.asarray(a.logs[k]), np.asarray(b.logs[k]))
    assert np.array_equal(a.u, b.u) and np.array_equal(a.x, b.x)


def test_ch5_report_and_headline(ch5_rows, tmp_path):
    doc = r5.report(tmp_path, {"robustness-x": ch5_rows}, quick=True)
    text = (tmp_path / "README.md").read_text()
    assert "beyond the thesis" in text and "**Quick mode**" in text
    assert f"Headline: {doc['headline']}" in text
    saved = json.loads((tmp_path / "ch5_robustness.json").read_text())
    assert saved["headline"] == doc["headline"] and len(saved["rows"]) == 2
    assert (tmp_path / "ch5_robustness.csv").read_text().splitlines()[0].split(",") == \
        list(s5.FIELDS)
    assert (tmp_path / "ch5_case1_margin.png").stat().st_size > 10_000
    bad = ch5_rows[1]
    h = doc["headline"]
    assert "keeps the margin > 0 down to 17 bits with 0 periods of delay" in h
    assert "up to 0 periods of delay at 17 bits" in h
    assert "at 17 bits and 5 periods it violates the bound by" in h
    assert f"first at t = {bad['first_violation_s']:.3f} s" in h
    if bad["status"] != "completed":
        assert f"{bad['status']} at {bad['t_last_s']:.3g} s)" in h
        assert h.endswith("; 1 of 2 settings do not complete (at 5 periods)")
    lim = doc["limits"][0]
    assert lim["coarsest_bits_kept_at_delay_0"] == 17 and lim["largest_delay_kept_at_17_bits"] == 0
    assert not lim["kept_everywhere"] and len(lim["violations"]) == 1


def test_ch5_headline_logic_on_synthetic_rows():
    def row(b, d, m, tv=None, status="completed"):
        return {"case": "case2", "controller": "Proposed controller", "bits": b, "delay": d,
                "status": status, "t_last_s": 3.0, "min_margin_mm": m, "t_min_margin_s": 2.5,
                "violated": m is None or m <= 0, "first_violation_s": tv,
                "n_samples_outside": 0 if m and m > 0 else 5, "min_margin_sensed_mm": m}
    rows = [row(20, 0, 2.0), row(20, 1, 1.0), row(20, 2, -3.0, 2.51), row(14, 0, 1.5),
            row(12, 0, -0.5, 2.52), row(12, 2, None, 1.1, "diverged")]
    h = r5.headline(rows)
    assert h.startswith("case2: the proposed controller keeps the margin > 0 down to 14 bits "
                        "with 0 periods of delay and up to 1 periods of delay at 20 bits")
    assert "at 20 bits and 2 periods it violates the bound by 3 mm (first at t = 2.510 s)" in h
    assert "at 12 bits and 0 periods it violates the bound by 0.5 mm (first at t = 2.520 s)" in h
    assert h.endswith("; 1 of 6 settings do not complete (at 2 periods)")
