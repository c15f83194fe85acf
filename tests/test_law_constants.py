"""The laws' constants pinned against their sources, with one step of each law computed by hand
here (numbers from the formula, not from the code).

Levant's differentiator: A. Levant, "Higher-order sliding modes, differentiation and
output-feedback control", Int. J. Control 76(9/10), 2003, recursive form (eq. 6 there)::

    z_i' = v_i,  v_i = -lambda_{n-i} L^(1/(n-i+1)) |z_i - v_{i-1}|^((n-i)/(n-i+1))
                        sign(z_i - v_{i-1}) + z_{i+1},   v_{-1} = f
    z_n' = -lambda_0 L sign(z_n - v_{n-1})

with the gains recommended there for n <= 5: lambda_0..lambda_5 = 1.1, 1.5, 2, 3, 5, 8 (the
thesis, ch. 3 Remark 1, uses Levant's differentiator without giving its own values). The
Livne-Levant (2014) discretization adds the Taylor terms ``tau^j / j! z_{i+j}``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.estimation import (LEVANT_LAMBDAS, LevantDifferentiator, LevantParams,
                                levant_deriv, levant_step)

#: Levant (2003): lambda_0 .. lambda_5, typed from the paper
LEVANT_2003 = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)


def test_levant_table_is_levant_2003():
    assert tuple(LEVANT_LAMBDAS) == LEVANT_2003


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_levant_default_gains_at_every_order(order):
    p = LevantParams(L=1.0, dt=1e-3, order=order)
    assert p.lambdas == LEVANT_2003[: order + 1]
    assert LevantDifferentiator(L=1.0, dt=1e-3, order=order).params.lambdas == \
        LEVANT_2003[: order + 1]


def test_levant_order_6_needs_own_gains():
    with pytest.raises(ParameterError, match="orders <= 5"):
        LevantParams(L=1.0, dt=1e-3, order=6)
    lam = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0, 12.0)
    assert LevantParams(L=1.0, dt=1e-3, order=6, lambdas=lam).lambdas == lam


# ---- first order (Levant 1998): z0' = -1.5 sqrt(L) |z0 - f|^(1/2) sign + z1,
#      z1' = -1.1 L sign(z0 - f)
def test_levant_order1_hand_step():
    L, dt, f = 4.0, 0.01, 0.0
    z = (np.array([1.0]), np.array([0.5]))
    # v0 = -1.5 * 2 * 1 * 1 + 0.5 = -2.5 ; z1' = -1.1 * 4 * sign(1) = -4.4
    d = levant_deriv(z, f, L)
    assert d[0][0] == pytest.approx(-2.5, abs=1e-15)
    assert d[1][0] == pytest.approx(-4.4, abs=1e-15)
    for method in ("euler", "taylor"):          # identical for n = 1
        z1 = levant_step(z, f, None, LevantParams(L=L, dt=dt, order=len(z) - 1, method=method))
        assert z1[0][0] == pytest.approx(1.0 - 0.025, abs=1e-15)
        assert z1[1][0] == pytest.approx(0.5 - 0.044, abs=1e-15)
    # below f the signs turn: z0 = -1: v0 = +3 + 0.5, z1' = +4.4
    d = levant_deriv((np.array([-1.0]), np.array([0.5])), f, L)
    assert (d[0][0], d[1][0]) == pytest.approx((3.5, 4.4), abs=1e-15)


# ---- second order: lambda_2 = 2 on z0, lambda_1 = 1.5 on z1, lambda_0 = 1.1 on z2
def test_levant_order2_hand_step():
    L, dt, f = 8.0, 0.01, 0.0
    z = (np.array([8.0]), np.array([1.0]), np.array([0.5]))
    # v0 = -2 * 8^(1/3) * 8^(2/3) + 1 = -2 * 2 * 4 + 1 = -15
    # v1 = -1.5 * sqrt(8) * |1 - (-15)|^(1/2) + 0.5 = -1.5 * 2 sqrt(2) * 4 + 0.5
    # z2' = -1.1 * 8 * sign(0.5 - v1) = -8.8
    v0 = -15.0
    v1 = -12.0 * math.sqrt(2.0) + 0.5
    d = levant_deriv(z, f, L)
    assert d[0][0] == pytest.approx(v0, abs=1e-13)
    assert d[1][0] == pytest.approx(v1, abs=1e-13)
    assert d[2][0] == pytest.approx(-8.8, abs=1e-13)
    e = levant_step(z, f, None, LevantParams(L=L, dt=dt, order=len(z) - 1, method="euler"))
    np.testing.assert_allclose([x[0] for x in e], [8.0 + dt * v0, 1.0 + dt * v1, 0.5 - 8.8 * dt],
                               rtol=0, atol=1e-14)
    t = levant_step(z, f, None, LevantParams(L=L, dt=dt, order=len(z) - 1, method="taylor"))
    np.testing.assert_allclose([x[0] for x in t],
                               [8.0 + dt * v0 + dt * dt / 2 * 0.5, 1.0 + dt * v1,
                                0.5 - 8.8 * dt], rtol=0, atol=1e-14)


def _levant_2003(z, f, L, n):
    """The recursive form above, written out from the paper with the gains typed in."""
    lam = LEVANT_2003
    v = []
    prev = f
    for i in range(n):
        k = n - i
        s = z[i] - prev
        prev = -lam[k] * L ** (1.0 / (k + 1)) * abs(s) ** (k / (k + 1)) * math.copysign(
            1.0, s) * (s != 0) + z[i + 1]
        v.append(prev)
    v.append(-lam[0] * L * math.copysign(1.0, z[n] - prev) * (z[n] != prev))
    return v


@pytest.mark.parametrize("order", [3, 4, 5])
def test_levant_higher_order_hand_step(order):
    # L = 2^(n+1) and z_0 - f = 2^(n+1): the first stage is -lambda_n * 2 * 2^n exactly
    L, dt, f = 2.0 ** (order + 1), 1e-2, 0.25
    z0 = [f + 2.0 ** (order + 1)] + [0.3 * (-1) ** i for i in range(order)]
    v = _levant_2003(z0, f, L, order)
    assert v[0] == pytest.approx(-LEVANT_2003[order] * 2.0 ** (order + 1) + z0[1], rel=1e-14)
    z = tuple(np.array([x]) for x in z0)
    d = levant_deriv(z, f, L)
    np.testing.assert_allclose([x[0] for x in d], v, rtol=1e-13)
    e = levant_step(z, f, None, LevantParams(L=L, dt=dt, order=len(z) - 1, method="euler"))
    np.testing.assert_allclose([x[0] for x in e], [z0[i] + dt * v[i] for i in range(order + 1)],
                               rtol=1e-13)
    # Livne-Levant: z_i+ = z_i + dt v_i + sum_{j=2}^{n-i} dt^j / j! z_{i+j}
    ref = [z0[i] + dt * v[i] + sum(dt ** j / math.factorial(j) * z0[i + j]
                                  for j in range(2, order - i + 1))
           for i in range(order + 1)]
    t = levant_step(z, f, None, LevantParams(L=L, dt=dt, order=len(z) - 1, method="taylor"))
    np.testing.assert_allclose([x[0] for x in t], ref, rtol=1e-13)


def test_levant_stage_with_zero_error_passes_the_next_state():
    # z0 = f: sign(0) = 0, v0 = z1; then z1 - v0 = 0: v1 = z2; z2' = -1.1 L sign(z2 - v1) = 0
    z = (np.array([0.7]), np.array([0.2]), np.array([-0.1]))
    d = levant_deriv(z, 0.7, 3.0)
    assert [x[0] for x in d] == [0.2, -0.1, 0.0]


def test_levant_class_uses_per_channel_L():
    lev = LevantDifferentiator(L=(4.0, 16.0), dt=0.01, order=1)
    # reset returns the estimate: z_0 = f0, the derivatives 0 (or the ones given)
    np.testing.assert_array_equal(lev.reset([1.0, 1.0]).z, [[1.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(lev.reset([1.0, 1.0], derivatives=[[2.0, -3.0]]).z,
                                  [[1.0, 1.0], [2.0, -3.0]])
    lev.reset([1.0, 1.0])
    z = lev.update([0.0, 0.0]).z
    # v0 = -1.5 sqrt(L) * 1; z1' = -1.1 L
    np.testing.assert_allclose(z[0], [1 - 0.01 * 3.0, 1 - 0.01 * 6.0], atol=1e-15)
    np.testing.assert_allclose(z[1], [-0.01 * 4.4, -0.01 * 17.6], atol=1e-15)


# ---- linear observers: binomial gains (all poles at -omega) -------------------------------
def test_eso_and_matched_gains():
    from hydrobs.estimation.discretization import binomial_gains
    from hydrobs.estimation.eso import eso_gains
    w = 7.0
    np.testing.assert_array_equal(eso_gains(w), [3 * w, 3 * w * w, w ** 3])         # eq. 2.4
    np.testing.assert_array_equal(binomial_gains(2, w), [2 * w, w * w])              # eq. 3.22
    np.testing.assert_array_equal(binomial_gains(4, 2.0), [8.0, 24.0, 32.0, 16.0])


def test_matched_hand_step():
    from hydrobs.estimation import (MatchedDisturbanceParams, MatchedState,
                                    matched_disturbance_step)
    # x3' = b + x5 + 2w (y - x3), x5' = w^2 (y - x3); Euler
    w, dt = 10.0, 1e-3
    st = MatchedState(np.array([1.0]), np.array([2.0]))
    out = matched_disturbance_step(st, np.array([1.5]), np.array([3.0]),
                                   MatchedDisturbanceParams(omega=w, dt=dt))
    assert out.x3_hat[0] == pytest.approx(1.0 + dt * (3.0 + 2.0 + 20.0 * 0.5), abs=1e-15)
    assert out.x5_hat[0] == pytest.approx(2.0 + dt * 100.0 * 0.5, abs=1e-15)


def test_smo_hand_step_and_filter_default():
    from hydrobs.estimation import SMOParams, SMOState, smo_step
    w, eta, dt = 50.0, 2.0, 1e-3
    assert SMOParams(omega=w, eta=eta, dt=dt).tau_f == pytest.approx(1.0 / w, rel=1e-15)
    assert SMOParams(omega=w, eta=eta, dt=dt, tau_f=0.5).tau_f == 0.5
    st = SMOState(np.array([0.0, 0.0]), np.array([1.0, -1.0]), np.array([0.5, 0.0]))
    y = np.array([3.0, 4.0])                       # e = (3, 4), ||e|| = 5: v = eta e / 5
    v = np.array([1.2, 1.6])
    out = smo_step(st, y, np.array([0.1, 0.2]), SMOParams(omega=w, eta=eta, dt=dt, tau_f=0.02))
    np.testing.assert_allclose(out.s1, dt * (np.array([1.0, -1.0]) + v), atol=1e-15)
    np.testing.assert_allclose(out.s2, np.array([1.0, -1.0]) + dt * (np.array([0.1, 0.2])
                                                                     + w * v), atol=1e-15)
    g = 1.0 - math.exp(-dt / 0.02)
    np.testing.assert_allclose(out.d_hat, np.array([0.5, 0.0]) + g * (w * v
                                                                      - np.array([0.5, 0.0])),
                               atol=1e-14)


def test_esmo_hand_step():
    from types import SimpleNamespace

    from hydrobs.estimation import ESMOState, esmo_step
    w, eta, dt, eps = 20.0, 1.0, 1e-3, 1.0
    # eta/eps = 1 < omega/2 is refused by ESMOParams (the boundary layer is not Hurwitz); the
    # pure law reads the four fields of any record
    st = ESMOState(np.zeros(2), np.array([0.5, 0.0]), np.array([0.0, 1.0]))
    y = np.array([3.0, 4.0])               # ||e|| = 5, v = eta e / (5 + 1) = (0.5, 2/3)
    v = np.array([0.5, 2.0 / 3.0])
    a = np.array([1.0, -1.0])
    out = esmo_step(st, y, a, SimpleNamespace(omega=w, eta=eta, dt=dt, eps=eps))
    np.testing.assert_allclose(out.x1_hat, dt * (np.array([0.5, 0.0]) + v), atol=1e-15)
    np.testing.assert_allclose(out.x2_hat, np.array([0.5, 0.0])
                               + dt * (a + np.array([0.0, 1.0]) + 2 * w * v), atol=1e-14)
    np.testing.assert_allclose(out.x3_hat, np.array([0.0, 1.0]) + dt * w * w * v, atol=1e-14)


def test_momentum_observer_hand_step():
    from hydrobs.estimation import MomentumObserverParams, MomentumState, momentum_observer_step
    # r = K (p - p_hat); p_hat+ = p_hat + dt (u - beta + r), the known rate u - beta given
    st = MomentumState(np.array([1.0, 2.0]), np.zeros(2))
    u, beta = np.array([1.0, 1.0]), np.array([0.2, -0.4])
    out = momentum_observer_step(st, np.array([1.5, 1.0]), u - beta,
                                 MomentumObserverParams(K_O=(10.0, 4.0), dt=0.01))
    np.testing.assert_allclose(out.r, [5.0, -4.0], atol=1e-15)
    np.testing.assert_allclose(out.p_hat, [1.0 + 0.01 * (1.0 - 0.2 + 5.0),
                                           2.0 + 0.01 * (1.0 + 0.4 - 4.0)], atol=1e-15)


def test_admittance_thesis_constants():
    from hydrobs.control.admittance_filter import AdmittanceParams
    p = AdmittanceParams.thesis()                   # section 4.4
    np.testing.assert_array_equal(p.M_d, np.diag([2.0, 2.0]))
    np.testing.assert_array_equal(p.C_d, np.diag([40.0, 40.0]))
    np.testing.assert_array_equal(p.K_d, np.diag([100.0, 100.0]))


def test_matched_observer_class_reset_and_known_rate():
    from hydrobs.estimation import MatchedDisturbanceObserver, MatchedState
    w, dt = 10.0, 1e-3
    obs = MatchedDisturbanceObserver(omega=w, dt=dt, n=2)
    st = obs.reset([1.0, 2.0])                            # x5_hat defaults to 0
    np.testing.assert_array_equal(st.x3_hat, [1.0, 2.0])
    np.testing.assert_array_equal(st.x5_hat, [0.0, 0.0])
    st = obs.reset([1.0, 2.0], x5_0=[0.5, -0.5])
    np.testing.assert_array_equal(st.x5_hat, [0.5, -0.5])
    # one Euler step by hand with b_known given: x3+ = x3 + dt (b + x5 + 2w e), x5+ = ...
    out = obs.update([1.5, 2.0], [3.0, 0.0])             # u = b_known
    np.testing.assert_allclose(out.x3_hat, [1.0 + dt * (3.0 + 0.5 + 20.0 * 0.5),
                                            2.0 + dt * (-0.5)], atol=1e-15)
    np.testing.assert_allclose(out.x5_hat, [0.5 + dt * 100.0 * 0.5, -0.5], atol=1e-15)
    # the same step with the rate from known_rate(*u)
    obs2 = MatchedDisturbanceObserver(omega=w, dt=dt, n=2,
                                      known_rate=lambda a, b: np.array([a, b]))
    obs2.reset([1.0, 2.0], x5_0=[0.5, -0.5])
    out2 = obs2.update([1.5, 2.0], (3.0, 0.0))
    assert isinstance(out2, MatchedState)
    np.testing.assert_array_equal(out2.x3_hat, out.x3_hat)
    np.testing.assert_array_equal(out2.x5_hat, out.x5_hat)
    with pytest.raises(ParameterError, match="b_known"):
        obs.update([1.5, 2.0])


def test_momentum_observer_reset_starts_at_the_given_residual():
    """reset((q0, v0), d0=d0) chooses p_hat(0) = M v0 - M d0 / K_O: the residual of the first update
    at the same (q0, v0) is r0 = M(q0) d0, and without d0 it is 0."""
    import hydrobs
    from hydrobs.estimation import MomentumObserver
    robot = hydrobs.load_robot("hyq_leg")
    q0, v0, d0 = np.array([-0.5, 1.1]), np.array([0.2, -0.1]), np.array([0.3, -0.6])
    obs = MomentumObserver(robot, K_O=(50.0, 20.0), dt=1e-3)
    obs.reset((q0, v0), d0=d0)
    r0 = robot.M(q0) @ d0
    np.testing.assert_allclose(obs.current.tau_d_hat, r0, rtol=1e-14)
    np.testing.assert_allclose(obs.current.d_hat, d0, rtol=1e-14)
    e = obs.update((q0, v0), np.zeros(2))
    np.testing.assert_allclose(e.tau_d_hat, r0, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(e.d_hat, d0, rtol=1e-12, atol=1e-14)
    obs.reset((q0, v0))
    np.testing.assert_array_equal(obs.current.tau_d_hat, [0.0, 0.0])
    e = obs.update((q0, v0), np.zeros(2))
    np.testing.assert_allclose(e.tau_d_hat, [0.0, 0.0], atol=1e-14)


@pytest.mark.parametrize("r", [2, 3])
def test_chain_matrices_rk4_are_the_rk4_stages(r):
    """(Phi, g_a, g_y) of the "rk4" method: classical RK4 stages of x' = A x + B (a, y) with
    the inputs held, run here step by step (A = A_0 - l c^T, l the binomial gains, the known
    input entering state r-2, the measurement through l)."""
    from math import comb
    from hydrobs.estimation.discretization import chain_matrices
    w, dt = 300.0, 1e-3
    l = np.array([comb(r, i) * w ** i for i in range(1, r + 1)])
    A = np.diag(np.ones(r - 1), 1)
    A[:, 0] -= l
    b_a = np.zeros(r)
    b_a[r - 2] = 1.0

    def rk4(x, b):
        f = lambda x: A @ x + b                                          # noqa: E731
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    Phi, g_a, g_y = chain_matrices(r, w, dt, "rk4")
    for i in range(r):
        np.testing.assert_allclose(Phi[:, i], rk4(np.eye(r)[i], np.zeros(r)), rtol=1e-12,
                                   atol=1e-15)
    np.testing.assert_allclose(g_a, rk4(np.zeros(r), b_a), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(g_y, rk4(np.zeros(r), l), rtol=1e-12, atol=1e-18)
    # Euler and the exact ZOH for comparison: Phi = I + dt A, and expm(dt A)
    from scipy.linalg import expm
    Pe, ga_e, gy_e = chain_matrices(r, w, dt, "euler")
    np.testing.assert_allclose(Pe, np.eye(r) + dt * A, rtol=1e-15)
    np.testing.assert_allclose(ga_e, dt * b_a, rtol=1e-15)
    np.testing.assert_allclose(gy_e, dt * l, rtol=1e-15)
    Pz, _, _ = chain_matrices(r, w, dt, "zoh")
    np.testing.assert_allclose(Pz, expm(dt * A), rtol=1e-12, atol=1e-15)


def test_dormand_prince_tableau_order_conditions():
    """The DOPRI5 tableau (Hairer, Norsett & Wanner, Table II.5.2): rows of A sum to c, the
    5th-order weights meet the order conditions up to 5 (quadrature ones), the error weights
    e = b - b_hat sum to 0 and the embedded weights b_hat meet order 4."""
    from fractions import Fraction as Fr
    from hydrobs.sim import integrators as I
    c = [0.0] + list(I._C) + [1.0, 1.0]                 # c_1 = 0, ..., c_6 = c_7 = 1
    A = [()] + list(I._A)
    for s in range(1, 6):
        assert sum(A[s]) == pytest.approx(c[s], abs=1e-14)
    b = dict(zip((0, 2, 3, 4, 5), I._B))                # stages 1, 3, 4, 5, 6 (0-based)
    for q in range(5):                                   # sum b_i c_i^q = 1 / (q + 1)
        assert sum(bi * c[i] ** q for i, bi in b.items()) == pytest.approx(1 / (q + 1),
                                                                            abs=1e-14)
    e = dict(zip((0, 2, 3, 4, 5, 6), I._E))
    assert sum(e.values()) == pytest.approx(0.0, abs=1e-15)
    bh = {i: b.get(i, 0.0) - e.get(i, 0.0) for i in (0, 2, 3, 4, 5, 6)}
    for q in range(4):
        assert sum(bi * c[i] ** q for i, bi in bh.items()) == pytest.approx(1 / (q + 1),
                                                                             abs=1e-14)
    assert I._B[0] == float(Fr(35, 384)) and I._E[-1] == float(Fr(-1, 40))
