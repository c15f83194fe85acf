"""TorqueDrivenArm: energy conservation / dissipation in the loop, the lumped-disturbance
identities (tau_d = M d, J^T F by virtual work), agreement with the Manipulator API."""

from __future__ import annotations

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ParameterError, ShapeError
from hydrobs.plants import (FunctionDisturbance, JointFriction, JointTorqueSignal, TaskForce,
                            TorqueDrivenArm)
from hydrobs.sim import Controller, simulate
from hydrobs.timesignals import Onset


class ZeroTorque(Controller):
    def __init__(self, n, dt=1e-3):
        self.n, self.dt = n, dt

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return np.zeros(self.n), {}


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


def test_unactuated_frictionless_leg_conserves_energy_over_10_s(leg):
    plant = TorqueDrivenArm(leg)
    res = simulate(plant, ZeroTorque(2), t_end=10.0, x0=[0.5, 1.0, 0.0, 0.0])
    E = np.array([plant.energy(x) for x in res.x] + [plant.energy(res.x_final)])
    # the leg swings hard (|v| of several rad/s), so a wrong integrator drifts by far more
    assert np.abs(res.x[:, 2:]).max() > 3.0
    # Tolerance 1e-10 J: RK4 at 1e-4 s has a global error of order h^4 ~ 1e-16 times the
    # dynamics' constants, and round-off over 1e5 steps is ~1e-13 J; explicit Euler at the same
    # step drifts by 6e-2 J on this run (measured).
    assert np.abs(E - E[0]).max() < 1e-10


def test_with_friction_energy_never_increases(leg):
    plant = TorqueDrivenArm(leg, JointFriction(coulomb=1.0, viscous=10.0))
    res = simulate(plant, ZeroTorque(2), t_end=3.0, x0=[0.5, 1.0, 0.0, 0.0])
    E = np.array([plant.energy(x) for x in res.x])
    assert E[-1] < E[0] - 1.0
    # monotone at every recorded sample, up to round-off (1e-12 J)
    assert np.diff(E).max() <= 1e-12


def test_deriv_matches_manipulator_forward_dynamics(leg):
    F = np.array([10.0, -20.0])
    terms = [JointFriction(1.0, 10.0), TaskForce(F), JointTorqueSignal(lambda t: np.array(
        [np.sin(t), np.cos(2 * t)]))]
    plant = TorqueDrivenArm(leg, terms)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, u = rng.uniform(-1, 1, 2) + [0, 1.2], rng.normal(size=2), rng.normal(size=2)
        t = float(rng.uniform(0, 5))
        tau_extra = -(1.0 * np.tanh(v / 0.01) + 10.0 * v) + [np.sin(t), np.cos(2 * t)]
        a_ref = leg.forward_dynamics(q, v, u + tau_extra, f_ext=F)
        xd = plant.deriv(t, np.concatenate((q, v)), u)
        assert np.allclose(xd[:2], v) and np.allclose(xd[2:], a_ref, rtol=1e-12, atol=1e-10)


def test_truth_d_is_M_inverse_tau_d_and_task_force_by_virtual_work(leg):
    F = np.array([3.0, -7.0])
    plant = TorqueDrivenArm(leg, TaskForce(Onset(tuple(F), t_on=1.0)))
    q, v = np.array([0.3, 1.1]), np.array([0.2, -0.4])
    x = np.concatenate((q, v))
    assert np.all(plant.truth(0.5, x, np.zeros(2))["tau_d"] == 0.0)
    tr = plant.truth(1.5, x, np.zeros(2))
    M = leg.M(q)
    assert np.allclose(M @ tr["d"], tr["tau_d"], rtol=1e-12, atol=1e-12)
    # virtual work: tau . dq = F . (p(q + dq) - p(q)) to first order
    for i in range(2):
        dq = np.zeros(2)
        dq[i] = 1e-6
        dp = (leg.task_pose(q + dq) - leg.task_pose(q - dq)) / 2
        assert tr["tau_d"][i] * 1e-6 == pytest.approx(F @ dp, rel=1e-6)


def test_joint_friction_is_dissipative():
    fr = JointFriction(coulomb=[1.0, 2.0], viscous=[10.0, 0.5])
    rng = np.random.default_rng(0)
    for v in rng.normal(size=(50, 2)):
        assert v @ fr.torque(0.0, None, v, None) <= 0.0


def test_saturation_measurement_and_params(leg):
    plant = TorqueDrivenArm(leg, tau_limit=[5.0, 5.0], measure_velocity=True)
    us, n = plant.saturate(np.array([7.0, -1.0]))
    assert n == 1 and np.array_equal(us, [5.0, -1.0])
    y = plant.measure(0.0, np.array([1.0, 2.0, 3.0, 4.0]))
    assert np.array_equal(y["q"], [1.0, 2.0]) and np.array_equal(y["v"], [3.0, 4.0])
    p = plant.params()
    assert p["robot"] == "hyq_leg" and p["tau_limit"] == [5.0, 5.0]
    assert plant.state_labels == ("q1", "q2", "v1", "v2")
    assert TorqueDrivenArm(leg, tau_limit="urdf").tau_limit.tolist() == list(leg.tau_max)


def test_bad_disturbances_rejected_before_running(leg):
    with pytest.raises(ShapeError):
        TorqueDrivenArm(leg, FunctionDisturbance(lambda t, q, v: np.zeros(3)))
    with pytest.raises(ParameterError):
        JointFriction(coulomb=-1.0)
    with pytest.raises(ParameterError):
        TorqueDrivenArm(leg, tau_limit=[0.0, 1.0])
    with pytest.raises(ParameterError):
        TorqueDrivenArm(leg, [42])


def test_generic_arm_runs_and_records_robot_name():
    ur5 = hydrobs.load_robot("ur5")
    plant = TorqueDrivenArm(ur5, [JointFriction(0.5, 1.0), TaskForce([0.0, 0.0, -10.0])])
    x0 = np.concatenate((np.full(6, 0.3), np.zeros(6)))
    res = simulate(plant, ZeroTorque(6), t_end=0.05, x0=x0)
    assert res.robot == "ur5" and res.q.shape == (50, 6)
    assert res.truth["tau_d"].shape == (50, 6) and res.truth["d"].shape == (50, 6)
