"""Public names of hydrobs.control, hydrobs.sim and hydrobs.actuators that no other test called
directly, each checked against values computed here, an identity or a round trip."""

from __future__ import annotations

import copy
import math
import pickle
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pytest

import hydrobs
from hydrobs.control._kernels import Rebound
from hydrobs.errors import ParameterError, ShapeError


@pytest.fixture(scope="module")
def leg():
    from hydrobs.actuators.presets import hyq_actuators
    return hydrobs.load_robot("hyq_leg"), hyq_actuators(3)


# ---- hydrobs.control.admittance: InnerLoop ------------------------------------------------
def test_inner_loop_record_holds_eq_4_15(leg):
    from hydrobs.control.admittance import (BacksteppingGains, ConstantReference, InnerLoop,
                                            inner_loop)
    from hydrobs.control.admittance_filter import AdmittanceParams
    robot, act = leg
    gains = BacksteppingGains(200, 150, 100)
    adm = AdmittanceParams.thesis()
    p_d = robot.task_pose(np.array([-0.5, 1.0])) + np.array([0.01, -0.02])
    ref = ConstantReference(p_d)
    q, v, x4 = np.array([-0.55, 1.1]), np.array([0.3, -0.2]), np.array([5.0, -3.0])
    e_d, e_d_dot = np.array([0.004, -0.002]), np.array([0.05, 0.01])
    il = inner_loop(robot, act, adm, gains, ref, 0.2, q, v, x4, e_d, e_d_dot)
    assert type(il) is InnerLoop
    assert InnerLoop._fields == ("alpha2_model", "p", "p_dot_hat", "p_c", "p_c_dot", "p_c_ddot",
                                 "z1", "z2", "alpha1", "F_c_hat", "e_d_ddot")
    # the record rebuilt from its fields is the same record (a plain NamedTuple, by position)
    again = InnerLoop(*il)
    for a, b in zip(again, il):
        np.testing.assert_array_equal(a, b)
    kw = InnerLoop(**il._asdict())
    np.testing.assert_array_equal(kw.alpha2_model, il.alpha2_model)
    # each field is what eq. 4.12-4.15 says, computed here from the robot
    M, J = robot.M(q), robot.task_jacobian(q)
    p = robot.task_pose(q)
    np.testing.assert_allclose(il.p, p, rtol=0, atol=1e-15)
    np.testing.assert_allclose(il.p_dot_hat, J @ v, rtol=1e-14, atol=1e-15)
    F_c = np.linalg.solve(J.T, M @ x4)
    np.testing.assert_allclose(il.F_c_hat, F_c, rtol=1e-12)
    e_dd = np.linalg.solve(adm.M_d, F_c - adm.C_d @ e_d_dot - adm.K_d @ e_d)
    np.testing.assert_allclose(il.e_d_ddot, e_dd, rtol=1e-12)
    np.testing.assert_allclose(il.p_c, p_d + e_d, rtol=1e-15)       # constant reference
    np.testing.assert_allclose(il.p_c_dot, e_d_dot, rtol=1e-15)
    np.testing.assert_allclose(il.p_c_ddot, e_dd, rtol=1e-12)
    np.testing.assert_allclose(il.z1, p - (p_d + e_d), rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(il.alpha1, e_d_dot - 200 * il.z1, rtol=1e-12)
    np.testing.assert_allclose(il.z2, J @ v - il.alpha1, rtol=1e-12)
    alpha1_dot = e_dd - 200 * (J @ v - e_d_dot)
    qdd_c = np.linalg.solve(J, alpha1_dot - 150 * il.z2 - robot.task_jacobian_dot_v(q, v))
    Ja = act.jacobian(q)
    np.testing.assert_allclose(il.alpha2_model, (M @ (qdd_c - x4) + robot.nle(q, v)) / Ja,
                               rtol=1e-10)


# ---- hydrobs.control.backstepping_ftc: VirtualControls, FTCState, ftc_head, ftc_tail --------
def test_virtual_controls_record_into_control_input():
    """VirtualControls built by hand drives control_input (3.39): M = diag(2, 4), z_2 = (2, 4)
    gives M^-1 z_2 = (1, 1); every term of the bracket by hand."""
    from hydrobs.control.backstepping_ftc import VirtualControls, control_input
    vc = VirtualControls(z_1=np.array([0.1, -0.2]), z_2=np.array([2.0, 4.0]),
                         alpha_1=np.zeros(2), alpha_1_dot=np.zeros(2),
                         alpha_2=np.array([100.0, 300.0]), alpha_2_dot=np.array([10.0, 20.0]),
                         M=np.diag([2.0, 4.0]))
    assert vc._fields == ("z_1", "z_2", "alpha_1", "alpha_1_dot", "alpha_2", "alpha_2_dot", "M")
    signs = []

    def f_1(sign):
        signs.append(np.array(sign))
        return np.where(sign > 0, 2.0, 5.0)

    x_3, J_a = np.array([150.0, 200.0]), np.array([0.5, 0.25])
    f_2, f_3, x5, C_hat, s = np.array([7.0, 3.0]), np.array([1e9, 1e9]), \
        np.array([4.0, 8.0]), np.array([2e-9, 1e-9]), np.array([0.0, 1.0])
    u, z_3 = control_input(f_1, f_2, f_3, x_3, vc, J_a, x5, C_hat, s, k_3=2.0)
    np.testing.assert_array_equal(z_3, [50.0, -100.0])
    # f_2 - (1 - s) x5 + s f_3 C_hat + alpha_2_dot - J_a M^-1 z_2 - k_3 z_3
    num = np.array([7.0 - 4.0 + 0.0 + 10.0 - 0.5 - 100.0,
                    3.0 - 0.0 + 1.0 + 20.0 - 0.25 + 200.0])
    np.testing.assert_array_equal(signs[0], [-1.0, 1.0])
    np.testing.assert_allclose(u, [num[0] / 5.0, num[1] / 2.0], rtol=1e-15)


def test_ftc_state_layout_copy_pickle_and_reset():
    from hydrobs.control.backstepping_ftc import FTCState, state_rows
    # rows: lev_q 3, lev_x3 2, eso 3, mdo 2, C_hat, f1u_prev, s, t_detect -> 14
    assert state_rows(2, 1) == (0, 3, 5, 8, 10, 11, 12, 13, 14)
    data = np.arange(28.0).reshape(14, 2)
    st = FTCState(data, 2, 1)
    assert st.n == 2
    np.testing.assert_array_equal(st.lev_q, data[0:3])
    np.testing.assert_array_equal(st.lev_x3, data[3:5])
    np.testing.assert_array_equal(st.eso, data[5:8])
    np.testing.assert_array_equal(st.mdo, data[8:10])
    for name, row in (("C_hat", 10), ("f1u_prev", 11), ("s", 12), ("t_detect", 13)):
        np.testing.assert_array_equal(getattr(st, name), data[row])
    st.C_hat[1] = -1.0                                   # fields are views of data
    assert st.data[10, 1] == -1.0
    with pytest.raises(ShapeError, match=r"\(14, n\)"):
        FTCState(np.zeros((13, 2)), 2, 1)
    with pytest.raises(ShapeError):
        FTCState(np.zeros(14), 2, 1)
    # checkpoints: copy, deepcopy and pickle are equal and independent
    for c in (st.copy(), copy.deepcopy(st), pickle.loads(pickle.dumps(st))):
        assert c == st and c.data is not st.data
        c.s[0] = 99.0
        assert c != st and st.s[0] == 24.0
    assert st != FTCState(data, 1, 2) and st != data
    d = st.as_dict()
    d["eso"][0, 0] = 1e9
    assert st.eso[0, 0] == 10.0                          # as_dict gives copies
    # the state after reset: measurements in the first rows, NaN detection time
    ini = FTCState.initial([0.1, 0.2], [5.0, 6.0], 2, 1, s0=1.0)
    np.testing.assert_array_equal(ini.lev_q, [[0.1, 0.2], [0, 0], [0, 0]])
    np.testing.assert_array_equal(ini.lev_x3, [[5.0, 6.0], [0, 0]])
    np.testing.assert_array_equal(ini.eso, [[0.1, 0.2], [0, 0], [0, 0]])
    np.testing.assert_array_equal(ini.mdo, [[5.0, 6.0], [0, 0]])
    np.testing.assert_array_equal(ini.C_hat, [0, 0])
    np.testing.assert_array_equal(ini.s, [1.0, 1.0])
    assert np.all(np.isnan(ini.t_detect))
    assert ini == pickle.loads(pickle.dumps(ini))        # NaN compared as equal
    assert "n=2" in repr(ini) and "order_q=2" in repr(ini)


class _Sine:
    def __call__(self, t):
        w, a = 4 * np.pi / 3, np.array([0.5, 0.5])
        s, c = np.sin(w * t), np.cos(w * t)
        return (np.array([-0.2, 1.4]) + a * s, a * w * c, -a * w * w * s, -a * w ** 3 * c)


def _measure(t):
    w = 4 * np.pi / 3
    return {"q": np.array([-0.2, 1.4]) + 0.5 * np.sin(w * t + np.array([0.01, -0.02])),
            "P1": np.array([80e5, 70e5]) + 20e5 * np.sin(3 * t + np.array([0.0, 1.0])),
            "P2": np.array([60e5, 90e5]) + 15e5 * np.cos(2 * t)}


def test_ftc_head_and_tail_compose_to_the_controller_tick(leg):
    """ftc_head, the two Pinocchio calls and ftc_tail, called here on a copy of the state,
    give the controller's step bit for bit (state, u and logs), for the compiled kernels and
    their py_func; the work rows they write are checked by hand."""
    from hydrobs.control import backstepping_ftc as B
    from hydrobs.control.backstepping_ftc import ftc_head, ftc_tail
    robot, act = leg
    dt = 1e-4
    ctrl = B.BacksteppingFTC(robot, act, _Sine(), mode="FTC", rho=[4e3, 4e3], t_arm=0.0,
                             dt=dt, compiled=False)
    n, model = 2, robot.model
    t0 = 0.1
    ctrl.reset(t0, _measure(t0))
    forms = (True, False)                       # the kernels as compiled, their py_func
    states = [ctrl.state.copy() for _ in forms]
    d_aba, d_rnea = model.createData(), model.createData()
    A1, A2 = np.asarray(act.A1, float), np.asarray(act.A2, float)
    for k in range(6):
        t = t0 + k * dt
        y = _measure(t)
        if k == 3:
            y["P1"] = y["P1"] + np.array([30e5, 0.0])     # a jump the detector sees
        ref = tuple(np.ascontiguousarray(r) for r in _Sine()(t))
        before = states[0].copy()
        u, logs = ctrl.step(t, y)
        for compiled, S in zip(forms, states):
            W = np.zeros((B._W_ROWS, n))
            W[B._W_J] = 1.0
            head_args = (t, y["q"], y["P1"], y["P2"], y["q"], *ref, ctrl._K, ctrl._KC, S.data,
                         W)
            if compiled:
                ftc_head(*head_args)
            else:
                getattr(ftc_head, "py_func", ftc_head)(*head_args)
            # by hand: x_3 = A1 P1 - A2 P2, tau = J_a x_3, z_1 = q - q_d, v_bar = the Levant
            # velocity of the state before the tick
            np.testing.assert_array_equal(W[B._W_X3], A1 * y["P1"] - A2 * y["P2"])
            np.testing.assert_array_equal(W[B._W_TAU], W[B._W_J] * W[B._W_X3])
            np.testing.assert_array_equal(W[B._W_Z1], y["q"] - ref[0])
            np.testing.assert_array_equal(W[B._W_VBAR], before.lev_q[1])
            np.testing.assert_allclose(W[B._W_J], act.jacobian(y["q"]), rtol=1e-14)
            a_model = pin.aba(model, d_aba, y["q"], W[B._W_VBAR], W[B._W_TAU])
            pin.computeRNEADerivatives(model, d_rnea, y["q"], W[B._W_VBAR], W[B._W_BETA])
            out = np.empty((B._LOG_ROWS, n))
            tail_args = (a_model, d_rnea.tau, d_rnea.dtau_dq, d_rnea.dtau_dv, d_rnea.M,
                         ctrl._K, ctrl._KC, S.data, W, out)
            if compiled:
                ftc_tail(*tail_args)
            else:
                getattr(ftc_tail, "py_func", ftc_tail)(*tail_args)
            assert S == ctrl.state
            np.testing.assert_array_equal(out[B._L_U], u)
            for key, row in zip(B.LOG_KEYS, out):
                np.testing.assert_array_equal(row, logs[key], err_msg=key)
            # by hand: alpha_2 = tau_beta / J_a, z_3 = x_3 - alpha_2, u = sat(u_raw)
            np.testing.assert_array_equal(out[B._L_A2], np.asarray(d_rnea.tau) / W[B._W_J])
            np.testing.assert_array_equal(out[B._L_Z3], W[B._W_X3] - out[B._L_A2])
            u_max = ctrl._KC[B._U_MAX]
            np.testing.assert_array_equal(out[B._L_U], np.clip(out[B._L_URAW], -u_max, u_max))
        # steps 1-2 of the free function (arrays) give the same virtual controls
        vc = B.virtual_controls(model, model.createData(), y["q"], W[B._W_VBAR], np.zeros(n),
                                before.eso[2], np.zeros(n), *ref[:4], W[B._W_J],
                                W[B._W_JP], ctrl.gains.k_1, ctrl.gains.k_2)
        assert isinstance(vc, B.VirtualControls)
        for name, key in (("z_1", "z1"), ("z_2", "z2"), ("alpha_1", "alpha1"),
                          ("alpha_2", "alpha2")):
            np.testing.assert_allclose(getattr(vc, name), logs[key], rtol=1e-13, atol=1e-12,
                                       err_msg=name)


# ---- hydrobs.control._kernels: Rebound -----------------------------------------------------
class _Viewing(Rebound):
    """A state array and a view of it that copies leave out and rebuild; ``calls`` counts
    the ``_bind`` calls of this object."""

    _UNBOUND = ("view", "calls")

    def __init__(self):
        self.data = np.arange(4.0)
        self._bind()

    def _bind(self):
        self.view = self.data[1:3]
        self.calls = getattr(self, "calls", 0) + 1


def test_rebound_leaves_out_and_rebuilds_the_views():
    obj = _Viewing()
    assert isinstance(obj, Rebound) and obj.calls == 1
    st = obj.__getstate__()
    assert set(st) == {"data"}                           # _UNBOUND names left out
    for c in (pickle.loads(pickle.dumps(obj)), copy.deepcopy(obj)):
        assert c.calls == 1                              # _bind ran once, on the copy's data
        np.testing.assert_array_equal(c.data, obj.data)
        assert c.data is not obj.data
        c.data[1] = -5.0                                 # the rebuilt view sees the copy's data
        assert c.view[0] == -5.0 and obj.view[0] == 1.0
    # a missing name in _UNBOUND is no error; the base _bind must be provided by the class
    assert Rebound().__getstate__() == {}
    with pytest.raises(NotImplementedError):
        Rebound().__setstate__({})


# ---- hydrobs.sim: Clock, Stepper, PlantRHS, StateChecker, overrides -------------------------
class _Decay(hydrobs.sim.Plant):
    """x' = -2 x + u (two entries), array path only."""

    state_labels = ("a", "b")
    input_labels = ("u",)

    def deriv(self, t, x, u):
        return -2.0 * x + u[0]

    def measure(self, t, x):
        return {"x": np.array(x)}


class _DecayFloats(_Decay):
    def deriv_floats(self, t, x, u):
        return [-2.0 * x[0] + u[0], -2.0 * x[1] + u[0]]       # a list: converted to a tuple


class _Clamped(_Decay):
    def post_step(self, x):
        if x[1] > 0.5:
            x[1] = 0.5
            return 1
        return 0

    def check_state(self, t, x):
        return (0, "a above 10") if x[0] > 10 else None


def test_clock_fields_and_tick_arithmetic():
    from hydrobs.sim.integrators import Clock
    from hydrobs.sim.loop import _clock

    class C:
        dt = 1e-3

    c = _clock(1e-4, 1e-3, 0.00105 + 0.00045, C())      # 15 plant steps, ceil(15 / 10) = 2
    assert c == Clock(rate=10000.0, dt_plant=1e-4, dt_ctrl=1e-3, ratio=10, n_steps=15,
                      n_ticks=2, t_end=0.0015)
    assert type(c.rate) is float and c.rate == 10000.0 and type(c.ratio) is int
    # tick i is k = i r, t_i = i r / f_plant; the horizon t_end = n_steps / rate
    assert [i * c.ratio / c.rate for i in range(c.n_ticks)] == [0.0, 0.001]
    assert c.n_steps / c.rate == pytest.approx(c.t_end, rel=1e-12)
    c3 = _clock(1 / 3000, 1 / 1000, 1.0, type("C", (), {"dt": 1 / 1000})())
    assert (c3.rate, c3.ratio, c3.n_steps, c3.n_ticks) == (3000.0, 3, 3000, 1000)
    with pytest.raises(ParameterError, match="whole number"):
        _clock(1e-4, 2.5e-4, 1.0, type("C", (), {"dt": 2.5e-4})())
    with pytest.raises(ParameterError, match="controller.dt"):
        _clock(1e-4, 1e-3, 1.0, type("C", (), {"dt": 2e-3})())


def test_plant_rhs_both_paths_and_shape_check():
    from hydrobs.sim.plant_calls import PlantRHS
    for plant, floats in ((_Decay(), False), (_DecayFloats(), True)):
        rhs = PlantRHS(plant, list(plant.state_labels), use_floats=True)
        assert rhs.nx == 2 and rhs.floats is floats
        assert rhs.component == ("plant.deriv_floats" if floats else "plant.deriv")
        u = (1.0,) if floats else np.array([1.0])
        for _ in range(2):                               # checked first call, then direct
            r = rhs.f(0.0, (1.0, -0.5), u)
            assert type(r) is tuple and r == (-1.0, 2.0)
    assert PlantRHS(_DecayFloats(), ["a", "b"], use_floats=False).floats is False

    class Wrong(_Decay):
        def deriv(self, t, x, u):
            return np.zeros(3)

    with pytest.raises(ShapeError, match=r"shape \(3,\).*\(a, b\)"):
        PlantRHS(Wrong(), ["a", "b"]).f(0.0, (0.0, 0.0), np.array([0.0]))


def test_state_checker_hooks_and_nonfinite():
    from hydrobs.sim.plant_calls import StateChecker
    assert StateChecker(_Decay(), floats=True).hooks is None  # neither hook overridden
    ch = StateChecker(_Clamped(), floats=True)
    x = (1.0, 0.25)
    assert ch.hooks(0.0, x) is x and ch.clamped == 0        # nothing changed: the same tuple
    assert ch.hooks(0.0, (1.0, 0.75)) == (1.0, 0.5) and ch.clamped == 1
    assert ch.hooks(0.0, (11.0, 0.0)) is None
    assert ch.bad == (0, "state diverged (a above 10)")
    cha = StateChecker(_Clamped(), floats=False)           # array path: a tuple comes back
    r = cha.hooks(0.0, (1.0, 0.75))
    assert type(r) is tuple and r == (1.0, 0.5)
    # NaN/inf: the first bad entry and its value
    assert StateChecker.nonfinite((1.0, 2.0)) is None
    assert StateChecker.nonfinite((1.0, math.nan, math.inf)) == (
        1, "state became non-finite (value nan)")
    assert StateChecker.nonfinite([0.0, 0.0, -math.inf])[0] == 2
    assert StateChecker.first_nonfinite((1.0, 2.0), default=7) == 7
    assert StateChecker.first_nonfinite((math.inf,)) == 0


def test_overrides_tells_a_method_from_the_default():
    from hydrobs.sim.plant_calls import overrides
    assert not overrides(_Decay(), "post_step") and not overrides(_Decay(), "check_state")
    assert overrides(_Clamped(), "post_step") and overrides(_Clamped(), "check_state")
    assert overrides(_Decay(), "deriv")                   # Plant.deriv is only abstract
    assert not overrides(_Decay(), "no_such_method")
    assert not overrides(hydrobs.sim.Plant(), "truth")


def test_stepper_carries_rk4_from_tick_to_tick():
    """RK4's Stepper on x' = -2 x + u: each step is the RK4 formula by hand; a NaN state is
    refused naming its entry; post_step's clamp applies after each step."""
    from hydrobs.sim import RK4
    from hydrobs.sim.integrators import Clock, Stepper, _Diverged
    from hydrobs.sim.plant_calls import PlantRHS, StateChecker
    clock = Clock(rate=10.0, dt_plant=0.1, dt_ctrl=0.2, ratio=2, n_steps=4, n_ticks=2, t_end=0.4)
    plant = _DecayFloats()
    rhs = PlantRHS(plant, ["a", "b"])
    st = RK4().for_clock(clock, record_plant_rate=False).stepper(
        rhs, StateChecker(plant, True), clock)
    assert isinstance(st, Stepper)
    x = (1.0, -1.0)
    h, u = 0.1, 0.5

    def rk4(x):
        f = [lambda y: -2.0 * y + u] * 2
        out = []
        for xi, fi in zip(x, f):
            k1 = fi(xi)
            k2 = fi(xi + 0.5 * h * k1)
            k3 = fi(xi + 0.5 * h * k2)
            k4 = fi(xi + h * k3)
            out.append(xi + h / 6.0 * (k1 + k4) + h / 3.0 * (k2 + k3))
        return tuple(out)

    x1 = st.advance(x, (u,), 0, 2)
    assert x1 == rk4(rk4(x))                              # exactly this operation order
    x2 = st.advance(x1, (u,), 2, 4)
    assert x2 == rk4(rk4(x1))
    assert st.stats() == {"steps": 4, "rejected_steps": 0, "deriv_calls": 16}
    # a non-finite state is refused, naming the entry
    st2 = RK4(0.1).stepper(PlantRHS(plant, ["a", "b"]), StateChecker(plant, True), clock)
    with pytest.raises(_Diverged) as e:
        st2.advance((1.0, math.nan), (u,), 0, 2)
    assert e.value.index == 1 and e.value.what == "state became non-finite (value nan)"
    assert (e.value.t, e.value.t_last) == (0.1, 0.0)
    # post_step runs after every step: b clamped to 0.5
    cl = _Clamped()
    st3 = RK4(0.1).stepper(PlantRHS(cl, ["a", "b"]), StateChecker(cl, False), clock)
    xa = st3.advance((0.0, 0.49), (10.0,), 0, 1)
    assert xa[1] == 0.5
    with pytest.raises(NotImplementedError):
        Stepper().advance(x, u, 0, 1)


# ---- hydrobs.sim.recorder: Recorder, flat_layout ---------------------------------------------
def test_flat_layout():
    from hydrobs.sim.recorder import flat_layout
    layout, width = flat_layout((("F", (2,)), ("s", ()), ("J", (2, 3)), ("e", 4)))
    assert layout == [("F", (2,), 0, 2), ("s", (), 2, 1), ("J", (2, 3), 3, 6),
                      ("e", (4,), 9, 4)]
    assert width == 13
    assert flat_layout(()) == ([], 0)
    for bad in ("ab", (("F",),), (("F", "two"),), 5):
        with pytest.raises(ShapeError, match="truth_layout"):
            flat_layout(bad)


def test_recorder_records_samples_exactly():
    from hydrobs.sim.integrators import _Failed
    from hydrobs.sim.recorder import Recorder
    rec = Recorder(3, 2, 1, truth=lambda t, x, u: {"e": x * 2.0, "on": x[0] > 0.5})
    rec.block = 2                                         # flush part way through
    for i in range(3):
        xa = rec.X[i]
        xa[:] = (i, -i)
        x = tuple(xa.tolist())
        u = np.array([0.1 * i])
        rec.record(i, 0.1 * i, x, xa, u, (0.1 * i,), [float(i)],
                   {"q": np.array([i, i + 1.0])}, {"flag": i == 2, "z": float(10 * i)})
    out = rec.arrays(3)
    np.testing.assert_array_equal(out["x"], [[0, 0], [1, -1], [2, -2]])
    np.testing.assert_array_equal(out["u"], [[0.0], [0.1], [0.2]])
    np.testing.assert_array_equal(out["u_cmd"], [[0.0], [1.0], [2.0]])
    np.testing.assert_array_equal(out["y"]["q"], [[0, 1], [1, 2], [2, 3]])
    assert out["logs"]["flag"].dtype == bool
    np.testing.assert_array_equal(out["logs"]["flag"], [False, False, True])
    np.testing.assert_array_equal(out["logs"]["z"], [0.0, 10.0, 20.0])
    np.testing.assert_array_equal(out["truth"]["e"], [[0, 0], [2, -2], [4, -4]])
    np.testing.assert_array_equal(out["truth"]["on"], [False, True, True])
    assert out["x_plant"] is None
    part = rec.arrays(2)                                   # the first rows, as copies
    assert part["u"].shape == (2, 1) and part["u"] is not rec.U
    # flat truth: one row split by the layout
    flat = Recorder(2, 1, 1, truth_flat=lambda t, x, u: (x[0], 2 * x[0], 3.0, u[0]),
                    truth_layout=(("a", (1,)), ("b", ()), ("c", (2,))), n_plant=4)
    for i in range(2):
        flat.X[i] = i
        flat.record(i, 0.0, (float(i),), flat.X[i], np.array([5.0]), (5.0,), [5.0], {}, {})
    flat.XP[:] = np.arange(5.0)[:, None]
    fo = flat.arrays(2, n_plant=4)
    np.testing.assert_array_equal(fo["truth"]["a"], [[0.0], [1.0]])
    np.testing.assert_array_equal(fo["truth"]["b"], [0.0, 2.0])
    np.testing.assert_array_equal(fo["truth"]["c"], [[3.0, 5.0], [3.0, 5.0]])
    np.testing.assert_array_equal(fo["x_plant"][:, 0], np.arange(5.0))
    # a sample whose keys change names the group and the key
    with pytest.raises(_Failed) as e:
        rec2 = Recorder(2, 1, 1)
        rec2.record(0, 0.0, (0.0,), rec2.X[0], np.zeros(1), (0.0,), [0.0], {"q": 1.0}, {})
        rec2.record(1, 0.1, (0.0,), rec2.X[1], np.zeros(1), (0.0,), [0.0], {"p": 1.0}, {})
    assert e.value.component in ("plant.measure['p']", "plant.measure['q']")
    assert isinstance(e.value.cause, ShapeError) and "same keys" in str(e.value.cause)


# ---- hydrobs.actuators: UserLaw, elementwise ------------------------------------------------
class _P(NamedTuple):
    k: float
    c: float


def test_user_law_form_and_validation():
    from hydrobs.actuators._user_law import UserLaw

    def fn(p, v):
        return p.k * v + p.c

    law = UserLaw(fn, _P(2.0, 0.5))
    assert law.law is fn and law.record() == _P(2.0, 0.5)
    assert law.force_scalar(3.0) == 6.5
    assert law.to_dict() == {"type": "UserLaw",
                             "fn": "test_user_law_form_and_validation.<locals>.fn",
                             "params": {"k": 2.0, "c": 0.5}}
    with pytest.raises(ParameterError, match=r"fn must be a function fn\(params, \.\.\.\)"):
        UserLaw(3.0, _P(1.0, 1.0))
    for bad in ((1.0, 2.0), {"k": 1.0}, [1.0]):
        with pytest.raises(ParameterError, match="NamedTuple"):
            UserLaw(fn, bad)

    class Empty(NamedTuple):
        pass

    with pytest.raises(ParameterError, match="at least one"):
        UserLaw(fn, Empty())
    with pytest.raises(Exception):
        law.fn = None                                     # frozen

    class Spring(UserLaw):
        SIGNATURE = "fn(params, x) -> force"

    with pytest.raises(ParameterError, match=r"fn\(params, x\) -> force"):
        Spring(None, _P(1.0, 1.0))


def test_elementwise_broadcasts_a_scalar_law():
    from hydrobs.actuators._arrays import elementwise
    seen = []

    def law(a, b):
        seen.append((type(a), type(b)))
        return math.copysign(a, b) + a * b

    a = np.array([[1.0], [2.0]])                          # (2, 1)
    b = np.array([-1.0, 0.5, 3.0])                        # (3,) -> broadcast (2, 3)
    out = elementwise(law, a, b)
    assert out.shape == (2, 3) and out.dtype == float
    want = np.array([[math.copysign(x, y) + x * y for y in b] for x in a[:, 0]])
    np.testing.assert_array_equal(out, want)
    assert set(seen) == {(float, float)}                  # the law sees Python floats
    s = elementwise(law, 2, -3)                           # all scalars: a numpy scalar
    assert isinstance(s, np.float64) and s == -8.0
    lo, hi = elementwise(lambda x, m: (x - m, x + m), [1.0, 2.0], 0.25, nout=2)
    np.testing.assert_array_equal(lo, [0.75, 1.75])
    np.testing.assert_array_equal(hi, [1.25, 2.25])
    p, q = elementwise(lambda x: (x, -x), 1.5, nout=2)
    assert isinstance(p, np.float64) and (p, q) == (1.5, -1.5)
    assert elementwise(law, np.zeros((0, 2)), 1.0).shape == (0, 2)
    with pytest.raises(ValueError):
        elementwise(law, np.zeros(2), np.zeros(3))        # shapes that do not broadcast


def test_malformed_records_are_refused_where_they_enter():
    """A negative truth dimension, a non-number in a user law's record and an elementwise call
    without arguments are refused with their own message (not later, elsewhere)."""
    from typing import NamedTuple

    from hydrobs.actuators._arrays import elementwise
    from hydrobs.actuators._user_law import UserLaw
    from hydrobs.errors import ParameterError, ShapeError
    from hydrobs.sim.recorder import flat_layout

    with pytest.raises(ShapeError):
        flat_layout((("F", (-1,)), ("G", 2)))

    class P(NamedTuple):
        k: float

    with pytest.raises(ParameterError, match="params.k = '1'"):
        UserLaw(lambda p, v: 0.0, P("1"))
    with pytest.raises(ParameterError, match="params.k = True"):
        UserLaw(lambda p, v: 0.0, P(True))
    with pytest.raises(TypeError, match="at least one argument"):
        elementwise(lambda: 0.0)
