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
    """Values of the run that chose the configuration (module docstring), rtol 1e-3: the
    healthy window beats Table 3-6's FTC on both joints, the faulty window does not."""
    robot = hydrobs.load_robot("hyq_leg")
    rho, _ = ch3.calibrate_thresholds(robot, gains=ch3.IMPROVED_GAINS)
    np.testing.assert_allclose(rho, [13394.41, 12912.97], rtol=1e-4)
    case = ch3.CASES["tables"]
    res = ch3.run_case(robot, case, rho, modes=("FTC",), gains=ch3.IMPROVED_GAINS)
    ours, _ = ch3.case_metrics(res, case)
    rmse = {(j, w): ours["FTC"][j][w]["rmse"] for j in ("joint1", "joint2")
            for w in ("healthy", "faulty")}
    expect = {("joint1", "healthy"): 0.018308, ("joint2", "healthy"): 0.095846,
              ("joint1", "faulty"): 0.29806, ("joint2", "faulty"): 1.06136}
    for k, v in expect.items():
        assert rmse[k] == pytest.approx(v, rel=1e-3), k
    thesis = ch3.THESIS_TABLES["FTC"]
    for j in ("joint1", "joint2"):
        assert rmse[(j, "healthy")] < thesis[j]["healthy"]["rmse"]
        assert rmse[(j, "faulty")] > thesis[j]["faulty"]["rmse"]     # not improved enough
    rep = ch3.fault_report(res["FTC"], case)
    assert rep["false_alarm"] == [False, False]
    assert all(d is not None and d < 0.5 for d in rep["detection_delay_s"])
    assert max(rep["identification"]["max_rel_error"]) < 0.05
