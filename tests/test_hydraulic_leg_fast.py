"""The HydraulicLeg kernel, compiled and as its py_func (the readable reference, itself tested
against the array forms of hydrobs.actuators and robot.forward_dynamics in
test_hydraulic_leg.py): bit for bit at random and wild states for every pair of option
values, whole 2 s simulations bit-identical, the pluggable friction and contact laws (a
user's law compiled, or run in Python when numba cannot compile it), the time-signal cache,
copies and subclasses."""

from __future__ import annotations

import copy
import itertools
import math
import re
import struct
import subprocess
import sys
from typing import NamedTuple

import numpy as np
import pytest

import hydrobs
from hydrobs.timesignals import Onset
from hydrobs.actuators import (FrictionLaw, HydraulicActuators,
                               SimscapeFriction, TanhViscousFriction, hyq_actuators,
                               hyq_cylinder, hyq_cylinder_friction, hyq_fluid,
                               hyq_joint_friction, hyq_mounting, hyq_valve, laws)
from hydrobs.plants.contact import ContactLaw, SpringWall
from hydrobs.plants.hydraulic_leg import (TRUTH_LAYOUT, HydraulicLeg, LegTruth,
                                          MatchedDisturbance, make_rhs, rhs_kernel)
from hydrobs.sim import Controller, simulate


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


class _OddFriction:
    """A friction law of no known type, with force_scalar only (a method: runs in Python)."""

    def force_scalar(self, v):
        return 3.0 * v + 2.0 * math.atan(v)


def _smooth_valve_actuators():
    v = hyq_valve()
    smooth = type(v)(k_q=v.k_q, k_u=v.k_u, P_s=v.P_s, P_r=v.P_r, u_max=v.u_max,
                     dp_smooth=2e4)
    return HydraulicActuators(hyq_cylinder(), (smooth, smooth), hyq_fluid(), hyq_mounting(),
                              C0=1e-15)


CONFIGS = {
    "bare": dict(),
    "bare_no_stops_no_clamps": dict(end_stops=False, clamp_pressures=False),
    "no_leakage_C0": dict(actuators="no_leak"),
    "ch3_like_callable_load": dict(
        cylinder_friction=hyq_cylinder_friction(3), joint_friction=hyq_joint_friction(),
        foot_force=lambda t: np.array([10.0, -20.0]) * (1 - math.exp(-t))),
    "ch3_scenario_like": dict(
        cylinder_friction=hyq_cylinder_friction(3), joint_friction=hyq_joint_friction(),
        foot_force=Onset((10.0, -20.0), rate=1.0),
        matched_disturbance=MatchedDisturbance(((3.75e7, 2 * math.pi / 3, 0.0),
                                                (1.25e7, 4 * math.pi / 3, 0.0)),
                                               w1_gain=(1.0, 0.5), w2_gain=(-1.0, 0.2)),
        leakage=(Onset(1.5e-9, t_on=0.5, rate=3.0), Onset(0.7e-9, t_on=0.2, rate=0.5))),
    "ch4_like": dict(
        cylinder_friction=hyq_cylinder_friction(4), joint_friction=hyq_joint_friction(),
        foot_force=Onset((10.0, -10.0), t_on=0.3, t_off=1.5), leakage=(None, 0.7e-9),
        contact=SpringWall(1e4, (0.0, -0.62), (0.0, 1.0), damping=20.0)),
    "generic_callables": dict(
        cylinder_friction=(_OddFriction(), None), joint_friction=(None, _OddFriction()),
        foot_force=np.array([4.0, -3.0]),
        matched_disturbance=lambda t: np.array([[3e6 * math.sin(t), -2e6], [1e6, 4e6 * t]]),
        leakage=(lambda t: 1e-9 * min(t, 1.0), None)),
    "contact_only_smooth_valve": dict(
        actuators="smooth", contact=SpringWall(2e4, (0.1, -0.6), (-0.3, 1.0), damping=0.0),
        joint_friction=TanhViscousFriction(d_c=2.0, d_v=3.0, v_s=0.5)),
}


def _actuators(act):
    if act == "no_leak":
        return HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(),
                                  C0=0.0)
    if act == "smooth":
        return _smooth_valve_actuators()
    return act


def _plant(robot, name, cls=HydraulicLeg, **extra):
    kw = dict(CONFIGS[name])
    return cls(robot, _actuators(kw.pop("actuators", None)), **kw, **extra)


def _states(rng, act, n):
    """Random states: in range, beyond the end stops, in the wall, wild (pressures below 0 and
    above P_s, high speeds), exact zero pressure differences."""
    out = []
    for k in range(n):
        q = rng.uniform([-1.1, 0.45], [0.75, 2.3])
        v = rng.uniform(-3, 3, 2)
        P = np.concatenate([rng.uniform(act.P_r, act.P_s), rng.uniform(act.P_r, act.P_s)])
        if k % 5 == 1:
            q = rng.uniform([-1.6, 0.0], [1.4, 2.8])         # beyond the stops
        if k % 5 == 2:
            q = np.array([0.0, 0.6]) + rng.uniform(-0.05, 0.05, 2)   # foot into the wall
        if k % 5 == 3:
            v = rng.uniform(-40, 40, 2)
            P = rng.uniform(-5e6, 3e7, 4)
        if k % 5 == 4:
            P[2:] = P[:2]                                     # dP = 0 exactly
        out.append(np.concatenate([q, v, P]))
    return out


def _bits(seq) -> bytes:
    return struct.pack(f"{len(seq)}d", *seq)


def _same_bits(a, b) -> bool:
    """Bit-identical entries (a NaN only needs to be a NaN on both sides)."""
    return len(a) == len(b) and all(
        _bits((x,)) == _bits((y,)) or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


def _compare_paths(fast, ref, states, ts, rng, truth=True):
    """fast (compiled) and ref (compiled=False: the kernel's py_func) plants agree bit for bit
    on deriv_floats, deriv, truth_flat, the load cell and the hooks."""
    for k, x in enumerate(states):
        t = float(ts[k % len(ts)])
        u = tuple(rng.uniform(-14, 14, 2).tolist()) if k % 7 else (0.0, 0.0)
        xl = x.tolist()
        a = fast.deriv_floats(t, xl, u)
        b = ref.deriv_floats(t, xl, u)
        assert type(a) is tuple and all(type(v) is float for v in a)
        assert _same_bits(a, b), (k, a, b)
        np.testing.assert_array_equal(fast.deriv(t, x, np.array(u)), np.array(b))
        assert _bits(xl) == x.tobytes()                 # inputs untouched
        if truth:
            assert _same_bits(fast.truth_flat(t, xl, u), ref.truth_flat(t, xl, u)), k
        # the measurement row (load cells), compiled and as its py_func
        assert _same_bits(fast._measure(t, tuple(xl)).tolist(),
                          ref._measure(t, tuple(xl)).tolist())
        assert fast.check_state(t, x) == ref._check_state_full(t, x)
        assert fast.check_state(t, xl) == ref._check_state_full(t, x)
        xa, xb = x.tolist(), x.copy()
        assert fast.post_step(xa) == ref._post_step_full(xb)
        assert _bits(xa) == xb.tobytes()


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_compiled_kernel_equals_its_py_func(robot, name):
    """The compiled kernel (hot_path "compiled") and its py_func (compiled=False) give the
    same bits for every output at random and wild states; a friction object with only
    force_scalar (a method) runs the py_func with the reason in hot_path."""
    fast, ref = _plant(robot, name), _plant(robot, name, compiled=False)
    assert ref.hot_path == "python: compiled=False"
    if name == "generic_callables":
        assert fast.hot_path.startswith("python: ") and "_OddFriction.force_scalar" in \
            fast.hot_path
    else:
        assert fast.hot_path == "compiled", fast.hot_path
        assert fast._kernel is rhs_kernel()          # the one cached built-in kernel
    rng = np.random.default_rng(sum(map(ord, name)))
    ts = list(rng.uniform(0, 2, 30)) + [0.0, 0.3, 0.3, 1.5, 1.5, 0.2]
    _compare_paths(fast, ref, _states(rng, fast.actuators, 60), ts, rng)
    a, b = fast.truth(0.4, fast.static_state([-0.2, 1.4]), np.ones(2)), \
        ref.truth(0.4, fast.static_state([-0.2, 1.4]), np.ones(2))
    assert list(a) == [k for k, _ in TRUTH_LAYOUT] == list(LegTruth._fields)
    for key in a:
        assert a[key].shape == b[key].shape and a[key].tobytes() == b[key].tobytes(), key
    assert fast.static_state([-0.2, 1.4], t=0.7).tobytes() == \
        ref.static_state([-0.2, 1.4], t=0.7).tobytes()


def test_the_kernel_itself_compiled_and_uncompiled(robot):
    """One kernel call, compiled on the packed record and as py_func on the NamedTuples: the
    same pressure rates and the same output record (every field, detail on)."""
    from hydrobs.plants import _records
    from hydrobs.plants.hydraulic_leg import LegOut, LegRecord
    plant = _plant(robot, "ch4_like")
    k = plant._kernel
    rng = np.random.default_rng(5)
    for x in _states(rng, plant.actuators, 25):
        u = tuple(rng.uniform(-14, 14, 2).tolist())
        s = ((1e-9, 2e-10), (1e6, -2e5), (3e5, 0.0), (10.0, -10.0))
        rc, rp = np.zeros(1, plant._record.dtype), np.zeros(1, plant._record.dtype)
        for r in (rc, rp):
            _records.fill(r["params"], plant._params)
        a = k(rc, tuple(x.tolist()), u, s, True)
        views = _records.views(rp["out"], LegOut, {"truth": LegTruth})
        b = k.py_func((LegRecord(plant._params, views),), tuple(x.tolist()), u, s, True)
        assert _bits(a) == _bits(b) and len(a) == 4
        assert rc.tobytes() == rp.tobytes()
        assert np.all(rc["out"]["truth"]["C_t"] == (1e-9, 2e-10))
        assert _bits(a) == _bits(rc["out"]["P1_dot"][0].tolist() + rc["out"]["P2_dot"][0].tolist())


def test_internal_signals_equal_the_array_api(robot):
    """The kernel's intermediate signals against the array forms of hydrobs.actuators."""
    plant = _plant(robot, "ch3_scenario_like")
    act = plant.actuators
    rng = np.random.default_rng(8)
    for x in _states(rng, act, 10):
        u = rng.uniform(-14, 14, 2)
        t = float(rng.uniform(0, 2))
        s = plant.internal_signals(t, x, u)
        q, v, P1, P2 = x[:2], x[2:4], x[4:6], x[6:8]
        us = np.clip(u, -12, 12)
        np.testing.assert_array_equal(s["u"], us)
        np.testing.assert_array_equal(s["c"], act.mounting.lengths(q))
        np.testing.assert_array_equal(s["J_a"], act.jacobian(q))
        np.testing.assert_array_equal(s["x_p"], act.piston_positions(q))
        for a, b in zip((s["V1"], s["V2"]), act.volumes(q)):
            np.testing.assert_array_equal(a, b)
        for a, b in zip((s["Q1"], s["Q2"]), act.flows(us, P1, P2)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(s["q_L"], act.leakage(P1, P2, s["C_t"]))
        P1d, P2d = act.pressure_rates(q, v, P1, P2, us, s["C_t"], s["w1"], s["w2"])
        np.testing.assert_array_equal(s["P1_dot"], P1d)
        np.testing.assert_array_equal(s["P2_dot"], P2d)
        np.testing.assert_array_equal(s["x3"], act.load_force(P1, P2))
        np.testing.assert_array_equal(s["F"], plant.measure(t, x)["F"])
        np.testing.assert_array_equal(s["F"], s["x3"] - s["F_a"] + s["F_stop"])
        np.testing.assert_array_equal(s["tau_f"], hyq_joint_friction().force(v))


def _option_axes():
    """Each axis of the options the kernel branches on, with every kind of value."""
    tanh_j = TanhViscousFriction(d_c=2.0, d_v=3.0, v_s=0.5)
    return {
        "cylinder_friction": (None, hyq_cylinder_friction(3), (hyq_cylinder_friction(4), None)),
        "joint_friction": (None, hyq_joint_friction(), (None, tanh_j)),
        "foot_force": (None, np.array([4.0, -3.0]), Onset((10.0, -20.0), rate=1.0),
                       lambda t: np.array([10.0, -20.0]) * (1 - math.exp(-t))),
        "matched_disturbance": (
            None,
            MatchedDisturbance(((3.75e7, 2 * math.pi / 3, 0.0), (1.25e7, 4 * math.pi / 3, 0.0)),
                               w1_gain=(1.0, 0.5), w2_gain=(-1.0, 0.2)),
            lambda t: np.array([[3e6 * math.sin(t), -2e6], [1e6, 4e6 * t]])),
        "leakage": (None, (Onset(1.5e-9, t_on=0.5, rate=3.0), 0.7e-9),
                    (lambda t: np.float64(1e-9 * min(t, 1.0)), None)),
        "contact": (None, SpringWall(1e4, (0.0, -0.62), (0.0, 1.0), damping=20.0)),
        "end_stops": (True, False),
        "actuators": (None, "no_leak", "smooth"),
    }


def _option_combinations(pairwise: bool):
    """The full product of the option axes (3888 combinations), or a subset of it that holds
    every pair of values of every two axes (greedy covering, deterministic)."""
    axes = _option_axes()
    names = list(axes)
    full = list(itertools.product(*(range(len(axes[k])) for k in names)))
    if pairwise:
        def pairs(c):
            return {(i, c[i], j, c[j]) for i in range(len(c)) for j in range(i + 1, len(c))}
        todo = set().union(*(pairs(c) for c in full))
        order = np.random.default_rng(11).permutation(len(full))
        chosen = []
        while todo:
            best = max((full[i] for i in order), key=lambda c: len(pairs(c) & todo))
            chosen.append(best)
            todo -= pairs(best)
        full = chosen
    return [{k: axes[k][i] for k, i in zip(names, c)} for c in full]


def _check_combinations(robot, combos, n_states):
    rng = np.random.default_rng(3)
    pool = _states(rng, hyq_actuators(), 25)
    nan_state = pool[0].copy()
    nan_state[5] = math.nan
    pool.append(nan_state)
    for n, kw in enumerate(combos):
        kw = dict(kw)
        act = _actuators(kw.pop("actuators"))
        fast = HydraulicLeg(robot, act, **kw)
        ref = HydraulicLeg(robot, act, **kw, compiled=False)
        assert fast.hot_path == "compiled"
        states = [pool[(n_states * n + j) % len(pool)] for j in range(n_states)]
        ts = [float((n * 0.37 + j * 0.61) % 2.0) for j in range(n_states)]
        _compare_paths(fast, ref, states, ts, rng, truth=n % 2 == 0)


def test_kernel_bit_identical_to_py_func_for_every_pair_of_options(robot):
    """Every pair of option values (a covering subset of the option product), each plant at
    wild states (beyond the stops, in the wall, high speeds, pressures outside [0, P_s],
    dP = 0, saturated and zero inputs, a NaN pressure)."""
    combos = _option_combinations(pairwise=True)
    assert 12 <= len(combos) < 60
    _check_combinations(robot, combos, 26)


@pytest.mark.slow
def test_kernel_bit_identical_to_py_func_for_every_option_combination(robot):
    """The same over the full product of the option axes (3888 plants, 3 states each)."""
    combos = _option_combinations(pairwise=False)
    assert len(combos) == 3 * 3 * 4 * 3 * 3 * 2 * 2 * 3
    _check_combinations(robot, combos, 3)


# ------------------------------------------------------------------------- pluggable laws
class ViscousParams(NamedTuple):
    d_c: float
    d_v: float


def _user_tanh(p, v):
    """The tanh + viscous law of TanhViscousFriction (v_s = 1), written by a user."""
    return p.d_v * v + p.d_c * math.tanh(v / 1.0)


class _Gain:
    """A Python object a law may call (numba cannot)."""

    def __init__(self, k):
        self.k = k

    def __call__(self, v):
        return self.k * v


_GAIN = _Gain(50.0)


def _python_only_law(v):
    return _GAIN(v) + 5.0 * math.tanh(v / 1.0)


def _compiled_user_law(v):
    return 50.0 * v + 5.0 * math.tanh(v / 1.0)


def _x0_and_u(plant):
    x = plant.static_state([-0.2, 1.4])
    x[2:4] = [0.7, -0.4]
    return x.tolist(), (2.0, -3.0)


def test_user_friction_laws_compiled_and_in_python_equal_the_builtin(robot):
    """A user's f(v), a FrictionLaw(fn, params) and a law numba cannot compile (it calls a
    Python object) give the numbers of the built-in TanhViscousFriction(5, 50, 1) they
    restate, bit for bit; hot_path says which ran."""
    builtin = HydraulicLeg(robot, cylinder_friction=hyq_cylinder_friction(3),
                           joint_friction=hyq_cylinder_friction(3))
    users = {
        "f(v)": _compiled_user_law,
        "FrictionLaw": FrictionLaw(_user_tanh, ViscousParams(5.0, 50.0)),
        "python-only": _python_only_law,
    }
    x, u = _x0_and_u(builtin)
    rng = np.random.default_rng(9)
    states = _states(rng, builtin.actuators, 20)
    for name, law in users.items():
        p = HydraulicLeg(robot, cylinder_friction=law, joint_friction=law)
        if name == "python-only":
            assert p.hot_path.startswith("python: numba cannot compile the laws"), p.hot_path
        else:
            assert p.hot_path == "compiled", (name, p.hot_path)
            assert p._kernel is not rhs_kernel()                  # a kernel of its own
            assert p._kernel is HydraulicLeg(robot, cylinder_friction=law,
                                             joint_friction=law)._kernel   # built once
        for k, xs in enumerate(states):
            t, xl = 0.1 * k, xs.tolist()
            assert _same_bits(p.deriv_floats(t, xl, u), builtin.deriv_floats(t, xl, u)), name
            assert _same_bits(p.truth_flat(t, xl, u), builtin.truth_flat(t, xl, u)), name
        np.testing.assert_array_equal(p.measure(0.0, np.array(x))["F"],
                                      builtin.measure(0.0, np.array(x))["F"])


def test_user_friction_law_beside_builtin_ones(robot):
    """Per joint a mix: a user law on one cylinder and none, or a built-in one, on the other
    (one compiled kernel), against the built-in equivalent."""
    tv = hyq_cylinder_friction(3)
    cases = [((_compiled_user_law, None), (tv, None)),
             ((SimscapeFriction(10.0, 5.0, 50.0, 0.01), _compiled_user_law),
              (SimscapeFriction(10.0, 5.0, 50.0, 0.01), tv)),
             ((FrictionLaw(_user_tanh, ViscousParams(5.0, 50.0)), _compiled_user_law), (tv, tv))]
    rng = np.random.default_rng(4)
    states = _states(rng, hyq_actuators(), 15)
    for mine, theirs in cases:
        p = HydraulicLeg(robot, cylinder_friction=mine, joint_friction=(None, mine[0]))
        b = HydraulicLeg(robot, cylinder_friction=theirs, joint_friction=(None, theirs[0]))
        assert p.hot_path == "compiled", p.hot_path
        for k, xs in enumerate(states):
            xl = xs.tolist()
            assert _same_bits(p.deriv_floats(0.1, xl, (1.0, 2.0)),
                              b.deriv_floats(0.1, xl, (1.0, 2.0)))
    # two user laws with records of different types on the two cylinders: one kernel too
    K = NamedTuple("K", [("k", float)])
    mine = (FrictionLaw(_user_tanh, ViscousParams(5.0, 50.0)), FrictionLaw(_user_gain, K(2.0)))
    p = HydraulicLeg(robot, cylinder_friction=mine)
    assert p.hot_path == "compiled", p.hot_path
    ref = HydraulicLeg(robot, cylinder_friction=mine, compiled=False)
    for xs in states:
        assert _same_bits(p.deriv_floats(0.0, xs.tolist(), (1.0, 2.0)),
                          ref.deriv_floats(0.0, xs.tolist(), (1.0, 2.0)))


def _user_gain(p, v):
    return p.k * v


class WallParams(NamedTuple):
    y: float
    k: float


def _floor(p, px, py, vx, vy):
    """A floor at height p.y: the spring wall law restated by a user."""
    delta = (p.y - py) * 1.0
    if delta <= 0.0:
        return 0.0, 0.0, delta
    f = p.k * delta
    return 0.0 * f, f, delta


def test_user_contact_laws(robot):
    wall = SpringWall(1e4, (0.0, -0.62), (0.0, 1.0))
    builtin = HydraulicLeg(robot, contact=wall)
    forms = {"ContactLaw": ContactLaw(_floor, WallParams(-0.62, 1e4)),
             "function": lambda px, py, vx, vy: _floor(WallParams(-0.62, 1e4), px, py, vx, vy)}

    class MyWall(SpringWall):
        def force_scalar(self, px, py, vx, vy):
            return super().force_scalar(px, py, vx, vy)

    rng = np.random.default_rng(6)
    states = _states(rng, hyq_actuators(), 20)
    for name, c in list(forms.items()) + [("subclass", MyWall(1e4, (0.0, -0.62)))]:
        p = HydraulicLeg(robot, contact=c)
        if name == "subclass":     # an overridden force_scalar is the law, run in Python
            assert p.hot_path.startswith("python: ") and "MyWall.force_scalar" in p.hot_path
        else:
            assert p.hot_path == "compiled", (name, p.hot_path)
        for k, xs in enumerate(states):
            xl = xs.tolist()
            assert _same_bits(p.deriv_floats(0.2, xl, (1.0, -1.0)),
                              builtin.deriv_floats(0.2, xl, (1.0, -1.0))), (name, k)
            assert _same_bits(p.truth_flat(0.2, xl, (1.0, -1.0)),
                              builtin.truth_flat(0.2, xl, (1.0, -1.0))), (name, k)
    assert builtin.truth(0.0, np.r_[0.0, 0.6, 0, 0, 8e6, 8e6, 8e6, 8e6],
                         np.zeros(2))["F_contact"][1] > 0


class NoParamsLike(NamedTuple):
    z: float


@pytest.mark.parametrize("kw, fragment", [
    (dict(cylinder_friction=lambda v: "x"), "must return a force"),
    (dict(joint_friction=(None, lambda a, b: a)), "failed (TypeError"),
    (dict(cylinder_friction=FrictionLaw(lambda p, v: math.nan, ViscousParams(1.0, 1.0))),
     "finite"),
    (dict(contact=lambda px, py, vx, vy: (1.0, 2.0)), "(F_x, F_y, delta)"),
    (dict(contact=ContactLaw(_floor, NoParamsLike(0.0))), "failed (AttributeError"),
])
def test_bad_user_laws_are_refused_at_construction(robot, kw, fragment):
    with pytest.raises(hydrobs.ParameterError, match=re.escape(fragment)):
        HydraulicLeg(robot, **kw)


def test_numba_disabled_runs_the_same_kernel_in_python(robot):
    """With HYDROBS_JIT=0 the plant runs the kernel's py_func and says so; same bits."""
    code = ("import hydrobs, struct; from hydrobs.plants.hydraulic_leg import HydraulicLeg\n"
            "from hydrobs.actuators import hyq_cylinder_friction\n"
            "p = HydraulicLeg(hydrobs.load_robot('hyq_leg'), "
            "cylinder_friction=hyq_cylinder_friction(4))\n"
            "x = p.static_state([-0.2, 1.4]).tolist(); x[2] = 0.5\n"
            "print(p.hot_path); print(struct.pack('8d', *p.deriv_floats(0.0, x, (1.0, 2.0)))"
            ".hex())\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**__import__("os").environ, "HYDROBS_JIT": "0"}, check=True)
    hot, hexbits = r.stdout.strip().rsplit("\n", 1)
    assert hot == "python: numba is not installed or HYDROBS_JIT=0"
    p = HydraulicLeg(robot, cylinder_friction=hyq_cylinder_friction(4))
    x = p.static_state([-0.2, 1.4]).tolist()
    x[2] = 0.5
    assert _bits(p.deriv_floats(0.0, x, (1.0, 2.0))).hex() == hexbits


def test_make_rhs_is_the_one_law():
    """The kernels of the plant are make_rhs's function, compiled once per set of laws."""
    k = rhs_kernel()
    assert k is rhs_kernel(laws.friction_law, laws.friction_law, laws.spring_wall)
    assert k.py_func.__code__ is make_rhs(laws.friction_law, laws.friction_law,
                                          laws.spring_wall).__code__


# ------------------------------------------------------------------ caches, copies, classes
def test_time_signal_cache_in_any_order(robot):
    plant = _plant(robot, "ch3_scenario_like")
    x = plant.static_state([-0.2, 1.4]).tolist()
    for t in (0.5, 0.5, 0.2, 0.5, 0.6, 0.2, 0.2, 0.0, 1.5, 0.3):
        fresh = _plant(robot, "ch3_scenario_like", compiled=False)
        assert _bits(plant.deriv_floats(t, x, (1.0, -1.0))) == \
            _bits(fresh.deriv_floats(t, x, (1.0, -1.0)))
        fresh = _plant(robot, "ch3_scenario_like")
        assert _bits(plant.truth_flat(t, x, (1.0, -1.0))) == \
            _bits(fresh.truth_flat(t, x, (1.0, -1.0)))


def test_safe_joint_box_is_inside_the_valid_set(robot):
    """The box of check_state's fast path: every angle inside passes the full check, and the
    box reaches to within a few margins of the true limits."""
    plant = HydraulicLeg(robot)
    p_lo, p_hi, a1, b1, a2, b2 = plant._q_safe
    assert (p_lo, p_hi) == plant._pbad
    x = plant.static_state([-0.2, 1.4])
    for i, (a, b) in enumerate(((a1, b1), (a2, b2))):
        assert a < b
        for q in np.linspace(a, b, 2001)[1:-1]:
            xs = x.copy()
            xs[i] = q
            assert plant._check_state_full(0.0, xs) is None
        for q in (a - 1e-5, b + 1e-5):     # just outside: fails (the box is tight)
            xs = x.copy()
            xs[i] = q
            assert plant._check_state_full(0.0, xs) is not None, (i, q)


def test_deepcopy_gets_its_own_hot_path(robot):
    plant = _plant(robot, "ch3_scenario_like")
    twin = copy.deepcopy(plant)
    assert twin.deriv_floats is not plant.deriv_floats and twin._data is not plant._data
    assert twin._record is not plant._record and twin.hot_path == plant.hot_path
    x = plant.static_state([-0.2, 1.4]).tolist()
    assert _bits(twin.deriv_floats(0.4, x, (1.0, 2.0))) == \
        _bits(plant.deriv_floats(0.4, x, (1.0, 2.0)))
    mine = twin._record.tobytes()
    plant.deriv_floats(0.9, x, (-3.0, 2.0))          # writes only its own buffers
    assert twin._record.tobytes() == mine != plant._record.tobytes()


def test_subclass_overriding_deriv_floats_or_truth_keeps_its_own(robot):
    class Mine(HydraulicLeg):
        def deriv_floats(self, t, x, u):
            return (0.0,) * 8

        def truth(self, t, x, u):
            return {"z": np.zeros(1)}

    p = Mine(robot)
    assert p.deriv_floats(0.0, [0.0] * 8, (0.0, 0.0)) == (0.0,) * 8
    assert "truth_flat" not in vars(p) and "deriv_floats" not in vars(p)
    res = simulate(p, _PD(), t_end=0.002, x0=HydraulicLeg(robot).static_state([-0.2, 1.4]))
    assert list(res.truth) == ["z"]
    # the class-level deriv_floats (super()) is the instance's own law
    q = HydraulicLeg(robot, cylinder_friction=hyq_cylinder_friction(3))
    x = q.static_state([-0.1, 1.2]).tolist()
    assert _bits(HydraulicLeg.deriv_floats(q, 0.3, x, (1.0, 2.0))) == \
        _bits(q.deriv_floats(0.3, x, (1.0, 2.0)))


# -------------------------------------------------------------------------- simulations
class _PD(Controller):
    """Fixed-gain PD on the joint angles (backward-difference velocity), sinusoids."""

    def __init__(self, dt=1e-3):
        self.dt = dt

    def reset(self, t0, y0):
        self.q_prev = np.array(y0["q"], dtype=float)

    def step(self, t, y):
        q = y["q"]
        v = (q - self.q_prev) / self.dt
        self.q_prev = q
        s = math.sin(math.pi * t)
        e = np.array([-0.2 + 0.3 * s, 1.4 + 0.3 * math.sin(math.pi * t + 1)]) - q
        return 60.0 * e - 1.0 * v, {"e": e}


def _assert_same_run(a, b):
    for attr in ("t", "x", "u", "u_cmd", "x_final"):
        assert getattr(a, attr).tobytes() == getattr(b, attr).tobytes(), attr
    for group in ("y", "truth", "logs"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert list(ga) == list(gb), group
        for key in ga:
            assert ga[key].tobytes() == gb[key].tobytes(), (group, key)
    assert a.counters["clamped_entries"] == b.counters["clamped_entries"]
    assert a.counters["saturated_entries"] == b.counters["saturated_entries"]


@pytest.mark.parametrize("name", ["ch3_scenario_like", "ch4_like"])
def test_simulation_2s_compiled_bit_identical_to_py_func(robot, name):
    """A 2 s simulate() run of the compiled plant (float path) equals bit for bit the run of
    the py_func plant (20 000 plant steps, 80 000 kernel calls, truth recorded)."""
    x0 = _plant(robot, name).static_state([-0.2, 1.4])
    a = simulate(_plant(robot, name), _PD(), t_end=2.0, x0=x0)
    b = simulate(_plant(robot, name, compiled=False), _PD(), t_end=2.0, x0=x0)
    assert a.status == b.status == "completed" and np.ptp(a.x[:, 0]) > 1e-2
    _assert_same_run(a, b)


def test_simulation_float_path_equals_array_path(robot):
    x0 = _plant(robot, "generic_callables").static_state([-0.2, 1.4])
    for name in ("generic_callables", "ch4_like"):
        a = simulate(_plant(robot, name), _PD(), t_end=0.3, x0=x0)
        b = simulate(_plant(robot, name), _PD(), t_end=0.3, x0=x0, use_floats=False)
        assert a.status == "completed" and np.ptp(a.x[:, 0]) > 1e-3
        _assert_same_run(a, b)
