"""The observer classes on real models (ur5, hyq_leg): class form = pure form, the ABA known
acceleration, the momentum observer's identities and response, eq. 4.12, the matched observer,
and every bad input."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ModelError, NonFiniteError, ParameterError, ShapeError
from hydrobs.timesignals import Onset
from hydrobs.errors import ObserverStateError
from hydrobs.estimation import (ESMO, ESO, SMO, ESMOParams, ESMOState, ESOParams, ESOState,
                                MatchedDisturbanceObserver, MatchedDisturbanceParams,
                                MatchedState, MomentumObserver, MomentumObserverParams,
                                MomentumState, SMOParams, SMOState, contact_force,
                                contact_force_from_torque, esmo_step, eso_step,
                                estimate_contact_force, matched_disturbance_step,
                                momentum_observer_step, smo_step)
from hydrobs.estimation.discretization import binomial_gains


@pytest.fixture(scope="module")
def ur5():
    return hydrobs.load_robot("ur5")


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


def _sequence(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    q0 = 0.5 * (robot.q_min + robot.q_max) if np.all(np.isfinite(robot.q_max)) \
        else np.zeros(robot.nq)
    q0 = np.clip(q0, -2.0, 2.0)
    qs = q0 + 0.1 * np.cumsum(rng.normal(scale=0.01, size=(n, robot.nv)), axis=0)
    taus = robot.G(q0) + rng.normal(scale=1.0, size=(n, robot.nv))
    return q0, qs, taus


@pytest.mark.parametrize("name", ["ur5", "hyq_leg"])
def test_class_equals_pure_form(name, request):
    robot = request.getfixturevalue("ur5" if name == "ur5" else "leg")
    dt = 1e-3
    q0, qs, taus = _sequence(robot, 200)
    cases = [
        (ESO(robot, omega=150.0, dt=dt), ESOState,
         lambda s, q, a: eso_step(s, q, a, ESOParams(omega=150.0, dt=dt)), lambda s: s.x2_hat),
        (ESO(robot, omega=150.0, dt=dt, method="zoh"), ESOState,
         lambda s, q, a: eso_step(s, q, a, ESOParams(omega=150.0, dt=dt, method="zoh")),
         lambda s: s.x2_hat),
        (ESMO(robot, omega=80.0, eta=2.0, eps=0.01, dt=dt), ESMOState,
         lambda s, q, a: esmo_step(s, q, a, ESMOParams(omega=80.0, eta=2.0, dt=dt, eps=0.01)),
         lambda s: s.x2_hat),
        (ESMO(robot, omega=80.0, eta=2.0, dt=dt), ESMOState,
         lambda s, q, a: esmo_step(s, q, a, ESMOParams(omega=80.0, eta=2.0, dt=dt)),
         lambda s: s.x2_hat),
        (SMO(robot, omega=80.0, eta=2.0, dt=dt), SMOState,
         lambda s, q, a: smo_step(s, q, a, SMOParams(omega=80.0, eta=2.0, dt=dt,
                                                     tau_f=1 / 80.0)), lambda s: s.s2),
    ]
    for obs, State, step, vel in cases:
        obs.reset(q0)
        s = State(q0.copy(), np.zeros(robot.nv), np.zeros(robot.nv))
        for q, tau in zip(qs, taus):
            est = obs.update(q, tau)
            # the known acceleration f1 u + f2(q, v_hat) by ABA, computed independently here
            a = robot.forward_dynamics(q, vel(s), tau)
            s = step(s, q, a)
            np.testing.assert_array_equal(est.q_hat, s[0])
            np.testing.assert_array_equal(est.v_hat, s[1])
            np.testing.assert_array_equal(est.d_hat, s[2])
            np.testing.assert_allclose(est.tau_d_hat, robot.M(q) @ s[2], rtol=1e-12, atol=1e-12)


def test_known_acceleration_is_f1_u_plus_f2(ur5):
    """ABA gives M^-1 u - M^-1 (C v + G) (eq. 2.2) without forming M^-1."""
    rng = np.random.default_rng(3)
    q, v, u = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
    obs = ESO(ur5, omega=100.0, dt=1e-3)
    a = obs.known_acceleration(q, v, u)
    M = ur5.M(q)
    np.testing.assert_allclose(M @ a, u - ur5.C(q, v) @ v - ur5.G(q), rtol=1e-9, atol=1e-9)


def test_eso_on_ur5_estimates_constant_joint_torque(ur5):
    """Static ur5 held by a known torque plus an unknown constant tau_d: the ESO's tau_d_hat
    converges to tau_d (true plant integrated by hydrobs.simulate)."""
    from hydrobs.plants.arm import JointTorqueSignal, TorqueDrivenArm
    from hydrobs.sim import Controller, simulate

    tau_d = np.array([2.0, -3.0, 1.5, 0.5, -0.4, 0.2])
    plant = TorqueDrivenArm(ur5, JointTorqueSignal(Onset(tuple(tau_d), t_on=0.05)))
    q_ref = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])

    class PD(Controller):
        dt = 1e-3

        def reset(self, t0, y0):
            self.obs = ESO(ur5, omega=150.0, dt=self.dt)
            self.obs.reset(y0["q"])

        def step(self, t, y):
            est = self.obs.current
            u = ur5.G(y["q"]) + ur5.M(y["q"]) @ (100.0 * (q_ref - y["q"]) - 20.0 * est.v_hat)
            self.obs.update(y["q"], u)
            return u, {"tau_d_hat": est.tau_d_hat}

    x0 = np.concatenate([q_ref, np.zeros(6)])
    res = simulate(plant, PD(), t_end=0.3, x0=x0)
    tdh = res.logs["tau_d_hat"]
    np.testing.assert_allclose(tdh[-1], tau_d, rtol=2e-2, atol=2e-2)
    np.testing.assert_allclose(res.truth["tau_d"][-1], tau_d)


def test_Mdot_equals_C_plus_CT(ur5):
    """The identity behind the momentum observer: dM/dt = C + C^T (finite difference)."""
    rng = np.random.default_rng(5)
    q, v = rng.normal(size=6), rng.normal(size=6)
    h = 1e-6
    Mdot = (ur5.M(q + h * v) - ur5.M(q - h * v)) / (2 * h)
    C = ur5.C(q, v)
    np.testing.assert_allclose(Mdot, C + C.T, atol=1e-7)


def test_momentum_observer_first_order_response(ur5):
    """With the true velocity, r obeys r' = K_O (tau_d - r): after a step of tau_d at t_on,
    r(t) = tau_d (1 - exp(-K_O (t - t_on))) (to O(dt) from the discretization)."""
    from hydrobs.plants.arm import JointTorqueSignal, TorqueDrivenArm
    from hydrobs.sim import Controller, simulate

    tau_d = np.array([2.0, -3.0, 1.5, 0.5, -0.4, 0.2])
    t_on, K = 0.05, 40.0
    plant = TorqueDrivenArm(ur5, JointTorqueSignal(Onset(tuple(tau_d), t_on=t_on)), measure_velocity=True)
    q_ref = np.array([0.0, -1.2, 1.0, -0.5, 0.3, 0.0])

    class PD(Controller):
        dt = 1e-3

        def reset(self, t0, y0):
            self.mo = MomentumObserver(ur5, K_O=K, dt=self.dt)
            self.mo.reset((y0["q"], y0["v"]))

        def step(self, t, y):
            u = ur5.G(y["q"]) + ur5.M(y["q"]) @ (100.0 * (q_ref - y["q"]) - 20.0 * y["v"])
            est = self.mo.update((y["q"], y["v"]), u)
            return u, {"r": est.tau_d_hat}

    res = simulate(plant, PD(), t_end=0.25, x0=np.concatenate([q_ref, np.zeros(6)]))
    t = res.t
    expected = np.where(t[:, None] >= t_on, 1 - np.exp(-K * np.clip(t - t_on, 0, None))[:, None],
                        0.0) * tau_d
    np.testing.assert_allclose(res.logs["r"], expected, atol=0.05 * np.abs(tau_d).max())
    np.testing.assert_allclose(res.logs["r"][-1], tau_d, rtol=1e-2, atol=1e-3)


def test_momentum_observer_class_equals_pure(leg):
    q0, qs, taus = _sequence(leg, 100)
    rng = np.random.default_rng(2)
    vs = rng.normal(size=qs.shape)
    mo = MomentumObserver(leg, K_O=[30.0, 50.0], dt=1e-3)
    mo.reset((q0, vs[0]))
    params = MomentumObserverParams(K_O=(30.0, 50.0), dt=1e-3)
    s = MomentumState(leg.M(q0) @ vs[0], np.zeros(2))
    for q, tau, v in zip(qs, taus, vs):
        est = mo.update((q, v), tau)
        beta = leg.G(q) - leg.C(q, v).T @ v
        s = momentum_observer_step(s, leg.M(q) @ v, tau - beta, params)
        np.testing.assert_array_equal(est.tau_d_hat, s.r)
        np.testing.assert_allclose(leg.M(q) @ est.d_hat, s.r, atol=1e-12)


def test_contact_force_square_and_redundant(leg, ur5):
    """Eq. 4.12: exact recovery F_c_hat = F on the leg (J 2x2) from d = M^-1 J^T F; on ur5
    (J 3x6) the least-squares solution recovers a force that is really of the form J^T F, and
    for a general torque it satisfies the normal equations J (J^T F - tau) = 0."""
    F = np.array([10.0, -20.0])
    q = np.array([-0.2, 1.4])
    d = np.linalg.solve(leg.M(q), leg.task_jacobian(q).T @ F)
    np.testing.assert_allclose(estimate_contact_force(leg, q, d), F, rtol=1e-10)
    np.testing.assert_allclose(contact_force(leg.task_jacobian(q), leg.M(q), d), F, rtol=1e-10)
    qu = np.array([0.1, -1.0, 1.2, -0.6, 0.4, 0.2])
    J = ur5.task_jacobian(qu)
    F3 = np.array([5.0, -2.0, 8.0])
    d3 = np.linalg.solve(ur5.M(qu), J.T @ F3)
    np.testing.assert_allclose(estimate_contact_force(ur5, qu, d3), F3, rtol=1e-9)
    tau = np.random.default_rng(1).normal(size=6)
    Fls = contact_force_from_torque(J, tau)
    np.testing.assert_allclose(J @ (J.T @ Fls - tau), 0.0, atol=1e-10)
    # consistent with the plant's f_ext convention (force acting on the robot)
    a_f = leg.forward_dynamics(q, np.zeros(2), np.zeros(2), f_ext=F)
    a_0 = leg.forward_dynamics(q, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(estimate_contact_force(leg, q, a_f - a_0), F, rtol=1e-8)
    with pytest.raises(ShapeError):
        contact_force(J, ur5.M(qu), np.zeros(5))
    with pytest.raises(ShapeError):
        contact_force(np.zeros(3), ur5.M(qu), d3)


def test_matched_observer_step_response_and_class():
    """Eq. 3.22 / 4.11 on a measured channel y' = b + x5: after a step of x5 the error is
    x5 (1 + w t) exp(-w t) (double pole at -w); class with known_rate = pure form."""
    w, dt, x5 = 100.0, 1e-5, 3.0e3
    n = int(0.1 / dt)
    st = MatchedState(np.zeros(1), np.zeros(1))
    b = lambda t: np.array([50.0 * np.cos(t)])      # noqa: E731  known rate
    y_of_t = lambda t: np.array([50.0 * np.sin(t) + x5 * t])  # noqa: E731
    obs = MatchedDisturbanceObserver(omega=w, dt=dt, n=1, known_rate=b)
    obs.reset(y_of_t(0.0))
    params = MatchedDisturbanceParams(omega=w, dt=dt)
    err = []
    for k in range(n):
        t = k * dt
        err.append(x5 - st.x5_hat[0])
        st_c = obs.update(y_of_t(t), t)
        st = matched_disturbance_step(st, y_of_t(t), b(t), params)
        np.testing.assert_array_equal(st_c.x5_hat, st.x5_hat)
    t = np.arange(n) * dt
    np.testing.assert_allclose(err, x5 * (1 + w * t) * np.exp(-w * t), atol=2e-3 * x5)
    assert np.array_equal(binomial_gains(2, w), [2 * w, w * w])


@pytest.mark.parametrize("make", [
    lambda r: ESO(r, omega=100.0, dt=1e-3),
    lambda r: ESMO(r, omega=100.0, eta=1.0, dt=1e-3),
    lambda r: SMO(r, omega=100.0, eta=1.0, dt=1e-3),
])
def test_update_rejects_bad_input(make, leg):
    obs = make(leg)
    with pytest.raises(ObserverStateError, match="reset"):
        obs.update([0.0, 1.0], [0.0, 0.0])
    with pytest.raises(ShapeError):
        obs.reset([0.0, 1.0, 2.0])
    with pytest.raises(NonFiniteError):
        obs.reset([0.0, np.inf])
    obs.reset([0.0, 1.0])
    with pytest.raises(NonFiniteError):
        obs.update([np.nan, 1.0], [0.0, 0.0])
    with pytest.raises(NonFiniteError):
        obs.update([0.0, 1.0], [0.0, np.inf])
    with pytest.raises(ShapeError):
        obs.update([0.0, 1.0, 2.0], [0.0, 0.0])
    with pytest.raises(ShapeError):
        obs.update([0.0, 1.0], [[0.0, 0.0]])
    with pytest.raises(ShapeError):
        obs.reset([0.0, 1.0], v0=[0.0])


def test_bad_gains_and_models(leg):
    with pytest.raises(ParameterError):
        ESO(leg, omega=-1.0, dt=1e-3)
    with pytest.raises(ParameterError):
        ESO(leg, omega=3000.0, dt=1e-3)
    with pytest.raises(ParameterError):
        ESMO(leg, omega=100.0, eta=0.0, dt=1e-3)
    with pytest.raises(TypeError, match="dt"):
        ESMO(leg, omega=100.0, eta=1.0)                  # no dt: a required keyword
    with pytest.raises(ParameterError):
        SMO(leg, omega=100.0, eta=-1.0, dt=1e-3)
    with pytest.raises(ParameterError):
        MomentumObserver(leg, K_O=0.0, dt=1e-3)
    with pytest.raises(ParameterError):
        MomentumObserver(leg, K_O=[10.0, 10.0, 10.0], dt=1e-3)
    with pytest.raises(ParameterError):
        MomentumObserver(leg, K_O=2500.0, dt=1e-3)
    with pytest.raises(ParameterError):
        MatchedDisturbanceObserver(omega=0.0, dt=1e-3, n=2)
    with pytest.raises(ParameterError):
        MatchedDisturbanceObserver(omega=100.0, dt=1e-3, n=0)
    with pytest.raises(ParameterError):
        MatchedDisturbanceObserver(omega=2500.0, dt=1e-3, n=2)
    m = MatchedDisturbanceObserver(omega=100.0, dt=1e-3, n=2)
    m.reset([0.0, 0.0])
    with pytest.raises(ParameterError):
        m.update([0.0, 0.0])                             # neither b_known nor known_rate
    with pytest.raises(NonFiniteError):
        m.update([0.0, np.nan], [0.0, 0.0])
    with pytest.raises(ShapeError):
        m.update([0.0, 0.0], [0.0])
    mo = MomentumObserver(leg, K_O=10.0, dt=1e-3)
    mo.reset(([0.0, 1.0], [0.0, 0.0]))
    with pytest.raises(NonFiniteError):
        mo.update(([0.0, 1.0], [np.nan, 0.0]), [0.0, 0.0])
    with pytest.raises(ShapeError):
        mo.update(([0.0, 1.0], [0.0]), [0.0, 0.0])
    fake = SimpleNamespace(nq=7, nv=6, forward_dynamics=None, M=None, name="free")
    with pytest.raises(ModelError, match="nq = 7 != nv = 6"):
        ESO(fake, omega=100.0, dt=1e-3)
    with pytest.raises(ModelError):
        ESO(object(), omega=100.0, dt=1e-3)
