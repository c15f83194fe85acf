"""Chapter 3's named configuration beyond the thesis (``ch3.IMPROVED_GAINS``, module docstring
"Beyond the thesis"): its design rule, and (slow) its headline numbers on the 100 s table run,
including the faulty window it does not improve enough."""

from __future__ import annotations

import numpy as np
import pytest

import hydrobs
from hydrobs.scenarios import ch3


def test_the_improved_gains_are_the_thesis_gains_with_the_stated_bandwidth():
    g, t = ch3.IMPROVED_GAINS, ch3.BacksteppingFTCGains()
    assert g.omega_e1 * ch3.DT_CTRL == pytest.approx(0.2)       # chapter 5's omega_e dt
    for k in ("k_1", "k_2", "k_3", "omega_e2", "Gamma", "u_max"):
        assert getattr(g, k) == getattr(t, k), k


@pytest.mark.slow
def test_improved_gains_on_the_table_run():
    """Values of the run that chose the configuration (module docstring), rtol 1e-3: three of
    Table 3-6's four FTC cells beaten, the knee's faulty one not."""
    robot = hydrobs.load_robot("hyq_leg")
    rho, _ = ch3.calibrate_thresholds(robot, gains=ch3.IMPROVED_GAINS)
    np.testing.assert_allclose(rho, [5368.25, 4884.94], rtol=1e-4)
    case = ch3.CASES["tables"]
    res = ch3.run_case(robot, case, rho, modes=("FTC",), gains=ch3.IMPROVED_GAINS)
    ours, _ = ch3.case_metrics(res, case)
    rmse = {(j, w): ours["FTC"][j][w]["rmse"] for j in ("joint1", "joint2")
            for w in ("healthy", "faulty")}
    expect = {("joint1", "healthy"): 0.0113227, ("joint2", "healthy"): 0.0805832,
              ("joint1", "faulty"): 0.126875, ("joint2", "faulty"): 0.481704}
    for k, v in expect.items():
        assert rmse[k] == pytest.approx(v, rel=1e-3), k
    thesis = ch3.THESIS_TABLES["FTC"]
    for j, w in (("joint1", "healthy"), ("joint2", "healthy"), ("joint1", "faulty")):
        assert rmse[(j, w)] < thesis[j][w]["rmse"], (j, w)
    assert rmse[("joint2", "faulty")] > thesis["joint2"]["faulty"]["rmse"]   # the missed cell
    rep = ch3.fault_report(res["FTC"], case)
    assert rep["false_alarm"] == [False, False]
    assert all(d is not None and d < 0.5 for d in rep["detection_delay_s"])
    assert max(rep["identification"]["max_rel_error"]) < 0.05


@pytest.mark.slow
def test_without_the_matched_observer_the_knee_keeps_its_floor():
    """The docstring's evidence for the missed cell: with IMPROVED_GAINS and no fault, BCA (no
    matched observer) tracks the knee at about 0.39 deg RMS, BC2 at 0.08 (10-16 s)."""
    robot = hydrobs.load_robot("hyq_leg")
    out = {}
    for mode in ("BCA", "BC2"):
        plant = ch3.build_plant(robot, None, faults=False)
        ctrl = ch3.build_controller(robot, mode, gains=ch3.IMPROVED_GAINS)
        res = ch3._simulate(plant, ctrl, 16.0)
        e = np.degrees(res.logs["z1"][res.t >= 10.0])
        out[mode] = np.sqrt(np.mean(e ** 2, axis=0))
    np.testing.assert_allclose(out["BCA"], [0.11282, 0.39174], rtol=1e-3)
    np.testing.assert_allclose(out["BC2"], [0.011323, 0.080583], rtol=1e-3)
