"""The compiled tick loop (:mod:`hydrobs.sim.compiled_loop`): whole chapter-3 runs bit for bit
equal to the Python loop (every recorded array, the final state and the counters), the
hand-back to Python where the plant leaves its box, a non-finite command, progress and
Ctrl-C between blocks, and every reason for staying on the Python loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs._jit import jit_enabled, kernel
from hydrobs.errors import SimulationDivergedError
from hydrobs.scenarios import ch3
from hydrobs.contracts import CompiledStep
from hydrobs.sim import Controller, DormandPrince54, SensorSet, simulate
from hydrobs.sim import compiled_loop

pytestmark = pytest.mark.skipif(not jit_enabled(), reason="the compiled loop needs numba")


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def _run(robot, mode="FTC", t_end=0.3, case=ch3.QUICK_CASE, plant_kw=None, ref=None,
         **kw):
    plant = ch3.build_plant(robot, case, **(plant_kw or {}))
    ctrl = ch3.build_controller(robot, mode, rho=np.full(2, 3000.0) if mode == "FTC" else None)
    if ref is not None:
        ctrl.reference = ref
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    return simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=ch3.DT_PLANT, dt_ctrl=ctrl.dt,
                    **kw)


def _same_runs(a, b, n=None) -> None:
    """Every recorded array, the final state and the counters bit for bit equal."""
    n = len(a.t) if n is None else n
    assert len(a.t) == len(b.t) == n
    for name in ("t", "x", "u", "u_cmd"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for group in ("y", "logs", "truth"):
        ga, gb = getattr(a, group), getattr(b, group)
        assert sorted(ga) == sorted(gb), group
        for k in ga:
            assert np.array_equal(ga[k], gb[k], equal_nan=True), (group, k)
    assert np.array_equal(a.x_final, b.x_final) and a.t_final == b.t_final
    drop = ("wall_time_s", "tick_loop")
    assert ({k: v for k, v in a.counters.items() if k not in drop}
            == {k: v for k, v in b.counters.items() if k not in drop})


@pytest.mark.parametrize("mode", ch3.CONTROLLERS)
def test_whole_runs_equal_the_python_loop_bit_for_bit(robot, mode):
    """Both faults set in, FTC detects them and identifies the leakages (the quick case's
    onsets at 1.5 and 1.8 s; thresholds low enough to detect): every sample equal."""
    t_end = 2.2 if mode == "FTC" else 0.4
    fast = _run(robot, mode, t_end)
    slow = _run(robot, mode, t_end, compiled_loop=False)
    assert fast.counters["tick_loop"] == "compiled"
    assert slow.counters["tick_loop"] == "python: compiled_loop=False"
    _same_runs(fast, slow)
    if mode == "FTC":         # the run went through the detection and identification
        assert np.isfinite(fast.logs["C_hat"][-1]).all() and (fast.logs["C_hat"][-1] > 0).any()


def test_clamped_pressures_hand_the_interval_back_to_python(robot):
    """Pressure limits inside the operating range: post_step clamps on many steps (the
    compiled run stops at each, Python applies the hook and goes on); equal to the Python
    loop, clamps counted the same."""
    kw = dict(plant_kw=dict(pressure_limits=(20e5, 90e5)), t_end=0.2)
    fast, slow = _run(robot, **kw), _run(robot, compiled_loop=False, **kw)
    assert fast.counters["tick_loop"] == "compiled"
    assert fast.counters["clamped_entries"] > 100
    _same_runs(fast, slow)


def test_saturated_valves_are_counted_the_same(robot):
    """BC2 (commands up to 12 V) on a leg whose valves take 1.5 V: they clip on many ticks."""
    from hydrobs.actuators import HydraulicActuators, ServoValve
    from hydrobs.actuators.presets import HYQ_C0, hyq_cylinder, hyq_fluid, hyq_mounting

    def run(**kw):
        weak = ServoValve(k_q=4.65e-4, k_u=3e-6, P_s=160e5, P_r=3e5, u_max=1.5)
        act = HydraulicActuators(cylinders=hyq_cylinder(), valves=weak, fluid=hyq_fluid(),
                                 mounting=hyq_mounting(), C0=HYQ_C0, n=2)
        plant = hydrobs.plants.HydraulicLeg(robot, act)
        ctrl = ch3.build_controller(robot, "BC2")
        x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
        return simulate(plant, ctrl, t_end=0.1, x0=x0, dt_plant=1e-4, dt_ctrl=1e-4, **kw)
    fast, slow = run(), run(compiled_loop=False)
    assert fast.counters["saturated_ticks"] > 100
    _same_runs(fast, slow)


class NaNAfter(ch3.SinusoidalReference):
    """The chapter's reference, NaN from ``T_NAN`` on (its own into and compiled form)."""

    T_NAN = 0.01234

    def into(self, t, out):
        ch3.sinusoid_rows.py_func(t, out, self.omega, self._kj)
        if t >= self.T_NAN:
            out[0, 1] = math.nan
        return out

    @property
    def compiled_into(self):
        return _nan_rows, (float(self.omega), self._kj, self.T_NAN)


def _nan_rows_py(t, out, omega, kj, t_nan):
    ch3.sinusoid_rows(t, out, omega, kj)
    if t >= t_nan:
        out[0, 1] = math.nan


_nan_rows = kernel(_nan_rows_py, cache=False)


def test_non_finite_command_stops_the_run_as_in_python(robot):
    errs = []
    for cl in (True, False):
        with pytest.raises(SimulationDivergedError) as ei:
            _run(robot, "BC2", 0.05, ref=NaNAfter(), compiled_loop=cl)
        errs.append(ei.value)
    fast, slow = errs
    assert fast.subsystem == slow.subsystem == "controller"
    assert fast.time == slow.time and fast.index == slow.index
    assert str(fast) == str(slow)
    assert fast.partial_result.counters["tick_loop"] == "compiled"
    _same_runs(fast.partial_result, slow.partial_result, n=round(NaNAfter.T_NAN / 1e-4 + 0.5))


def test_progress_between_blocks_and_interrupt_keeps_a_consistent_state(robot, monkeypatch):
    """The progress callable is called between blocks (every block: no rate limit here);
    Ctrl-C raised there returns the samples so far, bit for bit the uninterrupted run's."""
    monkeypatch.setattr(hydrobs.sim.loop, "PROGRESS_INTERVAL_S", 0.0)
    monkeypatch.setattr(compiled_loop, "BLOCK", 1000)          # 0.1 s blocks
    seen = []

    def progress(t, t_end):
        seen.append(t)
        if t > 0.25 and len(seen) == 3:       # once (the last call after it must not raise)
            raise KeyboardInterrupt

    full = _run(robot, "BC2", 0.6)
    res = _run(robot, "BC2", 0.6, progress=progress, on_interrupt="return")
    assert res.status == "interrupted" and res.counters["tick_loop"] == "compiled"
    assert seen == sorted(seen) and seen[-1] == res.t_final
    n = len(res.t)
    assert 0 < n < len(full.t) and res.t_final == n / 1e4
    # the samples so far and the final state are the uninterrupted run's
    assert np.array_equal(res.x, full.x[:n]) and np.array_equal(res.u, full.u[:n])
    assert np.array_equal(res.x_final, full.x[n])
    for k in res.logs:
        assert np.array_equal(res.logs[k], full.logs[k][:n])


def test_blocks_cover_long_runs_exactly(robot, monkeypatch):
    """More ticks than one block, not a multiple of it."""
    monkeypatch.setattr(compiled_loop, "BLOCK", 1000)
    assert 0.25 / 1e-4 > compiled_loop.BLOCK and (0.25 / 1e-4) % compiled_loop.BLOCK
    fast, slow = _run(robot, "BCA", 0.25), _run(robot, "BCA", 0.25, compiled_loop=False)
    _same_runs(fast, slow)


def _raising_row(t, y, out, U):
    """u = U until t = 0.01 s, then a division by zero."""
    d = 0.0 if t > 0.01 else 1.0
    for j in range(U.shape[0]):
        out[0, j] = U[j] / d


def test_an_exception_inside_a_block_stops_the_run_with_the_samples_before_it(robot,
                                                                              monkeypatch):
    """The parts are called through their signatures' addresses: an exception raised in a
    compiled part still reaches Python, named, with the ticks of the blocks before it."""
    from hydrobs.errors import SimulationError
    monkeypatch.setattr(compiled_loop, "BLOCK", 40)
    plant = ch3.build_plant(robot, ch3.QUICK_CASE)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    with pytest.raises(SimulationError, match="compiled tick loop") as ei:
        simulate(plant, RowController(_raising_row, [0.3, -0.2]), t_end=0.05, x0=x0, dt_ctrl=1e-4)
    assert isinstance(ei.value.__cause__, ZeroDivisionError)
    res = ei.value.partial_result
    assert res is not None and len(res.t) == 81       # the first tick, then two blocks of 40
    assert np.all(res.u_cmd == [0.3, -0.2])


def test_the_chapter_loop_is_cached_on_disk(robot, tmp_path):
    """The chapter's loop closes over hydrobs's own functions only, which pickle the same way
    in every process: a second process loads the tick loop from the disk cache, compiling
    neither it nor any other kernel that has a disk cache (the plant's measure, derivative
    and truth closures among them)."""
    import os
    import subprocess
    import sys
    child = (
        "import numpy as np, hydrobs\n"
        "from hydrobs.scenarios import ch3\n"
        "from hydrobs.sim import simulate, compiled_loop\n"
        "robot = hydrobs.load_robot('hyq_leg')\n"
        "plant = ch3.build_plant(robot, ch3.QUICK_CASE)\n"
        "ctrl = ch3.build_controller(robot, 'FTC', rho=np.full(2, 3000.0))\n"
        "x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])\n"
        "seen = []\n"
        "bind = compiled_loop.TickLoop._bind\n"
        "def spy(self, x, u):\n"
        "    bind(self, x, u)\n"
        "    seen.append(self)\n"
        "compiled_loop.TickLoop._bind = spy\n"
        "r = simulate(plant, ctrl, t_end=0.01, x0=x0, dt_plant=ch3.DT_PLANT, dt_ctrl=ctrl.dt)\n"
        "(loop,) = seen\n"
        "k = compiled_loop._loop_kernel(loop.laws, True)\n"
        "import gc\n"
        "from numba.core.dispatcher import Dispatcher\n"
        "from numba.core.caching import FunctionCache\n"
        "missed = sorted(d.py_func.__qualname__ for d in gc.get_objects()\n"
        "                if isinstance(d, Dispatcher) and isinstance(d._cache, FunctionCache)\n"
        "                and d.stats.cache_misses)\n"
        "print(r.counters['tick_loop'], loop.caching, len(k.stats.cache_hits),\n"
        "      len(k.stats.cache_misses), ','.join(missed) or '-')\n")
    env = dict(os.environ)
    src = str(compiled_loop.__file__).rsplit(os.sep + "hydrobs" + os.sep, 1)[0]
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    outs = [subprocess.run([sys.executable, "-c", child], env=env, capture_output=True,
                           text=True, timeout=900) for _ in range(2)]
    for p in outs:
        assert p.returncode == 0, p.stderr[-3000:]
    assert outs[1].stdout.split() == ["compiled", "disk", "1", "0", "-"], outs[1].stdout


def _hold_row(t, y, out, U):
    """u = U (1 + sin 7t)."""
    for j in range(U.shape[0]):
        out[0, j] = U[j] * (1.0 + math.sin(7.0 * t))


_ROW_KERNELS: dict = {}


class RowController(Controller):
    """A controller of the user without logs, compiled: its step is the row function
    ``row(t, y, out, U)``, which writes u into ``out[0]`` (compiled: ``kernel(row)``)."""

    dt = 1e-4

    def __init__(self, row, u) -> None:
        self.row = row
        self.u = np.array(u, dtype=float)
        if row not in _ROW_KERNELS:
            _ROW_KERNELS[row] = kernel(row, cache=False)

    def reset(self, t0, y0) -> None:
        pass

    def step(self, t, y):
        out = np.empty((1, 2))
        self.row(t, y, out, self.u)
        return out[0], {}

    def compiled_step(self, layout):
        return CompiledStep(_ROW_KERNELS[self.row], (self.u,), (1, 2), 0, ())


def test_a_controller_of_the_user_without_logs(robot):
    plant = ch3.build_plant(robot, ch3.QUICK_CASE)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    fast, slow = (simulate(plant, RowController(_hold_row, [0.3, -0.2]), t_end=0.15, x0=x0,
                           dt_ctrl=1e-4, compiled_loop=cl)
                  for cl in (True, False))
    assert fast.counters["tick_loop"] == "compiled" and fast.logs == {}
    _same_runs(fast, slow)


def test_bind_gives_the_loop_for_the_chapter_parts(robot, monkeypatch):
    bound = []

    def spy(*args):
        bound.append(compiled_loop.bind(*args))
        return bound[-1]
    monkeypatch.setattr(hydrobs.sim.loop, "bind_ticks", spy)
    _run(robot, "BC2", 0.002)
    _run(robot, "BC2", 0.002, sensors=SensorSet(seed=1))
    assert isinstance(bound[0], compiled_loop.TickLoop)
    assert bound[1] == "sensor models run in Python"


def test_is_own_method_sees_overrides_and_replacements():
    from hydrobs.contracts import is_own_method
    own = ch3.SinusoidalReference.into

    class Sub(ch3.SinusoidalReference):
        def into(self, t, out):
            return out
    r = ch3.SinusoidalReference()
    assert is_own_method(r, "into", own)
    assert not is_own_method(Sub(), "into", own)                 # a subclass's override
    object.__setattr__(r, "into", lambda t, out: out)             # replaced on the instance
    assert not is_own_method(r, "into", own)
    assert not is_own_method(r, "no_such_method", own)


def test_why_the_python_loop_runs(robot, monkeypatch):
    def why(**kw):
        return _run(robot, "BC2", 0.002, **kw).counters["tick_loop"]

    assert why() == "compiled"
    assert why(compiled_loop=False) == "python: compiled_loop=False"
    assert why(sensors=SensorSet(seed=1)) == "python: sensor models run in Python"
    assert "plant-rate" in why(record_plant_rate=True)
    assert "not RK4" in why(integrator=DormandPrince54(rtol=1e-6))
    assert "not RK4" in why(use_floats=False)
    assert "BC2" not in why(ref=NaNAfter())            # a compiled reference of its own

    class Plain(ch3.SinusoidalReference):
        def into(self, t, out):                    # an into of its own, no compiled form
            return super().into(t, out)
    assert "has no compiled_into" in why(ref=Plain())
    def replaced(self, t, out):
        ch3.sinusoid_rows.py_func(t, out, self.omega, self._kj)
        return out
    with monkeypatch.context() as m:
        m.setattr(ch3.SinusoidalReference, "into", replaced)
        assert "has no compiled_into" in why()
    with monkeypatch.context() as m:
        m.setattr(hydrobs.plants.HydraulicLeg, "measure",
                  lambda self, t, x: compiled_loop_measure(self, t, x))
        assert why() == "python: the plant has no compiled_measure"
    with monkeypatch.context() as m:
        m.setattr(ch3.BacksteppingFTC, "step", lambda self, t, y: FTC_STEP(self, t, y))
        assert "step is not BacksteppingFTC's own" in why()

    def broken(self, layout):
        raise RuntimeError("no kernel today")
    with monkeypatch.context() as m:         # a compiled_step that raises: Python runs on
        m.setattr(ch3.BacksteppingFTC, "compiled_step", broken)
        assert why() == ("python: binding the compiled loop raised RuntimeError: "
                         "no kernel today")
    assert why() == "compiled"


compiled_loop_measure = hydrobs.plants.HydraulicLeg.measure
FTC_STEP = ch3.BacksteppingFTC.step


@pytest.fixture
def cachings(monkeypatch):
    """The ``caching`` of every tick loop bound while the test runs, in order."""
    made = []
    real = compiled_loop.TickLoop._bind

    def bind(self, x, u):
        real(self, x, u)
        made.append(self.caching)
    monkeypatch.setattr(compiled_loop.TickLoop, "_bind", bind)
    return made


def test_a_loop_over_code_of_the_user_is_compiled_in_the_process(robot, cachings):
    """A part that is not hydrobs's own code (here the test's reference) keeps its loop out of
    the disk cache, whose key would not see an edit of it, and says so; the numbers are the
    Python loop's all the same."""
    fast = _run(robot, "BC2", 0.005, ref=NaNAfter())
    slow = _run(robot, "BC2", 0.005, ref=NaNAfter(), compiled_loop=False)
    assert cachings == ["process: a part's code: '_nan_rows_py' of module "
                        f"{__name__!r} is not hydrobs's own code (the cache would not see an "
                        "edit of it)"]
    assert fast.counters["tick_loop"] == "compiled"
    _same_runs(fast, slow)
    cachings.clear()
    _run(robot, "BC2", 0.005)
    assert cachings == ["disk"]


@kernel(cache=False)
def _double(v):
    return 2.0 * v


def _gain_row(t, y, out, U, g):
    """u = g(U): ``g`` a compiled function among the step's arguments."""
    for j in range(U.shape[0]):
        out[0, j] = g(U[j])


class GainController(RowController):
    """A step whose arguments hold a compiled function as a plain dispatcher."""

    def step(self, t, y):
        out = np.empty((1, 2))
        _gain_row(t, y, out, self.u, _double)
        return out[0], {}

    def compiled_step(self, layout):
        return CompiledStep(_ROW_KERNELS[self.row], (self.u, _double), (1, 2), 0, ())


def test_a_dispatcher_among_the_arguments_keeps_the_loop_in_the_process(robot, cachings,
                                                                          monkeypatch):
    """A compiled function among a part's arguments is typed as its dispatcher, which names
    one object of one process: no disk cache can key on it, so the loop is compiled in the
    process (even where its code would allow the cache: the check of the code is bypassed
    here), with the same numbers, and says why."""
    monkeypatch.setattr(compiled_loop, "why_not_cached", lambda cells: None)
    plant = ch3.build_plant(robot, ch3.QUICK_CASE)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    fast, slow = (simulate(plant, GainController(_gain_row, [0.1, -0.05]), t_end=0.02, x0=x0,
                           dt_ctrl=1e-4, compiled_loop=cl) for cl in (True, False))
    assert cachings == ["process: the controller step's arguments hold a compiled function "
                        "(typed as a dispatcher, which no disk cache can key on)"]
    assert fast.counters["tick_loop"] == "compiled"
    _same_runs(fast, slow)
    assert np.allclose(fast.u_cmd, [0.2, -0.1])


def _osc_rhs(t, x, u, w):
    """A toy plant: x = (position, velocity), unit mass on a spring of stiffness w^2."""
    return (x[1], u[0] - w * w * x[0])


def _osc_measure(t, x, y):
    y[0] = x[0]
    y[1] = x[1]


def _osc_step(t, y, out, kp, kd):
    """Logs (the error), then u: PD to the set point 1."""
    out[0, 0] = 1.0 - y[0]
    out[1, 0] = kp * (1.0 - y[0]) - kd * y[1]


def _osc_saturate(u_cmd, u, u_max):
    u[0] = min(max(u_cmd[0], -u_max), u_max)
    return int(u[0] != u_cmd[0])


def _osc_truth(t, x, u, tr):
    tr[0] = x[0] * x[0] + x[1] * x[1]


def test_make_tick_run_compiled_equals_its_python_form():
    """The loop of make_tick_run is a plain Python function over plain parts: run as Python
    and compiled (kernel), every array it writes and what it returns are the same bits,
    saturated ticks counted alike; a state leaving the box stops it at that step."""
    from hydrobs._jit import law

    def run(loop, box_hi, n=40, ratio=10):
        buf = np.zeros((4, 2))
        x = (0.0, 0.0)
        buf[0] = x
        arrays = dict(X=np.zeros((n, 2)), Y=np.zeros((n, 2)), U=np.zeros((n, 1)),
                      UC=np.zeros((n, 1)), out=np.zeros((2, 1)), LOG=np.zeros((1, n, 1)),
                      TR=np.zeros((n, 1)), cnt=np.zeros(2, dtype=np.int64))
        box = np.array([[-10.0, box_hi], [-100.0, 100.0]])
        a = arrays
        res = loop(0, n, 0, x, (0.0,), ratio, n * ratio, 1e4, 1e-4, (30.0,), buf, box, (),
                   (200.0, 5.0), (150.0,), (), a["X"], a["Y"], a["U"], a["UC"], a["out"], 1,
                   a["LOG"], a["TR"], a["cnt"])
        return res, arrays

    parts = tuple(law(f) for f in (_osc_rhs, _osc_measure, _osc_step, _osc_saturate,
                                   _osc_truth))
    py = compiled_loop.make_tick_run(*parts)
    nb = kernel(compiled_loop.make_tick_run(*parts), cache=False)
    for box_hi in (10.0, 0.1):
        (xp, ip, kp_, sp), ap = run(py, box_hi)
        (xn, i_n, kn, sn), an = run(nb, box_hi)
        assert (xp, ip, kp_, sp) == (xn, i_n, kn, sn)
        for k in ap:
            assert np.array_equal(ap[k], an[k]), k
        if box_hi == 10.0:
            assert sp == compiled_loop.DONE and ip == 40 and ap["cnt"][0] > 0
        else:                      # the position passes 0.1 on its way to 200 / 1100
            assert sp == compiled_loop.LEFT_BOX and 0 < ip < 40 and xp[0] > 0.1
