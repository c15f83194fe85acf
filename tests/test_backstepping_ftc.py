"""Backstepping FTC law (eqs. 3.34-3.39): derivatives of the virtual controls against finite
differences, the cross-term cancellation of step 3, and the configurations."""

from __future__ import annotations

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators, hyq_mounting
from hydrobs.control.backstepping_ftc import (BacksteppingFTC, BacksteppingFTCGains,
                                              control_input, mounting_jacobian_prime,
                                              virtual_controls)
from hydrobs.errors import ParameterError

W = 4 * np.pi / 3


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def _traj(t):
    """A smooth test trajectory (not the reference) and a smooth x4_hat(t)."""
    w = np.array([2.1, 3.3])
    q = np.array([-0.15, 1.3]) + 0.45 * np.sin(w * t + 0.3)
    v = 0.45 * w * np.cos(w * t + 0.3)
    a = -0.45 * w ** 2 * np.sin(w * t + 0.3)
    x4 = np.array([3 * np.sin(5 * t), -2 * np.cos(4 * t)])
    x4d = np.array([15 * np.cos(5 * t), 8 * np.sin(4 * t)])
    ref = (np.array([-0.2, 1.4]) + 0.5 * np.sin(W * t), 0.5 * W * np.cos(W * t) * np.ones(2),
           -0.5 * W ** 2 * np.sin(W * t) * np.ones(2), -0.5 * W ** 3 * np.cos(W * t) * np.ones(2))
    return q, v, a, x4, x4d, ref


def _vc(robot, mounting, t):
    q, v, a, x4, x4d, ref = _traj(t)
    return virtual_controls(robot.model, robot.data, q, v, a, x4, x4d, *ref,
                            mounting.jacobian(q), mounting_jacobian_prime(mounting, q), 70.0, 70.0)


@pytest.mark.parametrize("t", [0.1, 0.7, 1.9])
def test_virtual_control_derivatives_match_finite_differences(robot, t):
    m = hyq_mounting()
    h = 1e-5
    r = _vc(robot, m, t)
    fd1 = (_vc(robot, m, t + h).alpha_1 - _vc(robot, m, t - h).alpha_1) / (2 * h)
    fd2 = (_vc(robot, m, t + h).alpha_2 - _vc(robot, m, t - h).alpha_2) / (2 * h)
    # central difference truncation ~ h^2 |alpha'''| and round-off ~ eps |alpha| / h: < 1e-7 rel.
    np.testing.assert_allclose(r.alpha_1_dot, fd1, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(r.alpha_2_dot, fd2, rtol=1e-6, atol=1e-6)


def test_alpha2_derivative_would_fail_without_coriolis_derivative(robot):
    """The finite-difference check above resolves the q- and v-partials of C v + G: dropping
    the dtau/dq term (a plausible mistake) changes alpha_2_dot far beyond the tolerance."""
    import pinocchio as pin
    m = hyq_mounting()
    t = 0.7
    q, v, a, x4, x4d, ref = _traj(t)
    r = _vc(robot, m, t)
    beta = r.alpha_1_dot - r.z_1 - 70.0 * r.z_2 - x4
    dq, _, _ = pin.computeRNEADerivatives(robot.model, robot.data, q, v, beta)
    wrong = r.alpha_2_dot - (dq @ v) / m.jacobian(q)
    h = 1e-5
    fd2 = (_vc(robot, m, t + h).alpha_2 - _vc(robot, m, t - h).alpha_2) / (2 * h)
    assert np.max(np.abs(wrong - fd2) / np.abs(fd2)) > 1e-3


def test_mounting_second_derivative_matches_finite_difference():
    m = hyq_mounting()
    h = 1e-6
    for q in (np.array([-0.6, 0.5]), np.array([0.2, 1.4]), np.array([0.7, 2.3])):
        fd = np.array([(m.jacobian(q + h * e)[i] - m.jacobian(q - h * e)[i]) / (2 * h)
                       for i, e in enumerate(np.eye(2))])
        np.testing.assert_allclose(mounting_jacobian_prime(m, q), fd, rtol=1e-6, atol=1e-9)


def test_alpha2_inverts_the_mechanical_model(robot):
    """With x_3 = alpha_2, the model acceleration plus x4_hat equals alpha_1_dot - z_1 - k_2 z_2
    (definition of eq. 3.37): the step-2 design cancels the rigid-body terms."""
    m = hyq_mounting()
    q, v, a, x4, x4d, ref = _traj(0.4)
    r = _vc(robot, m, 0.4)
    acc = robot.forward_dynamics(q, v, m.jacobian(q) * r.alpha_2) + x4
    np.testing.assert_allclose(acc, r.alpha_1_dot - r.z_1 - 70.0 * r.z_2 - x4 + x4, rtol=1e-9,
                               atol=1e-8)


def test_control_input_closes_the_z3_loop(robot):
    """Substituting u of (3.39) into (3.38): z3_dot = -(I - s)(x5_hat - x5) + ... - k3 z3 - J_a M^-1 z2.
    Here with s = 0 and x5_hat = x5, f = 0, C_t = 0: z3_dot + k3 z3 + J_a M^-1 z2 = 0."""
    m = hyq_mounting()
    r = _vc(robot, m, 0.4)
    f1p, f1n = np.array([2.0e5, 1.5e5]), np.array([1.0e5, 3.0e5])
    f2 = np.array([3e4, -2e4])
    f3 = np.array([1e14, -0.8e14])
    x3 = r.alpha_2 + np.array([40.0, -25.0])
    x5 = np.array([1e3, -2e3])

    def f1(sign):
        return np.where(sign > 0, f1p, f1n)
    for s in (np.zeros(2), np.ones(2)):
        C_t = np.array([1e-9, 0.5e-9])
        u, z3 = control_input(f1, f2, f3, x3, r, m.jacobian(q := _traj(0.4)[0]), x5,
                              C_t, s, 70.0)
        f1u = f1(np.sign(u)) * u
        x5_true = x5 if s[0] == 0 else -f3 * C_t
        z3_dot = f1u - f2 + x5_true - r.alpha_2_dot
        resid = z3_dot + 70.0 * z3 + m.jacobian(q) * np.linalg.solve(r.M, r.z_2)
        np.testing.assert_allclose(resid, 0.0, atol=1e-6 * np.max(np.abs(f2)))


def test_bad_parameters_raise(robot):
    act = hyq_actuators(3)

    def ref(t):
        return (np.zeros(2),) * 4
    with pytest.raises(ParameterError, match="mode"):
        BacksteppingFTC(robot, act, ref, mode="PID")
    with pytest.raises(ParameterError, match="rho"):
        BacksteppingFTC(robot, act, ref, mode="FTC")
    with pytest.raises(ParameterError, match="k_1"):
        BacksteppingFTCGains(k_1=-1.0)
    with pytest.raises(ParameterError, match="omega_e1"):
        BacksteppingFTC(robot, act, ref, mode="BC2", gains=BacksteppingFTCGains(omega_e1=2000.0))


def test_fast_mount_terms_equal_the_actuator_model(robot):
    act = hyq_actuators(3)

    def ref(t):
        return (np.zeros(2),) * 4
    c = BacksteppingFTC(robot, act, ref, mode="BC2")
    for q in (np.array([-0.6, 0.5]), np.array([0.2, 1.4]), np.array([0.7, 2.3])):
        J, Jp, V1, V2 = c._mount_terms(q)
        np.testing.assert_allclose(J, act.jacobian(q), rtol=1e-12)
        np.testing.assert_allclose(Jp, mounting_jacobian_prime(act.mounting, q), rtol=1e-12)
        V1r, V2r = act.volumes(q)
        np.testing.assert_allclose(V1, V1r, rtol=1e-12)
        np.testing.assert_allclose(V2, V2r, rtol=1e-12)
