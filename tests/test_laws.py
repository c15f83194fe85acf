"""The scalar laws of hydrobs.actuators.laws (and the planar foot law of plants/planar.py):
closed forms, symmetries, finite differences for the derivatives; and the array API of
hydrobs.actuators equals the laws entry by entry."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators import (Cylinder, FrictionLaw, HydraulicActuators, ServoValve,
                               SimscapeFriction, TanhViscousFriction, TriangleMount,
                               control_terms, hyq_actuators, hyq_cylinder, hyq_mounting,
                               hyq_valve, internal_leakage, laws, pressure_rates, signed_sqrt)
from hydrobs.actuators.friction import friction_law_params
from hydrobs.plants.contact import SpringWall
from hydrobs.plants.planar import PlanarLegParams, identify_planar_leg, planar_foot

RNG = np.random.default_rng(20261212)
CYL = hyq_cylinder().record()
VALVE = hyq_valve().record()
MOUNTS = [m.record() for m in hyq_mounting().mounts]


def _bits(*v) -> bytes:
    return struct.pack(f"{len(v)}d", *v)


# ------------------------------------------------------------------ saturate, signed root
def test_saturate():
    assert laws.saturate(13.0, 12.0) == 12.0 and laws.saturate(-13.0, 12.0) == -12.0
    assert laws.saturate(5.5, 12.0) == 5.5 and laws.saturate(12.0, 12.0) == 12.0
    assert laws.saturate(-12.0, 12.0) == -12.0
    assert math.isnan(laws.saturate(math.nan, 12.0))


def test_saturate_into_clips_every_input_and_counts_the_clipped():
    u = np.array([13.0, -1.0, -7.5, 12.0, math.nan])
    out = np.full(5, -99.0)
    n = laws.saturate_into(u, out, (12.0, 12.0, 5.0, 12.0, 12.0))
    assert n == 2                          # 13 > 12 and -7.5 < -5; exactly 12 and NaN: not
    np.testing.assert_array_equal(out[:4], [12.0, -1.0, -5.0, 12.0])
    assert math.isnan(out[4])
    from hydrobs.plants.hydraulic_leg import saturate_kernel     # its compiled form agrees
    out2 = np.zeros(5)
    assert saturate_kernel(u, out2, (12.0, 12.0, 5.0, 12.0, 12.0)) == n
    np.testing.assert_array_equal(out2, out)


@pytest.mark.parametrize("delta", [0.0, 1e4])
def test_signed_root_closed_form_and_odd(delta):
    for d in RNG.uniform(-1e8, 1e8, 200).tolist() + [0.0, 1.0, -1.0, 1e-300]:
        r = laws.signed_root(d, delta)
        expect = (math.copysign(math.sqrt(abs(d)), d) if delta == 0.0
                  else d / (d * d + delta * delta) ** 0.25)
        assert r == pytest.approx(expect, rel=1e-14, abs=1e-300)
        assert laws.signed_root(-d, delta) == -r
    assert laws.signed_root(0.0, delta) == 0.0


def test_signed_root_smooth_slope_at_zero():
    """The regularised root has slope 1/sqrt(delta) at 0 and tends to the exact root."""
    delta = 1e4
    h = 1e-3
    slope = (laws.signed_root(h, delta) - laws.signed_root(-h, delta)) / (2 * h)
    assert slope == pytest.approx(1.0 / math.sqrt(delta), rel=1e-9)
    for d in (1e6, 1e7, -1e8):
        rel = abs(laws.signed_root(d, delta) / laws.signed_root(d, 0.0) - 1.0)
        assert rel <= 1.01 * delta ** 2 / (4 * d * d)


# -------------------------------------------------------------------- mounting, cylinder
def test_triangle_mount_is_the_law_of_cosines():
    """c is the distance between the two pins: one at distance a on the reference ray of the
    joint, the other at distance b at the opening angle theta = theta0 + sign q."""
    for m in MOUNTS:
        for q in RNG.uniform(-1.2, 2.4, 50):
            th = m.theta0 + m.sign * q
            pin_a = np.array([m.a, 0.0])
            pin_b = m.b * np.array([math.cos(th), math.sin(th)])
            c, _, _ = laws.triangle_mount(m, float(q))
            assert c == pytest.approx(np.linalg.norm(pin_a - pin_b), rel=1e-13)


def test_triangle_mount_derivatives_vs_finite_differences():
    h = 1e-5
    for m in MOUNTS:
        for q in np.linspace(-1.1, 2.3, 61):
            c, J, Jp = laws.triangle_mount(m, q)
            cp, Jpl, _ = laws.triangle_mount(m, q + h)
            cm, Jmi, _ = laws.triangle_mount(m, q - h)
            assert J == pytest.approx((cp - cm) / (2 * h), rel=1e-7, abs=1e-12)
            assert Jp == pytest.approx((Jpl - Jmi) / (2 * h), rel=1e-6, abs=1e-10)
            assert Jp == pytest.approx((cp - 2 * c + cm) / h ** 2, rel=1e-3, abs=1e-6)
    # the sign: theta grows with q for sign = +1 (hip), shrinks for sign = -1 (knee)
    assert laws.triangle_mount(MOUNTS[0], 0.0)[1] > 0 > laws.triangle_mount(MOUNTS[1], 1.0)[1]


def test_chamber_volumes():
    assert laws.chamber_volumes(CYL, CYL.x_ref) == (CYL.V01, CYL.V02)
    for x in RNG.uniform(0.0, CYL.stroke, 50):
        V1, V2 = laws.chamber_volumes(CYL, x)
        assert V1 == pytest.approx(CYL.V01 + CYL.A1 * (x - CYL.x_ref), rel=1e-14)
        assert V2 == pytest.approx(CYL.V02 - CYL.A2 * (x - CYL.x_ref), rel=1e-14)
    V1a, V2a = laws.chamber_volumes(CYL, 0.0)
    V1b, V2b = laws.chamber_volumes(CYL, CYL.stroke)
    assert V1b - V1a == pytest.approx(CYL.A1 * CYL.stroke, rel=1e-12)
    assert V2a - V2b == pytest.approx(CYL.A2 * CYL.stroke, rel=1e-12)


def test_load_force():
    assert laws.load_force(2.0, 1.5, 3.0, 4.0) == 2.0 * 3.0 - 1.5 * 4.0
    assert laws.load_force(CYL.A1, CYL.A2, 1e7, 1e7 * CYL.A1 / CYL.A2) == pytest.approx(0.0,
                                                                                       abs=1e-9)


def test_end_stop_force():
    k, d, L = CYL.k_stop, CYL.d_stop, CYL.stroke
    for x in np.linspace(0.0, L, 9):
        assert laws.end_stop_force(CYL, x, 5.0) == 0.0
    assert laws.end_stop_force(CYL, -1e-3, 0.0) == pytest.approx(k * 1e-3)
    assert laws.end_stop_force(CYL, -1e-3, -0.1) == pytest.approx(k * 1e-3 + d * 0.1)
    assert laws.end_stop_force(CYL, L + 2e-3, 0.1) == pytest.approx(-k * 2e-3 - d * 0.1)
    # it only pushes back: a piston leaving the stop fast gets no pull
    assert laws.end_stop_force(CYL, -1e-4, 10.0) == 0.0
    assert laws.end_stop_force(CYL, L + 1e-4, -10.0) == 0.0
    assert math.isnan(laws.end_stop_force(CYL, -1e-3, math.nan))


# ------------------------------------------------------------------ valve, leakage, rates
def test_valve_flows_by_hand():
    k, Ps, Pr = VALVE.k, VALVE.P_s, VALVE.P_r
    for _ in range(100):
        u = float(RNG.uniform(-12, 12))
        P1, P2 = RNG.uniform(Pr, Ps, 2).tolist()
        Q1, Q2 = laws.valve_flows(VALVE, u, P1, P2)
        if u >= 0:
            e1, e2 = k * u * math.sqrt(Ps - P1), k * u * math.sqrt(P2 - Pr)
        else:
            e1, e2 = k * u * math.sqrt(P1 - Pr), k * u * math.sqrt(Ps - P2)
        assert (Q1, Q2) == pytest.approx((e1, e2), rel=1e-14)
        # mirror symmetry about mid pressure
        m = Ps + Pr
        R1, R2 = laws.valve_flows(VALVE, -u, m - P1, m - P2)
        assert (R1, R2) == pytest.approx((-Q1, -Q2), rel=1e-12)
    assert laws.valve_flows(VALVE, 0.0, 1e7, 5e6) == (0.0, 0.0)
    # beyond supply the flow reverses (signed root)
    assert laws.valve_flows(VALVE, 12.0, Ps + 1e6, Pr)[0] < 0
    smooth = VALVE._replace(dp_smooth=1e4)
    Q1, _ = laws.valve_flows(smooth, 3.0, Ps - 4e6, Pr + 1e6)
    assert Q1 == pytest.approx(VALVE.k * 3.0 * 4e6 / (16e12 + 1e8) ** 0.25, rel=1e-14)


def test_internal_leakage():
    C0, Ct = 1e-15, 1.5e-9
    for dP in RNG.uniform(-1.5e7, 1.5e7, 50):
        qL = laws.internal_leakage(C0, Ct, 1e7 + dP, 1e7)
        assert qL == pytest.approx(C0 * dP + Ct * math.copysign(math.sqrt(abs(dP)), dP),
                                   rel=1e-7)
        assert laws.internal_leakage(C0, Ct, 1e7, 1e7 + dP) == pytest.approx(-qL, rel=1e-7)
    assert laws.internal_leakage(C0, Ct, 3e6, 3e6) == 0.0
    assert laws.internal_leakage(C0, 0.0, 3e6, 1e6) == pytest.approx(2e-9)


def test_pressure_rates_closed_form():
    beta, V1, V2, A1, A2 = 1.25e9, 1e-5, 6e-6, CYL.A1, CYL.A2
    cd, Q1, Q2, qL, w1, w2 = 0.02, 3e-5, 2e-5, 1e-7, 1e6, -2e6
    P1d, P2d = laws.pressure_rates(beta, V1, V2, A1, A2, cd, Q1, Q2, qL, w1, w2)
    assert P1d == pytest.approx(beta / V1 * (Q1 - A1 * cd - qL) + w1, rel=1e-14)
    assert P2d == pytest.approx(beta / V2 * (A2 * cd + qL - Q2) + w2, rel=1e-14)
    # oil conservation: what leaves chamber 1 by leakage enters chamber 2
    a, b = laws.pressure_rates(beta, V1, V2, A1, A2, 0.0, 0.0, 0.0, qL, 0.0, 0.0)
    assert V1 * a + V2 * b == pytest.approx(0.0, abs=1e-12 * beta * qL)


def test_control_terms_reproduce_load_force_rate():
    """x3_dot = A1 P1_dot - A2 P2_dot = f1 u - f2 - f3 C_t + (A1 w1 - A2 w2) inside the
    pressure range (eq. 3.10), from the other laws."""
    beta, C0 = 1.25e9, 1e-15
    for _ in range(200):
        u = float(RNG.uniform(-12, 12))
        P1, P2 = RNG.uniform(VALVE.P_r, VALVE.P_s, 2).tolist()
        x_p, cd, Ct = float(RNG.uniform(0, 0.08)), float(RNG.uniform(-0.2, 0.2)), 1e-9
        w1, w2 = RNG.uniform(-1e7, 1e7, 2).tolist()
        V1, V2 = laws.chamber_volumes(CYL, x_p)
        Q1, Q2 = laws.valve_flows(VALVE, u, P1, P2)
        qL = laws.internal_leakage(C0, Ct, P1, P2)
        P1d, P2d = laws.pressure_rates(beta, V1, V2, CYL.A1, CYL.A2, cd, Q1, Q2, qL, w1, w2)
        f1, f2, f3 = laws.control_terms(u, beta, V1, V2, CYL.A1, CYL.A2, cd, P1, P2, VALVE.k,
                                        VALVE.P_s, VALVE.P_r, C0)
        x3d = laws.load_force(CYL.A1, CYL.A2, P1d, P2d)
        assert f1 * u - f2 - f3 * Ct + laws.load_force(CYL.A1, CYL.A2, w1, w2) == \
            pytest.approx(x3d, rel=1e-9, abs=1e-3)
        assert f1 > 0 and math.copysign(1.0, f3) == math.copysign(1.0, P1 - P2)
    # the roots are clamped at 0 outside the range: f1 stays finite and >= 0
    f1, _, f3 = laws.control_terms(1.0, beta, 1e-5, 1e-5, CYL.A1, CYL.A2, 0.0, VALVE.P_s + 1e6,
                                   VALVE.P_r - 1e6, VALVE.k, VALVE.P_s, VALVE.P_r, C0)
    assert f1 == 0.0 and f3 > 0
    assert laws.control_terms(1.0, beta, 1e-5, 1e-5, CYL.A1, CYL.A2, 0.0, 5e6, 5e6, VALVE.k,
                              VALVE.P_s, VALVE.P_r, C0)[2] == 0.0


def test_cylinder_rates_is_the_composition_of_the_laws():
    m = MOUNTS[1]
    for _ in range(50):
        q, v = float(RNG.uniform(0.5, 2.2)), float(RNG.uniform(-3, 3))
        P1, P2 = RNG.uniform(VALVE.P_r, VALVE.P_s, 2).tolist()
        u, Ct, w1, w2 = float(RNG.uniform(-14, 14)), 1e-9, 1e5, -3e5
        r = laws.cylinder_rates(CYL, VALVE, m, 1.25e9, 1e-15, q, v, P1, P2, u, Ct, w1, w2)
        c, J, _ = laws.triangle_mount(m, q)
        us = laws.saturate(u, VALVE.u_max)
        V1, V2 = laws.chamber_volumes(CYL, c - m.c_min)
        Q1, Q2 = laws.valve_flows(VALVE, us, P1, P2)
        qL = laws.internal_leakage(1e-15, Ct, P1, P2)
        P1d, P2d = laws.pressure_rates(1.25e9, V1, V2, CYL.A1, CYL.A2, J * v, Q1, Q2, qL, w1,
                                       w2)
        assert _bits(*r) == _bits(P1d, P2d, laws.load_force(CYL.A1, CYL.A2, P1, P2), c, J,
                                  J * v, c - m.c_min, V1, V2, Q1, Q2, qL)
    # the record's fields, by name, in the documented order
    assert type(r) is laws.CylinderRates
    assert laws.CylinderRates(*r)._fields[:5] == ("P1_dot", "P2_dot", "x_3", "c", "J_a")
    assert r.x_3 == r._asdict()["x_3"] == laws.load_force(CYL.A1, CYL.A2, P1, P2)


# ------------------------------------------------------------------------------ friction
def test_tanh_viscous_friction():
    p = laws.TanhViscousParams(d_c=5.0, d_v=50.0, v_s=0.01)
    for v in np.linspace(-1, 1, 41):
        F = laws.tanh_viscous_friction(p, v)
        assert F == pytest.approx(50.0 * v + 5.0 * math.tanh(v / 0.01), rel=1e-14, abs=1e-14)
        assert laws.tanh_viscous_friction(p, -v) == -F
    assert laws.tanh_viscous_friction(p, 0.0) == 0.0
    assert laws.tanh_viscous_friction(p, 1.0) == pytest.approx(55.0, rel=1e-12)


def test_simscape_friction():
    p = laws.SimscapeParams(F_brk=10.0, F_c=5.0, f_v=50.0, v_brk=0.01)
    # the Stribeck + Coulomb part peaks at v_brk with F_brk (up to tanh(10) = 1 - 4e-9)
    v = np.linspace(1e-4, 0.05, 5001)
    g = np.array([laws.simscape_friction(p, x) - 50.0 * x for x in v])
    assert abs(v[np.argmax(g)] - 0.01) < 2e-5
    assert g.max() == pytest.approx(10.0, rel=1e-7)
    assert laws.simscape_friction(p, 0.01) == pytest.approx(10.0 + 50.0 * 0.01, rel=1e-8)
    for x in np.linspace(-0.1, 0.1, 21):
        assert laws.simscape_friction(p, -x) == -laws.simscape_friction(p, x)
        expect = (math.sqrt(2 * math.e) * 5.0 * math.exp(-(x / (0.01 * math.sqrt(2))) ** 2)
                  * x / (0.01 * math.sqrt(2)) + 5.0 * math.tanh(x / 0.001) + 50.0 * x)
        assert laws.simscape_friction(p, x) == pytest.approx(expect, rel=1e-13, abs=1e-13)
    assert laws.simscape_friction(p, 1.0) == pytest.approx(55.0, rel=1e-9)


def test_no_friction_and_friction_law_dispatch():
    tv, ss = TanhViscousFriction(5.0, 50.0, 1.0), SimscapeFriction(10.0, 5.0, 50.0, 0.01)
    assert laws.no_friction(None, 3.0) == 0.0
    for v in RNG.uniform(-2, 2, 30):
        assert laws.friction_law(friction_law_params(tv), v) == tv.force_scalar(v)
        assert laws.friction_law(friction_law_params(ss), v) == ss.force_scalar(v)
        assert laws.friction_law(friction_law_params(None), v) == 0.0
    assert friction_law_params(None).kind == laws.FRICTION_NONE
    rec = laws.FrictionLawParams(laws.FRICTION_SIMSCAPE, tv.record(), ss.record())
    assert rec == friction_law_params(ss)._replace(tanh_viscous=tv.record())
    assert laws.friction_law(rec, 0.3) == ss.force_scalar(0.3)     # kind picks the record
    # a FrictionLaw around a built-in law function is that built-in law
    wrapped = FrictionLaw(laws.tanh_viscous_friction, tv.record())
    assert friction_law_params(wrapped) == friction_law_params(tv)
    with pytest.raises(hydrobs.ParameterError, match="built-in"):
        friction_law_params(FrictionLaw(lambda p, v: v, laws.TanhViscousParams(1.0, 1.0, 1.0)))


# ---------------------------------------------------------------------- wall, planar foot
def test_spring_wall():
    k, d = 1e4, 50.0
    w = laws.SpringWallParams(0.0, -0.6, 0.0, 1.0, k, d)
    assert laws.spring_wall(w, 0.3, -0.59, 0.0, -1.0) == (0.0, 0.0, pytest.approx(-0.01))
    Fx, Fy, delta = laws.spring_wall(w, 0.3, -0.602, 0.0, 0.0)
    assert (Fx, Fy, delta) == (0.0, pytest.approx(k * 2e-3), pytest.approx(2e-3))
    # the damper acts while penetrating, against the normal velocity, and never pulls
    assert laws.spring_wall(w, 0.3, -0.602, 5.0, -0.1)[1] == pytest.approx(k * 2e-3 + d * 0.1)
    assert laws.spring_wall(w, 0.3, -0.602, 0.0, 1.0)[:2] == (0.0, 0.0)
    # a tilted wall pushes along its normal with k times the penetration
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    w = laws.SpringWallParams(0.1, 0.2, n[0], n[1], k, 0.0)
    p = np.array([0.1, 0.2]) - 3e-3 * n
    Fx, Fy, delta = laws.spring_wall(w, p[0], p[1], 0.0, 0.0)
    assert delta == pytest.approx(3e-3, rel=1e-12)
    np.testing.assert_allclose([Fx, Fy], k * 3e-3 * n, rtol=1e-12)
    assert SpringWall(k, (0.1, 0.2), (1.0, 1.0)).record() == w


def test_planar_foot_against_the_robot_and_finite_differences():
    robot = hydrobs.load_robot("hyq_leg")
    leg = identify_planar_leg(robot)
    assert isinstance(leg, PlanarLegParams) and leg.s in (1.0, -1.0)
    h = 1e-6
    for q in RNG.uniform([-1.2, 0.3], [0.9, 2.4], (30, 2)):
        px, py, j11, j12, j21, j22 = planar_foot(leg, q[0], q[1])
        np.testing.assert_allclose([px, py], robot.task_pose(q), atol=1e-12)
        np.testing.assert_allclose([[j11, j12], [j21, j22]], robot.task_jacobian(q), atol=1e-12)
        for j, col in ((0, (j11, j21)), (1, (j12, j22))):
            dq = np.zeros(2)
            dq[j] = h
            a, b = planar_foot(leg, *(q + dq)), planar_foot(leg, *(q - dq))
            np.testing.assert_allclose([(a[0] - b[0]) / (2 * h), (a[1] - b[1]) / (2 * h)], col,
                                       rtol=1e-7, atol=1e-10)


def test_identify_planar_leg_refuses_other_chains():
    class NotPlanar:
        def task_pose(self, q):
            return np.array([math.cos(q[0]) + q[1] ** 2, math.sin(q[0])])

        def task_jacobian(self, q):
            return np.eye(2)

    with pytest.raises(hydrobs.ModelError, match="planar two-link"):
        identify_planar_leg(NotPlanar())


# -------------------------------------------------- the array API is the law, entry by entry
def test_array_api_equals_the_laws_entry_by_entry():
    act = hyq_actuators()
    valve, cyl, mount = act.valves[0], act.cylinders[0], act.mounting.hfe
    u = RNG.uniform(-14, 14, 40)
    P1 = RNG.uniform(-1e6, 2e7, 40)
    P2 = RNG.uniform(-1e6, 2e7, 40)
    q = RNG.uniform(-1.0, 0.8, 40)
    Q1, Q2 = valve.flows(u, P1, P2)
    for i in range(40):
        assert _bits(Q1[i], Q2[i]) == _bits(*laws.valve_flows(valve.record(), u[i], P1[i],
                                                             P2[i]))
        assert signed_sqrt(P1[i] - P2[i], 1e3) == laws.signed_root(P1[i] - P2[i], 1e3)
        c, J, Jp = laws.triangle_mount(mount.record(), q[i])
        assert (mount.length(q[i]), mount.jacobian(q[i]), mount.jacobian_derivative(q[i])) == \
            (c, J, Jp)
        assert internal_leakage(2e-9, P1[i], P2[i], 1e-15) == laws.internal_leakage(
            1e-15, 2e-9, P1[i], P2[i])
        V = cyl.volumes(q[i] * 0.04 + 0.04)
        assert V == laws.chamber_volumes(cyl.record(), q[i] * 0.04 + 0.04)
    np.testing.assert_array_equal(mount.length(q), [laws.triangle_mount(mount.record(), x)[0]
                                                    for x in q])
    a = pressure_rates(P1, P2, 1e-5, 6e-6, 2e-4, 1.2e-4, 0.01, Q1, Q2, 1e-8, 1.25e9, 1e5, 0.0)
    b = [laws.pressure_rates(1.25e9, 1e-5, 6e-6, 2e-4, 1.2e-4, 0.01, Q1[i], Q2[i], 1e-8, 1e5,
                             0.0) for i in range(40)]
    np.testing.assert_array_equal(np.array(a).T, b)
    f = control_terms(u, P1, P2, 0.01, 1e-5, 6e-6, 2e-4, 1.2e-4, 1.25e9, valve.k, valve.P_s,
                      valve.P_r, 1e-15)
    g = [laws.control_terms(u[i], 1.25e9, 1e-5, 6e-6, 2e-4, 1.2e-4, 0.01, P1[i], P2[i],
                            valve.k, valve.P_s, valve.P_r, 1e-15) for i in range(40)]
    np.testing.assert_array_equal(np.array(f).T, g)
    # HydraulicActuators: leakage (its own C0), load force, volumes, saturation
    qq, C_t = np.array([-0.2, 1.4]), np.array([1e-9, 0.0])
    np.testing.assert_array_equal(act.leakage(P1[:2], P2[:2], C_t),
                                  [laws.internal_leakage(act.C0[i], C_t[i], P1[i], P2[i])
                                   for i in range(2)])
    np.testing.assert_array_equal(act.load_force(P1[:2], P2[:2]),
                                  [laws.load_force(act.A1[i], act.A2[i], P1[i], P2[i])
                                   for i in range(2)])
    c = act.mounting.lengths(qq)
    V1, V2 = act.volumes(qq)
    for i in range(2):
        assert (V1[i], V2[i]) == laws.chamber_volumes(act.cylinders[i].record(),
                                                      c[i] - act.mounting.c_min[i])
    np.testing.assert_array_equal(valve.saturate(u), [laws.saturate(x, 12.0) for x in u])
    assert cyl.end_stop_force(-1e-3, 0.2) == laws.end_stop_force(cyl.record(), -1e-3, 0.2)
    assert Cylinder.force(cyl, 1e7, 2e6) == laws.load_force(cyl.A1, cyl.A2, 1e7, 2e6)
    assert float(mount.length(0.3)) == laws.triangle_mount(mount.record(), 0.3)[0]


def test_records_of_the_parameter_objects():
    v = ServoValve(k_q=4.65e-4, k_u=3e-6, P_s=1.6e7, P_r=3e5, u_max=10.0, dp_smooth=5.0)
    assert v.record() == laws.ValveParams(4.65e-4 * 3e-6, 1.6e7, 3e5, 10.0, 5.0)
    c = Cylinder(A1=2e-4, A2=1e-4, V01=1e-5, V02=6e-6, stroke=0.08, k_stop=3.0, d_stop=4.0)
    assert c.record() == laws.CylinderParams(2e-4, 1e-4, 1e-5, 6e-6, 0.04, 0.08, 3.0, 4.0)
    m = TriangleMount(a=0.3, b=0.05, theta0=1.0, sign=-1, c_min=0.28)
    assert m.record() == laws.TriangleMountParams(0.3, 0.05, 1.0, -1.0, 0.28)
    assert type(m.record().sign) is float
    assert TanhViscousFriction(5, 50).record() == laws.TanhViscousParams(5.0, 50.0, 1.0)
    assert TanhViscousFriction.law is laws.tanh_viscous_friction
    s = SimscapeFriction(10.0, 5.0, 50.0, 0.01)
    assert s.record() == laws.SimscapeParams(10.0, 5.0, 50.0, 0.01) and \
        s.law is laws.simscape_friction
    assert SpringWall(1e4, (0.0, -0.6)).law is laws.spring_wall
    assert isinstance(HydraulicActuators, type)


def test_signed_root_small_regularisation_and_leakage_below_one_pascal():
    """The branches hold down to the smallest arguments: a regularisation delta < 1 Pa is
    still the smooth root d / (d^2 + delta^2)^(1/4) (not the exact root), and a pressure
    difference 0 < dP < 1 Pa leaks C0 dP + C_t sqrt(dP)."""
    for delta in (0.5, 1e-3):
        for d in (1.0, -0.25, 2.0):
            assert laws.signed_root(d, delta) == pytest.approx(
                d / (d * d + delta * delta) ** 0.25, rel=1e-14)
    assert laws.signed_root(1.0, 0.5) == pytest.approx(1.25 ** -0.25, rel=1e-14)   # != 1
    C0, Ct = 1e-12, 1.5e-9
    for dP in (0.25, 0.5, 0.999):
        assert laws.internal_leakage(C0, Ct, 1e6 + dP, 1e6) == pytest.approx(
            C0 * dP + Ct * math.sqrt(dP), rel=1e-6)
        assert laws.internal_leakage(C0, Ct, 1e6, 1e6 + dP) == pytest.approx(
            -(C0 * dP + Ct * math.sqrt(dP)), rel=1e-6)


@pytest.mark.parametrize("sign_u", [0.0, 0.3, 1.0, 7.5])
def test_control_terms_port_selection_by_hand(sign_u):
    """sign_u >= 0 (any non-negative value, 0 included) selects the u >= 0 ports: supply to
    chamber 1, chamber 2 to return; eq. 3.11 by hand, f_1 = k (g1 sqrt(P_s - P1) +
    g2 sqrt(P2 - P_r)), g_i = A_i beta / V_i. A negative sign_u selects the other ports."""
    beta, V1, V2, A1, A2, k, Ps, Pr = 1e9, 2e-5, 1e-5, 2e-4, 1e-4, 1e-8, 16e6, 0.0
    P1, P2 = 7e6, 3e6
    g1, g2 = A1 * beta / V1, A2 * beta / V2
    f1, _, _ = laws.control_terms(sign_u, beta, V1, V2, A1, A2, 0.0, P1, P2, k, Ps, Pr, 0.0)
    assert f1 == pytest.approx(k * (g1 * math.sqrt(Ps - P1) + g2 * math.sqrt(P2 - Pr)),
                               rel=1e-14)
    f1n, _, _ = laws.control_terms(-sign_u - 0.1, beta, V1, V2, A1, A2, 0.0, P1, P2, k, Ps, Pr,
                                   0.0)
    assert f1n == pytest.approx(k * (g1 * math.sqrt(P1 - Pr) + g2 * math.sqrt(Ps - P2)),
                                rel=1e-14)


def test_control_terms_roots_clamped_at_zero_for_u_negative():
    """u < 0 ports outside the pressure range (P1 below return, P2 above supply): both roots
    are clamped at exactly 0, so f_1 = 0 (the u >= 0 case is in the test above)."""
    f1, _, _ = laws.control_terms(-1.0, 1e9, 1e-5, 1e-5, 2e-4, 1e-4, 0.0, VALVE.P_r - 1e6,
                                  VALVE.P_s + 1e6, VALVE.k, VALVE.P_s, VALVE.P_r, 0.0)
    assert f1 == 0.0
    # just inside by 0.25 Pa: the roots are sqrt(0.25) = 0.5, not clamped
    f1, _, _ = laws.control_terms(-1.0, 1e9, 1e-5, 1e-5, 2e-4, 1e-4, 0.0, VALVE.P_r + 0.25,
                                  VALVE.P_s - 0.25, VALVE.k, VALVE.P_s, VALVE.P_r, 0.0)
    assert f1 == pytest.approx(VALVE.k * 0.5 * (2e-4 + 1e-4) * 1e9 / 1e-5, rel=1e-12)
