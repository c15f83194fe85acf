"""The simulation loop: tick counting, exact time, zero-order hold, RK4 order, divergence,
interruption, counters, bad rates, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ParameterError, ShapeError, SimulationDivergedError
from hydrobs.sim import Controller, Plant, SimulationInterrupted, simulate


class CountingPlant(Plant):
    """x_dot = 0 (the cheapest possible plant), counting derivative calls."""

    state_labels = ("q1",)
    input_labels = ("u1",)

    def __init__(self):
        self.calls = 0
        self._zero = np.zeros(1)

    def deriv(self, t, x, u):
        self.calls += 1
        return self._zero

    def measure(self, t, x):
        return {"q": x.copy()}


class LoggingPlant(Plant):
    """x_dot = u, logging (t, u) of every derivative call."""

    state_labels = ("q1",)
    input_labels = ("u1",)

    def __init__(self):
        self.t, self.u = [], []

    def deriv(self, t, x, u):
        self.t.append(t)
        self.u.append(float(u[0]))
        return u.copy()

    def measure(self, t, x):
        return {"q": x.copy()}

    def truth(self, t, x, u):
        return {"twice_q": 2.0 * x}


class ForcedPendulum(Plant):
    """Smooth nonlinear test system: q_dd = -sin(q) - 0.1 q_d + sin(3 t) (time enters deriv, so
    wrong stage times would spoil the order)."""

    state_labels = ("q1", "v1")
    input_labels = ("u1",)

    def deriv(self, t, x, u):
        return np.array([x[1], -math.sin(x[0]) - 0.1 * x[1] + math.sin(3.0 * t) + u[0]])

    def measure(self, t, x):
        return {"q": x[:1].copy()}


class Blowup(Plant):
    """x_dot = x^2, x(0) = 1: x = 1/(1 - t), infinite at t = 1."""

    state_labels = ("q1", "q2")
    input_labels = ("u1",)

    def deriv(self, t, x, u):
        return np.array([x[0] * x[0], 0.0])

    def measure(self, t, x):
        return {"q": x.copy()}


class Const(Controller):
    def __init__(self, value=0.0, n=1, dt=1e-3):
        self.dt = dt
        self.value = np.full(n, float(value))
        self.resets = 0

    def reset(self, t0, y0):
        self.resets += 1

    def step(self, t, y):
        return self.value, {}


class TickCounter(Controller):
    """u = number of the tick; logs the tick number and the measured q."""

    def __init__(self, dt=1e-3):
        self.dt = dt

    def reset(self, t0, y0):
        self.i = 0
        self.t0, self.y0 = t0, {k: v.copy() for k, v in y0.items()}

    def step(self, t, y):
        u = np.array([float(self.i)])
        logs = {"tick": np.array(self.i, dtype=float), "q_seen": y["q"].copy(),
                "flag": self.i % 2 == 0}
        self.i += 1
        return u, logs


def test_100_s_makes_exact_step_and_call_counts_and_ends_at_100():
    plant = CountingPlant()
    ctrl = Const()
    res = simulate(plant, ctrl, t_end=100.0, x0=[0.0])
    assert plant.calls == 4 * 1_000_000
    assert res.counters["plant_steps"] == 1_000_000
    assert res.counters["controller_calls"] == 100_000
    assert len(res) == 100_000
    assert res.t_final == 100.0
    assert res.t[0] == 0.0 and res.t[-1] == 99.999
    # t from the counter: every sample is the double nearest to i * 1e-3
    assert np.array_equal(res.t, np.arange(100_000) / 1000.0)
    assert ctrl.resets == 1
    assert res.status == "completed"


def test_input_held_between_ticks_and_stage_times():
    plant = LoggingPlant()
    res = simulate(plant, TickCounter(dt=1e-3), t_end=0.02, x0=[0.0], dt_plant=1e-4)
    t = np.array(plant.t).reshape(-1, 4)
    u = np.array(plant.u).reshape(-1, 4)
    k = np.arange(t.shape[0])
    assert t.shape[0] == 200
    # stage times t_k, t_k + h/2, t_k + h/2 from the counter, and the left limit of t_k+1
    # (the step integrates over [t_k, t_k+1))
    assert np.array_equal(t[:, 0], k / 1e4)
    assert np.array_equal(t[:, 1], (k + 0.5) / 1e4) and np.array_equal(t[:, 2], t[:, 1])
    assert np.array_equal(t[:, 3], np.nextafter((k + 1) / 1e4, -np.inf))
    # all four stages of plant step k use the input of tick k // 10 (held, including the
    # last stage at the next tick's time)
    assert np.array_equal(u, np.repeat((k // 10)[:, None], 4, axis=1).astype(float))
    # x_dot = u integrates the staircase exactly: x(t_i) = 1e-3 * sum_{j<i} j
    i = np.arange(len(res))
    assert np.allclose(res.x[:, 0], 1e-3 * i * (i - 1) / 2, rtol=0, atol=1e-15)
    assert np.array_equal(res.u[:, 0], i.astype(float))


def test_records_measurements_logs_and_truth_at_ticks():
    res = simulate(LoggingPlant(), TickCounter(), t_end=0.01, x0=[0.5])
    assert set(res.y) == {"q"} and set(res.logs) == {"tick", "q_seen", "flag"}
    assert res.logs["tick"].shape == (10,) and res.logs["q_seen"].shape == (10, 1)
    assert res.logs["flag"].dtype == bool and res.logs["flag"][0] and not res.logs["flag"][1]
    assert np.array_equal(res.logs["q_seen"], res.x)          # the controller saw x at the tick
    assert np.array_equal(res.truth["twice_q"], 2 * res.x)
    assert np.array_equal(res.y["q"], res.x)
    assert res.labels == {"x": ["q1"], "u": ["u1"]}
    assert res.params["rates"]["ratio"] == 10


def _final_error(h, ref):
    res = simulate(ForcedPendulum(), Const(dt=0.02), t_end=2.0, x0=[1.0, 0.0], dt_plant=h,
                   dt_ctrl=0.02)
    return np.linalg.norm(res.x_final - ref)


def test_rk4_fourth_order_convergence():
    ref = simulate(ForcedPendulum(), Const(dt=0.02), t_end=2.0, x0=[1.0, 0.0],
                   dt_plant=0.02 / 64, dt_ctrl=0.02).x_final
    e1 = _final_error(0.02 / 2, ref)
    e2 = _final_error(0.02 / 4, ref)
    assert 14.0 <= e1 / e2 <= 18.0, (e1, e2, e1 / e2)


def test_determinism_bit_identical():
    def run():
        return simulate(ForcedPendulum(), TickCounter(), t_end=0.5, x0=[1.0, 0.0])
    a, b = run(), run()
    for name in ("t", "x", "u", "u_cmd", "x_final"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    for k in a.logs:
        assert a.logs[k].tobytes() == b.logs[k].tobytes()


def test_divergence_raises_with_every_sample_up_to_failure():
    with pytest.raises(SimulationDivergedError) as ei:
        simulate(Blowup(), Const(), t_end=2.0, x0=[1.0, 0.0])
    err = ei.value
    assert err.subsystem == "plant" and err.index == 0
    assert 0.99 < err.time < 1.01
    assert "q1" in str(err) and "t = " in str(err)
    part = err.partial_result
    assert part.status == "diverged" and part.message == str(err)
    n = len(part)
    # every tick up to the failure, contiguous and in order
    assert np.array_equal(part.t, np.arange(n) / 1000.0)
    assert part.t[-1] <= err.time < part.t[-1] + 1e-3 + 1e-12
    assert np.all(np.isfinite(part.x)) and np.all(np.isfinite(part.x_final))
    assert part.t_final == pytest.approx(err.time - 1e-4)
    assert part.counters["controller_calls"] == n


class Checked(Plant):
    """x_dot = 1 for both states; check_state flags q2 > 0.05; post_step clamps q1 to 0.02."""

    state_labels = ("q1", "q2")
    input_labels = ("u1",)

    def deriv(self, t, x, u):
        return np.ones(2)

    def measure(self, t, x):
        return {"q": x.copy()}

    def post_step(self, x):
        if x[0] > 0.02:
            x[0] = 0.02
            return 1
        return 0

    def check_state(self, t, x):
        return (1, "q2 above 0.05") if x[1] > 0.05 else None

    def saturate(self, u):
        us = np.clip(u, -1.0, 1.0)
        return us, int(np.count_nonzero(us != u))


def test_check_state_post_step_and_saturation_are_counted():
    with pytest.raises(SimulationDivergedError) as ei:
        simulate(Checked(), Const(value=3.0), t_end=1.0, x0=[0.0, 0.0])
    err = ei.value
    assert err.subsystem == "plant" and err.index == 1 and "q2 above 0.05" in str(err)
    part = err.partial_result
    assert np.all(part.x[:, 0] <= 0.02)
    # q1 passes 0.02 at step 200 and is clamped at every step after it, until q2 > 0.05 at
    # step 501 (the failing step is not counted as done)
    assert part.counters["clamped_entries"] == 500 - 200
    assert part.counters["saturated_ticks"] == len(part)
    assert part.counters["saturated_entries"] == len(part)
    assert np.all(part.u == 1.0) and np.all(part.u_cmd == 3.0)


class NanController(Const):
    def step(self, t, y):
        return (np.array([np.nan]) if t >= 0.005 else self.value), {}


def test_non_finite_controller_output():
    with pytest.raises(SimulationDivergedError) as ei:
        simulate(CountingPlant(), NanController(), t_end=0.01, x0=[0.0])
    err = ei.value
    assert err.subsystem == "controller" and err.index == 0 and err.time == 0.005
    assert len(err.partial_result) == 5


class InterruptingController(Const):
    def step(self, t, y):
        if t >= 0.003:
            raise KeyboardInterrupt
        return self.value, {}


def test_keyboard_interrupt_raises_with_partial_or_returns():
    with pytest.raises(SimulationInterrupted) as ei:
        simulate(CountingPlant(), InterruptingController(), t_end=0.01, x0=[0.0])
    part = ei.value.partial_result
    assert isinstance(ei.value, KeyboardInterrupt)
    assert part.status == "interrupted" and len(part) == 3 and part.t_final == 0.003
    res = simulate(CountingPlant(), InterruptingController(), t_end=0.01, x0=[0.0],
                   on_interrupt="return")
    assert res.status == "interrupted" and len(res) == 3


@pytest.mark.parametrize("kw", [
    dict(dt_plant=1e-4, dt_ctrl=1.5e-4),          # ratio 1.5
    dict(dt_plant=1e-4, dt_ctrl=5e-5),            # controller faster than plant
    dict(dt_plant=0.0), dict(dt_plant=-1e-4), dict(dt_plant=float("nan")),
    dict(dt_plant=float("inf")), dict(dt_ctrl=0.0), dict(t_end=0.0), dict(t_end=-1.0),
    dict(t_end=float("nan")), dict(t_end=float("inf")), dict(t_end=0.00015),
])
def test_bad_rates_raise_parameter_error(kw):
    args = dict(t_end=0.01, dt_plant=1e-4, dt_ctrl=1e-3)
    args.update(kw)
    ctrl = Const(dt=args["dt_ctrl"] if math.isfinite(args["dt_ctrl"]) else 1e-3)
    plant = CountingPlant()
    with pytest.raises(ParameterError):
        simulate(plant, ctrl, x0=[0.0], **args)
    assert plant.calls == 0


def test_controller_period_must_match_and_x0_shape():
    with pytest.raises(ParameterError, match="controller.dt"):
        simulate(CountingPlant(), Const(dt=2e-3), t_end=0.01, x0=[0.0])
    with pytest.raises(ShapeError):
        simulate(CountingPlant(), Const(), t_end=0.01, x0=[0.0, 1.0])


def test_wrong_input_shape_from_controller():
    with pytest.raises(ShapeError, match="shape"):
        simulate(CountingPlant(), Const(n=2), t_end=0.01, x0=[0.0])


def test_held_input_is_read_only_for_the_plant():
    class Mutating(CountingPlant):
        def deriv(self, t, x, u):
            u[0] = 5.0
            return self._zero
    with pytest.raises(ValueError, match="read-only"):
        simulate(Mutating(), Const(), t_end=0.01, x0=[0.0])


def test_progress_lines_and_plant_rate_record(capsys):
    res = simulate(ForcedPendulum(), Const(), t_end=0.2, x0=[1.0, 0.0], progress=True,
                   name="pend", record_plant_rate=True)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("pend:")]
    assert 15 <= len(lines) <= 22 and "100.0 %" in lines[-1]
    assert res.x_plant.shape == (2001, 2) and res.t_plant[-1] == 0.2
    assert np.array_equal(res.x_plant[::10][:-1], res.x)
    assert np.array_equal(res.x_plant[-1], res.x_final)


def test_non_multiple_horizon_of_controller_period():
    # 2.5 controller periods: ticks at 0, 1, 2 ms; the last half period runs with the held input
    plant = CountingPlant()
    res = simulate(plant, Const(), t_end=0.0025, x0=[0.0])
    assert len(res) == 3 and res.t_final == 0.0025 and plant.calls == 4 * 25


class FloatPendulum(ForcedPendulum):
    """ForcedPendulum with the float path, clamping v1 to |v1| <= 0.9 in post_step (works on
    arrays and lists alike)."""

    state_labels = ("q1", "v1", "z1")

    def deriv_floats(self, t, x, u):
        q, v, z = x
        return (v, -math.sin(q) - 0.1 * v + math.sin(3.0 * t) + u[0], q * q)

    def deriv(self, t, x, u):
        return np.array(self.deriv_floats(t, x.tolist(), tuple(u.tolist())))

    def post_step(self, x):
        if abs(x[1]) > 0.9:
            x[1] = math.copysign(0.9, x[1])
            return 1
        return 0

    def check_state(self, t, x):
        return (2, "z1 above 3") if x[2] > 3.0 else None


def test_float_path_is_bit_identical_to_array_path():
    runs = [simulate(FloatPendulum(), TickCounter(), t_end=1.0, x0=[1.0, 0.0, 0.0],
                     use_floats=f, record_plant_rate=True) for f in (True, False)]
    a, b = runs
    assert a.counters["clamped_entries"] == b.counters["clamped_entries"] > 0
    for name in ("x", "u", "x_final", "x_plant"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    # divergence (check_state on a list) is reported identically on both paths
    errs = []
    for f in (True, False):
        with pytest.raises(SimulationDivergedError) as ei:
            simulate(FloatPendulum(), Const(value=5.0), t_end=10.0, x0=[1.0, 0.0, 0.0],
                     use_floats=f)
        errs.append(ei.value)
    assert errs[0].time == errs[1].time and errs[0].index == errs[1].index == 2
    assert errs[0].partial_result.x_final.tobytes() == errs[1].partial_result.x_final.tobytes()


def test_float_path_interrupt_keeps_consistent_final_state():
    class Stop(FloatPendulum):
        def deriv_floats(self, t, x, u):
            if t >= 0.01045:             # the middle stages of step 104 -> 105
                raise KeyboardInterrupt
            return super().deriv_floats(t, x, u)
    res = simulate(Stop(), Const(), t_end=1.0, x0=[1.0, 0.0, 0.0], on_interrupt="return",
                   record_plant_rate=True)
    assert res.status == "interrupted" and res.t_final == 0.0104  # step 104 -> 105 was cut
    assert np.array_equal(res.x_final, res.x_plant[-1]) and res.x_plant.shape[0] == 105


def test_float_path_wrong_length_is_a_shape_error():
    class Short(FloatPendulum):
        def deriv_floats(self, t, x, u):
            return (0.0, 0.0)
    with pytest.raises(ShapeError, match="deriv_floats returned 2"):
        simulate(Short(), Const(), t_end=0.01, x0=[0.0, 0.0, 0.0])


def test_progress_callable_is_rate_limited_and_called_at_the_end(monkeypatch):
    """A callable progress gets (t_sim, t_end), at most every 0.2 s of wall time (a fake clock
    that each controller tick advances by 1 ms: 2 s of "wall time" in all) and once at the
    end; it never changes the run."""
    import hydrobs.sim.loop as loop_mod

    class FakeTime:
        now = 0.0

        @classmethod
        def perf_counter(cls):
            return cls.now

    class Slow(Const):
        def step(self, t, y):
            FakeTime.now += 1e-3
            return super().step(t, y)

    calls = []
    monkeypatch.setattr(loop_mod, "time", FakeTime)
    res = simulate(ForcedPendulum(), Slow(), t_end=2.0, x0=[1.0, 0.0],
                   progress=lambda t, t_end: calls.append((FakeTime.now, t, t_end)))
    monkeypatch.undo()
    assert calls[-1][1:] == (2.0, 2.0)
    walls = [c[0] for c in calls[:-1]]
    assert 5 <= len(walls) <= 10 and all(b - a >= 0.2 for a, b in zip(walls, walls[1:]))
    assert all(0.0 < c[1] < 2.0 for c in calls[:-1])
    assert [c[1] for c in calls] == sorted(c[1] for c in calls)
    ref = simulate(ForcedPendulum(), Const(), t_end=2.0, x0=[1.0, 0.0])
    assert res.x.tobytes() == ref.x.tobytes()
    # a stopped run reports its last time once
    calls.clear()
    with pytest.raises(SimulationDivergedError):
        simulate(Blowup(), Const(), t_end=2.0, x0=[1.0, 0.0],
                 progress=lambda t, t_end: calls.append((t, t_end)))
    assert calls and 0.99 < calls[-1][0] < 1.01 and calls[-1][1] == 2.0


class _StepInTime(Plant):
    """x' = 1 for t >= T (a disturbance step at a plant-step boundary), else 0."""

    state_labels = ("x",)
    input_labels = ("u",)

    def __init__(self, T):
        self.T = T

    def deriv(self, t, x, u):
        return np.array([1.0 if t >= self.T else 0.0])

    def measure(self, t, x):
        return {"q": np.array(x)}


@pytest.mark.parametrize("method", ["RK4", "DormandPrince54"])
def test_a_step_at_a_step_boundary_is_integrated_exactly(method):
    """A signal switching at a step boundary acts from the step that starts there: x(t) =
    max(0, t - T) exactly (to rounding), with no O(h) error from the step before (whose last
    stage used to see the switched value)."""
    from hydrobs.sim import integrators
    T, ticks = 0.012, 1e-3                  # on a tick (and on the plant-step grid)
    integ = integrators.RK4() if method == "RK4" else integrators.DormandPrince54(rtol=1e-9)
    res = simulate(_StepInTime(T), TickCounter(dt=ticks), t_end=0.02, x0=[0.0],
                   dt_plant=1e-4, integrator=integ)
    exact = np.maximum(0.0, res.t - T)
    assert np.max(np.abs(res.x[:, 0] - exact)) < 1e-15
