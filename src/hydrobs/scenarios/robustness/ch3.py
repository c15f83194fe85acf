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

import math
from pathlib import Path

import numpy as np

from .. import ch3
from . import BAR, write_study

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


# ----------------------------------------------------------------------------- report
def _sort_rows(rows: list[dict]) -> list[dict]:
    det = [r for r in rows if r["kind"] == "detection"]
    trk = [r for r in rows if r["kind"] == "tracking"]
    order = {"perfect": 0, "pressure": 1, "realistic": 2}
    det.sort(key=lambda r: (order[r["sensors"]], r["noise_bar"] if r["noise_bar"] is not None
                            else math.inf, abs(r["bias_bar"] or 0.0), -(r["bias_bar"] or 0.0),
                            r["thresholds"] != "recalibrated"))
    trk.sort(key=lambda r: (order[r["sensors"]], ch3.CONTROLLERS.index(r["controller"])))
    return det + trk


def _setting_label(r: dict) -> str:
    if r["sensors"] == "perfect":
        return "perfect"
    if r["sensors"] == "realistic":
        return "realistic set"
    parts = []
    if r["noise_bar"]:
        parts.append(f"noise {r['noise_bar']:g} bar")
    if r["bias_bar"]:
        parts.append(f"bias {r['bias_bar']:+g} bar")
    return ", ".join(parts) or "perfect"


def summary(rows: list[dict]) -> dict:
    """Facts the README states, computed from the rows (and tested)."""
    det = [r for r in rows if r["kind"] == "detection"]
    recal = [r for r in det if r["thresholds"] == "recalibrated"]
    perf = [r for r in det if r["thresholds"] == "perfect-sensor"]

    def fa(r):
        return r["false_alarm_1"] or r["false_alarm_2"]

    def detected(r):
        return r["delay_1_s"] is not None and r["delay_2_s"] is not None
    return {
        "recalibrated_false_alarms": [_setting_label(r) for r in recal if fa(r)],
        "recalibrated_missed": [_setting_label(r) for r in recal if not fa(r)
                                and not detected(r)],
        "perfect_threshold_false_alarms": [_setting_label(r) for r in perf if fa(r)],
        "perfect_threshold_clean": [_setting_label(r) for r in perf if not fa(r)],
        "max_recalibrated_delay_s": max((max(r["delay_1_s"], r["delay_2_s"]) for r in recal
                                         if detected(r)), default=None),
    }


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch3_robustness.{json,csv}``, the two figures and ``d/README.md`` from the jobs'
    rows (the calibration jobs' thresholds are in the rows)."""
    g = _grid(quick)
    rows = _sort_rows([r for v in results.values() if isinstance(v, list) for r in v])
    case = g["case"]
    doc = {"study": "ch3 robustness to pressure-sensor noise and bias and to the realistic "
                    "sensor set", "quick": bool(quick), "case": case.name,
           "t_end_s": case.t_end, "fault_onsets_s": list(case.onsets),
           "windows_s": {k: list(v) for k, v in case.windows.items()},
           "calibration_t_s": g["calibration_t"], "seed": SEED, "cal_seed": CAL_SEED,
           "settings_bar": [list(s) for s in g["settings"]],
           "summary": summary(rows)}
    doc["headline"] = headline(rows)
    d = Path(d)
    write_study(d, "ch3_robustness", doc, rows)
    figures(rows, d, quick=quick)
    _markdown(doc, rows, d)
    return doc


def _f(v, fmt=".3f", none="–"):
    return none if v is None else format(v, fmt)


def _pct(v):
    return "–" if v is None else f"{100 * v:.1f}"


def headline(rows: list[dict]) -> str:
    """One line: detection at 0.3 bar noise (recalibrated vs perfect-sensor thresholds) and
    the FTC's knee RMSE under the realistic set against perfect sensors."""
    det = {(r["sensors"], r["noise_bar"], r["bias_bar"], r["thresholds"]): r
           for r in rows if r["kind"] == "detection"}
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    parts = []
    r = det.get(("pressure", 0.3, 0.0, "recalibrated"))
    if r is not None:
        fa = r["false_alarm_1"] or r["false_alarm_2"]
        parts.append("with 0.3 bar pressure noise and recalibrated thresholds the FTC "
                     + ("raises a false alarm" if fa else
                        f"detects both faults within {max(r['delay_1_s'], r['delay_2_s']):.3f} s"
                        if r["delay_1_s"] is not None and r["delay_2_s"] is not None
                        else "misses a fault")
                     + (", no false alarm" if not fa else "")
                     + f", identification error {100 * r['id_error_1']:.1f} % / "
                     f"{100 * r['id_error_2']:.1f} % (C_t1 / C_t2, mean over the faulty window)")
    s = summary(rows)
    if s["perfect_threshold_false_alarms"]:
        parts.append("the perfect-sensor thresholds raise false alarms with "
                     + ", ".join(s["perfect_threshold_false_alarms"])
                     + (" (none with " + ", ".join(s["perfect_threshold_clean"]) + ")"
                        if s["perfect_threshold_clean"] else "")
                     + ", the recalibrated ones "
                     + ("with " + ", ".join(s["recalibrated_false_alarms"])
                        if s["recalibrated_false_alarms"] else "never"))
    f, p = trk.get(("realistic", "FTC")), trk.get(("perfect", "FTC"))
    if f is not None and p is not None:
        parts.append(f"FTC knee RMSE under the realistic sensors "
                     f"{f['rmse_joint2_healthy']:.3f} / {f['rmse_joint2_faulty']:.3f} deg "
                     f"(healthy / faulty) vs {p['rmse_joint2_healthy']:.3f} / "
                     f"{p['rmse_joint2_faulty']:.3f} perfect")
    return "; ".join(parts)


def _markdown(doc: dict, rows: list[dict], d: Path) -> None:
    from ...report.tables import markdown_table, quick_banner
    from ...sim.result import atomic_write
    lines = ["# Chapter 3: fault-tolerant control under real sensors (beyond the thesis)", ""]
    if doc["quick"]:
        lines += [quick_banner(ch3.QUICK_CONTAINS), "The quick grid is reduced to the settings "
                  "of the detection table below; run without --quick for the study.", ""]
    import re
    paras = [re.sub(r":\w+:`~?([^`]*)`", r"`\1`", p).replace("``", "`")
             for p in __doc__.split("\n\n")[1:5]]
    for p in paras:
        lines += [p if p.startswith("- ") else p.replace("\n", " "), ""]
    lines += [f"Case: {doc['t_end_s']:g} s, fault onsets {doc['fault_onsets_s']} s, windows "
              f"{doc['windows_s']} s; calibration runs {doc['calibration_t_s']:g} s; seeds: test "
              f"runs {doc['seed']}, calibration runs {doc['cal_seed']}.", ""]
    lines += ["## Detection and identification", "",
              "Delay [s] from the onset to the first detection; FA = false alarm (detection "
              "before the onset, the delay is then undefined); identification error = mean "
              "relative error of C_hat over the faulty window [%].", ""]
    det = [r for r in rows if r["kind"] == "detection"]
    lines.append(markdown_table(
        ["sensors", "thresholds", "rho_1 [N/s]", "rho_2 [N/s]", "delay 1 [s]", "delay 2 [s]",
         "false alarm 1", "false alarm 2", "id. error 1 [%]", "id. error 2 [%]"],
        [[_setting_label(r), r["thresholds"], f"{r['rho_1']:.0f}", f"{r['rho_2']:.0f}",
          _f(r["delay_1_s"]), _f(r["delay_2_s"]), "FA" if r["false_alarm_1"] else "no",
          "FA" if r["false_alarm_2"] else "no", _pct(r["id_error_1"]), _pct(r["id_error_2"])]
         for r in det]))
    s = doc["summary"]
    lines += ["", "Recalibrated thresholds: false alarms with "
              f"{', '.join(s['recalibrated_false_alarms']) or 'no setting'}; a fault missed with "
              f"{', '.join(s['recalibrated_missed']) or 'no setting'}; longest delay "
              f"{_f(s['max_recalibrated_delay_s'])} s. Perfect-sensor thresholds on the same "
              f"sensors: false alarms with "
              f"{', '.join(s['perfect_threshold_false_alarms']) or 'no setting'}.", ""]
    lines += ["## Tracking RMSE [deg] of the true joint angles", "",
              f"The faulty window ends {doc['windows_s']['faulty'][1] - doc['fault_onsets_s'][1]:g}"
              " s after the second onset: the identified leakages are still converging (the "
              "identification error above), so this table compares sensors, not controllers "
              "(the chapter's 100 s table run is where the thesis's ranking is checked).", ""]
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    cols = ["rmse_joint1_healthy", "rmse_joint1_faulty", "rmse_joint2_healthy",
            "rmse_joint2_faulty"]
    body = []
    for c in ch3.CONTROLLERS:
        for s_ in ("perfect", "realistic"):
            r = trk.get((s_, c))
            if r is not None:
                body.append([c, s_] + [f"{r[k]:.4f}" for k in cols])
    lines.append(markdown_table(["controller", "sensors", "joint 1 healthy", "joint 1 faulty",
                                 "joint 2 healthy", "joint 2 faulty"], body))
    lines += ["", f"Headline: {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write(d / "README.md", lambda f: f.write(text.encode("utf-8")))


def figures(rows: list[dict], d: Path, *, quick: bool = False) -> list[str]:
    """``ch3_robustness_detection.png`` (thresholds, delays with false alarms marked,
    identification error per setting) and ``ch3_robustness_tracking.png`` (RMSE bars)."""
    from ...report.figures import _pyplot, save_figure
    plt = _pyplot()
    q = " [quick]" if quick else ""
    written = []
    det = [r for r in rows if r["kind"] == "detection"]
    labels = list(dict.fromkeys(_setting_label(r) for r in det))
    x = {lab: i for i, lab in enumerate(labels)}
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    styles = {"recalibrated": dict(color="C0", marker="o"),
              "perfect-sensor": dict(color="C3", marker="s")}
    for thr, st in styles.items():
        rs = [r for r in det if r["thresholds"] == thr]
        if not rs:
            continue
        for i, (mk, off) in enumerate(((st["marker"], -0.08), ("^", 0.08))):
            xs = [x[_setting_label(r)] + off for r in rs]
            axes[0].plot(xs, [r[f"rho_{i + 1}"] for r in rs], ls="none", marker=mk,
                         color=st["color"], label=f"rho_{i + 1}, {thr}")
            delays = [r[f"delay_{i + 1}_s"] for r in rs]
            axes[1].plot([a for a, v in zip(xs, delays) if v is not None],
                         [v for v in delays if v is not None], ls="none", marker=mk,
                         color=st["color"], label=f"fault {i + 1}, {thr} thresholds")
            fa = [a for a, r in zip(xs, rs) if r[f"false_alarm_{i + 1}"]]
            if fa:
                axes[1].plot(fa, [0.0] * len(fa), ls="none", marker="x", ms=10,
                             color=st["color"], label=f"fault {i + 1}: false alarm, {thr}")
            axes[2].plot(xs, [100 * r[f"id_error_{i + 1}"] for r in rs], ls="none", marker=mk,
                         color=st["color"], label=f"C_t{i + 1}, {thr} thresholds")
    axes[0].set_ylabel("threshold rho [N/s]")
    axes[1].set_ylabel("detection delay [s]\n(x at 0: false alarm)")
    axes[2].set_ylabel("identification error\n(mean, faulty window) [%]")
    axes[2].set_xticks(range(len(labels)))
    axes[2].set_xticklabels(labels, rotation=25, ha="right")
    axes[2].set_xlabel("pressure sensors (rows of the detection table)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
    fig.suptitle("Chapter 3 FTC: fault detection under pressure-sensor noise and bias "
                 f"(beyond the thesis){q}")
    written.append(str(save_figure(fig, d / "ch3_robustness_detection.png", dpi=110)))
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    cols = [("rmse_joint1_healthy", "joint 1 healthy"), ("rmse_joint1_faulty", "joint 1 faulty"),
            ("rmse_joint2_healthy", "joint 2 healthy"), ("rmse_joint2_faulty", "joint 2 faulty")]
    fig, axes = plt.subplots(1, 4, figsize=(13, 4))
    w = 0.38
    for ax, (k, title) in zip(axes, cols):
        for i, s_ in enumerate(("perfect", "realistic")):
            vals = [trk[(s_, c)][k] if (s_, c) in trk else np.nan for c in ch3.CONTROLLERS]
            ax.bar(np.arange(3) + (i - 0.5) * w, vals, w, color=f"C{i}",
                   label=f"{s_} sensors")
        ax.set_xticks(range(3))
        ax.set_xticklabels(ch3.CONTROLLERS)
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("RMSE of the true joint angle [deg]")
    axes[-1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.suptitle("Chapter 3: tracking under the realistic leg sensors vs perfect sensors "
                 f"(beyond the thesis){q}")
    written.append(str(save_figure(fig, d / "ch3_robustness_tracking.png", dpi=110)))
    return written
