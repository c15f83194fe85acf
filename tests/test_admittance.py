"""Chapter-4 inner loop (eq. 4.15): identities that fail when the law is wrong."""

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators, hyq_cylinder_friction
from hydrobs.control.admittance import (AdmittanceControllerParams, BacksteppingGains,
                                        ConstantReference, PiecewiseLinearReference,
                                        alpha2_directional_derivative, inner_loop,
                                        valve_command)
from hydrobs.control.admittance_filter import AdmittanceFilter, AdmittanceParams
from hydrobs.errors import ParameterError
from hydrobs.estimation.contact_force import contact_force
from hydrobs.plants.hydraulic_leg import HydraulicLeg


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg"), hyq_actuators(4)


def _state(rng):
    q = np.array([-0.55, 1.1]) + rng.uniform(-0.2, 0.2, 2)
    v = rng.uniform(-0.5, 0.5, 2)
    x4 = rng.uniform(-20, 20, 2)
    e_d = rng.uniform(-0.02, 0.02, 2)
    e_d_dot = rng.uniform(-0.1, 0.1, 2)
    return q, v, x4, e_d, e_d_dot


def test_alpha2_makes_task_acceleration_follow_the_backstepping_target(leg):
    """With x3 = alpha2, exact velocity and x4_hat = the true lumped term, the plant's foot
    acceleration J q'' + J' q' equals alpha1' - k2 z2 (eq. 4.15), friction measured by the load
    cell (x3 - F) included."""
    robot, act = leg
    rng = np.random.default_rng(1)
    gains = BacksteppingGains(200, 200, 200)
    adm = AdmittanceParams.thesis()
    F_c = np.array([7.0, -4.0])
    fric = hyq_cylinder_friction(4)
    ref = PiecewiseLinearReference([0, 1], [[0.0, -0.595], [0.03, -0.62]], blend=0.2)
    for _ in range(5):
        q, v, _, e_d, e_d_dot = _state(rng)
        t = 0.5
        M = robot.M(q)
        J = robot.task_jacobian(q)
        x4 = np.linalg.solve(M, J.T @ F_c)           # x4 = M^-1 J^T F_c (no other tau_d)
        il = inner_loop(robot, act, adm, gains, ref, t, q, v, x4, e_d, e_d_dot)
        Ja = act.jacobian(q)
        F_a = fric.force(Ja * v)
        x3 = il.alpha2_model + F_a                   # alpha2 = (x3 - F) + model part
        F = x3 - F_a                                 # load cell
        tau = Ja * F + J.T @ F_c
        qdd = robot.forward_dynamics(q, v, tau)
        p_dd = J @ qdd + robot.task_jacobian_dot_v(q, v)
        alpha1_dot = il.p_c_ddot - gains.k1 * (J @ v - il.p_c_dot)
        np.testing.assert_allclose(p_dd, alpha1_dot - gains.k2 * il.z2, rtol=1e-9, atol=1e-9)
        # and the contact-force estimate of eq. 4.12 returns F_c, as the estimation
        # engineer's contact_force core does
        np.testing.assert_allclose(il.F_c_hat, F_c, rtol=1e-10)
        np.testing.assert_allclose(il.F_c_hat, contact_force(J, M, x4), rtol=1e-12)
        # p_c'' = p_d'' + e_d'' with eq. 4.13
        e_dd = np.linalg.solve(adm.M_d, F_c - adm.C_d @ e_d_dot - adm.K_d @ e_d)
        np.testing.assert_allclose(il.p_c_ddot - ref(t)[2], e_dd, rtol=1e-12)


def test_alpha2_derivative_matches_trajectory_derivative(leg):
    """The central directional derivative equals d/dt alpha2 along a smooth state trajectory
    s(t) = s0 + s1 t + s2 t^2 / 2 (compared with a Richardson-extrapolated difference of the
    composite function, computed independently)."""
    robot, act = leg
    rng = np.random.default_rng(2)
    gains = BacksteppingGains()
    adm = AdmittanceParams.thesis()
    ref = PiecewiseLinearReference([0, 1], [[0.0, -0.595], [0.03, -0.62]], blend=0.3)
    s0 = _state(rng)
    s1 = tuple(rng.uniform(-1, 1, 2) * sc for sc in (0.5, 5.0, 200.0, 0.1, 1.0))
    s2 = tuple(rng.uniform(-1, 1, 2) * sc for sc in (5.0, 50.0, 2000.0, 1.0, 10.0))
    t0 = 0.45

    def a2(tau):
        st = [a + b * tau + 0.5 * c * tau * tau for a, b, c in zip(s0, s1, s2)]
        return inner_loop(robot, act, adm, gains, ref, t0 + tau, *st).alpha2_model

    def cd(h):
        return (a2(h) - a2(-h)) / (2 * h)

    h = 1e-3
    rich = (4 * cd(h / 2) - cd(h)) / 3
    ours = alpha2_directional_derivative(robot, act, adm, gains, ref, t0, s0, s1, 1e-5)
    np.testing.assert_allclose(ours, rich, rtol=1e-5, atol=1e-3)
    # the derivative is not trivially small: it would catch a dropped term
    assert np.max(np.abs(ours)) > 10.0


def test_valve_command_gives_the_commanded_force_rate(leg):
    """u = (f2 - x5 + alpha2' - k3 z3)/f1 makes the true x3' equal to the target when the
    matched disturbance is known: checked against the plant's pressure dynamics for both
    valve branches."""
    robot, act = leg
    plant = HydraulicLeg(robot, act)
    rng = np.random.default_rng(3)
    for target in (4.0e4, -4.0e4, 2.0e3, -7.0e3):
        q = np.array([-0.5, 1.2])
        v = rng.uniform(-0.3, 0.3, 2)
        P1 = np.array([80e5, 60e5])
        P2 = np.array([70e5, 90e5])
        _, f2, _ = act.control_terms(q, v, P1, P2, np.ones(2))
        num = f2 + target
        u, f1, f2b = valve_command(num, q, v, P1, P2, act)
        assert np.all(np.sign(u) == np.sign(num))
        x = np.concatenate((q, v, P1, P2))
        xd = plant.deriv(0.0, x, u)
        x3_dot = act.A1 * xd[4:6] - act.A2 * xd[6:8]
        # no leakage, no w: x3' = f1 u - f2 (C0 leakage is inside f2)
        np.testing.assert_allclose(x3_dot, target, rtol=1e-9, atol=1e-6)


def test_references_and_derivatives():
    r = PiecewiseLinearReference([0, 2, 5], [[0, -0.595], [0, -0.595], [0, -0.655]], blend=0.1)
    h = 1e-6
    for t in np.linspace(0, 6, 121):
        p1, v1, a1 = r(t + h)
        p0, v0, a0 = r(t - h)
        np.testing.assert_allclose((p1 - p0) / (2 * h), r(t)[1], atol=1e-8)
        np.testing.assert_allclose((v1 - v0) / (2 * h), r(t)[2], atol=1e-6)
    np.testing.assert_allclose(r(3.5)[0], [0, -0.625], atol=1e-15)
    np.testing.assert_allclose(r(3.5)[1], [0, -0.02], atol=1e-15)
    np.testing.assert_allclose(r(7.0)[0], [0, -0.655], atol=1e-15)
    c = ConstantReference([0, -0.595])
    assert np.all(c(3.0)[1] == 0)


def test_configurations_and_bad_input():
    p = AdmittanceControllerParams.proposed()
    assert (p.observer, p.load_cells, p.omega_e1, p.eta, p.eps) == ("esmo", True, 20.0, 1.0, 1e-3)
    assert AdmittanceControllerParams.esolcc().observer == "eso"
    e = AdmittanceControllerParams.esoc()
    assert (e.observer, e.load_cells) == ("eso", False)
    assert p.gains == BacksteppingGains(200, 200, 200) and p.omega_e2 == 200
    with pytest.raises(ParameterError, match="observer"):
        AdmittanceControllerParams(name="x", observer="kalman", load_cells=True)
    with pytest.raises(ParameterError, match="k2"):
        BacksteppingGains(200, -1, 200)
    with pytest.raises(ParameterError, match="substeps"):
        AdmittanceControllerParams.proposed(observer_substeps=0)
    with pytest.raises(ParameterError, match="not one of"):
        AdmittanceControllerParams.by_name("PID")
    with pytest.raises(ParameterError, match="blend"):
        PiecewiseLinearReference([0, 1], [[0, 0], [1, 1]], blend=2.0)


def test_alpha2_dot_modes_agree_without_injection(leg):
    """With the observer exactly on the measurement (no output injection) and x4_hat'
    = 0, the derivative along the observer equals the derivative along the model."""
    from hydrobs.control.admittance import AdmittanceController
    robot, act = leg
    ref = ConstantReference([0.0, -0.595])
    q = np.array([-0.55, 1.11])
    y = {"q": q, "P1": np.array([60e5, 61e5]), "P2": np.array([103e5, 102e5]),
         "F": np.array([-75.0, -22.0])}
    out = {}
    for mode in ("observer", "model"):
        ctrl = AdmittanceController(robot, act, AdmittanceControllerParams.esolcc(
            alpha2_dot=mode), ref)
        ctrl.reset(0.0, y)
        _, logs = ctrl.step(0.0, y)
        out[mode] = logs["alpha2_dot"]
    np.testing.assert_allclose(out["observer"], out["model"], rtol=1e-9, atol=1e-9)
    assert np.max(np.abs(out["model"])) > 0.0


# ------------------------------------------------------------------ the compiled tick
def _tick_setup(config, **kw):
    from hydrobs.scenarios import ch4
    robot, act = hydrobs.load_robot("hyq_leg"), hyq_actuators(4)
    case = ch4.build_case("case2" if config == "Proposed" else "case1m", quick=True)
    params = ch4.controller_params(case, config)
    if kw:
        from dataclasses import replace
        params = replace(params, **kw)
    return robot, act, case, params


def _random_state(ctrl, rng):
    st = ctrl.state
    q_prev = st["q_prev"].copy()
    st["x1_hat"][:] = q_prev + rng.normal(0, 2e-4, 2)
    st["x2_hat"][:] = rng.normal(0, 0.2, 2)
    st["x4_hat"][:] = rng.normal(0, 20.0, 2)
    st["x3_hat"][:] = st["x3_hat"] + rng.normal(0, 5.0, 2)
    st["x5_hat"][:] = rng.normal(0, 1e3, 2)
    st["e_d"][:] = rng.normal(0, 0.01, 2)
    st["e_d_dot"][:] = rng.normal(0, 0.05, 2)
    return {k: v.copy() for k, v in st.items()}


@pytest.mark.parametrize("config, kw", [("ESOLCC", {}), ("ESOC", {}), ("Proposed-eta5", {}),
                                        ("Proposed", {}), ("ESOLCC", {"alpha2_dot": "model"})])
def test_tick_equals_the_readable_laws(config, kw):
    """One period of the compiled controller against the readable pure functions (inner_loop,
    alpha2_directional_derivative, valve_command, the observers' classes) at a random state:
    command, logs and the advanced state."""
    from hydrobs.control.admittance import AdmittanceController
    from hydrobs.control.admittance_filter import AdmittanceState
    from hydrobs.estimation.esmo_force import ForceChannelObserver, ForceChannelState
    from hydrobs.estimation.matched_disturbance import (MatchedDisturbanceParams, MatchedState,
                                                       matched_disturbance_step)
    from hydrobs.scenarios import ch4
    robot, act, case, p = _tick_setup(config, **kw)
    rng = np.random.default_rng(11)
    ctrl = AdmittanceController(robot, act, p, case.reference)
    x0 = ch4.initial_state(ch4.make_plant(case, robot, act), case.reference(0.0)[0])
    y = {"q": x0[:2], "P1": x0[4:6], "P2": x0[6:8], "F": np.array([-75.0, -22.0])}
    ctrl.reset(0.0, y)
    s = _random_state(ctrl, rng)
    t = 0.37
    y = {"q": x0[:2] + rng.normal(0, 1e-3, 2), "P1": x0[4:6] + 2e5, "P2": x0[6:8] - 1e5,
         "F": np.array([-70.0, -25.0])}
    u, logs = ctrl.step(t, y)
    # ---- the readable form
    q, P1, P2 = y["q"], y["P1"], y["P2"]
    x3 = act.load_force(P1, P2)
    F = y["F"] if p.load_cells else x3
    il = inner_loop(robot, act, p.admittance, p.gains, case.reference, t, q, s["x2_hat"],
                    s["x4_hat"], s["e_d"], s["e_d_dot"])
    alpha2 = (x3 - F) + il.alpha2_model
    z3 = x3 - alpha2
    tau = act.jacobian(q) * F
    obs = ForceChannelObserver(robot, act, law=p.observer, omega=p.omega_e1, dt=p.dt,
                               eta=p.eta, eps=p.eps, substeps=p.observer_substeps,
                               hold=p.observer_hold)
    obs.state = ForceChannelState(s["x1_hat"], s["x2_hat"], s["x4_hat"], s["q_prev"])
    if p.alpha2_dot == "observer":
        d = obs.deriv(q, tau)
        v_dot, x4_dot = d.x2_hat, d.x4_hat
    else:
        v_dot, x4_dot = robot.forward_dynamics(q, s["x2_hat"], tau) + s["x4_hat"], np.zeros(2)
    a2d = alpha2_directional_derivative(
        robot, act, p.admittance, p.gains, case.reference, t,
        (q, s["x2_hat"], s["x4_hat"], s["e_d"], s["e_d_dot"]),
        (s["x2_hat"], v_dot, x4_dot, s["e_d_dot"], il.e_d_ddot), p.derivative_step)
    _, _, f2 = valve_command(np.ones(2), q, s["x2_hat"], P1, P2, act)
    num = -s["x5_hat"] + a2d - p.gains.k3 * z3 + f2
    u_raw, f1, _ = valve_command(num, q, s["x2_hat"], P1, P2, act)
    np.testing.assert_allclose(logs["alpha2_dot"], a2d, rtol=1e-6, atol=1e-6 * np.abs(a2d).max())
    np.testing.assert_allclose(logs["u_raw"], u_raw, rtol=1e-6)
    np.testing.assert_allclose(u, np.clip(u_raw, -12.0, 12.0), rtol=1e-6)
    for key, ref in (("p", il.p), ("p_c", il.p_c), ("F_c_hat", il.F_c_hat), ("z1", il.z1),
                     ("z2", il.z2), ("z3", z3), ("alpha2", alpha2), ("e_d", s["e_d"]),
                     ("x5_hat", s["x5_hat"]), ("friction_meas", x3 - F)):
        np.testing.assert_allclose(logs[key], ref, rtol=1e-9, atol=1e-9, err_msg=key)
    # ---- the state after the period
    md = matched_disturbance_step(MatchedState(s["x3_hat"], s["x5_hat"]), x3, f1 * np.clip(
        u_raw, -12.0, 12.0) - f2, MatchedDisturbanceParams(omega=p.omega_e2, dt=p.dt))
    ob = obs.update(q, tau)
    adm = AdmittanceFilter(p.admittance, p.dt).step(AdmittanceState(s["e_d"], s["e_d_dot"]),
                                                    il.F_c_hat)
    st = ctrl.state
    for key, ref in (("x3_hat", md.x3_hat), ("x5_hat", md.x5_hat), ("x1_hat", ob.x1_hat),
                     ("x2_hat", ob.x2_hat), ("x4_hat", ob.x4_hat), ("e_d", adm.e_d),
                     ("e_d_dot", adm.e_d_dot), ("q_prev", q)):
        np.testing.assert_allclose(st[key], ref, rtol=1e-7, atol=1e-9, err_msg=key)
    assert np.max(np.abs(a2d)) > 1.0          # a non-trivial derivative was compared


def test_compiled_tick_equals_its_python_form():
    """The controller with its compiled kernels and with their py_func give the same run."""
    from hydrobs import _jit
    from hydrobs.control import admittance as A
    from hydrobs.scenarios import ch4
    if not _jit.jit_enabled():
        pytest.skip("numba not available or HYDROBS_JIT=0")
    robot, act, case, p = _tick_setup("Proposed-eta5")
    res = ch4.run_one(case, "Proposed-eta5", robot=robot, actuators=act, t_end=0.02)
    ys = [{k: res.y[k][i] for k in res.y} for i in range(len(res.t))]
    runs = []
    for compiled in (True, False):
        c = A.AdmittanceController(robot, act, p, case.reference)
        c.reset(0.0, ys[0])
        if not compiled:
            c._k_dir = A.admittance_direction.py_func
            c._k_tick = A.admittance_tick.py_func
            c._k_sub = A.admittance_substep.py_func
        runs.append([c.step(float(t), y) for t, y in zip(res.t, ys)])
    for (u1, l1), (u2, l2) in zip(*runs):
        assert np.array_equal(u1, u2)
        for k in l1:
            assert np.array_equal(l1[k], l2[k]), k
    # and the run the simulator recorded is this controller's
    np.testing.assert_array_equal(np.array([u for u, _ in runs[0]]), res.u_cmd)


def test_tick_handles_a_python_reference():
    """A reference that is only a callable is evaluated in Python, with the same result."""
    from hydrobs.control.admittance import AdmittanceController
    robot, act, case, p = _tick_setup("ESOLCC")
    ref = PiecewiseLinearReference([0, 0.5], [[0.0, -0.595], [0.02, -0.6]], blend=0.2)
    y = {"q": np.array([-0.55, 1.11]), "P1": np.array([60e5, 61e5]),
         "P2": np.array([103e5, 102e5]), "F": np.array([-75.0, -22.0])}
    out = []
    for r in (ref, lambda t: ref(t)):
        c = AdmittanceController(robot, act, p, r)
        c.reset(0.0, y)
        out.append([c.step(t, y) for t in (0.0, 0.2, 0.3)])
    for (u1, l1), (u2, l2) in zip(*out):
        assert np.array_equal(u1, u2)
        assert np.array_equal(l1["alpha2_dot"], l2["alpha2_dot"])
    assert np.max(np.abs(out[0][1][1]["alpha2_dot"])) > 0.0


def test_copies_run_like_the_original():
    """A deep copy or a pickle round trip of a running admittance controller continues
    exactly as the original (its own Pinocchio data, views and entry points rebuilt)."""
    import copy
    import pickle
    from hydrobs.control.admittance import AdmittanceController
    robot, act, case, p = _tick_setup("Proposed")
    c = AdmittanceController(robot, act, p, case.reference)
    y = {"q": np.array([-0.55, 1.11]), "P1": np.array([60e5, 61e5]),
         "P2": np.array([103e5, 102e5]), "F": np.array([-75.0, -22.0])}
    c.reset(0.0, y)
    c.step(0.0, y)
    twins = [copy.deepcopy(c), pickle.loads(pickle.dumps(c))]
    y2 = dict(y, q=y["q"] + 1e-4)
    u, logs = c.step(2e-4, y2)
    for tw in twins:
        u2, logs2 = tw.step(2e-4, y2)
        assert np.array_equal(u, u2)
        for k in logs:
            assert np.array_equal(logs[k], logs2[k]), k
