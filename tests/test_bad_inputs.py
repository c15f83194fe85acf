"""Bad inputs are refused clearly, before any integration: URDF mimic joints, zero joint axes
and URDF typos (with urdfdom's own message); start states outside the physical range
(pressures, joint limits, stroke); and a user-supplied signal that turns non-finite is named as
the cause (not the state)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ModelError, NonFiniteError, ParameterError, SimulationError
from hydrobs.plants import TorqueDrivenArm
from hydrobs.plants.arm import FunctionDisturbance
from hydrobs.plants.hydraulic_leg import HydraulicLeg
from hydrobs.robot import robots_dir
from hydrobs.sim import Controller, simulate
from hydrobs.timesignals import Onset

BAR = 1e5


class Counting(Controller):
    """A constant input; counts reset and step calls (0 after a refused start)."""

    def __init__(self, n, value=0.0, dt=1e-3):
        self.dt = dt
        self.u = np.full(n, float(value))
        self.resets = self.steps = 0

    def reset(self, t0, y0):
        self.resets += 1

    def step(self, t, y):
        self.steps += 1
        return self.u, {}


@pytest.fixture(scope="module")
def leg_robot():
    return hydrobs.load_robot("hyq_leg")


@pytest.fixture(scope="module")
def leg(leg_robot):
    return HydraulicLeg(leg_robot)


# ------------------------------------------------------------------------------ URDF
def _leg_urdf(tmp_path, edit) -> str:
    src = (robots_dir() / "hyq_leg" / "hyq_leg.urdf").read_text()
    path = tmp_path / "leg.urdf"
    path.write_text(edit(src))
    return str(path)


def _kfe_block(src):
    i = src.index('<joint name="kfe"')
    return i, src.index("</joint>", i)


def test_mimic_joint_is_refused_with_its_name(tmp_path):
    def add_mimic(src):
        _, j = _kfe_block(src)
        return src[:j] + '<mimic joint="hfe" multiplier="2.0" offset="0.1"/>\n' + src[j:]
    path = _leg_urdf(tmp_path, add_mimic)
    with pytest.raises(ModelError) as ei:
        hydrobs.load_robot(path)
    msg = str(ei.value)
    assert "'kfe'" in msg and "mimic" in msg and "'hfe'" in msg and "remove the <mimic>" in msg


def test_zero_joint_axis_is_refused_with_the_joint_name(tmp_path):
    def zero_axis(src):
        i, j = _kfe_block(src)
        return src[:i] + src[i:j].replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>') + src[j:]
    path = _leg_urdf(tmp_path, zero_axis)
    with pytest.raises(ModelError) as ei:
        hydrobs.load_robot(path)
    msg = str(ei.value)
    assert "'kfe'" in msg and 'xyz="0 0 0"' in msg and "non-zero" in msg


def test_urdf_typo_carries_urdfdoms_cause(tmp_path):
    path = _leg_urdf(tmp_path, lambda s: s.replace('name="kfe" type="revolute"',
                                                    'name="kfe" type="revolut"'))
    with pytest.raises(ModelError) as ei:
        hydrobs.load_robot(path)
    msg = str(ei.value)
    assert "kfe" in msg and "revolut" in msg and "no known type" in msg
    line = 1 + (robots_dir() / "hyq_leg" / "hyq_leg.urdf").read_text().split(
        '<joint name="kfe"')[0].count("\n")
    assert f'name="kfe" is at line {line} of the file' in msg


# ------------------------------------------------------------------------- start states
@pytest.mark.parametrize("index, value, fragments", [
    (4, -500 * BAR, ["x0[4] (P1_hfe)", "-5e+07 Pa", "-500 bar", "[300000, 1.6e+07] Pa",
                     "static_state"]),
    (7, 200 * BAR, ["x0[7] (P2_kfe)", "2e+07 Pa", "[300000, 1.6e+07] Pa"]),
    (6, 0.0, ["x0[6] (P2_hfe)", "= 0 Pa", "tank P_r"]),
    (0, 1.2, ["x0[0] (q1)", "1.2 rad", "joint limits [-1.22173, 0.872665] rad"]),
    (1, 0.1, ["x0[1] (q2)", "0.1 rad", "joint limits [0.349066, 2.44346]"]),
])
def test_leg_start_state_out_of_range_is_refused_before_anything_runs(leg, index, value,
                                                                     fragments):
    x0 = leg.static_state([-0.2, 1.4])
    x0[index] = value
    ctrl = Counting(2)
    with pytest.raises(ParameterError) as ei:
        simulate(leg, ctrl, t_end=0.01, x0=x0)
    msg = str(ei.value)
    for f in fragments:
        assert f in msg, (f, msg)
    assert ctrl.resets == 0 and ctrl.steps == 0        # nothing ran


def test_leg_piston_outside_its_stroke_is_refused(leg_robot):
    # a robot whose joint limits are wider than the stroke: the stroke check must speak
    plant = HydraulicLeg(leg_robot)
    plant.robot = type("Wide", (), {"q_min": None, "q_max": None})()
    x0 = plant.static_state([-0.2, 1.4])
    x0[1] = 2.9            # beyond the knee cylinder's stroke, mount still open
    with pytest.raises(ParameterError, match=r"x0\[1\] \(q2\) = 2.9 rad puts piston 2"):
        plant.check_initial_state(x0)


def test_arm_start_outside_joint_limits_is_refused(leg_robot):
    plant = TorqueDrivenArm(leg_robot)
    ctrl = Counting(2)
    with pytest.raises(ParameterError) as ei:
        simulate(plant, ctrl, t_end=0.01, x0=[-0.2, 3.0, 0.0, 0.0])
    assert "x0[1] (q2) = 3 rad" in str(ei.value) and "2.44346" in str(ei.value)
    assert ctrl.resets == ctrl.steps == 0


def test_excavator_start_outside_joint_limits_and_nan_load_are_refused():
    from hydrobs.actuators import presets
    from hydrobs.plants.excavator import ForceDrivenExcavator
    robot = hydrobs.load_robot("mini_excavator")
    plant = ForceDrivenExcavator(robot, presets.excavator_linkage())
    ctrl = Counting(3)
    with pytest.raises(ParameterError) as ei:
        simulate(plant, ctrl, t_end=0.01, x0=[0.0, -1.0, 5.0, 0.0, 0.0, 0.0])
    assert "x0[2] (q3) = 5 rad" in str(ei.value) and "4.53786" in str(ei.value)
    assert ctrl.resets == ctrl.steps == 0

    with pytest.raises(ParameterError, match="finite"):
        Onset((float("nan"), 0.0, 0.0), t_on=0.0)

    class UserLoad:           # the hot path needs the Onset record, not any callable
        def __call__(self, t):
            return np.zeros(3)

    with pytest.raises(ParameterError, match="Onset of three amplitudes"):
        ForceDrivenExcavator(robot, presets.excavator_linkage(), load=UserLoad())


# -------------------------------------------------------------- user signals going NaN
def test_nan_foot_force_is_blamed_on_the_function_not_the_state(leg_robot):
    def foot_force(t):
        return np.array([math.nan if t >= 0.0025 else 0.0, 0.0])

    plant = HydraulicLeg(leg_robot, foot_force=foot_force)
    x0 = plant.static_state([-0.2, 1.4])
    with pytest.raises(SimulationError) as ei:
        simulate(plant, Counting(2), t_end=0.01, x0=x0)
    err = ei.value
    msg = str(err)
    assert isinstance(err.__cause__, NonFiniteError) and isinstance(err, NonFiniteError)
    assert "foot_force(0.0025)" in msg and "t = 0.0025 s" in msg
    assert "reduce dt_plant" not in msg and "q1" not in msg
    assert err.component == "plant.deriv_floats" and err.tick == 2
    assert len(err.partial_result) == 3 and np.all(np.isfinite(err.partial_result.x))


def test_nan_leakage_function_is_named(leg_robot):
    plant = HydraulicLeg(leg_robot, leakage=(None, lambda t: math.inf if t > 0.004 else 0.0))
    x0 = plant.static_state([-0.2, 1.4])
    with pytest.raises(SimulationError, match=r"leakage\[1\]\(0.00405\) = inf"):
        simulate(plant, Counting(2), t_end=0.01, x0=x0)


def test_nan_arm_disturbance_is_blamed_on_the_term(leg_robot):
    # NaN from mid-step: the RK4 stages at t_k + h/2 of the step 0.002 -> 0.003 s meet it
    dist = FunctionDisturbance(lambda t, q, v: np.array([0.0, math.nan if t >= 0.0025 else 0.0]))
    plant = TorqueDrivenArm(leg_robot, dist)
    with pytest.raises(SimulationError) as ei:
        simulate(plant, Counting(2), t_end=0.01, x0=[-0.2, 1.4, 0.0, 0.0])
    err = ei.value
    assert isinstance(err.__cause__, NonFiniteError)
    assert "user-supplied disturbance" in str(err) and "t = 0.0025 s" in str(err)
    assert err.component == "plant.deriv" and err.tick == 2
    # NaN from a tick on: the first call at that time is the recording of the tick's truth
    # (a step integrates over [t_k, t_k+1), so the step before never evaluates t_k+1 itself)
    dist = FunctionDisturbance(lambda t, q, v: np.array([0.0, math.nan if t >= 0.003 else 0.0]))
    with pytest.raises(SimulationError) as ei:
        simulate(TorqueDrivenArm(leg_robot, dist), Counting(2), t_end=0.01,
                 x0=[-0.2, 1.4, 0.0, 0.0])
    assert ei.value.component == "plant.truth" and ei.value.tick == 3
    assert "t = 0.003 s" in str(ei.value)


def test_nan_arm_torque_signal_is_named(leg_robot):
    from hydrobs.plants.arm import JointTorqueSignal
    sig = JointTorqueSignal(lambda t: np.array([math.inf if t >= 0.002 else 0.0, 0.0]))
    with pytest.raises(SimulationError, match=r"signal\(0.002\) = \[inf, 0.0\]"):
        simulate(TorqueDrivenArm(leg_robot, sig), Counting(2), t_end=0.01,
                 x0=[-0.2, 1.4, 0.0, 0.0])


def test_mimic_joint_loads_as_independent_only_when_asked(tmp_path):
    def add_mimic(src):
        _, j = _kfe_block(src)
        return src[:j] + '<mimic joint="hfe" multiplier="2.0" offset="0.1"/>\n' + src[j:]
    path = _leg_urdf(tmp_path, add_mimic)
    r = hydrobs.load_robot(path, mimic="independent")
    assert r.nv == 2 and r.joint_names == ["hfe", "kfe"]
    with pytest.raises(ModelError, match="mimic = 'couple'"):
        hydrobs.load_robot(path, mimic="couple")
