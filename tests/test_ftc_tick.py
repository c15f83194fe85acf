"""The chapter-3 controller's tick: compiled equals the Python form (py_func) bit for bit over
random states, the three modes and the mountings; the state record (reset, checkpoint,
deepcopy, pickle); detection and identification through the tick; references."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators
from hydrobs.control.backstepping_ftc import (LOG_KEYS, BacksteppingFTC, DifferentiatorSettings,
                                              FTCState, ftc_head)
from hydrobs.errors import ParameterError, ShapeError
from hydrobs._jit import jit_enabled

DT = 1e-4
W = 4 * np.pi / 3


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


class Reference:
    """The chapter-3 sinusoid, as a plain callable."""

    def __call__(self, t):
        a = np.array([0.5, 0.5])
        s, c = np.sin(W * t), np.cos(W * t)
        return (np.array([-0.2, 1.4]) + a * s, a * W * c, -a * W * W * s, -a * W ** 3 * c)


class IntoReference(Reference):
    """The same reference, also written into a buffer (the allocation-free form)."""

    def into(self, t, out):
        out[:] = self(t)


def _measure(t, rng=None):
    q = np.array([-0.2, 1.4]) + 0.5 * np.sin(W * t + np.array([0.01, -0.02]))
    P1 = np.array([80e5, 70e5]) + 20e5 * np.sin(3 * t + np.array([0.0, 1.0]))
    P2 = np.array([60e5, 90e5]) + 15e5 * np.cos(2 * t)
    y = {"q": q, "P1": P1, "P2": P2, "v": 0.5 * W * np.cos(W * t + np.array([0.01, -0.02]))}
    if rng is not None:
        y["q"] = y["q"] + 1e-4 * rng.normal(size=2)
        y["P1"] = y["P1"] + 1e5 * rng.normal(size=2)
    return y


def _pair(robot, mode="FTC", act=None, **kw):
    act = act or hyq_actuators(3)
    kw.setdefault("rho", [2e5, 2e5])
    kw.setdefault("t_arm", 0.0)
    return [BacksteppingFTC(robot, act, Reference(), mode=mode, dt=DT, compiled=c, **kw)
            for c in (True, False)]


def _random_state(st: FTCState, rng) -> None:
    """A random state of plausible magnitudes (in place)."""
    st.lev_q[1:] = rng.normal(size=st.lev_q[1:].shape) * 2.0
    st.lev_x3[1:] = rng.normal(size=st.lev_x3[1:].shape) * 1e4
    st.eso[0] = st.lev_q[0] + 1e-4 * rng.normal(size=st.n)
    st.eso[1:] = rng.normal(size=(2, st.n)) * [[2.0], [50.0]]
    st.mdo[0] = st.lev_x3[0] + rng.normal(size=st.n)
    st.mdo[1] = rng.normal(size=st.n) * 5e3
    st.C_hat[:] = rng.uniform(0, 2e-9, st.n)
    st.f1u_prev[:] = rng.normal(size=st.n) * 1e5


def _assert_same_tick(a, b):
    (ua, la), (ub, lb) = a, b
    np.testing.assert_array_equal(ua, ub)
    assert list(la) == list(lb) == list(LOG_KEYS)
    for k in la:
        np.testing.assert_array_equal(la[k], lb[k], err_msg=k)


@pytest.mark.parametrize("mode", ["FTC", "BC2", "BCA"])
def test_compiled_tick_equals_python_over_random_states(robot, mode):
    rng = np.random.default_rng({"FTC": 1, "BC2": 2, "BCA": 3}[mode])
    fast, slow = _pair(robot, mode, rho=[4e3, 4e3])
    fired = False
    for trial in range(8):
        t0 = rng.uniform(0, 3)
        y0 = _measure(t0, rng)
        for c in (fast, slow):
            c.reset(t0, y0)
        _random_state(fast.state, rng)
        slow.state = fast.state
        for k in range(25):
            t = t0 + k * DT
            y = _measure(t, rng)
            if k == 10:                                 # a jump that the detector sees
                y["P1"] = y["P1"] + 30e5
            _assert_same_tick(fast.step(t, y), slow.step(t, y))
            assert fast.state == slow.state
        fired |= bool(np.any(fast.state.s == 1.0))
    if mode == "FTC":
        assert fired                                    # the detector fired in some trial


def test_compiled_tick_equals_python_other_orders_and_measured_velocity(robot):
    rng = np.random.default_rng(5)
    for diff, vs in ((DifferentiatorSettings(order_q=1, order_x3=2), "levant"),
                     (DifferentiatorSettings(order_q=5, order_x3=5), "levant"),
                     (DifferentiatorSettings(), "measured")):
        fast, slow = _pair(robot, "FTC", differentiators=diff, velocity_source=vs)
        y0 = _measure(0.3, rng)
        for c in (fast, slow):
            c.reset(0.3, y0)
        for k in range(20):
            y = _measure(0.3 + k * DT, rng)
            _assert_same_tick(fast.step(0.3 + k * DT, y), slow.step(0.3 + k * DT, y))
        assert fast.state == slow.state
        if vs == "measured":
            np.testing.assert_array_equal(fast.step(0.4, y)[1]["v_bar"], y["v"])


class _OpaqueMounting:
    """The HyQ mounting seen only through lengths/jacobian/c_min (not a triangle mount)."""

    def __init__(self, m):
        self._m = m

    def lengths(self, q):
        return self._m.lengths(q)

    def jacobian(self, q):
        return self._m.jacobian(q)

    @property
    def c_min(self):
        return self._m.c_min


def test_general_mounting_path(robot):
    """A mounting without triangle mounts: J_a, J_a', V_1, V_2 come from the actuator object
    (J_a' by central difference); compiled equals Python, and both equal the triangle path
    to the difference's truncation error."""
    act = hyq_actuators(3)
    opaque = dataclasses.replace(act, mounting=_OpaqueMounting(act.mounting))
    tri_c = _pair(robot, "BC2")[0]
    fast, slow = _pair(robot, "BC2", act=opaque)
    y0 = _measure(0.2)
    for c in (fast, slow, tri_c):
        c.reset(0.2, y0)
    for k in range(10):
        y = _measure(0.2 + k * DT)
        t = 0.2 + k * DT
        a, b, ref = fast.step(t, y), slow.step(t, y), tri_c.step(t, y)
        _assert_same_tick(a, b)
        np.testing.assert_allclose(a[0], ref[0], rtol=1e-7)
        np.testing.assert_allclose(a[1]["alpha2_dot"], ref[1]["alpha2_dot"], rtol=1e-6)


def test_strided_and_list_inputs(robot):
    """Measurements that are views with strides, and a reference returning lists, give the
    numbers of contiguous arrays and a regular reference."""
    class ListReference:
        def __call__(self, t):
            return [x.tolist() for x in Reference()(t)]
    act = hyq_actuators(3)
    a = BacksteppingFTC(robot, act, Reference(), mode="BC2", dt=DT)
    b = BacksteppingFTC(robot, act, ListReference(), mode="BC2", dt=DT)
    y0 = _measure(0.0)
    a.reset(0.0, y0)
    b.reset(0.0, y0)
    for k in range(5):
        y = _measure(k * DT)
        X = np.zeros((3, 4))
        X[0, ::2], X[1, ::2], X[2, ::2] = y["q"], y["P1"], y["P2"]
        ys = {"q": X[0, ::2], "P1": X[1, ::2], "P2": X[2, ::2]}
        _assert_same_tick(a.step(k * DT, y), b.step(k * DT, ys))


def test_reference_into_form(robot):
    act = hyq_actuators(3)
    a = BacksteppingFTC(robot, act, Reference(), mode="FTC", rho=[5e3, 5e3], dt=DT)
    b = BacksteppingFTC(robot, act, IntoReference(), mode="FTC", rho=[5e3, 5e3], dt=DT)
    for c in (a, b):
        c.reset(0.0, _measure(0.0))
    for k in range(5):
        y = _measure(k * DT)
        ua, la = a.step(k * DT, y)
        ub, lb = b.step(k * DT, y)
        _assert_same_tick((ua, la), (ub, lb))
    # the logged q_d is a copy, not the reference's buffer
    ub, lb = b.step(5 * DT, _measure(5 * DT))
    q_d = lb["q_d"].copy()
    b.step(6 * DT, _measure(6 * DT))
    np.testing.assert_array_equal(lb["q_d"], q_d)

    class Wrong(Reference):
        def into(self, t, out):
            out[:] = self(t)
            out[0] += 1.0
    c = BacksteppingFTC(robot, act, Wrong(), mode="BC2", dt=DT)
    with pytest.raises(ParameterError, match="into"):
        c.reset(0.0, _measure(0.0))


def test_logs_are_fresh_each_tick(robot):
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT)
    c.reset(0.0, _measure(0.0))
    u1, l1 = c.step(0.0, _measure(0.0))
    keep = {k: v.copy() for k, v in l1.items()}
    u_keep = u1.copy()
    c.step(DT, _measure(DT))
    np.testing.assert_array_equal(u1, u_keep)
    for k in l1:
        np.testing.assert_array_equal(l1[k], keep[k])


def test_step_before_reset_raises(robot):
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT)
    assert c.state is None
    with pytest.raises(ParameterError, match="reset"):
        c.step(0.0, _measure(0.0))


def test_reset_checks_the_measurement(robot):
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT)
    y = _measure(0.0)
    with pytest.raises(ShapeError):
        c.reset(0.0, {**y, "q": np.zeros(3)})
    with pytest.raises(hydrobs.NonFiniteError):
        c.reset(0.0, {**y, "P1": np.array([np.nan, 1e6])})


def test_reset_state_is_the_first_measurement(robot):
    act = hyq_actuators(3)
    c = BacksteppingFTC(robot, act, Reference(), mode="BCA", dt=DT)
    y0 = _measure(0.1)
    c.reset(0.1, y0)
    st = c.state
    x3 = act.A1 * y0["P1"] - act.A2 * y0["P2"]
    np.testing.assert_array_equal(st.lev_q[0], y0["q"])
    np.testing.assert_array_equal(st.eso[0], y0["q"])
    np.testing.assert_array_equal(st.lev_x3[0], x3)
    np.testing.assert_array_equal(st.mdo[0], x3)
    assert not np.any(st.lev_q[1:]) and not np.any(st.eso[1:]) and not np.any(st.mdo[1])
    assert not np.any(st.C_hat) and not np.any(st.f1u_prev)
    assert st.s.tolist() == [1.0, 1.0]                     # BCA: s = 1 always
    assert np.all(np.isnan(st.t_detect))
    assert set(st.as_dict()) == set(FTCState.FIELDS)


def test_checkpoint_deepcopy_and_pickle(robot):
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="FTC", rho=[5e3, 5e3],
                        t_arm=0.0, dt=DT)
    c.reset(0.0, _measure(0.0))
    for k in range(30):
        c.step(k * DT, _measure(k * DT))
    saved = copy.deepcopy(c.state)
    twin = copy.deepcopy(c)
    thawed = pickle.loads(pickle.dumps(c))
    assert twin.state == c.state == thawed.state
    assert twin.state.data is not c.state.data
    run = [ctrl_.step(30 * DT + k * DT, _measure(30 * DT + k * DT))
           for ctrl_ in (c,) for k in range(20)]
    after = c.state.copy()
    for other in (twin, thawed):
        for k in range(20):
            _assert_same_tick(other.step(30 * DT + k * DT, _measure(30 * DT + k * DT)), run[k])
        assert other.state == after
    # restore the checkpoint: the same 20 ticks again
    c.state = saved
    for k in range(20):
        _assert_same_tick(c.step(30 * DT + k * DT, _measure(30 * DT + k * DT)), run[k])
    with pytest.raises(ParameterError, match="FTCState"):
        c.state = np.zeros((13, 2))
    other = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT,
                            differentiators=DifferentiatorSettings(order_q=3))
    other.reset(0.0, _measure(0.0))
    with pytest.raises(ParameterError, match="orders"):
        c.state = other.state


def test_detection_latches_and_gates_the_identification(robot):
    """FTC mode through the tick: C_hat stays exactly 0 until the matched estimate crosses rho
    (after t_arm); from then on s stays 1 and C_hat moves; t_detect is the first tick."""
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="FTC", rho=[1e5, 1e12],
                        t_arm=0.002, dt=DT)
    c.reset(0.0, _measure(0.0))
    detected = None
    for k in range(400):
        t = k * DT
        y = _measure(t)
        if t >= 0.005:
            y["P1"] = y["P1"] + np.array([20e5, 0.0])     # a sudden change on actuator 1 only
        x5_before = c.state.mdo[1].copy()
        u, logs = c.step(t, y)
        if detected is None:
            if logs["s"][0] == 1.0:                       # identification runs from this tick
                detected = t
                assert t >= 0.002 and abs(x5_before[0]) >= 1e5
                assert c.state.t_detect[0] == t
            else:
                assert logs["C_hat"][0] == 0.0 and abs(x5_before[0]) < 1e5
        else:
            assert logs["s"][0] == 1.0                    # latched
        assert logs["s"][1] == 0.0 and logs["C_hat"][1] == 0.0
    assert detected is not None
    assert c.state.C_hat[0] != 0.0
    assert c.state.t_detect[0] == detected


@pytest.mark.skipif(not jit_enabled(), reason="numba not available or HYDROBS_JIT=0")
def test_default_tick_is_compiled(robot):
    c = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT)
    assert c._tick.head is not ftc_head.py_func
    s = BacksteppingFTC(robot, hyq_actuators(3), Reference(), mode="BC2", dt=DT,
                        compiled=False)
    assert s._tick.head is ftc_head.py_func


def test_zero_valve_gain_saturates(robot):
    """Pressures at the supply and return limits make f_1 = 0 for u >= 0: u_raw = inf and u
    saturates at u_max, in both forms (no exception from the compiled division)."""
    from hydrobs.control.backstepping_ftc import valve_command
    assert valve_command(5.0, 0.0, 2.0, 12.0) == (np.inf, 12.0, 0.0)
    u_raw, u, f1u = valve_command(0.0, 0.0, 2.0, 12.0)
    assert np.isnan(u_raw) and np.isnan(u)
    assert valve_command(-4.0, 1.0, 2.0, 12.0) == (-2.0, -2.0, -4.0)
    assert valve_command(-40.0, 1.0, 2.0, 12.0) == (-20.0, -12.0, -24.0)
    act = hyq_actuators(3)
    fast, slow = _pair(robot, "BC2")
    y0 = _measure(0.0)
    y = {**y0, "P1": np.asarray(act.P_s, float).copy(), "P2": np.asarray(act.P_r, float).copy()}
    for c in (fast, slow):
        c.reset(0.0, y0)
    outs = [c.step(0.0, y) for c in (fast, slow)]
    _assert_same_tick(*outs)


def test_tick_equals_the_free_functions(robot):
    """The compiled tick's alpha_2, alpha_2_dot (checked against finite differences in
    test_backstepping_ftc.py through virtual_controls) and u_raw equal virtual_controls and
    control_input evaluated on the tick's own signals."""
    import pinocchio as pin
    from hydrobs.control.backstepping_ftc import control_input, virtual_controls
    act = hyq_actuators(3)
    c = BacksteppingFTC(robot, act, Reference(), mode="BCA", dt=DT)
    c.reset(0.0, _measure(0.0))
    rng = np.random.default_rng(9)
    _random_state(c.state, rng)
    data = robot.model.createData()
    for k in range(5):
        t = k * DT
        y = _measure(t, rng)
        before = c.state.copy()
        u, logs = c.step(t, y)
        q, v_bar, x4 = y["q"], logs["v_bar"], logs["x4_hat"]
        J, Jp, V1, V2 = c._mount_terms(q)
        x3 = act.A1 * y["P1"] - act.A2 * y["P2"]
        a = pin.aba(robot.model, data, q, v_bar, J * x3) + x4
        x4_dot = c.gains.omega_e1 ** 3 * (q - before.eso[0])
        vc = virtual_controls(robot.model, data, q, v_bar, a, x4, x4_dot, *Reference()(t), J,
                              Jp, c.gains.k_1, c.gains.k_2)
        np.testing.assert_allclose(vc.alpha_2, logs["alpha2"], rtol=1e-13)
        np.testing.assert_allclose(vc.alpha_2_dot, logs["alpha2_dot"], rtol=1e-12)
        np.testing.assert_allclose(vc.z_2, logs["z2"], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(-(vc.M @ x4), logs["tau_d_hat"], rtol=1e-12)

        def f_1(sign, q=q, v=v_bar, P1=y["P1"], P2=y["P2"]):
            return act.control_terms(q, v, P1, P2, sign)[0]
        _, f_2, f_3 = act.control_terms(q, v_bar, y["P1"], y["P2"], np.ones(2))
        u_raw, z_3 = control_input(f_1, f_2, f_3, x3, vc, J, logs["x5_hat"], logs["C_hat"],
                                   logs["s"], c.gains.k_3)
        np.testing.assert_allclose(z_3, logs["z3"], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(u_raw, logs["u_raw"], rtol=1e-9)
        np.testing.assert_array_equal(u, np.clip(logs["u_raw"], -12.0, 12.0))


def test_tick_advances_the_estimators_as_their_pure_forms(robot):
    """One tick moves the differentiators, the ESO, the matched observer and the
    identification exactly as levant_step, eso_step, matched_disturbance_step and
    leakage_identification_step do with the tick's own inputs (FTC mode, detection forced)."""
    import pinocchio as pin
    from hydrobs.estimation.eso import ESOParams, ESOState, eso_step
    from hydrobs.estimation.leakage_identification import leakage_identification_step
    from hydrobs.estimation.levant import LevantParams, levant_step
    from hydrobs.estimation.matched_disturbance import (MatchedDisturbanceParams, MatchedState,
                                                       matched_disturbance_step)
    act = hyq_actuators(3)
    d = DifferentiatorSettings()
    c = BacksteppingFTC(robot, act, Reference(), mode="FTC", rho=[1e-6, 1e-6], t_arm=0.0,
                        dt=DT)
    rng = np.random.default_rng(11)
    c.reset(0.0, _measure(0.0))
    _random_state(c.state, rng)
    g = c.gains
    data = robot.model.createData()
    for k in range(3):
        t = k * DT
        y = _measure(t, rng)
        b = c.state.copy()
        u, logs = c.step(t, y)
        a = c.state
        x3 = act.A1 * y["P1"] - act.A2 * y["P2"]
        lev_q = LevantParams(L=d.L_q, dt=DT, order=len(b.lev_q) - 1)
        lev_x3 = LevantParams(L=d.L_x3, dt=DT, order=len(b.lev_x3) - 1)
        np.testing.assert_array_equal(a.lev_q, levant_step(tuple(b.lev_q), y["q"], None, lev_q))
        np.testing.assert_array_equal(a.lev_x3, levant_step(tuple(b.lev_x3), x3, None, lev_x3))
        J = c._mount_terms(y["q"])[0]
        a_model = pin.aba(robot.model, data, y["q"], b.lev_q[1], J * x3)
        np.testing.assert_array_equal(a.eso, eso_step(ESOState(*b.eso), y["q"], a_model,
                                                      ESOParams(omega=g.omega_e1, dt=DT)))
        f_1_u = a.f1u_prev
        _, f_2, f_3 = act.control_terms(y["q"], b.lev_q[1], y["P1"], y["P2"], np.sign(u))
        np.testing.assert_allclose(a.mdo, matched_disturbance_step(
            MatchedState(*b.mdo), x3, f_1_u - f_2, MatchedDisturbanceParams(omega=g.omega_e2,
                                                                            dt=DT)),
            rtol=1e-12)
        assert logs["s"].tolist() == [1.0, 1.0]
        np.testing.assert_allclose(
            a.C_hat, leakage_identification_step(b.C_hat, b.lev_x3[1], b.f1u_prev, f_2, f_3,
                                                 g.Gamma, DT), rtol=1e-12)
