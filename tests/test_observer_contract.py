"""Conformance of every observer class to the one observer contract
(:class:`hydrobs.contracts.Observer`), on the same arm (the HyQ leg, 2 joints):

* ``init`` / ``step`` / ``estimate`` over an explicit state, and the class form
  ``reset`` / ``update`` / ``current`` over it give the same floats, bit for bit;
* the law step equals the law's free ``*_step(state, y, u, params)`` function, bit for bit;
* the estimate record's fields are the declared :class:`~hydrobs.contracts.Signal` records,
  with the declared shapes;
* ``step`` never mutates its arguments and is deterministic;
* misuse is refused: update before reset, a state of another law, wrong shapes, strings and
  bools as numbers, parameters given by position.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators
from hydrobs.contracts import Observer, Signal
from hydrobs.errors import HydrobsError, ObserverStateError, ParameterError, ShapeError
from hydrobs.estimation import (ESMO, ESO, SMO, Estimate, ExtendedKalmanObserver,
                                HighGainObserver, JointMeasurement, JointObserverState,
                                KalmanObserver, LevantDifferentiator, LevantEstimate,
                                MatchedDisturbanceObserver, MatchedState, MomentumObserver,
                                MomentumObserverState, esmo_step, eso_step, high_gain_step,
                                kalman_step, levant_step, matched_disturbance_step,
                                momentum_observer_step, smo_step)
from hydrobs.estimation.esmo_force import (ForceChannelEstimate, ForceChannelObserver,
                                           ForceChannelRates, ForceChannelState)

DT = 1e-3
N_STEPS = 60
Q0 = np.array([-0.5548, 1.1096])


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


@pytest.fixture(scope="module")
def act():
    return hyq_actuators(4)


# name -> (constructor, kind of measurement); every observer class of hydrobs.estimation
MAKERS = {
    "ESO": (lambda r, a: ESO(r, omega=150.0, dt=DT), "q"),
    "ESO zoh": (lambda r, a: ESO(r, omega=150.0, dt=DT, method="zoh"), "q"),
    "ESMO eq 2.13": (lambda r, a: ESMO(r, omega=80.0, eta=2.0, dt=DT), "q"),
    "ESMO eq 4.9": (lambda r, a: ESMO(r, omega=80.0, eta=2.0, dt=DT, eps=0.01), "q"),
    "SMO": (lambda r, a: SMO(r, omega=80.0, eta=2.0, dt=DT), "q"),
    "high-gain": (lambda r, a: HighGainObserver(r, omega=150.0, dt=DT), "q"),
    "Kalman": (lambda r, a: KalmanObserver(r, dt=DT, noise_std=1e-4, q_d=1e2), "q"),
    "Kalman tv": (lambda r, a: KalmanObserver(r, dt=DT, noise_std=1e-4, q_d=1e2,
                                              steady=False), "q"),
    "EKF": (lambda r, a: ExtendedKalmanObserver(r, dt=DT, noise_std=1e-4, q_d=1e2), "q"),
    "momentum": (lambda r, a: MomentumObserver(r, K_O=(30.0, 50.0), dt=DT), "qv"),
    "Levant": (lambda r, a: LevantDifferentiator(L=10.0, dt=DT, order=2, n=2), "f"),
    "matched": (lambda r, a: MatchedDisturbanceObserver(omega=100.0, dt=DT, n=2), "x3"),
    "force channel esmo": (lambda r, a: ForceChannelObserver(
        r, a, law="esmo", omega=20.0, dt=DT, eta=1.0, eps=1e-3, substeps=4), "q"),
    "force channel eso": (lambda r, a: ForceChannelObserver(
        r, a, law="eso", omega=20.0, dt=DT, substeps=4, hold="zoh"), "q"),
}
NAMES = list(MAKERS)


def _run_data(robot, kind, seed=0):
    """(y0, [(y_k, u_k)]) for an observer measuring ``kind``."""
    rng = np.random.default_rng(seed)
    qs = Q0 + np.cumsum(rng.normal(scale=1e-3, size=(N_STEPS, 2)), axis=0)
    taus = robot.G(Q0) + rng.normal(scale=1.0, size=(N_STEPS, 2))
    if kind == "q":
        return Q0.copy(), list(zip(qs, taus))
    if kind == "qv":
        vs = rng.normal(scale=0.1, size=(N_STEPS, 2))
        return (JointMeasurement(Q0.copy(), np.zeros(2)),
                [(JointMeasurement(q, v), tau) for q, v, tau in zip(qs, vs, taus)])
    if kind == "f":
        return Q0.copy(), [(q, None) for q in qs]
    x3 = 200.0 + np.cumsum(rng.normal(scale=1.0, size=(N_STEPS, 2)), axis=0)
    b = rng.normal(scale=50.0, size=(N_STEPS, 2))
    return x3[0].copy(), list(zip(x3, b))


def _fields(record):
    """The (name, value) pairs of an estimate record (NamedTuple or dataclass)."""
    if dataclasses.is_dataclass(record):
        return [(f.name, getattr(record, f.name)) for f in dataclasses.fields(record)]
    return list(zip(record._fields, record))


def _leaves(x):
    """Every array of a (nested) state, in order."""
    if dataclasses.is_dataclass(x):
        return [np.asarray(v) for _, v in _fields(x)]
    if isinstance(x, tuple):
        return [a for item in x for a in _leaves(item)]
    return [] if x is None else [np.asarray(x)]


def _same(a, b) -> bool:
    la, lb = _leaves(a), _leaves(b)
    return len(la) == len(lb) and all(u.shape == v.shape and np.array_equal(u, v)
                                      for u, v in zip(la, lb))


def _make(name, leg, act):
    make, kind = MAKERS[name]
    return make(leg, act), kind


@pytest.mark.parametrize("name", NAMES)
def test_is_an_observer_with_declared_estimates(name, leg, act):
    obs, _ = _make(name, leg, act)
    assert isinstance(obs, Observer)
    assert obs.estimates and all(isinstance(s, Signal) for s in obs.estimates)
    assert len({s.name for s in obs.estimates}) == len(obs.estimates)
    assert all(s.symbol for s in obs.estimates)


def _record_types(name):
    """(state type, estimate type) of an observer."""
    if name == "momentum":
        return MomentumObserverState, Estimate
    if name == "Levant":
        return tuple, LevantEstimate
    if name == "matched":
        return MatchedState, MatchedState
    if name.startswith("force"):
        return ForceChannelState, ForceChannelEstimate
    return JointObserverState, Estimate


@pytest.mark.parametrize("name", NAMES)
def test_state_and_estimate_records(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    state_type, estimate_type = _record_types(name)
    state = obs.init(y0)
    assert isinstance(state, state_type)
    assert isinstance(obs.step(state, *data[0]), state_type)
    assert isinstance(obs.estimate(state), estimate_type)
    assert isinstance(obs.reset(y0), estimate_type)
    if name.startswith("force"):
        rates = obs.deriv(*data[0])
        assert isinstance(rates, ForceChannelRates)
        assert rates._fields == ("x1_hat", "x2_hat", "x4_hat")


@pytest.mark.parametrize("name", NAMES)
def test_class_form_equals_pure_form_bit_for_bit(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    est = obs.reset(y0)
    state = obs.init(y0)
    assert _same(est, obs.estimate(state))
    for y, u in data:
        est = obs.update(y, u)
        state = obs.step(state, y, u)
        assert _same(obs.state, state)
        assert _same(est, obs.estimate(state))
        assert _same(obs.current, est)


@pytest.mark.parametrize("name", NAMES)
def test_estimate_fields_are_the_declared_signals(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    state = obs.init(y0)
    for y, u in data[:5]:
        state = obs.step(state, y, u)
    fields = _fields(obs.estimate(state))
    assert [n for n, _ in fields] == [s.name for s in obs.estimates]
    dims = obs.dims
    for (n, value), sig in zip(fields, obs.estimates):
        shape = tuple(dims[d] if isinstance(d, str) else d for d in sig.shape)
        assert np.shape(value) == shape, (n, np.shape(value), shape)
        assert np.asarray(value).dtype == float
        assert isinstance(sig.unit, str) and sig.unit


# the declared units of the joint-space estimate (the same record for all of them)
JOINT_UNITS = {"q_hat": "rad", "v_hat": "rad/s", "d_hat": "rad/s^2", "tau_d_hat": "N m"}


@pytest.mark.parametrize("name", [n for n in NAMES if MAKERS[n][1] in ("q", "qv")
                                  and not n.startswith("force")])
def test_joint_observers_declare_si_units(name, leg, act):
    obs, _ = _make(name, leg, act)
    assert {s.name: s.unit for s in obs.estimates} == JOINT_UNITS


@pytest.mark.parametrize("name", NAMES)
def test_step_does_not_mutate_and_is_deterministic(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    state = obs.init(y0)
    for y, u in data[:10]:
        before, y_before, u_before = copy.deepcopy((state, y, u))
        new = obs.step(state, y, u)
        assert _same(state, before) and _same(y, y_before) and _same(u, u_before)
        again = obs.step(state, y, u)
        assert _same(new, again)
        assert new is not state
        state = new
    twin, _ = _make(name, leg, act)
    s2 = twin.init(y0)
    for y, u in data[:10]:
        s2 = twin.step(s2, y, u)
    assert _same(state, s2)


# ---- the law step is the free *_step(state, y, u, params) function ----------------------
def _joint_free_step(name):
    """(free step of the law state, velocity of the law state) of a joint observer."""
    return {
        "ESO": (eso_step, lambda x: x.x2_hat),
        "ESO zoh": (eso_step, lambda x: x.x2_hat),
        "ESMO eq 2.13": (esmo_step, lambda x: x.x2_hat),
        "ESMO eq 4.9": (esmo_step, lambda x: x.x2_hat),
        "SMO": (smo_step, lambda x: x.s2),
        "high-gain": (high_gain_step, lambda x: x.x2_hat),
        "Kalman": (kalman_step, lambda x: x.x_hat[:, 1]),
        "Kalman tv": (kalman_step, lambda x: x.x_hat[:, 1]),
    }[name]


@pytest.mark.parametrize("name", ["ESO", "ESO zoh", "ESMO eq 2.13", "ESMO eq 4.9", "SMO",
                                  "high-gain", "Kalman", "Kalman tv"])
def test_joint_law_step_is_the_free_function(name, leg, act):
    obs, kind = _make(name, leg, act)
    step, vel = _joint_free_step(name)
    y0, data = _run_data(leg, kind)
    state = obs.init(y0)
    x = state.x
    for q, tau in data:
        state = obs.step(state, q, tau)
        a_known = leg.forward_dynamics(q, vel(x), tau)       # u of the law: ABA, held
        x = step(x, q, a_known, obs.params)
        assert _same(state.x, x)


def test_momentum_law_step_is_the_free_function(leg, act):
    obs, kind = _make("momentum", leg, act)
    y0, data = _run_data(leg, kind)
    state = obs.init(y0)
    x = state.x
    for (q, v), tau in data:
        state = obs.step(state, (q, v), tau)
        beta = leg.G(q) - leg.C(q, v).T @ v
        x = momentum_observer_step(x, leg.M(q) @ v, tau - beta, obs.params)
        assert _same(state.x, x)


def test_levant_and_matched_steps_are_the_free_functions(leg, act):
    lev, kind = _make("Levant", leg, act)
    y0, data = _run_data(leg, kind)
    state = z = lev.init(y0)
    for f, u in data:
        state, z = lev.step(state, f, u), levant_step(z, f, None, lev.params)
        assert _same(state, z)
    md, kind = _make("matched", leg, act)
    y0, data = _run_data(leg, kind)
    state = x = md.init(y0)
    for y, b in data:
        state, x = md.step(state, y, b), matched_disturbance_step(x, y, b, md.params)
        assert _same(state, x)


# ---- misuse ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_update_or_current_before_reset_names_the_fix(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    for call in (lambda: obs.update(*data[0]), lambda: obs.current):
        with pytest.raises(ObserverStateError, match=r"reset\(") as exc:
            call()
        assert isinstance(exc.value, HydrobsError) and isinstance(exc.value, RuntimeError)
    with pytest.raises(ObserverStateError, match="init"):
        obs.step(None, *data[0])
    with pytest.raises(ObserverStateError):
        obs.estimate(("not", "a", "state"))


@pytest.mark.parametrize("name", NAMES)
def test_wrong_shapes_are_refused(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    with pytest.raises(ShapeError):
        obs.init(np.zeros(3) if kind != "qv" else (np.zeros(3), np.zeros(3)))
    state = obs.init(y0)
    y, u = data[0]
    bad_y = (np.zeros(3), np.zeros(2)) if kind == "qv" else np.zeros(3)
    with pytest.raises(ShapeError):
        obs.step(state, bad_y, u)
    if u is not None:
        with pytest.raises(ShapeError):
            obs.step(state, y, np.zeros(3))


@pytest.mark.parametrize("name", [n for n in NAMES if MAKERS[n][1] == "q"])
def test_a_missing_torque_is_refused(name, leg, act):
    obs, kind = _make(name, leg, act)
    y0, data = _run_data(leg, kind)
    with pytest.raises(ParameterError, match="tau"):
        obs.step(obs.init(y0), data[0][0], None)


NUMBER_ARGS = [
    lambda r, a, x: ESO(r, omega=x, dt=DT),
    lambda r, a, x: ESO(r, omega=150.0, dt=x),
    lambda r, a, x: ESMO(r, omega=x, eta=1.0, dt=DT),
    lambda r, a, x: ESMO(r, omega=80.0, eta=x, dt=DT),
    lambda r, a, x: ESMO(r, omega=80.0, eta=2.0, dt=DT, eps=x),
    lambda r, a, x: SMO(r, omega=80.0, eta=x, dt=DT),
    lambda r, a, x: HighGainObserver(r, omega=x, dt=DT),
    lambda r, a, x: KalmanObserver(r, dt=DT, noise_std=x, q_d=1e2),
    lambda r, a, x: ExtendedKalmanObserver(r, dt=DT, noise_std=1e-4, q_d=x),
    lambda r, a, x: MomentumObserver(r, K_O=x, dt=DT),
    lambda r, a, x: LevantDifferentiator(L=x, dt=DT),
    lambda r, a, x: LevantDifferentiator(L=1.0, dt=DT, order=x),
    lambda r, a, x: MatchedDisturbanceObserver(omega=x, dt=DT, n=2),
    lambda r, a, x: MatchedDisturbanceObserver(omega=100.0, dt=DT, n=x),
    lambda r, a, x: ForceChannelObserver(r, a, law="eso", omega=x, dt=DT),
    lambda r, a, x: ForceChannelObserver(r, a, law="eso", omega=20.0, dt=DT, substeps=x),
]


@pytest.mark.parametrize("make", NUMBER_ARGS)
@pytest.mark.parametrize("value", ["150", True])
def test_strings_and_bools_are_not_numbers(make, value, leg, act):
    with pytest.raises(ParameterError, match=repr(value)):
        make(leg, act, value)


@pytest.mark.parametrize("value", ["yes", 1])
def test_flags_are_bools(value, leg):
    with pytest.raises(ParameterError, match="True or False"):
        KalmanObserver(leg, dt=DT, noise_std=1e-4, q_d=1e2, steady=value)


def test_the_issue_examples(leg):
    with pytest.raises(ParameterError, match="'150'"):
        ESO(leg, omega="150", dt=1e-3)
    with pytest.raises(ParameterError, match="True"):
        ESO(leg, omega=True, dt=1e-3)
    with pytest.raises(TypeError, match="positional"):
        ESMO(leg, 150.0, 1.0, 1e-3)


@pytest.mark.parametrize("call", [
    lambda r, a: ESO(r, 150.0, DT),
    lambda r, a: SMO(r, 80.0, 2.0, DT),
    lambda r, a: HighGainObserver(r, 150.0, DT),
    lambda r, a: KalmanObserver(r, DT, 1e-4, 1e2),
    lambda r, a: ExtendedKalmanObserver(r, DT, 1e-4, 1e2),
    lambda r, a: MomentumObserver(r, 30.0, DT),
    lambda r, a: LevantDifferentiator(10.0, DT),
    lambda r, a: MatchedDisturbanceObserver(100.0, DT, 2),
    lambda r, a: ForceChannelObserver(r, a, "eso", 20.0, DT),
])
def test_parameters_by_position_are_refused(call, leg, act):
    with pytest.raises(TypeError):
        call(leg, act)


def test_levant_has_no_known_input(leg, act):
    lev, _ = _make("Levant", leg, act)
    with pytest.raises(ParameterError, match="no known input"):
        lev.step(lev.init(Q0), Q0, np.zeros(2))


def test_record_types_by_name(leg, act):
    mo, lev, fc = (_make(n, leg, act)[0] for n in ("momentum", "Levant", "force channel eso"))
    s_mo, e_lev, e_fc = mo.init((Q0, np.zeros(2))), lev.reset(Q0), fc.reset(Q0)
    assert isinstance(s_mo, MomentumObserverState)
    assert isinstance(e_lev, LevantEstimate) and e_lev.z.shape == (3, 2)
    assert isinstance(e_fc, ForceChannelEstimate)
    np.testing.assert_array_equal(e_fc.F_c_hat, [0.0, 0.0])     # x4_hat(0) = 0
