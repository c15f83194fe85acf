"""Exceptions inside ``simulate``: every one comes out as a SimulationError that names the
component, the time and the tick, chains the original exception and carries the partial result
(every sample of the ticks completed before the failure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import (ShapeError, SimulationDivergedError, SimulationError,
                            SimulationShapeError, SimulationValueError)
from hydrobs.sim import Controller, DormandPrince54, Plant, SimulationInterrupted, simulate


class Ramp(Plant):
    """q_dot = u (array path), a clean reference for the partial results."""

    state_labels = ("q1",)
    input_labels = ("u1",)

    def deriv(self, t, x, u):
        return np.array([u[0]])

    def measure(self, t, x):
        return {"q": x.copy()}


class RampFloats(Ramp):
    def deriv_floats(self, t, x, u):
        return (u[0],)


class Const(Controller):
    def __init__(self, value=1.0, dt=1e-3):
        self.dt = dt
        self.value = np.array([value])
        self.calls = 0

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        self.calls += 1
        return self.value, {"e": np.array([t, 2.0 * t])}


def _check_partial(err, n, t_last):
    part = err.partial_result
    assert part is not None and part.status == "failed" and part.message == str(err)
    assert len(part) == n
    assert np.array_equal(part.t, np.arange(n) / 1000.0)
    assert part.t_final == pytest.approx(t_last, abs=1e-15)
    # q = t under u = 1: the last good state is the one at t_final
    assert part.x_final[0] == pytest.approx(part.t_final, abs=1e-12)
    assert np.allclose(part.x[:, 0], part.t, atol=1e-12)
    assert part.counters["controller_calls"] >= n


def test_controller_exception_becomes_simulation_error_with_partial_result():
    class Divides(Const):
        def step(self, t, y):
            if t >= 0.005:
                return 1.0 / 0.0, {}
            return super().step(t, y)

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), Divides(), t_end=0.02, x0=[0.0])
    err = ei.value
    assert type(err) is SimulationError and not isinstance(err, SimulationDivergedError)
    assert isinstance(err.__cause__, ZeroDivisionError)
    assert err.component == "controller.step" and err.tick == 5 and err.time == 0.005
    msg = str(err)
    assert "controller.step" in msg and "ZeroDivisionError" in msg and "t = 0.005 s" in msg
    assert "tick 5" in msg
    _check_partial(err, 5, 0.005)


@pytest.mark.parametrize("plant_cls, component", [(Ramp, "plant.deriv"),
                                                  (RampFloats, "plant.deriv_floats")])
def test_plant_deriv_exception_names_the_step_and_keeps_category(plant_cls, component):
    class Bad(plant_cls):
        def deriv(self, t, x, u):
            if t >= 0.0123 - 1e-12:
                raise ValueError("bad stage")
            return super().deriv(t, x, u)

        if plant_cls is RampFloats:
            def deriv_floats(self, t, x, u):
                if t >= 0.0123 - 1e-12:
                    raise ValueError("bad stage")
                return super().deriv_floats(t, x, u)

    with pytest.raises(SimulationError) as ei:
        simulate(Bad(), Const(), t_end=0.05, x0=[0.0], record_plant_rate=True)
    err = ei.value
    assert isinstance(err, SimulationValueError) and isinstance(err, ValueError)
    assert isinstance(err.__cause__, ValueError) and str(err.__cause__) == "bad stage"
    assert err.component == component and err.tick == 12
    assert err.time == pytest.approx(0.0122)
    assert "from t = 0.0122 s to 0.0123 s" in str(err) and "bad stage" in str(err)
    _check_partial(err, 13, 0.0122)
    part = err.partial_result
    assert np.array_equal(part.x_plant[-1], part.x_final) and part.x_plant.shape[0] == 123


def test_dormand_prince_deriv_exception_keeps_last_accepted_state():
    class Bad(RampFloats):
        def deriv_floats(self, t, x, u):
            if t > 0.0071:
                raise KeyError("missing")
            return super().deriv_floats(t, x, u)

    with pytest.raises(SimulationError) as ei:
        simulate(Bad(), Const(), t_end=0.05, x0=[0.0], integrator=DormandPrince54())
    err = ei.value
    assert isinstance(err.__cause__, KeyError) and err.component == "plant.deriv_floats"
    assert err.tick == 7 and 0.007 <= err.time <= 0.0071
    part = err.partial_result
    assert len(part) == 8 and part.status == "failed"
    assert 0.007 <= part.t_final <= 0.0071 and part.x_final[0] == pytest.approx(part.t_final)


def test_measure_exception_at_a_later_tick():
    class BadMeasure(Ramp):
        def measure(self, t, x):
            if t >= 0.003:
                raise KeyError("sensor")
            return super().measure(t, x)

    ctrl = Const()
    with pytest.raises(SimulationError) as ei:
        simulate(BadMeasure(), ctrl, t_end=0.01, x0=[0.0])
    err = ei.value
    assert err.component == "plant.measure" and err.tick == 3 and err.time == 0.003
    assert isinstance(err.__cause__, KeyError) and "plant.measure" in str(err)
    assert ctrl.calls == 3
    _check_partial(err, 3, 0.003)


def test_exception_in_reset_or_first_measure_has_an_empty_partial_result():
    class BadReset(Const):
        def reset(self, t0, y0):
            raise RuntimeError("no gains")

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), BadReset(), t_end=0.01, x0=[0.0])
    err = ei.value
    assert err.component == "controller.reset" and err.tick == 0 and err.time == 0.0
    assert len(err.partial_result) == 0 and err.partial_result.t_final == 0.0


def test_log_that_changes_shape_names_the_key():
    class Grows(Const):
        def step(self, t, y):
            u, _ = super().step(t, y)
            return u, {"e": np.zeros(3 if t >= 0.007 else 2), "ok": 1.0}

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), Grows(), t_end=0.02, x0=[0.0])
    err = ei.value
    assert isinstance(err, SimulationShapeError) and isinstance(err, ShapeError)
    assert err.component == "controller logs['e']" and err.tick == 7
    assert "(3,)" in str(err) and "(2,)" in str(err) and "controller logs['e']" in str(err)
    assert isinstance(err.__cause__, ShapeError)
    assert isinstance(err.__cause__.__cause__, ValueError)      # numpy's broadcast error
    part = err.partial_result
    assert len(part) == 7 and part.logs["e"].shape == (7, 2)
    assert np.array_equal(part.logs["ok"], np.ones(7))


def test_log_that_changes_keys_names_the_key():
    class Renames(Const):
        def step(self, t, y):
            u, _ = super().step(t, y)
            return u, ({"e2": 0.0} if t >= 0.004 else {"e": 0.0})

    with pytest.raises(SimulationShapeError) as ei:
        simulate(Ramp(), Renames(), t_end=0.02, x0=[0.0])
    err = ei.value
    assert err.component in ("controller logs['e']", "controller logs['e2']")
    assert "keys" in str(err) and err.tick == 4 and len(err.partial_result) == 4


def test_post_step_check_state_and_truth_exceptions_name_the_hook():
    class BadPost(Ramp):
        def post_step(self, x):
            if x[0] > 0.0045:
                raise ZeroDivisionError("post")
            return 0

    class BadCheck(Ramp):
        def check_state(self, t, x):
            if t > 0.0045:
                raise IndexError("check")
            return None

    class BadTruth(Ramp):
        def truth(self, t, x, u):
            if t >= 0.006:
                raise TypeError("truth")
            return {"q2": 2.0 * x}

    for plant, component, tick in ((BadPost(), "plant.post_step", 4),
                                   (BadCheck(), "plant.check_state", 4),
                                   (BadTruth(), "plant.truth", 6)):
        with pytest.raises(SimulationError) as ei:
            simulate(plant, Const(), t_end=0.02, x0=[0.0])
        err = ei.value
        assert err.component == component and err.tick == tick, (component, err)
        assert component in str(err)
        part = err.partial_result
        assert part.status == "failed" and len(part) == (5 if tick == 4 else 6)
        assert part.x_final[0] == pytest.approx(part.t_final)


def test_divergence_error_is_a_simulation_error_with_its_tick():
    class Nan(Const):
        def step(self, t, y):
            return (np.array([math.nan]) if t >= 0.004 else self.value), {}

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), Nan(), t_end=0.01, x0=[0.0])
    err = ei.value
    assert isinstance(err, SimulationDivergedError) and err.tick == 4
    assert err.component == err.subsystem == "controller"


def test_keyboard_interrupt_is_not_turned_into_a_simulation_error():
    class Stop(Const):
        def step(self, t, y):
            if t >= 0.002:
                raise KeyboardInterrupt
            return super().step(t, y)

    with pytest.raises(SimulationInterrupted) as ei:
        simulate(Ramp(), Stop(), t_end=0.01, x0=[0.0])
    assert not isinstance(ei.value, SimulationError)
    assert ei.value.partial_result.status == "interrupted" and len(ei.value.partial_result) == 2


def test_progress_callable_exception_is_reported():
    def progress(t, t_end):
        raise OSError("disk full")

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), Const(), t_end=0.01, x0=[0.0], progress=progress)
    err = ei.value
    assert err.component == "progress" and isinstance(err.__cause__, OSError)
    part = err.partial_result
    # called at most every 0.2 s of wall time, and at the end: the first call may be either
    assert 1 <= len(part) <= 10 and part.status == "failed"
    # a call after tick i's sample (t_final = t_i) or the call at the end (t_final = t_end)
    assert any(part.t_final == pytest.approx(v) for v in ((len(part) - 1) / 1000.0, 0.01))


# ------------------------------------------------------------------ run health (counters)
class ClampedSaturated(Plant):
    """q_dot = u; post_step clamps q to <= 0.002 (counted), saturate clips |u| <= 0.5."""

    state_labels = ("q1",)
    input_labels = ("u1",)

    def deriv(self, t, x, u):
        return np.array([u[0]])

    def measure(self, t, x):
        return {"q": x.copy()}

    def post_step(self, x):
        if x[0] > 0.002:
            x[0] = 0.002
            return 1
        return 0

    def saturate(self, u):
        us = np.clip(u, -0.5, 0.5)
        return us, int(np.count_nonzero(us != u))


def test_run_health_counts_shares_and_flags():
    from hydrobs.sim import run_health
    from hydrobs.sim.metrics import CLAMP_SHARE_LIMIT, SATURATION_SHARE_LIMIT

    res = simulate(ClampedSaturated(), Const(value=3.0), t_end=0.1, x0=[0.0])
    h = run_health(res)
    # q reaches 0.002 after 0.004 s at u = 0.5: steps 41..1000 are clamped
    assert h["plant_steps"] == 1000 and h["clamped_entries"] == 960
    assert h["clamped_per_step"] == pytest.approx(0.96)
    assert h["ticks"] == 100 and h["saturated_ticks"] == 100 and h["saturated_share"] == 1.0
    assert h["clamp_share_limit"] == CLAMP_SHARE_LIMIT == 0.01
    assert h["saturation_share_limit"] == SATURATION_SHARE_LIMIT == 0.5
    assert h["flagged"] and "960 clamped entries in 1000 plant steps" in h["reason"]
    assert "saturated at 100 of 100 ticks" in h["reason"]
    # a quiet run is not flagged; the limits are parameters
    quiet = run_health(simulate(ClampedSaturated(), Const(value=0.01), t_end=0.1, x0=[0.0]))
    assert not quiet["flagged"] and quiet["reason"] == "" and quiet["clamped_entries"] == 0
    loose = run_health(res, clamp_share_limit=1.0, saturation_share_limit=1.0)
    assert not loose["flagged"]
    with pytest.raises(Exception, match="clamp_share_limit"):
        run_health(res, clamp_share_limit=2.0)


def test_run_health_flags_a_stopped_run():
    from hydrobs.sim import run_health

    class Divides(Const):
        def step(self, t, y):
            if t >= 0.005:
                raise ZeroDivisionError("gain")
            return super().step(t, y)

    with pytest.raises(SimulationError) as ei:
        simulate(Ramp(), Divides(), t_end=0.02, x0=[0.0])
    h = run_health(ei.value.partial_result)
    assert h["flagged"] and h["status"] == "failed" and "controller.step" in h["reason"]
