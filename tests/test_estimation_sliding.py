"""ESMO (eq. 2.12-2.13, 4.9) and SMO (eq. 2.24-2.25) on a double integrator: finite-time
reaching, sliding, chattering with and without eps, bandwidth scaling (eq. 2.23), the SMO's
velocity bias and its equivalent-injection disturbance estimate, stability checks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hydrobs.errors import ParameterError
from hydrobs.estimation import (ESMOParams, ESMOState, SMOParams, SMOState, esmo_step, smo_step,
                                switching_term)


def run_esmo(omega, eta, eps, dt, n, truth, st0, n_ch=1):
    """Double integrator x'' = d(t), u = 0, truth(t) -> (x1, x2, d) arrays (n_ch,)."""
    st = st0
    zero = np.zeros(n_ch)
    out = np.empty((n, 3, n_ch))
    X = np.empty((n, 3, n_ch))
    params = ESMOParams(omega=omega, eta=eta, dt=dt, eps=eps)
    for k in range(n):
        X[k] = truth(k * dt)
        out[k] = st
        st = esmo_step(st, X[k, 0], zero, params)
    return X, out


def sinus(a, W):
    return lambda t: np.array([[a / W * t - a / W ** 2 * np.sin(W * t)],
                               [a / W * (1 - np.cos(W * t))], [a * np.sin(W * t)]])


def ramp(h):
    return lambda t: np.array([[h * t ** 3 / 6], [h * t * t / 2], [h * t]])


def test_switching_term():
    e = np.array([3.0, 4.0])
    np.testing.assert_allclose(switching_term(e, 2.0), [1.2, 1.6])
    np.testing.assert_allclose(switching_term(e, 2.0, 5.0), [0.6, 0.8])
    np.testing.assert_array_equal(switching_term(np.zeros(2), 2.0), [0.0, 0.0])
    np.testing.assert_array_equal(switching_term(np.zeros(2), 2.0, 0.1), [0.0, 0.0])
    batch = switching_term(np.array([[3.0, 4.0], [0.0, 0.0]]), 1.0)
    np.testing.assert_allclose(batch, [[0.6, 0.8], [0.0, 0.0]])


def test_esmo_deriv_is_eq_2_12():
    """esmo_deriv / esmo_step (the jitable esmo_rates / esmo_update on every joint vector)
    against eq. 2.12 with the switching of eq. 2.13 / 4.9 written out here; a batch of joint
    vectors is the same law row by row."""
    from hydrobs.estimation import esmo_deriv
    rng = np.random.default_rng(3)
    omega, eta, dt = 30.0, 2.0, 2.5e-4
    for eps in (0.0, 1e-3):
        p = SimpleNamespace(omega=omega, eta=eta, dt=dt, eps=eps)     # the law, unchecked
        for _ in range(10):
            x1, x2, x3, y, a = (rng.normal(0, s, 3) for s in (1.0, 0.5, 20.0, 1.0, 30.0))
            e = y - x1
            v = eta * e / (np.sqrt(np.sum(e * e)) + eps)
            ref = (x2 + v, a + x3 + 2.0 * omega * v, omega ** 2 * v)
            st = ESMOState(x1, x2, x3)
            for got, want in zip(esmo_deriv(st, y, a, omega, eta, eps), ref):
                np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-12)
            for got, x, want in zip(esmo_step(st, y, a, p), st, ref):
                np.testing.assert_allclose(got, x + dt * want, rtol=1e-14, atol=1e-12)
        # on the surface (e = 0) with eps = 0 the switching is 0, not NaN
        z = np.zeros(3)
        d = esmo_deriv(ESMOState(z, z + 1.0, z), z, z, omega, eta, eps)
        assert np.array_equal(d.x1_hat, z + 1.0) and np.array_equal(d.x3_hat, z)
    X = [rng.normal(0, 1, (4, 3)) for _ in range(5)]
    batch = esmo_step(ESMOState(*X[:3]), X[3], X[4], p)
    for i in range(4):
        row = esmo_step(ESMOState(X[0][i], X[1][i], X[2][i]), X[3][i], X[4][i], p)
        for b, r in zip(batch, row):
            assert np.array_equal(b[i], r)


def test_esmo_reaches_surface_in_finite_time():
    """x2_tilde(0) = x3_tilde(0) = 0, d = 0, two channels: before the surface is reached
    v = eta e/|e| is constant in direction, so by eq. 2.14 x3_tilde = -omega^2 eta t,
    x2_tilde = -2 omega eta t - omega^2 eta t^2 / 2 and
    ||x1_tilde||(t) = e0 - eta t - omega eta t^2 - omega^2 eta t^3 / 6: the surface is reached at
    the finite root t_r of that cubic (not asymptotically), then ||x1_tilde|| stays inside the
    discrete boundary layer ~ eta dt as long as ||x2_tilde|| < eta."""
    omega, eta, dt = 40.0, 1.0, 1e-5
    direction = np.array([0.6, -0.8])
    for e0, keeps_sliding in ((0.004, True), (0.01, True), (0.04, False)):
        st = ESMOState(-e0 * direction, np.zeros(2), np.zeros(2))
        roots = np.roots([-omega ** 2 * eta / 6, -omega * eta, -eta, e0])
        t_r = min(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0)
        n = int(3 * t_r / dt)
        X, S = run_esmo(omega, eta, 0.0, dt, n, lambda t: np.zeros((3, 2)), st, n_ch=2)
        e1 = np.linalg.norm(X[:, 0] - S[:, 0], axis=1)
        k_r = int(np.argmax(e1 <= 2 * eta * dt))
        assert e1[k_r] <= 2 * eta * dt
        assert abs(k_r * dt - t_r) <= 3 * dt, (k_r * dt, t_r)
        # stays on the surface: per sample x1_tilde moves by dt (x2_tilde - v), so the discrete
        # boundary layer is (eta + sup ||x2_tilde||) dt
        x2t = np.linalg.norm(X[:, 1] - S[:, 1], axis=1)
        band = 2 * (eta + x2t.max()) * dt        # boundary layer O((eta + ||x2_tilde||) dt)
        # the sliding condition ||x2_tilde|| <= eta - eta_0 (eq. 2.15-2.16) decides whether the
        # surface is kept: from e0 = 0.04 the reaching builds up ||x2_tilde|| ~ 2 > eta and the
        # estimate leaves the surface again (the thesis's "initial conditions need care")
        assert (x2t[k_r:].max() < eta) == keeps_sliding
        assert np.all(e1[k_r:] <= band) == keeps_sliding
        t = np.arange(k_r) * dt
        np.testing.assert_allclose(e1[:k_r], e0 - eta * t - omega * eta * t ** 2
                                   - omega ** 2 * eta * t ** 3 / 6, atol=5 * eta * dt)


def _sign_changes_per_s(x, dt):
    dx = np.diff(x)
    dx = dx[np.abs(dx) > 1e-12]
    return np.count_nonzero(np.diff(np.sign(dx))) / (len(x) * dt)


def test_eps_removes_chattering():
    """Chattering measure: sign changes per second of the sample-to-sample increment of d_hat
    and its total variation relative to that of the true d (a 1 Hz sinusoid: 2 changes/s).
    eta/eps = 100 1/s > omega/2, inside the Euler stability limit."""
    omega, eta, dt, T = 50.0, 2.0, 1e-3, 4.0
    truth = sinus(5.0, 2 * np.pi)
    res = {}
    for eps in (0.0, 0.02):
        st = ESMOState(np.zeros(1), np.zeros(1), np.zeros(1))
        X, S = run_esmo(omega, eta, eps, dt, int(T / dt), truth, st)
        m = slice(int(1.0 / dt), None)
        d_hat = S[m, 2, 0]
        tv = np.sum(np.abs(np.diff(d_hat))) / np.sum(np.abs(np.diff(X[m, 2, 0])))
        res[eps] = (_sign_changes_per_s(d_hat, dt), tv, np.abs(X[m, 2, 0] - d_hat).max())
    chat, smooth = res[0.0], res[0.02]
    assert chat[0] > 100.0 and chat[1] > 5.0, chat
    assert smooth[0] <= 4.0 and smooth[1] < 1.1, smooth
    # and the smoothed estimate is as accurate as its linearization predicts: the frequency
    # response of the error dynamics with gains (k, 2wk, w^2 k), k = eta/eps, input d' = a W cos
    k = eta / 0.02
    A = np.array([[-k, 1.0, 0.0], [-2 * omega * k, 0.0, 1.0], [-omega ** 2 * k, 0.0, 0.0]])
    W = 2 * np.pi
    amp = abs(np.linalg.solve(1j * W * np.eye(3) - A, np.array([0, 0, 1.0]))[2]) * 5.0 * W
    assert smooth[2] == pytest.approx(amp, rel=0.05)


@pytest.mark.parametrize("eps", [0.0, 1e-4])
def test_esmo_bandwidth_scaling_eq_2_23(eps):
    """Constant rate h: on the surface (2.17) x2_tilde -> h/w^2, x3_tilde -> 2h/w (window
    means, which average the chattering of eps = 0): exponents -2 and -1, steeper than the
    bound's -3/2 and -1/2 of eq. 2.23. eta = 0.05 exceeds every velocity error of the run (zero
    initial errors) and keeps the discrete chattering small against h/w^2."""
    h, eta = 5.0, 0.05
    omegas = np.array([20.0, 40.0, 80.0, 160.0])
    e2, e3 = [], []
    for w in omegas:
        dt = 0.002 / w
        n = int(25.0 / w / dt)
        st = ESMOState(np.zeros(1), np.zeros(1), np.zeros(1))
        X, S = run_esmo(w, eta, eps, dt, n, ramp(h), st)
        m = slice(int(20.0 / w / dt), None)
        E = (X - S)[m, :, 0]
        e2.append(E[:, 1].mean())
        e3.append(E[:, 2].mean())
    e2, e3 = np.array(e2), np.array(e3)
    np.testing.assert_allclose(e2, h / omegas ** 2, rtol=0.03)
    np.testing.assert_allclose(e3, 2 * h / omegas, rtol=0.03)
    p2 = np.polyfit(np.log(omegas), np.log(e2), 1)[0]
    p3 = np.polyfit(np.log(omegas), np.log(e3), 1)[0]
    assert abs(p2 + 2) < 0.03 and abs(p3 + 1) < 0.03


def test_esmo_stability_check():
    dt = 1e-3
    ESMOParams(omega=1900.0, eta=1.0, dt=dt)
    with pytest.raises(ParameterError, match=r"largest stable bandwidth.*2000"):
        ESMOParams(omega=2100.0, eta=1.0, dt=dt)
    # eps > 0: linearization gains (k, 2wk, w^2 k), k = eta/eps, Hurwitz iff w < 2k
    ESMOParams(omega=19.0, eta=1.0, eps=0.1, dt=dt)
    with pytest.raises(ParameterError, match=r"continuous-time error dynamics are unstable"):
        ESMOParams(omega=21.0, eta=1.0, eps=0.1, dt=dt)
    # thesis ch4 gains (omega_1 = 20, eta = 1, eps = 0.001) are fine at 1 kHz
    ESMOParams(omega=20.0, eta=1.0, eps=0.001, dt=dt)


def run_smo(omega, eta, dt, n, truth, tau_f=None):
    tau_f = 1.0 / omega if tau_f is None else tau_f
    st = SMOState(np.zeros(1), np.zeros(1), np.zeros(1))
    X = np.empty((n, 3))
    S = np.empty((n, 3))
    params = SMOParams(omega=omega, eta=eta, dt=dt, tau_f=tau_f)
    for k in range(n):
        X[k] = truth(k * dt)[:, 0]
        S[k] = st.s1[0], st.s2[0], st.d_hat[0]
        st = smo_step(st, X[k, :1], np.zeros(1), params)
    return X, S


def test_smo_velocity_bias_and_disturbance_estimate():
    """Constant d: on the surface (2.29) s2_tilde -> d/omega (the SMO has no disturbance state,
    its velocity is biased), and the filtered equivalent injection omega v -> d."""
    d, eta, dt = 4.0, 1.0, 1e-4
    omegas = np.array([25.0, 50.0, 100.0, 200.0])
    bias = []
    for w in omegas:
        n = int(20.0 / w / dt) + 2000
        X, S = run_smo(w, eta, dt, n, lambda t: np.array([[d * t * t / 2], [d * t], [d]]))
        m = slice(n - 2000, None)
        bias.append((X[m, 1] - S[m, 1]).mean())
        assert abs((X[m, 2] - S[m, 2]).mean()) < 0.01 * d
    bias = np.array(bias)
    np.testing.assert_allclose(bias, d / omegas, rtol=0.02)
    assert abs(np.polyfit(np.log(omegas), np.log(bias), 1)[0] + 1.0) < 0.02


def test_smo_disturbance_filter_time_constant():
    """tau_f shapes the response: after a step of d, the estimate responds like a double pole at
    -omega with the default tau_f = 1/omega, and like poles at -omega and -1/tau_f otherwise
    (the ripple of the filtered switching, omega eta dt / tau_f, added to the tolerance)."""
    d, eta, w, dt = 2.0, 1.0, 100.0, 1e-5
    n = int(0.1 / dt)
    truth = lambda t: np.array([[d * t * t / 2], [d * t], [d]])  # noqa: E731
    X, S = run_smo(w, eta, dt, n, truth)
    t = np.arange(n) * dt
    ripple = w * eta * dt / (1.0 / w)         # filter step of the +-eta switching: w^2 eta dt
    np.testing.assert_allclose(S[:, 2], d * (1 - (1 + w * t) * np.exp(-w * t)),
                               atol=0.01 * d + ripple)
    # a slower filter: poles at -omega (velocity error, eq. 2.29) and -1/tau_f (filter)
    tau_f = 0.02
    p1, p2 = w, 1.0 / tau_f
    X, S = run_smo(w, eta, dt, n, truth, tau_f=tau_f)
    ripple = w * eta * dt / tau_f
    np.testing.assert_allclose(
        S[:, 2], d * (1 - (p1 * np.exp(-p2 * t) - p2 * np.exp(-p1 * t)) / (p1 - p2)),
        atol=0.01 * d + ripple)


@pytest.mark.parametrize("kw", [dict(omega=0.0, eta=1.0, dt=1e-3), dict(omega=10.0, eta=0.0,
                                dt=1e-3), dict(omega=10.0, eta=-1.0, dt=1e-3),
                                dict(omega=10.0, eta=1.0, dt=1e-3, eps=-0.1),
                                dict(omega=10.0, eta=1.0, dt=0.0),
                                dict(omega=10.0, eta=1.0, dt=1e-3, method="rk4")])
def test_esmo_bad_parameters(kw):
    with pytest.raises(ParameterError):
        ESMOParams(**kw)


@pytest.mark.parametrize("kw", [dict(omega=0.0, eta=1.0, dt=1e-3), dict(omega=10.0, eta=0.0,
                                dt=1e-3), dict(omega=10.0, eta=1.0, dt=1e-3, tau_f=0.0),
                                dict(omega=10.0, eta=1.0, dt=1e-3, tau_f=-1.0),
                                dict(omega=3000.0, eta=1.0, dt=1e-3),
                                dict(omega=10.0, eta=1.0, dt=1e-3, method="zoh")])
def test_smo_bad_parameters(kw):
    with pytest.raises(ParameterError):
        SMOParams(**kw)
