"""Levant's differentiator: O(L dt) accuracy without noise (first order), O(L dt^2) for the first
derivative of the second-order one, sqrt(eps L) with bounded noise, pure form = class, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from hydrobs.errors import NonFiniteError, ObserverStateError, ParameterError, ShapeError
from hydrobs.estimation import LEVANT_LAMBDAS, LevantDifferentiator, LevantParams, levant_step


def run(order, L, dt, t_end, f, df, noise=None, channels=1, method="taylor"):
    """Differentiate f sampled at dt; return the max |z_1 - f'| over the second half."""
    t = np.arange(0.0, t_end, dt)
    z = tuple([np.full(channels, f(0.0))] + [np.zeros(channels)] * order)
    err = np.zeros(channels)
    half = len(t) // 2
    params = LevantParams(L=L, dt=dt, order=order, method=method)
    for k in range(len(t) - 1):
        fk = f(t[k]) + (0.0 if noise is None else noise[k])
        z = levant_step(z, fk, None, params)
        if k + 1 >= half:
            err = np.maximum(err, np.abs(z[1] - df(t[k + 1])))
    return err


F = (lambda t: np.sin(2 * t) + 0.5 * np.cos(t))       # |f''| <= 4.5
DF = (lambda t: 2 * np.cos(2 * t) - 0.5 * np.sin(t))


def test_first_order_accuracy_is_order_L_dt():
    L = 4.5
    errs = np.array([run(1, L, dt, 8.0, F, DF)[0] for dt in (1e-3, 5e-4, 2.5e-4)])
    ratio = errs[:-1] / errs[1:]
    assert np.all((ratio > 1.7) & (ratio < 2.3)), ratio     # halves with dt
    c = errs / (L * np.array([1e-3, 5e-4, 2.5e-4]))
    assert np.all(c < 6.0), c                                # |err| <= const * L * dt


def test_second_order_first_derivative_is_order_L_dt2():
    """n = 2: |z_1 - f'| <= mu L dt^2 (Levant 2003, n - i + 1 = 2) with the Taylor-corrected
    discretization of Livne and Levant (2014); plain Euler only gives O(L dt)."""
    L = 10.0                                                # |f'''| <= 8 + 0.5
    dts = (2e-3, 1e-3, 5e-4)
    errs = np.array([run(2, L, dt, 8.0, F, DF)[0] for dt in dts])
    ratio = errs[:-1] / errs[1:]
    assert np.all((ratio > 3.3) & (ratio < 4.7)), ratio
    assert np.all(errs / (L * np.array(dts) ** 2) < 10.0)
    errs_e = np.array([run(2, L, dt, 8.0, F, DF, method="euler")[0] for dt in dts])
    ratio_e = errs_e[:-1] / errs_e[1:]
    assert np.all((ratio_e > 1.7) & (ratio_e < 2.3)), ratio_e


def test_noise_gives_sqrt_eps_L():
    """Bounded uniform noise eps: derivative error ~ sqrt(eps L) (exponent 1/2 in eps), one
    channel per noise level, dt small enough for the L dt term to be negligible."""
    L, dt, t_end = 4.5, 2e-5, 2.0
    eps = np.array([1e-4, 1e-3, 1e-2, 1e-1])
    rng = np.random.default_rng(7)
    noise = eps[None, :] * rng.uniform(-1, 1, size=(int(t_end / dt) + 1, eps.size))
    err = run(1, L, dt, t_end, F, DF, noise=noise, channels=eps.size)
    p = np.polyfit(np.log(eps), np.log(err), 1)[0]
    assert abs(p - 0.5) < 0.1, (p, err)
    c = err / np.sqrt(eps * L)
    assert np.all((c > 0.2) & (c < 6.0)), c


def test_class_equals_pure_function():
    L, dt = 4.5, 1e-3
    D = LevantDifferentiator(L=L, dt=dt, order=2, n=2)
    f0 = np.array([F(0.0), 2 * F(0.0)])
    D.reset(f0)
    z = (f0.copy(), np.zeros(2), np.zeros(2))
    params = LevantParams(L=L, dt=dt, order=2, lambdas=LEVANT_LAMBDAS[:3])
    for k in range(500):
        fk = np.array([F(k * dt), 2 * F(k * dt)])
        out = D.update(fk).z
        z = levant_step(z, fk, None, params)
        np.testing.assert_array_equal(out, np.array(z))
    assert out.shape == (3, 2)


def test_first_order_gains_are_levants():
    """n = 1: z_0' = -1.5 sqrt(L)|s|^1/2 sign(s) + z_1, z_1' = -1.1 L sign(s), s = z_0 - f."""
    z = (np.array([0.3]), np.array([0.2]))
    L, dt = 9.0, 1e-3
    new = levant_step(z, np.array([0.1]), None, LevantParams(L=L, dt=dt))
    s = 0.2
    np.testing.assert_allclose(new[0], 0.3 + dt * (-1.5 * 3.0 * np.sqrt(s) + 0.2))
    np.testing.assert_allclose(new[1], 0.2 + dt * (-1.1 * L))


@pytest.mark.parametrize("kw", [dict(L=0.0, dt=1e-3), dict(L=-1.0, dt=1e-3),
                                dict(L=float("inf"), dt=1e-3), dict(L=1.0, dt=0.0),
                                dict(L=1.0, dt=1e-3, order=0), dict(L=1.0, dt=1e-3, order=1.5),
                                dict(L=1.0, dt=1e-3, order=6),
                                dict(L=1.0, dt=1e-3, order=1, lambdas=(1.1,)),
                                dict(L=1.0, dt=1e-3, order=1, lambdas=(1.1, -1.5)),
                                dict(L=1.0, dt=1e-3, method="rk4")])
def test_bad_parameters(kw):
    with pytest.raises(ParameterError):
        LevantDifferentiator(**kw)


def test_bad_inputs():
    D = LevantDifferentiator(L=[1.0, 2.0], dt=1e-3)
    with pytest.raises(ObserverStateError, match="reset"):
        D.update([0.0, 0.0])
    with pytest.raises(ShapeError):
        D.reset([0.0, 0.0, 0.0])
    D.reset([0.0, 0.0])
    with pytest.raises(NonFiniteError):
        D.update([np.nan, 0.0])
    with pytest.raises(ShapeError):
        D.update([0.0])
    with pytest.raises(ShapeError):
        D.reset([0.0, 0.0], derivatives=[[0.0, 0.0], [1.0, 1.0]])
