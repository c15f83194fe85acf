"""ProjectedRK4 (hydrobs.sim.integrators): RK4 on the projected ODE of a plant's clamp box.

Against exact solutions of clamped toy plants (a crossing inside a step, a hold, a release, both
bounds), against RK4 where no bound is met (the same bits), on the chapter-3 leg (compiled run
and Python steps the same, crossings located, nothing left to clip), and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ParameterError, ShapeError
from hydrobs.sim import Controller, Plant, ProjectedRK4, RK4, simulate

from toy_loop import Zero


class Clamped(Plant):
    """a_dot = r(t), b_dot = a, with ``a`` clipped to [lo, hi] by ``post_step`` (declared as
    its projection bounds); ``r`` = 1 (``rate="one"``) or cos t (``rate="cos"``)."""

    state_labels = ("a", "b")
    input_labels = ("u",)

    def __init__(self, lo: float, hi: float, rate: str = "cos", floats: bool = True) -> None:
        self.lo, self.hi, self.rate = lo, hi, rate
        if not floats:
            self.deriv_floats = None

    def _r(self, t):
        return 1.0 if self.rate == "one" else math.cos(t)

    def deriv_floats(self, t, x, u):
        return (self._r(t), x[0])

    def deriv(self, t, x, u):
        return np.array([self._r(t), x[0]])

    def measure(self, t, x):
        return {"a": x[:1].copy()}

    def post_step(self, x):
        a = x[0]
        if a > self.hi or a < self.lo:
            x[0] = min(max(a, self.lo), self.hi)
            return 1
        return 0

    def projection_bounds(self):
        return [self.lo, -math.inf], [self.hi, math.inf]


class Unbounded(Clamped):
    """The same plant, its clamp not declared as bounds."""

    def projection_bounds(self):
        return None


def _run(plant, integ, dt, t_end, dt_ctrl=None, **kw):
    dt_ctrl = dt_ctrl or dt
    return simulate(plant, Zero(dt_ctrl), t_end=t_end, x0=[0.0, 0.0], dt_plant=dt,
                    dt_ctrl=dt_ctrl, integrator=integ, **kw)


def _states(res):
    return np.vstack([res.x, res.x_final[None, :]])


def exact_cos(t, lo=-0.25, hi=0.5):
    """(a, b) of :class:`Clamped` (rate cos t, a(0) = b(0) = 0) for ``lo = -0.25``,
    ``hi = 0.5``: a = sin t up to pi/6, held on hi while cos t > 0 (to pi/2), a = sin t - 1/2
    down to lo (at pi - asin(1/4)), held there while cos t < 0 (to 3 pi/2), then
    a = sin t + 3/4."""
    assert (lo, hi) == (-0.25, 0.5)
    t1, t2 = math.pi / 6, math.pi / 2
    t3, t4 = math.pi - math.asin(0.25), 1.5 * math.pi
    b1 = 1.0 - math.cos(t1)
    b2 = b1 + 0.5 * (t2 - t1)
    b3 = b2 + (math.cos(t2) - math.cos(t3)) - 0.5 * (t3 - t2)
    b4 = b3 - 0.25 * (t4 - t3)
    t = np.asarray(t, dtype=float)
    a = np.select([t <= t1, t <= t2, t <= t3, t <= t4],
                  [np.sin(t), 0.5, np.sin(t) - 0.5, -0.25], np.sin(t) + 0.75)
    b = np.select([t <= t1, t <= t2, t <= t3, t <= t4],
                  [1.0 - np.cos(t), b1 + 0.5 * (t - t1),
                   b2 + (math.cos(t2) - np.cos(t)) - 0.5 * (t - t2), b3 - 0.25 * (t - t3)],
                  b4 + (math.cos(t4) - np.cos(t)) + 0.75 * (t - t4))
    return np.stack([a, b], axis=1)


def _err_cos(res):
    X = _states(res)
    t = np.append(res.t, res.t_final)
    return np.max(np.abs(X - exact_cos(t)), axis=0)


@pytest.mark.parametrize("floats", [True, False])
def test_a_crossing_inside_a_step_is_exact_for_a_polynomial_solution(floats):
    """a_dot = 1 up to hi = 1, b_dot = a: the crossing at t = 1 lies inside the step
    [0.9, 1.2]. RK4 integrates the pieces (a = t, b = t^2/2; a = 1, b = t - 1/2) exactly, so
    ProjectedRK4 is exact up to the location tolerance; RK4 with the clamp after the step
    carries a to 1.2 inside that step and b takes the overshoot for good."""
    t_end, dt = 3.0, 0.3
    res = _run(Clamped(-1.0, 1.0, "one", floats), ProjectedRK4(), dt, t_end)
    t = np.append(res.t, res.t_final)
    exact = np.stack([np.minimum(t, 1.0), np.where(t <= 1.0, t * t / 2, t - 0.5)], axis=1)
    err = np.max(np.abs(_states(res) - exact), axis=0)
    assert err[0] <= 1e-9 and err[1] <= 1e-9, err
    c = res.counters
    assert c["integrator_located_crossings"] == 1
    assert c["clamped_entries"] == 0 and c["integrator_clipped"] == 0
    assert c["integrator_deriv_calls"] == 4 * c["integrator_steps"] + \
        c["integrator_extra_deriv_calls"] > 4 * c["integrator_steps"]
    clipped = _run(Clamped(-1.0, 1.0, "one", floats), RK4(), dt, t_end)
    err_rk4 = np.max(np.abs(_states(clipped) - exact), axis=0)
    assert err_rk4[1] > 1e-2 and clipped.counters["clamped_entries"] > 0


@pytest.mark.parametrize("floats", [True, False])
def test_hold_release_and_both_bounds_against_the_exact_solution(floats):
    """a_dot = cos t in [-0.25, 0.5]: reaches the upper bound (located), is held, leaves it
    at pi/2, reaches the lower bound, is held, leaves at 3 pi/2. The release is found at the
    first step start after it, ``delta`` later, which leaves a behind the exact solution by
    exactly 1 - cos(delta) (RK4's own error is far below); b integrates that offset until a
    reaches the lower bound. RK4 with the clamp after each step errs at first order on b."""
    t1, t3 = math.pi / 2, math.pi - math.asin(0.25)
    prev = None
    for dt in (0.02, 0.01, 0.005):
        res = _run(Clamped(-0.25, 0.5, "cos", floats), ProjectedRK4(), dt, 5.0, dt_ctrl=0.1)
        c = res.counters
        assert c["integrator_located_crossings"] == 2
        assert c["clamped_entries"] == 0 and c["integrator_clipped"] == 0
        g1 = math.ceil(t1 / dt - 1e-9) * dt               # the releases' step starts
        g2 = math.ceil(3 * t1 / dt - 1e-9) * dt
        lag = max(1 - math.cos(g1 - t1), 1 - math.cos(g2 - 3 * t1))
        err = _err_cos(res)
        assert abs(err[0] - lag) <= 1e-9, (dt, err, lag)
        drift = (1 - math.cos(g1 - t1)) * (t3 - g1)
        assert 0.98 * drift <= err[1] <= 1.02 * drift, (dt, err, drift)
        clipped = _err_cos(_run(Clamped(-0.25, 0.5, "cos", floats), RK4(), dt, 5.0,
                                dt_ctrl=0.1))
        assert clipped[1] > 30 * err[1], (clipped, err)
        if prev is not None:
            assert 1.8 <= prev / clipped[1] <= 2.2          # first order
        prev = clipped[1]


@pytest.mark.parametrize("floats", [True, False])
def test_same_bits_as_rk4_while_no_bound_is_met(floats):
    plant = Clamped(-10.0, 10.0, "cos", floats)
    a = _run(plant, ProjectedRK4(), 1e-2, 2.0, dt_ctrl=0.1)
    b = _run(plant, RK4(), 1e-2, 2.0, dt_ctrl=0.1)
    assert np.array_equal(_states(a), _states(b))
    assert a.counters["integrator_located_crossings"] == 0
    assert a.counters["integrator_deriv_calls"] == b.counters["integrator_deriv_calls"]


def test_never_steps_across_a_tick_and_records_the_plant_rate():
    """The plant-rate record lands on every plant step; the state at each tick is the
    recorded one at that step (the step is cut at a crossing, never moved off the clock)."""
    res = _run(Clamped(-0.25, 0.5, "cos"), ProjectedRK4(), 0.01, 2.0, dt_ctrl=0.1,
               record_plant_rate=True)
    xp = res.x_plant
    assert xp.shape[0] == 201
    assert np.array_equal(xp[::10][:len(res.x)], res.x)
    assert np.all(xp[:, 0] <= 0.5) and np.all(xp[:, 0] >= -0.25)


def test_settings_and_description():
    integ = ProjectedRK4(xtol=1e-10)
    res = _run(Clamped(-0.25, 0.5, "cos"), integ, 0.01, 0.5, dt_ctrl=0.1)
    assert res.counters["integrator"] == "ProjectedRK4"
    assert res.counters["integrator_settings"] == {"dt": 0.01, "xtol": 1e-10}
    assert res.params["rates"]["integrator"]["name"] == "ProjectedRK4"
    assert "projected" in res.params["rates"]["integrator"]["method"]


@pytest.mark.parametrize("kw, match", [({"xtol": 0.0}, "positive"),
                                       ({"xtol": 0.5}, "below 1e-2"),
                                       ({"xtol": "1e-9"}, "number"),
                                       ({"dt": -1e-4}, "positive")])
def test_bad_settings(kw, match):
    with pytest.raises(ParameterError, match=match):
        ProjectedRK4(**kw)


def test_step_must_be_the_plant_clock():
    with pytest.raises(ParameterError, match="dt_plant"):
        _run(Clamped(-0.25, 0.5), ProjectedRK4(dt=1e-3), 1e-2, 0.1)


def test_a_plant_without_bounds_is_refused_before_running():
    plant = Unbounded(-0.25, 0.5)
    plant.deriv_floats = None
    calls = []
    plant.deriv = lambda t, x, u: calls.append(t) or np.array([1.0, x[0]])
    with pytest.raises(ParameterError, match=r"projection_bounds.*use RK4"):
        _run(plant, ProjectedRK4(), 1e-2, 0.1)
    assert calls == []


class BadBounds(Clamped):
    def __init__(self, bounds):
        super().__init__(-1.0, 1.0)
        self.bounds = bounds

    def projection_bounds(self):
        return self.bounds


@pytest.mark.parametrize("bounds, match", [
    (([0.0], [1.0]), r"shapes \(1,\)"),
    (([1.0, 0.0], [0.0, 1.0]), r"entry 0 \(a\) has bounds \[1.0, 0.0\]"),
    (([math.nan, 0.0], [1.0, 1.0]), "entry 0"),
    ((["x", 0.0], [1.0, 1.0]), "two sequences of 2 numbers"),
    (5.0, "two sequences")])
def test_bad_bounds_are_named(bounds, match):
    with pytest.raises(ShapeError, match=match):
        _run(BadBounds(bounds), ProjectedRK4(), 1e-2, 0.1)


# ------------------------------------------------------------------ the chapter-3 leg
@pytest.fixture(scope="module")
def leg():
    import hydrobs
    from hydrobs.scenarios import ch3
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    return robot, plant, x0


class StiffPD(Controller):
    """u = 400 (q_d - q): saturates the valves and drives the chamber pressures onto their
    clamps (the stress case of bench/bench_leg.py)."""

    dt = 1e-3

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        q_d = np.array([-0.2 + 0.3 * math.sin(math.pi * t),
                        1.4 + 0.3 * math.sin(math.pi * t + 1)])
        return 400.0 * (q_d - y["q"]), {}


def test_leg_stress_case_located_compiled_and_python_alike(leg):
    """On the saturating stress case the crossings are located (none left for the clamp),
    the pressures stay in [P_r, P_s], and the compiled run of steps and the Python steps
    (plant-rate recording) give the same bits."""
    _, plant, x0 = leg
    kw = dict(t_end=0.05, x0=x0, dt_plant=1e-4, dt_ctrl=1e-3, integrator=ProjectedRK4())
    a = simulate(plant, StiffPD(), **kw)
    b = simulate(plant, StiffPD(), record_plant_rate=True, **kw)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.x_final, b.x_final)
    assert a.counters["integrator_located_crossings"] > 0
    assert a.counters["clamped_entries"] == 0
    for key in ("integrator_located_crossings", "integrator_deriv_calls", "integrator_clipped"):
        assert a.counters[key] == b.counters[key]
    lo, hi = plant.projection_bounds()
    X = _states(a)
    assert np.all(X[:, 4:] >= lo[4:]) and np.all(X[:, 4:] <= hi[4:])
    rk4 = simulate(plant, StiffPD(), **{**kw, "integrator": RK4()})
    assert rk4.counters["clamped_entries"] > 0          # the case does meet the clamps


def test_leg_table_case_same_bits_as_rk4(leg):
    """The chapter-3 table case under the BC2 controller meets no clamp: ProjectedRK4 is RK4
    bit for bit there (compiled run of steps)."""
    robot, plant, x0 = leg
    from hydrobs.scenarios import ch3
    runs = [simulate(plant, ch3.build_controller(robot, "BC2", dt=1e-3), t_end=0.05, x0=x0,
                     dt_plant=1e-4, dt_ctrl=1e-3, integrator=integ)
            for integ in (ProjectedRK4(), RK4())]
    assert runs[0].counters["integrator_located_crossings"] == 0
    assert np.array_equal(runs[0].x, runs[1].x)
    assert np.array_equal(runs[0].x_final, runs[1].x_final)


def test_leg_without_clamps_declares_no_bounds(leg):
    robot, _, _ = leg
    from hydrobs.plants.hydraulic_leg import HydraulicLeg
    plant = HydraulicLeg(robot, clamp_pressures=False)
    assert plant.projection_bounds() is None
