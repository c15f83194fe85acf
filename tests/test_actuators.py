"""Hydraulic actuator laws: orifice flow (3.8), leakage (3.7), pressure dynamics (3.6), the
control terms f1-f3 (3.11), friction laws, cylinder volumes, and bad-parameter errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydrobs import ParameterError
from hydrobs.actuators import (Cylinder, Fluid, HydraulicActuators,
                               ServoValve, SimscapeFriction, TanhViscousFriction,
                               control_terms, hyq_actuators, hyq_cylinder, hyq_fluid,
                               hyq_mounting, hyq_valve, internal_leakage, pressure_rates,
                               signed_sqrt)
from hydrobs.actuators.leakage import check_leakage_coefficient
from hydrobs.units import BAR, CM2, CM3, LPM, MM

RNG_SEED = 20261212


@pytest.fixture
def rng():
    return np.random.default_rng(RNG_SEED)


@pytest.fixture
def valve():
    return hyq_valve(3)


# ----------------------------------------------------------------------------- orifice law
@pytest.mark.parametrize("dp_smooth", [0.0, 1e4])
def test_orifice_odd_under_mirror(valve, rng, dp_smooth):
    """Q(-u; P_s + P_r - P) = -Q(u; P): the valve is symmetric about mid pressure, and at the
    mid pressure the flow is odd in u."""
    v = ServoValve(valve.k_q, valve.k_u, valve.P_s, valve.P_r, dp_smooth=dp_smooth)
    u = rng.uniform(-12, 12, 500)
    P1 = rng.uniform(v.P_r, v.P_s, 500)
    P2 = rng.uniform(v.P_r, v.P_s, 500)
    m = v.P_s + v.P_r
    Q1, Q2 = v.flows(u, P1, P2)
    R1, R2 = v.flows(-u, m - P1, m - P2)
    np.testing.assert_allclose(R1, -Q1, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(R2, -Q2, rtol=1e-12, atol=1e-20)
    Pm = np.full(500, 0.5 * m)
    a1, a2 = v.flows(u, Pm, Pm)
    b1, b2 = v.flows(-u, Pm, Pm)
    np.testing.assert_allclose(b1, -a1, rtol=1e-14)
    np.testing.assert_allclose(b2, -a2, rtol=1e-14)
    assert np.all(np.abs(a1) > 0)


def test_orifice_is_thesis_law_inside_range(valve, rng):
    """Eq. 3.8 written out by hand for both spool directions."""
    u = rng.uniform(-12, 12, 300)
    P1 = rng.uniform(valve.P_r, valve.P_s, 300)
    P2 = rng.uniform(valve.P_r, valve.P_s, 300)
    k = 4.65e-4 * 3e-6
    s = (u >= 0).astype(float)
    Q1_ref = k * u * (s * np.sqrt(valve.P_s - P1) + (1 - s) * np.sqrt(P1 - valve.P_r))
    Q2_ref = k * u * (s * np.sqrt(P2 - valve.P_r) + (1 - s) * np.sqrt(valve.P_s - P2))
    Q1, Q2 = valve.flows(u, P1, P2)
    np.testing.assert_allclose(Q1, Q1_ref, rtol=1e-13)
    np.testing.assert_allclose(Q2, Q2_ref, rtol=1e-13)
    # sign of the flow follows the command; zero command, zero flow
    assert np.all(np.sign(Q1) == np.sign(u)) and np.all(np.sign(Q2) == np.sign(u))
    z1, z2 = valve.flows(np.zeros(3), P1[:3], P2[:3])
    assert np.all(z1 == 0) and np.all(z2 == 0)
    # sanity figure of MODEL_DATA.md: 12 V at 80 bar drop gives about 2.8 L/min
    q, _ = valve.flows(12.0, valve.P_s - 80 * BAR, valve.P_r)
    assert 2.7 < q / LPM < 2.9


@pytest.mark.parametrize("dp_smooth", [0.0, 1e4])
def test_orifice_monotone_in_u(valve, rng, dp_smooth):
    v = ServoValve(valve.k_q, valve.k_u, valve.P_s, valve.P_r, dp_smooth=dp_smooth)
    u = np.linspace(-12, 12, 481)
    for _ in range(50):
        P1, P2 = rng.uniform(v.P_r + 1e3, v.P_s - 1e3, 2)
        Q1, Q2 = v.flows(u, P1, P2)
        assert np.all(np.diff(Q1) > 0), "Q1 must increase strictly with u inside the range"
        assert np.all(np.diff(Q2) > 0), "Q2 must increase strictly with u inside the range"
    # at the edges of the range the flow is only non-decreasing
    Q1, _ = v.flows(u, v.P_s, v.P_r)
    assert np.all(np.diff(Q1) >= 0)


@pytest.mark.parametrize("dp_smooth", [0.0, 1e4])
def test_orifice_finite_for_any_pressure(valve, rng, dp_smooth):
    v = ServoValve(valve.k_q, valve.k_u, valve.P_s, valve.P_r, dp_smooth=dp_smooth)
    P = np.concatenate([rng.uniform(-1e9, 1e9, 400), [-1e12, 1e12, 0.0, v.P_s, v.P_r,
                                                      -v.P_s, 2 * v.P_s]])
    u = np.concatenate([rng.uniform(-12, 12, 400), [12, -12, 0, 12, -12, 1e-9, -1e-9]])
    with np.errstate(all="raise"):
        Q1, Q2 = v.flows(u, P, P[::-1])
        f1, f2, f3 = control_terms(u, P, P[::-1], 0.01, 1e-5, 1e-5, 2e-4, 1.2e-4, 1.25e9,
                                   v.k, v.P_s, v.P_r, 1e-15)
    for a in (Q1, Q2, f1, f2, f3):
        assert np.all(np.isfinite(a))
    # outside the range the root keeps its sign: a chamber above supply pushes oil back
    q_back, _ = v.flows(12.0, v.P_s + 1e6, v.P_r)
    assert q_back < 0


def test_smoothed_root_close_to_exact():
    delta = 1e4
    x = np.concatenate([-np.logspace(5, 8, 50), np.logspace(5, 8, 50)])
    exact = np.sign(x) * np.sqrt(np.abs(x))
    smooth = signed_sqrt(x, delta)
    rel = np.abs(smooth / exact - 1)
    assert np.all(rel <= 1.01 * delta ** 2 / (4 * x ** 2))
    assert float(signed_sqrt(0.0, delta)) == 0.0


# ----------------------------------------------------------------------- leakage and decay
def _locked_rates(V1, V2, beta, C0, C_t):
    def f(t, P):
        qL = internal_leakage(C_t, P[0], P[1], C0)
        P1d, P2d = pressure_rates(P[0], P[1], V1, V2, 2e-4, 1.2e-4, 0.0, 0.0, 0.0, qL, beta)
        return [float(P1d), float(P2d)]
    return f


def test_locked_piston_laminar_leakage_decays_exponentially():
    """c_dot = 0, no valve flow, laminar leakage only: dP = P1 - P2 obeys
    dP_dot = -beta C0 (1/V1 + 1/V2) dP and V1 P1 + V2 P2 is conserved, so
    P1(t) = P_eq + (P1_0 - P_eq) exp(-lambda t), lambda = beta C0 (1/V1 + 1/V2),
    P_eq = (V1 P1_0 + V2 P2_0) / (V1 + V2)."""
    V1, V2, beta, C0 = 9.65 * CM3, 5.88 * CM3, 1.25e9, 1e-15
    P0 = np.array([120 * BAR, 20 * BAR])
    lam = beta * C0 * (1 / V1 + 1 / V2)
    P_eq = (V1 * P0[0] + V2 * P0[1]) / (V1 + V2)
    t = np.linspace(0, 10.0 / lam, 41)
    sol = solve_ivp(_locked_rates(V1, V2, beta, C0, 0.0), (0, t[-1]), P0, t_eval=t,
                    rtol=1e-11, atol=1e-3, method="DOP853")
    P1_ref = P_eq + (P0[0] - P_eq) * np.exp(-lam * t)
    P2_ref = P_eq + (P0[1] - P_eq) * np.exp(-lam * t)
    np.testing.assert_allclose(sol.y[0], P1_ref, rtol=1e-8)
    np.testing.assert_allclose(sol.y[1], P2_ref, rtol=1e-8)
    assert abs(sol.y[0, -1] - sol.y[1, -1]) < 1e-4 * (P0[0] - P0[1])


def test_locked_piston_turbulent_leakage_closed_form():
    """Turbulent fault leakage only: sqrt(dP) falls linearly,
    sqrt(dP(t)) = sqrt(dP0) - beta C_t (1/V1 + 1/V2) t / 2, until the pressures are equal."""
    V1, V2, beta, C_t = 9.65 * CM3, 5.88 * CM3, 1.25e9, 1.5e-9
    P0 = np.array([120 * BAR, 20 * BAR])
    g = beta * C_t * (1 / V1 + 1 / V2)
    t_zero = 2 * math.sqrt(P0[0] - P0[1]) / g
    t = np.linspace(0, 0.9 * t_zero, 19)
    sol = solve_ivp(_locked_rates(V1, V2, beta, 0.0, C_t), (0, t[-1]), P0, t_eval=t,
                    rtol=1e-11, atol=1e-3, method="DOP853")
    dP_ref = (math.sqrt(P0[0] - P0[1]) - 0.5 * g * t) ** 2
    np.testing.assert_allclose(sol.y[0] - sol.y[1], dP_ref, rtol=1e-7)


def test_leakage_law():
    assert internal_leakage(0.0, 3e6, 1e6, 1e-15) == pytest.approx(2e-9)
    assert internal_leakage(1e-9, 1e6, 5e6, 0.0) == pytest.approx(-1e-9 * 2000.0)


# ------------------------------------------------------------------- pressure dynamics, f1-f3
def test_zero_flow_zero_velocity_zero_pressure_rate(rng):
    P1 = rng.uniform(0, 2e7, 50)
    P2 = rng.uniform(0, 2e7, 50)
    V1 = rng.uniform(1e-6, 2e-5, 50)
    V2 = rng.uniform(1e-6, 2e-5, 50)
    a, b = pressure_rates(P1, P2, V1, V2, 2e-4, 1.2e-4, 0.0, 0.0, 0.0, 0.0, 1.25e9)
    assert np.all(a == 0) and np.all(b == 0)
    act = HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(), C0=0.0)
    for _ in range(20):
        q = rng.uniform([-1.2, 0.35], [0.87, 2.44])
        a, b = act.pressure_rates(q, np.zeros(2), P1[:2], P2[:2], np.zeros(2))
        assert np.all(a == 0) and np.all(b == 0)
    # and each term alone moves the pressures the right way
    a, b = pressure_rates(1e7, 1e7, 1e-5, 1e-5, 2e-4, 1.2e-4, 0.01, 0.0, 0.0, 0.0, 1.25e9)
    assert a < 0 < b   # extending: chamber 1 grows (P1 falls), chamber 2 shrinks (P2 rises)


def test_control_terms_reproduce_load_force_rate(rng):
    """x3_dot = A1 P1_dot - A2 P2_dot equals f1 u - f2 - f3 C_t + (A1 w1 - A2 w2) (eq. 3.10)."""
    act = hyq_actuators(3)
    for _ in range(200):
        q = rng.uniform([-1.2, 0.35], [0.87, 2.44])
        qd = rng.uniform(-3, 3, 2)
        P1 = rng.uniform(act.P_r, act.P_s)
        P2 = rng.uniform(act.P_r, act.P_s)
        u = rng.uniform(-12, 12, 2)
        C_t = rng.uniform(0, 2e-9, 2)
        w1, w2 = rng.uniform(-1e7, 1e7, 2), rng.uniform(-1e7, 1e7, 2)
        P1d, P2d = act.pressure_rates(q, qd, P1, P2, u, C_t, w1, w2)
        x3d = act.A1 * P1d - act.A2 * P2d
        f1, f2, f3 = act.control_terms(q, qd, P1, P2, u)
        np.testing.assert_allclose(f1 * u - f2 - f3 * C_t + act.matched_disturbance(w1, w2),
                                   x3d, rtol=1e-9, atol=1e-6)
        assert np.all(f1 > 0)
    # f1 depends on u only through its sign
    a = act.control_terms(q, qd, P1, P2, [0.1, 0.1])[0]
    b = act.control_terms(q, qd, P1, P2, [11.0, 7.0])[0]
    np.testing.assert_array_equal(a, b)


def test_f_terms_units_order_of_magnitude():
    """At mid-stroke and mid pressure f1*u_max is of the order of 2.5e6 N/s (MODEL_DATA.md)."""
    act = hyq_actuators(3)
    f1, _, _ = act.control_terms([0.0, 1.4], [0, 0], [8.15e6] * 2, [8.15e6] * 2, [1, 1])
    assert np.all((1e6 < f1 * 12) & (f1 * 12 < 1e7))


# -------------------------------------------------------------------------------- friction
def test_tanh_friction():
    fr = TanhViscousFriction(d_c=5.0, d_v=50.0, v_s=0.01)
    v = np.linspace(-1, 1, 201)
    F = fr.force(v)
    np.testing.assert_allclose(F, -fr.force(-v), rtol=0, atol=1e-12)
    assert fr.force(0.0) == 0.0
    assert fr.force(1.0) == pytest.approx(50.0 + 5.0, rel=1e-12)
    np.testing.assert_allclose([fr.force_scalar(x) for x in v], F, rtol=1e-14, atol=1e-14)


def test_simscape_friction_breakaway_point():
    fr = SimscapeFriction(F_brk=10.0, F_c=5.0, f_v=50.0, v_brk=0.01)
    assert fr.force(fr.v_brk) == pytest.approx(fr.F_brk + fr.f_v * fr.v_brk, rel=1e-8)
    # the Stribeck + Coulomb part peaks at v_brk with F_brk
    v = np.linspace(1e-4, 0.05, 5001)
    g = fr.force(v) - fr.f_v * v
    assert abs(v[np.argmax(g)] - fr.v_brk) < 2e-4
    assert np.max(g) == pytest.approx(fr.F_brk, rel=1e-4)
    # far from the Stribeck region: Coulomb + viscous
    assert fr.force(1.0) == pytest.approx(5.0 + 50.0, rel=1e-9)
    vv = np.linspace(-0.1, 0.1, 101)
    np.testing.assert_allclose(fr.force(vv), -fr.force(-vv), atol=1e-12)
    np.testing.assert_allclose([fr.force_scalar(x) for x in vv], fr.force(vv), rtol=1e-13,
                               atol=1e-13)


# -------------------------------------------------------------------------------- cylinder
def test_cylinder_volumes_and_presets():
    cyl = hyq_cylinder()
    # Table 3-2 areas are bore 16 mm / rod 10 mm
    assert cyl.A1 == pytest.approx(math.pi * 0.016 ** 2 / 4, rel=5e-3)
    assert cyl.A2 == pytest.approx(math.pi * (0.016 ** 2 - 0.01 ** 2) / 4, rel=5e-3)
    V1, V2 = cyl.volumes(cyl.x_ref)
    assert V1 == cyl.V01 and V2 == cyl.V02
    V1a, V2a = cyl.volumes(0.0)
    V1b, V2b = cyl.volumes(cyl.stroke)
    assert (V1b - V1a) == pytest.approx(cyl.A1 * cyl.stroke, rel=1e-12)
    assert (V2a - V2b) == pytest.approx(cyl.A2 * cyl.stroke, rel=1e-12)
    # dead length per chamber: about 8 mm (48 mm - 40 mm) with the mid-stroke origin
    assert V1a / cyl.A1 == pytest.approx(8 * MM, abs=0.1 * MM)
    assert V2b / cyl.A2 == pytest.approx(8 * MM, abs=0.3 * MM)
    assert cyl.end_stop_force(-1e-3, 0.0) > 0 > cyl.end_stop_force(cyl.stroke + 1e-3, 0.0)
    assert cyl.end_stop_force(0.5 * cyl.stroke, 1.0) == 0.0
    # the retracted-end origin the text suggests cannot hold the Table 3-2 volumes
    with pytest.raises(ParameterError, match="too small"):
        Cylinder(A1=2.01 * CM2, A2=1.23 * CM2, V01=9.65 * CM3, V02=5.88 * CM3, stroke=80 * MM,
                 x_ref=0.0)
    c2 = Cylinder.from_bore_rod(0.016, 0.01, 0.08, dead_length=8 * MM)
    assert c2.V01 == pytest.approx(9.65 * CM3, rel=5e-3)


def test_valve_coefficient_ch4_equals_ch3():
    assert hyq_valve(4).k == pytest.approx(1.395e-9, rel=1e-12)
    assert hyq_valve(3) == hyq_valve(4)


# -------------------------------------------------------------------------- bad parameters
_V = dict(k_q=4.65e-4, k_u=3e-6, P_s=1.6e7, P_r=3e5)
_C = dict(A1=2.01e-4, A2=1.23e-4, V01=9.65e-6, V02=5.88e-6, stroke=0.08)


@pytest.mark.parametrize("make, fragment", [
    (lambda: Fluid(1250.0), "MPa"),
    (lambda: Fluid(1.25), "GPa"),
    (lambda: Fluid(-1.0), "> 0"),
    (lambda: Fluid(float("nan")), "not finite"),
    (lambda: Fluid(1e12), "outside the valid range"),
    (lambda: ServoValve(**{**_V, "P_s": 160.0}), "bar passed as Pa"),
    (lambda: ServoValve(**{**_V, "P_s": 16.0}), "bar passed as Pa"),
    (lambda: ServoValve(**{**_V, "P_s": 1.6}), "MPa passed as Pa"),
    (lambda: ServoValve(**{**_V, "P_r": 2e7}), "swap"),
    (lambda: ServoValve(**{**_V, "P_r": -1.0}), ">= 0"),
    (lambda: ServoValve(**{**_V, "k_u": 0.3}), "misprint"),
    (lambda: ServoValve(**{**_V, "k_q": 0.0}), "> 0"),
    (lambda: ServoValve(**{**_V, "u_max": 0.0}), "> 0"),
    (lambda: ServoValve(**{**_V, "dp_smooth": -1.0}), ">= 0"),
    (lambda: Cylinder(**{**_C, "A1": 2.01}), "cm^2"),
    (lambda: Cylinder(**{**_C, "A2": 3e-4}), "swap"),
    (lambda: Cylinder(**{**_C, "A1": -2e-4}), "> 0"),
    (lambda: Cylinder(**{**_C, "V01": 9.65}), "cm^3"),
    (lambda: Cylinder(**{**_C, "V02": 1e-6}), "too small"),
    (lambda: Cylinder(**{**_C, "stroke": 80.0}), "millimetres"),
    (lambda: Cylinder(**{**_C, "x_ref": 0.1}), "outside the stroke"),
    (lambda: Cylinder.from_bore_rod(0.01, 0.016, 0.08, dead_length=0.008), "smaller than"),
    (lambda: check_leakage_coefficient("C_final", 1.5), "plausible"),
    (lambda: check_leakage_coefficient("C_final", -1e-9), ">= 0"),
    (lambda: TanhViscousFriction(-5.0, 50.0), ">= 0"),
    (lambda: TanhViscousFriction(5.0, 50.0, v_s=0.0), "> 0"),
    (lambda: SimscapeFriction(F_brk=5.0, F_c=10.0, f_v=50.0, v_brk=0.01), "breakaway"),
    (lambda: SimscapeFriction(F_brk=10.0, F_c=5.0, f_v=50.0, v_brk=14.0), "mm/s"),
    (lambda: HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(),
                                C0=1e-5), "C0"),
    (lambda: HydraulicActuators((hyq_cylinder(),) * 3, hyq_valve(), hyq_fluid(),
                                hyq_mounting()), "one per"),
    (lambda: HydraulicActuators(hyq_cylinder(), hyq_valve(), 1.25e9, hyq_mounting()),
     "must be a Fluid"),
    (lambda: HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), object()),
     "mounting must provide"),
])
def test_bad_parameters_raise(make, fragment):
    with pytest.raises(ParameterError, match=re.escape(fragment)):
        make()


def test_presets_match_thesis_tables():
    """Table 3-2 / 4-2 / 5-2 numbers and sec. 5.5 limits, with provenance (MODEL_DATA.md)."""
    from hydrobs.actuators import (EXCAVATOR_FORCE_LIMITS, HYQ_C0, excavator_linkage,
                                   hyl_rough_friction, hyq_cylinder_friction,
                                   hyq_joint_friction)
    c = hyq_cylinder()
    assert (c.A1, c.A2, c.V01, c.V02, c.stroke) == pytest.approx(
        (2.01e-4, 1.23e-4, 9.65e-6, 5.88e-6, 0.08), rel=1e-12)
    for ch in (3, 4):
        v = hyq_valve(ch)
        assert (v.k_q, v.k_u, v.P_s, v.P_r, v.u_max) == pytest.approx(
            (4.65e-4, 3e-6, 160 * BAR, 3 * BAR, 12.0), rel=1e-12)
    assert hyq_fluid().beta_e == 1.25e9 and HYQ_C0 == 1e-15
    assert hyq_actuators().C0 == (1e-15, 1e-15)
    f3 = hyq_cylinder_friction(3)
    assert (f3.d_c, f3.d_v, f3.v_s) == (5.0, 50.0, 1.0)
    f4 = hyq_cylinder_friction(4)
    assert (f4.F_c, f4.F_brk, f4.f_v, f4.v_brk) == (5.0, 10.0, 50.0, 0.01)
    fr = hyl_rough_friction()
    assert (fr.F_c, fr.f_v, fr.v_brk) == (100.0, 700.0, 0.014)
    j = hyq_joint_friction()
    assert (j.d_c, j.d_v) == (1.0, 10.0)
    L = excavator_linkage()
    assert (L.a1, L.a2, L.a3, L.b1, L.b2, L.b3, L.d3, L.e3, L.f3) == pytest.approx(
        (0.22, 0.84, 0.681, 0.825, 0.24, 0.185, 0.141, 0.128, 0.2), rel=1e-12)
    assert L.alpha == (1.05, 0.27, 0.6, 2.67, 1.66, 2.86)
    assert EXCAVATOR_FORCE_LIMITS == (50e3, 50e3, 40e3)
    with pytest.raises(ParameterError, match="chapter"):
        hyq_valve(5)
