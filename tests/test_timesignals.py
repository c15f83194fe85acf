"""The time signals of hydrobs.timesignals: each form against its formula, the switching
instants, the errors, and their use by every plant (foot load, leakage fault, tip load,
joint torque)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ParameterError, ShapeError
from hydrobs.timesignals import Onset, SumOfSines


def test_step_is_its_amplitude_inside_the_window_and_zero_outside():
    step = Onset((10.0, -10.0), t_on=5.0, t_off=15.0)
    assert step(4.999) == (0.0, 0.0) and step(5.0) == (10.0, -10.0)
    assert step(14.99) == (10.0, -10.0) and step(15.0) == (0.0, 0.0)
    assert all(type(v) is float for v in step(7.0))
    scalar = Onset(1e-9, t_on=1.0)
    assert scalar(0.99) == 0.0 and scalar(1.0) == 1e-9 and type(scalar(2.0)) is float
    assert step.size == 2 and scalar.size is None


def test_exponential_onset_is_the_thesis_profile():
    # chapter 3, sec. 3.5.1: C_t = C_final (1 - exp(-rate (t - t_onset))) from t_onset
    f = Onset(1.5e-9, t_on=15.0, rate=0.5)
    assert f(0.0) == 0.0 and f(14.999) == 0.0 and f(15.0) == 0.0
    assert f(17.0) == 1.5e-9 * (1.0 - math.exp(-0.5 * 2.0))
    assert f(1e4) == pytest.approx(1.5e-9, rel=1e-14)
    # chapter 3's foot load F_d = [10, -20](1 - e^-t) N
    ramp = Onset((10.0, -20.0), rate=1.0)
    g = 1.0 - math.exp(-2.0)
    assert ramp(0.0) == (0.0, 0.0) and ramp(2.0) == (10.0 * g, -20.0 * g)


def test_linear_ramp_rises_over_its_duration_then_holds():
    r = Onset(4.0, t_on=1.0, ramp=2.0, t_off=10.0)
    assert r(0.5) == 0.0 and r(1.0) == 0.0 and r(2.0) == 2.0 and r(3.0) == 4.0
    assert r(9.0) == 4.0 and r(10.0) == 0.0
    assert r.gain(1.5) == 0.25


def test_sum_of_sines_is_its_formula():
    s = SumOfSines(((3.75e7, 2 * math.pi / 3, 0.0), (1.25e7, 4 * math.pi / 3, 0.5)), offset=2.0)
    t = 0.37
    assert s(t) == 2.0 + 3.75e7 * math.sin(2 * math.pi / 3 * t) + 1.25e7 * math.sin(
        4 * math.pi / 3 * t + 0.5)
    assert SumOfSines(())(1.0) == 0.0


@pytest.mark.parametrize("make, match", [
    (lambda: Onset(1.0, t_on=-1.0), ">= 0"),
    (lambda: Onset(1.0, t_on=2.0, t_off=1.0), "t_off"),
    (lambda: Onset(1.0, rate=0.0), "rate"),
    (lambda: Onset(1.0, rate=True), "rate"),
    (lambda: Onset(1.0, ramp=-1.0), "ramp"),
    (lambda: Onset(1.0, rate=2.0, ramp=1.0), "not both"),
    (lambda: Onset(math.nan), "finite"),
    (lambda: Onset((1.0, math.inf)), "finite"),
    (lambda: Onset("1.0"), "amplitude"),
    (lambda: Onset(()), "finite"),
    (lambda: SumOfSines(((1.0, 2.0),)), "three finite"),
    (lambda: SumOfSines(((1.0, math.nan, 0.0),)), "three finite"),
    (lambda: SumOfSines((("a", 1.0, 0.0),)), "triples"),
])
def test_bad_signals_are_refused_with_the_fix(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_signals_record_themselves_and_pickle():
    o = Onset((1.0, 2.0), t_on=0.5, rate=3.0)
    assert o.to_dict() == {"type": "Onset", "amplitude": [1.0, 2.0], "t_on": 0.5,
                           "t_off": math.inf, "rate": 3.0, "ramp": 0.0}
    assert pickle.loads(pickle.dumps(o)) == o
    s = SumOfSines(((1.0, 2.0, 0.0),))
    assert s.to_dict() == {"type": "SumOfSines", "terms": [[1.0, 2.0, 0.0]], "offset": 0.0}


# ------------------------------------------------------------------ the plants use them
@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


def test_leg_checks_the_leakage_fault_amplitude_and_the_foot_load_size(leg):
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    with pytest.raises(ParameterError, match="plausible"):
        HydraulicLeg(leg, leakage=(Onset(1.5, t_on=15.0, rate=0.5), None))
    with pytest.raises(ShapeError, match="scalar"):
        HydraulicLeg(leg, leakage=(Onset((1e-9, 1e-9), t_on=1.0), None))
    with pytest.raises(ShapeError, match=r"shape \(2,\)"):
        HydraulicLeg(leg, foot_force=Onset((1.0, 2.0, 3.0)))


def test_leg_leakage_fault_enters_the_truth_as_the_profile(leg):
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    fault = Onset(1.5e-9, t_on=0.5, rate=3.0)
    plant = HydraulicLeg(leg, leakage=(fault, 0.7e-9))
    x = plant.static_state([-0.2, 1.4])
    for t in (0.2, 0.5, 0.9):
        np.testing.assert_array_equal(plant.truth(t, x, np.zeros(2))["C_t"], [fault(t), 0.7e-9])
    assert plant.params()["leakage"] == [fault.to_dict(), 0.7e-9]      # recorded in the run


def test_excavator_tip_load_follows_any_onset():
    from hydrobs.actuators import presets
    from hydrobs.plants.excavator import ForceDrivenExcavator
    robot = hydrobs.load_robot("mini_excavator")
    F = (-300.0, -100.0, -300.0)
    ramp = Onset(F, t_on=1.0, ramp=2.0)
    plant = ForceDrivenExcavator(robot, presets.excavator_linkage(), load=ramp)
    x = np.concatenate((robot.neutral() + 0.3, np.zeros(3)))
    for t in (0.5, 2.0, 4.0):
        np.testing.assert_array_equal(plant.truth(t, x, np.zeros(3))["F_d"], ramp(t))
    with pytest.raises(ParameterError, match="three amplitudes"):
        ForceDrivenExcavator(robot, presets.excavator_linkage(), load=Onset((1.0, 2.0)))


def test_arm_joint_torque_signal_takes_an_onset():
    from hydrobs.plants import JointTorqueSignal, TorqueDrivenArm
    robot = hydrobs.load_robot("ur5")
    tau = tuple(float(v) for v in np.arange(1.0, robot.nv + 1.0))
    plant = TorqueDrivenArm(robot, JointTorqueSignal(Onset(tau, t_on=0.05)))
    x = np.zeros(plant.nx)
    assert np.all(plant.truth(0.04, x, np.zeros(robot.nv))["tau_d"] == 0.0)
    np.testing.assert_array_equal(plant.truth(0.05, x, np.zeros(robot.nv))["tau_d"], tau)
    assert plant.params()["disturbance"][0]["signal"]["type"] == "Onset"
