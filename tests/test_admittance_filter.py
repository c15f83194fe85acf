"""Admittance filter of eqs. 4.13-4.14 against its analytic step response."""

import numpy as np
import pytest

from hydrobs.control.admittance_filter import (AdmittanceFilter, AdmittanceParams,
                                               admittance_step_response)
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
