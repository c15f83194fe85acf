"""The generated hot path of HydraulicLeg (plants/_hydraulic_leg_codegen.py) against the
readable reference law (HydraulicLeg._deriv_floats_reference, itself tested against the array
forms of hydrobs.actuators and robot.forward_dynamics in test_hydraulic_leg.py): the same
numbers at random and wild states for every option combination, bit for bit where every term
is kept, and whole simulations that are bit-identical to one integrating the reference on
the simulator's array path."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators import (HydraulicActuators, LeakageFault, TanhViscousFriction,
                               hyq_actuators, hyq_cylinder, hyq_cylinder_friction, hyq_fluid,
                               hyq_joint_friction, hyq_mounting, hyq_valve)
from hydrobs.plants._hydraulic_leg_codegen import TRUTH_LAYOUT, build_fast_paths
from hydrobs.plants.contact import SpringWall
from hydrobs.plants.hydraulic_leg import FootLoad, HydraulicLeg, MatchedDisturbance
from hydrobs.sim import Controller, simulate


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


class _OddFriction:
    """A friction law of no known type (called, not inlined)."""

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
        foot_force=FootLoad((10.0, -20.0), rate=1.0),
        matched_disturbance=MatchedDisturbance(((3.75e7, 2 * math.pi / 3, 0.0),
                                                (1.25e7, 4 * math.pi / 3, 0.0)),
                                               w1_gain=(1.0, 0.5), w2_gain=(-1.0, 0.2)),
        leakage=(LeakageFault(0.5, 1.5e-9, rate=3.0), LeakageFault(0.2, 0.7e-9))),
    "ch4_like": dict(
        cylinder_friction=hyq_cylinder_friction(4), joint_friction=hyq_joint_friction(),
        foot_force=FootLoad((10.0, -10.0), t_on=0.3, t_off=1.5), leakage=(None, 0.7e-9),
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


def _plant(robot, name, cls=HydraulicLeg):
    kw = dict(CONFIGS[name])
    act = kw.pop("actuators", None)
    if act == "no_leak":
        act = HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(),
                                 C0=0.0)
    elif act == "smooth":
        act = _smooth_valve_actuators()
    return cls(robot, act, **kw)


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


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_generated_deriv_equals_reference(robot, name):
    """deriv_floats (generated) == the reference at every entry; with every term kept
    (full=True) bit for bit, the sign of zeros included; deriv (array path) the same."""
    plant = _plant(robot, name)
    ref_plant = _plant(robot, name)
    full, _, _, _ = build_fast_paths(ref_plant._fast_params(), full=True)
    assert plant.deriv_floats is not HydraulicLeg.deriv_floats
    rng = np.random.default_rng(sum(map(ord, name)))
    ts = list(rng.uniform(0, 2, 30)) + [0.0, 0.3, 0.3, 1.5, 1.5, 0.2]
    for k, x in enumerate(_states(rng, plant.actuators, 60)):
        t = float(ts[k % len(ts)])
        u = rng.uniform(-14, 14, 2) if k % 7 else np.zeros(2)
        xl, ul = x.tolist(), tuple(u.tolist())
        ref = ref_plant._deriv_floats_reference(t, xl, ul)
        fast = plant.deriv_floats(t, xl, ul)
        assert isinstance(fast, tuple) and all(type(a) is float for a in fast)
        assert all(a == b or (math.isnan(a) and math.isnan(b)) for a, b in zip(fast, ref)), \
            (name, k, fast, ref)
        assert _bits(full(t, xl, ul)) == _bits(ref), (name, k)
        np.testing.assert_array_equal(plant.deriv(t, x, u), np.array(ref))
        assert xl == x.tolist() and ul == tuple(u.tolist())     # inputs untouched


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_generated_truth_measure_and_hooks_equal_reference(robot, name):
    """truth (generated, flat) and the load cell bit for bit against the reference forms;
    check_state and post_step (fast paths) answer as the full checks do."""
    plant = _plant(robot, name)
    ref = _plant(robot, name)
    rng = np.random.default_rng(7 + len(name))
    for k, x in enumerate(_states(rng, plant.actuators, 40)):
        t = float(rng.uniform(0, 2))
        u = rng.uniform(-14, 14, 2)
        a, b = plant.truth(t, x, u), ref._truth_reference(t, x, u)
        assert list(a) == list(b) == [key for key, _ in TRUTH_LAYOUT]
        for key in a:
            assert a[key].shape == b[key].shape and a[key].tobytes() == b[key].tobytes(), key
        flat = plant.truth_flat(t, x.tolist(), tuple(u.tolist()))
        assert _bits(flat) == np.concatenate([b[key] for key in b]).tobytes()
        assert _bits(plant._load_cell_floats(x.tolist())) == _bits(ref._load_cell(x))
        y = plant.measure(t, x)
        np.testing.assert_array_equal(y["F"], ref._load_cell(x))
        np.testing.assert_array_equal(y["q"], x[:2])
        assert plant.check_state(t, x) == ref._check_state_full(t, x)
        assert plant.check_state(t, x.tolist()) == ref._check_state_full(t, x)
        xa, xb = x.tolist(), x.copy()
        assert plant.post_step(xa) == ref._post_step_full(xb)
        assert xa == xb.tolist()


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


def test_time_signal_cache_in_any_order(robot):
    plant = _plant(robot, "ch3_scenario_like")
    x = plant.static_state([-0.2, 1.4]).tolist()
    for t in (0.5, 0.5, 0.2, 0.5, 0.6, 0.2, 0.2, 0.0):
        fresh = _plant(robot, "ch3_scenario_like")
        assert _bits(plant.deriv_floats(t, x, (1.0, -1.0))) == \
            _bits(fresh._deriv_floats_reference(t, x, (1.0, -1.0)))
        assert _bits(plant.truth_flat(t, x, (1.0, -1.0))) == \
            _bits(np.concatenate(list(fresh._truth_reference(t, np.array(x),
                                                              np.array([1.0, -1.0])).values())))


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


class _ReferenceLeg(HydraulicLeg):
    """The same plant with the reference law everywhere: deriv on the array path from the
    readable float law, the reference truth and load cell, the full hooks."""

    deriv_floats = None        # no float path: the simulator takes the array path

    def deriv(self, t, x, u):
        return np.array(self._deriv_floats_reference(t, x.tolist(), tuple(u.tolist())))

    def truth(self, t, x, u):
        return self._truth_reference(t, x, u)

    def measure(self, t, x):
        return {"q": x[0:2].copy(), "P1": x[4:6].copy(), "P2": x[6:8].copy(),
                "F": np.array(self._load_cell(x))}

    def check_state(self, t, x):
        return self._check_state_full(t, x)

    def post_step(self, x):
        return self._post_step_full(x)


@pytest.mark.parametrize("name", ["ch3_like_callable_load", "ch3_scenario_like", "ch4_like",
                                  "generic_callables"])
def test_simulation_bit_identical_to_reference_on_array_path(robot, name):
    """A simulate() run of the plant (float path, generated law, flat truth) equals bit for bit
    one of the reference plant on the array path (and the plant's own array path)."""
    t_end = 0.3
    runs = [simulate(_plant(robot, name), _PD(), t_end=t_end,
                     x0=_plant(robot, name).static_state([-0.2, 1.4])),
            simulate(_plant(robot, name), _PD(), t_end=t_end, use_floats=False,
                     x0=_plant(robot, name).static_state([-0.2, 1.4])),
            simulate(_plant(robot, name, _ReferenceLeg), _PD(), t_end=t_end,
                     x0=_plant(robot, name).static_state([-0.2, 1.4]))]
    a = runs[0]
    assert a.status == "completed" and np.ptp(a.x[:, 0]) > 1e-3
    for b in runs[1:]:
        for attr in ("t", "x", "u", "u_cmd", "x_final"):
            assert getattr(a, attr).tobytes() == getattr(b, attr).tobytes(), attr
        for group in ("y", "truth", "logs"):
            ga, gb = getattr(a, group), getattr(b, group)
            assert list(ga) == list(gb), group
            for key in ga:
                assert ga[key].tobytes() == gb[key].tobytes(), (group, key)
        assert a.counters["clamped_entries"] == b.counters["clamped_entries"]
        assert a.counters["saturated_entries"] == b.counters["saturated_entries"]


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


def test_hyq_actuators_default_plant_generates(robot):
    p = HydraulicLeg(robot, hyq_actuators(4))
    assert "def deriv_floats" in p._fast_src and "_aba(" in p._fast_src


def test_deepcopy_gets_its_own_hot_path(robot):
    import copy
    plant = _plant(robot, "ch3_scenario_like")
    twin = copy.deepcopy(plant)
    assert twin.deriv_floats is not plant.deriv_floats and twin._data is not plant._data
    x = plant.static_state([-0.2, 1.4]).tolist()
    assert _bits(twin.deriv_floats(0.4, x, (1.0, 2.0))) == \
        _bits(plant.deriv_floats(0.4, x, (1.0, 2.0)))
    assert twin.deriv_floats.__globals__["_data"] is twin._data


# ------------------------------------------------------------------ the numba kernel
# (plants/_hydraulic_leg_numba.py: the hydraulics compiled, one pin.aba in Python)

def _cmp_bits(a, b) -> bool:
    """Bit-identical entries (a NaN only needs to be a NaN on both sides)."""
    return all(_bits((x,)) == _bits((y,)) or (math.isnan(x) and math.isnan(y))
               for x, y in zip(a, b))


def test_kernel_is_used_where_it_covers_the_options(robot):
    """Every option the kernel compiles selects it; an unknown friction law or contact
    environment keeps the generated pure-Python path (the fallback), with the reason."""
    for name in CONFIGS:
        plant = _plant(robot, name)
        if name == "generic_callables":      # _OddFriction is not a known law
            assert plant.hot_path == "python: friction law _OddFriction is not compiled"
            assert plant.deriv_floats is plant._deriv_floats_python
            assert plant._kernel_params is None
        else:
            assert plant.hot_path == "numba", name
            assert plant.deriv_floats is not plant._deriv_floats_python

    class MyWall(SpringWall):
        def force_scalar(self, px, py, vx, vy):
            return 1.0, 2.0, 0.5

    p = HydraulicLeg(robot, contact=MyWall(1e4, (0.0, -0.62)))
    assert p.hot_path == "python: contact environment MyWall is not compiled"
    x = p.static_state([-0.2, 1.4]).tolist()
    assert _bits(p.deriv_floats(0.1, x, (1.0, 2.0))) == \
        _bits(p._deriv_floats_reference(0.1, x, (1.0, 2.0)))


def _option_axes():
    """Each axis of the options the kernel branches on, with every kind of value."""
    tanh_j = TanhViscousFriction(d_c=2.0, d_v=3.0, v_s=0.5)
    return {
        "cylinder_friction": (None, hyq_cylinder_friction(3), (hyq_cylinder_friction(4), None)),
        "joint_friction": (None, hyq_joint_friction(), (None, tanh_j)),
        "foot_force": (None, np.array([4.0, -3.0]), FootLoad((10.0, -20.0), rate=1.0),
                       lambda t: np.array([10.0, -20.0]) * (1 - math.exp(-t))),
        "matched_disturbance": (
            None,
            MatchedDisturbance(((3.75e7, 2 * math.pi / 3, 0.0), (1.25e7, 4 * math.pi / 3, 0.0)),
                               w1_gain=(1.0, 0.5), w2_gain=(-1.0, 0.2)),
            lambda t: np.array([[3e6 * math.sin(t), -2e6], [1e6, 4e6 * t]])),
        "leakage": (None, (LeakageFault(0.5, 1.5e-9, rate=3.0), 0.7e-9),
                    (lambda t: np.float64(1e-9 * min(t, 1.0)), None)),
        "contact": (None, SpringWall(1e4, (0.0, -0.62), (0.0, 1.0), damping=20.0)),
        "end_stops": (True, False),
        "actuators": (None, "no_leak", "smooth"),
    }


def _combo_plant(robot, kw):
    kw = dict(kw)
    act = kw.pop("actuators")
    if act == "no_leak":
        act = HydraulicActuators(hyq_cylinder(), hyq_valve(), hyq_fluid(), hyq_mounting(),
                                 C0=0.0)
    elif act == "smooth":
        act = _smooth_valve_actuators()
    return HydraulicLeg(robot, act, **kw)


def _option_combinations(pairwise: bool):
    """The full product of the option axes (3888 combinations), or a subset of it that holds
    every pair of values of every two axes (greedy covering, deterministic)."""
    import itertools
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


def _check_kernel_combinations(robot, combos, n_states):
    rng = np.random.default_rng(3)
    pool = _states(rng, hyq_actuators(), 25)
    nan_state = pool[0].copy()
    nan_state[5] = math.nan
    pool.append(nan_state)
    for n, kw in enumerate(combos):
        plant = _combo_plant(robot, kw)
        assert plant.hot_path == "numba"
        for j in range(n_states):
            x = pool[(n_states * n + j) % len(pool)]
            t = float((n * 0.37 + j * 0.61) % 2.0)
            u = (0.0, 0.0) if j % 4 == 0 else tuple(rng.uniform(-14, 14, 2).tolist())
            xl = x.tolist()
            r = plant._deriv_floats_reference(t, xl, u)
            a = plant.deriv_floats(t, xl, u)
            assert type(a) is tuple and all(type(v) is float for v in a)
            assert _cmp_bits(a, r), (kw, j, a, r)
            b = plant._deriv_floats_python(t, xl, u)
            assert all(p == q or (math.isnan(p) and math.isnan(q)) for p, q in zip(b, r))


def test_kernel_bit_identical_to_reference_for_every_pair_of_options(robot):
    """Every pair of option values (a covering subset of the option product), each plant at
    wild states (beyond the stops, in the wall, high speeds, pressures outside [0, P_s],
    dP = 0, saturated and zero inputs, a NaN pressure): the numba path equals the reference
    bit for bit, and the generated Python fallback equals it (==, _hydraulic_leg_codegen.py)."""
    combos = _option_combinations(pairwise=True)
    assert 12 <= len(combos) < 60
    _check_kernel_combinations(robot, combos, 26)


@pytest.mark.slow
def test_kernel_bit_identical_to_reference_for_every_option_combination(robot):
    """The same over the full product of the option axes (3888 plants, 3 states each)."""
    combos = _option_combinations(pairwise=False)
    assert len(combos) == 3 * 3 * 4 * 3 * 3 * 2 * 2 * 3
    _check_kernel_combinations(robot, combos, 3)


@pytest.mark.parametrize("name", sorted(set(CONFIGS) - {"generic_callables"}))
def test_kernel_parameter_vector_and_signal_cache(robot, name):
    """The time-signal slots follow the last t in any order of times, and a plant's kernel
    parameters are its own (a copy gets a new vector, written by its own calls only)."""
    import copy
    plant = _plant(robot, name)
    assert plant.hot_path == "numba"
    twin = copy.deepcopy(plant)
    assert twin._kernel_params is not plant._kernel_params
    K0 = twin._kernel_params.copy()
    x = plant.static_state([-0.2, 1.4]).tolist()
    for t in (0.5, 0.5, 0.2, 0.5, 0.6, 0.2, 0.2, 0.0, 1.5, 0.3):
        fresh = _plant(robot, name)
        assert _bits(plant.deriv_floats(t, x, (1.0, -1.0))) == \
            _bits(fresh._deriv_floats_reference(t, x, (1.0, -1.0)))
    assert twin._kernel_params.tobytes() == K0.tobytes()


@pytest.mark.parametrize("name", ["ch3_scenario_like", "ch4_like"])
def test_kernel_simulation_2s_bit_identical_to_reference(robot, name):
    """A 2 s simulate() run on the numba path equals bit for bit the reference plant's run on
    the array path (20 000 plant steps, 80 000 kernel calls)."""
    x0 = _plant(robot, name).static_state([-0.2, 1.4])
    a = simulate(_plant(robot, name), _PD(), t_end=2.0, x0=x0)
    b = simulate(_plant(robot, name, _ReferenceLeg), _PD(), t_end=2.0, x0=x0)
    assert a.status == b.status == "completed" and np.ptp(a.x[:, 0]) > 1e-2
    assert a.x.tobytes() == b.x.tobytes() and a.x_final.tobytes() == b.x_final.tobytes()
    for key in a.truth:
        assert a.truth[key].tobytes() == b.truth[key].tobytes(), key
    assert a.counters["clamped_entries"] == b.counters["clamped_entries"]
