"""Every discretization stability bound of the observers, tested just below and just above.

For each law the bound is computed here independently of hydrobs: from a closed form (Euler:
``|1 - omega dt| < 1`` for a pole at ``-omega``, i.e. ``omega dt < 2``; RK4: the real-axis
limit of ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``, ``|R(z)| = 1`` at ``z = -2.7853``) or from
the eigenvalues of the error matrix written out below from the thesis equation. Each
constructor must accept a bandwidth 0.1 % below the bound, refuse one 0.1 % above, and the
refusal's "largest stable bandwidth" figure must be the bound (to its 4 printed digits).

Levant's differentiator has no linear error dynamics and no bandwidth bound (its accuracy
scales with dt, tests/test_levant.py).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from hydrobs.control.admittance_filter import AdmittanceFilter, AdmittanceParams
from hydrobs.errors import ParameterError
from hydrobs.estimation import largest_stable_bandwidth, spectral_radius, transition_matrix
from hydrobs.estimation.discretization import chain_matrices
from hydrobs.estimation.eso import ESOParams, eso_error_matrix, eso_max_stable_omega
from hydrobs.estimation.esmo import ESMOParams, esmo_error_matrix
from hydrobs.estimation.matched_disturbance import (MatchedDisturbanceObserver,
                                                    MatchedDisturbanceParams,
                                                    matched_error_matrix)
from hydrobs.estimation.momentum_observer import MomentumObserverParams
from hydrobs.estimation.smo import SMOParams, smo_error_matrix

DT = 1e-3
BELOW, ABOVE = 1.0 - 1e-3, 1.0 + 1e-3


# ---- independent references -------------------------------------------------------------
def rk4_real_limit() -> float:
    """x > 0 with R(-x) = 1, R the RK4 stability polynomial (the real-axis limit; R > 0 on
    the real axis, so |R| = 1 there means R = 1)."""
    roots = np.roots([1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0])          # (R(z) - 1) / z = 0
    real = [r.real for r in roots if abs(r.imag) < 1e-9]
    assert len(real) == 1
    return -real[0]


def eso_A(w):          # eq. 2.5 with f2_tilde = 0
    return np.array([[-3 * w, 1.0, 0.0], [-3 * w ** 2, 0.0, 1.0], [-w ** 3, 0.0, 0.0]])


def matched_A(w):      # eq. 3.22 / 4.11: L_e2 = [2 w, w^2]
    return np.array([[-2 * w, 1.0], [-w ** 2, 0.0]])


def esmo_lin_A(w, k):  # eq. 4.9 inside the boundary layer, v = k e
    return np.array([[-k, 1.0, 0.0], [-2 * w * k, 0.0, 1.0], [-w ** 2 * k, 0.0, 0.0]])


def rho_euler(A, dt):
    return float(np.max(np.abs(np.linalg.eigvals(np.eye(A.shape[0]) + dt * A))))


def rho_rk4(A, dt):
    Z = dt * A
    I = np.eye(A.shape[0])
    R = I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24
    return float(np.max(np.abs(np.linalg.eigvals(R))))


def bisect_bound(rho, lo, hi, tol=1e-9):
    """Largest w in [lo, hi] with rho(w) < 1 (rho(lo) < 1 <= rho(hi))."""
    assert rho(lo) < 1.0 <= rho(hi)
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo


def stated_bound(exc) -> float:
    m = re.search(r"largest stable (?:bandwidth|gain)[^=]*= [0-9.e+-]+ s with '\w+' is "
                  r"omega = ([0-9.e+]+) rad/s", str(exc.value))
    assert m, str(exc.value)
    return float(m.group(1))


def check_edges(make, bound, figure=True):
    """make(w) accepted at 0.1 % below the bound, refused 0.1 % above naming the bound."""
    make(bound * BELOW)
    with pytest.raises(ParameterError, match="unstable") as exc:
        make(bound * ABOVE)
    if figure:
        assert stated_bound(exc) == pytest.approx(bound, rel=6e-4)


# ---- the closed forms themselves ---------------------------------------------------------
def test_rk4_real_axis_limit_is_2p785():
    x = rk4_real_limit()
    assert x == pytest.approx(2.785293563405282, abs=1e-12)
    z = -x
    assert 1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24 == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("dt", [1e-3, 2.5e-4])
def test_largest_stable_bandwidth_of_one_pole(dt):
    one = lambda w: np.array([[-w]])                                    # noqa: E731
    assert largest_stable_bandwidth(one, dt, "euler") == pytest.approx(2.0 / dt, rel=1e-8)
    assert largest_stable_bandwidth(one, dt, "rk4") == pytest.approx(rk4_real_limit() / dt,
                                                                     rel=1e-8)
    assert largest_stable_bandwidth(one, dt, "zoh") == float("inf")
    # the transition matrices behind them
    A = np.array([[-3.0]])
    assert transition_matrix(A, 0.1, "euler")[0, 0] == pytest.approx(0.7, abs=1e-15)
    z = -0.3
    assert transition_matrix(A, 0.1, "rk4")[0, 0] == pytest.approx(
        1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24, abs=1e-15)
    assert transition_matrix(A, 0.1, "zoh")[0, 0] == pytest.approx(np.exp(z), rel=1e-14)
    assert spectral_radius(np.array([[0.5, 0.0], [0.0, -1.25]])) == 1.25


# ---- ESO (eq. 2.4 / 2.5) ------------------------------------------------------------------
def test_eso_error_matrix_is_eq_2_5():
    for w in (3.0, 150.0):
        np.testing.assert_allclose(eso_error_matrix(w), eso_A(w), rtol=1e-15)


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_eso_bound_edges(method):
    bound = (2.0 if method == "euler" else rk4_real_limit()) / DT
    rho = rho_euler if method == "euler" else rho_rk4
    # the independent model of the bound: stable just below, unstable just above
    assert rho(eso_A(bound * BELOW), DT) < 1.0 < rho(eso_A(bound * ABOVE), DT)
    assert eso_max_stable_omega(DT, method) == pytest.approx(bound, rel=1e-4)
    check_edges(lambda w: ESOParams(omega=w, dt=DT, method=method), bound)


def test_eso_zoh_has_no_bound():
    ESOParams(omega=50.0 / DT, dt=DT, method="zoh")
    assert eso_max_stable_omega(DT, "zoh") == float("inf")


# ---- matched disturbance observer (eq. 3.22 / 4.11) --------------------------------------
def test_matched_error_matrix_is_eq_3_22():
    for w in (2.0, 200.0):
        np.testing.assert_allclose(matched_error_matrix(w), matched_A(w), rtol=1e-15)
        Phi, g_a, g_y = chain_matrices(2, w, DT, "euler")
        np.testing.assert_allclose(Phi, np.eye(2) + DT * matched_A(w), rtol=1e-15)
        np.testing.assert_allclose(g_a, [DT, 0.0], rtol=1e-15)
        np.testing.assert_allclose(g_y, [2 * w * DT, w * w * DT], rtol=1e-15)


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_matched_bound_edges(method):
    bound = (2.0 if method == "euler" else rk4_real_limit()) / DT
    rho = rho_euler if method == "euler" else rho_rk4
    assert rho(matched_A(bound * BELOW), DT) < 1.0 < rho(matched_A(bound * ABOVE), DT)
    check_edges(lambda w: MatchedDisturbanceParams(omega=w, dt=DT, method=method), bound)
    check_edges(lambda w: MatchedDisturbanceObserver(omega=w, dt=DT, n=2, method=method), bound)
    MatchedDisturbanceParams(omega=50.0 / DT, dt=DT, method="zoh")


def test_matched_bound_is_on_its_own_matrix():
    """At a spectral radius of exactly the Euler double pole, rho = |1 - w dt|."""
    w = 1500.0
    rho = spectral_radius(transition_matrix(matched_error_matrix(w), DT, "euler"))
    assert rho == pytest.approx(0.5, abs=1e-6)
    # a wrong matrix (the ESO's gains on two states) has another radius
    assert rho_euler(np.array([[-3 * w, 1.0], [-3 * w * w, 0.0]]), DT) > 1.0


# ---- SMO (reduced dynamics 2.29) ----------------------------------------------------------
def test_smo_bound_edges():
    np.testing.assert_array_equal(smo_error_matrix(7.0), [[-7.0]])
    check_edges(lambda w: SMOParams(omega=w, eta=1.0, dt=DT), 2.0 / DT)


# ---- ESMO (reduced dynamics 2.17, with eps > 0 also the linearization of 4.9) -------------
def test_esmo_error_matrix_is_eq_2_17_and_4_9():
    w, eta, eps = 30.0, 2.0, 0.05
    np.testing.assert_allclose(esmo_error_matrix(w), matched_A(w), rtol=1e-15)
    A = esmo_error_matrix(w, eta, eps)
    np.testing.assert_allclose(A[:2, :2], matched_A(w), rtol=1e-15)
    np.testing.assert_allclose(A[2:, 2:], esmo_lin_A(w, eta / eps), rtol=1e-15)
    assert not A[:2, 2:].any() and not A[2:, :2].any()


def test_esmo_bound_edges_eps_zero():
    check_edges(lambda w: ESMOParams(omega=w, eta=1.0, dt=DT), 2.0 / DT)


def test_esmo_bound_edges_smoothed():
    eta, eps = 1.0, 1e-3            # k = 1000 1/s at dt = 1 ms: k dt = 1
    k = eta / eps

    def rho(w):
        return max(rho_euler(matched_A(w), DT), rho_euler(esmo_lin_A(w, k), DT))

    bound = bisect_bound(rho, 1.0, 2.0 / DT)
    assert bound < 2.0 / DT          # the linearization binds, not the reduced dynamics
    check_edges(lambda w: ESMOParams(omega=w, eta=eta, eps=eps, dt=DT), bound)
    # the refusal names the linearization and its gain
    with pytest.raises(ParameterError, match=r"linearization with gain eta/eps = 1000 1/s"):
        ESMOParams(omega=bound * ABOVE, eta=eta, eps=eps, dt=DT)


def test_esmo_hurwitz_limit_of_the_linearization():
    # s^3 + k s^2 + 2 w k s + w^2 k Hurwitz iff k > w / 2 (Routh: k * 2wk > w^2 k)
    k = 10.0
    assert np.max(np.linalg.eigvals(esmo_lin_A(2 * k * BELOW, k)).real) < 0.0
    assert np.max(np.linalg.eigvals(esmo_lin_A(2 * k * ABOVE, k)).real) > 0.0
    ESMOParams(omega=2 * k * 0.95, eta=1.0, eps=1.0 / k, dt=DT)
    with pytest.raises(ParameterError, match="continuous-time error dynamics are unstable"):
        ESMOParams(omega=2 * k * 1.01, eta=1.0, eps=1.0 / k, dt=DT)


def test_esmo_no_stable_bandwidth():
    # k dt = 3 > 2: the -k pole alone is unstable with Euler, whatever omega
    with pytest.raises(ParameterError, match="no bandwidth is stable"):
        ESMOParams(omega=10.0, eta=3.0, eps=1e-3, dt=DT)


# ---- momentum observer (residual dynamics r' = K_O (tau_d - r)) ---------------------------
def test_momentum_observer_bound_edges():
    check_edges(lambda k: MomentumObserverParams(K_O=k, dt=DT), 2.0 / DT)
    # every joint's gain is checked
    MomentumObserverParams(K_O=(10.0, 2.0 / DT * BELOW), dt=DT)
    with pytest.raises(ParameterError, match="unstable"):
        MomentumObserverParams(K_O=(10.0, 2.0 / DT * ABOVE), dt=DT)


# ---- admittance filter, Euler (eq. 4.13) --------------------------------------------------
def test_admittance_filter_euler_bound_edges():
    # per axis m s^2 + c s + k, real poles; Euler stable iff dt < 2 / |fastest pole|
    m, c, k = 2.0, 40.0, 100.0
    fast = (c + np.sqrt(c * c - 4 * m * k)) / (2 * m)         # 17.07 1/s
    dt_max = 2.0 / fast
    assert dt_max == pytest.approx(0.11716, abs=1e-5)
    par = AdmittanceParams.thesis()
    AdmittanceFilter(par, dt=dt_max * BELOW, method="euler")
    with pytest.raises(ParameterError, match="unstable"):
        AdmittanceFilter(par, dt=dt_max * ABOVE, method="euler")
    AdmittanceFilter(par, dt=dt_max * 10.0, method="zoh")


# ---- chapter-4 force-channel observers (Euler with sub-steps) -----------------------------
@pytest.fixture(scope="module")
def leg():
    import hydrobs
    from hydrobs.actuators.presets import hyq_actuators
    return hydrobs.load_robot("hyq_leg"), hyq_actuators(4)


@pytest.mark.parametrize("substeps", [1, 3])
def test_force_channel_eso_bound_edges(leg, substeps):
    from hydrobs.estimation.esmo_force import ForceChannelObserver
    robot, act = leg
    bound = 2.0 * substeps / DT                                 # omega dt / N < 2
    ForceChannelObserver(robot, act, law="eso", omega=bound * BELOW, dt=DT, substeps=substeps)
    with pytest.raises(ParameterError, match="unstable"):
        ForceChannelObserver(robot, act, law="eso", omega=bound * ABOVE, dt=DT,
                             substeps=substeps)


@pytest.mark.parametrize("substeps", [1, 5])
def test_force_channel_esmo_bound_edges(leg, substeps):
    from hydrobs.estimation.esmo_force import ForceChannelObserver
    robot, act = leg
    eta, eps = 1.0, 2e-3            # k = 500 1/s
    h = DT / substeps

    def rho(w):
        Phi = np.eye(3) + h * esmo_lin_A(w, eta / eps)
        return float(np.max(np.abs(np.linalg.eigvals(np.linalg.matrix_power(Phi, substeps)))))

    w0 = 100.0
    obs = ForceChannelObserver(robot, act, law="esmo", omega=w0, dt=DT, eta=eta, eps=eps,
                               substeps=substeps)
    assert obs.spectral_radius() == pytest.approx(rho(w0), rel=1e-9)
    bound = bisect_bound(rho, w0, 2.0 * eta / eps)
    ForceChannelObserver(robot, act, law="esmo", omega=bound * BELOW, dt=DT, eta=eta, eps=eps,
                         substeps=substeps)
    with pytest.raises(ParameterError, match="unstable"):
        ForceChannelObserver(robot, act, law="esmo", omega=bound * ABOVE, dt=DT, eta=eta,
                             eps=eps, substeps=substeps)
