"""Chapter 5 laws: task frame (5.13-5.14), decoupled law (5.15-5.16), BLF (5.19), (5.41), (5.40)."""

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators import presets
from hydrobs.control.contouring_blf import (BarrierTerm, BLFContouringController, PrescribedBound,
                                            blf_normal_law, tangential_angular_pd)
from hydrobs.control.dcc import backstepping_normal_law
from hydrobs.control.pd_ccc import contouring_joint_error
from hydrobs.control.task_frame import TaskFrame, decoupled_input, task_transform
from hydrobs.errors import ParameterError
from hydrobs.plants.excavator import ForceDrivenExcavator
from hydrobs.timesignals import Onset


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("mini_excavator")


@pytest.mark.parametrize("theta", [0.0, math.pi / 4, -0.3, 2.0])
def test_T_orthogonal_and_separates_normal_error(theta):
    T = task_transform(theta)
    assert np.allclose(T @ T.T, np.eye(3), atol=1e-15)
    assert np.allclose(T, T.T)                       # T^-1 = T
    frame = TaskFrame(theta)
    n, t = frame.normal, frame.tangent
    assert abs(n @ t) < 1e-15
    # tangent is the direction of the line (5.36): (x - x0) sin th - (y - y0) cos th = 0
    assert abs(t[0] * math.sin(theta) - t[1] * math.cos(theta)) < 1e-15
    r = np.array([1.3, -0.4, 0.7])
    r_d = r + np.array([*(0.0123 * n), 0.0])         # purely normal error
    eps = frame.errors(r_d, r)
    assert eps[0] == pytest.approx(0.0123, abs=1e-15)
    assert abs(eps[1]) < 1e-15 and abs(eps[2]) < 1e-15
    r_d2 = r + np.array([*(0.02 * t), 0.1])          # tangential + orientation only
    eps2 = frame.errors(r_d2, r)
    assert abs(eps2[0]) < 1e-15 and eps2[1] == pytest.approx(0.02) and eps2[2] == pytest.approx(0.1)
    assert np.allclose(frame.to_cartesian(eps2), r_d2 - r, atol=1e-15)


@pytest.mark.parametrize("with_load", [False, True])
def test_decoupled_law_gives_eps_ddot_equal_u3(robot, with_load):
    """Perfect model and estimates: (5.15) into (5.9) gives eps_ddot = u3 (5.16)."""
    linkage = presets.excavator_linkage()
    load = Onset((-300.0, -100.0, -300.0), t_on=0.0) if with_load else None
    plant = ForceDrivenExcavator(robot, linkage, damping=(800.0, 1000.0, 1200.0), load=load)
    rng = np.random.default_rng(5)
    theta = 0.4
    T = task_transform(theta)
    for _ in range(5):
        q = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-1.9, -1.2), rng.uniform(2.4, 3.4)])
        v = rng.normal(0, 0.3, 3)
        u3 = rng.normal(0, 20.0, 3)
        rdd_d = rng.normal(0, 2.0, 3)
        tau_f = plant.lumped_disturbance(0.0, q, v)            # the true lumped disturbance
        u = decoupled_input(robot.M(q), robot.nle(q, v), tau_f, robot.task_jacobian(q),
                            robot.task_jacobian_dot_v(q, v), T, u3, rdd_d, linkage.jacobian(q))
        qdd = plant.deriv(0.0, np.concatenate((q, v)), u)[3:]
        rdd = robot.task_jacobian(q) @ qdd + robot.task_jacobian_dot_v(q, v)
        eps_ddot = T @ (rdd_d - rdd)
        assert np.allclose(eps_ddot, u3, rtol=0, atol=1e-8 * (1 + np.abs(u3).max()))
        # without the disturbance feedforward the loop is NOT eps_ddot = u3 (the test can fail)
        u_bad = decoupled_input(robot.M(q), robot.nle(q, v), 0 * tau_f, robot.task_jacobian(q),
                                robot.task_jacobian_dot_v(q, v), T, u3, rdd_d,
                                linkage.jacobian(q))
        qdd_b = plant.deriv(0.0, np.concatenate((q, v)), u_bad)[3:]
        e_b = T @ (rdd_d - robot.task_jacobian(q) @ qdd_b - robot.task_jacobian_dot_v(q, v))
        assert np.abs(e_b - u3).max() > 1e-3


def test_prescribed_bound_derivatives():
    b = PrescribedBound()
    assert b.value(0.0) == pytest.approx(0.2)
    assert b.value(100.0) == pytest.approx(0.005)
    h = 1e-6
    for t in (0.0, 0.3, 1.7):
        k, kd, kdd = b.derivatives(t)
        assert kd == pytest.approx((b.value(t + h) - b.value(t - h)) / (2 * h), rel=1e-7)
        assert kdd == pytest.approx((b.derivatives(t + h)[1] - b.derivatives(t - h)[1]) / (2 * h),
                                    rel=1e-6)


def test_blf_alpha_dot_matches_finite_difference():
    """alpha_dot of (5.19) (with lambda_n_dot) equals d/dt alpha along a trajectory."""
    b = PrescribedBound()
    bar = BarrierTerm()
    eps = lambda t: 0.01 * math.sin(3 * t) + 0.002     # noqa: E731
    eps_dot = lambda t: 0.03 * math.cos(3 * t)         # noqa: E731
    h = 1e-6
    for t in (0.05, 0.4, 1.1):
        r = blf_normal_law(t, eps(t), eps_dot(t), b, 120.0, 150.0, 0.1, bar)
        a_p = blf_normal_law(t + h, eps(t + h), eps_dot(t + h), b, 120.0, 150.0, 0.1, bar).alpha
        a_m = blf_normal_law(t - h, eps(t - h), eps_dot(t - h), b, 120.0, 150.0, 0.1, bar).alpha
        assert r.alpha_dot == pytest.approx((a_p - a_m) / (2 * h), rel=1e-6)
        lam = math.sqrt((b.derivatives(t)[1] / b.derivatives(t)[0]) ** 2 + 0.1)
        assert r.lambda_n == pytest.approx(lam)
        # (5.19) assembled: alpha_dot - eps/(k^2 - eps^2) + k2 z
        k = b.value(t)
        assert r.u3n == pytest.approx(r.alpha_dot - eps(t) / (k * k - eps(t) ** 2)
                                      + 150.0 * (r.alpha - eps_dot(t)))


def test_blf_keeps_double_integrator_inside_bound():
    """Continuous-time check of Theorem 2 on eps_ddot = u3n + d (fine RK4 steps)."""
    b = PrescribedBound()
    bar = BarrierTerm()
    d = lambda t: 50.0 if t > 0.5 else 0.0             # noqa: E731  step disturbance [m/s^2]

    def f(t, s):
        return np.array([s[1], blf_normal_law(t, s[0], s[1], b, 120, 150, 0.1, bar).u3n + d(t)])
    s, t, h = np.array([0.15, 0.0]), 0.0, 2e-5
    worst = 0.0
    while t < 1.0:
        k1 = f(t, s); k2 = f(t + h / 2, s + h / 2 * k1)
        k3 = f(t + h / 2, s + h / 2 * k2); k4 = f(t + h, s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
        worst = max(worst, abs(s[0]) / b.value(t))
    assert worst < 1.0
    # quasi-steady error under the constant d: eps (1/(k^2 - eps^2) + k2 (k1 + lambda)) = d
    from scipy.optimize import brentq
    k = b.value(1.0)
    lam = blf_normal_law(1.0, 0.0, 0.0, b, 120, 150, 0.1, bar).lambda_n
    e_ss = brentq(lambda e: e * (1 / (k * k - e * e) + 150 * (120 + lam)) - 50.0, 0, 0.999 * k)
    assert s[0] == pytest.approx(e_ss, rel=0.03)


def test_barrier_guard():
    lit = BarrierTerm()
    clip = BarrierTerm(guard="clip", rho=0.9)
    k = 0.005
    assert lit(0.002, k) == pytest.approx(0.002 / (k * k - 0.002 ** 2))
    assert clip(0.002, k) == lit(0.002, k)                  # inside rho k: identical
    # outside the bound the printed term changes sign (pushes outward); the clipped one does not
    assert lit(0.006, k) < 0 < clip(0.006, k)
    assert clip(0.006, k) == pytest.approx(clip(0.9 * k, k))
    assert BarrierTerm(weight=2.0)(0.002, k) == pytest.approx(2 * lit(0.002, k))
    with pytest.raises(ParameterError):
        BarrierTerm(guard="tanh")
    with pytest.raises(ParameterError):
        BarrierTerm(weight=-1.0)


def test_backstepping_law_541_linear_coefficients():
    k1, k2 = 120.0, 150.0
    a = backstepping_normal_law(1.0, 0.0, k1, k2).u3n
    b = backstepping_normal_law(0.0, 1.0, k1, k2).u3n
    # eps_ddot = -(k1 k2 + 1) eps - (k1 + k2) eps_dot
    assert a == pytest.approx(-(k1 * k2 + 1.0))
    assert b == pytest.approx(-(k1 + k2))
    assert tangential_angular_pd(1.0, 0.0, 5000, 500) == -5000
    assert tangential_angular_pd(0.0, 1.0, 5000, 500) == -500


def test_pd_ccc_contouring_joint_error_maps_back_to_normal(robot):
    q = np.array([-0.1, -1.6, 3.0])
    J = robot.task_jacobian(q)
    T = task_transform(0.7)
    eps_q = contouring_joint_error(0.004, J, T)
    # J eps_q is the Cartesian normal error eps_n n: in the task frame [eps_n, 0, 0]
    assert np.allclose(T @ (J @ eps_q), [0.004, 0.0, 0.0], atol=1e-15)


def test_start_outside_barrier_raises(robot):
    from hydrobs.scenarios.ch5 import build_case, make_controller
    from hydrobs.sim import simulate
    s = build_case("case1", eps_n0=-0.25, t_end=0.01)
    c = make_controller(s, "Proposed controller")
    with pytest.raises(ParameterError, match="outside the barrier"):
        c.reset(0.0, s.plant.measure(0.0, s.x0))
    with pytest.raises(ParameterError, match="outside the barrier"):
        simulate(s.plant, c, t_end=0.01, x0=s.x0)
    # the same start is fine for the controllers without a barrier
    make_controller(s, "ESO-DCC").reset(0.0, s.plant.measure(0.0, s.x0))


def test_controller_rejects_bad_parameters(robot):
    from hydrobs.scenarios.ch5 import build_case
    s = build_case("case1", t_end=0.01)
    with pytest.raises(ParameterError, match="unstable"):
        BLFContouringController(robot, s.linkage, s.reference, 0.0, omega_e=2500.0)
    with pytest.raises(ParameterError):
        PrescribedBound(k_0=0.001, k_inf=0.005)


# ------------------------------------------------------------------ the compiled ticks
@pytest.mark.parametrize("name", ["Proposed controller", "ESO-DCC", "DCC", "PD-CCC"])
def test_tick_equals_the_readable_laws(name):
    """One period of each compiled controller against the readable laws (decoupled_input,
    blf_normal_law / backstepping_normal_law, the ESO step, contouring_joint_error,
    pd_ccc_torque, the filtered difference) at a state off the reference."""
    from hydrobs.estimation.eso import ESOParams, ESOState, eso_step
    from hydrobs.estimation.filtered_difference import filtered_difference_step
    from hydrobs.control.pd_ccc import pd_ccc_torque
    from hydrobs.scenarios.ch5 import build_case, make_controller
    s = build_case("case2", t_end=0.01)
    c = make_controller(s, name)
    robot, T, g = s.robot, task_transform(s.case.theta), c.gains
    q0 = s.x0[:3]
    c.reset(0.0, {"q": q0})
    rng = np.random.default_rng(3)
    if name != "PD-CCC" and c.velocity == "eso":
        c._X[0:9] = np.concatenate((q0 + rng.normal(0, 1e-3, 3), rng.normal(0, .2, 3),
                                    rng.normal(0, 5.0, 3)))
    X0 = c._X.copy()
    t = 1.3
    q = q0 + rng.normal(0, 2e-3, 3)
    u, logs = c.step(t, {"q": q})
    ref = s.reference(t)
    J = robot.task_jacobian(q)
    if name == "PD-CCC":
        v = filtered_difference_step(X0[3:6], q, X0[0:3], c.dt, c.velocity_filter)
    elif c.velocity == "difference":
        v = filtered_difference_step(X0[12:15], q, X0[9:12], c.dt, c.velocity_filter)
    else:
        v = X0[3:6]
    eps = T @ (ref.r - robot.task_pose(q))
    eps_dot = T @ (ref.rd - J @ v)
    np.testing.assert_allclose(logs["eps"], eps, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(logs["eps_dot"], eps_dot, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(logs["v_hat"], v, rtol=1e-14, atol=1e-15)
    if name == "PD-CCC":
        eps_q = contouring_joint_error(eps[0], J, T)
        tau = pd_ccc_torque(ref.q, q, ref.qd - v, eps_q, c.gains)
        np.testing.assert_allclose(u, np.linalg.solve(s.linkage.jacobian(q).T, tau), rtol=1e-9)
        return
    if name == "Proposed controller":
        u3n = blf_normal_law(t, eps[0], eps_dot[0], c.bound, g.k1, g.k2, c.beta, c.barrier).u3n
    else:
        u3n = backstepping_normal_law(eps[0], eps_dot[0], g.k1, g.k2).u3n
    u3 = np.array([u3n, tangential_angular_pd(eps[1], eps_dot[1], g.k_pt, g.k_dt),
                   tangential_angular_pd(eps[2], eps_dot[2], g.k_pphi, g.k_dphi)])
    np.testing.assert_allclose(logs["u3"], u3, rtol=1e-9, atol=1e-9)
    M, nle = robot.M(q), robot.nle(q, v)
    tau_f_hat = -M @ X0[6:9] if c.compensate else np.zeros(3)
    J_a = s.linkage.jacobian(q)
    u_ref = decoupled_input(M, nle, tau_f_hat, J, robot.task_jacobian_dot_v(q, v), T, u3,
                            ref.rdd, J_a)
    np.testing.assert_allclose(u, u_ref, rtol=1e-9)
    if c.velocity == "eso":
        a = np.linalg.solve(M, J_a.T @ np.clip(u_ref, -c.force_limits, c.force_limits) - nle)
        e = eso_step(ESOState(X0[0:3], X0[3:6], X0[6:9]), q, a,
                     ESOParams(omega=c.omega_e, dt=c.dt))
        np.testing.assert_allclose(c._X[0:9], np.concatenate(e), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ["Proposed controller", "DCC", "PD-CCC"])
def test_compiled_ticks_equal_their_python_form(name):
    from hydrobs import _jit
    from hydrobs.control import contouring_blf, pd_ccc
    from hydrobs.scenarios.ch5 import build_case, make_controller, run_one
    if not _jit.jit_enabled():
        pytest.skip("numba not available or HYDROBS_JIT=0")
    s = build_case("case1", t_end=0.03)
    res = run_one(s, name, t_end=0.03)
    runs = []
    for compiled in (True, False):
        c = make_controller(s, name)
        c.reset(0.0, {"q": res.y["q"][0]})
        if not compiled:
            if name == "PD-CCC":
                c._tick = pd_ccc.pd_ccc_tick.py_func
            else:
                c._tick = contouring_blf.contouring_tick.py_func
                c._pre = contouring_blf.difference_estimates.py_func
        runs.append([c.step(float(t), {"q": q}) for t, q in zip(res.t, res.y["q"])])
    for (u1, l1), (u2, l2) in zip(*runs):
        assert np.array_equal(u1, u2)
        for k in l1:
            assert np.array_equal(l1[k], l2[k]), k
    np.testing.assert_array_equal(np.array([u for u, _ in runs[0]]), res.u_cmd)


def test_custom_normal_law_runs_in_python():
    """A subclass with its own normal_law: the law is called from Python between two kernel
    calls; with the backstepping law it reproduces ESO-DCC."""
    from hydrobs.control.dcc import ESODCCController
    from hydrobs.scenarios.ch5 import build_case, make_controller

    class MyLaw(ESODCCController):
        calls = 0

        def normal_law(self, t, eps_n, eps_n_dot):
            MyLaw.calls += 1
            r = backstepping_normal_law(eps_n, eps_n_dot, self.gains.k1, self.gains.k2)
            return r.u3n, {"alpha": r.alpha, "z": r.z, "barrier": 0.0, "lambda_n": 0.0}

    s = build_case("case1", t_end=0.01)
    ref = make_controller(s, "ESO-DCC")
    mine = MyLaw(s.robot.copy(), s.linkage, s.reference, s.case.theta, bound=s.bound)
    y = {"q": s.x0[:3]}
    for c in (ref, mine):
        c.reset(0.0, y)
    for t in (0.0, 0.001, 0.002):
        (u1, l1), (u2, l2) = ref.step(t, y), mine.step(t, y)
        np.testing.assert_allclose(u1, u2, rtol=1e-12)
        assert l1.keys() == l2.keys()
    assert MyLaw.calls == 3


@pytest.mark.parametrize("name", ["Proposed controller", "DCC", "PD-CCC"])
def test_copies_run_like_the_original(name):
    """A deep copy or a pickle round trip of a running controller continues exactly as the
    original (its own Pinocchio data, views and compiled entry points rebuilt)."""
    import copy
    import pickle
    from hydrobs.scenarios.ch5 import build_case, make_controller
    s = build_case("case1", t_end=0.01)
    c = make_controller(s, name)
    y = {"q": s.x0[:3]}
    c.reset(0.0, y)
    c.step(0.0, y)
    twins = [copy.deepcopy(c), pickle.loads(pickle.dumps(c))]
    y2 = {"q": s.x0[:3] + np.array([1e-4, -2e-4, 3e-4])}
    u, logs = c.step(0.001, y2)
    for tw in twins:
        u2, logs2 = tw.step(0.001, y2)
        assert np.array_equal(u, u2)
        for k in logs:
            assert np.array_equal(logs[k], logs2[k]), k
