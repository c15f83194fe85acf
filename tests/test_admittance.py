"""Chapter-4 inner loop (eq. 4.15): identities that fail when the law is wrong."""

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators, hyq_cylinder_friction
from hydrobs.control.admittance import (AdmittanceControllerParams, BacksteppingGains,
                                        ConstantReference, PiecewiseLinearReference,
                                        alpha2_directional_derivative, inner_loop,
                                        valve_command)
from hydrobs.control.admittance_filter import AdmittanceParams
from hydrobs.errors import ParameterError
from hydrobs.estimation.contact_force import contact_force
from hydrobs.plants.hydraulic_leg import HydraulicLeg


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg"), hyq_actuators(4)


def _state(rng):
    q = np.array([-0.55, 1.1]) + rng.uniform(-0.2, 0.2, 2)
    v = rng.uniform(-0.5, 0.5, 2)
    x4 = rng.uniform(-20, 20, 2)
    e_d = rng.uniform(-0.02, 0.02, 2)
    e_d_dot = rng.uniform(-0.1, 0.1, 2)
    return q, v, x4, e_d, e_d_dot


def test_alpha2_makes_task_acceleration_follow_the_backstepping_target(leg):
    """With x3 = alpha2, exact velocity and x4_hat = the true lumped term, the plant's foot
    acceleration J q'' + J' q' equals alpha1' - k2 z2 (eq. 4.15), friction measured by the load
    cell (x3 - F) included."""
    robot, act = leg
    rng = np.random.default_rng(1)
    gains = BacksteppingGains(200, 200, 200)
    adm = AdmittanceParams.thesis()
    F_c = np.array([7.0, -4.0])
    fric = hyq_cylinder_friction(4)
    ref = PiecewiseLinearReference([0, 1], [[0.0, -0.595], [0.03, -0.62]], blend=0.2)
    for _ in range(5):
        q, v, _, e_d, e_d_dot = _state(rng)
        t = 0.5
        M = robot.M(q)
        J = robot.task_jacobian(q)
        x4 = np.linalg.solve(M, J.T @ F_c)           # x4 = M^-1 J^T F_c (no other tau_d)
        il = inner_loop(robot, act, adm, gains, ref, t, q, v, x4, e_d, e_d_dot)
        Ja = act.jacobian(q)
        F_a = fric.force(Ja * v)
        x3 = il.alpha2_model + F_a                   # alpha2 = (x3 - F) + model part
        F = x3 - F_a                                 # load cell
        tau = Ja * F + J.T @ F_c
        qdd = robot.forward_dynamics(q, v, tau)
        p_dd = J @ qdd + robot.task_jacobian_dot_v(q, v)
        alpha1_dot = il.p_c_ddot - gains.k1 * (J @ v - il.p_c_dot)
        np.testing.assert_allclose(p_dd, alpha1_dot - gains.k2 * il.z2, rtol=1e-9, atol=1e-9)
        # and the contact-force estimate of eq. 4.12 returns F_c, as the estimation
        # engineer's contact_force core does
        np.testing.assert_allclose(il.F_c_hat, F_c, rtol=1e-10)
        np.testing.assert_allclose(il.F_c_hat, contact_force(J, M, x4), rtol=1e-12)
        # p_c'' = p_d'' + e_d'' with eq. 4.13
        e_dd = np.linalg.solve(adm.M_d, F_c - adm.C_d @ e_d_dot - adm.K_d @ e_d)
        np.testing.assert_allclose(il.p_c_ddot - ref(t)[2], e_dd, rtol=1e-12)


def test_alpha2_derivative_matches_trajectory_derivative(leg):
    """The central directional derivative equals d/dt alpha2 along a smooth state trajectory
    s(t) = s0 + s1 t + s2 t^2 / 2 (compared with a Richardson-extrapolated difference of the
    composite function, computed independently)."""
    robot, act = leg
    rng = np.random.default_rng(2)
    gains = BacksteppingGains()
    adm = AdmittanceParams.thesis()
    ref = PiecewiseLinearReference([0, 1], [[0.0, -0.595], [0.03, -0.62]], blend=0.3)
    s0 = _state(rng)
    s1 = tuple(rng.uniform(-1, 1, 2) * sc for sc in (0.5, 5.0, 200.0, 0.1, 1.0))
    s2 = tuple(rng.uniform(-1, 1, 2) * sc for sc in (5.0, 50.0, 2000.0, 1.0, 10.0))
    t0 = 0.45

    def a2(tau):
        st = [a + b * tau + 0.5 * c * tau * tau for a, b, c in zip(s0, s1, s2)]
        return inner_loop(robot, act, adm, gains, ref, t0 + tau, *st).alpha2_model

    def cd(h):
        return (a2(h) - a2(-h)) / (2 * h)

    h = 1e-3
    rich = (4 * cd(h / 2) - cd(h)) / 3
    ours = alpha2_directional_derivative(robot, act, adm, gains, ref, t0, s0, s1, 1e-5)
    np.testing.assert_allclose(ours, rich, rtol=1e-5, atol=1e-3)
    # the derivative is not trivially small: it would catch a dropped term
    assert np.max(np.abs(ours)) > 10.0


def test_valve_command_gives_the_commanded_force_rate(leg):
    """u = (f2 - x5 + alpha2' - k3 z3)/f1 makes the true x3' equal to the target when the
    matched disturbance is known: checked against the plant's pressure dynamics for both
    valve branches."""
    robot, act = leg
    plant = HydraulicLeg(robot, act)
    rng = np.random.default_rng(3)
    for target in (4.0e4, -4.0e4, 2.0e3, -7.0e3):
        q = np.array([-0.5, 1.2])
        v = rng.uniform(-0.3, 0.3, 2)
        P1 = np.array([80e5, 60e5])
        P2 = np.array([70e5, 90e5])
        _, f2, _ = act.control_terms(q, v, P1, P2, np.ones(2))
        num = f2 + target
        u, f1, f2b = valve_command(num, q, v, P1, P2, act)
        assert np.all(np.sign(u) == np.sign(num))
        x = np.concatenate((q, v, P1, P2))
        xd = plant.deriv(0.0, x, u)
        x3_dot = act.A1 * xd[4:6] - act.A2 * xd[6:8]
        # no leakage, no w: x3' = f1 u - f2 (C0 leakage is inside f2)
        np.testing.assert_allclose(x3_dot, target, rtol=1e-9, atol=1e-6)


def test_references_and_derivatives():
    r = PiecewiseLinearReference([0, 2, 5], [[0, -0.595], [0, -0.595], [0, -0.655]], blend=0.1)
    h = 1e-6
    for t in np.linspace(0, 6, 121):
        p1, v1, a1 = r(t + h)
        p0, v0, a0 = r(t - h)
        np.testing.assert_allclose((p1 - p0) / (2 * h), r(t)[1], atol=1e-8)
        np.testing.assert_allclose((v1 - v0) / (2 * h), r(t)[2], atol=1e-6)
    np.testing.assert_allclose(r(3.5)[0], [0, -0.625], atol=1e-15)
    np.testing.assert_allclose(r(3.5)[1], [0, -0.02], atol=1e-15)
    np.testing.assert_allclose(r(7.0)[0], [0, -0.655], atol=1e-15)
    c = ConstantReference([0, -0.595])
    assert np.all(c(3.0)[1] == 0)


def test_configurations_and_bad_input():
    p = AdmittanceControllerParams.proposed()
    assert (p.observer, p.load_cells, p.omega_e1, p.eta, p.eps) == ("esmo", True, 20.0, 1.0, 1e-3)
    assert AdmittanceControllerParams.esolcc().observer == "eso"
    e = AdmittanceControllerParams.esoc()
    assert (e.observer, e.load_cells) == ("eso", False)
    assert p.gains == BacksteppingGains(200, 200, 200) and p.omega_e2 == 200
    with pytest.raises(ParameterError, match="observer"):
        AdmittanceControllerParams(name="x", observer="kalman", load_cells=True)
    with pytest.raises(ParameterError, match="k2"):
        BacksteppingGains(200, -1, 200)
    with pytest.raises(ParameterError, match="substeps"):
        AdmittanceControllerParams.proposed(observer_substeps=0)
    with pytest.raises(ParameterError, match="not one of"):
        AdmittanceControllerParams.by_name("PID")
    with pytest.raises(ParameterError, match="blend"):
        PiecewiseLinearReference([0, 1], [[0, 0], [1, 1]], blend=2.0)


def test_alpha2_dot_modes_agree_without_injection(leg):
    """With the observer exactly on the measurement (no output injection) and x4_hat'
    = 0, the derivative along the observer equals the derivative along the model."""
    from hydrobs.control.admittance import AdmittanceController
    robot, act = leg
    ref = ConstantReference([0.0, -0.595])
    q = np.array([-0.55, 1.11])
    y = {"q": q, "P1": np.array([60e5, 61e5]), "P2": np.array([103e5, 102e5]),
         "F": np.array([-75.0, -22.0])}
    out = {}
    for mode in ("observer", "model"):
        ctrl = AdmittanceController(robot, act, AdmittanceControllerParams.esolcc(
            alpha2_dot=mode), ref)
        ctrl.reset(0.0, y)
        _, logs = ctrl.step(0.0, y)
        out[mode] = logs["alpha2_dot"]
    np.testing.assert_allclose(out["observer"], out["model"], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(out["model"])) > 0.0
