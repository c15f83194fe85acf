"""Chapter 5's named improvement (``hydrobs.scenarios.ch5.IMPROVED_LABEL``): its targets as a
pure check on synthetic metrics (holds / fails / not checked), the ESO discretization option
it was compared against, and (slow) its headline numbers on the full cases."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from hydrobs.control.pd_ccc import PDCCC_FORMS
from hydrobs.errors import ParameterError
from hydrobs.report.chapters import ch5 as ch5_report
from hydrobs.scenarios import ch5

P = "Proposed controller"
IMP = ch5.IMPROVED_LABEL


def _cases(nominal: dict, stress: dict) -> dict:
    """cases block: {case: {"bound": {label: ...}, "stress": {"runs": {label: ...}}}}."""
    out = {}
    for c in ("case1", "case2"):
        out[c] = {"bound": {lbl: {"min_margin_over_bound_pct": v[c]}
                            for lbl, v in nominal.items()},
                  "stress": {"runs": {lbl: {"min_margin_over_bound_pct": v[c]}
                                      for lbl, v in stress.items()}}}
    return out


GOOD = _cases({P: {"case1": 38.1, "case2": 52.1}, IMP: {"case1": 90.0, "case2": 51.0}},
              {ch5.STRESS_THESIS: {"case1": -280.0, "case2": -190.0},
               IMP: {"case1": 76.6, "case2": 0.5}})


def _verdict(cases, label):
    return next(v for v in ch5_report.improvement_verdicts(cases) if v["configuration"] == label)


def test_the_improvement_meets_its_targets_and_the_thesis_configuration_does_not():
    assert _verdict(GOOD, IMP)["meets"] is True
    assert _verdict(GOOD, P)["meets"] is False
    assert _verdict(GOOD, P)["stress_min_margin_pct"] == {"case1": -280.0, "case2": -190.0}


@pytest.mark.parametrize("where, case, value", [
    ("bound", "case2", 49.9),            # below 50 % of k_n in one thesis case
    ("stress", "case2", 0.0),            # on the bound under the 3x load
    ("stress", "case1", -0.1),           # outside it
])
def test_one_number_across_its_threshold_fails_the_targets(where, case, value):
    cases = copy.deepcopy(GOOD)
    block = cases[case]["bound"] if where == "bound" else cases[case]["stress"]["runs"]
    block[IMP]["min_margin_over_bound_pct"] = value
    assert _verdict(cases, IMP)["meets"] is False


def test_a_missing_stress_run_is_not_checked_and_an_absent_configuration_is_left_out():
    cases = copy.deepcopy(GOOD)
    del cases["case1"]["stress"]["runs"][IMP]
    assert _verdict(cases, IMP)["meets"] is None
    labels = [v["configuration"] for v in ch5_report.improvement_verdicts(cases)]
    assert "Proposed [omega_e = 400]" not in labels          # no runs of it in these cases
    text = ch5_report.improvements_markdown(ch5_report.improvement_verdicts(cases))
    assert "## Named improvements" in text and "not checked" in text and "50 %" in text


def test_the_improved_configuration_is_the_documented_design_step():
    kw = ch5.VARIANTS[IMP]
    assert kw["dt_ctrl"] == ch5.IMPROVED_DT == 1e-4
    # the thesis's omega_e dt = 200 rad/s x 1 ms kept at the shorter period
    assert kw["omega_e"] * kw["dt_ctrl"] == pytest.approx(200.0 * 1e-3)
    assert ch5.STRESS_CONFIGS[IMP] == kw
    assert ch5_report.KEYS[IMP]


def test_contouring_eso_discretization_option():
    setup = ch5.build_case("case1", t_end=0.01)
    # Euler is unstable at omega_e dt >= 2, the zero-order-hold transition at no bandwidth
    with pytest.raises(ParameterError, match="zoh"):
        ch5.make_controller(setup, P, dt=1e-3, omega_e=2500.0)
    c = ch5.make_controller(setup, P, dt=1e-3, omega_e=2500.0, discretization="zoh")
    assert c.params()["discretization"] == "zoh"
    with pytest.raises(ParameterError, match="euler"):
        ch5.make_controller(setup, P, discretization="tustin")
    # the option changes the law: one controller period differs from Euler's
    runs = {m: ch5.run_one(setup, P, t_end=0.01, discretization=m) for m in ("euler", "zoh")}
    assert runs["euler"].status == runs["zoh"].status == "completed"
    assert not (runs["euler"].logs["x3_hat"][-1] == runs["zoh"].logs["x3_hat"][-1]).all()


def test_pdccc_force_reading_diverges_and_the_torque_reading_tracks():
    """The settled reading of (5.40) (ch5 docstring): as cylinder forces the loop leaves the
    workspace within 0.5 s in case 1 (diverged at 0.23 s), as joint torques it tracks."""
    from hydrobs.errors import SimulationDivergedError
    from hydrobs.sim import loop
    setup = ch5.build_case("case1", t_end=0.5)
    out = {}
    for form in PDCCC_FORMS:
        ctrl = ch5.make_controller(setup, "PD-CCC", pdccc_form=form)
        assert ctrl.params()["form"] == form
        try:
            out[form] = loop.simulate(setup.plant, ctrl, t_end=0.5, x0=setup.x0,
                                      dt_plant=1e-4, dt_ctrl=1e-3)
        except SimulationDivergedError as err:
            out[form] = err.partial_result
    assert out["torque"].status == "completed"
    assert np.abs(out["torque"].logs["eps"][:, 0]).max() <= 0.0201
    assert out["force"].status == "diverged" and out["force"].t[-1] < 0.3
    with pytest.raises(ParameterError, match="torque"):
        ch5.make_controller(setup, "PD-CCC", pdccc_form="torques")


@pytest.mark.slow
@pytest.mark.parametrize("case, nominal_pct, stress_pct", [
    ("case1", 89.99, 76.6), ("case2", 89.99, 82.8)])
def test_improvement_headline_numbers(case, nominal_pct, stress_pct):
    """Smallest margin over k_n [%] of the improved configuration, full 5 s case and 3 s
    stress run (3x load); values of the run that chose it (closing note), to 0.2 points."""
    kw = ch5.VARIANTS[IMP]
    r = ch5.run_one(ch5.build_case(case), P, t_end=5.0, **kw)
    b = ch5.bound_report(r, 2.5)
    assert r.status == "completed" and not b["violated"]
    assert b["min_margin_over_bound_pct"] == pytest.approx(nominal_pct, abs=0.2)
    r = ch5.run_one(ch5._stress_setup(case), P, t_end=ch5.STRESS_T_END, **kw)
    b = ch5.bound_report(r, 2.5)
    assert r.status == "completed" and not b["violated"]
    assert b["min_margin_over_bound_pct"] == pytest.approx(stress_pct, abs=0.2)
