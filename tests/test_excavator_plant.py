"""The force-driven excavator plant (eqs. 5.4-5.9)."""

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators import presets
from hydrobs.errors import ParameterError
from hydrobs.plants.excavator import ForceDrivenExcavator, TipLoad


@pytest.fixture(scope="module")
def parts():
    return hydrobs.load_robot("mini_excavator"), presets.excavator_linkage()


def _state(rng):
    q = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-1.9, -1.1), rng.uniform(2.3, 3.5)])
    return q, rng.normal(0, 0.4, 3)


def test_joint_torque_is_Ja_transpose_force_virtual_work(parts):
    """tau = J_a^T F: the joint power tau . v equals the cylinder power F . c_dot, and
    c_dot = J_a v is the finite-difference rate of the cylinder lengths."""
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, damping=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, v = _state(rng)
        u = rng.normal(0, 1e4, 3)
        qdd = plant.deriv(0.0, np.concatenate((q, v)), u)[3:]
        tau = robot.rnea(q, v, qdd)                       # the torque the ABA saw
        c_dot = linkage.jacobian(q) @ v
        h = 1e-7
        c_dot_fd = (linkage.lengths(q + h * v) - linkage.lengths(q - h * v)) / (2 * h)
        assert np.allclose(c_dot, c_dot_fd, atol=1e-8)
        assert tau @ v == pytest.approx(u @ c_dot, rel=1e-9)
        assert np.allclose(tau, linkage.jacobian(q).T @ u, atol=1e-6)


def test_dynamics_with_damping_and_tip_load(parts):
    """M qdd + C v + G + tau_f = J_a^T u with tau_f = J^T F_d + J_a^T D J_a v (5.9)."""
    robot, linkage = parts
    load = TipLoad((-300.0, -100.0, -300.0), onset=1.0)
    plant = ForceDrivenExcavator(robot, linkage, damping=(500.0, 800.0, 1000.0), load=load)
    rng = np.random.default_rng(2)
    q, v = _state(rng)
    u = rng.normal(0, 1e4, 3)
    J_a = linkage.jacobian(q)
    for t in (0.5, 1.5):
        qdd = plant.deriv(t, np.concatenate((q, v)), u)[3:]
        tau_f = plant.lumped_disturbance(t, q, v)
        assert np.allclose(robot.M(q) @ qdd + robot.nle(q, v) + tau_f, J_a.T @ u, atol=1e-6)
        tr = plant.truth(t, np.concatenate((q, v)), u)
        assert np.allclose(tr["tau_f"], tau_f)
        assert np.allclose(tr["x_e3"], -np.linalg.solve(robot.M(q), tau_f))
        assert np.allclose(tr["F"], u - np.array([500.0, 800.0, 1000.0]) * (J_a @ v))
    # the load of (5.4) is the opposite of the force the environment applies (f_ext = -F_d)
    qdd_ref = robot.forward_dynamics(q, v, J_a.T @ (u - np.array([500., 800., 1000.]) * (J_a @ v)),
                                     f_ext=-np.array(load.F_d))
    assert np.allclose(plant.deriv(1.5, np.concatenate((q, v)), u)[3:], qdd_ref, atol=1e-9)
    assert not np.allclose(plant.deriv(0.5, np.concatenate((q, v)), u)[3:], qdd_ref)


def test_saturation_at_table_limits_is_counted(parts):
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, force_limits=presets.EXCAVATOR_FORCE_LIMITS)
    u, n = plant.saturate(np.array([60e3, -49e3, -45e3]))
    assert n == 2
    assert np.array_equal(u, [50e3, -49e3, -40e3])
    u, n = plant.saturate(np.array([1.0, 2.0, 3.0]))
    assert n == 0


def test_bad_parameters(parts):
    robot, linkage = parts
    with pytest.raises(ParameterError):
        ForceDrivenExcavator(robot, linkage, damping=(-1.0, 0.0, 0.0))
    with pytest.raises(ParameterError):
        ForceDrivenExcavator(robot, linkage, force_limits=(0.0, 1.0, 1.0))
    with pytest.raises(ParameterError, match="3 joints"):
        ForceDrivenExcavator(hydrobs.load_robot("hyq_leg"), linkage)
