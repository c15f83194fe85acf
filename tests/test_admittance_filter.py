"""Admittance filter of eqs. 4.13-4.14 against its analytic step response."""

import math

import numpy as np
import pytest

from hydrobs.control.admittance_filter import (AdmittanceFilter, AdmittanceParams,
                                               AdmittanceState, admittance_step_response)
from hydrobs.errors import ParameterError, ShapeError


def _run(filt, F, steps):
    s = filt.initial_state()
    out = [s.e_d.copy()]
    for _ in range(steps):
        s = filt.step(s, F)
        out.append(s.e_d.copy())
    return np.array(out), s


def test_zoh_matches_analytic_step_response_thesis_gains():
    par = AdmittanceParams.thesis()
    filt = AdmittanceFilter(par, 1e-3, "zoh")
    F = np.array([10.0, -10.0])
    e, s = _run(filt, F, 7000)
    t = np.arange(7001) * 1e-3
    for i in range(2):
        ref = admittance_step_response(t, F[i], 2.0, 40.0, 100.0)
        assert np.max(np.abs(e[:, i] - ref)) < 1e-12
    # steady state e_d = K_d^-1 F (the admittance law's static gain)
    np.testing.assert_allclose(s.e_d, F / 100.0, rtol=1e-6)


def test_analytic_response_satisfies_ode():
    # independent check of the reference formula: m e'' + c e' + k e = F by finite differences
    t = np.linspace(0.0, 1.0, 20001)
    for (m, c, k) in [(2.0, 40.0, 100.0), (1.0, 1.0, 100.0), (1.0, 20.0, 100.0)]:
        e = admittance_step_response(t, 3.0, m, c, k)
        h = t[1] - t[0]
        ed = np.gradient(e, h)
        edd = np.gradient(ed, h)
        res = m * edd + c * ed + k * e - 3.0
        assert np.max(np.abs(res[5:-5])) < 1e-3 * 3.0
        assert abs(e[0]) < 1e-12


def test_euler_is_first_order():
    par = AdmittanceParams.thesis()
    F = np.array([10.0, 0.0])
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        n = int(round(1.0 / dt))
        e, _ = _run(AdmittanceFilter(par, dt, "euler"), F, n)
        t = np.arange(n + 1) * dt
        errs.append(np.max(np.abs(e[:, 0] - admittance_step_response(t, 10.0, 2, 40, 100))))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - 1.0) < 0.1), rates


def test_full_matrices_coupled():
    # a non-diagonal SPD admittance: the static gain is K_d^-1 F
    K = np.array([[100.0, 20.0], [20.0, 80.0]])
    par = AdmittanceParams(M_d=np.diag([2.0, 1.0]), C_d=np.array([[40.0, 5.0], [5.0, 30.0]]), K_d=K)
    filt = AdmittanceFilter(par, 1e-3)
    _, s = _run(filt, np.array([3.0, -2.0]), 20000)
    np.testing.assert_allclose(s.e_d, np.linalg.solve(K, [3.0, -2.0]), rtol=1e-9)


def test_bad_parameters():
    with pytest.raises(ParameterError, match="positive definite"):
        AdmittanceParams(M_d=[2, 2], C_d=[40, -1], K_d=[100, 100])
    with pytest.raises(ShapeError):
        AdmittanceParams(M_d=[2, 2], C_d=[40, 40, 40], K_d=[100, 100])
    with pytest.raises(ParameterError, match="method"):
        AdmittanceFilter(AdmittanceParams.thesis(), 1e-3, "rk45")
    with pytest.raises(ParameterError, match="unstable"):
        AdmittanceFilter(AdmittanceParams.thesis(), 0.2, "euler")


def test_accel_signs_of_damping_stiffness_and_force():
    """Eq. 4.13: M_d e'' = F - C_d e' - K_d e. A positive rate with no force or deflection
    decelerates (e'' = -C_d e'/M_d < 0): fails if the damping sign flips; likewise the spring
    pulls back and the force pushes along itself."""
    par = AdmittanceParams(M_d=[2.0, 4.0], C_d=[40.0, 10.0], K_d=[100.0, 30.0])
    filt = AdmittanceFilter(par, 1e-3)
    zero = np.zeros(2)
    rate = np.array([0.3, -0.2])
    a = filt.accel(AdmittanceState(zero, rate), zero)
    np.testing.assert_allclose(a, [-40.0 * 0.3 / 2.0, 10.0 * 0.2 / 4.0], rtol=1e-15)
    assert np.all(np.sign(a) == -np.sign(rate))
    e = np.array([0.01, -0.02])
    np.testing.assert_allclose(filt.accel(AdmittanceState(e, zero), zero),
                               [-100.0 * 0.01 / 2.0, 30.0 * 0.02 / 4.0], rtol=1e-15)
    F = np.array([3.0, -8.0])
    np.testing.assert_allclose(filt.accel(AdmittanceState(zero, zero), F), [1.5, -2.0],
                               rtol=1e-15)
    # the filter's one period agrees with the sign: a rate decays under the damping
    s = filt.step(AdmittanceState(zero, rate), zero)
    assert np.all(np.abs(s.e_d_dot) < np.abs(rate))


def test_one_law_for_eq_4_13_in_the_filter_and_the_inner_loop():
    """AdmittanceFilter.accel and the chapter-4 inner loop call the same function."""
    from hydrobs.control import admittance, admittance_filter
    assert admittance.admittance_accel_law is admittance_filter.admittance_accel_law
    par = AdmittanceParams(M_d=np.array([[2.0, 0.3], [0.3, 1.0]]), C_d=[40.0, 20.0],
                           K_d=[100.0, 50.0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        st = AdmittanceState(rng.normal(0, 0.01, 2), rng.normal(0, 0.1, 2))
        F = rng.normal(0, 5, 2)
        ref = np.linalg.solve(par.M_d, F - par.C_d @ st.e_d_dot - par.K_d @ st.e_d)
        np.testing.assert_allclose(AdmittanceFilter(par, 1e-3).accel(st, F), ref, rtol=1e-12)
        np.testing.assert_allclose(admittance_filter.admittance_accel(st, F, par), ref,
                                   rtol=1e-12)


def test_step_is_the_discrete_matrices():
    par = AdmittanceParams.thesis()
    filt = AdmittanceFilter(par, 1e-3)
    s = AdmittanceState(np.array([0.01, -0.02]), np.array([0.1, 0.05]))
    F = np.array([4.0, -1.0])
    ref = filt.Phi @ np.concatenate((s.e_d, s.e_d_dot)) + filt.Gamma @ F
    s1 = filt.step(s, F)
    np.testing.assert_allclose(np.concatenate((s1.e_d, s1.e_d_dot)), ref, rtol=1e-14,
                               atol=1e-18)


def test_compiled_laws_equal_python():
    from hydrobs import _jit
    from hydrobs.control.admittance_filter import admittance_accel_law, admittance_filter_update
    if not _jit.jit_enabled():
        pytest.skip("numba not available or HYDROBS_JIT=0")

    @_jit.kernel(cache=False)
    def both(M, C, K, Phi, G, F, e, ed):
        return admittance_accel_law(M, C, K, F, e, ed), admittance_filter_update(Phi, G, e, ed, F)

    par = AdmittanceParams(M_d=np.array([[2.0, 0.3], [0.3, 1.0]]), C_d=[40.0, 20.0],
                           K_d=[100.0, 50.0])
    filt = AdmittanceFilter(par, 1e-3)
    rng = np.random.default_rng(1)
    args = (par.M_d, par.C_d, par.K_d, np.ascontiguousarray(filt.Phi),
            np.ascontiguousarray(filt.Gamma), rng.normal(0, 5, 2), rng.normal(0, .01, 2),
            rng.normal(0, .1, 2))
    for x, y in zip(both(*args), both.py_func(*args)):
        assert np.array_equal(x, y)


def test_accel_law_damping_sign_direct():
    """admittance_accel_law itself (the jitable law, as the compiled ticks call it): a rate
    alone decelerates, e'' = -M_d^-1 C_d e'; fails if the damping (or stiffness) sign flips."""
    from hydrobs.control.admittance_filter import admittance_accel_law
    M = np.array([[2.0, 0.0], [0.0, 4.0]])
    C = np.array([[40.0, 0.0], [0.0, 10.0]])
    K = np.array([[100.0, 0.0], [0.0, 30.0]])
    zero = np.zeros(2)
    a = admittance_accel_law(M, C, K, zero, zero, np.array([0.3, -0.2]))
    np.testing.assert_allclose(a, [-6.0, 0.5], rtol=1e-15)
    a = admittance_accel_law(M, C, K, zero, np.array([0.01, -0.02]), zero)
    np.testing.assert_allclose(a, [-0.5, 0.15], rtol=1e-15)
    a = admittance_accel_law(M, C, K, np.array([3.0, -8.0]), np.array([0.01, 0.0]),
                             np.array([0.0, 0.1]))
    np.testing.assert_allclose(a, [(3.0 - 1.0) / 2.0, (-8.0 - 1.0) / 4.0], rtol=1e-15)


def test_system_matrices_written_out():
    from hydrobs.control.admittance_filter import admittance_system_matrices
    par = AdmittanceParams(M_d=[2.0, 4.0], C_d=[40.0, 10.0], K_d=[100.0, 30.0])
    A, B = admittance_system_matrices(par)
    np.testing.assert_allclose(A, [[0, 0, 1, 0], [0, 0, 0, 1], [-50.0, 0, -20.0, 0],
                                   [0, -7.5, 0, -2.5]], rtol=1e-15)
    np.testing.assert_allclose(B, [[0, 0], [0, 0], [0.5, 0], [0, 0.25]], rtol=1e-15)
    # poles of the thesis axis s^2 + 20 s + 50: -2.93 and -17.07
    A, _ = admittance_system_matrices(AdmittanceParams.thesis())
    ev = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(ev, [-10 - np.sqrt(50)] * 2 + [-10 + np.sqrt(50)] * 2,
                               rtol=1e-12)


@pytest.mark.parametrize("m, c, k", [(1.0, math.sqrt(4.5), 1.0),    # c^2 - 4mk = 0.5 > 0
                                     (1.0, 2.0, 1.0),                # critical, disc = 0
                                     (2.0, 1.0, 1.0)])               # disc = -7 < 0
def test_step_response_near_critical_damping(m, c, k):
    """The analytic reference on either side of critical damping (small |c^2 - 4mk|):
    finite, from rest, m e'' + c e' + k e = F (finite differences), static gain F/k."""
    t = np.linspace(0.0, 2.0, 40001)
    e = admittance_step_response(t, 2.0, m, c, k)
    assert np.all(np.isfinite(e)) and abs(e[0]) < 1e-12
    h = t[1] - t[0]
    ed = np.gradient(e, h)
    res = m * np.gradient(ed, h) + c * ed + k * e - 2.0
    assert np.max(np.abs(res[5:-5])) < 1e-3 * 2.0
    assert admittance_step_response(200.0, 2.0, m, c, k) == pytest.approx(2.0 / k, rel=1e-9)


def test_commanded_is_eq_4_14_with_its_derivatives():
    par = AdmittanceParams(M_d=[2.0, 4.0], C_d=[40.0, 10.0], K_d=[100.0, 30.0])
    filt = AdmittanceFilter(par, 1e-3)
    st = AdmittanceState(np.array([0.01, -0.02]), np.array([0.3, 0.1]))
    F = np.array([3.0, -8.0])
    p_c, p_c_dot, p_c_ddot = filt.commanded(st, F, [1.0, 2.0], [0.5, 0.0], [0.0, -1.0])
    e_dd = np.array([(3.0 - 12.0 - 1.0) / 2.0, (-8.0 - 1.0 + 0.6) / 4.0])
    np.testing.assert_allclose(filt.accel(st, F), e_dd, rtol=1e-14)
    np.testing.assert_allclose(p_c, [1.01, 1.98], rtol=1e-15)
    np.testing.assert_allclose(p_c_dot, [0.8, 0.1], rtol=1e-15)
    np.testing.assert_allclose(p_c_ddot, [0.0 + e_dd[0], -1.0 + e_dd[1]], rtol=1e-14)


def _coupled_filter():
    par = AdmittanceParams(M_d=np.array([[2.0, 0.3], [0.3, 1.0]]), C_d=[40.0, 20.0],
                           K_d=[100.0, 50.0])
    return AdmittanceFilter(par, 1e-3)


@pytest.mark.parametrize("compiled", [True, False])
def test_run_is_step_applied_period_by_period(compiled):
    """run(F) row k = the state before F[k], bit for bit the per-period step (compiled, and
    the uncompiled law)."""
    from hydrobs.control import admittance_filter as af
    filt = _coupled_filter()
    rng = np.random.default_rng(3)
    F = rng.normal(0.0, 20.0, (400, 2))
    s0 = AdmittanceState(np.array([0.01, -0.02]), np.array([0.1, 0.05]))
    if compiled:
        e, ed = filt.run(F, s0)
    else:
        out = np.empty((len(F), 2, 2))
        af.admittance_filter_run(filt.Phi, filt.Gamma, s0.e_d.copy(), s0.e_d_dot.copy(), F, out)
        e, ed = out[:, 0], out[:, 1]
    s = s0
    for k in range(len(F)):
        assert np.array_equal(e[k], s.e_d) and np.array_equal(ed[k], s.e_d_dot), k
        s = filt.step(s, F[k])
    assert np.array_equal(s0.e_d, [0.01, -0.02])            # the initial state is not written


def test_run_from_rest_is_the_analytic_step_response():
    par = AdmittanceParams.thesis()
    filt = AdmittanceFilter(par, 1e-3)
    F = np.tile([10.0, -4.0], (1500, 1))
    e, _ = filt.run(F)
    t = np.arange(1500) * 1e-3
    m, c, k = par.M_d[0, 0], par.C_d[0, 0], par.K_d[0, 0]
    np.testing.assert_allclose(e[:, 0], admittance_step_response(t, 10.0, m, c, k), rtol=1e-9,
                               atol=1e-15)
    np.testing.assert_allclose(e[:, 1], admittance_step_response(t, -4.0, m, c, k), rtol=1e-9,
                               atol=1e-15)


def test_run_rejects_bad_forces():
    filt = _coupled_filter()
    with pytest.raises(ShapeError, match=r"\(N, 2\)"):
        filt.run(np.zeros(10))
    with pytest.raises(ShapeError, match=r"\(N, 2\)"):
        filt.run(np.zeros((10, 3)))
    F = np.zeros((10, 2))
    F[4, 1] = np.nan
    with pytest.raises(ParameterError, match=r"F\[4\]"):
        filt.run(F)
