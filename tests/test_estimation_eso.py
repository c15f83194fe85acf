"""ESO (eq. 2.4) on a linear double integrator: analytic error dynamics, settling, the
bandwidth scaling of eq. 2.11, discretization and stability checks, and bad input."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov

from hydrobs.errors import NonFiniteError, ParameterError, ShapeError
from hydrobs.estimation import ESOParams, ESOState, eso_max_stable_omega, eso_step
from hydrobs.estimation.discretization import transition_matrix
from hydrobs.estimation.eso import eso_deriv, eso_error_matrix


def run_observer(omega, dt, n_steps, truth, state0=None, method="euler"):
    """Observer stepped at dt on the double integrator x1' = x2, x2' = d(t) (u = 0) whose
    trajectory is given in closed form by ``truth(t) -> (x1, x2, d)``. Returns t, true
    (x1, x2, d) and observer states at the sample times."""
    T = np.arange(n_steps) * dt
    X = np.array([truth(t) for t in T])
    x10, x20, _ = X[0]
    st = state0 or ESOState(np.array([x10]), np.array([x20]), np.zeros(1))
    S = np.empty_like(X)
    zero = np.zeros(1)
    params = ESOParams(omega=omega, dt=dt, method=method)
    for k in range(n_steps):
        S[k] = st.x1_hat[0], st.x2_hat[0], st.x3_hat[0]
        st = eso_step(st, X[k, :1], zero, params)
    return T, X, S


def constant(d):
    return lambda t: (d * t * t / 2, d * t, d)


def ramp(h):
    return lambda t: (h * t ** 3 / 6, h * t * t / 2, h * t)


def sinusoid(a, W):
    return lambda t: (a / W * t - a / W ** 2 * np.sin(W * t), a / W * (1 - np.cos(W * t)),
                      a * np.sin(W * t))


def test_euler_error_recursion_is_exact():
    """Discrete identity: with constant d and u on the double integrator, the Euler ESO error
    obeys e_{k+1} = (I + dt A) e_k + [dt^2 (u + d) / 2, 0, 0]."""
    omega, dt, d, u = 80.0, 1e-3, 1.7, -0.4
    Phi = transition_matrix(eso_error_matrix(omega), dt, "euler")
    st = ESOState(np.array([0.01]), np.array([-0.3]), np.array([0.2]))
    x = np.array([0.0, 0.5])
    e = np.array([x[0] - 0.01, x[1] + 0.3, d - 0.2])
    params = ESOParams(omega=omega, dt=dt)
    for _ in range(300):
        st = eso_step(st, x[:1], np.array([u]), params)
        x = np.array([x[0] + dt * x[1] + dt * dt / 2 * (u + d), x[1] + dt * (u + d)])
        e = Phi @ e + np.array([dt * dt / 2 * (u + d), 0.0, 0.0])
        got = np.array([x[0] - st.x1_hat[0], x[1] - st.x2_hat[0], d - st.x3_hat[0]])
        np.testing.assert_allclose(got, e, rtol=0, atol=1e-11)


@pytest.mark.parametrize("method, order", [("euler", 1), ("rk4", 1), ("zoh", 1)])
def test_matches_continuous_error_dynamics(method, order):
    """The sampled ESO converges to the continuous error dynamics e(t) = expm(A t) e(0) of
    eq. 2.5 (constant d, h = 0) at the rate of the sample-and-hold (first order in dt)."""
    omega, d = 50.0, 3.0
    e0 = np.array([0.02, -0.5, d])
    t_end = 10.0 / omega
    A = eso_error_matrix(omega)
    errs = []
    for dt in (1e-4, 5e-5):
        n = int(round(t_end / dt))
        st = ESOState(np.array([-0.02]), np.array([0.5]), np.zeros(1))
        T, X, S = run_observer(omega, dt, n, constant(d), state0=st, method=method)
        E = X - S
        step = expm(A * dt)              # exact continuous flow over one period
        ref = np.empty((n, 3))
        ref[0] = e0
        for k in range(1, n):
            ref[k] = step @ ref[k - 1]
        errs.append(np.max(np.abs(E - ref), axis=0) / np.abs(e0))
    errs = np.array(errs)
    assert np.all(errs[1] < 2e-2), errs
    ratio = errs[0] / errs[1]
    assert np.all((ratio > 1.7) & (ratio < 2.3)), ratio


def test_step_settles_within_0p1_percent_by_12_over_omega():
    """Disturbance step d: x3_tilde(t) = d (1 + wt + (wt)^2/2) exp(-wt): 0.1 % reached at
    wt = 11.23, so the estimate is within 0.1 % at 12/w and not yet at 10/w."""
    omega, d, dt = 150.0, 2.0, 1e-5
    n = int(round(13.0 / omega / dt))
    T, X, S = run_observer(omega, dt, n, constant(d))
    rel = np.abs(d - S[:, 2]) / d
    wt = omega * T
    analytic = (1 + wt + wt ** 2 / 2) * np.exp(-wt)
    np.testing.assert_allclose(rel, analytic, atol=2e-3)
    assert rel[np.searchsorted(wt, 12.0)] < 1e-3
    assert rel[np.searchsorted(wt, 10.0)] > 1e-3
    assert np.all(rel[wt >= 12.0] < 1e-3)


def _steady_errors(omega, truth, t_settle, t_window, dt):
    n = int(round((t_settle + t_window) / dt))
    T, X, S = run_observer(omega, dt, n, truth)
    m = T >= t_settle
    E = np.abs(X - S)[m]
    return E.max(axis=0)


def test_bandwidth_scaling_ramp_matches_theory_and_eq_2_11():
    """Constant rate h (ramp d): steady errors x2 = 3h/w^2, x3 = 3h/w exactly (exponents -2, -1);
    eq. 2.11 bounds them by c w^-3/2 and c w^-1/2 (alpha = 0): the measured errors are below the
    bound and fall at least as fast as it does."""
    h = 5.0
    omegas = np.array([20.0, 40.0, 80.0, 160.0, 320.0])
    e2, e3 = [], []
    for w in omegas:
        dt = 0.002 / w                 # same w*dt for all: discretization bias cancels in the fit
        err = _steady_errors(w, ramp(h), 20.0 / w, 2.0 / w, dt)
        e2.append(err[1])
        e3.append(err[2])
    e2, e3 = np.array(e2), np.array(e3)
    np.testing.assert_allclose(e2, 3 * h / omegas ** 2, rtol=1e-2)
    np.testing.assert_allclose(e3, 3 * h / omegas, rtol=1e-2)
    p2 = np.polyfit(np.log(omegas), np.log(e2), 1)[0]
    p3 = np.polyfit(np.log(omegas), np.log(e3), 1)[0]
    assert abs(p2 + 2.0) < 0.02 and abs(p3 + 1.0) < 0.02, (p2, p3)
    # eq. 2.11 with the Lyapunov matrix of eq. 2.8
    A = np.array([[-3.0, 1, 0], [-3, 0, 1], [-1, 0, 0]])
    P = solve_continuous_lyapunov(A.T, -2 * np.eye(3))
    PD2 = P @ np.array([0.0, 0.0, 1.0])
    lam = np.linalg.eigvalsh(P)
    c = np.sqrt(PD2 @ PD2 * lam.max() / (2 * lam.min() * (1 - 1 / omegas)))
    assert np.all(e2 <= h * c * omegas ** -1.5)
    assert np.all(e3 <= h * c * omegas ** -0.5)
    assert p2 < -1.5 and p3 < -0.5


def test_bandwidth_scaling_sinusoid():
    """d = a sin(W t): the steady error amplitudes equal the exact frequency response of the
    error dynamics, |x3_tilde| = a |1 - w^3/(jW + w)^3| ~ 3 a W / w and
    |x2_tilde| = a |H_2(jW)| ~ 3 a W / w^2 (exponents -1 and -2 while W << w)."""
    a, W = 2.0, 10.0
    omegas = np.array([80.0, 160.0, 320.0, 640.0])
    e2, e3, r2, r3 = [], [], [], []
    for w in omegas:
        err = _steady_errors(w, sinusoid(a, W), 25.0 / w, 2 * np.pi / W, 0.01 / w)
        e2.append(err[1])
        e3.append(err[2])
        A = eso_error_matrix(w)
        # x_tilde = (jW I - A)^-1 [0, 0, 1] d'  with d' = a W cos(W t)
        resp = np.linalg.solve(1j * W * np.eye(3) - A, np.array([0, 0, 1.0])) * a * W
        r2.append(abs(resp[1]))
        r3.append(abs(resp[2]))
    e2, e3 = np.array(e2), np.array(e3)
    np.testing.assert_allclose(e2, r2, rtol=0.03)
    np.testing.assert_allclose(e3, r3, rtol=0.03)
    p2 = np.polyfit(np.log(omegas), np.log(e2), 1)[0]
    p3 = np.polyfit(np.log(omegas), np.log(e3), 1)[0]
    assert abs(p2 + 2.0) < 0.05 and abs(p3 + 1.0) < 0.05, (p2, p3)


def test_core_works_on_any_shape_and_matches_deriv():
    """Arrays of any shape; Euler step = state + dt * eso_deriv."""
    rng = np.random.default_rng(1)
    st = ESOState(*(rng.normal(size=(2, 3)) for _ in range(3)))
    y, a = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    new = eso_step(st, y, a, ESOParams(omega=40.0, dt=1e-3))
    der = eso_deriv(st, y, a, 40.0)
    for s, n_, d_ in zip(st, new, der):
        assert n_.shape == (2, 3)
        np.testing.assert_allclose(n_, s + 1e-3 * d_, rtol=1e-12, atol=1e-14)


def test_largest_stable_bandwidth():
    dt = 1e-3
    assert eso_max_stable_omega(dt, "euler") == pytest.approx(2.0 / dt, rel=1e-4)
    assert eso_max_stable_omega(dt, "rk4") == pytest.approx(2.7853 / dt, rel=1e-3)
    assert eso_max_stable_omega(dt, "zoh") == float("inf")
    ESOParams(omega=1900.0, dt=dt)           # stable: no error
    ESOParams(omega=5000.0, dt=dt, method="zoh")
    with pytest.raises(ParameterError, match=r"largest stable bandwidth.*2000"):
        ESOParams(omega=2100.0, dt=dt)
    with pytest.raises(ParameterError, match=r"largest stable bandwidth.*278"):
        ESOParams(omega=3000.0, dt=dt, method="rk4")


def test_unstable_bandwidth_really_diverges():
    """The check is not conservative: just above 2/dt the Euler ESO diverges, just below not."""
    dt = 1e-3
    for w, diverges in ((1.95e3, False), (2.05e3, True)):
        st = ESOState(np.array([1e-3]), np.zeros(1), np.zeros(1))
        # ESOParams refuses 2.05e3; the pure law reads the fields of any record
        params = SimpleNamespace(omega=w, dt=dt, method="euler")
        for _ in range(4000):
            st = eso_step(st, np.zeros(1), np.zeros(1), params)
        assert (abs(st.x1_hat[0]) > 1.0) == diverges


@pytest.mark.parametrize("kw", [dict(omega=0.0, dt=1e-3), dict(omega=-5.0, dt=1e-3),
                                dict(omega=float("nan"), dt=1e-3), dict(omega=100.0, dt=0.0),
                                dict(omega=100.0, dt=-1e-3), dict(omega=100.0, dt=1e-3,
                                                                  method="trapezoid")])
def test_bad_parameters(kw):
    with pytest.raises(ParameterError):
        ESOParams(**kw)


def test_errors_are_value_errors():
    assert issubclass(ParameterError, ValueError)
    assert issubclass(ShapeError, ValueError) and issubclass(NonFiniteError, ValueError)
