"""Declared signals: the naming convention over every plant, controller and observer
declaration; recorded keys equal to the declared ones (shapes included) for every chapter's
plant and controller; declarations saved and loaded with a run; the viewer's overlays found
through declarations alone; the rule for undeclared keys."""

from __future__ import annotations

import json
import warnings
import zipfile

import numpy as np
import pytest

import hydrobs
from hydrobs.contracts import Signal, SignalSet, UndeclaredSignalWarning, check_signal_name
from hydrobs.contracts.signals import GROUPS, ROLES
from hydrobs.errors import ParameterError, ShapeError, SimulationError
from hydrobs.sim import Controller, Plant, simulate
from hydrobs.sim.result import SimResult

T_END = 0.02


# ------------------------------------------------------------------ the parts of the chapters
def _ch3(mode="FTC"):
    from hydrobs.scenarios import ch3
    robot = hydrobs.load_robot("hyq_leg")
    case = ch3.QUICK_CASE
    plant = ch3.build_plant(robot, case)
    rho = np.array([2e6, 2e6]) if mode == "FTC" else None
    ctrl = ch3.build_controller(robot, mode, rho=rho, t_arm=0.005)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    return plant, ctrl, x0, {"dt_plant": ch3.DT_PLANT, "dt_ctrl": ctrl.dt}


def _ch4(case="case1", cname="Proposed"):
    from hydrobs.control.admittance import AdmittanceController
    from hydrobs.scenarios import ch4
    c = ch4.build_case(case, quick=True)
    robot = hydrobs.load_robot("hyq_leg")
    plant = ch4.make_plant(c, robot)
    ctrl = AdmittanceController(robot, plant.actuators, ch4.controller_params(c, cname),
                                c.reference)
    x0 = ch4.initial_state(plant, c.reference(0.0)[0])
    return plant, ctrl, x0, {"dt_plant": ch4.DT_PLANT, "dt_ctrl": c.dt_ctrl}


def _ch5(name="Proposed controller"):
    from hydrobs.scenarios import ch5
    s = ch5.build_case("case1", t_end=T_END)
    return s.plant, ch5.make_controller(s, name), s.x0, {"dt_plant": ch5.DT_PLANT,
                                                         "dt_ctrl": 1e-3}


class _HoldZero(Controller):
    """Zero torque; declares its (single) log."""
    log_signals = (Signal("tick", (), "1", "k", "controller tick count"),)

    def __init__(self, n, dt=1e-3):
        self.n, self.dt, self.k = n, dt, 0

    def reset(self, t0, y0):
        self.k = 0

    def step(self, t, y):
        self.k += 1
        return np.zeros(self.n), {"tick": float(self.k)}


def _arm(measure_velocity=False):
    from hydrobs.plants import JointTorqueSignal, TorqueDrivenArm
    robot = hydrobs.load_robot("hyq_leg")
    plant = TorqueDrivenArm(robot, JointTorqueSignal(np.array([1.0, -0.5])),
                            measure_velocity=measure_velocity)
    return plant, _HoldZero(2), np.array([0.2, 1.0, 0.0, 0.0]), {}


PARTS = {
    "ch3-FTC": _ch3, "ch3-BC2": lambda: _ch3("BC2"), "ch3-BCA": lambda: _ch3("BCA"),
    "ch4-case1-Proposed": _ch4, "ch4-case1-ESOC": lambda: _ch4("case1", "ESOC"),
    "ch4-case2-Proposed": lambda: _ch4("case2"),
    "ch5-Proposed": _ch5, "ch5-ESO-DCC": lambda: _ch5("ESO-DCC"),
    "ch5-DCC": lambda: _ch5("DCC"), "ch5-PD-CCC": lambda: _ch5("PD-CCC"),
    "arm": _arm, "arm-velocity": lambda: _arm(True),
}


@pytest.fixture(scope="module")
def runs():
    """One short run per part (shared by the tests below)."""
    out = {}
    for name, build in PARTS.items():
        plant, ctrl, x0, rates = build()
        out[name] = (plant, ctrl, simulate(plant, ctrl, t_end=T_END, x0=x0, name=name, **rates))
    return out


def _declarations(plant, ctrl):
    return {"inputs": plant.input_signals, "measurements": plant.measurement_signals,
            "truth": plant.truth_signals, "logs": ctrl.log_signals}


# ------------------------------------------------------------------ (a) the naming convention
def _observer_classes():
    import importlib
    import inspect
    mods = ["base", "eso", "esmo", "smo", "levant", "momentum_observer", "matched_disturbance",
            "esmo_force", "kalman", "high_gain", "contact_force", "fault_detection",
            "leakage_identification", "filtered_difference"]
    out = []
    for m in mods:
        try:
            mod = importlib.import_module(f"hydrobs.estimation.{m}")
        except ImportError:
            continue
        for _, cls in inspect.getmembers(mod, inspect.isclass):
            if cls.__module__ == mod.__name__ and "estimates" in vars(cls):
                out.append(cls)
    return out


def _check_declaration(owner, sigs):
    assert isinstance(sigs, tuple) and sigs, f"{owner} declares nothing"
    names = [s.name for s in sigs]
    assert len(set(names)) == len(names), f"{owner}: a name declared twice"
    for s in sigs:
        assert isinstance(s, Signal)
        check_signal_name(s.name)
        assert s.unit and s.unit != "?", f"{owner} {s.name}: no unit"
        assert s.symbol, f"{owner} {s.name}: no thesis symbol"
        assert all((isinstance(d, int) and d >= 0) or isinstance(d, str) for d in s.shape)
        assert s.role is None or s.role in ROLES


@pytest.mark.parametrize("name", sorted(PARTS))
def test_every_plant_and_controller_declares_its_signals_by_the_convention(name):
    plant, ctrl, _, _ = PARTS[name]()
    for group, sigs in _declarations(plant, ctrl).items():
        if group == "logs" and isinstance(ctrl, _HoldZero):
            continue
        _check_declaration(f"{type(plant).__name__ if group != 'logs' else type(ctrl).__name__}"
                           f".{group}", sigs)
    (u,) = plant.input_signals
    assert u.name == "u" and u.shape == (plant.nu,)


def test_observer_declarations_follow_the_convention():
    classes = _observer_classes()
    if not classes:
        pytest.skip("no observer class declares its estimates yet")
    for cls in classes:
        sigs = cls.estimates
        if isinstance(sigs, property):
            continue              # depends on the instance: checked where they are built
        _check_declaration(cls.__name__, tuple(sigs))


def test_the_convention_itself():
    for ok in ("z1", "x4_hat", "alpha2_dot", "F_c_hat", "P1", "q_d"):
        assert check_signal_name(ok) == ok
    for bad in ("z_1", "alpha_2_dot", "_x", "x_", "x__y", "1z", "", "z-1"):
        with pytest.raises(ParameterError):
            check_signal_name(bad)
    with pytest.raises(ParameterError, match="role"):
        Signal("F", (2,), "N", role="force")
    with pytest.raises(ParameterError, match="unit"):
        Signal("F", (2,), "")


# ------------------------------------------------------------------ (b) recorded = declared
@pytest.mark.parametrize("name", sorted(PARTS))
def test_recorded_keys_equal_the_declared_ones_with_their_shapes(runs, name):
    plant, ctrl, res = runs[name]
    assert res.ok and len(res) == round(T_END / res.params["rates"]["dt_ctrl"])
    assert res.signals is not None
    recorded = res.recorded_shapes()
    for group, sigs in _declarations(plant, ctrl).items():
        assert getattr(res.signals, group) == tuple(sigs)
        dims: dict = {}
        assert set(recorded[group]) == {s.name for s in sigs}, group
        for s in sigs:
            got = recorded[group][s.name]
            assert len(got) == len(s.shape), (group, s.name)
            for want, n in zip(s.shape, got):
                assert (dims.setdefault(want, n) if isinstance(want, str) else want) == n
    assert res.signals.undeclared == {}


def test_declared_roles_find_the_chapter_signals(runs):
    s3 = runs["ch3-FTC"][2].signals
    assert s3.find("tracking_error")[1].name == "z1"
    assert s3.find("leakage")[0] == "truth" and s3.find("leakage_estimate")[0] == "logs"
    assert s3.unit("C_hat") == s3.unit("C_t")
    s4 = runs["ch4-case2-Proposed"][2].signals
    assert s4.find("contact_force")[0] == "truth"
    assert s4.find("contact_force_estimate")[1].name == "F_c_hat"
    s5 = runs["ch5-PD-CCC"][2].signals
    assert s5.find("contour_bound")[1].name == "k_n"


# ------------------------------------------------------------------ the rule
class _Osc(Plant):
    state_labels = ("q1", "v1")
    input_labels = ("tau1",)

    def __init__(self, declare=True, extra=False):
        if declare:
            self.measurement_signals = (Signal("q", (1,), "rad", "q"),)
            self.truth_signals = (Signal("E", (), "J", "E"),)
            self.input_signals = (Signal("u", (1,), "N m", "u"),)
        self.extra = extra

    def deriv(self, t, x, u):
        return np.array([x[1], -x[0] + u[0]])

    def measure(self, t, x):
        y = {"q": np.array(x[:1])}
        if self.extra:
            y["v"] = np.array(x[1:])
        return y

    def truth(self, t, x, u):
        return {"E": 0.5 * (x[0] ** 2 + x[1] ** 2)}


class _PD(Controller):
    dt = 1e-3

    def __init__(self, logs=None, declare=None):
        self._logs = logs or {"e": lambda q: -q[0]}
        if declare is not None:
            self.log_signals = declare

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return -2.0 * y["q"], {k: f(y["q"]) for k, f in self._logs.items()}


def test_undeclared_parts_record_freely_and_list_their_keys():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(_Osc(declare=False), _PD(), t_end=0.005, x0=[1.0, 0.0])
    assert res.signals.measurements is None and res.signals.logs is None
    assert res.signals.undeclared == {"inputs": ("u",), "measurements": ("q",),
                                      "truth": ("E",), "logs": ("e",)}
    assert res.signal_unit("logs", "e") == "?"


def test_an_undeclared_key_of_a_declared_group_warns_and_is_kept():
    with pytest.warns(UndeclaredSignalWarning, match=r"measurements \['v'\]"):
        res = simulate(_Osc(extra=True), _PD(declare=(Signal("e", (), "rad", "e"),)),
                       t_end=0.005, x0=[1.0, 0.0])
    assert res.signals.undeclared == {"measurements": ("v",)}
    assert "v" in res.y and res.signal_unit("y", "q") == "rad"
    assert res.signal_unit("logs", "e") == "rad"


@pytest.mark.parametrize("declare, match", [
    ((Signal("e", (), "rad", "e"), Signal("f", (), "rad", "f")), "'f' is declared but not"),
    ((Signal("e", (3,), "rad", "e"),), r"declared of shape \(3,\) but recorded of shape \(\)"),
])
def test_a_declared_signal_missing_or_of_another_shape_fails_the_run(declare, match):
    with pytest.raises(SimulationError, match=match) as err:
        simulate(_Osc(), _PD(declare=declare), t_end=0.005, x0=[1.0, 0.0])
    assert isinstance(err.value, ShapeError)
    assert err.value.component == "signal declarations"
    assert len(err.value.partial_result) == 5


def test_a_malformed_declaration_is_refused_before_the_run():
    with pytest.raises(ParameterError, match="Signal"):
        simulate(_Osc(), _PD(declare=("e",)), t_end=0.005, x0=[1.0, 0.0])
    with pytest.raises(ParameterError, match="twice"):
        simulate(_Osc(), _PD(declare=(Signal("e", (), "1", "e"),) * 2), t_end=0.005,
                 x0=[1.0, 0.0])


# ------------------------------------------------------------------ (c) save and load
def test_save_load_keeps_the_declarations(runs, tmp_path):
    for name in ("ch3-FTC", "ch4-case2-Proposed", "ch5-DCC", "arm"):
        res = runs[name][2]
        back = SimResult.load(res.save(tmp_path / name))
        assert back.signals == res.signals
        assert back.signals.find("joint_reference") == res.signals.find("joint_reference")
    res = simulate(_Osc(declare=False), _PD(), t_end=0.005, x0=[1.0, 0.0])
    assert SimResult.load(res.save(tmp_path / "free")).signals == res.signals


def _rewrite_meta(path, edit):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    md = json.loads(arrays["__meta__"].tobytes().decode())
    edit(md)
    arrays["__meta__"] = np.frombuffer(json.dumps(md).encode(), dtype=np.uint8)
    np.savez(path, **arrays)


def test_an_old_file_loads_without_declarations_and_a_damaged_one_is_refused(runs, tmp_path):
    res = runs["ch4-case1-Proposed"][2]
    p = res.save(tmp_path / "old")

    def to_v2(md):
        md["format_version"] = 2
        del md["signals"]
    _rewrite_meta(p, to_v2)
    old = SimResult.load(p)
    assert old.signals is None and old.logs.keys() == res.logs.keys()
    from hydrobs.viz.overlays import read_overlays
    assert read_overlays(old, nq=2, joint_names=["hfe", "kfe"]).force_est is None

    p = res.save(tmp_path / "bad")

    def wrong_shape(md):
        for s in md["signals"]["logs"]:
            if s["name"] == "F_c_hat":
                s["shape"] = [5]
    _rewrite_meta(p, wrong_shape)
    with pytest.raises(ParameterError, match="F_c_hat"):
        SimResult.load(p)
    p = res.save(tmp_path / "nosig")

    def no_field(md):
        del md["signals"]
    _rewrite_meta(p, no_field)
    with pytest.raises(ParameterError, match="no 'signals' field"):
        SimResult.load(p)
    assert zipfile.is_zipfile(p)


# ------------------------------------------------------------------ (d) the viewer by role
def _hand_run(logs, truth, signals):
    n = 50
    t = np.arange(n) * 1e-3
    q = np.stack([-0.2 + 0.1 * t, 1.4 + 0.1 * t], axis=1)
    x = np.hstack([q, np.zeros_like(q)])
    return SimResult(t=t, x=x, u=np.zeros((n, 2)), u_cmd=np.zeros((n, 2)), logs=logs,
                     truth=truth, labels={"x": ["q1", "q2", "v1", "v2"], "u": ["u1", "u2"]},
                     meta={"robot": "hyq_leg",
                           "target_surface": {"point": [0.0, -0.6], "angle": 0.0}},
                     t_final=float(t[-1]), signals=signals)


def test_overlays_are_found_by_declared_role_whatever_the_names():
    from hydrobs.viz.overlays import read_overlays
    n = 50
    flag = np.zeros(n)
    flag[30:] = 1.0
    leak = np.zeros((n, 2))
    leak[10:, 1] = 1e-12
    logs = {"Fhat": np.ones((n, 2)), "qref": np.zeros((n, 2)), "pref": np.ones((n, 3)),
            "band": np.full(n, 0.02), "alarm_now": flag}
    truth = {"force_on_foot": 2.0 * np.ones((n, 2)), "leak": leak}
    sig = SignalSet(
        logs=(Signal("Fhat", (2,), "N", "F", role="contact_force_estimate"),
              Signal("qref", (2,), "rad", "q", role="joint_reference"),
              Signal("pref", (3,), "m", "p", role="task_reference"),
              Signal("band", (), "m", "k", role="contour_bound"),
              Signal("alarm_now", (), "1", "s", role="fault_detection")),
        truth=(Signal("force_on_foot", (2,), "N", "F", role="contact_force"),
               Signal("leak", (2,), "m^3/(s Pa^0.5)", "C", role="leakage")))
    ov = read_overlays(_hand_run(logs, truth, sig), nq=2, joint_names=["hfe", "kfe"])
    assert set(ov.names()) == {"surface", "band", "force_true", "force_est", "q_ref", "p_ref",
                               "faults"}
    np.testing.assert_array_equal(ov.force_true, truth["force_on_foot"])
    np.testing.assert_array_equal(ov.p_ref, np.ones((n, 2)))
    assert np.all(ov.band == 0.02)
    (f,) = ov.faults
    assert f.joint == 1 and f.onset == pytest.approx(0.010) and f.detected == pytest.approx(0.030)


def test_the_old_alias_keys_without_declarations_give_no_overlay():
    from hydrobs.viz.overlays import read_overlays
    n = 50
    logs = {k: np.ones((n, 2)) for k in ("F_c_hat", "F_hat", "q_d", "qd", "p_d", "r_d")}
    logs.update(k_n=np.full(n, 0.02), fault_detected=np.ones(n), s=np.ones((n, 2)))
    truth = {"F_c": np.ones((n, 2)), "F_ext": np.ones((n, 2)), "C_t": np.ones((n, 2))}
    for sig in (None, SignalSet()):
        ov = read_overlays(_hand_run(logs, truth, sig), nq=2, joint_names=["hfe", "kfe"])
        assert ov.names() == ["surface"]         # from meta only


def test_no_alias_table_is_left_in_the_viewer():
    import hydrobs.viz.overlays as ov
    for name in ("TRUE_FORCE_KEYS", "EST_FORCE_KEYS", "JOINT_REF_KEYS", "TASK_REF_KEYS",
                 "BAND_KEYS", "DETECTION_KEYS", "LEAKAGE_KEYS", "_BINARY_ONLY"):
        assert not hasattr(ov, name)


def test_signal_set_json_roundtrip_and_lookups():
    s = SignalSet(logs=(Signal("z1", (2,), "rad", "z_1", role="tracking_error"),),
                  truth=(), undeclared={"measurements": ("q",)})
    assert SignalSet.from_dict(json.loads(json.dumps(s.as_dict()))) == s
    assert s.declared("truth") and not s.declared("inputs")
    assert s.by_role("tracking_error") == [("logs", s.logs[0])]
    assert s.unit("z1") == "rad" and s.unit("q") == "?"
    with pytest.raises(KeyError):
        s.by_role("speed")
    assert set(GROUPS) == {"inputs", "measurements", "truth", "logs"}


def test_controllers_declare_through_their_module_functions():
    from hydrobs.control.admittance import admittance_log_signals
    from hydrobs.control.backstepping_ftc import LOG_KEYS, ftc_log_signals
    from hydrobs.control.contouring_blf import contouring_log_signals
    from hydrobs.control.pd_ccc import PDCCC_LOG_SIGNALS
    assert [s.name for s in ftc_log_signals(2)] == list(LOG_KEYS)
    assert all(s.shape == (3,) for s in ftc_log_signals(3))
    assert PARTS["ch3-BC2"]()[1].log_signals == ftc_log_signals(2)
    assert PARTS["ch4-case1-ESOC"]()[1].log_signals == admittance_log_signals(2)
    assert PARTS["ch5-DCC"]()[1].log_signals == contouring_log_signals()
    assert PARTS["ch5-PD-CCC"]()[1].log_signals == PDCCC_LOG_SIGNALS


def test_a_subclass_overriding_a_method_without_declaring_again_is_undeclared():
    class Declared(_Osc):
        measurement_signals = (Signal("q", (1,), "rad", "q"),)

    class Other(Declared):
        def measure(self, t, x):
            return {"q": np.array(x[:1]), "angle": np.array(x[:1])}

    class OtherDeclared(Other):
        measurement_signals = (Signal("q", (1,), "rad", "q"), Signal("angle", (1,), "rad", "q"))

    class Plain(Declared):       # inherits the declaration and the method it describes
        pass

    assert SignalSet.of(Declared(declare=False), _PD()).measurements is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(Other(declare=False), _PD(), t_end=0.003, x0=[1.0, 0.0])
    assert res.signals.measurements is None
    assert res.signals.undeclared["measurements"] == ("q", "angle")
    s = SignalSet.of(OtherDeclared(declare=False), _PD())
    assert s.measurements == OtherDeclared.measurement_signals
    assert SignalSet.of(Plain(declare=False), _PD()).measurements == \
        Declared.measurement_signals
