"""The estimation laws of the chapter-3 tick as jitable functions: one hand-computed step of
each (Levant of order 2 with Levant's 2003 gains, the Euler ESO (3.19), the Euler matched
observer (3.22), the identification rate (3.25), the latched detector (3.33)), and the
compiled form of each law equal to the Python form bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs._jit import jit_enabled, kernel
from hydrobs.estimation.discretization import (chain_matrices, chain_observer_rates,
                                               chain_observer_step, chain_observer_update)
from hydrobs.estimation.eso import ESOParams, ESOState, eso_deriv, eso_step
from hydrobs.estimation.fault_detection import detector_update, switching_term
from hydrobs.estimation.leakage_identification import (identification_rate,
                                                       leakage_identification_rate)
from hydrobs.estimation.levant import (LEVANT_LAMBDAS, LevantParams, levant_step,
                                      levant_update)
from hydrobs.estimation.matched_disturbance import (MatchedDisturbanceParams, MatchedState,
                                                   matched_disturbance_step)


# ---- kernels that call the laws with floats (one channel), as the compiled tick does
@kernel(cache=False)
def _levant_kernel(z, f, L, dt, lambdas, taylor):
    dz = np.empty(z.shape[0])
    levant_update(z, f, L, dt, lambdas, taylor, dz)


@kernel(cache=False)
def _chain_kernel(x, y, a, Phi, g_a, g_y, gains, out, rates):
    chain_observer_update(x, y, a, Phi, g_a, g_y, out)
    chain_observer_rates(x, y, a, gains, rates)


@kernel(cache=False)
def _detector_kernel(t, x5, rho, t_arm, latch, s, t_detect):
    return detector_update(t, x5, rho, t_arm, latch, s, t_detect)


@kernel(cache=False)
def _identification_kernel(C_hat, z, f_1_u, f_2, f_3, Gamma):
    return identification_rate(C_hat, z, f_1_u, f_2, f_3, Gamma)


def test_levant_gains_are_levants_2003():
    """lambda_0..lambda_5 = 1.1, 1.5, 2, 3, 5, 8 (Levant 2003, sufficient for n <= 5); the
    differentiator of order n uses lambda_0..lambda_n (n = 1: 1.1, 1.5; n = 2: 1.1, 1.5, 2)."""
    assert LEVANT_LAMBDAS == (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)
    table = {1: (1.1, 1.5), 2: (1.1, 1.5, 2.0), 3: (1.1, 1.5, 2.0, 3.0),
             4: (1.1, 1.5, 2.0, 3.0, 5.0), 5: (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)}
    for order, lam in table.items():
        assert LevantParams(L=1.0, dt=1e-3, order=order).lambdas == lam


def test_second_order_levant_step_by_hand():
    """n = 2, L = 8 (L^(1/3) = 2), z = (0.625, 3, 0.5), f = 0.5, Livne-Levant discretization:
    s_0 = 0.125, v_0 = -2 * 2 * 0.125^(2/3) + 3 = 2; s_1 = 3 - 2 = 1,
    v_1 = -1.5 sqrt(8) + 0.5; z_2' = -1.1 * 8 sign(0.5 - v_1) = -8.8;
    z_0+ = z_0 + dt v_0 + dt^2/2 z_2, z_1+ = z_1 + dt v_1, z_2+ = z_2 + dt z_2'."""
    dt, L = 1e-3, 8.0
    z = (np.array([0.625]), np.array([3.0]), np.array([0.5]))
    v1 = -1.5 * math.sqrt(8.0) + 0.5
    want = (0.625 + dt * 2.0 + dt * dt / 2 * 0.5, 3.0 + dt * v1, 0.5 - dt * 8.8)
    got = levant_step(z, np.array([0.5]), None, LevantParams(L=L, dt=dt, order=2))
    np.testing.assert_allclose(np.ravel(got), want, rtol=1e-14)
    euler = levant_step(z, np.array([0.5]), None,
                        LevantParams(L=L, dt=dt, order=2, method="euler"))
    assert euler[0][0] == pytest.approx(0.625 + dt * 2.0, rel=1e-14)
    # the compiled law on one channel (floats) gives the array law's values bit for bit
    zc = np.array([0.625, 3.0, 0.5])
    _levant_kernel(zc, 0.5, L, dt, np.array(LEVANT_LAMBDAS), True)
    np.testing.assert_array_equal(zc, np.ravel(got))


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
def test_levant_compiled_equals_python(order):
    rng = np.random.default_rng(order)
    lam = np.array(LEVANT_LAMBDAS)
    for _ in range(50):
        z = rng.normal(size=order + 1) * 10.0 ** rng.uniform(-3, 3, order + 1)
        f, L, dt = rng.normal(), 10.0 ** rng.uniform(0, 7), 10.0 ** rng.uniform(-5, -2)
        for taylor in (True, False):
            zc, zp = z.copy(), z.copy()
            _levant_kernel(zc, f, L, dt, lam, taylor)
            _levant_kernel.py_func(zp, f, L, dt, lam, taylor)
            np.testing.assert_array_equal(zc, zp)


def test_eso_euler_step_by_hand():
    """(3.19) with explicit Euler: q_hat+ = q_hat + dt (v_hat + 3 w e),
    v_hat+ = v_hat + dt (a + x4_hat + 3 w^2 e), x4_hat+ = x4_hat + dt w^3 e, e = q - q_hat."""
    w, dt = 150.0, 1e-4
    st = ESOState(np.array([0.3, -1.0]), np.array([0.2, 4.0]), np.array([-3.0, 7.0]))
    q, a = np.array([0.31, -1.02]), np.array([1.5, -2.5])
    e = q - st.x1_hat
    want = (st.x1_hat + dt * (st.x2_hat + 3 * w * e),
            st.x2_hat + dt * (a + st.x3_hat + 3 * w * w * e),
            st.x3_hat + dt * w ** 3 * e)
    got = eso_step(st, q, a, ESOParams(omega=w, dt=dt))
    for g, h in zip(got, want):
        np.testing.assert_allclose(g, h, rtol=1e-13)
    # the rates: the third one is the x4_hat_dot the controller uses
    np.testing.assert_allclose(eso_deriv(st, q, a, w).x3_hat, w ** 3 * e, rtol=1e-15)


def test_matched_observer_euler_step_by_hand():
    """(3.22) with explicit Euler: x3_hat+ = x3_hat + dt (b + x5_hat + 2 w e),
    x5_hat+ = x5_hat + dt w^2 e, e = x_3 - x3_hat."""
    w, dt = 100.0, 1e-4
    st = MatchedState(np.array([150.0, -80.0]), np.array([2e3, -1e3]))
    x3, b = np.array([151.0, -79.5]), np.array([4e4, -2e4])
    e = x3 - st.x3_hat
    got = matched_disturbance_step(st, x3, b, MatchedDisturbanceParams(omega=w, dt=dt))
    np.testing.assert_allclose(got.x3_hat, st.x3_hat + dt * (b + st.x5_hat + 2 * w * e),
                               rtol=1e-13)
    np.testing.assert_allclose(got.x5_hat, st.x5_hat + dt * w * w * e, rtol=1e-13)


@pytest.mark.parametrize("r", [2, 3])
def test_chain_observer_compiled_equals_python(r):
    rng = np.random.default_rng(r)
    Phi, g_a, g_y = (np.array(m) for m in chain_matrices(r, 150.0, 1e-4))
    gains = np.array([math.comb(r, i) * 150.0 ** i for i in range(1, r + 1)])
    for _ in range(50):
        x = rng.normal(size=r) * 100.0
        y, a = rng.normal(), rng.normal() * 1e3
        outs = []
        for f in (_chain_kernel, _chain_kernel.py_func):
            out, rates = np.empty(r), np.empty(r)
            f(x, y, a, Phi, g_a, g_y, gains, out, rates)
            outs.append((out, rates))
        np.testing.assert_array_equal(outs[0][0], outs[1][0])
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        # and the array API (one channel per entry) gives the same numbers
        arr = chain_observer_step(tuple(np.array([v]) for v in x), np.array([y]),
                                  np.array([a]), 150.0, 1e-4)
        np.testing.assert_array_equal(np.ravel(arr), outs[0][0])


def test_identification_rate_by_hand_and_sign():
    """(3.25): dC_hat/dt = -Gamma f_3 (z - (f_1 u - f_2 - f_3 C_hat)). With C_hat below the
    truth (z - z_hat = -f_3 (C_t - C_hat)) the rate is positive for either sign of f_3."""
    Gamma, f1u, f2, C_t = 1e-28, 2e5, 3e4, 1.5e-9
    for f3 in (1.2e14, -0.8e14):
        z = f1u - f2 - f3 * C_t                  # the true rate (3.23), f = 0
        rate = identification_rate(0.0, z, f1u, f2, f3, Gamma)
        assert rate == pytest.approx(Gamma * f3 * f3 * C_t, rel=1e-12)
        assert rate > 0.0
        assert rate == _identification_kernel(0.0, z, f1u, f2, f3, Gamma)
        assert rate == leakage_identification_rate([0.0], [z], [f1u], [f2], [f3], Gamma)[0]
        # above the truth it pulls back down
        assert identification_rate(2 * C_t, z, f1u, f2, f3, Gamma) < 0.0


def test_detector_law_latch_arming_and_detection_time():
    nan = math.nan
    for f in (detector_update, _detector_kernel):
        # not armed: nothing changes, whatever the estimate
        s, td = f(0.5, 1e9, 10.0, 1.0, True, 0.0, nan)
        assert s == 0.0 and math.isnan(td)
        # armed, |x5_hat| >= rho: set, with the detection time (>= includes the threshold)
        s, td = f(1.2, -10.0, 10.0, 1.0, True, 0.0, nan)
        assert (s, td) == (1.0, 1.2)
        # latched: stays 1 below the threshold, the first detection time is kept
        s, td = f(1.3, 0.0, 10.0, 1.0, True, s, td)
        assert (s, td) == (1.0, 1.2)
        # without the latch it follows (3.33); the first detection time is still kept
        s2, td2 = f(1.3, 0.0, 10.0, 1.0, False, 1.0, 1.2)
        assert (s2, td2) == (0.0, 1.2)
        s3, td3 = f(1.4, 20.0, 10.0, 1.0, False, s2, td2)
        assert (s3, td3) == (1.0, 1.2)
        # below the threshold from the start: no detection
        s, td = f(2.0, 9.999, 10.0, 1.0, True, 0.0, nan)
        assert s == 0.0 and math.isnan(td)
    np.testing.assert_array_equal(switching_term(np.array([9.99, -10.0, 10.0]), 10.0),
                                  [0.0, 1.0, 1.0])


@pytest.mark.skipif(not jit_enabled(), reason="numba not available or HYDROBS_JIT=0")
def test_kernels_are_compiled():
    assert hasattr(_levant_kernel, "overloads") and _levant_kernel.py_func is not _levant_kernel
