"""The HydraulicLeg plant: layout, equilibrium, agreement of the hot path with the reference
array forms (actuators + robot.forward_dynamics), contact, load cell, saturation, clamps."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

import hydrobs
from hydrobs.timesignals import Onset
from hydrobs import ModelError, ParameterError, ShapeError
from hydrobs.actuators import (HydraulicActuators, hyq_actuators, hyq_cylinder,
                               hyq_cylinder_friction, hyq_fluid, hyq_joint_friction,
                               hyq_mounting, hyq_valve)
from hydrobs.plants.contact import SpringWall
from hydrobs.plants.hydraulic_leg import HydraulicLeg


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def _no_leak_actuators():
    return HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(), C0=0.0)


def _full_plant(robot, **kw):
    args = dict(cylinder_friction=hyq_cylinder_friction(4), joint_friction=hyq_joint_friction(),
                foot_force=lambda t: np.array([10.0, -20.0]) * (1 - math.exp(-t)),
                matched_disturbance=lambda t: np.array([[3e6 * math.sin(t), -2e6],
                                                        [1e6, 4e6 * t]]),
                leakage=(Onset(1.5e-9, t_on=0.5, rate=0.5), 0.7e-9),
                contact=SpringWall(1e4, (0.0, -0.62), (0.0, 1.0), damping=20.0))
    args.update(kw)
    return HydraulicLeg(robot, **args)


def _random_state(rng, act):
    q = rng.uniform([-1.1, 0.45], [0.75, 2.3])
    v = rng.uniform(-3, 3, 2)
    P1 = rng.uniform(act.P_r, act.P_s)
    P2 = rng.uniform(act.P_r, act.P_s)
    return np.concatenate([q, v, P1, P2])


def test_layout_and_shapes(robot):
    p = HydraulicLeg(robot)
    assert p.state_labels == ("q1", "q2", "v1", "v2", "P1_hfe", "P1_kfe", "P2_hfe", "P2_kfe")
    assert p.nx == 8 and p.nu == 2
    x = p.static_state([-0.2, 1.4])
    x0, u0 = x.copy(), np.array([1.0, -1.0])
    xd = p.deriv(0.0, x, u0)
    assert xd.shape == (8,) and xd.dtype == float
    np.testing.assert_array_equal(x, x0)
    np.testing.assert_array_equal(u0, [1.0, -1.0])
    y = p.measure(0.0, x)
    assert set(y) == {"q", "P1", "P2", "F"} and all(y[k].shape == (2,) for k in y)
    import json
    json.dumps(_full_plant(robot).params())


def test_zero_input_equilibrium(robot):
    """At the static state (x3 holds gravity), u = 0 and no leakage: x_dot = 0; with the
    nominal laminar leakage only the pressures move, at -beta C0 dP / V1 and +beta C0 dP / V2."""
    p = HydraulicLeg(robot, _no_leak_actuators())
    for q in ([-0.2, 1.4], [0.5, 0.6], [-1.0, 2.2]):
        x = p.static_state(q)
        xd = p.deriv(0.0, x, np.zeros(2))
        np.testing.assert_allclose(xd[:4], 0.0, atol=1e-9)
        assert np.all(xd[4:] == 0.0)
    act = hyq_actuators()
    p = HydraulicLeg(robot, act)
    x = p.static_state([-0.2, 1.4])
    xd = p.deriv(0.0, x, np.zeros(2))
    V1, V2 = act.volumes(x[:2])
    dP = x[4:6] - x[6:8]
    np.testing.assert_allclose(xd[4:6], -act.beta_e * 1e-15 * dP / V1, rtol=1e-12)
    np.testing.assert_allclose(xd[6:8], act.beta_e * 1e-15 * dP / V2, rtol=1e-12)
    np.testing.assert_allclose(xd[:4], 0.0, atol=1e-9)
    # a constant foot load is held too: static_state includes J^T F
    p = HydraulicLeg(robot, _no_leak_actuators(), foot_force=np.array([10.0, -20.0]))
    x = p.static_state([-0.2, 1.4])
    np.testing.assert_allclose(p.deriv(0.0, x, np.zeros(2))[:4], 0.0, atol=1e-9)
    x_nofoot = HydraulicLeg(robot, _no_leak_actuators()).static_state([-0.2, 1.4])
    assert not np.allclose(x[4:6], x_nofoot[4:6])


def test_hot_path_equals_reference_forms(robot):
    """deriv (scalar hot path) against the array laws of hydrobs.actuators and
    robot.forward_dynamics with f_ext = total foot force, at random states."""
    rng = np.random.default_rng(11)
    plant = _full_plant(robot)
    act = plant.actuators
    cf, jf = hyq_cylinder_friction(4), hyq_joint_friction()
    wall = plant.contact
    for k in range(100):
        t = rng.uniform(0, 3)
        x = _random_state(rng, act)
        if k % 2:   # put the foot into the wall half of the time
            x[:2] = [0.0, 0.6]
        u = rng.uniform(-14, 14, 2)
        xd = plant.deriv(t, x, u)
        q, v, P1, P2 = x[:2], x[2:4], x[4:6], x[6:8]
        us = np.clip(u, -12, 12)
        C_t = np.array([Onset(1.5e-9, t_on=0.5, rate=0.5)(t), 0.7e-9])
        w1 = np.array([3e6 * math.sin(t), -2e6])
        w2 = np.array([1e6, 4e6 * t])
        P1d, P2d = act.pressure_rates(q, v, P1, P2, us, C_t, w1, w2)
        np.testing.assert_allclose(xd[4:6], P1d, rtol=1e-10, atol=1e-6)
        np.testing.assert_allclose(xd[6:8], P2d, rtol=1e-10, atol=1e-6)
        Ja = act.jacobian(q)
        F_cyl = act.load_force(P1, P2) - cf.force(Ja * v)
        tau = Ja * F_cyl - jf.force(v)
        J = robot.task_jacobian(q)
        F_ext = (np.array([10.0, -20.0]) * (1 - math.exp(-t))
                 + wall.force(robot.task_pose(q), J @ v))
        qdd = robot.forward_dynamics(q, v, tau, f_ext=F_ext)
        np.testing.assert_allclose(xd[2:4], qdd, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(xd[:2], v)


def test_truth_lumped_disturbances(robot):
    """truth's d and f close eqs. 3.4 and 3.10 exactly for the plant's own model."""
    rng = np.random.default_rng(12)
    plant = _full_plant(robot)
    act = plant.actuators
    for _ in range(20):
        t = rng.uniform(0, 3)
        x = _random_state(rng, act)
        u = rng.uniform(-12, 12, 2)
        xd = plant.deriv(t, x, u)
        tr = plant.truth(t, x, u)
        q, v = x[:2], x[2:4]
        Ja = act.jacobian(q)
        lhs = robot.M(q) @ xd[2:4] + robot.nle(q, v) + tr["d"]
        np.testing.assert_allclose(lhs, Ja * tr["x3"], rtol=1e-9, atol=1e-8)
        f1, f2, f3 = act.control_terms(q, v, x[4:6], x[6:8], u)
        x3d = act.A1 * xd[4:6] - act.A2 * xd[6:8]
        np.testing.assert_allclose(f1 * u - f2 + tr["f"], x3d, rtol=1e-9, atol=1e-3)
        # inside the pressure range f = -f3 C_t + A1 w1 - A2 w2
        np.testing.assert_allclose(tr["f"], -f3 * tr["C_t"] + tr["f_w"], rtol=1e-7, atol=1e-3)
        np.testing.assert_allclose(tr["F_ext"], tr["F_d"] + tr["F_contact"])


def test_contact_force_is_stiffness_times_penetration(robot):
    k = 1e4
    q = np.array([-0.2, 1.4])
    p_foot = robot.task_pose(q)
    for delta in (0.0, 1e-3, 5e-3):
        wall = SpringWall(k, (0.0, p_foot[1] + delta), (0.0, 1.0))
        plant = HydraulicLeg(robot, contact=wall)
        x = plant.static_state(q, P2=8e6)
        tr = plant.truth(0.0, x, np.zeros(2))
        np.testing.assert_allclose(tr["F_contact"], [0.0, k * delta], rtol=1e-9, atol=1e-9)
        assert tr["penetration"][0] == pytest.approx(delta, abs=1e-12)
    # a wall the foot does not reach gives nothing; a tilted wall pushes along its normal
    wall = SpringWall(k, (0.0, p_foot[1] - 0.01), (0.0, 1.0))
    tr = HydraulicLeg(robot, contact=wall).truth(0.0, np.r_[q, 0, 0, 8e6, 8e6, 8e6, 8e6],
                                                np.zeros(2))
    assert np.all(tr["F_contact"] == 0.0) and tr["penetration"][0] < 0
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    wall = SpringWall(k, p_foot + 2e-3 * n, (1.0, 1.0))
    tr = HydraulicLeg(robot, contact=wall).truth(0.0, np.r_[q, 0, 0, 8e6, 8e6, 8e6, 8e6],
                                                np.zeros(2))
    np.testing.assert_allclose(tr["F_contact"], k * 2e-3 * n, rtol=1e-9)
    # the damper acts only while penetrating and never pulls
    wall = SpringWall(k, (0.0, p_foot[1] + 1e-3), (0.0, 1.0), damping=1e5)
    assert wall.force(p_foot, (0.0, 1.0)) == pytest.approx([0.0, 0.0])
    assert wall.force(p_foot, (0.0, -0.01))[1] == pytest.approx(k * 1e-3 + 1e3)


def test_load_cell_measures_hydraulic_minus_friction(robot):
    fr = hyq_cylinder_friction(4)
    plant = HydraulicLeg(robot, cylinder_friction=fr)
    x = np.array([-0.2, 1.4, 0.8, -0.5, 9e6, 7e6, 6e6, 5e6])
    y = plant.measure(0.0, x)
    act = plant.actuators
    x3 = act.load_force(x[4:6], x[6:8])
    F_a = fr.force(act.jacobian(x[:2]) * x[2:4])
    np.testing.assert_allclose(y["F"], x3 - F_a, rtol=1e-12)
    assert np.all(np.abs(F_a) > 1.0)
    np.testing.assert_array_equal(y["q"], x[:2])
    np.testing.assert_array_equal(y["P1"], x[4:6])
    np.testing.assert_array_equal(y["P2"], x[6:8])


def test_positive_force_extends_the_cylinder(robot):
    """With the leg at rest, a cap-side pressure step on one cylinder accelerates it outwards
    (c_ddot = J_a q_ddot > 0), and a rod-side one inwards: the wiring of tau = J_a^T F."""
    plant = HydraulicLeg(robot, _no_leak_actuators())
    act = plant.actuators
    q = np.array([-0.2, 1.4])
    x = plant.static_state(q)
    Ja = act.jacobian(q)
    for i in range(2):
        for dP, sign in ((2e6, 1), (-2e6, -1)):
            xs = x.copy()
            xs[4 + i] += dP
            c_ddot = Ja * plant.deriv(0.0, xs, np.zeros(2))[2:4]
            assert sign * c_ddot[i] > 0


def test_saturation_counting_and_clipping(robot):
    plant = HydraulicLeg(robot)
    u, n = plant.saturate(np.array([13.0, -5.0]))
    np.testing.assert_array_equal(u, [12.0, -5.0]) and None
    assert n == 1
    u, n = plant.saturate(np.array([-20.0, 20.0]))
    np.testing.assert_array_equal(u, [-12.0, 12.0])
    assert n == 2
    assert plant.saturate(np.array([12.0, -12.0]))[1] == 0
    x = plant.static_state([-0.2, 1.4])
    np.testing.assert_array_equal(plant.deriv(0, x, np.array([100.0, -100.0])),
                                  plant.deriv(0, x, np.array([12.0, -12.0])))
    with pytest.raises(ShapeError):
        plant.saturate(np.zeros(3))


def test_pressure_clamps_and_divergence_check(robot):
    plant = HydraulicLeg(robot)
    x = np.array([-0.2, 1.4, 0, 0, 1e5, 1.7e7, 8e6, 8e6])
    n = plant.post_step(x)
    assert n == 2 and x[4] == 3e5 and x[5] == 1.6e7
    assert plant.post_step(x) == 0
    assert HydraulicLeg(robot, clamp_pressures=False).post_step(
        np.array([0, 1, 0, 0, -1e5, 0, 0, 0.0])) == 0
    assert plant.check_state(0.0, x) is None
    bad = x.copy()
    bad[6] = 5e7
    idx, reason = plant.check_state(0.0, bad)
    assert idx == 6 and "P2_hfe" in reason
    bad = x.copy()
    bad[0] = 1.6     # hip folds its mount (opening angle beyond pi)
    assert plant.check_state(0.0, bad)[0] == 0
    bad[0] = 0.96    # 1 mm past the extended stop: the end-stop spring's job, not divergence
    assert plant.check_state(0.0, bad) is None
    # a mount whose geometry allows a piston far past its stop (c_min 31 mm shorter)
    m = hyq_mounting()
    short = type(m)(hfe=type(m.hfe)(m.hfe.a, m.hfe.b, m.hfe.theta0, m.hfe.sign, 0.25),
                    kfe=m.kfe)
    act = HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), short)
    p2 = HydraulicLeg(robot, act)
    bad[0] = 0.8
    idx, reason = p2.check_state(0.0, bad)
    assert idx == 0 and "end stops" in reason


def test_deriv_finite_for_wild_states(robot):
    plant = _full_plant(robot)
    rng = np.random.default_rng(13)
    with np.errstate(all="raise"):
        for _ in range(200):
            x = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-50, 50, 2), rng.uniform(-1e8, 1e8, 4)]
            xd = plant.deriv(rng.uniform(0, 50), x, rng.uniform(-12, 12, 2))
            assert np.all(np.isfinite(xd))


def test_short_rk4_run_stays_physical(robot):
    """0.2 s of RK4 at 1e-4 s under a constant valve command with the thesis-like
    disturbances: finite, pressures within the clamp range, and the commanded hip cylinder
    extends (its x3 pushes the hip up against gravity)."""
    plant = _full_plant(robot, contact=None)
    x = plant.static_state([-0.2, 1.4])
    u = np.array([0.5, 0.0])
    dt = 1e-4
    c0 = plant.actuators.mounting.lengths(x[:2])[0]
    for k in range(2000):
        t = k * dt
        k1 = plant.deriv(t, x, u)
        k2 = plant.deriv(t + dt / 2, x + dt / 2 * k1, u)
        k3 = plant.deriv(t + dt / 2, x + dt / 2 * k2, u)
        k4 = plant.deriv(t + dt, x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        plant.post_step(x)
        assert plant.check_state(t, x) is None
    assert np.all(np.isfinite(x))
    assert plant.actuators.mounting.lengths(x[:2])[0] > c0


@pytest.mark.parametrize("kw, exc, fragment", [
    (dict(leakage=(None, None, None)), ParameterError, "one entry per cylinder"),
    (dict(leakage=(1.0, None)), ParameterError, "plausible"),
    (dict(matched_disturbance=lambda t: (1.0, 2.0, 3.0)), ShapeError, "(w1, w2)"),
    (dict(matched_disturbance=3.0), ParameterError, "callable"),
    (dict(foot_force=np.zeros(3)), ShapeError, "foot_force"),
    (dict(foot_force=lambda t: np.zeros(3)), ShapeError, "foot_force(0)"),
    (dict(contact=1e4), ParameterError, "SpringWall"),
    (dict(cylinder_friction=(hyq_joint_friction(),) * 3), ParameterError, "one per joint"),
    (dict(cylinder_friction=5.0), ParameterError, "force_scalar"),
    (dict(pressure_limits=(2e7, 1e6)), ParameterError, "p_lo < p_hi"),
])
def test_bad_plant_arguments(robot, kw, exc, fragment):
    with pytest.raises(exc, match=re.escape(fragment)):
        HydraulicLeg(robot, **kw)


def test_mounting_must_fit_joint_ranges(robot):
    """A mount whose opening angle leaves (0, pi) inside the robot's joint range (e.g. the
    front-leg sign convention, or degrees for radians) is refused at construction."""
    m = hyq_mounting()
    flipped = type(m)(hfe=m.hfe,
                      kfe=type(m.kfe)(m.kfe.a, m.kfe.b, m.kfe.theta0, +1, m.kfe.c_min))
    act = HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), flipped)
    with pytest.raises(ParameterError, match="folds its cylinder mount"):
        HydraulicLeg(robot, act)


def test_wrong_robot_and_wall(robot):
    with pytest.raises(ModelError, match="two-joint"):
        HydraulicLeg(hydrobs.load_robot("mini_excavator"))
    with pytest.raises(ParameterError, match="zero length"):
        SpringWall(1e4, (0, 0), (0, 0))
    with pytest.raises(ParameterError, match="> 0"):
        SpringWall(-1.0, (0, 0))


def test_float_path_equals_array_path(robot):
    """deriv_floats (the simulator's list path) gives the same values as deriv, and the hooks
    accept lists."""
    rng = np.random.default_rng(14)
    plant = _full_plant(robot)
    for _ in range(20):
        x = _random_state(rng, plant.actuators)
        u = rng.uniform(-14, 14, 2)
        a = plant.deriv(0.7, x, u)
        b = plant.deriv_floats(0.7, x.tolist(), tuple(u.tolist()))
        assert isinstance(b, tuple) and all(type(v) is float for v in b)
        np.testing.assert_array_equal(a, np.array(b))
    xl = [-0.2, 1.4, 0.0, 0.0, 1e5, 1.7e7, 8e6, 8e6]
    assert plant.post_step(xl) == 2 and xl[4] == 3e5 and xl[5] == 1.6e7
    assert plant.check_state(0.0, xl) is None


def test_foot_load_signal(robot):
    ramp = Onset((10.0, -20.0), rate=1.0)
    assert ramp(0.0) == (0.0, 0.0)
    assert ramp(2.0) == pytest.approx((10 * (1 - math.exp(-2)), -20 * (1 - math.exp(-2))))
    step = Onset((10.0, -10.0), t_on=5.0, t_off=15.0)
    assert step(4.999) == (0.0, 0.0) and step(5.0) == (10.0, -10.0)
    assert step(14.99) == (10.0, -10.0) and step(15.0) == (0.0, 0.0)
    a = HydraulicLeg(robot, foot_force=ramp)
    b = HydraulicLeg(robot, foot_force=lambda t: np.array([10.0, -20.0]) * (1 - math.exp(-t)))
    x = a.static_state([-0.2, 1.4])
    np.testing.assert_allclose(a.deriv(1.3, x, np.ones(2)), b.deriv(1.3, x, np.ones(2)),
                               rtol=1e-13)
    with pytest.raises(ParameterError, match="t_off"):
        Onset((1.0, 1.0), t_on=2.0, t_off=1.0)
    with pytest.raises(ParameterError, match="rate"):
        Onset((1.0, 1.0), rate=0.0)


def test_matched_disturbance_signal_and_signal_cache(robot):
    from hydrobs.plants.hydraulic_leg import MatchedDisturbance
    md = MatchedDisturbance(((3.75e7, 2 * math.pi / 3, 0.0), (1.25e7, 4 * math.pi / 3, 0.0)),
                            w1_gain=(1.0, 0.5), w2_gain=(-1.0, 0.0))
    t = 0.37
    s = 3.75e7 * math.sin(2 * math.pi * t / 3) + 1.25e7 * math.sin(4 * math.pi * t / 3)
    (a, b), (c, d) = md(t)
    assert (a, b, c, d) == pytest.approx((s, 0.5 * s, -s, 0.0), rel=1e-14)
    plant = HydraulicLeg(robot, matched_disturbance=md,
                         leakage=(Onset(1e-9, t_on=0.1, rate=0.5), None))
    act = plant.actuators
    x = plant.static_state([-0.2, 1.4])
    tr = plant.truth(t, x, np.zeros(2))
    np.testing.assert_allclose(tr["f_w"], act.A1 * np.array([s, 0.5 * s])
                               - act.A2 * np.array([-s, 0.0]), rtol=1e-12)
    # the per-time cache gives the same values as a fresh plant, in any call order
    fresh = HydraulicLeg(robot, matched_disturbance=md, leakage=(Onset(1e-9, t_on=0.1, rate=0.5), None))
    for tt in (0.5, 0.5, 0.2, 0.5, 0.2, 0.2):
        xd = plant.deriv(tt, x, np.ones(2))
        ref = HydraulicLeg(robot, matched_disturbance=md,
                           leakage=(Onset(1e-9, t_on=0.1, rate=0.5), None)).deriv(tt, x, np.ones(2))
        np.testing.assert_array_equal(xd, ref)
    del fresh
    with pytest.raises(ParameterError, match="at least one"):
        MatchedDisturbance(())


def _rk4_run(plant, x, u, dt, n):
    out = [x.copy()]
    for k in range(n):
        t = k * dt
        k1 = plant.deriv(t, x, u)
        k2 = plant.deriv(t + dt / 2, x + dt / 2 * k1, u)
        k3 = plant.deriv(t + dt / 2, x + dt / 2 * k2, u)
        k4 = plant.deriv(t + dt, x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def _energy(plant, robot, xs, P_ref, V_ref):
    """Kinetic + gravity + fluid compression energy. With no valve flow and no leakage each
    chamber keeps its oil, P = P_ref - beta ln(V / V_ref) exactly, and the stored energy
    U(V) = -int P dV = -P_ref V + beta (V ln(V / V_ref) - V) makes the total conserved:
    d(KE + PE)/dt = c_dot (A1 P1 - A2 P2) = -(dU1/dt + dU2/dt)."""
    import pinocchio as pin
    act = plant.actuators
    data = robot.model.createData()
    H = []
    for x in xs:
        q, v = x[:2], x[2:4]
        ke = pin.computeKineticEnergy(robot.model, data, q, v)
        pe = pin.computePotentialEnergy(robot.model, data, q)
        V = np.concatenate(act.volumes(q))
        U = np.sum(-P_ref * V + act.beta_e * (V * np.log(V / V_ref) - V))
        H.append(ke + pe + U)
    return np.array(H)


def test_energy_conserved_without_flow_and_dissipated_by_friction(robot):
    """u = 0, C0 = 0, no end stops: the hydraulic leg is a conservative system (the stiff oil
    springs and the links), a test of the sign coupling between tau = J_a^T x3 and the
    -A1 c_dot, +A2 c_dot terms of eq. 3.6. The energy error is RK4's own: below 2e-6 of the
    kinetic energy at 1e-4 s and more than 10x smaller at half the step (a sign error would
    give an O(1) drift that does not converge). With friction the energy never increases."""
    x0 = HydraulicLeg(robot, _no_leak_actuators()).static_state([-0.2, 1.4])
    x0[2:4] = [1.0, -1.5]
    ke0 = 0.5 * x0[2:4] @ robot.M(x0[:2]) @ x0[2:4]
    P_ref = np.concatenate([x0[4:6], x0[6:8]])
    drift = []
    for dt, n in ((1e-4, 2000), (5e-5, 4000)):
        plant = HydraulicLeg(robot, _no_leak_actuators(), end_stops=False)
        act = plant.actuators
        V_ref = np.concatenate(act.volumes(x0[:2]))
        xs = _rk4_run(plant, x0.copy(), np.zeros(2), dt, n)
        H = _energy(plant, robot, xs[::10], P_ref, V_ref)
        drift.append(np.max(np.abs(H - H[0])))
        # the pressures really followed P = P_ref - beta ln(V / V_ref)
        V_end = np.concatenate(act.volumes(xs[-1, :2]))
        np.testing.assert_allclose(xs[-1, 4:], P_ref - act.beta_e * np.log(V_end / V_ref),
                                   rtol=1e-7)
        # and the leg really moved (the springs exchanged energy)
        assert np.ptp(xs[:, 0]) > 1e-3 and np.ptp(xs[:, 2]) > 1.0
    assert drift[0] < 2e-6 * ke0
    assert drift[1] < drift[0] / 10
    plant = HydraulicLeg(robot, _no_leak_actuators(), end_stops=False,
                         cylinder_friction=hyq_cylinder_friction(4),
                         joint_friction=hyq_joint_friction())
    act = plant.actuators
    xs = _rk4_run(plant, x0.copy(), np.zeros(2), 1e-4, 2000)
    H = _energy(plant, robot, xs[::5], P_ref, np.concatenate(act.volumes(x0[:2])))
    assert np.all(np.diff(H) <= 1e-6 * ke0)
    assert H[-1] < H[0] - 0.1 * ke0
