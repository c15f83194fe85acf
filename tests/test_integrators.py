"""The integrators of hydrobs.sim.integrators under simulate(): RK4 bit for bit against the
formulas written by hand and its order of convergence; Dormand-Prince 5(4) error against its
tolerance, its step statistics, no stage outside the hold interval, held input, determinism,
both paths, non-smooth plants (clamps, saturation, a stiff wall), divergence, bad settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ParameterError, SimulationDivergedError
from hydrobs.sim import Controller, DormandPrince54, Plant, RK4, SimulationInterrupted, simulate

from toy_loop import Zero


class Oscillator(Plant):
    """q_dd = -w^2 q: x = (cos w t, -w sin w t) from (1, 0); float and array path."""

    state_labels = ("q", "v")
    input_labels = ("u",)

    def __init__(self, w: float = 5.0) -> None:
        self.w2 = w * w

    def deriv_floats(self, t, x, u):
        return (x[1], -self.w2 * x[0] + u[0])

    def deriv(self, t, x, u):
        return np.array(self.deriv_floats(t, x.tolist(), tuple(u.tolist())))

    def measure(self, t, x):
        return {"q": x[:1].copy()}


class ForcedPendulum(Plant):
    """q_dd = -sin q - 0.1 q_d + sin 3t + u (time enters deriv)."""

    state_labels = ("q", "v")
    input_labels = ("u",)

    def deriv(self, t, x, u):
        return np.array([x[1], -math.sin(x[0]) - 0.1 * x[1] + math.sin(3.0 * t) + u[0]])

    def measure(self, t, x):
        return {"q": x[:1].copy()}


class Ramp(Controller):
    """u = 0.3 sin(tick number): a new held value at every tick."""

    def __init__(self, dt):
        self.dt = dt

    def reset(self, t0, y0):
        self.i = 0

    def step(self, t, y):
        u = np.array([0.3 * math.sin(self.i)])
        self.i += 1
        return u, {"i": np.array(float(self.i - 1))}


# ------------------------------------------------------------------------------- RK4
def _hand_rk4(plant, ctrl, x0, t_end, dt_plant, dt_ctrl):
    """The RK4 of the module docstring written out with numpy, state after every step."""
    rate = round(1.0 / dt_plant)
    r = round(dt_ctrl / dt_plant)
    n = round(t_end / dt_plant)
    h = dt_plant
    h2, h3, h6 = 0.5 * h, h / 3.0, h / 6.0
    x = np.array(x0, dtype=float)
    out = [x]
    ctrl.reset(0.0, plant.measure(0.0, x))
    u = None
    for k in range(n):
        if k % r == 0:
            u, _ = ctrl.step(k / rate, plant.measure(k / rate, x))
            u = np.array(u, dtype=float)
        f = plant.deriv
        k1 = f(k / rate, x, u)
        k2 = f((k + 0.5) / rate, x + h2 * k1, u)
        k3 = f((k + 0.5) / rate, x + h2 * k2, u)
        k4 = f((k + 1) / rate, x + h * k3, u)
        x = x + h6 * (k1 + k4) + h3 * (k2 + k3)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("make, use_floats", [(ForcedPendulum, False),
                                              (lambda: Oscillator(3.0), True),
                                              (lambda: Oscillator(3.0), False)])
def test_rk4_is_bit_identical_to_the_formulas_by_hand(make, use_floats):
    """Float path (deriv_floats on tuples) and array path against numpy formulas, bit for bit
    at every plant step, with a new held input at every tick."""
    ref = _hand_rk4(make(), Ramp(1e-3), [1.0, 0.0], 0.05, 1e-4, 1e-3)
    res = simulate(make(), Ramp(1e-3), t_end=0.05, x0=[1.0, 0.0], record_plant_rate=True,
                   integrator=RK4(1e-4), use_floats=use_floats)
    assert res.x_plant.tobytes() == ref.tobytes()
    assert res.x_final.tobytes() == ref[-1].tobytes()
    assert res.counters["integrator"] == "RK4"
    assert res.counters["integrator_steps"] == res.counters["plant_steps"] == 500
    assert res.counters["integrator_deriv_calls"] == 2000
    assert res.counters["integrator_rejected_steps"] == 0
    assert res.params["rates"]["integrator"]["name"] == "RK4"
    assert res.params["rates"]["integrator"]["dt"] == 1e-4


@pytest.mark.parametrize("use_floats", [True, False])
def test_rk4_fourth_order_on_the_oscillator(use_floats):
    """Global error at t = 2 s against cos(w t): ratio 2^4 = 16 per halving of h."""
    w = 5.0
    exact = np.array([math.cos(2 * w), -w * math.sin(2 * w)])
    errs = []
    for h in (0.02, 0.01, 0.005):
        res = simulate(Oscillator(w), Zero(0.04), t_end=2.0, x0=[1.0, 0.0], dt_plant=h,
                       dt_ctrl=0.04, use_floats=use_floats)
        errs.append(np.abs(res.x_final - exact).max())
    for a, b in zip(errs, errs[1:]):
        assert 14.0 <= a / b <= 18.0, errs


def test_rk4_step_must_be_dt_plant():
    with pytest.raises(ParameterError, match="dt_plant"):
        simulate(Oscillator(), Zero(1e-3), t_end=0.01, x0=[1.0, 0.0], integrator=RK4(1e-5))
    with pytest.raises(ParameterError):
        RK4(-1.0)
    with pytest.raises(ParameterError, match="integrator"):
        simulate(Oscillator(), Zero(1e-3), t_end=0.01, x0=[1.0, 0.0], integrator="rk4")


# ------------------------------------------------------------------ Dormand-Prince 5(4)
def test_dp54_error_follows_the_tolerance():
    """Long hold intervals (0.5 s, w = 5 rad/s over 10 s), so the tolerance, not the ticks, sets
    the steps: against the exact solution, each decade of tolerance gives between 5x and 30x
    less error, and the error stays within [0.05, 20] x rtol (measured: 0.6-1.6 x, 12-15x per
    decade)."""
    w = 5.0
    exact = np.array([math.cos(10 * w), -w * math.sin(10 * w)])
    errs, steps = [], []
    for tol in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        res = simulate(Oscillator(w), Zero(0.5), t_end=10.0, x0=[1.0, 0.0], dt_plant=1e-3,
                       dt_ctrl=0.5, integrator=DormandPrince54(rtol=tol, atol=tol))
        e = np.abs(res.x_final - exact).max() / w
        errs.append(e)
        steps.append(res.counters["integrator_steps"])
        assert 0.05 * tol <= e <= 20.0 * tol, (tol, e)
    for a, b in zip(errs, errs[1:]):
        assert 5.0 <= a / b <= 30.0, errs
    assert steps == sorted(steps) and steps[-1] > 3 * steps[0]


def test_dp54_statistics_count_every_derivative_call():
    """Per tick: one first stage (the input changed), six per tried step (first same as last
    within the tick), plus the one of the starting-step estimate; a too large first step is
    rejected and counted."""
    for h0, rejected in ((None, False), (0.4, True)):
        res = simulate(Oscillator(5.0), Zero(0.5), t_end=5.0, x0=[1.0, 0.0], dt_plant=1e-3,
                       dt_ctrl=0.5, integrator=DormandPrince54(1e-8, 1e-8, h0=h0))
        c = res.counters
        tried = c["integrator_steps"] + c["integrator_rejected_steps"]
        assert c["integrator_deriv_calls"] == len(res) + 6 * tried + (1 if h0 is None else 0)
        assert (c["integrator_rejected_steps"] > 0) == rejected
        assert c["plant_steps"] == c["integrator_steps"]
        assert c["integrator"] == "DormandPrince54"
        assert c["integrator_settings"]["rtol"] == 1e-8
        assert 0 < c["integrator_h_min_s"] <= c["integrator_h_max_s"] <= 0.5
        assert res.params["rates"]["integrator"]["name"] == "DormandPrince54"


class TimeLog(Plant):
    """x_dot = (u, x_1): logs (t, u) of every derivative call; u is the tick number."""

    state_labels = ("a", "b")
    input_labels = ("u",)

    def __init__(self, floats: bool) -> None:
        self.calls = []
        if not floats:
            self.deriv_floats = None

    def deriv_floats(self, t, x, u):
        self.calls.append((t, u[0]))
        return (u[0], x[0])

    def deriv(self, t, x, u):
        self.calls.append((t, float(u[0])))
        return np.array([u[0], x[0]])

    def measure(self, t, x):
        return {"a": x[:1].copy()}


class TickNumber(Controller):
    def __init__(self, dt):
        self.dt = dt

    def reset(self, t0, y0):
        self.i = 0

    def step(self, t, y):
        self.i += 1
        return np.array([float(self.i - 1)]), {}


@pytest.mark.parametrize("floats", [True, False])
@pytest.mark.parametrize("integ", [None, DormandPrince54(1e-9, 1e-12)])
def test_no_stage_outside_its_hold_interval_and_input_held(floats, integ):
    """Every derivative call of hold interval i (input u = i) has t in [t_i, t_{i+1}]; the
    intervals follow each other; the state at each tick is exact (x_dot = u integrates the
    staircase: a(t_i) = 1e-3 * sum_{j<i} j, b by the quadratic)."""
    plant = TimeLog(floats)
    res = simulate(plant, TickNumber(1e-3), t_end=0.05, x0=[0.0, 0.0], dt_plant=1e-4,
                   dt_ctrl=1e-3, integrator=integ)
    t = np.array([c[0] for c in plant.calls])
    u = np.array([c[1] for c in plant.calls])
    i = u.astype(int)
    assert np.array_equal(u, i)                       # the held value, never a mixture
    assert np.all(np.diff(i) >= 0) and set(i) == set(range(50))
    lo, hi = i / 1000.0, (i + 1) / 1000.0
    assert np.all(t >= lo) and np.all(t <= hi)
    n = np.arange(len(res))
    assert np.allclose(res.x[:, 0], 1e-3 * n * (n - 1) / 2, rtol=0, atol=1e-14)
    assert res.t_final == 0.05


def test_dp54_deterministic_and_same_on_both_paths():
    runs = [simulate(Oscillator(7.0), Ramp(0.01), t_end=1.0, x0=[1.0, 0.0], dt_ctrl=0.01,
                     integrator=DormandPrince54(1e-7, 1e-9), use_floats=f)
            for f in (True, True, False)]
    a = runs[0]
    for b in runs[1:]:
        for name in ("x", "u", "x_final"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
        for k in ("integrator_steps", "integrator_rejected_steps", "integrator_deriv_calls"):
            assert a.counters[k] == b.counters[k]


class Wall(Plant):
    """A mass on a spring pushed by a saturated force into a stiff wall at q = 0.01 (penalty
    contact: the right-hand side has a kink at the wall)."""

    state_labels = ("q", "v")
    input_labels = ("F",)
    k_wall = 1e5

    def deriv_floats(self, t, x, u):
        q, v = x
        pen = q - 0.01
        f_wall = -self.k_wall * pen - 50.0 * v if pen > 0.0 else 0.0
        return (v, -100.0 * q - 2.0 * v + u[0] + f_wall)

    def deriv(self, t, x, u):
        return np.array(self.deriv_floats(t, x.tolist(), tuple(u.tolist())))

    def measure(self, t, x):
        return {"q": x[:1].copy()}

    def saturate(self, u):
        us = np.clip(u, -3.0, 3.0)
        return us, int(np.count_nonzero(us != u))


class ClampedWall(Wall):
    """:class:`Wall` with the velocity clamped to <= 0.15 m/s after each step (post_step)."""

    def post_step(self, x):
        if x[1] > 0.15:
            x[1] = 0.15
            return 1
        return 0


class Push(Controller):
    dt = 1e-3

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return np.array([5.0 if t < 0.3 else -5.0]), {}


_WALL = dict(t_end=0.6, x0=[0.0, 0.0], dt_ctrl=1e-3)


@pytest.fixture(scope="module")
def wall_reference():
    """RK4 at 1e-6 s, with and without the clamp."""
    return {cls: simulate(cls(), Push(), dt_plant=1e-6, **_WALL) for cls in (Wall, ClampedWall)}


@pytest.mark.parametrize("use_floats", [True, False])
def test_wall_contact_and_saturation(use_floats, wall_reference):
    """Across the kink at the wall the error control keeps DP54 (rtol 1e-8) within 1e-6 m of
    the fine reference at every tick (measured 9e-8 m), where RK4 at 1e-4 s, stepping across
    the kink, is off by more (measured 9e-5 m); the kink costs rejected steps."""
    ref = wall_reference[Wall]
    rk = simulate(Wall(), Push(), dt_plant=1e-4, use_floats=use_floats, **_WALL)
    dp = simulate(Wall(), Push(), dt_plant=1e-4, integrator=DormandPrince54(1e-8, 1e-10),
                  use_floats=use_floats, **_WALL)
    for res in (rk, dp):
        assert res.counters["saturated_ticks"] == len(res)
        assert res.x[:, 0].max() > 0.0105                 # it pressed into the wall
    e_dp = np.abs(dp.x[:, 0] - ref.x[:, 0]).max()
    e_rk = np.abs(rk.x[:, 0] - ref.x[:, 0]).max()
    assert e_dp < 1e-6 and e_dp < e_rk
    assert dp.counters["integrator_rejected_steps"] > 0


@pytest.mark.parametrize("integ", [None, DormandPrince54(1e-8, 1e-10)])
def test_post_step_clamp_under_both_integrators(integ, wall_reference):
    """The clamp runs after every accepted step: no recorded velocity above it, clamps
    counted, the same on both paths; the trajectory stays within 1e-4 m of the fine reference
    (a projection at the step ends is a first-order operation, so trajectories of different
    step sequences differ at O(h): measured 2e-5 m for RK4 at 1e-4 s, 4e-5 m for DP54)."""
    runs = [simulate(ClampedWall(), Push(), dt_plant=1e-4, integrator=integ, use_floats=f,
                     **_WALL) for f in (True, False)]
    a, b = runs
    assert a.x.tobytes() == b.x.tobytes()
    assert a.counters["clamped_entries"] == b.counters["clamped_entries"] > 0
    assert a.x[:, 1].max() <= 0.15 and a.x_final[1] <= 0.15
    assert np.abs(a.x[:, 0] - wall_reference[ClampedWall].x[:, 0]).max() < 1e-4


class Blowup(Plant):
    state_labels = ("q",)
    input_labels = ("u",)

    def deriv(self, t, x, u):
        return x * x

    def measure(self, t, x):
        return {"q": x.copy()}


def test_dp54_divergence_carries_the_partial_result():
    with pytest.raises(SimulationDivergedError) as ei:
        simulate(Blowup(), Zero(1e-3), t_end=2.0, x0=[1.0],
                 integrator=DormandPrince54(1e-8, 1e-8))
    err = ei.value
    assert err.subsystem == "plant" and 0.99 < err.time < 1.001
    part = err.partial_result
    assert part.status == "diverged" and np.all(np.isfinite(part.x_final))
    assert part.t_final <= err.time and part.t[-1] <= part.t_final


def test_dp54_interrupt_keeps_last_accepted_state():
    class Stop(Oscillator):
        def deriv_floats(self, t, x, u):
            if t > 0.0305:
                raise KeyboardInterrupt
            return super().deriv_floats(t, x, u)

    res = simulate(Stop(), Zero(1e-3), t_end=1.0, x0=[1.0, 0.0], on_interrupt="return",
                   integrator=DormandPrince54(1e-8, 1e-8))
    assert res.status == "interrupted" and 0.03 <= res.t_final <= 0.0305
    w = 5.0
    assert abs(res.x_final[0] - math.cos(w * res.t_final)) < 1e-7
    with pytest.raises(SimulationInterrupted):
        simulate(Stop(), Zero(1e-3), t_end=1.0, x0=[1.0, 0.0],
                 integrator=DormandPrince54(1e-8, 1e-8))


@pytest.mark.parametrize("kw", [dict(rtol=0.0), dict(rtol=1e-16), dict(rtol=float("nan")),
                                dict(atol=-1.0), dict(atol=0.0), dict(atol="x"),
                                dict(h_max=0.0), dict(h0=-1.0), dict(max_steps=0)])
def test_dp54_bad_settings(kw):
    with pytest.raises(ParameterError):
        DormandPrince54(**kw)


def test_dp54_rejects_plant_rate_recording_and_wrong_atol_length_before_running():
    plant = TimeLog(True)
    with pytest.raises(ParameterError, match="record_plant_rate"):
        simulate(plant, TickNumber(1e-3), t_end=0.01, x0=[0.0, 0.0], record_plant_rate=True,
                 integrator=DormandPrince54())
    with pytest.raises(ParameterError, match="atol"):
        simulate(plant, TickNumber(1e-3), t_end=0.01, x0=[0.0, 0.0],
                 integrator=DormandPrince54(atol=[1e-9, 1e-9, 1e-9]))
    assert plant.calls == []
    res = simulate(plant, TickNumber(1e-3), t_end=0.01, x0=[0.0, 0.0],
                   integrator=DormandPrince54(atol=[1e-9, 1e-6]))
    assert res.counters["integrator_settings"]["atol"] == [1e-9, 1e-6]


class StiffRelax(Plant):
    """x_dot = -lam (x - cos t): after a fast transient x follows cos t; an explicit method's
    step is then limited by stability (h lam < 3.3 for DP54), not by accuracy."""

    state_labels = ("x",)
    input_labels = ("u",)
    lam = 1e4

    def deriv_floats(self, t, x, u):
        return (-self.lam * (x[0] - math.cos(t)),)

    def deriv(self, t, x, u):
        return np.array(self.deriv_floats(t, x.tolist(), None))

    def measure(self, t, x):
        return {"x": x.copy()}


def test_dp54_flags_stability_limited_steps():
    """On the stiff relaxation most accepted steps are flagged (h |lambda| > 3.25) and the
    mean step is near the stability limit 3.3 / lam (measured 3.3e-4 s, while the accuracy of
    following cos t would allow far longer steps); on the oscillator at the same tolerance no
    step is flagged."""
    stiff = simulate(StiffRelax(), Zero(0.1), t_end=1.0, x0=[1.0], dt_plant=1e-3, dt_ctrl=0.1,
                     integrator=DormandPrince54(1e-4, 1e-6))
    c = stiff.counters
    assert c["integrator_stiff_steps"] > 0.5 * c["integrator_steps"]
    mean_h = 1.0 / c["integrator_steps"]
    assert 0.5 < mean_h / (3.3 / StiffRelax.lam) < 2.0
    assert abs(stiff.x_final[0] - math.cos(1.0)) < 1e-3
    smooth = simulate(Oscillator(5.0), Zero(0.1), t_end=1.0, x0=[1.0, 0.0], dt_plant=1e-3,
                      dt_ctrl=0.1, integrator=DormandPrince54(1e-4, 1e-6))
    assert smooth.counters["integrator_stiff_steps"] == 0
