"""`hydrobs reproduce ch3 --quick` end to end: metrics.json in the schema with the thesis's
values beside ours, tables laid out like Tables 3-3..3-6, the figures of Figs. 3-6..3-14, runs."""

from __future__ import annotations

import json

from hydrobs import cli
from hydrobs.report.tables import validate_metrics
from hydrobs.report.chapters import ch3 as ch3_report
from hydrobs.scenarios import ch3
from hydrobs.sim.result import SimResult

from test_first_contact import assert_first_contact


def test_reproduce_ch3_quick(tmp_path):
    rc = cli.main(["reproduce", "ch3", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    out = next(p for p in [tmp_path / "ch3", tmp_path] if (p / "metrics.json").exists())
    doc = json.loads((out / "metrics.json").read_text())
    validate_metrics(doc)
    case = doc["cases"]["quick"]
    assert set(case["controllers"]) == set(ch3.CONTROLLERS)
    assert case["thesis"]["BC2"]["joint2"]["faulty"]["max"] == 1.8136
    rep = case["extra"]["fault_detection"]
    assert rep["false_alarm"] == [False, False]
    assert all(d is not None for d in rep["detection_delay_s"])
    text = (out / "tables.md").read_text()
    for n in ("3-3", "3-4", "3-5", "3-6"):
        assert f"Table {n}" in text
    assert "(quick mode)" in text.splitlines()[0]
    # wall-clock numbers live in manifest.json, not in the metrics
    assert "wall" not in json.dumps(doc)
    man = json.loads((out / "manifest.json").read_text())
    assert set(man["jobs"]) == {"compile", "calibration", "quick-FTC", "quick-BC2", "quick-BCA",
                                "calibration-improved", "quick-FTC-improved", "report"}
    # the named improvement runs beside the thesis's controllers, with its own thresholds
    imp = doc["cases"]["improved"]
    assert set(imp["controllers"]) == {"FTC"} and imp["thesis"] == {}
    assert imp["extra"]["gains"]["k_3"] == 140.0 and imp["extra"]["checks"]["all"] is None
    assert "## Named improvement" in text and ch3.IMPROVED_LABEL in text
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    for n in range(6, 15):
        assert any(f.startswith(f"fig3-{n}_") for f in figs), (n, figs)
    runs = sorted((out / "runs").glob("*.npz"))
    assert len(runs) == 6                  # calibration x 2, three controllers, the improvement
    r = SimResult.load(runs[0])
    assert r.status == "completed"
    # first contact: quick flag and banner, metrics.csv, keys, run health, figure titles
    titles = {k.replace("<case>", "quick"): v.replace("<case>", "quick")
              for k, v in ch3_report.FIGURE_TITLES.items()}
    doc = assert_first_contact(out, ch3_report.KEYS, titles)
    assert set(doc["cases"]["quick"]["health"]) == set(ch3.CONTROLLERS) | {"calibration"}
