"""``hydrobs reproduce ch5 --quick`` end to end, and a short-horizon regression of its metrics.

Regression values: from ``hydrobs.scenarios.ch5.run_chapter(out, quick=True)`` (2.6 s horizon,
thesis configuration: Table 5-3 gains, ESO 200 rad/s, plant RK4 1e-4 s, control 1e-3 s), first
recorded at commit cfc8b6f (2026-12-12). The run is deterministic; the tolerance (1e-6
relative) only absorbs floating-point differences between library builds.
"""

import json

import numpy as np
import pytest

from hydrobs.cli import main as cli_main
from hydrobs.report.chapters import ch5 as ch5_report
from hydrobs.scenarios import ch5

from test_first_contact import assert_first_contact

# case -> controller -> (RMSE contouring [mm], RMSE tangential [mm], RMSE orientation [deg]) over
# t >= 1 s, smallest margin k_n - |eps_n| [mm], bound left? Values since the RK4 step integrates
# over [t_k, t_k+1) (the arm-speed and load steps no longer act one stage early): they moved by
# up to 8e-4 relative and now change by < 2e-10 at half the plant step.
REGRESSION = {
    "case1": {"Proposed controller": (0.258590911, 1.79513338, 0.312762262, 1.90643132, False),
              "PD-CCC": (3.04939656, 2.18782123, 0.137885279, 1.49767026, False),
              "DCC": (1.3209029, 2.38212968, 0.130711352, -0.920557734, True),
              "ESO-DCC": (0.766610854, 1.79525826, 0.31264433, -1.45233013, True)},
    "case2": {"Proposed controller": (0.219493129, 1.88084602, 0.272772964, 2.60543704, False),
              "PD-CCC": (1.59161513, 4.38003101, 0.150213673, 2.94082401, False),
              "DCC": (1.02277369, 2.56760696, 0.126367225, 0.541754007, False),
              "ESO-DCC": (0.577143727, 1.88149714, 0.272672213, 0.285833778, False)},
}

@pytest.fixture(scope="module")
def quick_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5")
    assert cli_main(["reproduce", "ch5", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


def _chapter_dir(out):
    return out / "ch5" if (out / "ch5" / "metrics.json").exists() else out


def test_outputs_written(quick_out):
    d = _chapter_dir(quick_out)
    for f in ("metrics.json", "tables.md"):
        assert (d / f).is_file()
    figs = {p.name for p in (d / "figures").glob("*.png")}
    for case in ("case1", "case2"):
        for kind in ("reference_motion", "errors", "contour", "eso", "forces"):
            assert f"{case}_{kind}.png" in figs
    assert len(list((d / "runs").glob("*.npz"))) == 8
    text = (d / "tables.md").read_text()
    assert "min margin" in text and "Proposed controller" in text
    assert "(quick mode)" in text.splitlines()[0]


def test_metrics_regression_and_claims(quick_out):
    doc = json.loads((_chapter_dir(quick_out) / "metrics.json").read_text())
    assert doc["chapter"] == "ch5"
    for case, ctrls in REGRESSION.items():
        body = doc["cases"][case]
        for ctrl, (rn, rt, rp, margin, violated) in ctrls.items():
            m = body["controllers"][ctrl]
            got = (m["contouring error"]["t >= 1 s"]["rmse"], m["tangential error"]["t >= 1 s"]["rmse"],
                   m["orientation error"]["t >= 1 s"]["rmse"], body["bound"][ctrl]["min_margin_mm"])
            assert np.allclose(got, (rn, rt, rp, margin), rtol=1e-6, atol=1e-9), (case, ctrl, got)
            assert body["bound"][ctrl]["violated"] is violated
        # the chapter's central claim, and the contouring ranking (best: proposed)
        assert body["bound"]["Proposed controller"]["violated"] is False
        rmse = {c: body["controllers"][c]["contouring error"]["t >= 1 s"]["rmse"] for c in ctrls}
        assert min(rmse, key=rmse.get) == "Proposed controller"
        # ESO-DCC and the proposed controller: nearly the same tangential/orientation errors
        for sig in ("tangential error", "orientation error"):
            a = body["controllers"]["Proposed controller"][sig]["t >= 1 s"]["rmse"]
            b = body["controllers"]["ESO-DCC"][sig]["t >= 1 s"]["rmse"]
            assert abs(a - b) < 0.01 * a


def test_first_contact(quick_out):
    """Quick flag and banner, metrics.csv, keys, run health, numbered figure titles."""
    d = _chapter_dir(quick_out)
    doc = assert_first_contact(d, ch5_report.KEYS, ch5_report.figure_titles())
    for case, body in doc["cases"].items():
        assert set(body["health"]) == set(ch5.CONTROLLERS)
    assert len(list((d / "figures").glob("*.png"))) == len(ch5_report.figure_titles())
