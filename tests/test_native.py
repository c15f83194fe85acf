"""The Pinocchio bridge of compiled kernels (hydrobs._native): its copies of the robots' models
give pin.aba's and pin.computeRNEADerivatives' numbers bit for bit, from Python and from
compiled kernels; models it cannot copy, bad arrays and a switched-off bridge are refused
with the reason; and the two users (the chapter-3 controller's tick and the leg plant's
derivative) give the same runs bit for bit through the bridge and through the bindings."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import hydrobs
from hydrobs import _jit, _native
from hydrobs.actuators.presets import hyq_actuators
from hydrobs.control.backstepping_ftc import BacksteppingFTC
from hydrobs.scenarios import ch3
from hydrobs.sim import simulate

ROBOTS = ["hyq_leg", "mini_excavator", "ur5", "panda", "double_pendulum"]


def test_the_bridge_is_there_wherever_the_fast_extra_is():
    """With numba and the [fast] extra's headers installed (CI, `make test`), the bridge builds:
    a silent fallback would hide a lost speedup."""
    if not _jit.jit_enabled() or os.environ.get("HYDROBS_NATIVE", "1") == "0":
        pytest.skip("compiled kernels are off in this process")
    assert _native.available(), _native.why_not()
    assert _native.why_not() is None


@pytest.mark.parametrize("name", ROBOTS)
def test_copies_of_the_robots_are_exact(name):
    """Every robot the chapters and the docs use: aba and computeRNEADerivatives (tau, both
    partial derivatives, the symmetric M) bit for bit at 200 random states."""
    if not _native.available():
        pytest.skip(_native.why_not())
    model = hydrobs.load_robot(name).model
    rb = _native.rigid_body(model)
    assert rb is not None, _native.refusal(model)
    assert rb.mismatch(model, states=200, seed=7) is None
    assert (rb.nq, rb.nv) == (model.nq, model.nv)


def test_a_changed_copy_is_caught():
    """The check compares bits: a copy whose inertia differs by one part in 1e15 fails it."""
    if not _native.available():
        pytest.skip(_native.why_not())
    model = hydrobs.load_robot("hyq_leg").model
    rb = _native.rigid_body(model)
    other = pin.Model(model)
    Y = other.inertias[2]
    other.inertias[2] = pin.Inertia(Y.mass * (1 + 1e-15), Y.lever, Y.inertia)
    bad = rb.mismatch(other, states=5)
    assert bad is not None and "differs" in bad


def test_models_it_cannot_copy_keep_the_bindings():
    """A free-flyer (no joint kind of the bridge's list) gets no copy, and the reason names the
    joint and the kinds the bridge copies."""
    if not _native.available():
        pytest.skip(_native.why_not())
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    assert _native.rigid_body(model) is None
    why = _native.refusal(model)
    assert "JointModelFreeFlyer" in why and "JointModelRY" in why


def test_bad_arrays_are_refused_before_the_call():
    if not _native.available():
        pytest.skip(_native.why_not())
    rb = _native.rigid_body(hydrobs.load_robot("hyq_leg").model)
    q, v, tau, out = np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
    with pytest.raises(ValueError, match="q must be a C-contiguous float64 array of at least 2"):
        _native.rb_aba(rb.handle, np.zeros(4)[::2], v, tau, out)
    with pytest.raises(ValueError, match="ddq must be"):
        _native.rb_aba(rb.handle, q, v, tau, np.zeros(1))
    with pytest.raises(ValueError, match="M must be"):
        _native.rb_rnea_derivatives(rb.handle, q, v, tau, out, np.zeros((2, 2)),
                                    np.zeros((2, 2)), np.zeros(3))
    with pytest.raises(RuntimeError, match="live RigidBody handle"):
        _native.rb_aba(0, q, v, tau, out)
    with pytest.raises(TypeError, match="rebuild it"):
        import pickle
        pickle.dumps(rb)


def test_compiled_calls_equal_the_python_calls():
    """A kernel calling the bridge (numba's direct call) and its py_func (ctypes) give the same
    bits, and the same as the bindings."""
    if not _native.available():
        pytest.skip(_native.why_not())
    model = hydrobs.load_robot("ur5").model
    rb = _native.rigid_body(model)

    @_jit.kernel(cache=False)
    def both(h, Q, V, A, out, tau, dq, dv, M):
        for k in range(Q.shape[0]):
            _native.rb_aba(h, Q[k], V[k], A[k], out[k])
            _native.rb_rnea_derivatives(h, Q[k], V[k], A[k], tau[k], dq[k], dv[k], M[k])

    rng = np.random.default_rng(3)
    n = model.nv
    Q, V, A = rng.uniform(-3, 3, (50, n)), rng.normal(0, 2, (50, n)), rng.normal(0, 30, (50, n))
    outs = [[np.zeros((50, n)), np.zeros((50, n))] + [np.zeros((50, n, n)) for _ in range(3)]
            for _ in range(2)]
    both(rb.handle, Q, V, A, *outs[0])
    both.py_func(rb.handle, Q, V, A, *outs[1])
    for a, b in zip(*outs):
        assert a.tobytes() == b.tobytes()
    data = model.createData()
    for k in range(50):
        assert outs[0][0][k].tobytes() == pin.aba(model, data, Q[k], V[k], A[k]).tobytes()


def test_switched_off_it_says_so_and_the_users_take_the_bindings():
    code = r"""
import json, hydrobs
from hydrobs import _native
from hydrobs.scenarios import ch3
robot = hydrobs.load_robot("hyq_leg")
plant = ch3.build_plant(robot, ch3.CASES["tables"])
ctrl = ch3.build_controller(robot, "FTC", rho=(1.0, 1.0))
print(json.dumps([_native.available(), _native.why_not(), plant.rigid_body_path,
                  ctrl.tick_path, plant.hot_path]))
"""
    env = dict(os.environ, HYDROBS_NATIVE="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout
    avail, why, plant_path, tick_path, hot = json.loads(out.strip().splitlines()[-1])
    assert avail is False and why == "HYDROBS_NATIVE=0"
    assert plant_path == "bindings (HYDROBS_NATIVE=0)"
    if _jit.jit_enabled():
        assert hot == "compiled"
        assert tick_path == "compiled, around the Pinocchio bindings (HYDROBS_NATIVE=0)"


def _ftc_run(robot, case, native, compiled=True, t_end=0.6):
    plant = ch3.build_plant(robot, case, native=native, compiled=compiled)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    ctrl = BacksteppingFTC(robot, hyq_actuators(3), ch3.SinusoidalReference(), mode="FTC",
                           rho=(2000.0, 2000.0), t_arm=0.05, dt=ch3.DT_CTRL, native=native,
                           compiled=compiled)
    res = simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=ch3.DT_PLANT, dt_ctrl=ctrl.dt)
    return plant, ctrl, res


def test_chapter3_runs_are_the_same_through_the_bridge_and_the_bindings():
    """The FTC closed loop on the table plant (foot load, matched disturbance) with both faults
    starting inside the horizon, so that detection and identification run: bridge (one call
    per tick, the derivative with its signals in one call), bindings and the uncompiled
    reference give the same states, inputs and logs, bit for bit."""
    robot = hydrobs.load_robot("hyq_leg")
    case = ch3.Ch3Case("early", 0.6, (0.1, 0.2), windows={"healthy": (0.0, 0.1),
                                                        "faulty": (0.3, 0.6)})
    fast_plant, fast_ctrl, fast = _ftc_run(robot, case, native=True)
    _, _, slow = _ftc_run(robot, case, native=False)
    if _native.available():
        assert fast_plant.rigid_body_path.startswith("bridge"), fast_plant.rigid_body_path
        assert fast_ctrl.tick_path == "compiled, one call (Pinocchio bridge)"
    assert np.any(fast.logs["s"][-1] > 0), "the run must detect a fault"
    for a, b in ((fast.x, slow.x), (fast.u, slow.u), (fast.u_cmd, slow.u_cmd)):
        assert a.tobytes() == b.tobytes()
    for k in fast.logs:
        assert fast.logs[k].tobytes() == slow.logs[k].tobytes(), k
    for k in fast.truth:
        assert fast.truth[k].tobytes() == slow.truth[k].tobytes(), k
    _, _, ref = _ftc_run(robot, case, native=True, compiled=False, t_end=0.15)
    n = len(ref.t)
    assert ref.x.tobytes() == fast.x[:n].tobytes()
    assert ref.logs["C_hat"].tobytes() == fast.logs["C_hat"][:n].tobytes()


def test_signal_record_equals_the_python_signals():
    """leg_signals on the plant's record (Python and compiled) against the plant's own Python
    signals at times around every onset, for the chapter-3 and chapter-4 forms."""
    from hydrobs.plants.hydraulic_leg import leg_signals
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch3.build_plant(robot, ch3.Ch3Case("s", 1.0, (0.25, 0.5)))
    S = plant._params.sig
    assert S.encoded and S.lk0_on and S.lk1_on and S.w_on and S.fd_on
    signals = plant._signals_fn()
    k = _jit.kernel(cache=False)(lambda R, t: leg_signals(R[0].params.sig, t))
    ts = [0.0, 1e-12, 0.25, math.nextafter(0.25, 0.0), 0.5, math.nextafter(0.5, 1.0), 0.731,
          3.0, 41.9, 100.0]
    for t in ts:
        want = signals(t)
        assert leg_signals(S, t) == want, t
        assert k(plant._record, t) == want, t


class _StiffPD:
    """A stiff valve loop that saturates the valves and drives the chamber pressures into their
    clamps (the stress case of bench/bench_leg.py)."""

    dt = 1e-3

    def reset(self, t0, y0):
        self.q0 = np.asarray(y0["q"], dtype=float).copy()

    def step(self, t, y):
        q_d = self.q0 + np.array([0.3, -0.4]) * math.sin(8.0 * t)
        return 400.0 * (q_d - np.asarray(y["q"], dtype=float)), {}


def _stress(native, t_end=0.4):
    from hydrobs.sim import Controller
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch3.build_plant(robot, ch3.Ch3Case("s", t_end, (0.1, 0.2)), native=native)
    ctrl = type("StiffPD", (_StiffPD, Controller), {})()
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    return plant, simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=1e-4, dt_ctrl=1e-3)


def test_compiled_runs_of_steps_leave_the_box_as_the_python_loop_does():
    """RK4 steps in one compiled call (plant.compiled_rhs) on a run that clamps pressures on
    many steps: each step that leaves the hook box goes back to the Python loop's handling,
    so states, clamp and saturation counts equal the bindings path's bit for bit."""
    fast_plant, fast = _stress(True)
    slow_plant, slow = _stress(False)
    if _native.available():
        assert getattr(fast_plant, "compiled_rhs", None) is not None
    assert getattr(slow_plant, "compiled_rhs", None) is None
    assert slow.counters["clamped_entries"] > 50, slow.counters
    assert fast.x.tobytes() == slow.x.tobytes()
    assert fast.x_final.tobytes() == slow.x_final.tobytes()
    for key in ("clamped_entries", "saturated_ticks", "plant_steps"):
        assert fast.counters[key] == slow.counters[key], key


def test_the_hook_box_is_where_the_hooks_do_nothing():
    """States drawn inside the plant's box: post_step clips nothing and check_state passes;
    just outside a face of the box, the hooks' fast paths no longer apply."""
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    box = plant._hook_box()
    assert box.shape == (8, 2) and np.all(box[:, 0] < box[:, 1])
    rng = np.random.default_rng(11)
    lo, hi = np.maximum(box[:, 0], -50.0), np.minimum(box[:, 1], 50.0)
    lo[4:], hi[4:] = box[4:, 0], box[4:, 1]
    for _ in range(2000):
        x = rng.uniform(lo, hi)
        xm = x.copy()
        assert plant.post_step(xm) == 0 and xm.tobytes() == x.tobytes()
        assert plant.check_state(0.0, x) is None
    x = plant.static_state([-0.2, 1.4])
    x[4] = math.nextafter(box[4, 1], math.inf)
    xm = x.copy()
    assert plant.post_step(xm) == 1 or plant.check_state(0.0, x) is not None \
        or not (plant._q_safe[0] <= x[4] <= plant._q_safe[1])


def test_a_subclass_with_its_own_hooks_keeps_the_python_steps():
    from hydrobs.plants.hydraulic_leg import HydraulicLeg

    class Capped(HydraulicLeg):
        def post_step(self, x):
            return super().post_step(x)

    robot = hydrobs.load_robot("hyq_leg")
    plant = Capped(robot, hyq_actuators(3))
    assert getattr(plant, "compiled_rhs", None) is None


def test_old_builds_and_kernel_folders_are_pruned(tmp_path):
    """One folder per source version (bridge builds, numba caches): the current one and the
    newest few stay, and so does anything used within a day; older ones go."""
    import time
    now = time.time()
    cur = tmp_path / "current"
    ages = {"a": 3, "b": 5, "c": 7, "d": 9, "e": 0.5}          # days since last use
    for name, days in ages.items():
        p = tmp_path / name
        p.mkdir()
        (p / "librigid_body.so").write_bytes(b"x")
        os.utime(p, (now - days * 86400, now - days * 86400))
    _jit.prune_versions(cur, keep=3)
    left = sorted(p.name for p in tmp_path.iterdir())
    # kept: the current, the two newest others (e, a), and none of the older b, c, d
    assert left == ["a", "current", "e"]
    _jit.prune_versions(cur, keep=1)      # e was used within a day: kept all the same
    assert sorted(p.name for p in tmp_path.iterdir()) == ["current", "e"]
