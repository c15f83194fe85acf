"""The chapter builders of the sweep layer: every spec parameter reaches the true plant or the
controller it names (and nothing else changes), the chapter metric sets equal the chapters'
own functions on the same run, and the example specs check."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hydrobs.sweep import BUILDERS, SpecError, SweepSpec, load_spec
from hydrobs.sweep.metrics import ch3_metrics, flatten

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "sweeps"


def _setup(name: str, **given):
    b = BUILDERS[name]
    p = b.full_params(given)
    b.check(p) if b.check else None
    ctx = b.prepare(b.context_key(p)) if b.context_key and b.context_key(p) else None
    return b.make(p, 0, ctx), p


def test_ch3_true_plant_parameters_reach_the_plant_and_only_it():
    from hydrobs.actuators import presets
    nominal, _ = _setup("ch3", rho1=1e4, rho2=1e4)
    pn = nominal.plant.params()
    assert pn["actuators"] == presets.hyq_actuators(3).to_dict()      # default = thesis
    s, _ = _setup("ch3", rho1=1e4, rho2=1e4, beta_e=1.0e9, P_s=150e5, P_r=5e5, C0=2e-15,
                  joint_viscous=7.0, joint_coulomb=0.5, cyl_viscous=60.0, cyl_coulomb=4.0,
                  foot_load_x=5.0, foot_load_y=-30.0, foot_load_rate=2.0, leak_scale=2.0,
                  onset1=1.6, onset2=1.7, leak_rate=3.0, matched_scale=0.5, payload=0.3)
    pp = s.plant.params()
    assert s.plant.actuators.beta_e == 1.0e9
    assert all(v["P_s"] == 150e5 and v["P_r"] == 5e5 for v in pp["actuators"]["valves"])
    assert pp["actuators"]["C0"] == [2e-15, 2e-15]
    assert pp["joint_friction"][0] == {"type": "TanhViscousFriction", "d_c": 0.5, "d_v": 7.0,
                                       "v_s": 1.0}
    assert pp["cylinder_friction"][1]["d_v"] == 60.0 and pp["cylinder_friction"][1]["d_c"] == 4.0
    assert pp["foot_force"]["amplitude"] == [5.0, -30.0] and pp["foot_force"]["rate"] == 2.0
    assert [t[0] for t in pp["matched_disturbance"]["terms"]] == [
        0.5 * t[0] for t in pn["matched_disturbance"]["terms"]]
    d = pp["leakage"]
    assert [x["t_on"] for x in d] == [1.6, 1.7] and [x["rate"] for x in d] == [3.0, 3.0]
    assert [x["amplitude"] for x in d] == [2 * 1.5e-9, 2 * 0.7e-9]
    m_true = sum(i.mass for i in s.plant.robot.model.inertias)
    m_nom = sum(i.mass for i in nominal.plant.robot.model.inertias)
    assert m_true == pytest.approx(m_nom + 0.3)
    # the controller keeps the nominal model
    assert s.controller.act.to_dict() == presets.hyq_actuators(3).to_dict()
    assert sum(i.mass for i in s.controller.robot.model.inertias) == pytest.approx(m_nom)
    # the static start holds the true plant's gravity and load
    assert not np.allclose(s.x0, nominal.x0)


def test_ch3_controller_parameters_reach_the_controller():
    s, _ = _setup("ch3", controller="BCA", k_1=90.0, omega_e1=120.0, omega_e2=80.0,
                  Gamma=2e-28, L_q=4000.0, dt_ctrl=2e-4)
    c = s.controller
    assert c.mode == "BCA" and c.dt == 2e-4 and s.options["dt_ctrl"] == 2e-4
    assert (c.gains.k_1, c.gains.k_2, c.gains.omega_e1, c.gains.omega_e2, c.gains.Gamma) == (
        90.0, 70.0, 120.0, 80.0, 2e-28)
    assert c.params()["levant"]["L_q"] == 4000.0 and c.params()["rho"] is None


def test_ch3_windows_after_the_horizon_fail_before_any_run():
    d = {"sweep": {"name": "x", "builder": "ch3"},
         "parameters": {"t_end": 1.0, "healthy_window": [0.2, 0.5], "faulty_window": [0.8, 1.2],
                        "rho1": 1.0, "rho2": 1.0}}
    with pytest.raises(SpecError, match=r"faulty_window = \[0.8, 1.2\] s ends after t_end = 1 s"):
        SweepSpec.from_dict(d).tasks()
    d["parameters"] = {"dt_ctrl": 1.5e-4}
    with pytest.raises(SpecError, match="whole multiple of the plant step"):
        SweepSpec.from_dict(d).tasks()


def test_ch3_metric_set_equals_the_chapter_functions():
    from hydrobs.scenarios import ch3
    from hydrobs.sim import simulate
    s, p = _setup("ch3", t_end=0.03, healthy_window=[0.005, 0.015], onset1=0.012,
                  onset2=0.014, faulty_window=[0.02, 0.03], leak_rate=1000.0, rho1=500.0,
                  rho2=500.0, t_arm=0.002)
    res = simulate(s.plant, s.controller, x0=s.x0, **s.options)
    got = ch3_metrics(res)
    case = ch3.Ch3Case("c", 0.03, (0.012, 0.014), (1.5e-9, 0.7e-9), 1000.0,
                       windows={"healthy": (0.005, 0.015), "faulty": (0.02, 0.03)})
    ours, _ = ch3.case_metrics({"FTC": res}, case)
    assert flatten({k: v for k, v in got.items() if k != "fault"}) == flatten(ours["FTC"])
    rep = ch3.fault_report(res, case)
    rep["identification"].pop("window_s")
    assert got["fault"] == rep
    # a window the run did not reach is left out, not an error
    from dataclasses import replace
    short = replace(res, t_final=0.018)
    assert "faulty" not in ch3_metrics(short)["joint1"] and "fault" not in ch3_metrics(short)


def test_ch5_load_and_speed_reach_the_case_and_bad_speeds_fail_early():
    from hydrobs.scenarios import ch5
    s, _ = _setup("ch5", load_scale=2.5, arm_speed=0.1, onset=2.0, damping_scale=2.0,
                  omega_e=300.0)
    F = ch5.CASES["case1"].F_d
    load = s.plant.params()["load"]
    assert load["type"] == "Onset" and load["amplitude"] == [2.5 * f for f in F]
    assert load["t_on"] == 2.0 and load["rate"] == math.inf and load["t_off"] == math.inf
    assert s.plant.params()["damping"] == [2.0 * d for d in ch5.DAMPING]
    assert s.options["meta"]["arm_speed"]["speed"] == 0.1
    assert s.controller.params()["omega_e"] == 300.0
    d = {"sweep": {"name": "x", "builder": "ch5"}, "grid": {"arm_speed": [0.1, 0.5]}}
    with pytest.raises(SpecError, match=r"point 1 \(arm_speed=0.5\) cannot run"):
        SweepSpec.from_dict(d).tasks()


def test_ch2_refused_bandwidth_is_a_failed_row_naming_the_limit(tmp_path):
    from hydrobs.sweep import run_sweep
    d = {"sweep": {"name": "x", "builder": "ch2"},
         "parameters": {"t_end": 0.01, "dt_ctrl": 5e-3},
         "grid": {"omega": [450.0]}}
    res = run_sweep(SweepSpec.from_dict(d), executor="serial", out=tmp_path, progress=False)
    r = res.store().rows()[0]
    assert r["status"] == "failed" and r["error_type"] == "ParameterError"
    assert "largest stable bandwidth" in r["message"] and "400" in r["message"]


def test_ch2_parameters_reach_the_observer_and_plant():
    from hydrobs.scenarios import ch2
    s, _ = _setup("ch2", omega=300.0, dt_ctrl=5e-4, observer="ESO", payload=1.0,
                  step_scale=2.0)
    c = s.controller
    assert c.observer.params.omega == 300.0 and c.observer.params.dt == 5e-4 and c.dt == 5e-4
    base = ch2.CASES["hyq_leg"]
    dist = s.plant.params()["disturbance"][0]
    assert s.resolved["payload"] == 1.0
    assert dist["step_Nm"] == [2.0 * x for x in base.step]
    assert dist["sine_Nm"] == list(base.sine) and dist["coulomb_Nm"] == list(base.coulomb)
    m_true = sum(i.mass for i in s.plant.robot.model.inertias)
    assert m_true == pytest.approx(sum(i.mass for i in c.robot.model.inertias) + 1.0)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_example_specs_check(path):
    spec = load_spec(path)
    n = {"ch3_robustness": 300, "ch5_bound_margin": 24, "ch2_remark4": 48,
         "ch3_matched_readings": 8, "ch3_controller_rate": 6}[spec.name]
    assert len(spec.tasks()) == n


@pytest.mark.parametrize("name, extra", [("ch3", {"rho1": 1e4, "rho2": 1e4}), ("ch5", {}),
                                         ("ch2", {})])
def test_sensor_settings_reach_the_measurements(name, extra):
    """At their defaults a builder measures exactly (no sensor layer, so the run is the old
    one bit for bit); set, the encoders quantize and delay the angles seen by the controller
    (and, in ch3, the pressure transducers add noise and bias), seeded with the run's seed."""
    from hydrobs.sim import simulate
    plain, _ = _setup(name, **extra)
    assert plain.options["sensors"] is None
    pressures = {"pressure_noise": 2e4, "pressure_bias": -5e4} if name == "ch3" else {}
    s, _ = _setup(name, t_end=0.02, encoder_bits=10, encoder_noise=1e-4, sensor_delay=2,
                  **pressures, **({"rho1": 1e4, "rho2": 1e4, "healthy_window": [0.0, 0.01],
                                   "faulty_window": [0.01, 0.02], "onset1": 0.012,
                                   "onset2": 0.014, "t_arm": 0.001, "calibration_t": 0.02}
                                  if name == "ch3" else {}))
    sens = s.options["sensors"]
    q = sens.sensors["q"]
    assert q.step == 2 * np.pi / 2 ** 10 and q.noise_std == 1e-4 and q.delay == 2
    assert sens.seed == 0                                    # _setup's run seed
    assert set(sens.sensors) == ({"q", "P1", "P2"} if name == "ch3" else {"q"})
    if name == "ch3":
        assert sens.sensors["P1"].noise_std == 2e4 and sens.sensors["P2"].bias == -5e4
        assert sens.sensors["P1"].delay == 2
    res = simulate(s.plant, s.controller, x0=s.x0, **s.options)
    assert res.meta["sensors"]["seed"] == 0
    counts = np.asarray(res.y["q"]) / q.step
    assert np.allclose(counts, np.round(counts), atol=1e-9)  # quantized to the encoder step
    assert not np.allclose(np.asarray(res.y["q"]), res.q[:len(res.y["q"])], atol=1e-12)


@pytest.mark.parametrize("bad, match", [({"encoder_bits": 2}, "encoder_bits"),
                                        ({"sensor_delay": 1.5}, "sensor_delay"),
                                        ({"pressure_noise": -1.0}, "pressure_noise")])
def test_sensor_settings_are_checked_before_any_run(bad, match):
    with pytest.raises(SpecError, match=match):
        SweepSpec.from_dict({"sweep": {"name": "s", "builder": "ch3"},
                             "parameters": bad}).tasks()
