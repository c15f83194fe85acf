"""Chapter 3 reproduced: active fault-tolerant backstepping control of the hydraulic HyQ leg
under matched/mismatched disturbances and internal-leakage faults (thesis section 3.5).

Setup [T = thesis, A = our documented assumption, MODEL_DATA.md sec. 1]
-----------------------------------------------------------------------
- Plant: :class:`hydrobs.plants.HydraulicLeg` on ``load_robot("hyq_leg")`` with the Table 3-1/3-2
  parameters [T], HyQ mounting geometry [S, MODEL_DATA], joint friction 10 N m s/rad + 1 N m
  tanh(q_dot), cylinder friction 50 N s/m + 5 N tanh(c_dot) [T], foot load
  F_d = [10, -20](1 - e^-t) N [T].
- Matched disturbance: the printed f_i = 3.75e7 sin(2 pi t/3) + 1.25e7 sin(4 pi t/3) is read as
  the pressure-rate modelling error w [Pa/s] of eq. 3.6, the same in both chambers of each
  cylinder (w_1 = w_2) [A, MODEL_DATA.md], so that f = A_1 w_1 - A_2 w_2 = (A_1 - A_2) w, at most
  about 3.9e3 N/s: well inside the valve authority f_1 u_max (about 1e6 N/s at mid pressures,
  :func:`control_authority` and ``tests/test_ch3_scenario.py``). Read as N/s it would be about
  15 times what the valve delivers at 12 V, so no controller could reject it.
- Leakage faults C_t1 = 1.5e-9 (1 - e^{-0.5 (t - t1)}), C_t2 = 0.7e-9 (1 - e^{-0.5 (t - t2)})
  [T]; figure case t1, t2 = 15, 25 s over 30 s; table case 40, 60 s over 100 s, metrics over
  10-40 s (healthy) and 70-100 s (faulty) [T].
- Reference q1d = -0.2 + 0.5 sin(4 pi t/3), q2d = 1.4 + 0.5 sin(4 pi t/3) rad [T]; the leg starts
  at rest at q_d(0) with the cylinder forces holding gravity (``HydraulicLeg.static_state``) [A].
- Gains k_1 = k_2 = k_3 = 70, omega_e1 = 150, omega_e2 = 100, Gamma = 1e-28 [T], identical for
  FTC, BC2, BCA [T].
- Sampling [A]. Chapter 3 gives no sample time, and Remark 4 says "the effect of sampling time
  is not considered": the design and the Simulink model are continuous-time. The closest
  discrete equivalent is to run the controller at the plant step: plant RK4 at 1e-4 s and the
  controller (observers, Levant differentiators, identification, explicit Euler) at 1e-4 s
  (:data:`DT_CTRL`). At 1 kHz the sampled Levant velocity alone costs about 0.25 deg RMS on the
  knee with every disturbance off (see the closing note / report); that is Remark 4's
  sampling effect, not part of the thesis's results.
- Levant differentiators (Remark 1) [A]: second order on q with L = 5000 rad/s^3 (velocity
  x2_bar), first order on x_3 with L = 1e7 N/s^2 (z = x3_bar).
- Detection thresholds rho_i (eq. 3.33, not given) [A]: from a dedicated healthy calibration run
  (all disturbances, no faults, the BC2 configuration, which is what FTC is before a detection)
  of :data:`CALIBRATION_T` seconds: rho_i = :data:`RHO_MARGIN` x the peak of |x5_hat_i| over
  [t_arm, end], t_arm = :data:`T_ARM` s. Margin 1.5: the healthy peak is set by the periodic
  disturbances (period 3 s; the calibration covers 3 periods), so 50 % leaves room for the
  slow drift of the foot load and of the operating point without approaching the fault level
  (f_3 C_t reaches about 1e5 N/s). Detection is latched (Remark 3: the matched observer is
  switched off after a detection; see :mod:`hydrobs.estimation.fault_detection`).

Statistics (Tables 3-3 to 3-6): max |e|, mean |e|, std and RMSE of each joint's tracking error
in degrees. The thesis's sigma is the standard deviation of |e|: every row of its tables
satisfies RMSE^2 = mu^2 + sigma^2 to the printed digits (``tests/test_ch3_scenario.py``), which
holds for the std of |e| and not, in general, for the std of the signed error. Our "std" is
therefore the population std of |e|; the std of the signed e is kept under "extra".

Extra numbers the thesis does not give: detection delay per fault, false alarms before each
onset (healthy part), identification error of C_t in the faulty window.

Runs (:func:`jobs`, :mod:`hydrobs.runner`)
------------------------------------------
Full mode: one healthy calibration per plant configuration (2 x 9 s) and the three controllers
on the table case (100 s), the figure case (30 s) and the variant without joint friction
(100 s): 11 independent runs, 708 simulated seconds; each FTC run waits only for its
calibration. A run computes its statistics from every 1e-4 s sample in its own process and
hands the report the numbers (and, for the figure case, the run decimated to
:data:`FIGURE_HZ`). Bit-identical prefixes (``tests/test_ch3_scenario.py`` checks them on a
short horizon; the leakage is exactly 0 before its onset): the calibration is the table run's
BC2 over its first 9 s, the figure runs are the table runs up to 15 s, and FTC is BC2 until
its first detection (about 40 s into the 100 s runs). That is 143 of the 708 s (20 %): 18 s of
calibration, 45 s of figure runs, 80 s of FTC. Reusing them needs a simulation that resumes
from a checkpoint (plant state, a copy of the controller, the recorded prefix; FTC also a copy
of a BC2 controller switched to FTC), which :func:`hydrobs.sim.simulate` does not offer, so
every run starts at t = 0. The one reuse possible without it, the thresholds from the table
run's BC2 record, saves 18 s (2.5 %) but makes each FTC run wait for a whole 100 s BC2 run
(a chain of 200 simulated seconds instead of 109): not done.

Closing note: our numbers against the thesis's (full run ``hydrobs reproduce ch3``, 2026-12-12)
--------------------------------------------------------------------------------------------
RMSE [deg], ours / thesis, table run (healthy 10-40 s, faulty 70-100 s):

=========  ===============  ===============  ===============  ===============
           joint 1 healthy  joint 1 faulty   joint 2 healthy  joint 2 faulty
=========  ===============  ===============  ===============  ===============
FTC        0.170 / 0.149    0.210 / 0.182    1.142 / 0.219    1.184 / 0.307
BC2        0.170 / 0.149    0.426 / 0.256    1.142 / 0.220    1.569 / 0.734
BCA        0.182 / 0.173    0.210 / 0.182    1.069 / 0.292    1.184 / 0.307
=========  ===============  ===============  ===============  ===============

- Detection: delays 0.055 s (fault 1) and 0.097 s (fault 2), no false alarm in 1-40 s;
  identification error in 70-100 s at most 0.9 % (C_t1) and 1.9 % (C_t2).
- Ranking: faulty window, FTC beats BC2 on both joints in all four statistics and equals BCA
  (both run the identified leakage by then); healthy window, FTC equals BC2 exactly (s = 0 until
  the first detection). FTC beats BCA in the healthy window on joint 1 in mean and RMSE but not
  in max and std, and not on joint 2.
- Joint 1 is within a factor of 2 of the thesis in every cell except BC2's faulty std
  (0.26 / 0.12, 2.2x). Joint 2 is 1.6-5.8x the thesis (about 5x in the healthy window). Cause: the joint friction of Table 3-1 on the
  light lower leg. 10 N m s/rad at the reference's 2.1 rad/s is about 21 N m, so the mismatched
  disturbance is about 30 N m on the knee (inertia 0.0486 kg m^2). The third-order ESO at
  150 rad/s lags it by about 1.5 N m RMS, and that estimation error, not the matched
  disturbance, sets the knee's error. That our BCA comes out slightly better than BC2 on the knee
  is probably interference: the uncompensated matched disturbance in BCA has a 4 pi/3 rad/s
  harmonic, the same frequency as the friction-driven error (not isolated further). The run without joint friction (case
  ``tables_no_joint_friction``) shows it: joint-2 healthy RMSE 0.149 (thesis 0.219) and the
  healthy ranking FTC = BC2 < BCA holds in every cell. But then joint 1 falls to 0.059 (0.149),
  and in the faulty window BC2 beats FTC on joint 2 (0.30 vs 0.49). Our matched observer tracks
  the faulty x5 = f - f_3 C_t much better than the thesis's BC2 suggests (our BC2's faulty/healthy
  ratio is 2.0 on the knee, the thesis's 3.3), while FTC after the switch carries the
  uncompensated f, as BCA does. The thesis's leg geometry (ref. [62], not given) sets where
  dP crosses zero, which is where x5 is hardest to track; it is the likely remaining
  difference.
- Gains (separate, not the thesis's numbers): k_1 = k_2 = k_3 = 150 cuts the healthy BC2 RMSE
  from 0.17/1.14 to 0.033/0.23 deg (4-10 s, no faults).
- Sampling: at a 1 kHz controller rate the Levant velocity alone gives about 0.25 deg RMS on
  the knee with every disturbance off (10 kHz: 0.002 deg). With the thesis's disturbances the
  healthy BC2 errors at 1 kHz (0.172/1.148 deg RMSE, 4-10 s) are about the same as at 10 kHz,
  because the friction dominates.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..control.backstepping_ftc import (BacksteppingFTC, BacksteppingFTCGains,
                                        DifferentiatorSettings)
from ..report.claims import num, versus
from .registry import Chapter

__all__ = ["CHAPTER", "THESIS_TABLES", "SinusoidalReference", "Ch3Case", "CASES", "QUICK_CASE",
           "build_plant", "build_controller", "calibrate_thresholds", "run_case",
           "case_metrics", "fault_report", "stopped_at", "window_reached", "ranking_checks",
           "ratio_to_thesis", "ranking_text", "fault_text", "thesis_stats", "control_authority", "run_chapter",
           "jobs", "report", "claims", "figure_numbers",
           "DT_PLANT", "DT_CTRL", "T_ARM", "RHO_MARGIN", "CALIBRATION_T", "CONTROLLERS"]

#: plant RK4 step and controller period [s] (module docstring, "Sampling")
DT_PLANT = 1e-4
DT_CTRL = 1e-4
#: detection armed from this time [s]; threshold margin; calibration horizon [s]
T_ARM = 1.0
RHO_MARGIN = 1.5
CALIBRATION_T = 9.0
#: the three controllers of section 3.5.2, in the thesis's table order
CONTROLLERS = ("FTC", "BC2", "BCA")
#: names in the thesis's tables
THESIS_NAMES = {"FTC": "Proposed control", "BC2": "BC2", "BCA": "BCA"}

#: Tables 3-3 (max), 3-4 (mean), 3-5 (std), 3-6 (RMSE) [deg], transcribed from the thesis:
#: THESIS_TABLES[controller][joint][window][stat]
_T = {  # (joint1 healthy, joint1 faulty, joint2 healthy, joint2 faulty)
    "max": {"FTC": (0.2383, 0.3877, 0.3759, 0.6513), "BC2": (0.2382, 0.6270, 0.3757, 1.8136),
            "BCA": (0.3694, 0.3876, 0.5921, 0.6515)},
    "mean": {"FTC": (0.1343, 0.1555, 0.1948, 0.2517), "BC2": (0.1342, 0.2263, 0.1954, 0.5358),
             "BCA": (0.1453, 0.1555, 0.2455, 0.2516)},
    "std": {"FTC": (0.0646, 0.0945, 0.1002, 0.1752), "BC2": (0.0646, 0.1191, 0.1004, 0.5014),
            "BCA": (0.0938, 0.0945, 0.1580, 0.1752)},
    "rmse": {"FTC": (0.1490, 0.1820, 0.2191, 0.3066), "BC2": (0.1490, 0.2557, 0.2196, 0.7338),
             "BCA": (0.1729, 0.1820, 0.2920, 0.3066)},
}
THESIS_TABLES = {
    c: {f"joint{j + 1}": {w: {**{k: _T[k][c][2 * j + iw] for k in _T}, "unit": "deg"}
                          for iw, w in enumerate(("healthy", "faulty"))} for j in range(2)}
    for c in CONTROLLERS}


@dataclass(frozen=True)
class SinusoidalReference:
    """q_d(t) = offset + amplitude sin(omega t) per joint and its first three derivatives.

    Attributes: offset (n,) [rad], amplitude (n,) [rad], omega [rad/s]."""

    offset: tuple = (-0.2, 1.4)
    amplitude: tuple = (0.5, 0.5)
    omega: float = 4.0 * math.pi / 3.0

    def __post_init__(self) -> None:
        # the constant factors of the four rows, built once (the controller reads the reference
        # every tick): off, a, a w, -a w^2, -a w^3, each formed exactly as in the formulas
        w = self.omega
        a = np.asarray(self.amplitude, float)
        object.__setattr__(self, "_k", (np.asarray(self.offset, float), a, a * w, -a * w * w,
                                        -a * w ** 3))

    def into(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write (q_d, q_d_dot, q_d_ddot, q_d_dddot) at ``t`` [s] as the rows of ``out``
        (4, n) without allocating; = off + a sin(w t), a w cos(w t), -a w^2 sin(w t),
        -a w^3 cos(w t)."""
        s, c = math.sin(self.omega * t), math.cos(self.omega * t)
        off, a, aw, naw2, naw3 = self._k
        np.multiply(a, s, out=out[0])
        out[0] += off
        np.multiply(aw, c, out=out[1])
        np.multiply(naw2, s, out=out[2])
        np.multiply(naw3, c, out=out[3])
        return out

    def __call__(self, t: float):
        """(q_d, q_d_dot, q_d_ddot, q_d_dddot) at ``t`` [s], four fresh (n,) arrays."""
        return tuple(self.into(t, np.empty((4, len(self._k[0])))))


@dataclass(frozen=True)
class Ch3Case:
    """One chapter-3 run: horizon [s], fault onsets [s] and metric windows [s]."""

    name: str
    t_end: float
    onsets: tuple = (40.0, 60.0)
    C_final: tuple = (1.5e-9, 0.7e-9)
    rate: float = 0.5
    windows: dict = field(default_factory=lambda: {"healthy": (10.0, 40.0),
                                                   "faulty": (70.0, 100.0)})
    plant_options: dict = field(default_factory=dict)
    thesis: bool = True


#: the table run (Tables 3-3..3-6) and the figure run (Figs. 3-6..3-14) [T]
CASES = {
    "tables": Ch3Case("tables", 100.0, (40.0, 60.0),
                      windows={"healthy": (10.0, 40.0), "faulty": (70.0, 100.0)}),
    "figures": Ch3Case("figures", 30.0, (15.0, 25.0),
                       windows={"healthy": (5.0, 15.0), "faulty": (28.0, 30.0)}, thesis=False),
    # the run that removes the modelling difference behind the knee's gap (report): the
    # table run without the joint friction of Table 3-1
    "tables_no_joint_friction": Ch3Case("tables_no_joint_friction", 100.0, (40.0, 60.0),
                                        windows={"healthy": (10.0, 40.0),
                                                 "faulty": (70.0, 100.0)},
                                        plant_options={"joint_friction": False}),
}
#: the shortened run of ``--quick`` (and of the notebook's short mode) [A]: both faults, both
#: windows, a few seconds
QUICK_CASE = Ch3Case("quick", 3.5, (1.5, 1.8), windows={"healthy": (1.0, 1.5),
                                                        "faulty": (3.0, 3.5)})
QUICK_CALIBRATION_T = 3.0
#: what the quick horizon still contains (tables.md banner)
QUICK_CONTAINS = (f"both fault onsets (t = {QUICK_CASE.onsets[0]:g} s and "
                  f"{QUICK_CASE.onsets[1]:g} s, leakage rising at rate {QUICK_CASE.rate:g} 1/s), "
                  "their detections and a 0.5 s faulty window (3.5 s instead of 100 s; by its end "
                  "the leakages reach about 60 % of their final values, against 99 % in the "
                  "table run)")


def _matched_disturbance():
    from ..plants.hydraulic_leg import MatchedDisturbance
    return MatchedDisturbance(((3.75e7, 2.0 * math.pi / 3.0, 0.0),
                               (1.25e7, 4.0 * math.pi / 3.0, 0.0)),
                              w1_gain=(1.0, 1.0), w2_gain=(1.0, 1.0))


def build_plant(robot, case: Ch3Case | None, *, faults: bool = True, joint_friction: bool = True,
                cylinder_friction: bool = True, foot_load: bool = True, matched: bool = True):
    """The chapter-3 plant; each disturbance can be switched off (for tests and the runs that
    remove one modelling difference). ``case=None`` or ``faults=False``: no leakage fault."""
    from ..actuators.leakage import LeakageFault
    from ..actuators.presets import hyq_actuators, hyq_cylinder_friction, hyq_joint_friction
    from ..plants.hydraulic_leg import FootLoad, HydraulicLeg
    leak = None
    if faults and case is not None:
        leak = tuple(LeakageFault(on, C, case.rate) for on, C in zip(case.onsets, case.C_final))
    return HydraulicLeg(
        robot, hyq_actuators(3),
        cylinder_friction=hyq_cylinder_friction(3) if cylinder_friction else None,
        joint_friction=hyq_joint_friction() if joint_friction else None,
        foot_force=FootLoad((10.0, -20.0), rate=1.0) if foot_load else None,
        matched_disturbance=_matched_disturbance() if matched else None,
        leakage=leak)


def build_controller(robot, mode: str, *, rho=None, gains: BacksteppingFTCGains | None = None,
                     dt: float = DT_CTRL, t_arm: float = T_ARM, name: str | None = None,
                     differentiators: DifferentiatorSettings | None = None) -> BacksteppingFTC:
    """FTC / BC2 / BCA with the thesis gains on the nominal actuator model."""
    from ..actuators.presets import hyq_actuators
    return BacksteppingFTC(robot, hyq_actuators(3), SinusoidalReference(), mode=mode,
                           gains=gains, rho=rho, t_arm=t_arm, dt=dt, name=name,
                           differentiators=differentiators)


def _simulate(plant, ctrl, t_end, *, progress=False, name="", sensors=None):
    """One run from the static state at q_d(0); ``sensors`` (a :class:`hydrobs.sim.SensorSet`
    or None, the ideal sensors) between the plant's measurement and the controller."""
    from ..sim import simulate
    x0 = plant.static_state(SinusoidalReference()(0.0)[0])
    return simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=DT_PLANT, dt_ctrl=ctrl.dt,
                    progress=progress, name=name, sensors=sensors)


def calibrate_thresholds(robot, *, t_end: float = CALIBRATION_T, t_arm: float = T_ARM,
                         margin: float = RHO_MARGIN, progress: bool = False, dt: float = DT_CTRL,
                         gains: BacksteppingFTCGains | None = None,
                         plant_options: dict | None = None, sensors=None):
    """Detection thresholds rho_i [N/s] from a healthy run (module docstring) of the plant
    with ``plant_options`` (faults always off), measured through ``sensors`` (a
    :class:`hydrobs.sim.SensorSet`; None: ideal sensors).

    Returns ``(rho, info)`` with ``info`` = peak, margin, window and the run itself."""
    opts = dict(plant_options or {})
    opts["faults"] = False
    plant = build_plant(robot, None, **opts)
    ctrl = build_controller(robot, "BC2", dt=dt, gains=gains, name="calibration")
    res = _simulate(plant, ctrl, t_end, progress=progress, name="ch3-calibration",
                    sensors=sensors)
    m = res.t >= t_arm
    peak = np.max(np.abs(res.logs["x5_hat"][m]), axis=0)
    rho = margin * peak
    return rho, {"peak_N_per_s": peak.tolist(), "margin": margin, "window_s": [t_arm, t_end],
                 "rho_N_per_s": rho.tolist(), "run": res}


def thesis_stats(t, e_deg, window) -> tuple[dict, float]:
    """max |e|, mean |e|, std of |e| (population), RMSE over ``window`` [s] (module docstring,
    :func:`hydrobs.sim.metrics.error_metrics`); ``e_deg`` (N,) in degrees. Also returns the std
    of the signed error (kept under "extra")."""
    from ..sim.metrics import error_metrics
    leaf = error_metrics(t, e_deg, window=window, unit="deg")
    signed = error_metrics(t, e_deg, window=window, unit="deg", std_of="signed")["std"]
    return leaf, signed


def stopped_at(res) -> float | None:
    """The time [s] of the last sample of a run that did not complete (diverged, failed or
    interrupted: ``res.status != "completed"``), None for a completed run."""
    if getattr(res, "status", "completed") == "completed":
        return None
    return float(res.t[-1]) if len(res.t) else -math.inf


def window_reached(res, window) -> bool:
    """True if ``res`` covers the whole ``window`` (t0, t1) [s]: a completed run always; a run
    that stopped only if its last sample is at or after t1 (a window it stopped inside would
    give statistics of part of the window as if of all of it)."""
    t = stopped_at(res)
    return t is None or t >= float(window[1]) - 1e-9 * max(1.0, abs(float(window[1])))


def case_metrics(results: dict, case: Ch3Case) -> tuple[dict, dict]:
    """Our statistics per controller/joint/window and the signed-error std (extra). A run that
    stopped early (:func:`stopped_at`) has only the windows it reached to their end
    (:func:`window_reached`); a joint with none is an empty dict."""
    ours, signed = {}, {}
    for mode, res in results.items():
        e = np.degrees(res.logs["z_1"])
        ours[mode], signed[mode] = {}, {}
        for j in range(2):
            sig = f"joint{j + 1}"
            ours[mode][sig], signed[mode][sig] = {}, {}
            for w, win in case.windows.items():
                if not window_reached(res, win):
                    continue
                leaf, sd = thesis_stats(res.t, e[:, j], win)
                ours[mode][sig][w] = leaf
                signed[mode][sig][w] = sd
    return ours, signed


def fault_report(res, case: Ch3Case) -> dict:
    """Detection delay per fault, false alarms before each onset, identification error of
    C_t in the faulty window (FTC run).

    A run that stopped early (:func:`stopped_at`) also gets ``stopped_at_s`` and
    ``fault_status`` per fault: "not reached" (stopped before its onset: delay None, false
    alarm None unless one was seen), "detected" or "not detected before the stop"; and if it
    stopped inside or before the faulty window, ``identification`` has None for the errors
    and final values. A completed run's report is unchanged (no extra keys)."""
    t = res.t
    s = res.logs["s"]
    C_hat = res.logs["C_hat"]
    C_t = res.truth["C_t"]
    t_stop = stopped_at(res)
    out = {"detection_delay_s": [], "false_alarm": [], "false_alarm_samples": [],
           "identification": {}}
    status = []
    for i, on in enumerate(case.onsets):
        before = (t < on)
        fa = int(np.sum(s[before, i] > 0))
        reached = t_stop is None or t_stop >= on
        out["false_alarm"].append(bool(fa > 0) if reached or fa > 0 else None)
        out["false_alarm_samples"].append(fa)
        after = np.flatnonzero((t >= on) & (s[:, i] > 0))
        out["detection_delay_s"].append(float(t[after[0]] - on) if after.size else None)
        status.append("not reached" if not reached else "detected" if after.size
                      else "not detected before the stop")
    w = case.windows["faulty"]
    if t_stop is not None:
        out["stopped_at_s"] = t_stop
        out["fault_status"] = status
        if not window_reached(res, w):
            out["identification"] = {"window_s": list(w), "max_rel_error": None,
                                     "mean_rel_error": None, "final_C_hat": None,
                                     "final_C_t": None}
            return out
    m = (t >= w[0]) & (t <= w[1])
    rel = np.abs(C_hat[m] - C_t[m]) / np.abs(C_t[m])
    out["identification"] = {
        "window_s": list(w),
        "max_rel_error": np.max(rel, axis=0).tolist(),
        "mean_rel_error": np.mean(rel, axis=0).tolist(),
        "final_C_hat": C_hat[-1].tolist(), "final_C_t": C_t[-1].tolist(),
    }
    return out


def control_authority(robot) -> dict:
    """The matched disturbance against the valve's authority at the reference's start:
    peak |f| = (A_1 - A_2) max|w| [N/s] and f_1 u_max [N/s] per cylinder."""
    from ..actuators.presets import hyq_actuators
    act = hyq_actuators(3)
    plant = build_plant(robot, None, faults=False)
    x0 = plant.static_state(SinusoidalReference()(0.0)[0])
    q, P1, P2 = x0[:2], x0[4:6], x0[6:8]
    md = _matched_disturbance()
    ts = np.linspace(0.0, 3.0, 3001)
    w_peak = max(abs(md.signal(t)) for t in ts)
    f_peak = np.abs(act.A1 - act.A2) * w_peak
    f1_pos = act.control_terms(q, np.zeros(2), P1, P2, np.ones(2))[0]
    f1_neg = act.control_terms(q, np.zeros(2), P1, P2, -np.ones(2))[0]
    auth = np.minimum(f1_pos, f1_neg) * act.u_max
    return {"w_peak_Pa_per_s": w_peak, "f_peak_N_per_s": f_peak.tolist(),
            "f1_umax_N_per_s": auth.tolist(), "ratio": (f_peak / auth).tolist(),
            "f_as_N_per_s_ratio": (w_peak / auth).tolist()}


def run_case(robot, case: Ch3Case, rho, *, modes=CONTROLLERS, progress: bool = False,
             dt: float = DT_CTRL, gains: BacksteppingFTCGains | None = None,
             plant_options: dict | None = None, label: str = "", sensors=None,
             keep_partial: bool = False) -> dict:
    """Run the given controllers on one case, measured through ``sensors`` (a
    :class:`hydrobs.sim.SensorSet`, the same seed for every controller; None: ideal sensors);
    returns ``{mode: SimResult}``. ``keep_partial=True``: a run that stops early (a
    :class:`hydrobs.errors.SimulationError`, e.g. diverged) gives its ``partial_result``
    (status not "completed"; :func:`case_metrics` and :func:`fault_report` then keep only what
    it reached) instead of raising; it still raises if nothing was recorded."""
    from ..errors import SimulationError
    out = {}
    for mode in modes:
        plant = build_plant(robot, case, **(plant_options or {}))
        ctrl = build_controller(robot, mode, rho=rho if mode == "FTC" else None, dt=dt,
                                gains=gains)
        t0 = time.time()
        try:
            out[mode] = _simulate(plant, ctrl, case.t_end, progress=progress,
                                  name=f"ch3-{case.name}{label}-{mode}", sensors=sensors)
        except SimulationError as exc:      # diverged or failed: report what it reached
            part = exc.partial_result
            if not keep_partial or part is None or not len(part.t):
                raise
            out[mode] = part
        if progress is True:
            print(f"[ch3] {case.name}{label} {mode}: {case.t_end:g} s simulated in "
                  f"{time.time() - t0:.0f} s wall", file=sys.stderr, flush=True)
    return out


# ----------------------------------------------------------------------------- report
#: label -> meaning: the "Key" under every table of tables.md (cases, controllers, runs)
KEYS = {
    "tables": "the table run of Tables 3-3..3-6: 100 s, faults at 40 s and 60 s, windows "
              "healthy 10-40 s and faulty 70-100 s",
    "figures": "the figure run of Figs. 3-6..3-14: 30 s, faults at 15 s and 25 s",
    "tables_no_joint_friction": "named variant (not the thesis's setup): the table run without "
                                "the joint friction of Table 3-1",
    "quick": "the quick run (`--quick`): 3.5 s, faults at 1.5 s and 1.8 s, windows healthy "
             "1-1.5 s and faulty 3-3.5 s",
    "authority": "the matched disturbance against the valve's authority (no run)",
    "FTC": "the proposed active fault-tolerant backstepping control (the thesis's 'Proposed "
           "control'): ESO + matched observer, fault detection (3.33), leakage identification "
           "(3.25) switched in after a detection",
    "Proposed control": "the thesis's name for FTC, the proposed active fault-tolerant "
                        "backstepping control",
    "BC2": "the thesis's BC2: the same backstepping with both disturbance observers, no fault "
           "detection or identification (what FTC is before a detection)",
    "BCA": "the thesis's BCA: the backstepping with the identification always active, no "
           "detection (adaptive from t = 0)",
    "calibration": "the healthy BC2 run (no faults) that sets the detection thresholds rho",
    "Thesis claims": "the ranking and qualitative statements of sec. 3.5.3 as checks on our "
                     "runs (`claims`): default = the table run (the figure run for the "
                     "claims only Figs. 3-10..3-14 show; the quick run in quick mode), a "
                     "variant column = that named case",
}


def _table_md(ours: dict, case_name: str, notes: str = "", health: dict | None = None) -> str:
    from ..report.tables import run_label
    titles = {"max": "Table 3-3: Maximum of the tracking errors",
              "mean": "Table 3-4: Average (mean of |e|) of the tracking errors",
              "std": "Table 3-5: Standard deviation (of |e|) of the tracking errors",
              "rmse": "Table 3-6: RMSE of the tracking errors"}
    lines = [f"## Case `{case_name}`\n", "Cells read `ours / thesis` [deg].\n"]
    for k, title in titles.items():
        lines.append(f"### {title}\n")
        lines.append("| Control strategies | Joint 1 Healthy | Joint 1 Faulty | Joint 2 Healthy | "
                     "Joint 2 Faulty |")
        lines.append("|---|---|---|---|---|")
        for c in CONTROLLERS:
            if c not in ours:
                continue
            cells = []
            for j in ("joint1", "joint2"):
                for w in ("healthy", "faulty"):
                    o = _stat(ours, c, j, w, k)
                    th = THESIS_TABLES[c][j][w][k]
                    cells.append(("–" if o is None else f"{o:.4f}") + f" / {th:.4f}")
            lines.append(f"| {run_label(THESIS_NAMES[c], (health or {}).get(c))} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    if any(_stat(ours, c, j, w, "max") is None for c in ours for j in ("joint1", "joint2")
           for w in ("healthy", "faulty")):
        lines.append("`–` = a window the run did not reach to its end (it stopped before: "
                     "no statistics from part of a window).\n")
    if notes:
        lines.append(notes + "\n")
    return "\n".join(lines)


def _fig_title(stem: str, case_name: str) -> str:
    """The title of figure ``<stem>_<case>.png`` (:data:`FIGURE_TITLES`) for one case."""
    return FIGURE_TITLES[f"{stem}_<case>.png"].replace("<case>", case_name)


def _save(fig, path: Path):
    """Save a figure of stacked axes with the time label on the bottom one only."""
    from ..report.figures import save_figure
    axes = [ax for ax in fig.axes if ax.get_label() != "inset_axes"]
    for ax in axes[:-1]:
        ax.set_xlabel("")
    return save_figure(fig, path)


def _figures(results: dict, case: Ch3Case, fig_dir: Path) -> list[str]:
    from ..report.figures import (distinct_styles, legend_outside, new_figure, plot_signals,
                                  shade_windows)
    written = []
    faults = [(on, case.t_end) for on in case.onsets]
    fault_label = "fault active (from its onset)"
    tag = f"{case.name}"
    # FTC equals BC2 until its first detection: distinct styles, FTC wide beneath the others
    sty = distinct_styles(list(CONTROLLERS), on_top=("FTC",))
    sty["reference"] = dict(color="k", lw=2.0, alpha=0.4, zorder=1)
    size = (7.6, 5.0)
    # every run against its own time axis (a run that stopped early is shorter); the
    # reference from the longest
    longest = max(results.values(), key=lambda r: len(r.t))

    def each_run(ax, series_of, ylabel, xlabel):
        for m, r in results.items():
            plot_signals(ax, r.t, {m: series_of(r)}, ylabel=ylabel, styles=sty, legend=False,
                         xlabel=xlabel)
    # 3-6 tracking (the errors themselves, fractions of a degree, are Fig. 3-7)
    fig, axes = new_figure(2, 1, title=_fig_title("fig3-6_tracking", tag), size=size)
    for j, ax in enumerate(axes):
        plot_signals(ax, longest.t, {"reference": np.degrees(longest.logs["q_d"][:, j])},
                     styles=sty, legend=False, xlabel="")
        each_run(ax, lambda r: np.degrees(r.y["q"][:, j]), f"q{j + 1} [deg]",
                 "t [s]" if j == 1 else "")
        shade_windows(ax, faults, label=fault_label)
    legend_outside(axes[0])
    written.append(_save(fig, fig_dir / f"fig3-6_tracking_{tag}.png"))
    # 3-7 errors
    fig, axes = new_figure(2, 1, title=_fig_title("fig3-7_errors", tag), size=size)
    for j, ax in enumerate(axes):
        each_run(ax, lambda r: np.degrees(r.logs["z_1"][:, j]), f"e{j + 1} [deg]",
                 "t [s]" if j == 1 else "")
        shade_windows(ax, faults, label=fault_label)
    legend_outside(axes[0])
    written.append(_save(fig, fig_dir / f"fig3-7_errors_{tag}.png"))
    if "FTC" in results:
        r = results["FTC"]
        pair = distinct_styles(["a", "b"], on_top=("b",))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-8_detection", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {f"switch s{j + 1}": r.logs["s"][:, j],
                                   f"true C_t{j + 1} / final value": r.truth["C_t"][:, j]
                                   / max(case.C_final[j], 1e-30)}, ylabel="[-]",
                         styles={f"switch s{j + 1}": pair["b"],
                                 f"true C_t{j + 1} / final value": pair["a"]},
                         legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-8_detection_{tag}.png"))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-9_identification", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {"true C_t": r.truth["C_t"][:, j] * 1e9,
                                   "identified": r.logs["C_hat"][:, j] * 1e9},
                         ylabel=f"C_t{j + 1} [1e-9 m^3/(s Pa)]",
                         styles={"true C_t": pair["a"], "identified": pair["b"]},
                         legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-9_identification_{tag}.png"))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-10_mismatched", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {"true d": r.truth["d"][:, j],
                                   "estimate": r.logs["tau_d_hat"][:, j]},
                         ylabel=f"d{j + 1} [N m]",
                         styles={"true d": pair["a"], "estimate": pair["b"]}, legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-10_mismatched_{tag}.png"))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-11_matched", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {"true x5": r.truth["f"][:, j] / 1e3,
                                   "estimate": r.logs["x5_hat"][:, j] / 1e3},
                         ylabel=f"x5_{j + 1} [kN/s]",
                         styles={"true x5": pair["a"], "estimate": pair["b"]}, legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-11_matched_{tag}.png"))
        for j in range(2):
            fig, axes = new_figure(1, 1,
                                   title=_fig_title(f"fig3-{12 + j}_pressures{j + 1}", tag),
                                   size=(7.6, 3.0))
            plot_signals(axes[0], r.t, {"P1": r.x[:, 4 + j] / 1e5, "P2": r.x[:, 6 + j] / 1e5},
                         ylabel="[bar]", styles={"P1": pair["a"], "P2": pair["b"]},
                         legend=False)
            shade_windows(axes[0], faults, label=fault_label)
            legend_outside(axes[0])
            written.append(_save(fig, fig_dir / f"fig3-{12 + j}_pressures{j + 1}_{tag}.png"))
    fig, axes = new_figure(2, 1, title=_fig_title("fig3-14_controls", tag), size=size)
    for j, ax in enumerate(axes):
        each_run(ax, lambda r: r.u[:, j], f"u{j + 1} [V]", "t [s]" if j == 1 else "")
        shade_windows(ax, faults, label=fault_label)
    legend_outside(axes[0])
    written.append(_save(fig, fig_dir / f"fig3-14_controls_{tag}.png"))
    return [str(p) for p in written]


#: {PNG file name pattern ("<case>" = the case name): title pattern} of the chapter's figures
#: (the thesis's numbers, Figs. 3-6..3-14)
FIGURE_TITLES = {
    "fig3-6_tracking_<case>.png": "Fig. 3-6: position tracking (<case> run)",
    "fig3-7_errors_<case>.png": "Fig. 3-7: tracking errors (<case> run)",
    "fig3-8_detection_<case>.png": "Fig. 3-8: fault detection, FTC (<case> run)",
    "fig3-9_identification_<case>.png": "Fig. 3-9: leakage identification, FTC (<case> run)",
    "fig3-10_mismatched_<case>.png": "Fig. 3-10: mismatched disturbance, FTC (<case> run)",
    "fig3-11_matched_<case>.png": "Fig. 3-11: matched disturbance x5, FTC (<case> run)",
    "fig3-12_pressures1_<case>.png": "Fig. 3-12: chamber pressures, cylinder 1, FTC (<case> run)",
    "fig3-13_pressures2_<case>.png": "Fig. 3-13: chamber pressures, cylinder 2, FTC (<case> run)",
    "fig3-14_controls_<case>.png": "Fig. 3-14: control signals (<case> run)",
}


def _stat(ours: dict, c: str, j: str, w: str, k: str) -> float | None:
    """ours[c][j][w][k], or None if that window is missing (a run that stopped before it)."""
    leaf = ours.get(c, {}).get(j, {}).get(w)
    return None if leaf is None else leaf[k]


def ranking_checks(ours: dict, tol: float = 0.05) -> dict:
    """The thesis's ranking per statistic and joint: faulty window FTC < BC2 and
    |FTC - BCA| <= tol BCA; healthy window |FTC - BC2| <= tol BC2 and FTC < BCA. A check that
    needs a window some run did not reach (:func:`case_metrics`) is None (not checked)."""
    out = {}

    def check(a, b, test):
        return None if a is None or b is None else bool(test(a, b))

    for j in ("joint1", "joint2"):
        for k in ("max", "mean", "std", "rmse"):
            f = {c: _stat(ours, c, j, "faulty", k) for c in CONTROLLERS}
            h = {c: _stat(ours, c, j, "healthy", k) for c in CONTROLLERS}
            out[f"{j}.{k}"] = {
                "faulty_FTC_beats_BC2": check(f["FTC"], f["BC2"], lambda a, b: a < b),
                "faulty_FTC_matches_BCA": check(f["FTC"], f["BCA"],
                                                lambda a, b: abs(a - b) <= tol * b),
                "healthy_FTC_matches_BC2": check(h["FTC"], h["BC2"],
                                                 lambda a, b: abs(a - b) <= tol * b),
                "healthy_FTC_beats_BCA": check(h["FTC"], h["BCA"], lambda a, b: a < b),
            }
    return out


def ratio_to_thesis(ours: dict) -> dict:
    """ours / thesis per controller, joint, window and statistic; None for a window the run
    did not reach."""
    def ratio(c, j, w, k):
        o = _stat(ours, c, j, w, k)
        return None if o is None else o / THESIS_TABLES[c][j][w][k]

    return {c: {j: {w: {k: ratio(c, j, w, k) for k in ("max", "mean", "std", "rmse")}
                    for w in ("healthy", "faulty")} for j in ("joint1", "joint2")}
            for c in ours}


def ranking_text(case_name: str, checks: dict) -> str:
    """The tables.md line of the ranking checks: the failed ones, and (only if there are
    any) those not checked because a run stopped before a window they need."""
    failed = sorted(f"{k}: {n}" for k, v in checks.items() for n, ok in v.items()
                    if ok is False)
    skipped = sorted(f"{k}: {n}" for k, v in checks.items() for n, ok in v.items()
                     if ok is None)
    text = (f"Case `{case_name}`: thesis ranking checks failed: "
            f"{'; '.join(failed) if failed else 'none'}.")
    if skipped:
        text += (" Not checked (a run stopped before a window they need): "
                 f"{'; '.join(skipped)}.")
    return text + "\n"


def fault_text(case_name: str, rho, faults: dict) -> str:
    """The tables.md line of the FTC run's detection and identification
    (:func:`fault_report`); a fault the run stopped before is "not reached"."""
    status = faults.get("fault_status")
    dd = [None if d is None else round(d, 4) for d in faults["detection_delay_s"]]
    if status:
        dd = ["not reached" if st == "not reached" else d for st, d in zip(status, dd)]
    ident = faults["identification"]["max_rel_error"]
    ident = (np.round(ident, 3).tolist() if ident is not None
             else "– (the run stopped before the end of the faulty window)")
    fa = faults["false_alarm"]
    if status:
        fa = ["not reached" if st == "not reached" and a is None else a
              for st, a in zip(status, fa)]
    stop = (f" (FTC stopped at t = {faults['stopped_at_s']:.4g} s)"
            if faults.get("stopped_at_s") is not None else "")
    return (f"Case `{case_name}`: thresholds rho = {np.round(rho, 1).tolist()} N/s; detection "
            f"delays {dd} s{stop}; false alarms before onset "
            f"{fa}; identification max relative error in the faulty "
            f"window {ident}.\n")


# ----------------------------------------------------------------------------- claims
#: tolerances of the claims (:func:`claims`) [A]: "equals" / "close to" = within CLAIM_TOL
#: relative (as :func:`ranking_checks`); "follows its reference" = max |e| at most
#: FOLLOW_SHARE of the reference's amplitude (0.5 rad, so 2.86 deg; the thesis's worst cell is
#: 1.81 deg); "very short" detection = at most DETECT_MAX_S (a quarter of the leakage's time
#: constant 1/rate = 2 s); identification error at most IDENT_MAX_REL relative; "well
#: estimated" = RMS estimation error at most ESTIMATE_MAX_REL of the RMS of the true signal;
#: "not affected" = an RMS at most UNAFFECTED_MAX_RATIO times the healthy one; "the pressures
#: change" = a mean chamber pressure that moves by at least PRESSURE_SHIFT_BAR.
CLAIM_TOL = 0.05
FOLLOW_SHARE = 0.10
DETECT_MAX_S = 0.5
IDENT_MAX_REL = 0.05
ESTIMATE_MAX_REL = 0.2
UNAFFECTED_MAX_RATIO = 1.25
PRESSURE_SHIFT_BAR = 1.0
#: the named variants the claims are also checked on (full mode): the figure run (another
#: reading of "after the faults": 3-13 s after each onset instead of 30-60 s) and the run
#: without joint friction (module docstring, closing note)
CLAIM_VARIANTS = ("figures", "tables_no_joint_friction")
_STATS = ("max", "mean", "std", "rmse")
_JOINTS = ("joint1", "joint2")


def _rms_in(t, v, window):
    """RMS over ``window`` (t0, t1) [s] of each column of ``v``, a list."""
    m = (t >= window[0]) & (t <= window[1])
    return np.sqrt(np.mean(np.asarray(v, float)[m] ** 2, axis=0)).tolist()


def figure_numbers(results: dict, case: Ch3Case) -> dict:
    """The numbers behind the claims that only the figures show (Figs. 3-10..3-14), from the
    figure runs ``{controller: SimResult}`` (decimated; :data:`FIGURE_HZ`) of ``case``.

    Windows: the case's "healthy" and "faulty" ones and "single_fault" = [first onset, second
    onset] (only fault 1 active). Per window (None where a run stopped before its end):
    ``u_rms_V[controller]`` (RMS control signal per joint [V]); for FTC,
    ``tracking_rmse_deg`` (per joint), ``tau_d_error_rel`` and ``x5_error_rel`` (RMS of the
    mismatched / matched estimation error over the RMS of the true term, per joint [-]) and
    ``pressure_mean_bar`` ({"P1": per cylinder, "P2": per cylinder} [bar])."""
    wins = {"healthy": tuple(case.windows["healthy"]),
            "single_fault": (float(case.onsets[0]), float(case.onsets[1])),
            "faulty": tuple(case.windows["faulty"])}
    out: dict = {"windows_s": {k: list(v) for k, v in wins.items()}, "u_rms_V": {}}
    for m, r in results.items():
        out["u_rms_V"][m] = {w: _rms_in(r.t, r.u, win) if window_reached(r, win) else None
                             for w, win in wins.items()}
    r = results.get("FTC")
    keys = ("tracking_rmse_deg", "tau_d_error_rel", "x5_error_rel", "pressure_mean_bar")
    for k in keys:
        out[k] = {w: None for w in wins}
    if r is None:
        return out
    for w, win in wins.items():
        if not window_reached(r, win):
            continue
        m = (r.t >= win[0]) & (r.t <= win[1])
        out["tracking_rmse_deg"][w] = _rms_in(r.t, np.degrees(r.logs["z_1"]), win)
        for k, est, true in (("tau_d_error_rel", "tau_d_hat", "d"),
                             ("x5_error_rel", "x5_hat", "f")):
            err = np.asarray(_rms_in(r.t, r.logs[est] - r.truth[true], win))
            ref = np.asarray(_rms_in(r.t, r.truth[true], win))
            out[k][w] = (err / np.maximum(ref, 1e-300)).tolist()
        out["pressure_mean_bar"][w] = {
            p: [float(np.mean(r.state(f"{p}_{a}")[m]) / 1e5) for a in ("hfe", "kfe")]
            for p in ("P1", "P2")}
    return out


def _g(d, *keys):
    """d[k0][k1]..., or None where a level is missing or None."""
    for k in keys:
        if not isinstance(d, Mapping) or d.get(k) is None:
            return None
        d = d[k]
    return d


def _beats(case: Mapping, winners, loser: str, window: str):
    """Every controller of ``winners`` strictly below ``loser`` in max, mean, std and RMSE of
    both joints in ``window``: (outcome, the failed comparisons, RMSE evidence)."""
    ours = case.get("controllers", {})
    fails, missing = [], False
    for c in winners:
        for j in _JOINTS:
            for k in _STATS:
                a, b = _stat(ours, c, j, window, k), _stat(ours, loser, j, window, k)
                if a is None or b is None:
                    missing = True
                elif not a < b:
                    fails.append(f"{c} {j} {k}")
    ev = "; ".join(f"{j} RMSE " + " / ".join(f"{c} {num(_stat(ours, c, j, window, 'rmse'))}"
                                              for c in (*winners, loser)) + " deg"
                   for j in _JOINTS)
    ok = None if missing else not fails
    n = len(winners) * len(_JOINTS) * len(_STATS)
    more = ", ..." if len(fails) > 4 else ""
    return ok, (ev + (f"; {len(fails)} of {n} not below {loser} ({', '.join(fails[:4])}{more})"
                      if fails else ""))


def _matches(case: Mapping, check: str, other: str, window: str):
    """The ranking check ``check`` of :func:`ranking_checks` (FTC within CLAIM_TOL of
    ``other``) in all four statistics of both joints."""
    ours = case.get("controllers", {})
    rc = ranking_checks(ours, tol=CLAIM_TOL)
    vals = {k: v[check] for k, v in rc.items()}
    ok = None if any(v is None for v in vals.values()) else all(vals.values())
    dev = []
    for j in _JOINTS:
        for k in _STATS:
            a, b = _stat(ours, "FTC", j, window, k), _stat(ours, other, j, window, k)
            if a is not None and b is not None and b:
                dev.append(abs(a - b) / b)
    ev = (f"largest |FTC - {other}| / {other} {num(max(dev) * 100 if dev else None, 2)} %"
          + (f"; off: {', '.join(k for k, v in vals.items() if v is False)}"
             if ok is False else ""))
    return ok, ev


def _p_follows(case):
    ours = case.get("controllers", {})
    lim = math.degrees(FOLLOW_SHARE * max(SinusoidalReference().amplitude))
    vals = [_stat(ours, c, j, w, "max") for c in CONTROLLERS for j in _JOINTS
            for w in ("healthy", "faulty")]
    if any(v is None for v in vals):
        return None, "a window not reached"
    worst = max(vals)
    return worst <= lim, f"largest max |e| {num(worst)} deg (limit {lim:.3g} deg)"


def _p_rmse_best(case):
    ours = case.get("controllers", {})
    fails, ev, missing = [], [], False
    for j in _JOINTS:
        for w in ("healthy", "faulty"):
            a = _stat(ours, "FTC", j, w, "rmse")
            others = [_stat(ours, c, j, w, "rmse") for c in ("BC2", "BCA")]
            if a is None or any(o is None for o in others):
                missing = True
                continue
            best = min(others)
            ev.append(f"{j} {w} {versus(a, best)}")
            if not a <= (1.0 + CLAIM_TOL) * best:
                fails.append(f"{j} {w}")
    text = "FTC vs best other: " + "; ".join(ev) + " deg"
    return (None if missing else not fails), text


def _faults(case):
    return _g(case, "extra", "fault_detection") or {}


def _p_detected(case):
    rep = _faults(case)
    dd, on = rep.get("detection_delay_s"), _g(case, "extra", "fault_onsets_s")
    if not dd or on is None:
        return None, "no detection record"
    late = [f"fault {i + 1}" for i, d in enumerate(dd) if d is not None and d > DETECT_MAX_S]
    t_stop = rep.get("stopped_at_s")
    for i, d in enumerate(dd):
        if d is None and (t_stop is None or t_stop >= on[i] + DETECT_MAX_S):
            late.append(f"fault {i + 1} (not detected)")
    ev = (f"delays {', '.join(num(d) for d in dd)} s (limit {DETECT_MAX_S:g} s)"
          + (f"; late: {', '.join(late)}" if late else ""))
    if late:
        return False, ev
    if any(d is None for d in dd):
        return None, ev + "; the run stopped before a fault could be detected"
    return True, ev


def _p_no_false_alarm(case):
    fa = _faults(case).get("false_alarm")
    if not fa:
        return None, "no detection record"
    if any(a is True for a in fa):
        return False, f"false alarms {fa} (samples {_faults(case).get('false_alarm_samples')})"
    if any(a is None for a in fa):
        return None, "an onset not reached"
    return True, f"false alarms before each onset {fa}"


def _p_step_by_step(case):
    dd = _faults(case).get("detection_delay_s")
    on = _g(case, "extra", "fault_onsets_s")
    if not dd or on is None or dd[0] is None:
        return None, "fault 1 not detected or not reached"
    t1 = on[0] + dd[0]
    if t1 >= on[1]:
        return False, f"joint 1 switched at {t1:.4g} s, after fault 2's onset {on[1]:g} s"
    if dd[1] is None:
        return None, f"joint 1 switched at {t1:.4g} s; fault 2 not detected or not reached"
    return True, (f"joint 1 switched at {t1:.4g} s (fault 1 at {on[0]:g} s), joint 2 at "
                  f"{on[1] + dd[1]:.4g} s (fault 2 at {on[1]:g} s)")


def _p_identified(case):
    e = _g(_faults(case), "identification", "max_rel_error")
    if e is None:
        return None, "faulty window not reached"
    return max(e) <= IDENT_MAX_REL, (f"max relative error in the faulty window "
                                     f"{', '.join(f'{x * 100:.2g} %' for x in e)} "
                                     f"(limit {IDENT_MAX_REL * 100:g} %)")


def _fig(case, key, *more):
    return _g(case, "extra", "figure_checks", key, *more)


def _p_estimated(key: str):
    def p(case):
        v = [_fig(case, key, w) for w in ("healthy", "faulty")]
        if any(x is None for x in v):
            return None, "no figure run over both windows"
        worst = max(max(x) for x in v)
        return worst <= ESTIMATE_MAX_REL, (
            "RMS error / RMS true, healthy " + ", ".join(f"{x:.3g}" for x in v[0])
            + "; faulty " + ", ".join(f"{x:.3g}" for x in v[1])
            + f" (limit {ESTIMATE_MAX_REL:g})")
    return p


def _p_mismatched_unaffected(case):
    h, f = _fig(case, "tau_d_error_rel", "healthy"), _fig(case, "tau_d_error_rel", "faulty")
    if h is None or f is None:
        return None, "no figure run over both windows"
    r = [b / a for a, b in zip(h, f)]
    return max(r) <= UNAFFECTED_MAX_RATIO, (
        "faulty / healthy relative error " + ", ".join(f"{x:.3g}" for x in r)
        + f" (limit {UNAFFECTED_MAX_RATIO:g})")


def _p_pressures_change(case):
    h, f = _fig(case, "pressure_mean_bar", "healthy"), _fig(case, "pressure_mean_bar", "faulty")
    if h is None or f is None:
        return None, "no figure run over both windows"
    shift = {f"{p} cyl {i + 1}": abs(f[p][i] - h[p][i]) for p in ("P1", "P2") for i in range(2)}
    return min(shift.values()) >= PRESSURE_SHIFT_BAR, (
        "mean shift " + ", ".join(f"{k} {v:.3g}" for k, v in shift.items())
        + f" bar (at least {PRESSURE_SHIFT_BAR:g})")


def _p_other_unaffected(case):
    h, s = _fig(case, "tracking_rmse_deg", "healthy"), _fig(case, "tracking_rmse_deg",
                                                           "single_fault")
    if h is None or s is None:
        return None, "no figure run over both windows"
    r = [b / a for a, b in zip(h, s)]
    return r[1] <= UNAFFECTED_MAX_RATIO, (
        f"joint 2 RMSE during fault 1 only / healthy {versus(s[1], h[1], 'deg')} = "
        f"{r[1]:.3g} (limit {UNAFFECTED_MAX_RATIO:g}; joint 1: {r[0]:.3g})")


def _p_controls_rise(case):
    u = _g(case, "extra", "figure_checks", "u_rms_V")
    if not u or any(_g(u, c, w) is None for c in CONTROLLERS for w in ("healthy", "faulty")):
        return None, "no figure run of every controller over both windows"
    fails = [f"{c} u{j + 1}" for c in CONTROLLERS for j in range(2)
             if not u[c]["faulty"][j] > u[c]["healthy"][j]]
    ev = "; ".join(f"{c} " + ", ".join(versus(u[c]["healthy"][j], u[c]["faulty"][j])
                                       for j in range(2)) for c in CONTROLLERS)
    return not fails, ("RMS u healthy vs faulty [V]: " + ev
                       + (f"; no rise: {', '.join(fails)}" if fails else ""))


def claims(cases: Mapping, *, quick: bool = False) -> list[dict]:
    """The thesis's ranking and qualitative statements of sec. 3.5.3 (Tables 3-3..3-6,
    Figs. 3-6..3-14) as checked predicates on ``cases`` (the "cases" of metrics.json, as
    :func:`report` builds them); entries of :func:`hydrobs.report.claims.claim`.

    Default configuration: the table run ``"tables"`` for the statements of the tables and of
    Figs. 3-6..3-9 (the table run is the thesis's steady-state version of the figure run:
    same plant, faults later), the figure run ``"figures"`` for those only its figures show
    (Figs. 3-10..3-14: :func:`figure_numbers`, stored under ``extra["figure_checks"]``);
    ``"quick"`` for all when ``quick``. Named variants (full mode, where present):
    ``"figures"`` (the transient reading: its faulty window starts 3 s after the second
    onset instead of 10 s) and ``"tables_no_joint_friction"``. "Except for the transient
    response" is read as: the faulty window, which starts after the transients. A predicate
    that needs a window or a number a run did not give is None (not checked). Tolerances:
    :data:`CLAIM_TOL` and the constants beside it."""
    from ..report.claims import claim

    def run(pred, default, variants):
        body = cases.get(default)
        ok, ev = pred(body) if body is not None else (None, "case not run")
        var, evs = {}, [f"{default}: {ev}"]
        for v in variants:
            if v in cases and v != default:
                var[v], e = pred(cases[v])
                evs.append(f"{v}: {e}")
        return ok, var, " | ".join(evs)

    main = "quick" if quick else "tables"
    fig_case = "quick" if quick else "figures"
    variants = () if quick else CLAIM_VARIANTS
    tag = fig_case
    spec = [
        ("tracking.follows", "Every controller keeps both joints on their reference "
         "trajectories.", "sec. 3.5.3, Fig. 3-6",
         f"max |e| of every controller, both joints, healthy and faulty windows, at most "
         f"{FOLLOW_SHARE * 100:g} % of the reference amplitude", _p_follows, main, variants,
         f"fig3-6_tracking_{tag}.png"),
        ("healthy.ftc_bc2_beat_bca", "Before the faults, FTC and BC2 track better than BCA "
         "(the matched disturbance is the main problem).", "sec. 3.5.3, Fig. 3-7, Tables "
         "3-3..3-6", "healthy window: FTC < BCA and BC2 < BCA in max, mean, std and RMSE of "
         "both joints", lambda c: _beats(c, ("FTC", "BC2"), "BCA", "healthy"), main,
         variants, f"fig3-7_errors_{tag}.png"),
        ("faulty.ftc_bca_beat_bc2", "After the faults, except for the transient, FTC and BCA "
         "track better than BC2 (the faults dominate the matched disturbance).",
         "sec. 3.5.3, Figs. 3-7 and 3-11, Tables 3-3..3-6",
         "faulty window (after the transients): FTC < BC2 and BCA < BC2 in max, mean, std "
         "and RMSE of both joints", lambda c: _beats(c, ("FTC", "BCA"), "BC2", "faulty"),
         main, variants, f"fig3-7_errors_{tag}.png"),
        ("healthy.ftc_equals_bc2", "In healthy conditions FTC inherits BC2's performance.",
         "sec. 3.5.3, Tables 3-3..3-6",
         f"healthy window: |FTC - BC2| <= {CLAIM_TOL * 100:g} % of BC2 in max, mean, std "
         "and RMSE of both joints", lambda c: _matches(c, "healthy_FTC_matches_BC2", "BC2",
                                                       "healthy"),
         main, variants, None),
        ("faulty.ftc_equals_bca", "In faulty conditions FTC inherits BCA's performance "
         "(it switches to the identification joint by joint).", "sec. 3.5.3, Tables 3-3..3-6",
         f"faulty window: |FTC - BCA| <= {CLAIM_TOL * 100:g} % of BCA in max, mean, std and "
         "RMSE of both joints", lambda c: _matches(c, "faulty_FTC_matches_BCA", "BCA",
                                                   "faulty"),
         main, variants, None),
        ("rmse.ftc_best", "FTC has the best RMSE of the three controllers, healthy and "
         "faulty.", "sec. 3.5.3, Table 3-6; sec. 3.6",
         f"RMSE of FTC at most (1 + {CLAIM_TOL:g}) x the lower of BC2's and BCA's, each "
         "joint and window", _p_rmse_best, main, variants, None),
        ("detection.fast", "The detection law detects both faults in a very short time.",
         "sec. 3.5.3, Fig. 3-8", f"both faults detected, each within {DETECT_MAX_S:g} s of "
         "its onset (FTC run)", _p_detected, main, variants,
         f"fig3-8_detection_{tag}.png"),
        ("detection.no_false_alarm", "The detection law raises no alarm before a fault.",
         "sec. 3.5.3, Fig. 3-8", "no switch s_i set before fault i's onset (FTC run)",
         _p_no_false_alarm, main, variants, f"fig3-8_detection_{tag}.png"),
        ("detection.step_by_step", "FTC switches from BC2 to BCA step by step, each joint "
         "at its own fault.", "sec. 3.5.3, Figs. 3-7 and 3-8",
         "joint 1 detected after fault 1 and before fault 2's onset, joint 2 detected after "
         "fault 2 (FTC run)", _p_step_by_step, main, variants,
         f"fig3-8_detection_{tag}.png"),
        ("identification.converges", "The adaptive identification recovers the magnitude and "
         "shape of both leakage faults.", "sec. 3.5.3, Fig. 3-9",
         f"max |C_hat - C_t| / C_t over the faulty window at most {IDENT_MAX_REL * 100:g} % "
         "for both faults (FTC run)", _p_identified, main, variants,
         f"fig3-9_identification_{tag}.png"),
        ("mismatched.estimated", "The mismatched DOB estimates the mismatched lumped "
         "disturbance well.", "sec. 3.5.3, Fig. 3-10",
         f"RMS(tau_d_hat - d) / RMS(d) at most {ESTIMATE_MAX_REL:g}, both joints, healthy "
         "and faulty windows (FTC, figure run)", _p_estimated("tau_d_error_rel"), fig_case,
         (), f"fig3-10_mismatched_{tag}.png"),
        ("mismatched.unaffected_by_faults", "The mismatched estimation is not affected by the "
         "leakage faults.", "sec. 3.5.3, Fig. 3-10",
         f"relative mismatched estimation error in the faulty window at most "
         f"{UNAFFECTED_MAX_RATIO:g} x the healthy one, both joints (FTC, figure run)",
         _p_mismatched_unaffected, fig_case, (), f"fig3-10_mismatched_{tag}.png"),
        ("matched.estimated_after_faults", "The matched DOB estimates the matched lumped "
         "term well, even after the faults.", "sec. 3.5.3, Fig. 3-11",
         f"RMS(x5_hat - x5) / RMS(x5) at most {ESTIMATE_MAX_REL:g}, both joints, healthy "
         "and faulty windows (FTC, figure run)", _p_estimated("x5_error_rel"), fig_case, (),
         f"fig3-11_matched_{tag}.png"),
        ("pressures.change_after_fault", "After a leakage fault the pressures of both "
         "chambers of its cylinder change.", "sec. 3.5.3, Figs. 3-12 and 3-13",
         f"mean P1 and P2 of each cylinder, faulty vs healthy window, differ by at least "
         f"{PRESSURE_SHIFT_BAR:g} bar (FTC, figure run)", _p_pressures_change, fig_case, (),
         f"fig3-12_pressures1_{tag}.png"),
        ("pressures.other_actuator_unaffected", "A fault in one actuator does not affect "
         "the performance of the other.", "sec. 3.5.3, Figs. 3-12 and 3-13",
         f"joint-2 tracking RMSE between the two onsets (fault 1 only, its transient "
         f"included) at most {UNAFFECTED_MAX_RATIO:g} x the healthy window's (FTC, figure "
         "run)", _p_other_unaffected, fig_case, (), f"fig3-13_pressures2_{tag}.png"),
        ("controls.rise_after_faults", "When the faults occur the control signals grow, "
         "to make up for the lost actuator efficiency.", "sec. 3.5.3, Fig. 3-14",
         "RMS of u_i in the faulty window above the healthy window's, every controller and "
         "joint (figure run)", _p_controls_rise, fig_case, (),
         f"fig3-14_controls_{tag}.png"),
    ]
    out = []
    for cid, text, source, pred_text, pred, default, var, figure in spec:
        ok, vv, ev = run(pred, default, var)
        out.append(claim(cid, text, source, pred_text, ok, variants=vv, evidence=ev,
                         figure=figure))
    return out


# ----------------------------------------------------------------------------- jobs
#: the cases whose runs the figures show, and the rate they are drawn at [Hz] (the metrics use
#: every DT_CTRL sample; the saved runs/*.npz have the rate of ``hydrobs reproduce --runs-hz``)
FIGURE_CASES = ("figures", "quick")
FIGURE_HZ = 1000.0
#: estimated wall time per simulated second of one run [s] and of the compile job [s] (job
#: order and time estimate)
COST_PER_SIM_S = 2.3
COMPILE_COST_S = 25.0
#: name of the job that compiles the chapter's kernels before its runs start
COMPILE_JOB = "compile"


def _calibration_name(case: Ch3Case) -> str:
    return "calibration" if not case.plant_options else f"calibration_{case.name}"


def _cases(quick: bool) -> dict:
    return {"quick": QUICK_CASE} if quick else dict(CASES)


def _calibration_t(quick: bool) -> float:
    return QUICK_CALIBRATION_T if quick else CALIBRATION_T


def _compile_job(ctx, *, quick: bool) -> dict:
    """Job: every plant configuration under every controller for a few ticks (FTC detecting
    at once, so its identification runs too), so that the compiled kernels are on disk
    before the runs start: the runs then load them instead of compiling them in every
    worker process at the same time."""
    import hydrobs
    robot = hydrobs.load_robot("hyq_leg")
    seen, n = [], 0
    for case in _cases(quick).values():
        if case.plant_options in seen:
            continue
        seen.append(case.plant_options)
        for mode, faults in [(m, True) for m in CONTROLLERS] + [("BC2", False)]:
            plant = build_plant(robot, case, **dict(case.plant_options, faults=faults))
            ctrl = build_controller(robot, mode, rho=np.full(2, 1e-9) if mode == "FTC"
                                    else None, t_arm=0.0)
            _simulate(plant, ctrl, 3 * DT_CTRL)
            n += 1
    return {"configurations": n}


def _calibration_job(ctx, *, t_end: float, plant_options: dict, run_file: str) -> dict:
    """Job: the healthy calibration run; returns rho and the thresholds' record."""
    import hydrobs
    robot = hydrobs.load_robot("hyq_leg")
    rho, cal = calibrate_thresholds(robot, t_end=t_end, progress=ctx.progress,
                                    plant_options=plant_options)
    run = cal.pop("run")
    ctx.save_run(run, run_file)
    from ..report.tables import health_entry
    return {"rho": rho, "info": cal, "health": health_entry(run)}


def _case_job(ctx, *, case: Ch3Case, mode: str, calibration: str | None, run_file: str,
              figures: bool) -> dict:
    """Job: one controller on one case; the metrics from every sample here, the run saved
    decimated; returns the metrics (and, for a figure case, the run at :data:`FIGURE_HZ`)."""
    from ..runner import decimate, every_for
    import hydrobs
    robot = hydrobs.load_robot("hyq_leg")
    rho = ctx.deps[calibration]["rho"] if calibration else None
    res = run_case(robot, case, rho, modes=(mode,), progress=ctx.progress,
                   plant_options=case.plant_options, keep_partial=True)[mode]
    ours, signed = case_metrics({mode: res}, case)
    counters = {k: v for k, v in res.counters.items() if k != "wall_time_s"}
    from ..report.tables import health_entry
    out = {"ours": ours[mode], "signed": signed[mode], "counters": counters,
           "health": health_entry(res),
           "faults": fault_report(res, case) if mode == "FTC" else None,
           "figure_run": decimate(res, every_for(res, FIGURE_HZ)) if figures else None}
    ctx.save_run(res, run_file)
    return out


def jobs(quick: bool = False) -> list:
    """The chapter's runs as independent jobs (:mod:`hydrobs.runner`): a short job compiling
    the kernels (:func:`_compile_job`), then one healthy calibration per plant configuration
    and every controller on every case; the FTC runs depend on their case's calibration (its
    thresholds rho). Every run starts at t = 0 (module docstring, "Runs": why the
    bit-identical prefixes are not reused)."""
    from ..runner import Job
    out = [Job(COMPILE_JOB, _compile_job, kwargs=dict(quick=quick), cost=COMPILE_COST_S)]
    cals: dict = {}
    t_cal = _calibration_t(quick)
    for cname, case in _cases(quick).items():
        cal = _calibration_name(case)
        if cal not in cals:
            tag = "" if not case.plant_options else "_" + case.name
            cals[cal] = Job(cal, _calibration_job,
                            kwargs=dict(t_end=t_cal, plant_options=dict(case.plant_options),
                                        run_file=f"ch3_calibration{tag}.npz"),
                            deps=(COMPILE_JOB,), cost=COST_PER_SIM_S * t_cal, t_end=t_cal)
            out.append(cals[cal])
        for mode in CONTROLLERS:
            dep = cal if mode == "FTC" else COMPILE_JOB
            out.append(Job(f"{cname}-{mode}", _case_job,
                           kwargs=dict(case=case, mode=mode,
                                       calibration=cal if mode == "FTC" else None,
                                       run_file=f"ch3_{cname}_{mode}.npz",
                                       figures=cname in FIGURE_CASES),
                           deps=(dep,), cost=COST_PER_SIM_S * case.t_end, t_end=case.t_end))
    return out


PREFIX_NOTE = ("Every run starts at t = 0. Bit-identical prefixes are recomputed (143 of the "
               "708 simulated seconds): the calibration equals the table run's BC2 over its "
               "first 9 s, the figure runs equal the table runs up to 15 s and FTC equals BC2 "
               "until its first detection (the leakage is exactly 0 before its onset); reusing "
               "them needs a simulation that resumes from a checkpoint (see the chapter's "
               "module docstring).")


def report(out_dir: Path, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and the figures from the jobs' values (see :func:`jobs`)."""
    import hydrobs
    from . import convergence
    from ..report.claims import claims_markdown
    from ..report.tables import (health_markdown, keys_markdown, quick_banner,
                                 write_metrics_csv, write_metrics_json)
    from ..sim.result import atomic_write
    out_dir = Path(out_dir)
    robot = hydrobs.load_robot("hyq_leg")
    t_cal = _calibration_t(quick)
    doc_cases = {}
    md = ["# Chapter 3: active fault-tolerant control of the hydraulic HyQ leg"
          + (" (quick mode)" if quick else "") + "\n"]
    if quick:
        md.append(quick_banner(QUICK_CONTAINS))
    md.append(f"Plant RK4 step {DT_PLANT:g} s, controller period {DT_CTRL:g} s. "
              f"Thresholds: {RHO_MARGIN} x the healthy peak of |x5_hat| after "
              f"{T_ARM:g} s of a {t_cal:g} s healthy run. Statistics from every "
              f"{DT_CTRL:g} s sample, figures drawn at {FIGURE_HZ:g} Hz."
              + ("" if quick else f" {PREFIX_NOTE}") + "\n")
    md.append(convergence.statement("ch3", quick=quick))
    intro_end = len(md)
    for cname, case in _cases(quick).items():
        cal = results[_calibration_name(case)]
        rho = cal["rho"]
        runs = {m: results[f"{cname}-{m}"] for m in CONTROLLERS}
        ours = {m: r["ours"] for m, r in runs.items()}
        signed = {m: r["signed"] for m, r in runs.items()}
        faults = runs["FTC"]["faults"]
        thesis = {c: THESIS_TABLES[c] for c in CONTROLLERS} if case.thesis else {}
        health = {m: r["health"] for m, r in runs.items() if r.get("health")}
        if cal.get("health"):
            health["calibration"] = cal["health"]
        doc_cases[cname] = {
            "controllers": ours, "thesis": thesis, "health": health,
            "extra": {"t_end_s": case.t_end, "fault_onsets_s": list(case.onsets),
                      "windows_s": {k: list(v) for k, v in case.windows.items()},
                      "std_of_signed_error_deg": signed, "fault_detection": faults,
                      "ranking": ranking_checks(ours), "ratio_to_thesis": ratio_to_thesis(ours),
                      "thresholds": cal["info"], "plant_options": case.plant_options,
                      "dt_plant_s": DT_PLANT, "dt_ctrl_s": DT_CTRL,
                      "counters": {m: r["counters"] for m, r in runs.items()}},
        }
        if cname in FIGURE_CASES:
            doc_cases[cname]["extra"]["figure_checks"] = figure_numbers(
                {m: r["figure_run"] for m, r in runs.items()}, case)
        note = ("Thesis values are for the 100 s table run; this quick run only checks the "
                "pipeline." if cname == "quick" else "")
        if cname == "tables_no_joint_friction":
            note = ("Named variant (not the thesis's setup): the table run without the joint "
                    "friction of Table 3-1, to show which modelling difference sets the knee's "
                    "gap to the thesis.")
        if cname != "figures":
            md.append(_table_md(ours, cname, note, health))
        else:
            md.append(f"## Case `{cname}`\n\n(Figures only: its statistics are in "
                      "metrics.json.)\n")
        md.append(keys_markdown([cname] + [THESIS_NAMES[c] for c in CONTROLLERS]
                                + list(CONTROLLERS) + list(health), KEYS))
        md.append(health_markdown(health))
        md.append(ranking_text(cname, ranking_checks(ours)))
        md.append(fault_text(cname, rho, faults))
        if cname in FIGURE_CASES:
            _figures({m: r["figure_run"] for m, r in runs.items()}, case, out_dir / "figures")
    doc_cases.setdefault("authority", {"controllers": {}, "thesis": {},
                                       "extra": control_authority(robot)})
    items = claims(doc_cases, quick=quick)
    md.insert(intro_end, claims_markdown(items) + "\n"
              + keys_markdown(["Thesis claims"] + [v for v in CLAIM_VARIANTS
                                                   if v in doc_cases], KEYS))
    doc = write_metrics_json(out_dir / "metrics.json", "ch3", doc_cases, quick=quick,
                             claims=items)
    write_metrics_csv(out_dir / "metrics.csv", "ch3", doc_cases)
    text = "\n".join(md)
    atomic_write(out_dir / "tables.md", lambda f: f.write(text.encode("utf-8")))
    return doc


def run_chapter(out_dir: Path, *, quick: bool = False, progress: bool = False) -> dict:
    """Reproduce chapter 3 into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then :func:`report`."""
    from ..runner import run_serially
    return run_serially(jobs(quick), report, out_dir, quick=quick, progress=progress)


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch3`)."""
    from .robustness import ch3 as study
    return study.jobs(quick)


def robustness_report(d, results: dict, *, quick: bool = False) -> dict:
    """The robustness study's tables and figures into ``d`` (``<out>/ch3/robustness``)."""
    from .robustness import ch3 as study
    return study.report(d, results, quick=quick)


CHAPTER = Chapter(id="ch3", title="Chapter 3: active fault-tolerant backstepping control of the "
                  "hydraulic HyQ leg (internal-leakage faults)", run=run_chapter,
                  jobs=jobs, report=report,
                  robustness_jobs=robustness_jobs, robustness_report=robustness_report,
                  description="FTC vs BC2 vs BCA, Tables 3-3..3-6, Figs. 3-6..3-14")
