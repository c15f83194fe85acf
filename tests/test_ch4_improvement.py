"""Chapter 4's named improvement ``Proposed-bound`` (``hydrobs.scenarios.ch4.improved_observer``):
its gains follow from its two stated rules, the bound it uses is M^-1 J^T dF (checked against
Pinocchio's forward dynamics), the comparison with Tables 4-3/4-4 and the sliding-mode check
hold and fail where they should, and (slow) its headline numbers."""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import hydrobs
from hydrobs.report.chapters import ch4 as ch4_report
from hydrobs.scenarios import ch4

IMP = ch4.IMPROVED


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def test_the_acceleration_jump_is_the_forward_dynamics_of_the_force_step(robot):
    case = ch4.build_case("case1m")
    jumps = ch4.acceleration_jumps(case, robot)
    assert jumps.shape == (2, 2)                       # two step times (on, off), two joints
    q = robot.inverse_kinematics(np.array(ch4.P_D), ch4.Q_BRANCH)
    m, d = robot.model, robot.model.createData()
    dF = np.array([-10.0, 10.0])                       # case1m's step at 5 s
    J = robot.task_jacobian(q)
    a = pin.aba(m, d, q, np.zeros(2), J.T @ dF) - pin.aba(m, d, q, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(jumps[0], np.abs(a), rtol=1e-10)
    np.testing.assert_allclose(jumps.max(), 110.26, atol=0.01)     # the docstring's bound
    assert ch4.acceleration_jumps(ch4.build_case("case2"), robot).size == 0


def test_the_gains_follow_the_two_rules(robot):
    g1 = ch4.improved_observer(ch4.build_case("case1m"), robot)
    # admittance 2 s^2 + 40 s + 100: poles -10 +- 5 sqrt(2); the fastest is 17.07 1/s
    assert g1["admittance_fastest_pole_per_s"] == pytest.approx(10 + 5 * np.sqrt(2))
    assert g1["omega_e1"] == pytest.approx(2 * (10 + 5 * np.sqrt(2)))
    assert g1["omega_e2"] == 2 * 200.0
    # sliding: 2 omega eta = 2 x the jump
    assert 2 * g1["omega_e1"] * g1["eta"] == pytest.approx(2 * g1["x4_jump_rad_per_s2"])
    g2 = ch4.improved_observer(ch4.build_case("case2"), robot)
    assert g2["omega_e1"] == ch4.CASE2_OMEGA and g2["eta"] == 1.0 and g2["omega_e2"] == 400.0
    p = ch4.controller_params(ch4.build_case("case1m"), IMP)
    assert (p.observer, p.load_cells, p.omega_e1, p.eta) == ("esmo", True, g1["omega_e1"],
                                                              g1["eta"])
    assert p.observer_substeps == 10


def _res(v_err, status="completed"):
    n = len(v_err)
    t = np.arange(n) * 0.1
    x = np.zeros((n, 8))
    v_hat = np.column_stack([v_err, np.zeros(n)])
    return SimpleNamespace(t=t, x=x, logs={"v_hat": v_hat}, status=status)


def test_sliding_report_keeps_and_loses():
    case = SimpleNamespace(steps=((0.2, 10.0, 0), (0.2, -10.0, 1)))
    kept = ch4_report.sliding_report(case, _res([0.1, 0.2, 0.5, 0.3, 0.1, 0.0, 0.0, 0.0, 0.9]), 1.0)
    assert kept["kept"] and kept["max_x2_tilde_after_steps_rad_per_s"] == {"0.2": 0.5}
    assert kept["max_x2_tilde_rad_per_s"] == 0.9
    lost = ch4_report.sliding_report(case, _res([0.1, 0.2, 1.5, 0.3, 0.1, 0.0]), 1.0)
    assert not lost["kept"]
    assert not ch4_report.sliding_report(case, _res([0.1] * 6, "diverged"), 1.0)["kept"]


def _cases(values):
    out = {}
    for cname, axes, win in (("case1m", ("x", "y"), (1.0, 25.0)), ("case2", ("y",), (0.0, 8.0))):
        w = ch4._win_name(win)
        out[cname] = {"controllers": {IMP: {f"p_{a} - p_ideal": {w: dict(zip(
            ("max", "mean", "std"), values[cname][a]))} for a in axes}},
            "extra": {"window_s": list(win), "sliding": {IMP: {"kept": True}}}}
    return out


GOOD = {"case1m": {"x": (11.7, 0.60, 1.99), "y": (11.0, 0.39, 1.56)},
        "case2": {"y": (0.145, 0.0079, 0.013)}}


def test_improvement_rows_beat_and_fail():
    rows = ch4_report.improvement_rows(_cases(GOOD))
    assert [r["beats"] for r in rows] == [True, True, True]
    assert rows[0]["thesis"] == ch4.THESIS_TABLE_4_3["Proposed"]["x"]
    worse = copy.deepcopy(GOOD)
    worse["case2"]["y"] = (0.175, 0.0079, 0.013)       # above Table 4-4's 0.1740 mm
    assert [r["beats"] for r in ch4_report.improvement_rows(_cases(worse))] == [True, True, False]
    lost = _cases(GOOD)
    lost["case1m"]["extra"]["sliding"][IMP]["kept"] = False
    assert [r["beats"] for r in ch4_report.improvement_rows(lost)][:2] == [False, False]
    missing = _cases(GOOD)
    del missing["case2"]
    rows = ch4_report.improvement_rows(missing)
    assert rows[2]["beats"] is None and rows[2]["ours"] is None
    text = ch4_report.improvement_markdown(rows)
    assert "## Named improvement" in text and "not checked" in text


@pytest.mark.slow
@pytest.mark.parametrize("cname, expect", [
    ("case1m", {"x": (11.73, 0.5961, 1.990), "y": (11.05, 0.3926, 1.556)}),
    ("case2", {"y": (0.1452, 0.007879, 0.01302)}),
])
def test_improvement_headline_numbers(robot, cname, expect):
    """max / mean / std of |p - p_ideal| [mm] over the table window: the values of the run that
    chose the rules (closing note), rtol 1e-3; every one below the thesis's."""
    case = ch4.build_case(cname)
    r = ch4.run_one(case, IMP, robot=robot)
    assert r.status == "completed"
    m = ch4.case_metrics(case, r)
    table = ch4.THESIS_TABLE_4_3 if cname == "case1m" else ch4.THESIS_TABLE_4_4
    for axis, vals in expect.items():
        leaf = m[f"p_{axis} - p_ideal"][ch4._win_name(case.window)]
        got = tuple(leaf[k] for k in ("max", "mean", "std"))
        np.testing.assert_allclose(got, vals, rtol=1e-3)
        assert all(a < b for a, b in zip(got, table["Proposed"][axis]))
    assert ch4_report.sliding_report(case, r, ch4_report.controller_eta(case, IMP))["kept"]
