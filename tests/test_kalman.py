"""Kalman baselines and the linear high-gain observer (hydrobs.estimation.kalman, high_gain):
the filter is the textbook recursion, its steady state is the Riccati solution, Q is the exact
discretization, the EKF reduces to the KF on a linear model, and each estimate converges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

import hydrobs
from hydrobs.errors import ParameterError
from hydrobs.estimation import (ExtendedKalmanObserver, HighGainObserver, HighGainParams,
                                HighGainState, KalmanObserver, KalmanParams, KalmanState,
                                high_gain_error_matrix, high_gain_step, kalman_step,
                                random_walk_covariance, steady_state_gain, triple_integrator)
from hydrobs.sim import Sensor

DT = 1e-3

# two prismatic joints along x and y, horizontal: M = diag(m1 + m2, m2), no C, no G
LINEAR_URDF = """<robot name="xy">
  <link name="base"/>
  <link name="cart"><inertial><mass value="3.0"/><origin xyz="0 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="slider"><inertial><mass value="1.0"/><origin xyz="0 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="x" type="prismatic"><parent link="base"/><child link="cart"/>
    <axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
  <joint name="y" type="prismatic"><parent link="cart"/><child link="slider"/>
    <axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
</robot>
"""
MASS = np.array([4.0, 1.0])


@pytest.fixture(scope="module")
def xy(tmp_path_factory):
    p = tmp_path_factory.mktemp("xy") / "xy.urdf"
    p.write_text(LINEAR_URDF)
    return hydrobs.load_robot(str(p))


def linear_run(n_steps, d, sigma, seed=0):
    """Exact samples of the linear plant (accelerations tau / m + d, tau held over each
    period): ``(q measured, tau)`` per step, and the true ``(q, v)`` after the last step."""
    rng = np.random.default_rng(seed)
    q, v = np.zeros(2), np.zeros(2)
    out = []
    for k in range(n_steps):
        u = np.array([np.sin(0.01 * k), 0.5])
        out.append((q + sigma * rng.standard_normal(2), u))
        a = u / MASS + d
        q, v = q + DT * v + 0.5 * DT * DT * a, v + DT * a
    return out, (q, v)


def test_the_filter_is_the_textbook_recursion():
    p = KalmanParams(dt=DT, noise_std=1e-3, q_d=1e3, steady=False)
    F, B, H, Q, R = p.matrices()
    rng = np.random.default_rng(3)
    x_ref, P_ref = np.zeros(3), np.eye(3)
    st = KalmanState(np.zeros((1, 3)), np.eye(3)[None])
    for k in range(300):
        y, a = rng.standard_normal() * 1e-2, math.sin(0.1 * k)
        # the textbook form, written out here
        K = P_ref @ H.T / (H @ P_ref @ H.T + R)
        x_ref = x_ref + (K * (y - H @ x_ref)).ravel()
        P_ref = (np.eye(3) - K @ H) @ P_ref
        x_ref = F @ x_ref + B * a
        P_ref = F @ P_ref @ F.T + Q
        st = kalman_step(st, [y], [a], p)
    assert np.allclose(st.x_hat[0], x_ref, rtol=1e-9, atol=1e-12)
    assert np.allclose(st.P[0], P_ref, rtol=1e-7, atol=1e-18)


def test_steady_state_gain_solves_the_riccati_equation_and_is_the_recursions_limit():
    p = KalmanParams(dt=DT, noise_std=2e-4, q_d=50.0)
    F, B, H, Q, R = p.matrices()
    K, P = steady_state_gain(F, H, Q, R)
    S = H @ P @ H.T + R
    resid = F @ P @ F.T - F @ P @ H.T @ np.linalg.inv(S) @ H @ P @ F.T + Q - P
    assert np.max(np.abs(resid)) < 1e-9 * np.max(np.abs(P))
    Pk = np.eye(3)                               # the Riccati recursion, iterated here
    for _ in range(20000):
        Kk = Pk @ H.T / (H @ Pk @ H.T + R)
        Pk = F @ (np.eye(3) - Kk @ H) @ Pk @ F.T + Q
    assert np.allclose(P, Pk, rtol=1e-6)
    assert np.allclose(K[:, 0], (Pk @ H.T / (H @ Pk @ H.T + R))[:, 0], rtol=1e-6)


def test_random_walk_covariance_is_the_exact_discretization():
    q_d = 7.0
    A = np.diag([1.0, 1.0], 1)
    G = np.array([[0.0], [0.0], [1.0]])
    # Van Loan: expm([[-A, G q G^T], [0, A^T]] dt) -> Q = Phi22^T Phi12
    M = np.block([[-A, q_d * G @ G.T], [np.zeros((3, 3)), A.T]]) * DT
    E = expm(M)
    Q_ref = E[3:, 3:].T @ E[:3, 3:]
    assert np.allclose(random_walk_covariance(DT, q_d), Q_ref, rtol=1e-9, atol=1e-30)
    F, B, H = triple_integrator(DT)
    assert np.allclose(F, expm(A * DT), rtol=1e-12)


def test_noise_variance_from_the_sensor():
    enc = Sensor.encoder(14, noise_std=1e-4)
    p = KalmanParams.from_sensor(enc, DT, q_d=10.0)
    assert p.R == pytest.approx(1e-8 + enc.step ** 2 / 12.0)
    assert KalmanParams(dt=DT, noise_std=0.0, q_d=1.0, quant_step=1e-3).R == 1e-6 / 12


@pytest.mark.parametrize("kw,needle", [({"noise_std": 0.0}, "R = 0"), ({"q_d": 0.0}, "q_d"),
                                       ({"noise_std": -1.0}, "-1"), ({"dt": 0.0}, "dt"),
                                       ({"q_d": "1"}, "'1'")])
def test_bad_kalman_settings_are_named(kw, needle):
    a = {"dt": DT, "noise_std": 1e-3, "q_d": 1.0, **kw}
    with pytest.raises(ParameterError) as exc:
        KalmanParams(**a)
    assert needle in str(exc.value)


@pytest.mark.parametrize("steady", [True, False])
def test_kalman_observer_estimates_a_constant_disturbance(xy, steady):
    d = np.array([0.8, -1.5])
    obs = KalmanObserver(xy, dt=DT, noise_std=1e-5, q_d=0.1, steady=steady)
    sd = math.sqrt(obs.P_ss[2, 2])               # the filter's own steady d_hat std
    assert sd < 0.05
    obs.reset(np.zeros(2))
    for q, u in linear_run(3000, d, 1e-5)[0]:
        est = obs.update(q, u)
    assert np.all(np.abs(est.d_hat - d) < 4.0 * sd)
    assert np.allclose(est.tau_d_hat, MASS * est.d_hat)


def test_the_ekf_is_the_kalman_filter_on_a_linear_model(xy):
    kw = dict(dt=DT, noise_std=1e-4, q_d=10.0)
    kf = KalmanObserver(xy, steady=False, **kw)
    ekf = ExtendedKalmanObserver(xy, **kw)
    kf.reset(np.zeros(2))
    ekf.reset(np.zeros(2))
    d = np.array([0.3, 0.2])
    for q, u in linear_run(500, d, 1e-4, seed=2)[0]:
        a, b = kf.update(q, u), ekf.update(q, u)
        assert np.allclose(a.q_hat, b.q_hat, rtol=0, atol=1e-12)
        assert np.allclose(a.v_hat, b.v_hat, rtol=0, atol=1e-9)
        assert np.allclose(a.d_hat, b.d_hat, rtol=0, atol=1e-6)
    n = 2
    for i in range(n):                    # the same per-joint covariance
        idx = [i, n + i, 2 * n + i]
        assert np.allclose(ekf.state.x.P[np.ix_(idx, idx)], kf.state.x.P[i], rtol=1e-8)


def test_ekf_on_an_arm_tracks_velocity_better_than_a_backward_difference():
    arm = hydrobs.load_robot("ur5")
    from hydrobs.plants import TorqueDrivenArm
    from hydrobs.sim import Controller, SensorSet, simulate

    class Hold(Controller):
        dt = DT

        def reset(self, t0, y0):
            self.obs = ExtendedKalmanObserver(arm, dt=DT, noise_std=1e-4, q_d=1e2)
            self.obs.reset(y0["q"])
            self.q_prev = np.array(y0["q"])

        def step(self, t, y):
            u = arm.nle(y["q"], np.zeros(6)) + 2.0 * np.sin(5 * t) * np.ones(6)
            est = self.obs.update(y["q"], u)
            fd = (y["q"] - self.q_prev) / DT
            self.q_prev = np.array(y["q"])
            return u, {"v_hat": est.v_hat, "v_fd": fd}

    res = simulate(TorqueDrivenArm(arm), Hold(), t_end=0.5, x0=np.r_[arm.neutral(), np.zeros(6)],
                   sensors=SensorSet({"q": Sensor(noise_std=1e-4)}, seed=1))
    v = res.x[:, 6:]
    k = res.t > 0.2
    err_ekf = np.sqrt(np.mean((res.logs["v_hat"][k] - v[k]) ** 2))
    err_fd = np.sqrt(np.mean((res.logs["v_fd"][k] - v[k]) ** 2))
    assert err_ekf < 0.5 * err_fd


# ------------------------------------------------------------------------- high-gain
def test_high_gain_steady_state_error_is_d_over_omega_squared(xy):
    """The plant at rest (u = -m d cancels the disturbance the observer does not know): the
    error settles at -A^-1 e_2 d = (d / omega^2, 2 d / omega)."""
    w, d = 200.0, np.array([2.0, -1.0])
    obs = HighGainObserver(xy, omega=w, dt=DT, method="zoh")
    obs.reset(np.zeros(2))
    for _ in range(2000):
        est = obs.update(np.zeros(2), -MASS * d)
    assert np.allclose(0.0 - est.q_hat, d / w ** 2, rtol=1e-9)
    assert np.allclose(0.0 - est.v_hat, 2 * d / w, rtol=1e-9)
    assert np.array_equal(est.d_hat, np.zeros(2))


def test_high_gain_zoh_step_is_the_exact_solution():
    w = 300.0
    A = high_gain_error_matrix(w)
    assert np.allclose(np.linalg.eigvals(A), [-w, -w], rtol=1e-6)
    st = HighGainState(np.array([0.1]), np.array([-0.2]))
    y, a = 0.05, 3.0
    nxt = high_gain_step(st, [y], [a], HighGainParams(omega=w, dt=DT, method="zoh"))
    # x' = A x + l y + e2 a with held inputs: x(dt) from the augmented exponential
    l = np.array([2 * w, w * w])
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2] = l * y + np.array([0.0, a])
    x = expm(M * DT) @ np.array([0.1, -0.2, 1.0])
    assert np.allclose([nxt.x1_hat[0], nxt.x2_hat[0]], x[:2], rtol=1e-10)
    eu = high_gain_step(st, [y], [a], HighGainParams(omega=w, dt=DT, method="euler"))
    e = y - 0.1
    assert eu.x1_hat[0] == pytest.approx(0.1 + DT * (-0.2 + 2 * w * e))
    assert eu.x2_hat[0] == pytest.approx(-0.2 + DT * (a + w * w * e))


def test_high_gain_stability_bound_with_euler_is_omega_dt_2():
    HighGainParams(omega=1.999 / DT, dt=DT)
    with pytest.raises(ParameterError, match=r"largest stable bandwidth .* omega = 2000 rad/s"):
        HighGainParams(omega=2.001 / DT, dt=DT)
    HighGainParams(omega=1e6, dt=DT, method="zoh")
