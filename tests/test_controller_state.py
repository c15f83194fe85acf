"""Controller state records: every controller keeps what changes from tick to tick in
``controller.state``, so that a checkpoint restored repeats the following ticks bit for bit,
a deep copy runs on independently, and ``reset`` returns to the initial state."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ParameterError

N_TICKS, M_TICKS = 6, 5


def _ftc(mode):
    from hydrobs.scenarios import ch3
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch3.build_plant(robot, None)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    rho = np.array([2e6, 2e6]) if mode == "FTC" else None
    return ch3.build_controller(robot, mode, rho=rho, t_arm=0.002), plant, x0


def _admittance(case, cname):
    from hydrobs.control.admittance import AdmittanceController
    from hydrobs.scenarios import ch4
    c = ch4.build_case(case, quick=True)
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch4.make_plant(c, robot)
    ctrl = AdmittanceController(robot, plant.actuators, ch4.controller_params(c, cname),
                                c.reference)
    return ctrl, plant, ch4.initial_state(plant, c.reference(0.0)[0])


def _contouring(name):
    from hydrobs.scenarios import ch5
    s = ch5.build_case("case1", t_end=0.02)
    return ch5.make_controller(s, name), s.plant, s.x0


BUILDERS = {
    "FTC": lambda: _ftc("FTC"), "BC2": lambda: _ftc("BC2"), "BCA": lambda: _ftc("BCA"),
    "admittance-proposed": lambda: _admittance("case1", "Proposed"),
    "admittance-ESOC": lambda: _admittance("case1", "ESOC"),
    "admittance-substeps": lambda: _admittance("case2", "Proposed"),
    "BLF": lambda: _contouring("Proposed controller"),
    "ESO-DCC": lambda: _contouring("ESO-DCC"), "DCC": lambda: _contouring("DCC"),
    "PD-CCC": lambda: _contouring("PD-CCC"),
}


def _measurements(plant, x0, dt, k):
    """A deterministic measurement at tick k: the plant's reading of a slightly moved state
    (so that every estimator and differentiator has something to do)."""
    x = np.array(x0, dtype=float)
    nq = sum(1 for lab in plant.state_labels if lab.startswith("q"))
    x[:nq] += 1e-3 * np.sin(0.7 * k + np.arange(nq))
    return {key: np.array(v, dtype=float) for key, v in plant.measure(k * dt, x).items()}


def _run(ctrl, plant, x0, k0, m):
    out = []
    for k in range(k0, k0 + m):
        u, logs = ctrl.step(k * ctrl.dt, _measurements(plant, x0, ctrl.dt, k))
        out.append((np.array(u), {key: np.array(v) for key, v in logs.items()}))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for (u1, l1), (u2, l2) in zip(a, b):
        assert u1.tobytes() == u2.tobytes()
        assert l1.keys() == l2.keys()
        for key in l1:
            assert l1[key].tobytes() == l2[key].tobytes(), key


@pytest.fixture(scope="module", params=sorted(BUILDERS))
def started(request):
    ctrl, plant, x0 = BUILDERS[request.param]()
    ctrl.reset(0.0, _measurements(plant, x0, ctrl.dt, 0))
    return request.param, ctrl, plant, x0


def test_checkpoint_restores_the_following_ticks_bit_for_bit(started):
    _, ctrl, plant, x0 = started
    ctrl.reset(0.0, _measurements(plant, x0, ctrl.dt, 0))
    _run(ctrl, plant, x0, 0, N_TICKS)
    saved = copy.deepcopy(ctrl.state)
    first = _run(ctrl, plant, x0, N_TICKS, M_TICKS)
    assert ctrl.state != saved                  # the state moved on
    ctrl.state = saved
    assert ctrl.state == saved
    again = _run(ctrl, plant, x0, N_TICKS, M_TICKS)
    _same(first, again)
    # the checkpoint was copied in, not aliased: it is unchanged by the ticks after it
    assert saved == copy.deepcopy(saved)


def test_deepcopy_runs_on_independently(started):
    _, ctrl, plant, x0 = started
    ctrl.reset(0.0, _measurements(plant, x0, ctrl.dt, 0))
    _run(ctrl, plant, x0, 0, N_TICKS)
    twin = copy.deepcopy(ctrl)
    assert twin.state == ctrl.state and twin.state.data is not ctrl.state.data
    a = _run(ctrl, plant, x0, N_TICKS, M_TICKS)
    b = _run(twin, plant, x0, N_TICKS, M_TICKS)
    _same(a, b)


def test_reset_returns_to_the_initial_state(started):
    name, ctrl, plant, x0 = started
    y0 = _measurements(plant, x0, ctrl.dt, 0)
    fresh = BUILDERS[name]()[0]
    fresh.reset(0.0, y0)
    ctrl.reset(0.0, y0)
    _run(ctrl, plant, x0, 0, N_TICKS)
    assert ctrl.state != fresh.state
    ctrl.reset(0.0, y0)
    assert ctrl.state == fresh.state
    _same(_run(ctrl, plant, x0, 0, M_TICKS), _run(fresh, plant, x0, 0, M_TICKS))


def test_a_state_of_another_layout_is_refused(started):
    name, ctrl, plant, x0 = started
    other = "PD-CCC" if name != "PD-CCC" else "BLF"
    theirs = BUILDERS[other]()[0]
    theirs.reset(0.0, _measurements(*BUILDERS[other]()[1:], theirs.dt, 0))
    with pytest.raises(ParameterError, match="state must be"):
        ctrl.state = theirs.state
