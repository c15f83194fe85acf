"""The public law functions no other test called, each against numbers computed here from its
formula (hand values, finite differences of the quantity it differentiates, or numpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.actuators.laws import CylinderParams, TriangleMountParams
from hydrobs.control._kernels import matvec_into, solve_square_into
from hydrobs.control.admittance import (directional_difference, piecewise_linear_sample,
                                        smoothed_ramp)
from hydrobs.control.backstepping_ftc import (alpha_2_rate, backstepping_errors, beta_rate,
                                              control_numerator, mount_terms, state_rows,
                                              tau_beta_rate)
from hydrobs.estimation.esmo import esmo_rates, esmo_update, switching_vector
from hydrobs.estimation.esmo_force import contact_force_estimate
from hydrobs.estimation.levant import levant_rates


# ---- ESMO laws (eq. 2.12 / 2.13 / 4.9) ----------------------------------------------------
def test_switching_vector():
    e = np.array([3.0, -4.0])
    np.testing.assert_allclose(switching_vector(e, 2.0, 0.0), [1.2, -1.6], atol=1e-15)
    np.testing.assert_allclose(switching_vector(e, 2.0, 5.0), [0.6, -0.8], atol=1e-15)
    np.testing.assert_array_equal(switching_vector(np.zeros(2), 2.0, 0.0), [0.0, 0.0])
    # with eps > 0, e = 0 gives 0 too (den = eps)
    np.testing.assert_array_equal(switching_vector(np.zeros(2), 2.0, 0.1), [0.0, 0.0])


def test_esmo_rates_and_update():
    x1, x2, x3 = np.array([1.0, 0.0]), np.array([0.5, -0.5]), np.array([0.1, 0.2])
    y = np.array([4.0, 4.0])                         # e = (3, 4), ||e|| = 5
    a = np.array([2.0, -1.0])
    w, eta, eps = 10.0, 1.0, 0.0
    v = np.array([0.6, 0.8])
    d = esmo_rates(x1, x2, x3, y, a, w, eta, eps)
    np.testing.assert_allclose(d[0], x2 + v, atol=1e-15)
    np.testing.assert_allclose(d[1], a + x3 + 2 * w * v, atol=1e-14)
    np.testing.assert_allclose(d[2], w * w * v, atol=1e-13)
    h = 1e-3
    u = esmo_update(x1, x2, x3, y, a, w, eta, eps, h)
    np.testing.assert_allclose(u[0], x1 + h * (x2 + v), atol=1e-15)
    np.testing.assert_allclose(u[1], x2 + h * (a + x3 + 2 * w * v), atol=1e-15)
    np.testing.assert_allclose(u[2], x3 + h * w * w * v, atol=1e-15)


# ---- Levant: the law itself, one channel as floats ------------------------------------------
def test_levant_rates_floats():
    z = np.array([8.0, 1.0, 0.5])
    out = np.empty(3)
    levant_rates(z, 0.0, 8.0, (1.1, 1.5, 2.0), out)
    # hand: v0 = -2*2*4 + 1 = -15, v1 = -1.5 sqrt(8) * 4 + 0.5, z2' = -1.1 * 8
    np.testing.assert_allclose(out, [-15.0, -12.0 * math.sqrt(2.0) + 0.5, -8.8], rtol=1e-14)


# ---- eq. 4.12 -------------------------------------------------------------------------------
def test_contact_force_estimate_is_J_inv_T_M_x4():
    J = np.array([[1.0, 2.0], [0.0, 4.0]])
    M = np.array([[2.0, 0.5], [0.5, 1.0]])
    x4 = np.array([1.0, -2.0])
    F = contact_force_estimate(J, M, x4)
    np.testing.assert_allclose(J.T @ F, M @ x4, atol=1e-14)        # J^T F = M x4
    np.testing.assert_allclose(F, [1.0, -0.875], atol=1e-14)       # M x4 = (1, -1.5)


# ---- backstepping FTC laws (3.34-3.39) ------------------------------------------------------
def test_backstepping_errors_hand():
    q, v, x4, qd, qdd, qddd, k1, k2 = 1.0, 0.5, 0.2, 0.8, 0.1, -0.3, 4.0, 3.0
    z1, a1, z1d, a1d, z2, beta = backstepping_errors(q, v, x4, qd, qdd, qddd, k1, k2)
    assert z1 == pytest.approx(0.2, abs=1e-15)               # q - q_d
    assert a1 == pytest.approx(0.1 - 0.8, abs=1e-15)         # q_d' - k1 z1
    assert z1d == pytest.approx(0.4, abs=1e-15)              # v - q_d'
    assert a1d == pytest.approx(-0.3 - 1.6, abs=1e-15)       # q_d'' - k1 z1'
    assert z2 == pytest.approx(0.5 + 0.7, abs=1e-15)         # v - alpha_1
    assert beta == pytest.approx(-1.9 - 0.2 - 3.0 * 1.2 - 0.2, abs=1e-14)


def _traj(t):
    """A smooth test trajectory: q, q_d and x4_hat with their derivatives."""
    q = (np.sin(t), np.cos(t), -np.sin(t))
    qd = (0.5 * t * t, t, 1.0, 0.0)
    x4 = (np.exp(0.3 * t), 0.3 * np.exp(0.3 * t))
    return q, qd, x4


def test_beta_rate_is_the_time_derivative_of_beta():
    k1, k2, t0, h = 4.0, 3.0, 0.7, 1e-5

    def beta(t):
        (q, v, _), (qd, qdd, qddd, _), (x4, _) = _traj(t)
        return backstepping_errors(q, v, x4, qd, qdd, qddd, k1, k2)

    (q, v, a), (qd, qdd, qddd, qdddd), (x4, x4d) = _traj(t0)
    _, _, z1d, a1d, _, _ = beta(t0)
    fd = (beta(t0 + h)[5] - beta(t0 - h)[5]) / (2 * h)
    got = beta_rate(a, x4d, qddd, qdddd, z1d, a1d, k1, k2)
    assert got == pytest.approx(fd, rel=1e-7)


def test_alpha_2_rate_is_the_time_derivative_of_tau_over_J_a():
    # alpha_2 = tau(t) / J_a(q(t)), J_a(q) = 2 + sin q (J_a' = cos q), q(t) = t^2
    t0, h = 0.6, 1e-5

    def alpha2(t):
        return np.exp(t) / (2.0 + np.sin(t * t))

    q, v = t0 * t0, 2 * t0
    got = alpha_2_rate(np.exp(t0), np.exp(t0), 2.0 + np.sin(q), np.cos(q), v)
    assert got == pytest.approx((alpha2(t0 + h) - alpha2(t0 - h)) / (2 * h), rel=1e-8)


def test_tau_beta_rate_hand():
    dq = np.array([[1.0, 2.0], [3.0, 4.0]])
    dv = np.array([[0.5, 0.0], [0.0, -1.0]])
    M = np.array([[2.0, 1.0], [1.0, 3.0]])
    v, a, bd = np.array([1.0, -1.0]), np.array([2.0, 1.0]), np.array([0.0, 1.0])
    out = np.empty(2)
    tau_beta_rate(dq, dv, M, v, a, bd, out)
    np.testing.assert_allclose(out, dq @ v + dv @ a + M @ bd, atol=1e-15)
    np.testing.assert_allclose(out, [-1.0 + 1.0 + 1.0, -1.0 - 1.0 + 3.0], atol=1e-15)


def test_control_numerator_hand():
    # f_2 - (1 - s) x5 + s f_3 C_hat + alpha_2' - cross - k_3 z_3
    for s in (0.0, 1.0):
        got = control_numerator(10.0, 2.0, 3.0, 0.5, s, 1.5, 0.25, 4.0, 0.1)
        assert got == pytest.approx(10.0 - (1 - s) * 2.0 + s * 1.5 + 1.5 - 0.25 - 0.4,
                                    abs=1e-14)


def test_state_rows():
    # differentiators of orders 2 and 1: rows 0-2, 3-4, ESO 5-7, MDO 8-9, then C_hat ...
    assert state_rows(2, 1) == (0, 3, 5, 8, 10, 11, 12, 13, 14)
    assert state_rows(1, 1) == (0, 2, 4, 7, 9, 10, 11, 12, 13)


def test_mount_terms_law_of_cosines():
    m = TriangleMountParams(a=0.3, b=0.1, theta0=1.0, sign=-1.0, c_min=0.2)
    cyl = CylinderParams(A1=2e-4, A2=1e-4, V01=1e-5, V02=2e-5, x_ref=0.01, stroke=0.1,
                         k_stop=0.0, d_stop=0.0)
    q, h = 0.3, 1e-6

    def c_of(q):
        return math.sqrt(0.09 + 0.01 - 2 * 0.03 * math.cos(1.0 - q))

    J, Jp, V1, V2 = mount_terms(m, cyl, q)
    assert J == pytest.approx((c_of(q + h) - c_of(q - h)) / (2 * h), rel=1e-8)
    assert Jp == pytest.approx((c_of(q + 1e-4) - 2 * c_of(q) + c_of(q - 1e-4)) / 1e-8,
                               rel=1e-5)
    y = c_of(q) - 0.2 - 0.01
    assert V1 == pytest.approx(1e-5 + 2e-4 * y, rel=1e-12)
    assert V2 == pytest.approx(2e-5 - 1e-4 * y, rel=1e-12)


# ---- small kernels ----------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 5])
def test_solve_square_into_and_matvec_into(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n)) + n * np.eye(n)
    A[[0, n - 1]] = A[[n - 1, 0]]             # needs pivoting for n > 2
    b = rng.normal(size=n)
    x = np.empty(n)
    solve_square_into(A, b, x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12)
    bb = b.copy()
    solve_square_into(A, bb, bb)              # in place
    np.testing.assert_allclose(bb, x, rtol=1e-14)
    y = np.empty(n)
    matvec_into(A, b, y)
    np.testing.assert_allclose(y, A @ b, rtol=1e-14)


# ---- references of the chapter-4 loop -------------------------------------------------------------
def test_smoothed_ramp():
    b = 0.2
    assert smoothed_ramp(-0.5, b) == (0.0, 0.0, 0.0)
    assert smoothed_ramp(0.5, b) == (0.5, 1.0, 0.0)
    assert smoothed_ramp(0.3, 0.0) == (0.3, 1.0, 0.0)
    assert smoothed_ramp(-0.3, 0.0) == (0.0, 0.0, 0.0)
    # C^2 at both ends of the blend, symmetric about the kink: R(0) = b/2 * 1/2 ... and
    # R' = 1/2 at s = 0; R', R'' the derivatives of R
    for s in (-0.5 * b, 0.5 * b):
        R, Rd, Rdd = smoothed_ramp(s * (1 - 1e-12), b)
        assert (R, Rd, Rdd) == pytest.approx((max(s, 0.0), 1.0 if s > 0 else 0.0, 0.0),
                                             abs=1e-9)
    assert smoothed_ramp(0.0, b)[1] == pytest.approx(0.5, abs=1e-15)
    h = 1e-6
    for s in (-0.07, 0.0, 0.04):
        R, Rd, Rdd = smoothed_ramp(s, b)
        assert Rd == pytest.approx((smoothed_ramp(s + h, b)[0] - smoothed_ramp(s - h, b)[0])
                                   / (2 * h), rel=1e-7)
        assert Rdd == pytest.approx((smoothed_ramp(s + h, b)[1] - smoothed_ramp(s - h, b)[1])
                                    / (2 * h), rel=1e-6)


def test_piecewise_linear_sample():
    p0 = np.array([1.0, -1.0])
    times = np.array([1.0, 3.0])
    dv = np.array([[0.5, 0.0], [-0.5, 2.0]])       # velocity changes at the kinks
    out = piecewise_linear_sample(2.0, p0, times, dv, 0.0)
    np.testing.assert_allclose(out, [[1.5, -1.0], [0.5, 0.0], [0.0, 0.0]], atol=1e-15)
    out = piecewise_linear_sample(4.0, p0, times, dv, 0.0)
    np.testing.assert_allclose(out, [[2.0, 1.0], [0.0, 2.0], [0.0, 0.0]], atol=1e-15)
    out = piecewise_linear_sample(0.5, p0, times, dv, 0.2)
    np.testing.assert_allclose(out, [p0, [0, 0], [0, 0]], atol=1e-15)


def test_directional_difference():
    np.testing.assert_allclose(directional_difference(np.array([3.0, 1.0]),
                                                      np.array([1.0, 2.0]), 0.5),
                               [2.0, -1.0], atol=1e-15)


def test_esmo_pure_forms_on_a_batch_of_joint_vectors():
    """esmo_deriv / esmo_step / switching_term on arrays (m, n): each joint vector (row) as
    the law on that vector alone (norms per row, not over the whole array)."""
    from hydrobs.estimation import ESMOParams, ESMOState, esmo_deriv, esmo_step, switching_term
    rng = np.random.default_rng(3)
    st = ESMOState(*(rng.normal(size=(3, 2)) for _ in range(3)))
    y, a = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    w, eta, eps, dt = 15.0, 0.7, 0.01, 1e-3
    d = esmo_deriv(st, y, a, w, eta, eps)
    s = esmo_step(st, y, a, ESMOParams(omega=w, eta=eta, dt=dt, eps=eps))
    v = switching_term(y - st.x1_hat, eta, eps)
    assert v.shape == (3, 2)
    for r in range(3):
        np.testing.assert_allclose(v[r], switching_vector(y[r] - st.x1_hat[r], eta, eps),
                                   rtol=1e-15)
        row = esmo_rates(st.x1_hat[r], st.x2_hat[r], st.x3_hat[r], y[r], a[r], w, eta, eps)
        np.testing.assert_allclose(np.array([d.x1_hat[r], d.x2_hat[r], d.x3_hat[r]]), row,
                                   rtol=1e-15)
        row = esmo_update(st.x1_hat[r], st.x2_hat[r], st.x3_hat[r], y[r], a[r], w, eta, eps,
                          dt)
        np.testing.assert_allclose(np.array([s.x1_hat[r], s.x2_hat[r], s.x3_hat[r]]), row,
                                   rtol=1e-15)


def test_valve_command_hand():
    from hydrobs.control.backstepping_ftc import valve_command
    # num >= 0 selects the u >= 0 ports (f_1_pos), num < 0 the others; then saturation (3.46)
    assert valve_command(2.0, 4.0, 1.0, 10.0) == (0.5, 0.5, 2.0)
    assert valve_command(-2.0, 4.0, 1.0, 10.0) == (-2.0, -2.0, -2.0)
    assert valve_command(3.0, 1.0, 5.0, 10.0) == (3.0, 3.0, 3.0)        # f_1 = 1 exactly
    u_raw, u, f1u = valve_command(30.0, 2.0, 1.0, 10.0)                 # saturated
    assert (u_raw, u, f1u) == (15.0, 10.0, 20.0)
    # a zero port gain: u_raw = +-inf (IEEE), saturated; num = 0 with it: NaN passes through
    assert valve_command(2.0, 0.0, 1.0, 10.0) == (math.inf, 10.0, 0.0)
    assert valve_command(-2.0, 4.0, 0.0, 10.0) == (-math.inf, -10.0, -0.0)
    u_raw, u, _ = valve_command(0.0, 0.0, 1.0, 10.0)
    assert math.isnan(u_raw) and math.isnan(u)


def test_dormand_prince_stage_and_error_kernels_by_hand():
    """The Dormand-Prince kernels of hydrobs.sim.integrators on a hand-filled buffer:
    _rk_stage y = x + h sum a_m k_rm, _rk_error the RMS of h sum e_m k_rm scaled by
    atol + rtol max(|x|, |xn|), and Hairer's stiffness parts."""
    from hydrobs.sim.integrators import _rk_error, _rk_stage
    buf = np.zeros((10, 2))
    buf[0] = [1.0, -2.0]                       # x
    buf[1] = [0.5, 1.0]                        # k_1
    y, ok = _rk_stage(buf, 2, (2.0, -1.0), 0.1, (0.25, 0.5), (1, 2), 8)
    assert ok
    np.testing.assert_allclose(y, [1.0 + 0.1 * (0.125 + 1.0), -2.0 + 0.1 * (0.25 - 0.5)],
                               rtol=1e-15)
    np.testing.assert_array_equal(buf[2], [2.0, -1.0])
    np.testing.assert_array_equal(buf[8], y)
    _, ok = _rk_stage(buf, 2, (math.inf, 0.0), 0.1, (0.25, 0.5), (1, 2), 8)
    assert not ok
    buf[2] = [2.0, -1.0]
    buf[9] = [1.2, -2.1]                       # xn
    buf[8] = [1.1, -2.0]                       # y6
    err, num, den = _rk_error(buf, 3, (1.0, 3.0), 0.1, (0.5, -0.5), (2, 3), 9, 8, (1e-3, 2e-3),
                              0.01)
    sc = np.array([1e-3 + 0.01 * 1.2, 2e-3 + 0.01 * 2.1])
    r = 0.1 * (0.5 * np.array([2.0, -1.0]) - 0.5 * np.array([1.0, 3.0])) / sc
    assert err == pytest.approx(math.sqrt(np.mean(r * r)), rel=1e-14)
    assert num == pytest.approx((1.0 - 2.0) ** 2 + (3.0 + 1.0) ** 2, rel=1e-15)
    assert den == pytest.approx(0.1 ** 2 + 0.1 ** 2, rel=1e-12)


def test_inner_loop_law_is_eqs_4_12_to_4_15():
    """inner_loop_law against eqs. 4.12-4.15 written out with numpy: F_c_hat = J^-T M x4_hat,
    e_d'' from eq. 4.13, p_c = p_d + e_d, z1 = p - p_c, alpha1 = p_c' - k1 z1,
    z2 = J v_hat - alpha1, q_ddot_c = J^-1 (alpha1' - k2 z2 - J' v), and
    alpha2 = J_a^-1 (M (q_ddot_c - x4_hat) + nle)."""
    from hydrobs.control.admittance import inner_loop_law
    rng = np.random.default_rng(7)
    M = np.array([[2.0, 0.3], [0.3, 1.0]])
    J = np.array([[0.4, 0.1], [-0.2, 0.5]])
    Md, Cd, Kd = np.diag([2.0, 2.0]), np.diag([40.0, 40.0]), np.diag([100.0, 100.0])
    nle, p, Jdv, Ja, v, x4, ed, edd, pd, pdd, pddd = (rng.normal(size=2) for _ in range(11))
    Ja = np.abs(Ja) + 0.1
    k1, k2 = 5.0, 7.0
    out = inner_loop_law(M, nle, J, p, Jdv, Ja, v, x4, ed, edd, pd, pdd, pddd, Md, Cd, Kd,
                         k1, k2)
    F = np.linalg.solve(J.T, M @ x4)
    e_dd = np.linalg.solve(Md, F - Cd @ edd - Kd @ ed)
    pc, pcd, pcdd = pd + ed, pdd + edd, pddd + e_dd
    pdot = J @ v
    z1 = p - pc
    a1 = pcd - k1 * z1
    z2 = pdot - a1
    a1d = pcdd - k1 * (pdot - pcd)
    qddc = np.linalg.solve(J, a1d - k2 * z2 - Jdv)
    a2 = (M @ (qddc - x4) + nle) / Ja
    for row, ref in enumerate((a2, pdot, pc, pcd, pcdd, z1, z2, a1, F, e_dd)):
        np.testing.assert_allclose(out[row], ref, rtol=1e-12, atol=1e-14)


def test_esmo_laws_take_scalars_and_stacks_as_their_documented_vectors():
    """The ESMO's pure forms read a scalar as a vector of one and a stack (k, n) row by row
    (the array contract of ``estimation.esmo``)."""
    from hydrobs.estimation import ESMOParams, ESMOState, esmo_deriv, esmo_step, switching_term
    e = np.array([[0.3, -2e-4], [-0.7, 1e-5], [2e-5, 0.0]])     # 3 stacked 2-vectors
    stack = switching_term(e, 0.5, 1e-3)
    assert stack.shape == (3, 2)
    for r in range(3):
        assert np.array_equal(stack[r], switching_term(e[r], 0.5, 1e-3))
    assert switching_term(-0.3, 0.5) == switching_term(np.array([-0.3]), 0.5)[0] == -0.5
    st = ESMOState(0.1, -0.2, 0.05)
    vec = ESMOState(np.array([0.1]), np.array([-0.2]), np.array([0.05]))
    p = ESMOParams(omega=150.0, eta=0.5, dt=1e-3, eps=1e-3)
    for a, b in zip(esmo_step(st, 0.12, 1.5, p), esmo_step(vec, [0.12], [1.5], p)):
        assert np.array_equal(np.ravel(a), b)
    for a, b in zip(esmo_deriv(st, 0.12, 1.5, 150.0, 0.5),
                    esmo_deriv(vec, [0.12], [1.5], 150.0, 0.5)):
        assert np.array_equal(np.ravel(a), b)
