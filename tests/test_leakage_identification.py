"""Online leakage identification (eq. 3.25): prediction (3.24), convergence at the rate
Gamma f_3^2 of the error dynamics (3.27), hold where inactive, bad gain."""

from __future__ import annotations

import numpy as np
import pytest

from hydrobs.estimation.leakage_identification import (leakage_identification_rate,
                                                       leakage_identification_step,
                                                       leakage_prediction)


def test_prediction_is_eq_3_24():
    z_hat = leakage_prediction([3.0, 1.0], [1.0, 2.0], [1e14, -2e14], [1e-9, 2e-9])
    np.testing.assert_allclose(z_hat, [3.0 - 1.0 - 1e5, 1.0 - 2.0 + 4e5])


def test_error_decays_at_gamma_f3_squared():
    """Constant regressor, f = 0, exact z: C_tilde_{k+1} = (1 - dt Gamma f3^2) C_tilde_k."""
    Gamma, f3, dt = 1e-28, np.array([1.2e14, -0.8e14]), 1e-4
    C_t = np.array([1.5e-9, 0.7e-9])
    f1u, f2 = np.array([2e5, -1e5]), np.array([3e4, 2e4])
    C = np.zeros(2)
    n = 20000
    for _ in range(n):
        z = f1u - f2 - f3 * C_t
        C = leakage_identification_step(C, z, f1u, f2, f3, Gamma, dt)
    expected = C_t * (1.0 - (1.0 - dt * Gamma * f3 ** 2) ** n)
    np.testing.assert_allclose(C, expected, rtol=1e-9)
    # converged to the truth within the predicted remainder exp(-Gamma f3^2 t)
    assert np.all(np.abs(C - C_t) / C_t < np.exp(-Gamma * f3 ** 2 * n * dt) * 1.01)


def test_sign_drives_towards_the_truth():
    rate = leakage_identification_rate(np.zeros(1), z=[-1e5], f_1_u=[0.0], f_2=[0.0],
                                       f_3=[1e14], Gamma=1e-28)
    assert rate[0] > 0       # C_t = 1e-9 > C_hat = 0: C_hat must grow


def test_inactive_entries_are_held():
    C = np.array([1e-10, 2e-10])
    out = leakage_identification_step(C, [1e4, 1e4], [0, 0], [0, 0], [1e14, 1e14], 1e-28, 1e-3,
                                      active=[False, True])
    assert out[0] == C[0] and out[1] != C[1]


def test_bad_gain_raises():
    with pytest.raises(ValueError, match="Gamma"):
        leakage_identification_step(np.zeros(2), [0, 0], [0, 0], [0, 0], [1, 1], -1.0, 1e-3)
