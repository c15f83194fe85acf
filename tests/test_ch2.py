"""Chapter 2 scenario: `hydrobs reproduce ch2` in its quick mode writes a valid metrics.json,
tables, figures and runs, and its numbers agree with the observers' theory."""

from __future__ import annotations

import json
import statistics

import numpy as np
import pytest

from hydrobs.report.tables import validate_metrics
from hydrobs.report.chapters import ch2 as ch2_report
from hydrobs.scenarios import ch2, registry
from hydrobs.sim import SimResult

from test_first_contact import assert_first_contact


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("ch2")
    doc = registry.get("ch2").run(d, quick=True, progress=False)
    return d, doc


def test_registered():
    assert registry.get("ch2") is ch2.CHAPTER


def test_outputs_and_schema(out):
    d, doc = out
    on_disk = json.loads((d / "metrics.json").read_text())
    validate_metrics(on_disk)
    assert on_disk == doc and doc["chapter"] == "ch2"
    assert set(doc["cases"]) == {"hyq_leg", "ur5"}
    for name, body in doc["cases"].items():
        n = len(ch2.CASES[name].step)
        assert set(body["controllers"]) == set(ch2.OBSERVERS)
        assert body["thesis"] == {}                          # the chapter has no simulation
        for sig in body["controllers"].values():
            assert set(sig) == {f"velocity joint{j + 1}" for j in range(n)} | {
                f"tau_d joint{j + 1}" for j in range(n)}
            assert set(next(iter(sig.values()))) == {"after transient", "step"}
        assert body["setup"]["status"] == "completed"
        for kind in ("velocity", "tau_d", "step_error", "step_only"):
            assert (d / "figures" / f"{name}_{kind}.png").stat().st_size > 1000
        res = SimResult.load(d / "runs" / f"{name}.npz")
        assert f"{ch2.log_key('ESO')}_tau_d_hat" in res.logs
    text = (d / "tables.md").read_text()
    assert "no thesis values" in text and "ESMO (eq. 4.9)" in text
    assert "(quick mode)" in text.splitlines()[0]


def test_numbers_agree_with_theory(out):
    _, doc = out
    for name, body in doc["cases"].items():
        step = body["step"]
        # momentum observer with the true velocity: r' = K_O (tau_d - r), 5 % after 3/K_O
        t_mo = [v["isolated_t_5pct_s"] for v in step["MO (true v)"].values()]
        assert all(t is not None and t <= 2 * 3.0 / ch2.K_O for t in t_mo), (name, t_mo)
        # ESO: triple pole at -omega, 5 % of a step after 6.3/omega = 42 ms (acceleration level;
        # the step also changes the trajectory, hence the other lumped terms: median, loose)
        t_eso = [v["isolated_t_5pct_s"] for v in step["ESO"].values()]
        assert None not in t_eso
        assert 0.7 * 6.3 / ch2.OMEGA < statistics.median(t_eso) < 4 * 6.3 / ch2.OMEGA, t_eso
        chat = body["chattering_sign_changes_per_s"]
        for obs in ("ESMO", "SMO"):                          # switching at the sample rate
            assert max(chat[obs].values()) > 100.0, (name, obs, chat[obs])
        for obs in ("ESO", "ESMO (eq. 4.9)", "MO (true v)"):
            assert max(chat[obs].values()) < 20.0, (name, obs, chat[obs])
        ctrl = body["controllers"]

        def rms(obs, signal):
            return max(v["after transient"]["rmse"] for k, v in ctrl[obs].items()
                       if k.startswith(signal))
        # the SMO has no disturbance state: velocity bias d / omega (eq. 2.29)
        assert rms("SMO", "velocity") > 3 * rms("ESO", "velocity")
        assert rms("ESMO (eq. 4.9)", "velocity") < rms("ESO", "velocity")
        assert rms("MO (true v)", "tau_d") < rms("ESO", "tau_d")
        assert np.isfinite(rms("MO + Levant", "velocity"))


def test_first_contact(out):
    """Quick flag and banner, metrics.csv, keys, run health, numbered figure titles."""
    d, _ = out
    doc = assert_first_contact(d, ch2_report.KEYS, ch2_report.figure_titles())
    for name, body in doc["cases"].items():
        assert set(body["health"]) == {name, f"{name}_nostep"}
        assert all(h["status"] == "completed" for h in body["health"].values())
    assert len(list((d / "figures").glob("*.png"))) == len(ch2_report.figure_titles())


def test_a_run_that_stops_is_reported_with_its_time_not_as_completed(monkeypatch, tmp_path):
    """A chapter-2 run that stops (here: the reference turns NaN at 0.3 s, so the controller
    output is non-finite) keeps its partial result; the metrics drop the windows it did not
    reach and the tables say where it stopped."""
    import math
    from pathlib import Path

    import hydrobs.scenarios.ch2 as ch2
    from hydrobs.report.tables import run_label, write_metrics_json, write_tables_md
    from hydrobs.sim.metrics import health_entry
    orig = ch2.reference

    def broken(case, t):
        qd, vd, ad = orig(case, t)
        return (qd * math.nan, vd, ad) if t >= 0.3 else (qd, vd, ad)

    monkeypatch.setattr(ch2, "reference", broken)
    res, truth, case, _ = ch2.run_case("hyq_leg", t_end=0.6)
    assert res.status != "completed" and abs(res.t_final - 0.3) < 2e-3
    body = ch2.case_metrics(res, truth, case)
    assert body["controllers"]["ESO"]["velocity joint1"] == {}        # no window reached
    assert set(ch2_report.summary_rows(body, 2)[0][1:]) == {"–"}
    h = health_entry(res)
    assert run_label("hyq_leg", h) == f"hyq_leg ({res.status} at t = 0.3 s)"
    body["health"] = {"hyq_leg": h}
    write_metrics_json(Path(tmp_path) / "metrics.json", "ch2", {"hyq_leg": body}, quick=True)
    write_tables_md(Path(tmp_path) / "tables.md", "ch2",
                    {"hyq_leg": {"controllers": body["controllers"], "health": body["health"]}},
                    title="t", quick=True, keys=ch2_report.KEYS)
    text = (Path(tmp_path) / "tables.md").read_text()
    assert f"hyq_leg ({res.status} at t = 0.3 s)" in text and "completed" not in text.split(
        "Run health")[0]
