"""Robustness to real sensors: the chapter-3 fault-tolerant control under noisy, biased pressure
transducers and the realistic sensor set of the leg (beyond the thesis).

The thesis runs the FTC on exact measurements (Remark 4 leaves the sampling and sensor effects
out), and the detection thresholds rho_i of eq. 3.33 are not given. This study asks two
questions a user has. (1) Detection: how do the detection delay, the false alarms and the
identification error of the leakage change with the pressure sensors' noise and bias, when the
thresholds are recalibrated from a healthy run on the same sensors, and when the thresholds
calibrated on perfect sensors are kept? (2) Tracking: how much do the realistic sensors of the
leg (:func:`hydrobs.scenarios.robustness.leg_sensors`: 17-bit encoders, 0.25 %-of-span pressure
transducers, 16-bit ADCs) cost FTC, BC2 and BCA in tracking?

Setting (chapter 3's, :mod:`hydrobs.scenarios.ch3`): the same plant, disturbances, leakage
faults, gains, Levant differentiators and threshold rule (rho_i = 1.5 x the healthy peak of
|x5_hat_i| after 1 s of a healthy BC2 run), on a shortened case that still holds both fault
onsets (:data:`CASE`: 7 s, faults at 3.5 s and 5 s; ``--quick``: ch3's 3.5 s quick case,
faults at 1.5 s and 1.8 s). Only the measurements change:

- detection grid: both chambers' pressures P1, P2 of both cylinders through a sensor with white
  noise of std ``noise`` and a constant offset ``bias`` (the same for every chamber), nothing
  else (no quantization; joint angles exact), so each row isolates the pressure error;
- tracking: perfect sensors against the realistic set (every signal the controller reads).

Calibration and test runs use independent noise (seed :data:`CAL_SEED` for every calibration
run, :data:`SEED` for every test run): the healthy part of a test run is not the calibration
run replayed. "recalibrated" thresholds come from a healthy run on the row's sensors,
"perfect-sensor" thresholds from the healthy run on perfect sensors. A false alarm is a
detection of fault i before its onset (detection is latched, so its delay is then undefined);
the identification error is the mean of |C_hat_i - C_t_i| / C_t_i over the faulty window
(:func:`hydrobs.scenarios.ch3.fault_report`). Tracking RMSE [deg] is of the *true* joint
angles (plant state), not of the sensed ones.

Outputs (``hydrobs reproduce ch3 --robustness``): ``<out>/ch3/robustness/ch3_robustness.json``
and ``.csv`` (rows of kind "detection" and "tracking", fields :data:`DETECTION_FIELDS` and
:data:`TRACKING_FIELDS`), ``README.md`` (both tables and the headline),
``ch3_robustness_detection.png`` and ``ch3_robustness_tracking.png``.
"""

from __future__ import annotations

import numpy as np

from .. import ch3
from . import BAR

#: the study's case (full mode): both onsets, a 3 s healthy and a 1 s faulty window [s]
CASE = ch3.Ch3Case("robustness", 7.0, (3.5, 5.0), windows={"healthy": (1.0, 3.5),
                                                            "faulty": (6.0, 7.0)}, thesis=False)
#: healthy calibration horizon [s] (full mode): two periods of the 3 s disturbance
CALIBRATION_T = 6.0
#: pressure noise std [bar] and bias [bar] of the detection grid (full mode): every noise level
#: without bias and every bias without noise
NOISE_BAR = (0.0, 0.1, 0.3, 1.0, 3.0)
BIAS_BAR = (0.0, 1.0, -1.0)
SETTINGS = tuple([(n, 0.0) for n in NOISE_BAR] + [(0.0, b) for b in BIAS_BAR[1:]])
QUICK = {"case": ch3.QUICK_CASE, "calibration_t": ch3.QUICK_CALIBRATION_T,
         "settings": ((0.0, 0.0), (0.3, 0.0), (0.0, 1.0))}
#: seeds of the test runs and of the calibration runs (independent noise)
SEED = 2026
CAL_SEED = 2027
#: wall time per simulated second of one run [s] with the pressure sensors of the grid (or
#: none) and with the realistic set (the sensor layer's cost per tick; job cost estimate)
COST_PER_SIM_S = 5.0
COST_PER_SIM_S_REALISTIC = 10.0
#: the fields of every row of each kind
DETECTION_FIELDS = ("kind", "sensors", "noise_bar", "bias_bar", "thresholds", "seed",
                    "cal_seed", "rho_1", "rho_2", "t_detect_1", "t_detect_2", "delay_1_s",
                    "delay_2_s", "false_alarm_1", "false_alarm_2", "id_error_1", "id_error_2",
                    "id_max_error_1", "id_max_error_2")
TRACKING_FIELDS = ("kind", "sensors", "controller", "seed", "rmse_joint1_healthy",
                   "rmse_joint1_faulty", "rmse_joint2_healthy", "rmse_joint2_faulty")
PERFECT_CAL = "robustness-calibration-perfect"
REALISTIC_CAL = "robustness-calibration-realistic"


def _grid(quick: bool) -> dict:
    if quick:
        return dict(QUICK)
    return {"case": CASE, "calibration_t": CALIBRATION_T, "settings": SETTINGS}


def pressure_sensors(noise_bar: float, bias_bar: float, seed: int):
    """P1, P2 through white noise of std ``noise_bar`` [bar] and an offset ``bias_bar`` [bar];
    None (ideal sensors) for (0, 0)."""
    from ...sim import Sensor, SensorSet
    if noise_bar == 0.0 and bias_bar == 0.0:
        return None
    p = Sensor(noise_std=noise_bar * BAR, bias=bias_bar * BAR,
               source=f"study: white noise {noise_bar:g} bar std, offset {bias_bar:+g} bar")
    return SensorSet({"P1": p, "P2": p}, seed=seed)


def _sensors(kind: str, seed: int):
    from . import leg_sensors
    return None if kind == "perfect" else leg_sensors(seed)


def _calibrate(robot, t_end: float, sensors, progress=None):
    rho, info = ch3.calibrate_thresholds(robot, t_end=t_end, sensors=sensors,
                                         progress=progress or False)
    info.pop("run")
    return rho


def tracking_rmse(res, case) -> dict:
    """RMSE [deg] of the true joint angles against q_d per joint and window."""
    e = np.degrees(np.asarray(res.x)[:, :2] - res.logs["q_d"])
    out = {}
    for j in range(2):
        for w, (a, b) in case.windows.items():
            m = (res.t >= a) & (res.t <= b)
            out[f"rmse_joint{j + 1}_{w}"] = float(np.sqrt(np.mean(e[m, j] ** 2)))
    return out


def detection_row(res, case, rho, **fields) -> dict:
    """The detection row of one FTC run (module docstring for the definitions)."""
    rep = ch3.fault_report(res, case)
    s = res.logs["s"]
    row = {"kind": "detection", **fields, "rho_1": float(rho[0]), "rho_2": float(rho[1])}
    for i, on in enumerate(case.onsets):
        hit = np.flatnonzero(s[:, i] > 0)
        t_det = float(res.t[hit[0]]) if hit.size else None
        fa = bool(rep["false_alarm"][i])
        row[f"t_detect_{i + 1}"] = t_det
        row[f"delay_{i + 1}_s"] = None if (fa or t_det is None) else t_det - on
        row[f"false_alarm_{i + 1}"] = fa
        row[f"id_error_{i + 1}"] = float(rep["identification"]["mean_rel_error"][i])
        row[f"id_max_error_{i + 1}"] = float(rep["identification"]["max_rel_error"][i])
    return row


def _ftc(robot, case, rho, sensors, progress=None):
    return ch3.run_case(robot, case, rho, modes=("FTC",), sensors=sensors,
                        progress=progress or False, label="-robust")["FTC"]


def setting_rows(robot, case, calibration_t: float, noise_bar: float, bias_bar: float,
                 rho_perfect, progress=None) -> list[dict]:
    """The detection rows of one pressure-sensor setting: the FTC with thresholds recalibrated
    on these sensors and (unless the sensors are perfect) with ``rho_perfect``."""
    rows = []
    common = {"sensors": "pressure", "noise_bar": noise_bar, "bias_bar": bias_bar,
              "seed": SEED, "cal_seed": CAL_SEED}
    rho_re = _calibrate(robot, calibration_t, pressure_sensors(noise_bar, bias_bar, CAL_SEED),
                        progress)
    for label, rho in (("recalibrated", rho_re), ("perfect-sensor", rho_perfect)):
        if label == "perfect-sensor" and noise_bar == 0.0 and bias_bar == 0.0:
            continue                          # the same run as the recalibrated one
        res = _ftc(robot, case, rho, pressure_sensors(noise_bar, bias_bar, SEED), progress)
        rows.append(detection_row(res, case, rho, **common, thresholds=label))
    return rows


# ----------------------------------------------------------------------------- jobs
def _robot():
    import hydrobs
    return hydrobs.load_robot("hyq_leg")


def _calibration_job(ctx, *, sensors: str, t_end: float) -> dict:
    rho = _calibrate(_robot(), t_end, _sensors(sensors, CAL_SEED), ctx.progress)
    return {"rho": rho.tolist()}


def _setting_job(ctx, *, quick: bool, noise_bar: float, bias_bar: float) -> list:
    g = _grid(quick)
    rho_p = np.asarray(ctx.deps[PERFECT_CAL]["rho"])
    return setting_rows(_robot(), g["case"], g["calibration_t"], noise_bar, bias_bar, rho_p,
                        ctx.progress)


def _tracking_job(ctx, *, quick: bool, sensors: str, mode: str) -> list:
    """One controller under perfect or realistic sensors: its tracking row (FTC: also its
    detection row, thresholds recalibrated on the same sensors)."""
    g = _grid(quick)
    case = g["case"]
    rho = None
    if mode == "FTC":
        dep = PERFECT_CAL if sensors == "perfect" else REALISTIC_CAL
        rho = np.asarray(ctx.deps[dep]["rho"])
    res = ch3.run_case(_robot(), case, rho, modes=(mode,), sensors=_sensors(sensors, SEED),
                       progress=ctx.progress, label=f"-robust-{sensors}")[mode]
    rows = [{"kind": "tracking", "sensors": sensors, "controller": mode, "seed": SEED,
             **tracking_rmse(res, case)}]
    if mode == "FTC":
        noise = 0.0 if sensors == "perfect" else None
        rows.append(detection_row(res, case, rho, sensors=sensors, noise_bar=noise,
                                  bias_bar=0.0 if sensors == "perfect" else None,
                                  thresholds="recalibrated", seed=SEED, cal_seed=CAL_SEED))
    return rows


def _tag(v: float) -> str:
    return f"{v:g}".replace("-", "m").replace(".", "p")


def jobs(quick: bool = False) -> list:
    """Two calibrations (perfect, realistic sensors), one job per pressure-sensor setting
    (its recalibration and one or two FTC runs) and one per controller and sensor set of the
    tracking comparison; all after the chapter's compile job."""
    from ...runner import Job
    g = _grid(quick)
    T, Tc = g["case"].t_end, g["calibration_t"]
    c = COST_PER_SIM_S
    out = [Job(PERFECT_CAL, _calibration_job, kwargs=dict(sensors="perfect", t_end=Tc),
               deps=(ch3.COMPILE_JOB,), cost=c * Tc, t_end=Tc),
           Job(REALISTIC_CAL, _calibration_job, kwargs=dict(sensors="realistic", t_end=Tc),
               deps=(ch3.COMPILE_JOB,), cost=COST_PER_SIM_S_REALISTIC * Tc, t_end=Tc)]
    for n, b in g["settings"]:
        if n == 0.0 and b == 0.0:
            continue                          # the perfect FTC tracking run gives this row
        out.append(Job(f"robustness-noise{_tag(n)}-bias{_tag(b)}", _setting_job,
                       kwargs=dict(quick=quick, noise_bar=n, bias_bar=b),
                       deps=(PERFECT_CAL,), cost=c * (Tc + 2 * T), t_end=T))
    for sensors in ("perfect", "realistic"):
        for mode in ch3.CONTROLLERS:
            dep = ((PERFECT_CAL if sensors == "perfect" else REALISTIC_CAL) if mode == "FTC"
                   else ch3.COMPILE_JOB)
            out.append(Job(f"robustness-tracking-{sensors}-{mode}", _tracking_job,
                           kwargs=dict(quick=quick, sensors=sensors, mode=mode),
                           deps=(dep,), t_end=T,
                           cost=(c if sensors == "perfect" else COST_PER_SIM_S_REALISTIC) * T))
    return out


def study_rows(quick: bool = False, progress=None) -> list[dict]:
    """Every row of the study in this process (no runner)."""
    robot = _robot()
    g = _grid(quick)
    case, Tc = g["case"], g["calibration_t"]
    rho = {s: _calibrate(robot, Tc, _sensors(s, CAL_SEED)) for s in ("perfect", "realistic")}
    rows = []
    for n, b in g["settings"]:
        if not (n == 0.0 and b == 0.0):
            rows += setting_rows(robot, case, Tc, n, b, rho["perfect"])

    class _Ctx:
        def __init__(self):
            self.deps = {PERFECT_CAL: {"rho": rho["perfect"]},
                         REALISTIC_CAL: {"rho": rho["realistic"]}}

        def progress(self, *a):
            pass
    for s in ("perfect", "realistic"):
        for m in ch3.CONTROLLERS:
            rows += _tracking_job(_Ctx(), quick=quick, sensors=s, mode=m)
    return rows




