"""Run builders: one set of parameter values -> (plant, controller, x0, simulation options).

A :class:`RunBuilder` declares its parameters (:class:`~hydrobs.sweep.params.Param`, with
units and valid ranges, so that a spec is checked before any run), its default metric sets
and how it builds one run. Builders are named in a spec either by a short name of
:data:`BUILDERS` (the chapter cases below) or as ``"package.module:attribute"``: a
:class:`RunBuilder`, or any function ``fn(params) -> (plant, controller, x0, options)``
(``options`` = keyword arguments of :func:`hydrobs.sim.simulate`: ``t_end``, ``dt_plant``,
``dt_ctrl``, ``meta``, ...; ``fn`` may also take a keyword ``seed``). Decorate such a function
with :func:`builder` to declare its parameters; an undeclared function accepts any names.

Chapter builders (true plant built from modified parameter objects, ``dataclasses.replace``
on the thesis presets; the controllers keep their nominal models):

``ch3``
    The hydraulic HyQ leg under FTC / BC2 / BCA (:mod:`hydrobs.scenarios.ch3`). True-plant
    bulk modulus, supply and return pressure, laminar leakage, fault sizes, onsets and growth
    rate, joint and cylinder friction, foot load, payload at the foot and the matched
    disturbance's size; gains, observer bandwidths, Levant bounds, controller period,
    detection thresholds. Thresholds left unset are calibrated once per sweep (per distinct
    controller settings) on the NOMINAL plant with :func:`hydrobs.scenarios.ch3.
    calibrate_thresholds`, as an engineer sets them before the plant varies; the values used
    are recorded in every row (``rho1``, ``rho2``).
``ch5``
    The mini excavator's contouring controllers (:mod:`hydrobs.scenarios.ch5`): tip-load size
    (factor on the case's F_d), load onset, arm speed, ESO bandwidth, start offset, damping.
``ch2``
    The chapter-2 observers on the torque-driven arm (:mod:`hydrobs.scenarios.ch2`): one
    observer (ESO, ESMO or SMO) at bandwidth ``omega`` and controller period ``dt_ctrl``,
    payload and disturbance sizes; computed-torque tracking as in ch2 (true velocity in the
    loop), optionally compensating the estimated disturbance (``feedback = "disturbance"``).
    An observer whose discretization is unstable at (omega, dt_ctrl) is refused by its own
    check: that run is a "failed" row naming the largest stable bandwidth.

Derived defaults (``None`` in the tables) are resolved in the worker; the values a run used
are returned in :attr:`RunSetup.resolved` and stored with its row.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from .params import Param, SpecError

__all__ = ["RunSetup", "RunBuilder", "builder", "resolve_builder", "BUILDERS",
           "ObserverTracking"]


class RunSetup(NamedTuple):
    """What a builder returns for one run.

    ``options`` are keyword arguments of :func:`hydrobs.sim.simulate` (``t_end`` required);
    ``finalize(result) -> result`` may add truth signals the metrics need (computed from the
    true plant after the run, never seen by the controller); ``resolved`` holds the values of
    derived parameters that the run used (stored with its row)."""

    plant: Any
    controller: Any
    x0: Any
    options: dict
    finalize: Callable | None = None
    resolved: dict = {}


@dataclass(frozen=True)
class RunBuilder:
    """A named run builder (module docstring).

    Attributes
    ----------
    name : str
        Short name (recorded in every row).
    make : callable
        ``make(params: dict, seed: int, context: dict | None) -> RunSetup`` with ``params``
        the full parameter dict (defaults filled in).
    params : callable or None
        ``params() -> {name: Param}`` (built lazily: defaults may come from heavier modules);
        None for a builder whose names cannot be checked.
    metrics : tuple of str
        Default metric sets (:mod:`hydrobs.sweep.metrics`).
    check : callable, optional
        ``check(params)`` on the full parameters of one point; raises ParameterError for a
        combination that cannot run (called for every point before any run).
    context_key : callable, optional
        ``context_key(params) -> dict | None``: the parameters a shared, once-per-sweep
        computation depends on (None: this run needs none).
    prepare : callable, optional
        ``prepare(key_params) -> dict`` (JSON-able): that computation (e.g. a calibration);
        its result is passed to ``make`` as ``context``.
    doc : str
        One paragraph for ``--list``-style help.
    """

    name: str
    make: Callable
    params: Callable[[], Mapping[str, Param]] | None = None
    metrics: tuple = ("basic",)
    check: Callable | None = None
    context_key: Callable | None = None
    prepare: Callable | None = None
    doc: str = ""

    def table(self) -> Mapping[str, Param] | None:
        return None if self.params is None else self.params()

    def full_params(self, given: Mapping[str, Any]) -> dict:
        """``given`` with every other declared parameter at its default."""
        t = self.table()
        if t is None:
            return dict(given)
        out = {k: p.default for k, p in t.items()}
        out.update(given)
        return out


def builder(params: Mapping[str, Any] | None = None, *, name: str | None = None,
            metrics=("basic",)):
    """Decorator declaring the parameters of a user build function ``fn(params[, seed])``:
    ``params`` maps each name to a :class:`Param` or to a default value (a float, int, bool
    or str; its kind is taken from it)."""
    def wrap(fn):
        table = {}
        for k, v in (params or {}).items():
            if isinstance(v, Param):
                table[k] = v
            elif isinstance(v, bool):
                table[k] = Param(v, "bool")
            elif isinstance(v, int):
                table[k] = Param(v, "int")
            elif isinstance(v, float):
                table[k] = Param(v, "float")
            elif isinstance(v, str):
                table[k] = Param(v, "str")
            else:
                raise SpecError(f"builder parameter {k!r}: give a Param or a number, bool or "
                                f"string default, got {v!r}")
        fn.sweep_params = table
        fn.sweep_name = name or getattr(fn, "__name__", "user")
        fn.sweep_metrics = tuple(metrics)
        return fn
    return wrap


def _from_function(fn, ref: str) -> RunBuilder:
    table = getattr(fn, "sweep_params", None)
    try:
        takes_seed = "seed" in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        takes_seed = False

    def make(params, seed, context):
        out = fn(dict(params), seed=seed) if takes_seed else fn(dict(params))
        if isinstance(out, RunSetup):
            return out
        if isinstance(out, tuple) and len(out) in (4, 5):
            return RunSetup(*out)
        raise SpecError(f"builder {ref} returned {type(out).__name__}; return (plant, "
                        f"controller, x0, options) or a hydrobs.sweep.RunSetup")
    return RunBuilder(getattr(fn, "sweep_name", ref), make,
                      params=(lambda: table) if table is not None else None,
                      metrics=getattr(fn, "sweep_metrics", ("basic",)))


def import_reference(ref: str, what: str, kind: str):
    """The object a ``"package.module:attribute"`` reference names (the attribute a dotted
    path inside the module); SpecError starting with ``what`` (the spec entry) when the
    module cannot be imported or has no such ``kind`` (e.g. "attribute", "function")."""
    mod, _, attr = ref.partition(":")
    try:
        obj = importlib.import_module(mod)
    except ImportError as exc:
        raise SpecError(f"{what}: cannot import {mod!r} ({exc})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise SpecError(f"{what}: {mod!r} has no {kind} {attr!r}")
        obj = getattr(obj, part)
    return obj


@functools.lru_cache(maxsize=None)
def resolve_builder(ref: str) -> RunBuilder:
    """The builder named ``ref`` (a key of :data:`BUILDERS` or ``"module:attribute"``)."""
    if ref in BUILDERS:
        return BUILDERS[ref]
    if ":" not in ref:
        raise SpecError(f"builder = {ref!r} is not known; use one of {sorted(BUILDERS)} or "
                        f"'package.module:function'")
    obj = import_reference(ref, f"builder = {ref!r}", "attribute")
    if isinstance(obj, RunBuilder):
        return obj
    if callable(obj):
        return _from_function(obj, ref)
    raise SpecError(f"builder = {ref!r} is a {type(obj).__name__}; it must be a RunBuilder or "
                    f"a function params -> (plant, controller, x0, options)")


# ============================================================================ shared helpers
@functools.lru_cache(maxsize=None)
# ============================================================================ sensors
def _sensor_params(pressures: bool = False) -> dict:
    """The sensor settings a chapter builder takes (:mod:`hydrobs.sim.sensors`); at their
    defaults the run measures perfectly, bit for bit as without the sensor layer."""
    F = "float"
    out = {
        "encoder_bits": Param(None, "int", "bit", "joint-angle encoders of 2^bits counts per "
                              "revolution, step 2 pi / 2^bits (None: exact angles)", 4, 32),
        "encoder_noise": Param(0.0, F, "rad", "white-noise std on the measured joint angles",
                               0.0, 1.0),
        "sensor_delay": Param(0, "int", "", "transport delay of the measured angles"
                              + (" and pressures" if pressures else "")
                              + ", in whole controller periods", 0, 1000),
    }
    if pressures:
        out["pressure_noise"] = Param(0.0, F, "Pa", "white-noise std on the measured chamber "
                                      "pressures", 0.0, 1e7)
        out["pressure_bias"] = Param(0.0, F, "Pa", "offset on both measured chamber pressures",
                                     -1e7, 1e7)
    return out


def _sensors(p: Mapping[str, Any], seed: int):
    """The :class:`hydrobs.sim.SensorSet` of a point's sensor settings (noise seeded with the
    run's own seed), or None when all are at their defaults (exact measurements)."""
    from ..sim import Sensor, SensorSet
    bits, delay = p["encoder_bits"], p["sensor_delay"]
    pn, pb = p.get("pressure_noise", 0.0), p.get("pressure_bias", 0.0)
    if bits is None and p["encoder_noise"] == 0.0 and delay == 0 and pn == 0.0 and pb == 0.0:
        return None
    step = 0.0 if bits is None else 2.0 * np.pi / 2 ** bits
    sensors = {"q": Sensor(noise_std=p["encoder_noise"], step=step, delay=delay,
                           source="sweep: encoder_bits, encoder_noise, sensor_delay")}
    if "pressure_noise" in p:
        for k in ("P1", "P2"):
            sensors[k] = Sensor(noise_std=pn, bias=pb, delay=delay,
                                source="sweep: pressure_noise, pressure_bias, sensor_delay")
    return SensorSet(sensors, seed=seed)


def _robot(name: str):
    """The nominal robot of this process (loaded once; plants and controllers make their own
    ``pin.Data``)."""
    import hydrobs
    return hydrobs.load_robot(name)


def _window(w) -> tuple:
    return (float(w[0]), float(w[1]))


# ============================================================================ chapter 3
@functools.lru_cache(maxsize=None)
def _ch3_params() -> dict:
    from ..actuators import presets
    from ..control.backstepping_ftc import BacksteppingFTCGains, DifferentiatorSettings
    from ..scenarios import ch3
    g, dset = BacksteppingFTCGains(), DifferentiatorSettings()
    valve, fluid = presets.hyq_valve(3), presets.hyq_fluid()
    jf, cf = presets.hyq_joint_friction(), presets.hyq_cylinder_friction(3)
    cases = ("quick",) + tuple(ch3.CASES)
    F = "float"
    return {
        "controller": Param("FTC", "str", doc="FTC (proposed), BC2 or BCA (sec. 3.5.2)",
                            choices=tuple(ch3.CONTROLLERS)),
        "case": Param("quick", "str", doc="base case for the horizon, onsets, fault sizes, "
                      "windows (quick = ch3.QUICK_CASE)", choices=cases),
        "t_end": Param(None, F, "s", "horizon (derived: the case's)", 1e-3, 1e4),
        "onset1": Param(None, F, "s", "onset of the HFE leakage fault (derived: case)", 0.0, 1e4),
        "onset2": Param(None, F, "s", "onset of the KFE leakage fault (derived: case)", 0.0, 1e4),
        "C_t1": Param(None, F, "m^3/(s sqrt(Pa))", "final HFE fault coefficient (derived: "
                      "case)", 0.0, 1e-5),
        "C_t2": Param(None, F, "m^3/(s sqrt(Pa))", "final KFE fault coefficient (derived: "
                      "case)", 0.0, 1e-5),
        "leak_scale": Param(1.0, F, "", "factor on both final fault coefficients", 0.0, 1e3),
        "leak_rate": Param(None, F, "1/s", "fault growth rate of C_t(t) (derived: case)",
                           1e-6, 1e6),
        "healthy_window": Param(None, "window", "s", "healthy metric window (derived: case)",
                                0.0, 1e4),
        "faulty_window": Param(None, "window", "s", "faulty metric window (derived: case)",
                               0.0, 1e4),
        "beta_e": Param(fluid.beta_e, F, "Pa", "true bulk modulus", 1e7, 1e10),
        "P_s": Param(valve.P_s, F, "Pa", "true supply pressure", 1e5, 1e8),
        "P_r": Param(valve.P_r, F, "Pa", "true return pressure", 0.0, 1e7),
        "C0": Param(presets.HYQ_C0, F, "m^3/(s Pa)", "true laminar leakage coefficient",
                    0.0, 1e-9),
        "joint_viscous": Param(jf.d_v, F, "N m s/rad", "true joint viscous friction", 0.0, 1e4),
        "joint_coulomb": Param(jf.d_c, F, "N m", "true joint Coulomb friction", 0.0, 1e4),
        "cyl_viscous": Param(cf.d_v, F, "N s/m", "true cylinder viscous friction", 0.0, 1e6),
        "cyl_coulomb": Param(cf.d_c, F, "N", "true cylinder Coulomb friction", 0.0, 1e5),
        "foot_load_x": Param(None, F, "N", "final foot load F_d,x (derived: thesis)", -1e4, 1e4),
        "foot_load_y": Param(None, F, "N", "final foot load F_d,y (derived: thesis)", -1e4, 1e4),
        "foot_load_rate": Param(None, F, "1/s", "rise rate of the foot load (derived: thesis)",
                                1e-6, 1e6),
        "payload": Param(0.0, F, "kg", "unmodelled point mass at the foot", 0.0, 100.0),
        "matched_scale": Param(1.0, F, "", "factor on the matched disturbance", 0.0, 1e3),
        "matched_reading": Param(ch3.MATCHED_READING, "str", doc="where the printed matched "
                                 "disturbance enters (ch3.MATCHED_READINGS)",
                                 choices=tuple(ch3.MATCHED_READINGS)),
        "k_1": Param(g.k_1, F, "1/s", "backstepping gain (3.35)", 1e-6, 1e6),
        "k_2": Param(g.k_2, F, "1/s", "backstepping gain (3.37)", 1e-6, 1e6),
        "k_3": Param(g.k_3, F, "1/s", "backstepping gain (3.39)", 1e-6, 1e6),
        "omega_e1": Param(g.omega_e1, F, "rad/s", "mismatched observer bandwidth (3.19)",
                          1e-3, 1e6),
        "omega_e2": Param(g.omega_e2, F, "rad/s", "matched observer bandwidth (3.22)",
                          1e-3, 1e6),
        "Gamma": Param(g.Gamma, F, "", "identification gain (3.25)", 1e-60, 1.0),
        "L_q": Param(dset.L_q, F, "rad/s^3", "Levant bound on q", 1e-6, 1e12),
        "L_x3": Param(dset.L_x3, F, "N/s^2", "Levant bound on x_3", 1e-6, 1e15),
        "dt_ctrl": Param(ch3.DT_CTRL, F, "s", "controller period (a multiple of the 1e-4 s "
                         "plant step)", ch3.DT_PLANT, 0.1),
        "t_arm": Param(ch3.T_ARM, F, "s", "fault detection armed from", 0.0, 1e4),
        "rho1": Param(None, F, "N/s", "HFE detection threshold (derived: calibrated)", 0.0,
                      1e12),
        "rho2": Param(None, F, "N/s", "KFE detection threshold (derived: calibrated)", 0.0,
                      1e12),
        "rho_margin": Param(ch3.RHO_MARGIN, F, "", "threshold margin of the calibration",
                            1.0, 100.0),
        "calibration_t": Param(None, F, "s", "calibration horizon (derived: 3 s for quick, "
                               "ch3.CALIBRATION_T otherwise)", 0.01, 1e3),
        **_sensor_params(pressures=True),
    }


def _ch3_base(p: Mapping[str, Any]):
    from ..scenarios import ch3
    return ch3.QUICK_CASE if p["case"] == "quick" else ch3.CASES[p["case"]]


def _ch3_base_C(p: Mapping[str, Any]) -> tuple[float, float]:
    """Final fault coefficients before ``leak_scale``."""
    base = _ch3_base(p)
    return (float(base.C_final[0] if p["C_t1"] is None else p["C_t1"]),
            float(base.C_final[1] if p["C_t2"] is None else p["C_t2"]))


def _ch3_case(p: Mapping[str, Any]):
    """The Ch3Case of a point: the base case with the point's horizon, onsets, sizes, rate
    and windows."""
    base = _ch3_base(p)
    C = _ch3_base_C(p)
    return replace(
        base, name=f"sweep-{base.name}",
        t_end=base.t_end if p["t_end"] is None else float(p["t_end"]),
        onsets=(base.onsets[0] if p["onset1"] is None else float(p["onset1"]),
                base.onsets[1] if p["onset2"] is None else float(p["onset2"])),
        C_final=(C[0] * p["leak_scale"], C[1] * p["leak_scale"]),
        rate=base.rate if p["leak_rate"] is None else float(p["leak_rate"]),
        windows={"healthy": _window(p["healthy_window"] or base.windows["healthy"]),
                 "faulty": _window(p["faulty_window"] or base.windows["faulty"])})


def _ch3_calibration_t(p) -> float:
    from ..scenarios import ch3
    if p["calibration_t"] is not None:
        return float(p["calibration_t"])
    return ch3.QUICK_CALIBRATION_T if p["case"] == "quick" else ch3.CALIBRATION_T


def _ch3_gains(p):
    from ..control.backstepping_ftc import BacksteppingFTCGains
    return BacksteppingFTCGains(k_1=p["k_1"], k_2=p["k_2"], k_3=p["k_3"],
                                omega_e1=p["omega_e1"], omega_e2=p["omega_e2"],
                                Gamma=p["Gamma"])


def _ch3_check(p: Mapping[str, Any]) -> None:
    from ..errors import ParameterError
    from ..scenarios import ch3
    case = _ch3_case(p)
    for w, (t0, t1) in case.windows.items():
        if t1 > case.t_end:
            raise ParameterError(f"{w}_window = [{t0:g}, {t1:g}] s ends after t_end = "
                                 f"{case.t_end:g} s; the metrics need samples in it")
    ratio = p["dt_ctrl"] / ch3.DT_PLANT
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ParameterError(f"dt_ctrl = {p['dt_ctrl']:g} s must be a whole multiple of the "
                             f"plant step {ch3.DT_PLANT:g} s")
    if p["controller"] == "FTC" and (p["rho1"] is None or p["rho2"] is None):
        t_cal = _ch3_calibration_t(p)
        if not p["t_arm"] < t_cal:
            raise ParameterError(f"t_arm = {p['t_arm']:g} s must be before the end of the "
                                 f"calibration run, calibration_t = {t_cal:g} s")
    _ch3_gains(p)


def _ch3_context_key(p: Mapping[str, Any]) -> dict | None:
    if p["controller"] != "FTC" or (p["rho1"] is not None and p["rho2"] is not None):
        return None
    return {"calibration_t": _ch3_calibration_t(p), "t_arm": float(p["t_arm"]),
            "rho_margin": float(p["rho_margin"]), "dt_ctrl": float(p["dt_ctrl"]),
            **{k: float(p[k]) for k in ("k_1", "k_2", "k_3", "omega_e1", "omega_e2", "Gamma")}}


def _ch3_prepare(key: Mapping[str, Any]) -> dict:
    """Thresholds calibrated on the nominal plant (module docstring)."""
    from ..scenarios import ch3
    rho, info = ch3.calibrate_thresholds(
        _robot("hyq_leg"), t_end=key["calibration_t"], t_arm=key["t_arm"],
        margin=key["rho_margin"], dt=key["dt_ctrl"], gains=_ch3_gains(key))
    run = info.pop("run")
    return {"rho": [float(r) for r in rho], "calibration": info,
            "calibration_status": run.status}


@functools.lru_cache(maxsize=None)
def _ch3_thesis_signals(matched_reading: str) -> dict:
    """The foot load and matched disturbance of the thesis plant (under ``matched_reading``),
    read from the chapter's own build (``HydraulicLeg.params()``), so that the sweep's plant
    starts from the same values. Built once per reading and process (a plant each time);
    callers only read it."""
    from ..scenarios import ch3
    d = ch3.build_plant(_robot("hyq_leg"), None, faults=False,
                        matched_reading=matched_reading).params()
    return {"foot_force": d["foot_force"], "matched_disturbance": d["matched_disturbance"]}


def _ch3_plant(robot, case, p: Mapping[str, Any]):
    """The true chapter-3 plant with the point's parameters."""
    from ..actuators import presets
    from ..plants.hydraulic_leg import HydraulicLeg, MatchedDisturbance
    from ..timesignals import Onset
    sig = _ch3_thesis_signals(p["matched_reading"])
    act = presets.hyq_actuators(3)
    act = replace(act, fluid=replace(act.fluid, beta_e=p["beta_e"]),
                  valves=tuple(replace(v, P_s=p["P_s"], P_r=p["P_r"]) for v in act.valves),
                  C0=p["C0"])
    jf = replace(presets.hyq_joint_friction(), d_c=p["joint_coulomb"], d_v=p["joint_viscous"])
    cf = replace(presets.hyq_cylinder_friction(3), d_c=p["cyl_coulomb"], d_v=p["cyl_viscous"])
    ff = sig["foot_force"]
    foot = Onset((p["foot_load_x"], p["foot_load_y"]), rate=p["foot_load_rate"],
                  t_on=ff["t_on"], t_off=float(ff["t_off"]))
    md = sig["matched_disturbance"]
    matched = None
    if p["matched_scale"] > 0.0:
        matched = MatchedDisturbance(tuple((a * p["matched_scale"], w, ph)
                                           for a, w, ph in md["terms"]),
                                     w1_gain=tuple(md["w1_gain"]), w2_gain=tuple(md["w2_gain"]))
    leak = tuple(Onset(C, t_on=on, rate=case.rate) for on, C in zip(case.onsets, case.C_final))
    true_robot = robot
    if p["payload"] > 0.0:
        from ..scenarios.ch2 import with_payload
        true_robot = with_payload(robot, p["payload"])
    return HydraulicLeg(true_robot, act, cylinder_friction=cf, joint_friction=jf,
                        foot_force=foot, matched_disturbance=matched, leakage=leak)


def _ch3_make(p: dict, seed: int, context: dict | None) -> RunSetup:
    from ..control.backstepping_ftc import DifferentiatorSettings
    from ..scenarios import ch3
    p = dict(p)
    ff = _ch3_thesis_signals(p["matched_reading"])["foot_force"]
    for k, v in (("foot_load_x", ff["amplitude"][0]), ("foot_load_y", ff["amplitude"][1]),
                 ("foot_load_rate", ff["rate"])):
        if p[k] is None:
            p[k] = float(v)
    robot = _robot("hyq_leg")
    case = _ch3_case(p)
    plant = _ch3_plant(robot, case, p)
    mode = p["controller"]
    rho = None
    if mode == "FTC":
        if p["rho1"] is not None and p["rho2"] is not None:
            rho = [float(p["rho1"]), float(p["rho2"])]
        else:
            rho = list(context["rho"])
    diff = replace(DifferentiatorSettings(), L_q=p["L_q"], L_x3=p["L_x3"])
    ctrl = ch3.build_controller(robot, mode, rho=rho, gains=_ch3_gains(p), dt=p["dt_ctrl"],
                                t_arm=p["t_arm"], differentiators=diff)
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    case_d = {"t_end": case.t_end, "onsets": list(case.onsets), "C_final": list(case.C_final),
              "rate": case.rate, "windows": {k: list(v) for k, v in case.windows.items()}}
    meta = {"ch3_case": case_d, "controller": mode}
    resolved = {"t_end": case.t_end, "onset1": case.onsets[0], "onset2": case.onsets[1],
                "C_t1": _ch3_base_C(p)[0], "C_t2": _ch3_base_C(p)[1],
                "leak_rate": case.rate, "healthy_window": list(case.windows["healthy"]),
                "faulty_window": list(case.windows["faulty"]),
                "foot_load_x": p["foot_load_x"], "foot_load_y": p["foot_load_y"],
                "foot_load_rate": p["foot_load_rate"],
                "rho1": None if rho is None else rho[0], "rho2": None if rho is None else rho[1]}
    opts = {"t_end": case.t_end, "dt_plant": ch3.DT_PLANT, "dt_ctrl": p["dt_ctrl"],
            "name": f"sweep-ch3-{mode}", "meta": meta, "sensors": _sensors(p, seed)}
    return RunSetup(plant, ctrl, x0, opts, None, resolved)


CH3 = RunBuilder("ch3", _ch3_make, params=_ch3_params, metrics=("ch3", "basic"),
                 check=_ch3_check, context_key=_ch3_context_key, prepare=_ch3_prepare,
                 doc="chapter 3: FTC / BC2 / BCA on the hydraulic HyQ leg with leakage faults")


# ============================================================================ chapter 5
@functools.lru_cache(maxsize=None)
def _ch5_params() -> dict:
    from ..control.pd_ccc import PDCCC_FORMS
    from ..scenarios import ch5
    F = "float"
    return {
        "case": Param("case1", "str", doc="surface case (5.5.3)", choices=tuple(ch5.CASES)),
        "controller": Param("Proposed controller", "str", doc="contouring controller",
                            choices=tuple(ch5.CONTROLLERS)),
        "load_scale": Param(1.0, F, "", "factor on the case's tip load F_d", 0.0, 100.0),
        "onset": Param(None, F, "s", "tip-load onset (derived: the case's 2.5 s)", 0.0, 1e3),
        "arm_speed": Param(ch5.ARM_SPEED, F, "rad/s", "arm joystick speed after 1 s", 0.0, 2.0),
        "t_end": Param(None, F, "s", "horizon (derived: the case's 5 s)", 1e-3, 1e3),
        "omega_e": Param(200.0, F, "rad/s", "ESO bandwidth (Proposed, ESO-DCC)", 1e-3, 1e5),
        "pdccc_form": Param("torque", "str", doc="PD-CCC's output (5.40) as joint torques or "
                            "as cylinder forces (pd_ccc.PDCCC_FORMS)",
                            choices=tuple(PDCCC_FORMS)),
        "dt_ctrl": Param(1e-3, F, "s", "controller period (a multiple of the 1e-4 s plant "
                         "step)", 1e-4, 0.1),
        "eps_n0": Param(ch5.EPS_N0, F, "m", "initial normal offset of the tip", -0.5, 0.5),
        "damping_scale": Param(1.0, F, "", "factor on the plant's cylinder damping", 0.0,
                               1e3),
        **_sensor_params(),
    }


def _ch5_setup(p):
    """The case with the point's reference and horizon; the plant is rebuilt with the
    point's load and damping."""
    from ..actuators import presets
    from ..plants.excavator import ForceDrivenExcavator
    from ..timesignals import Onset
    from ..scenarios import ch5
    case = ch5.CASES[p["case"]]
    t_end = case.t_end if p["t_end"] is None else float(p["t_end"])
    onset = case.onset if p["onset"] is None else float(p["onset"])
    setup = ch5.build_case(p["case"], eps_n0=p["eps_n0"], arm_speed=p["arm_speed"],
                           t_end=t_end, load=False)
    F_d = tuple(p["load_scale"] * f for f in case.F_d)
    damping = tuple(p["damping_scale"] * d for d in ch5.DAMPING)
    plant = ForceDrivenExcavator(setup.robot, setup.linkage, damping=damping,
                                 force_limits=presets.EXCAVATOR_FORCE_LIMITS,
                                 load=Onset(F_d, t_on=onset) if p["load_scale"] > 0 else None)
    meta = dict(setup.meta, F_d=list(F_d), onset=onset, damping=list(damping))
    return replace(setup, plant=plant, meta=meta), t_end, onset


def _ch5_check(p) -> None:
    _, _, onset = _ch5_setup(p)


def _ch5_make(p: dict, seed: int, context) -> RunSetup:
    from ..scenarios import ch5
    setup, t_end, onset = _ch5_setup(p)
    ctrl = ch5.make_controller(setup, p["controller"], dt=p["dt_ctrl"], omega_e=p["omega_e"],
                               pdccc_form=p["pdccc_form"])
    meta = dict(setup.meta, controller=p["controller"])
    opts = {"t_end": t_end, "dt_plant": 1e-4, "dt_ctrl": p["dt_ctrl"],
            "name": f"sweep-ch5-{p['case']}-{p['controller']}", "meta": meta,
            "sensors": _sensors(p, seed)}
    return RunSetup(setup.plant, ctrl, setup.x0, opts, None, {"t_end": t_end, "onset": onset})


CH5 = RunBuilder("ch5", _ch5_make, params=_ch5_params, metrics=("ch5", "basic"),
                 check=_ch5_check,
                 doc="chapter 5: contouring control of the mini excavator (bound margin)")


# ============================================================================ chapter 2
@functools.lru_cache(maxsize=None)
def _ch2_params() -> dict:
    from ..scenarios import ch2
    F = "float"
    return {
        "robot": Param("hyq_leg", "str", doc="robot case of ch2", choices=tuple(ch2.CASES)),
        "observer": Param("ESO", "str", doc="ESO (2.4), ESMO (2.12-2.13) or SMO (2.24-2.25)",
                          choices=("ESO", "ESMO", "SMO")),
        "omega": Param(ch2.OMEGA, F, "rad/s", "observer bandwidth", 1e-3, 1e6),
        "dt_ctrl": Param(ch2.DT_CTRL, F, "s", "controller and observer period (a multiple of "
                         "the 1e-4 s plant step)", ch2.DT_PLANT, 0.1),
        "method": Param("euler", "str", doc="ESO discretization",
                        choices=("euler", "rk4", "zoh")),
        "eta": Param(ch2.ETA, F, "rad/s", "switching gain (ESMO, SMO)", 1e-9, 1e6),
        "feedback": Param("none", "str", doc="none: estimation only (ch2); disturbance: "
                          "u -= tau_d_hat", choices=("none", "disturbance")),
        "t_end": Param(ch2.T_END_QUICK, F, "s", "horizon", 1e-3, 1e3),
        "payload": Param(None, F, "kg", "unmodelled point mass (derived: the case's)", 0.0,
                         100.0),
        "friction_scale": Param(1.0, F, "", "factor on the case's joint friction", 0.0, 1e3),
        "step_scale": Param(1.0, F, "", "factor on the case's torque step", 0.0, 1e3),
        "sine_scale": Param(1.0, F, "", "factor on the case's 2 Hz torque", 0.0, 1e3),
        **_sensor_params(),
    }


def _ch2_check(p) -> None:
    from ..errors import ParameterError
    from ..scenarios import ch2
    ratio = p["dt_ctrl"] / ch2.DT_PLANT
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ParameterError(f"dt_ctrl = {p['dt_ctrl']:g} s must be a whole multiple of the "
                             f"plant step {ch2.DT_PLANT:g} s")


def _ch2_observer(p, nominal):
    from ..estimation import ESMO, ESO, SMO
    if p["observer"] == "ESO":
        return ESO(nominal, omega=p["omega"], dt=p["dt_ctrl"], method=p["method"])
    if p["observer"] == "ESMO":
        return ESMO(nominal, omega=p["omega"], eta=p["eta"], eps=0.0, dt=p["dt_ctrl"])
    return SMO(nominal, omega=p["omega"], eta=p["eta"], dt=p["dt_ctrl"])


def _observer_tracking_class():
    from ..errors import NonFiniteError, SimulationDivergedError
    from ..scenarios import ch2
    from ..sim import Controller

    class _ObserverTracking(Controller):
        """Computed-torque tracking of the chapter-2 reference on the nominal model, closed on
        the measured q and the true velocity (as in :mod:`hydrobs.scenarios.ch2`), with one
        observer fed (q, u): ``u = M(q)(qdd_d + K_p (q_d - q) + K_d (qd_d - v)) + C(q, v) v +
        G(q) [- tau_d_hat]``. Logs the observer's ``v_hat`` and ``tau_d_hat`` for t_k. An
        observer whose state becomes non-finite stops the run with
        :class:`~hydrobs.errors.SimulationDivergedError` at that tick (a "diverged" row)."""

        def __init__(self, case, nominal, observer, dt: float, feedback: str) -> None:
            self.case, self.robot, self.observer, self.dt = case, nominal, observer, dt
            self.feedback = feedback
            est = {s.name: s for s in observer.estimates}
            self.log_signals = (est["v_hat"], est["tau_d_hat"])

        def reset(self, t0, y0):
            self.observer.reset(y0["q"])

        def params(self):
            return {"observer": type(self.observer).__name__, "Kp": ch2.KP, "Kd": ch2.KD,
                    "feedback": self.feedback, "dt": self.dt}

        def step(self, t, y):
            r = self.robot
            q, v = y["q"], y["v"]
            qd, vd, ad = ch2.reference(self.case, t)
            est = self.observer.current
            u = r.M(q) @ (ad + ch2.KP * (qd - q) + ch2.KD * (vd - v)) + r.nle(q, v)
            if self.feedback == "disturbance":
                u = u - est.tau_d_hat
            try:
                nxt = self.observer.update(q, u)
            except NonFiniteError as exc:
                nxt, why = None, str(exc).splitlines()[0]
            else:
                why = "" if np.all(np.isfinite(nxt.v_hat)) and np.all(
                    np.isfinite(nxt.tau_d_hat)) else "its estimate became non-finite"
            if why:
                raise SimulationDivergedError(
                    f"observer {type(self.observer).__name__} diverged at t = {t:.6g} s "
                    f"(omega = {self.observer.params.omega:g} rad/s, dt = {self.dt:g} s): "
                    f"{why}", time=float(t), subsystem="controller")
            return u, {"v_hat": est.v_hat, "tau_d_hat": est.tau_d_hat}

    return _ObserverTracking


def ObserverTracking(*args, **kwargs):
    """The chapter-2 sweep's controller (see ``_observer_tracking_class``): computed torque on
    the nominal model plus one observer; built lazily so ``import hydrobs.sweep`` stays light."""
    return _observer_tracking_class()(*args, **kwargs)


def _ch2_make(p: dict, seed: int, context) -> RunSetup:
    from ..scenarios import ch2
    base = ch2.CASES[p["robot"]]
    case = replace(base,
                   payload_kg=base.payload_kg if p["payload"] is None else float(p["payload"]),
                   coulomb=tuple(p["friction_scale"] * c for c in base.coulomb),
                   viscous=tuple(p["friction_scale"] * c for c in base.viscous),
                   step=tuple(p["step_scale"] * c for c in base.step),
                   sine=tuple(p["sine_scale"] * c for c in base.sine))
    nominal = _robot(case.robot)
    plant, _ = ch2.build_plant(case, nominal, step=True)
    ctrl = ObserverTracking(case, nominal, _ch2_observer(p, nominal), p["dt_ctrl"],
                            p["feedback"])
    q0, v0, _ = ch2.reference(case, 0.0)

    def finalize(res):
        tr = ch2.lumped_truth(res, plant, nominal) if len(res) else {
            "d": np.zeros((0, nominal.nv)), "tau_d": np.zeros((0, nominal.nv))}
        res.truth["lumped_tau_d"] = tr["tau_d"]
        res.truth["lumped_d"] = tr["d"]
        return res

    meta = {"ch2": {"t_transient": ch2.T_TRANSIENT, "t_step": ch2.T_STEP,
                    "step_window": ch2.STEP_WINDOW, "step": list(case.step)},
            "observer": p["observer"]}
    opts = {"t_end": p["t_end"], "dt_plant": ch2.DT_PLANT, "dt_ctrl": p["dt_ctrl"],
            "name": f"sweep-ch2-{p['observer']}", "meta": meta, "sensors": _sensors(p, seed)}
    return RunSetup(plant, ctrl, np.concatenate([q0, v0]), opts, finalize,
                    {"payload": case.payload_kg})


CH2 = RunBuilder("ch2", _ch2_make, params=_ch2_params, metrics=("ch2", "basic"),
                 check=_ch2_check,
                 doc="chapter 2: one observer at (omega, dt_ctrl) on the torque-driven arm")


#: the builders a spec can name by a short name
BUILDERS: dict[str, RunBuilder] = {"ch3": CH3, "ch5": CH5, "ch2": CH2}
