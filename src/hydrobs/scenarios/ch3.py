"""Chapter 3 reproduced: active fault-tolerant backstepping control of the hydraulic HyQ leg
under matched/mismatched disturbances and internal-leakage faults (thesis section 3.5).

Setup [T = thesis, A = our documented assumption, MODEL_DATA.md sec. 1]
-----------------------------------------------------------------------
- Plant: :class:`hydrobs.plants.HydraulicLeg` on ``load_robot("hyq_leg")`` with the Table 3-1/3-2
  parameters [T], HyQ mounting geometry [S, MODEL_DATA], joint friction 10 N m s/rad + 1 N m
  tanh(q_dot), cylinder friction 50 N s/m + 5 N tanh(c_dot) [T], foot load
  F_d = [10, -20](1 - e^-t) N [T].
- Matched disturbance [A, MODEL_DATA.md sec. 1]: the printed f_i = 3.75e7 sin(2 pi t/3) +
  1.25e7 sin(4 pi t/3) is read as the pressure-rate modelling error w [Pa/s] of eq. 3.6 in
  each chamber of each cylinder (w_1 = w_2 = w), so that f = A_1 w_1 - A_2 w_2 = (A_1 - A_2) w,
  at most about 3.9e3 N/s: well inside the valve authority f_1 u_max (about 1e6 N/s at mid
  pressures, :func:`control_authority` and ``tests/test_ch3_scenario.py``). Read as N/s (the
  literal units of f_i) it would be about 15 times what the valve delivers at 12 V.
  Open reading, studied and not settled: the natural readings are named configurations
  (:data:`MATCHED_READINGS`, ``matched_reading`` of :func:`build_plant` and of the ch3 sweep
  builder; ``examples/sweeps/ch3_matched_readings.toml``, results in ``docs/sweeps.md``). As
  N/s no controller tracks (against Fig. 3-6): rejected. Of the others, sec. 3.5.3's two
  statements (BC2 beats BCA before the faults "since the matched disturbance is the main
  problem", BCA beats BC2 after them) hold on both joints, by RMSE, under ``chamber1``
  (f = A_1 w) alone on the thesis plant; ``same_sign`` fails the first on the knee,
  ``opposite_sign`` the second on both joints. But the knee carries our known 5x gap (the
  joint friction, see the named run without it), and the other evidence points the other way:
  without the joint friction ``chamber1`` fails the second statement on both joints (FTC
  0.292 / 1.00 deg against BC2's 0.213 / 0.329) where ``same_sign`` fails it on the knee only
  (0.495 against 0.303; its healthy ranking then holds in every cell); and on the hip, the
  joint our runs match best, ``same_sign`` gives the thesis's magnitudes (BCA 0.182 / 0.210
  deg against Table 3-6's 0.173 / 0.182) where ``chamber1`` gives 1.8 times them (0.310 /
  0.316). The evidence does not decide, so the default stays the documented reading of
  MODEL_DATA.md ("w in each chamber": ``same_sign``); ``chamber1`` is kept by name.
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
  (:data:`DT_CTRL`). The other natural reading is chapter 5's stated rate, controllers and
  observers at 1e-3 s. The thesis's magnitudes rule it out for these gains: with every
  disturbance, friction and fault off, BC2 at 1 kHz tracks at 0.073 / 0.325 deg RMS (hip /
  knee, 4-10 s; at 1e-4 s: 0.0002 / 0.0020), so the sampling alone would cost the knee more
  than Table 3-6's whole healthy RMSE with every disturbance on (0.219 deg). That is Remark 4's
  sampling effect (``tests/test_ch3_readings.py``, slow). Run at both rates anyway
  (``examples/sweeps/ch3_controller_rate.toml``, table run, RMSE healthy / faulty [deg]):
  at 1 kHz FTC 0.172 / 0.191 hip, 1.148 / 1.311 knee, BCA's healthy knee 1.281 above BC2's
  1.148 (at 1e-4 s it is below: 1.068 against 1.142), detection 0.120 / 0.180 s, thresholds
  9674 / 8091 N/s; at 2 kHz in between (BCA 1.146 against BC2 1.145). The slower rate gets
  the thesis's healthy ranking on the knee through the sampling error it adds to BCA's, not
  by a smaller modelling gap (the knee stays 5x Table 3-6), so it stays a sweep, not the
  default.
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

Beyond the thesis: a named improvement
--------------------------------------
:data:`IMPROVED_GAINS` (:data:`IMPROVED_LABEL`, a named configuration, not the thesis's): every
gain the thesis's except two, each from a stated rule.

1. The mismatched observer (3.19) at omega_e1 = 2000 rad/s instead of 150. Theorem 1 bounds the
   observer's error by the disturbance rate over its bandwidth, and the knee's error follows
   1/omega_e1 (healthy BC2, 4-10 s, under the chamber-1 reading: 1.14, 0.269, 0.141 deg at 150,
   600, 1200 rad/s); the bandwidth is set by the sampling, with the ratio omega_e dt = 0.2 the
   thesis uses where it gives a rate (chapter 5: 200 rad/s at 1 ms), i.e. 2000 rad/s at
   DT_CTRL = 1e-4 s.
2. The pressure loop (3.39) twice as fast as the loop it feeds: k_3 = :data:`SEPARATION` x k_2
   = 140 (the separation factor of chapter 4's named improvement). After a detection the FTC
   runs as BCA with the matched observer switched off (Remark 3), so only this loop's feedback
   rejects the matched disturbance, and its residual falls as 1/k_3: with rule 1 alone BCA
   tracks the knee at 0.392 deg RMS with no fault at all (a healthy 16 s run, 10-16 s; BC2
   0.0806), and the FTC misses Table 3-6's faulty knee cell (0.482 deg against 0.307); with
   k_3 = 140 BCA's knee floor is 0.193 deg.

On the table run (thresholds recalibrated with these gains: 5368 / 4886 N/s), against Table
3-6's FTC RMSE with the joint friction on: joint 1 0.00721 / 0.0620 deg (healthy / faulty)
against 0.149 / 0.182, joint 2 0.0531 / 0.231 against 0.219 / 0.307: below the thesis in all
four cells; both faults detected (0.055 s, 0.097 s), no false alarm, identification within
0.93 % / 1.99 %. The chapter's job runs it (``tables.md``, "Named improvement").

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
calibration, 45 s of figure runs, 80 s of FTC. Every run starts at t = 0 all the same: at
about 0.11 CPU s per simulated second (the compiled tick loop) reuse would save about 16 CPU
s, 8 s of wall on two cores, while each resumed run would need a checkpoint carrying its
prefix's 10 kHz record, since its metrics span the prefix (the FTC table metrics use 10-40 s,
which is BC2's prefix): 60-260 MB per checkpoint passed between processes (about 650 bytes per
tick), plus a simulation that resumes from one (plant state, a copy of the controller; FTC
also a BC2 controller switched to FTC), which :func:`hydrobs.sim.simulate` does not offer. The
one reuse possible without it, the thresholds from the table run's BC2 record, saves 18 s
(2.5 %) but makes each FTC run wait for a whole 100 s BC2 run (a chain of 200 simulated
seconds instead of 109): not done either.

Where our numbers differ from the thesis's
------------------------------------------
``tables.md`` of a run holds the numbers, the thesis's beside them and the claims table (each
ranking or statement of sec. 3.5.3 checked on the runs). Two named variants run beside the
thesis's setup to show the causes of the largest differences: ``tables_no_joint_friction``
(the knee's error is set by the joint friction of Table 3-1 on the light lower leg, which the
third-order ESO tracks with a lag, not by the matched disturbance) and the gain and sampling
studies of the notebook.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._jit import kernel
from ..contracts import is_own_method
from ..control.backstepping_ftc import (BacksteppingFTC, BacksteppingFTCGains,
                                        DifferentiatorSettings)
from ..sim.metrics import health_entry
from .registry import Chapter

__all__ = ["CHAPTER", "THESIS_TABLES", "SinusoidalReference", "Ch3Case", "CASES", "QUICK_CASE",
           "build_plant", "build_controller", "calibrate_thresholds", "run_case",
           "case_metrics", "fault_report", "stopped_at", "window_reached", "thesis_stats",
           "control_authority", "run_chapter", "jobs", "MATCHED_READINGS", "MATCHED_READING",
           "IMPROVED_GAINS", "IMPROVED_LABEL", "improved_job",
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


@kernel
def sinusoid_rows(t, out, omega, kj):
    """The rows of ``out`` (4, n) at ``t`` [s]: off + a sin(w t), a w cos(w t), -a w^2 sin(w t),
    -a w^3 cos(w t), from the per-joint factors ``kj[j] = (off, a, a w, -a w^2, -a w^3)``,
    entry by entry (the same IEEE products and sums as the array formulas)."""
    s = math.sin(omega * t)
    c = math.cos(omega * t)
    for j in range(len(kj)):
        off, a, aw, naw2, naw3 = kj[j]
        out[0, j] = a * s + off
        out[1, j] = aw * c
        out[2, j] = naw2 * s
        out[3, j] = naw3 * c


@dataclass(frozen=True)
class SinusoidalReference:
    """q_d(t) = offset + amplitude sin(omega t) per joint and its first three derivatives.

    Attributes: offset (n,) [rad], amplitude (n,) [rad], omega [rad/s]."""

    offset: tuple = (-0.2, 1.4)
    amplitude: tuple = (0.5, 0.5)
    omega: float = 4.0 * math.pi / 3.0

    def __post_init__(self) -> None:
        # the constant factors of the four rows, built once (the controller reads the reference
        # every tick), per joint: off, a, a w, -a w^2, -a w^3, each formed exactly as in the
        # formulas
        w = self.omega
        a = np.asarray(self.amplitude, float)
        rows = (np.asarray(self.offset, float), a, a * w, -a * w * w, -a * w ** 3)
        object.__setattr__(self, "_kj", tuple(zip(*(r.tolist() for r in rows))))

    def into(self, t: float, out: np.ndarray) -> np.ndarray:
        """Write (q_d, q_d_dot, q_d_ddot, q_d_dddot) at ``t`` [s] as the rows of ``out``
        (4, n) without allocating (:func:`sinusoid_rows`)."""
        sinusoid_rows.py_func(t, out, self.omega, self._kj)
        return out

    @property
    def compiled_into(self):
        """``(fn, args)``: ``fn(t, out, *args)`` is :meth:`into` as a compiled kernel (the
        compiled tick loop's reference, :meth:`BacksteppingFTC.compiled_step`); None when
        ``into`` is not this class's own (overridden or replaced)."""
        if not is_own_method(self, "into", _SINUSOID_INTO):
            return None
        return sinusoid_rows, (float(self.omega), self._kj)

    def __call__(self, t: float):
        """(q_d, q_d_dot, q_d_ddot, q_d_dddot) at ``t`` [s], four fresh (n,) arrays."""
        return tuple(self.into(t, np.empty((4, len(self._kj)))))


#: the reference's own into (compiled_into is its compiled form only)
_SINUSOID_INTO = SinusoidalReference.into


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


#: named configuration beyond the thesis (module docstring, "Beyond the thesis"): the
#: mismatched observer at omega_e1 dt = 0.2
IMPROVED_GAINS = BacksteppingFTCGains(omega_e1=2000.0,        # = 0.2 / DT_CTRL
                                      k_3=140.0)               # = SEPARATION * k_2
#: the separation rule of :data:`IMPROVED_GAINS`: the pressure loop (3.39) this many times
#: faster than the loop it feeds (3.37), the factor chapter 4's named improvement uses
SEPARATION = 2.0
#: the improvement's name in tables.md and metrics.json (case ``"improved"``), and its jobs'
IMPROVED_LABEL = "FTC [omega_e1 = 2000, k_3 = 140]"
IMPROVED_CALIBRATION = "calibration-improved"

#: the printed matched disturbance s(t) = 3.75e7 sin(2 pi t / 3) + 1.25e7 sin(4 pi t / 3) [T]
MATCHED_TERMS = ((3.75e7, 2.0 * math.pi / 3.0, 0.0), (1.25e7, 4.0 * math.pi / 3.0, 0.0))
#: the natural readings of where s(t) enters (MODEL_DATA.md sec. 1): chamber gains (w1, w2)
#: per cylinder of the pressure-rate disturbances w = gain s [Pa/s] of eq. 3.6, so that
#: x3_dot carries f = A_1 w_1 - A_2 w_2. "load_force_rate" reads s as f itself [N/s]
#: (w_1 = s / A_1); its gains depend on the cylinder and are filled in by build_plant.
MATCHED_READINGS = {
    "same_sign": ((1.0, 1.0), (1.0, 1.0)),          # default [A]: f = (A_1 - A_2) s
    "opposite_sign": ((1.0, 1.0), (-1.0, -1.0)),    # f = (A_1 + A_2) s
    "chamber1": ((1.0, 1.0), (0.0, 0.0)),           # f = A_1 s
    "load_force_rate": None,                        # f = s [N/s], as printed
}
#: the default reading of the matched disturbance (the module docstring gives the evidence)
MATCHED_READING = "same_sign"


def _matched_disturbance(reading: str = MATCHED_READING, actuators=None):
    from ..errors import ParameterError
    from ..plants.hydraulic_leg import MatchedDisturbance
    if reading not in MATCHED_READINGS:
        raise ParameterError(f"matched_reading = {reading!r}; choose one of "
                             f"{list(MATCHED_READINGS)}")
    gains = MATCHED_READINGS[reading]
    if gains is None:
        A1 = tuple(float(a) for a in actuators.A1)
        gains = ((1.0 / A1[0], 1.0 / A1[1]), (0.0, 0.0))
    return MatchedDisturbance(MATCHED_TERMS, w1_gain=gains[0], w2_gain=gains[1])


def build_plant(robot, case: Ch3Case | None, *, faults: bool = True, joint_friction: bool = True,
                cylinder_friction: bool = True, foot_load: bool = True, matched: bool = True,
                matched_reading: str = MATCHED_READING, **leg_options):
    """The chapter-3 plant; each disturbance can be switched off (for tests and the runs that
    remove one modelling difference). ``case=None`` or ``faults=False``: no leakage fault.
    ``matched_reading``: where the printed matched disturbance enters
    (:data:`MATCHED_READINGS`; the default is the thesis reproduction's). ``leg_options``
    (``compiled``, ``native``) go to :class:`~hydrobs.plants.hydraulic_leg.HydraulicLeg`."""
    from ..actuators.presets import hyq_actuators, hyq_cylinder_friction, hyq_joint_friction
    from ..plants.hydraulic_leg import HydraulicLeg
    from ..timesignals import Onset
    leak = None
    if faults and case is not None:
        leak = tuple(Onset(C, t_on=on, rate=case.rate) for on, C in zip(case.onsets, case.C_final))
    act = hyq_actuators(3)
    return HydraulicLeg(
        robot, act,
        cylinder_friction=hyq_cylinder_friction(3) if cylinder_friction else None,
        joint_friction=hyq_joint_friction() if joint_friction else None,
        foot_force=Onset((10.0, -20.0), rate=1.0) if foot_load else None,
        matched_disturbance=_matched_disturbance(matched_reading, act) if matched else None,
        leakage=leak, **leg_options)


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
    from ..errors import ParameterError
    if not (math.isfinite(t_arm) and math.isfinite(t_end) and 0.0 <= t_arm < t_end):
        raise ParameterError(
            f"calibrate_thresholds: t_end = {t_end!r} s and t_arm = {t_arm!r} s must satisfy "
            f"0 <= t_arm < t_end (the peak is taken over [t_arm, t_end]); the thesis's "
            f"window is t_arm = {T_ARM:g} s to t_end = {CALIBRATION_T:g} s")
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
        e = np.degrees(res.logs["z1"])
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


def control_authority(robot, matched_reading: str = MATCHED_READING) -> dict:
    """The matched disturbance under ``matched_reading`` (:data:`MATCHED_READINGS`) against
    the valve's authority at the reference's start: peak |f| = |A_1 g_1 - A_2 g_2| max|s|
    [N/s] (g: the reading's chamber gains, s: the printed signal) and f_1 u_max [N/s] per
    cylinder; ``f_as_N_per_s_ratio`` reads s itself as f."""
    from ..actuators.presets import hyq_actuators
    act = hyq_actuators(3)
    plant = build_plant(robot, None, faults=False)
    x0 = plant.static_state(SinusoidalReference()(0.0)[0])
    q, P1, P2 = x0[:2], x0[4:6], x0[6:8]
    md = _matched_disturbance(matched_reading, act)
    ts = np.linspace(0.0, 3.0, 3001)
    w_peak = max(abs(md.signal(t)) for t in ts)
    g1, g2 = (np.asarray(g, dtype=float) for g in (md.w1_gain, md.w2_gain))
    f_peak = np.abs(act.A1 * g1 - act.A2 * g2) * w_peak
    f1_pos = act.control_terms(q, np.zeros(2), P1, P2, np.ones(2))[0]
    f1_neg = act.control_terms(q, np.zeros(2), P1, P2, -np.ones(2))[0]
    auth = np.minimum(f1_pos, f1_neg) * act.u_max
    return {"matched_reading": matched_reading, "w_peak_Pa_per_s": w_peak,
            "f_peak_N_per_s": f_peak.tolist(), "f1_umax_N_per_s": auth.tolist(),
            "ratio": (f_peak / auth).tolist(), "f_as_N_per_s_ratio": (w_peak / auth).tolist()}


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
    # how the runs will call Pinocchio (the bridge is built here, once per machine)
    return {"configurations": n, "plant_rigid_body": plant.rigid_body_path,
            "controller_tick": ctrl.tick_path}


def _calibration_job(ctx, *, t_end: float, plant_options: dict, run_file: str,
                     gains: BacksteppingFTCGains | None = None) -> dict:
    """Job: the healthy calibration run (the thesis's gains, or ``gains``); returns rho and
    the thresholds' record."""
    import hydrobs
    robot = hydrobs.load_robot("hyq_leg")
    rho, cal = calibrate_thresholds(robot, t_end=t_end, progress=ctx.progress,
                                    plant_options=plant_options, gains=gains)
    run = cal.pop("run")
    ctx.save_run(run, run_file)
    return {"rho": rho, "info": cal, "health": health_entry(run)}


def _case_job(ctx, *, case: Ch3Case, mode: str, calibration: str | None, run_file: str,
              figures: bool, gains: BacksteppingFTCGains | None = None) -> dict:
    """Job: one controller on one case (the thesis's gains, or ``gains``); the metrics from
    every sample here, the run saved decimated; returns the metrics (and, for a figure case,
    the run at :data:`FIGURE_HZ`)."""
    from ..runner import decimate, every_for
    import hydrobs
    robot = hydrobs.load_robot("hyq_leg")
    rho = ctx.deps[calibration]["rho"] if calibration else None
    res = run_case(robot, case, rho, modes=(mode,), progress=ctx.progress,
                   plant_options=case.plant_options, keep_partial=True, gains=gains)[mode]
    ours, signed = case_metrics({mode: res}, case)
    counters = {k: v for k, v in res.counters.items() if k != "wall_time_s"}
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
    # the named improvement (module docstring, "Beyond the thesis"): its own thresholds, FTC on
    # the table run (the quick case in quick mode)
    main = QUICK_CASE if quick else CASES["tables"]
    out.append(Job(IMPROVED_CALIBRATION, _calibration_job,
                   kwargs=dict(t_end=t_cal, plant_options={}, gains=IMPROVED_GAINS,
                               run_file="ch3_calibration_improved.npz"),
                   deps=(COMPILE_JOB,), cost=COST_PER_SIM_S * t_cal, t_end=t_cal))
    out.append(Job(improved_job(quick), _case_job,
                   kwargs=dict(case=main, mode="FTC", calibration=IMPROVED_CALIBRATION,
                               run_file=f"ch3_{main.name}_FTC_improved.npz", figures=False,
                               gains=IMPROVED_GAINS),
                   deps=(IMPROVED_CALIBRATION,), cost=COST_PER_SIM_S * main.t_end,
                   t_end=main.t_end))
    return out


def improved_job(quick: bool = False) -> str:
    """The name of the job that runs :data:`IMPROVED_GAINS` (FTC on the table run)."""
    return f"{'quick' if quick else 'tables'}-FTC-improved"


def run_chapter(out_dir: Path, *, quick: bool = False, progress: bool = False) -> dict:
    """Reproduce chapter 3 into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then the report
    (:func:`hydrobs.report.chapters.ch3.report`, the chapter's hook)."""
    from ..runner import run_serially
    return run_serially(jobs(quick), CHAPTER.report, out_dir, quick=quick, progress=progress)


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch3`)."""
    from .robustness import ch3 as study
    return study.jobs(quick)


CHAPTER = Chapter(id="ch3", title="Chapter 3: active fault-tolerant backstepping control of the "
                  "hydraulic HyQ leg (internal-leakage faults)",
                  run=run_chapter, jobs=jobs, report="hydrobs.report.chapters.ch3:report",
                  robustness_jobs=robustness_jobs,
                  robustness_report="hydrobs.report.chapters.robustness.ch3:report",
                  description="FTC vs BC2 vs BCA, Tables 3-3..3-6, Figs. 3-6..3-14")
