"""Chapter 5: contouring control of the mini excavator during surface flattening [T 5.5].

Cases [T 5.5.3] (5 s, plant RK4 1e-4 s, controllers and ESO 1e-3 s):

* ``case1`` horizontal surface y = -0.6 m (theta = 0), bucket orientation phi = 60 deg,
  F_d = [-300 N, -100 N, -300 N m] at the bucket tip from 2.5 s;
* ``case2`` 45 deg slope through (2, 0.5) m, F_d = [-150 N, -100 N, -300 N m] from 2.5 s.

Controllers (Table 5-3 gains): the proposed ESO + BLF contouring controller (5.19, 5.33),
PD-CCC (5.40), DCC and ESO-DCC (5.41); prescribed bound k_n(t) = 0.195 e^{-5t} + 0.005 m.

Choices where the thesis is silent [A] (reported in ``meta`` and the tables):

* arm-speed joystick signal (Fig. 5-7 missing): qdot_2 = 0 for t < 1 s, then +0.2 rad/s
  (11.5 deg/s) from q2(0) = -110 deg to q2(5 s) = -64.2 deg. That keeps the bucket linkage
  workable: J_a3 = dc3/dq3 stays above 0.08 m (case 1) / 0.10 m (case 2); opening the arm
  further toward q2 = -30 deg drives J_a3 to 0 (the four-bar's singular pose, where (5.15)'s
  J_a^-T blows up). Workable arm range used: q2 in [-110, -64] deg.
* case-2 bucket orientation ("calculated to make the bottom tangential to the targeted
  surface"): phi = 60 deg + theta = 105 deg, i.e. the bucket keeps the attitude it has relative
  to the surface in case 1.
* start: at rest with the bucket tip 20 mm above the target line (eps_n(0) = -0.02 m, 10 % of
  k_n(0)), on the reference's tangential position and orientation.
* cylinder damping D = 1000 N s/m per cylinder (plant only; unknown to the controllers).
* F_d enters (5.4) as a load on the left side: the environment pushes on the tip with -F_d.
* DCC velocities: first-order filtered backward difference, 500 rad/s.
* PD-CCC: joint-torque PD mapped to cylinder forces through J_a^-T, eps_q = J^-1 T^-1
  [eps_n, 0, 0] (see :mod:`hydrobs.control.pd_ccc`).
* phi = 60 deg is used as printed: with eq. 5.1 it puts the bucket pin 0.50 m below the tip
  (the tip points up and forward); the plant has no ground contact, so only the kinematics
  matter, and the URDF's bucket range [110, 260] deg is built for it.
* metrics windows: the whole run (its max is the 20 mm start), ``t >= 1 s`` (working mode) and
  ``t >= 2.5 s`` (after the load step).

What we measured (full mode; ``tables.md`` has every number):

* the thesis configuration (Table 5-3, ESO 200 rad/s, literal barrier term with weight
  1 m^2/s^2, 1 kHz) keeps |eps_n| < k_n at every sample of both cases: smallest margin 1.91 mm
  (38 % of k_n) in case 1 and 2.61 mm (52 %) in case 2, both 12-13 ms after the load step.
  The ESO's integrated disturbance error after the step matches the ideal 3 step / omega_e
  (bucket: 4.5 rad/s); the incremental barrier gain at the worst sample is only 0.15 / dt^2,
  far from the sampled loop's limit, and only the first 2-3 samples (the 20 mm start) saturate.
* ESO-DCC (no barrier) leaves the bound in case 1 (peak 6.45 mm) and comes within 0.29 mm in
  case 2; DCC leaves it in both (no disturbance compensation); PD-CCC stays inside but with a
  2-3.5 mm steady error (no gravity compensation).
* stress study (load x3, not the thesis scenario): the literal barrier, once crossed, traps the
  error outside (its sign flips) for the rest of the run; the clipped barrier brings it back
  within a few samples; omega_e = 400 with the clipped barrier keeps case 2 and nearly case 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ..errors import ParameterError
from ..report.claims import num, versus
from .registry import slug

DEG = math.pi / 180.0

#: Arm-speed joystick signal [A]: step time [s], speed [rad/s], initial arm angle [rad].
ARM_T_START = 1.0
ARM_SPEED = 0.2
ARM_Q2_START = -110.0 * DEG
#: Initial normal offset of the tip [m] (negative: above the line) [A].
EPS_N0 = -0.02
#: Plant damping [N s/m] [A].
DAMPING = (1000.0, 1000.0, 1000.0)


@dataclass(frozen=True)
class Ch5Case:
    """One surface-flattening scenario [T 5.5.3]."""

    name: str
    title: str
    theta: float          # surface slope [rad]
    x0: float             # a point of the surface [m]
    y0: float
    phi: float            # bucket orientation [rad]
    F_d: tuple            # tip load of (5.4) [N, N, N m]
    onset: float = 2.5    # [s]
    t_end: float = 5.0    # [s]


CASES = {
    "case1": Ch5Case("case1", "Case 1: horizontal motion (slope 0 deg, y = -0.6 m, phi = 60 deg)",
                     0.0, 0.0, -0.6, 60.0 * DEG, (-300.0, -100.0, -300.0)),
    "case2": Ch5Case("case2", "Case 2: slope motion (45 deg through (2, 0.5) m, phi = 105 deg)",
                     45.0 * DEG, 2.0, 0.5, 105.0 * DEG, (-150.0, -100.0, -300.0)),
}

#: plant RK4 step [s] (the thesis: "a sampling time 1e-4 s and automatic solver")
DT_PLANT = 1e-4
CONTROLLERS = ("Proposed controller", "PD-CCC", "DCC", "ESO-DCC")


@dataclass
class Ch5Setup:
    """Everything one case needs: robot, linkage, reference, plant, start state."""

    case: Ch5Case
    robot: object
    linkage: object
    reference: object
    plant: object
    x0: np.ndarray
    bound: object
    meta: dict = field(default_factory=dict)


def _initial_state(reference, robot, theta: float, eps_n0: float) -> np.ndarray:
    """Joint angles putting the tip at r_d(0) - eps_n0 n (same tangential position and
    orientation), by Newton iterations on eq. 5.1; zero velocity."""
    from ..control.task_frame import TaskFrame
    ref = reference(0.0)
    frame = TaskFrame(theta)
    r_target = ref.r - frame.to_cartesian(np.array([eps_n0, 0.0, 0.0]))
    q = ref.q.copy()
    for _ in range(50):
        dr = r_target - robot.task_pose(q)
        if np.max(np.abs(dr)) < 1e-13:
            break
        q = q + np.linalg.solve(robot.task_jacobian(q), dr)
    return np.concatenate((q, np.zeros(3)))


#: Smallest |dc_i/dq_i| [m] accepted along the reference (J_a^-T of eq. 5.15 grows as 1/J_a).
JA_MIN = 0.03


def _check_linkage_workable(reference, linkage, t_end: float) -> None:
    """Raise ParameterError when the reference drives a cylinder near its singular pose."""
    for t in np.linspace(0.0, t_end, 101):
        q = reference(float(t)).q
        ja = np.abs(np.diag(linkage.jacobian(q)))
        if ja.min() < JA_MIN:
            j = int(np.argmin(ja))
            raise ParameterError(
                f"at t = {t:.2f} s the reference reaches q = {np.degrees(q).round(1)} deg where "
                f"|J_a{j + 1}{j + 1}| = {ja[j]:.4f} m < {JA_MIN} m (the {('boom', 'arm', 'bucket')[j]} "
                f"linkage is near its singular pose and (5.15) needs J_a^-T); keep the arm "
                f"motion inside q2 in about [-110, -64] deg (lower the arm speed or the horizon)")


def build_case(name: str, *, eps_n0: float = EPS_N0, arm_speed: float = ARM_SPEED,
               t_end: float | None = None, load: bool = True) -> Ch5Setup:
    """Build robot, linkage, reference generator, plant and start state of a case."""
    import hydrobs
    from ..actuators import presets
    from ..control.contouring_blf import PrescribedBound
    from ..control.surface_flattening import (ArmSpeedProfile, ExcavatorKinematics,
                                              SurfaceFlatteningReference, TargetSurface)
    from ..plants.excavator import ForceDrivenExcavator, TipLoad
    if name not in CASES:
        raise ParameterError(f"unknown chapter-5 case {name!r}; choose one of {sorted(CASES)}")
    case = CASES[name]
    t_end = case.t_end if t_end is None else float(t_end)
    robot = hydrobs.load_robot("mini_excavator")
    linkage = presets.excavator_linkage()
    surface = TargetSurface(case.theta, case.x0, case.y0)
    arm = ArmSpeedProfile(ARM_Q2_START, arm_speed, ARM_T_START)
    reference = SurfaceFlatteningReference(surface, case.phi, arm, ExcavatorKinematics())
    reference.check_range(t_end, robot.q_min, robot.q_max)
    _check_linkage_workable(reference, linkage, t_end)
    plant = ForceDrivenExcavator(robot, linkage, damping=DAMPING,
                                 force_limits=presets.EXCAVATOR_FORCE_LIMITS,
                                 load=TipLoad(case.F_d, case.onset) if load else None)
    x0 = _initial_state(reference, robot, case.theta, eps_n0)
    bound = PrescribedBound()
    q2_lo, q2_hi = arm.q2_range(t_end)
    meta = {"chapter": "ch5", "case": name, "title": case.title,
            "target_surface": {"theta": case.theta, "x0": case.x0, "y0": case.y0,
                               "points": surface.points([-2.0, 2.0]).tolist()},
            "k_n": {"k_0": bound.k_0, "k_inf": bound.k_inf, "rate": bound.rate,
                    "formula": "k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf [m]"},
            "phi": case.phi, "F_d": list(case.F_d), "onset": case.onset,
            "arm_speed": {"t_start": arm.t_start, "speed": arm.speed, "q2_start": arm.q2_start,
                          "q2_range": [q2_lo, q2_hi]},
            "eps_n0": eps_n0, "damping": list(DAMPING)}
    return Ch5Setup(case, robot, linkage, reference, plant, x0, bound, meta)


def make_controller(setup: Ch5Setup, name: str, *, dt: float = 1e-3, omega_e: float = 200.0,
                    barrier=None):
    """One of the four controllers of the comparison, with the Table 5-3 gains."""
    from ..control.contouring_blf import BLFContouringController
    from ..control.dcc import DCCController, ESODCCController
    from ..control.pd_ccc import PDCCCController
    args = (setup.robot.copy(), setup.linkage, setup.reference, setup.case.theta)
    if name == "Proposed controller":
        return BLFContouringController(*args, bound=setup.bound, dt=dt, omega_e=omega_e,
                                       barrier=barrier)
    if name == "ESO-DCC":
        return ESODCCController(*args, dt=dt, omega_e=omega_e, bound=setup.bound)
    if name == "DCC":
        return DCCController(*args, dt=dt, bound=setup.bound)
    if name == "PD-CCC":
        return PDCCCController(*args, dt=dt, bound=setup.bound)
    raise ParameterError(f"unknown controller {name!r}; choose one of {CONTROLLERS}")


# ============================================================================ running
#: Windows of the statistics [s]: whole run, working mode (after the arm-speed step), and
#: after the load step.
WINDOWS = {"whole run": (0.0, None), "t >= 1 s": (1.0, None), "t >= 2.5 s": (2.5, None)}

#: Named variants of the proposed controller run beside the thesis configuration (full mode).
VARIANTS = {
    "Proposed [omega_e = 400]": {"omega_e": 400.0},
    "Proposed [barrier clipped at 0.9 k_n]": {"barrier": {"guard": "clip", "rho": 0.9}},
}

#: Stress study (full mode only; NOT the thesis scenario): the load tripled, 3 s horizon, the
#: thesis configuration against the two variants combined. It shows how the sampled BLF loop
#: fails once the ESO lag is large enough, and what the guard changes.
STRESS_LOAD_FACTOR = 3.0
STRESS_T_END = 3.0
STRESS_CONFIGS = {
    "Proposed (thesis configuration)": {},
    "Proposed [omega_e = 400]": {"omega_e": 400.0},
    "Proposed [barrier clipped at 0.9 k_n]": {"barrier": {"guard": "clip", "rho": 0.9}},
    "Proposed [omega_e = 400, barrier clipped at 0.9 k_n]":
        {"omega_e": 400.0, "barrier": {"guard": "clip", "rho": 0.9}},
}

def run_one(setup: Ch5Setup, controller_name: str, *, t_end: float, progress: bool = False,
            omega_e: float = 200.0, barrier=None, dt_ctrl: float = 1e-3, label: str | None = None,
            sensors=None):
    """Simulate one controller on one case; a diverged run returns its partial result.
    ``sensors``: a :class:`hydrobs.sim.SensorSet` between the plant's measured joint angles
    ("q") and the controller (None: ideal sensors)."""
    from ..control.contouring_blf import BarrierTerm
    from ..errors import SimulationDivergedError
    from ..sim import loop
    if isinstance(barrier, dict):
        barrier = BarrierTerm(**barrier)
    ctrl = make_controller(setup, controller_name, dt=dt_ctrl, omega_e=omega_e, barrier=barrier)
    meta = dict(setup.meta, controller=label or controller_name)
    name = f"{setup.case.name}-{label or controller_name}"
    try:
        return loop.simulate(setup.plant, ctrl, t_end=t_end, x0=setup.x0, dt_plant=DT_PLANT,
                             dt_ctrl=dt_ctrl, progress=progress, name=name, meta=meta,
                             sensors=sensors)
    except SimulationDivergedError as err:
        return err.partial_result


def bound_report(res, onset: float) -> dict:
    """Smallest margin k_n(t) - |eps_n(t)| over the run and whether the bound was left."""
    t = res.t
    m = res.logs["margin"]
    eps_n = res.logs["eps"][:, 0]
    i = int(np.argmin(m))
    after = t >= onset
    return {"min_margin_mm": float(m[i] * 1e3), "t_min_margin_s": float(t[i]),
            "violated": bool(np.any(m <= 0.0)), "n_samples_outside": int(np.sum(m <= 0.0)),
            "min_margin_after_onset_mm": float(m[after].min() * 1e3) if after.any() else None,
            "peak_eps_n_after_onset_mm": float(np.abs(eps_n[after]).max() * 1e3)
            if after.any() else None,
            "min_margin_over_bound_pct": float(100.0 * np.min(m / res.logs["k_n"])),
            "status": res.status, "samples": int(len(t))}


def case_metrics(res) -> dict:
    """{signal: {window: stats}} of one run (contouring, tangential [mm], orientation [deg])."""
    from ..sim.metrics import error_metrics
    eps = res.logs["eps"]
    out = {}
    for j, (sig, scale, unit) in enumerate((("contouring error", 1e3, "mm"),
                                            ("tangential error", 1e3, "mm"),
                                            ("orientation error", 180.0 / math.pi, "deg"))):
        out[sig] = {}
        for w, (t0, t1) in WINDOWS.items():
            if res.t[-1] >= t0:
                out[sig][w] = error_metrics(res.t, eps[:, j], window=(t0, t1), scale=scale,
                                            unit=unit)
    return out


def eso_report(res, onset: float) -> dict:
    """ESO lag against the load step: the step of the true x_e3 = -M^-1 tau_f, how long the
    estimate takes to come within 10 % of it, and the integral of the estimation error over
    the 0.2 s after onset (theory for an ideal third-order ESO: 3 * step / omega_e)."""
    if res.params.get("controller", {}).get("velocity") != "eso" or "x_e3" not in res.truth:
        return {}
    t = res.t
    after = t >= onset
    if not after.any() or not (t < onset).any():
        return {}
    err = res.logs["x3_hat"] - res.truth["x_e3"]
    step = res.truth["x_e3"][after][0] - res.truth["x_e3"][t < onset][-1]
    out = {"x_e3_step": step.tolist(), "unit": "rad/s^2 (boom, arm, bucket)"}
    settle, integ = [], []
    win = after & (t <= onset + 0.2)
    dt = float(t[1] - t[0])
    for j in range(3):
        big = np.flatnonzero(after & (np.abs(err[:, j]) > 0.1 * abs(step[j])))
        settle.append(float(t[big[-1]] + dt - onset) if big.size else 0.0)
        integ.append(float(np.sum(err[win, j]) * dt))
    out["time_to_10pct_s"] = settle
    out["error_integral_0.2s"] = integ
    return out


def barrier_gain(res, dt: float) -> dict:
    """Incremental gain of the barrier term at the sample of smallest margin, times dt^2:
    ``w (k^2 + eps^2) / (k^2 - eps^2)^2 dt^2`` (a sampled loop with a stiffness g goes unstable
    near g dt^2 ~ 1)."""
    bar = res.params.get("controller", {}).get("barrier")
    if not bar:
        return {}
    m = res.logs["margin"]
    i = int(np.argmin(m))
    e, k = float(res.logs["eps"][i, 0]), float(res.logs["k_n"][i])
    if abs(e) >= k:
        return {"barrier_gain_dt2": None, "note": "outside the bound"}
    g = bar["weight"] * (k * k + e * e) / (k * k - e * e) ** 2
    return {"barrier_gain_per_s2": g, "barrier_gain_dt2": g * dt * dt}


#: Windows of :func:`claim_data` [s, relative to the load step t_s = 2.5 s unless noted]: the
#: overshoot after the step, the settled error before it, the settled error at the end of the
#: 5 s run, and the force change after the two events of Figs. 5-10/5-14 (arm-speed step at
#: 1 s, load step) against the change over the time just before each event.
OVERSHOOT_WINDOW = 0.1
SETTLED_BEFORE = 0.5
SETTLED_END = (2.0, 2.5)
FORCE_JUMP_AFTER = 0.05
FORCE_JUMP_BEFORE = 0.1
#: the window of the boom-force sign of Fig. 5-14 [s, absolute]
BOOM_SIGN_WINDOW = (3.0, 5.0)


def _reached(t: np.ndarray, t1: float) -> bool:
    """Whether the run's samples reach ``t1`` [s] (within 1.5 sample periods)."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return len(t) > 0 and float(t[-1]) >= t1 - 1.5 * dt


def claim_data(res, onset: float) -> dict:
    """The scalars the chapter's claims (:func:`claims`) need beyond :func:`case_metrics` and
    :func:`bound_report`, from one run; an entry whose window the run did not reach is None.

    * ``peak_eps_n_overshoot_mm``: max |eps_n| over [t_s, t_s + 0.1 s] [mm] (t_s: load step);
    * ``mean_abs_eps_n_before_mm``: mean |eps_n| over [t_s - 0.5 s, t_s) (settled, loaded
      only by the arm motion) [mm];
    * ``mean_abs_eps_n_end_mm``: mean |eps_n| over [t_s + 2.0 s, t_s + 2.5 s] (settled after
      the load step) [mm];
    * ``force_jump_N``: ``{"1": {...}, "2.5": {...}}`` per event time t_e (arm-speed step,
      load step): ``after`` = max over cylinders and [t_e, t_e + 50 ms] of |u(t) - u(t_e^-)|,
      ``before`` = max over cylinders and [t_e - 100 ms, t_e) of |u(t) - u(t_e - 100 ms)| [N];
    * ``boom_force_before_N``: mean boom-cylinder force over [t_s - 0.5 s, t_s) [N];
      ``boom_force_max_3_5s_N`` / ``boom_force_min_3_5s_N``: its max / min over [3 s, 5 s];
    * ESO runs only (else absent): ``eso_start_settle_s``: the time after which the
      lumped-disturbance estimation error |x3_hat - x_e3| of every joint stays within 10 % of
      its peak over [0, 1 s) (the start transient) [s]; ``eso_q_err_peak_deg`` /
      ``eso_v_err_peak_deg_s``: ``{"before": peak over [t_s - 0.5 s, t_s), "after": peak
      over [t_s, t_s + 0.1 s]}`` of max over joints |q - q_hat| [deg] / |v - v_hat| [deg/s];
      ``tau_f_rms_before_Nm`` / ``tau_f_hat_rms_before_Nm``: per joint RMS of the true /
      estimated lumped disturbance over [1 s, t_s) [N m]."""
    t = res.t
    eps_n = np.abs(res.logs["eps"][:, 0]) * 1e3
    u = res.u

    def win(t0, t1, closed=True):
        if len(t) == 0 or not _reached(t, t1 if closed else t1 - 1e-9) or t[0] > t0:
            return None
        m = (t >= t0) & ((t <= t1) if closed else (t < t1))
        return m if m.any() else None

    def stat(f, x, m):
        return None if m is None else float(f(x[m]))

    out = {"t_end_s": float(t[-1]) if len(t) else 0.0,
           "peak_eps_n_overshoot_mm": stat(np.max, eps_n, win(onset, onset + OVERSHOOT_WINDOW)),
           "mean_abs_eps_n_before_mm": stat(np.mean, eps_n,
                                            win(onset - SETTLED_BEFORE, onset, False)),
           "mean_abs_eps_n_end_mm": stat(np.mean, eps_n, win(onset + SETTLED_END[0],
                                                             onset + SETTLED_END[1]))}
    jumps = {}
    for te in (ARM_T_START, onset):
        ma = win(te, te + FORCE_JUMP_AFTER)
        mb = win(te - FORCE_JUMP_BEFORE, te, False)
        if ma is None or mb is None:
            jumps[f"{te:g}"] = None
            continue
        ib = np.flatnonzero(mb)
        jumps[f"{te:g}"] = {"after": float(np.abs(u[ma] - u[ib[-1]]).max()),
                            "before": float(np.abs(u[mb] - u[ib[0]]).max())}
    out["force_jump_N"] = jumps
    out["boom_force_before_N"] = stat(np.mean, u[:, 0], win(onset - SETTLED_BEFORE, onset,
                                                            False))
    mw = win(*BOOM_SIGN_WINDOW)
    out["boom_force_max_3_5s_N"] = stat(np.max, u[:, 0], mw)
    out["boom_force_min_3_5s_N"] = stat(np.min, u[:, 0], mw)
    if (res.params.get("controller", {}).get("velocity") == "eso" and "x_e3" in res.truth
            and "q_hat" in res.logs):
        e3 = np.abs(res.logs["x3_hat"] - res.truth["x_e3"])
        m0 = win(0.0, ARM_T_START, False)
        if m0 is not None:
            settle = 0.0
            for j in range(e3.shape[1]):
                ej = e3[m0, j]
                big = np.flatnonzero(ej > 0.1 * ej.max())
                settle = max(settle, float(t[m0][big[-1]] + (t[1] - t[0])) if big.size else 0.0)
            out["eso_start_settle_s"] = settle
        else:
            out["eso_start_settle_s"] = None
        eq = np.degrees(np.abs(res.x[:, :3] - res.logs["q_hat"])).max(axis=1)
        ev = np.degrees(np.abs(res.x[:, 3:] - res.logs["v_hat"])).max(axis=1)
        mb = win(onset - SETTLED_BEFORE, onset, False)
        ma = win(onset, onset + OVERSHOOT_WINDOW)
        out["eso_q_err_peak_deg"] = {"before": stat(np.max, eq, mb), "after": stat(np.max, eq, ma)}
        out["eso_v_err_peak_deg_s"] = {"before": stat(np.max, ev, mb),
                                       "after": stat(np.max, ev, ma)}
        m1 = win(ARM_T_START, onset, False)
        rms = (lambda x: None if m1 is None else
               np.sqrt(np.mean(x[m1] ** 2, axis=0)).tolist())
        out["tau_f_rms_before_Nm"] = rms(res.truth["tau_f"])
        out["tau_f_hat_rms_before_Nm"] = rms(res.logs["tau_f_hat"])
    return out


#: estimated wall time per simulated second of one run [s] and of the compile job [s] (job
#: order and time estimate)
COST_PER_SIM_S = 0.6
COMPILE_COST_S = 25.0
#: name of the job that compiles the chapter's kernels before its runs start
COMPILE_JOB = "compile"
QUICK_T_END = 2.6
#: what the quick horizon still contains (tables.md banner)
QUICK_CONTAINS = (f"the arm-speed step at {ARM_T_START:g} s and the load step at 2.5 s, but only "
                  f"the first {QUICK_T_END - 2.5:.1f} s after it (horizon {QUICK_T_END:g} s "
                  "instead of 5 s): the smallest margin to the bound, 12-13 ms after the step, "
                  "falls inside; the settled error after the step does not")

#: label -> meaning: the "Key" under every table of tables.md (cases, controllers, variants)
KEYS = {
    "Thesis claims": "the ranking and qualitative statements of sec. 5.5.3 as checks on our "
                     "runs (`claims`): default = the thesis's proposed controller, a variant "
                     "column = that named configuration in the proposed controller's place",
    "case1": "the thesis's case 1: horizontal surface y = -0.6 m, bucket orientation 60 deg, "
             "tip load from 2.5 s",
    "case2": "the thesis's case 2: 45 deg slope through (2, 0.5) m, bucket orientation 105 deg, "
             "tip load from 2.5 s",
    "Proposed controller": "the thesis's proposed controller: ESO + task-frame BLF contouring "
                           "control (5.19, 5.33), Table 5-3 gains, ESO 200 rad/s",
    "PD-CCC": "the thesis's PD-CCC baseline (5.40): joint PD cross-coupled contouring control, "
              "no gravity or disturbance compensation",
    "DCC": "the thesis's DCC baseline (5.41): decoupled contouring control without a "
           "disturbance observer (filtered-difference velocities)",
    "ESO-DCC": "the thesis's ESO-DCC baseline (5.41 with the ESO): DCC with the ESO's "
               "disturbance compensation, no barrier term",
    "Proposed [omega_e = 400]": "named variant, not a thesis controller: the proposed "
                                "controller with the ESO bandwidth doubled to 400 rad/s",
    "Proposed [barrier clipped at 0.9 k_n]": "named variant, not a thesis controller: the "
                                             "proposed controller with the barrier term "
                                             "clipped at 0.9 k_n",
}


def _horizon(quick: bool) -> float:
    return QUICK_T_END if quick else 5.0


def _labels(quick: bool) -> dict:
    """{run label: (controller, keyword arguments of run_one)} of one case."""
    out = {c: (c, {}) for c in CONTROLLERS}
    if not quick:
        out.update({v: ("Proposed controller", dict(kw, label=v)) for v, kw in VARIANTS.items()})
    return out


def _compile_job(ctx, *, quick: bool) -> dict:
    """Job: every controller and variant (and the stress study's plant) for a few controller
    periods, so that the compiled kernels are on disk before the runs start (the runs then
    load them instead of compiling them in every worker process at the same time)."""
    n = 0
    for cname in CASES:
        setup = build_case(cname, t_end=_horizon(quick))
        for _, (ctrl, kw) in _labels(quick).items():
            run_one(setup, ctrl, t_end=3e-3, **kw)
            n += 1
        if not quick:
            setup = _stress_setup(cname)
            for lbl, kw in STRESS_CONFIGS.items():
                run_one(setup, "Proposed controller", t_end=3e-3, **kw)
                n += 1
    return {"configurations": n}


def _run_job(ctx, *, case_name: str, controller: str, t_end: float, kwargs: dict):
    """Job: one controller (or variant) on one case; saves the run (decimated, see
    :mod:`hydrobs.runner`) and returns it whole (1 kHz records of a few seconds: small)."""
    setup = build_case(case_name, t_end=t_end)
    res = run_one(setup, controller, t_end=t_end, progress=ctx.progress, **kwargs)
    ctx.save_run(res, f"{case_name}_{slug(kwargs.get('label', controller))}.npz")
    return res


def _stress_job(ctx, *, case_name: str, label: str, kwargs: dict) -> dict:
    """Job: one configuration of the stress study (:data:`STRESS_CONFIGS`) on one case."""
    setup = _stress_setup(case_name)
    r = run_one(setup, "Proposed controller", t_end=STRESS_T_END, progress=ctx.progress,
                label=f"stress {label}", **kwargs)
    from ..report.tables import health_entry
    b = bound_report(r, setup.case.onset)
    b["saturated_entries"] = r.counters.get("saturated_entries")
    b["health"] = health_entry(r)
    return b


def jobs(quick: bool = False) -> list:
    """Every controller (and, in full mode, every variant and stress configuration) on every
    case as an independent job (:mod:`hydrobs.runner`), after a short job compiling the
    kernels (:func:`_compile_job`)."""
    from ..runner import Job
    t_end = _horizon(quick)
    out = [Job(COMPILE_JOB, _compile_job, kwargs=dict(quick=quick), cost=COMPILE_COST_S)]
    for cname in CASES:
        for lbl, (ctrl, kw) in _labels(quick).items():
            out.append(Job(f"{cname}-{slug(lbl)}", _run_job,
                           kwargs=dict(case_name=cname, controller=ctrl, t_end=t_end,
                                       kwargs=kw),
                           deps=(COMPILE_JOB,), cost=COST_PER_SIM_S * t_end, t_end=t_end))
        if not quick:
            for lbl, kw in STRESS_CONFIGS.items():
                out.append(Job(f"{cname}-stress-{slug(lbl)}", _stress_job,
                               kwargs=dict(case_name=cname, label=lbl, kwargs=kw),
                               deps=(COMPILE_JOB,), cost=COST_PER_SIM_S * STRESS_T_END,
                               t_end=STRESS_T_END))
    return out


def report(out_dir, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and figures from the jobs' runs (see :func:`jobs`)."""
    from . import convergence
    from pathlib import Path
    from ..report.claims import claims_markdown
    from ..report.tables import (health_entry, keys_markdown, load_metrics_json, tables_markdown,
                                 validate_metrics, write_metrics_csv, write_metrics_json)
    from ..sim.result import atomic_write, jsonable
    out_dir = Path(out_dir)
    t_end = _horizon(quick)
    cases_doc: dict = {}
    notes: dict = {}
    for cname in CASES:
        setup = build_case(cname, t_end=t_end)
        runs = {lbl: results[f"{cname}-{slug(lbl)}"] for lbl in _labels(quick)}
        onset = setup.case.onset
        body = {"controllers": {lbl: case_metrics(r) for lbl, r in runs.items()},
                "thesis": {},
                "health": {lbl: health_entry(r) for lbl, r in runs.items()},
                "bound": {lbl: bound_report(r, onset) for lbl, r in runs.items()},
                "eso": {lbl: eso_report(r, onset) for lbl, r in runs.items()},
                "barrier": {lbl: barrier_gain(r, 1e-3) for lbl, r in runs.items()},
                "claim_data": {lbl: claim_data(r, onset) for lbl, r in runs.items()},
                "saturation": {lbl: {k: r.counters.get(k) for k in
                                     ("saturated_ticks", "saturated_entries")}
                               for lbl, r in runs.items()},
                "setup": setup.meta,
                "horizon_s": t_end, "quick": quick}
        if not quick:
            F = tuple(float(STRESS_LOAD_FACTOR * f) for f in setup.case.F_d)
            body["stress"] = {"load_F_d": list(F), "horizon_s": STRESS_T_END,
                              "runs": {lbl: results[f"{cname}-stress-{slug(lbl)}"]
                                       for lbl in STRESS_CONFIGS}}
        cases_doc[cname] = body
        notes[cname] = _notes(cname, body)
        _figures(out_dir / "figures", setup, runs)
    items = claims(jsonable(cases_doc), quick=quick)
    write_metrics_json(out_dir / "metrics.json", "ch5", cases_doc, quick=quick, claims=items)
    write_metrics_csv(out_dir / "metrics.csv", "ch5", cases_doc)
    tables = {k: {"controllers": v["controllers"], "health": v["health"]}
              for k, v in cases_doc.items()}
    validate_metrics({"chapter": "ch5", "cases": jsonable(tables)})
    text = tables_markdown("ch5", tables, title="Chapter 5: contouring control of the mini "
                           "excavator" + (" (quick mode)" if quick else ""), notes=notes,
                           preamble=convergence.statement("ch5", quick=quick), quick=quick,
                           quick_contains=QUICK_CONTAINS, keys=KEYS)
    variants = sorted({v for c in items for v in c["variants"]})
    text = (text.rstrip("\n") + "\n\n" + claims_markdown(items) + "\n"
            + keys_markdown(["Thesis claims", *variants], KEYS))
    atomic_write(out_dir / "tables.md", lambda f: f.write(text.encode("utf-8")))
    return load_metrics_json(out_dir / "metrics.json")


def run_chapter(out_dir, *, quick: bool = False, progress: bool = False) -> dict:
    """Reproduce chapter 5 into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then :func:`report`."""
    from ..runner import run_serially
    return run_serially(jobs(quick), report, out_dir, quick=quick, progress=progress)


def _stress_setup(cname: str) -> Ch5Setup:
    """The case with the load of the stress study (:data:`STRESS_LOAD_FACTOR`)."""
    from ..plants.excavator import ForceDrivenExcavator, TipLoad
    setup = build_case(cname, t_end=STRESS_T_END)
    F = tuple(float(STRESS_LOAD_FACTOR * f) for f in setup.case.F_d)
    setup.plant = ForceDrivenExcavator(setup.robot, setup.linkage, damping=DAMPING,
                                       load=TipLoad(F, setup.case.onset))
    return setup


# ============================================================================ claims
#: Tolerances of :func:`claims`: "almost the same" = RMSEs within 10 % of the larger one;
#: "best" = lowest, where a value within 2 % of the lowest counts as a tie; "a few
#: milliseconds" = 20 ms (20 controller samples); "quickly" (the ESO after the load step) =
#: 50 ms; "abruptly rise" = the force change in the 50 ms after an event at least 3 times the
#: change over the 100 ms before it; "overshoot" of the ESO errors at the load step = a peak
#: in the 0.1 s after it at least 2 times the peak over the 0.5 s before it; a "non-zero"
#: lumped-disturbance estimate = RMS >= 1 N m over [1 s, 2.5 s) on some joint.
CLAIM_TOL = {"same": 0.10, "tie": 0.02, "few_ms_s": 0.020, "quick_s": 0.050,
             "jump_ratio": 3.0, "overshoot_ratio": 2.0, "nonzero_Nm": 1.0}
#: the three baselines of the comparison (the proposed controller's rivals)
BASELINES = ("PD-CCC", "DCC", "ESO-DCC")
_PROPOSED = "Proposed controller"
_WORK = "t >= 1 s"


def _rmse(body, lbl, sig, window=_WORK):
    """RMSE of ``sig`` over ``window`` of run ``lbl``; None if absent or the run stopped early."""
    b = (body.get("bound") or {}).get(lbl) or {}
    if b.get("status") not in (None, "completed"):
        return None
    leaf = (((body.get("controllers") or {}).get(lbl) or {}).get(sig) or {}).get(window)
    v = None if leaf is None else leaf.get("rmse")
    return None if v is None or not math.isfinite(v) else float(v)


def _cd(body, lbl, key):
    """One entry of a run's :func:`claim_data` (None if absent)."""
    return ((body.get("claim_data") or {}).get(lbl) or {}).get(key)


def _values(body, labels, get):
    vals = {lbl: get(body, lbl) for lbl in labels}
    return vals, any(v is None for v in vals.values())


def _listing(vals, unit):
    """``"proposed 0.16, PD-CCC 2.7, ... mm"`` (a variant in the proposed controller's place is
    named "proposed": the evidence names the variant)."""
    return ", ".join(f"{'proposed' if k == _PROPOSED or k in VARIANTS else k} {num(v)}"
                     for k, v in vals.items()) + f" {unit}"


def _best(body, P, sigs, tie=0.0):
    """P has the lowest RMSE (t >= 1 s) of ``sigs`` among P and the baselines, strictly when
    ``tie`` is 0, else a value within that fraction of the lowest counts as lowest."""
    ok, ev = True, []
    for sig, unit in sigs:
        vals, miss = _values(body, (P, *BASELINES), lambda b, l: _rmse(b, l, sig))
        ev.append(f"{sig} RMSE (t >= 1 s): {_listing(vals, unit)}")
        if miss:
            return None, "; ".join(ev)
        rival = min(v for k, v in vals.items() if k != P)
        ok = ok and (vals[P] <= (1.0 + tie) * rival if tie > 0 else vals[P] < rival)
    return ok, "; ".join(ev)


def _keeps_bound(body, P):
    b = (body.get("bound") or {}).get(P)
    if not b:
        return None, "no run"
    ev = (f"min margin k_n - |eps_n| {num(b['min_margin_mm'])} mm at {num(b['t_min_margin_s'])}"
          f" s, {b['n_samples_outside']} samples outside")
    if b["violated"]:
        return False, ev
    if b.get("min_margin_after_onset_mm") is None or b.get("status") != "completed":
        return None, ev + f" (run {b.get('status')}, did not cover the load step)"
    return True, ev


def _leaves_bound(body, lbl):
    b = (body.get("bound") or {}).get(lbl)
    if not b:
        return None
    if b["violated"]:
        return True
    return None if b.get("status") != "completed" or b.get(
        "min_margin_after_onset_mm") is None else False


def _c_best_contouring(body, P):
    return _best(body, P, (("contouring error", "mm"),))


def _c_pdccc_worst(key, unit):
    def f(body, P):
        vals, miss = _values(body, (P, *BASELINES), lambda b, l: _cd(b, l, key))
        ev = _listing(vals, unit)
        if miss:
            return None, ev
        return vals["PD-CCC"] > max(v for k, v in vals.items() if k != "PD-CCC"), ev
    return f


def _c_similar_ranking(body, P):
    sigs = (("tangential error", "mm"), ("orientation error", "deg"))
    best, ev = _best(body, P, sigs, tie=CLAIM_TOL["tie"])
    worst = True
    for sig, _ in sigs:
        vals, miss = _values(body, (P, *BASELINES), lambda b, l: _rmse(b, l, sig))
        if miss:
            return None, ev
        worst = worst and vals["PD-CCC"] >= max(vals.values())
    return (best and worst), ev


def _c_same_tangential(body, P):
    ok, ev = True, []
    for sig, unit in (("tangential error", "mm"), ("orientation error", "deg")):
        a, b = _rmse(body, P, sig), _rmse(body, "ESO-DCC", sig)
        if a is None or b is None:
            return None, f"{sig} RMSE: {versus(a, b, unit)}"
        d = abs(a - b) / max(abs(a), abs(b), 1e-300)
        ev.append(f"{sig} RMSE (t >= 1 s) {versus(a, b, unit)} ({100 * d:.1f} %)")
        ok = ok and d <= CLAIM_TOL["same"]
    return ok, "; ".join(ev)


def _c_poor_contour(body, P):
    good, poor = (P, "ESO-DCC"), ("PD-CCC", "DCC")
    ok, ev = True, []
    for sig, unit in (("tangential error", "mm"), ("contouring error", "mm")):
        vals, miss = _values(body, (*good, *poor), lambda b, l: _rmse(b, l, sig))
        ev.append(f"{sig} RMSE (t >= 1 s): {_listing(vals, unit)}")
        if miss:
            return None, "; ".join(ev)
        ok = ok and min(vals[k] for k in poor) > max(vals[k] for k in good)
    return ok, "; ".join(ev)


def _c_eso_fast(body, P):
    s = _cd(body, P, "eso_start_settle_s")
    ev = f"lumped-disturbance error within 10 % of its start peak after {num(s)} s"
    return (None if s is None else s <= CLAIM_TOL["few_ms_s"]), ev


def _c_eso_overshoot(body, P):
    q, v = _cd(body, P, "eso_q_err_peak_deg") or {}, _cd(body, P, "eso_v_err_peak_deg_s") or {}
    vals = [q.get("before"), q.get("after"), v.get("before"), v.get("after")]
    ev = (f"peak |q - q_hat| before / after the step {versus(vals[0], vals[1], 'deg')}; "
          f"|v - v_hat| {versus(vals[2], vals[3], 'deg/s')}")
    if any(x is None for x in vals):
        return None, ev
    r = CLAIM_TOL["overshoot_ratio"]
    return (vals[1] >= r * vals[0] and vals[3] >= r * vals[2]), ev


def _c_eso_recovers(body, P):
    e = (body.get("eso") or {}).get(P) or {}
    s = e.get("time_to_10pct_s")
    ev = ("time to within 10 % of the x_e3 step (boom, arm, bucket) "
          + ("–" if s is None else ", ".join(f"{1e3 * x:.0f}" for x in s) + " ms"))
    return (None if s is None else max(s) <= CLAIM_TOL["quick_s"]), ev


def _c_eso_nonzero(body, P):
    est, tru = _cd(body, P, "tau_f_hat_rms_before_Nm"), _cd(body, P, "tau_f_rms_before_Nm")
    ev = ("RMS over [1, 2.5) s of the estimate / true lumped disturbance (boom, arm, bucket) "
          + ("–" if est is None or tru is None else
             ", ".join(f"{a:.3g} / {b:.3g}" for a, b in zip(est, tru)) + " N m"))
    if est is None:
        return None, ev
    return max(est) >= CLAIM_TOL["nonzero_Nm"], ev


def _c_force_jumps(body, P):
    j = _cd(body, P, "force_jump_N") or {}
    ev, ok = [], True
    for te in (f"{ARM_T_START:g}", "2.5"):
        x = j.get(te)
        if x is None:
            return None, "; ".join(ev + [f"t = {te} s: not reached"])
        ev.append(f"t = {te} s: change {x['after'] * 1e-3:.3g} kN in 50 ms after vs "
                  f"{x['before'] * 1e-3:.3g} kN over 100 ms before")
        ok = ok and x["after"] >= CLAIM_TOL["jump_ratio"] * x["before"]
    return ok, "; ".join(ev)


def _c_only_proposed_bound(body, P):
    keeps, ev = _keeps_bound(body, P)
    leaves = {lbl: _leaves_bound(body, lbl) for lbl in BASELINES}
    ev = (f"proposed: {ev}; baselines left the bound: "
          + ", ".join(f"{k} {'–' if v is None else ('yes' if v else 'no')}"
                      for k, v in leaves.items()))
    if keeps is False or any(v is False for v in leaves.values()):
        return False, ev
    if keeps is None or any(v is None for v in leaves.values()):
        return None, ev
    return True, ev


def _c_boom_sign(body, P):
    b0 = _cd(body, P, "boom_force_before_N")
    hi, lo = _cd(body, P, "boom_force_max_3_5s_N"), _cd(body, P, "boom_force_min_3_5s_N")
    ev = (f"boom force: mean {num(b0)} N over [2, 2.5) s; over [3, 5] s from {num(lo)} to "
          f"{num(hi)} N")
    if b0 is None or lo is None:
        return None, ev
    return (b0 > 0.0 and lo < 0.0), ev


def _claim_specs():
    """(case, id, statement, source, predicate in words, check, figure[, with variants]) of
    every claim; ``check(case body, label of the proposed controller or a variant)`` returns
    (outcome, evidence)."""
    s1, s2 = "sec. 5.5.3.1", "sec. 5.5.3.2"
    t = CLAIM_TOL
    return [
        ("case1", "case1.proposed_best_contouring",
         "the proposed controller has the highest contouring accuracy of the four",
         f"{s1}, Fig. 5-8a", "contouring-error RMSE over t >= 1 s: proposed < PD-CCC, DCC and "
         "ESO-DCC", _c_best_contouring, "errors"),
        ("case1", "case1.proposed_keeps_bound",
         "the proposed controller keeps the prescribed bound through the load step at 2.5 s",
         f"{s1}, Fig. 5-8a", "|eps_n| < k_n(t) at every sample of the run (which covers the "
         "load step)", lambda b, P: _keeps_bound(b, P), "errors"),
        ("case1", "case1.pdccc_largest_overshoot",
         "PD-CCC has the largest contouring overshoot at 2.5 s",
         f"{s1}, Fig. 5-8a", f"peak |eps_n| over [2.5, {2.5 + OVERSHOOT_WINDOW:g}] s: PD-CCC > "
         "each other controller", _c_pdccc_worst("peak_eps_n_overshoot_mm", "mm"), "errors"),
        ("case1", "case1.pdccc_largest_error_before_load",
         "PD-CCC has the largest steady-state contouring error before the load",
         f"{s1}, Fig. 5-8a", f"mean |eps_n| over [{2.5 - SETTLED_BEFORE:g}, 2.5) s: PD-CCC > "
         "each other controller", _c_pdccc_worst("mean_abs_eps_n_before_mm", "mm"), "errors"),
        ("case1", "case1.pdccc_largest_error_after_load",
         "PD-CCC has the largest steady-state contouring error after the load",
         f"{s1}, Fig. 5-8a", f"mean |eps_n| over [{2.5 + SETTLED_END[0]:g}, "
         f"{2.5 + SETTLED_END[1]:g}] s: PD-CCC > each other controller",
         _c_pdccc_worst("mean_abs_eps_n_end_mm", "mm"), "errors"),
        ("case1", "case1.same_ranking_tangential_orientation",
         "tangential and orientation errors rank like the contouring error (proposed best, "
         "PD-CCC worst)", f"{s1}, Fig. 5-8b-c", "tangential and orientation RMSE over t >= 1 s:"
         f" proposed lowest (within {100 * t['tie']:g} % counts as a tie), PD-CCC highest",
         _c_similar_ranking, "errors"),
        ("case1", "case1.esodcc_same_tangential_orientation",
         "ESO-DCC and the proposed controller have almost the same tangential and orientation "
         "errors (decoupling)", f"{s1}, Fig. 5-8b-c", "tangential and orientation RMSE over "
         f"t >= 1 s of the two within {100 * t['same']:g} % of the larger (no variants: "
         "ESO-DCC shares the thesis configuration's ESO)", _c_same_tangential, "errors",
         False),
        ("case1", "case1.pdccc_dcc_poor_contour",
         "PD-CCC and DCC track the tangential motion poorly and contour less accurately than "
         "the proposed controller and ESO-DCC", f"{s1}, Fig. 5-8d", "tangential and contouring"
         " RMSE over t >= 1 s: both of PD-CCC, DCC > both of proposed, ESO-DCC",
         _c_poor_contour, "contour"),
        ("case1", "case1.eso_converges_in_ms",
         "the ESO needs only a few milliseconds to estimate positions, speeds and the lumped "
         "disturbance", f"{s1}, Fig. 5-9", "lumped-disturbance estimation error of every joint"
         f" within 10 % of its start peak after <= {1e3 * t['few_ms_s']:g} ms",
         _c_eso_fast, "eso"),
        ("case1", "case1.eso_overshoot_at_load",
         "the position and speed estimation errors overshoot when the load steps in at 2.5 s",
         f"{s1}, Fig. 5-9a-b", f"peak |q - q_hat| and |v - v_hat| over [2.5, "
         f"{2.5 + OVERSHOOT_WINDOW:g}] s >= {t['overshoot_ratio']:g} x their peak over "
         f"[{2.5 - SETTLED_BEFORE:g}, 2.5) s", _c_eso_overshoot, "eso"),
        ("case1", "case1.eso_recovers_after_load",
         "after the load step the estimation errors quickly converge again",
         f"{s1}, Fig. 5-9", "lumped-disturbance estimate within 10 % of the x_e3 step on every "
         f"joint within {1e3 * t['quick_s']:g} ms", _c_eso_recovers, "eso"),
        ("case1", "case1.eso_nonzero_before_load",
         "before the load the lumped-disturbance estimate is non-zero (unknown cylinder "
         "damping)", f"{s1}, Fig. 5-9c", "RMS of the estimate over [1, 2.5) s >= "
         f"{t['nonzero_Nm']:g} N m on some joint", _c_eso_nonzero, "eso"),
        ("case1", "case1.forces_jump_at_1s_and_load",
         "the cylinder forces rise abruptly at 1 s (arm-speed step) and at 2.5 s (load)",
         f"{s1}, Fig. 5-10", f"largest change of a cylinder force in the "
         f"{1e3 * FORCE_JUMP_AFTER:g} ms after each event >= {t['jump_ratio']:g} x its change "
         f"over the {1e3 * FORCE_JUMP_BEFORE:g} ms before (proposed controller)",
         _c_force_jumps, "forces"),
        ("case2", "case2.proposed_keeps_bound",
         "the proposed controller keeps the prescribed bound, also through the load step",
         f"{s2}, Figs. 5-12a, 5-13", "|eps_n| < k_n(t) at every sample of the run (which "
         "covers the load step)", lambda b, P: _keeps_bound(b, P), "errors"),
        ("case2", "case2.only_proposed_keeps_bound",
         "only the proposed controller keeps the prescribed bound", f"{s2}, Fig. 5-12a",
         "proposed never outside k_n(t); PD-CCC, DCC and ESO-DCC each outside at some sample",
         _c_only_proposed_bound, "errors"),
        ("case2", "case2.proposed_best_tangential_orientation",
         "the proposed controller tracks best in tangential and orientation error",
         f"{s2}, Fig. 5-12b-c", "tangential and orientation RMSE over t >= 1 s: proposed lowest"
         f" (within {100 * t['tie']:g} % counts as a tie)",
         lambda b, P: _best(b, P, (("tangential error", "mm"), ("orientation error", "deg")),
                            tie=CLAIM_TOL["tie"]), "errors"),
        ("case2", "case2.eso_overshoot_at_load",
         "the position and speed estimation errors change abruptly at 2.5 s",
         f"{s2}, Fig. 5-13", f"peak |q - q_hat| and |v - v_hat| over [2.5, "
         f"{2.5 + OVERSHOOT_WINDOW:g}] s >= {t['overshoot_ratio']:g} x their peak over "
         f"[{2.5 - SETTLED_BEFORE:g}, 2.5) s", _c_eso_overshoot, "eso"),
        ("case2", "case2.eso_recovers_after_load",
         "the lumped-disturbance estimate follows the load step (small estimation errors)",
         f"{s2}, Fig. 5-13", "lumped-disturbance estimate within 10 % of the x_e3 step on every"
         f" joint within {1e3 * t['quick_s']:g} ms", _c_eso_recovers, "eso"),
        ("case2", "case2.boom_force_changes_sign",
         "between 3 s and 5 s the boom-cylinder force changes sign from positive to negative "
         "(the load outweighs gravity)", f"{s2}, Fig. 5-14", "mean boom force over [2, 2.5) s "
         "> 0 and its minimum over [3, 5] s < 0 (proposed controller)", _c_boom_sign,
         "forces"),
    ]


def claims(cases: Mapping, *, quick: bool = False) -> list[dict]:
    """The thesis's statements on its chapter-5 results [T 5.5.3] as checked predicates on
    ``cases`` (the ``"cases"`` block of metrics.json as :func:`report` builds it); see
    :func:`hydrobs.report.claims.claim`. The default outcome is that of the thesis
    configuration ("Proposed controller"); each named variant of :data:`VARIANTS` present in a
    case's runs replaces the proposed controller in the same check. A claim whose case or
    window is missing (quick horizon 2.6 s, a run that stopped early) is None (not checked).
    Tolerances: :data:`CLAIM_TOL`. Pure: reads ``cases`` only."""
    from ..report.claims import claim
    out = []
    for cname, cid, text, source, pred, check, fig, *opt in _claim_specs():
        with_variants = opt[0] if opt else True
        body = cases.get(cname)
        if not isinstance(body, Mapping):
            out.append(claim(cid, text, source, pred, None, evidence=f"no {cname} in the runs"))
            continue
        runs = body.get("bound") or {}
        if _PROPOSED in runs:
            holds, ev = check(body, _PROPOSED)
        else:
            holds, ev = None, "no run of the proposed controller"
        variants, vev = {}, []
        for v in VARIANTS:
            if with_variants and v in runs:
                variants[v], e = check(body, v)
                if not holds and variants[v] is not None:
                    vev.append(f"{v}: {e}")
        if quick and holds is None:
            ev += f" (quick horizon {QUICK_T_END:g} s)"
        out.append(claim(cid, text, source, pred, holds, variants=variants,
                         evidence="; ".join([ev] + vev),
                         figure=f"figures/{cname}_{fig}.png" if fig else None))
    return out


def _notes(cname: str, body: dict) -> str:
    lines = ["The thesis gives Figs. 5-8/5-12 only, no numbers: the thesis columns are empty.",
             "", "Prescribed bound |eps_n(t)| < k_n(t) (smallest margin k_n - |eps_n| over the "
             "run, peak |eps_n| after the load step at 2.5 s):", "",
             "| Controller | min margin [mm] | at t [s] | min margin / k_n | left the bound | "
             "peak after 2.5 s [mm] | saturated entries |", "|---|---|---|---|---|---|---|"]
    from ..report.tables import run_label
    for lbl, b in body["bound"].items():
        sat = body["saturation"][lbl]["saturated_entries"]
        pk = b["peak_eps_n_after_onset_mm"]
        lines.append(f"| {run_label(lbl, body.get('health', {}).get(lbl))} | {b['min_margin_mm']:.3f} | {b['t_min_margin_s']:.3f} | "
                     f"{b['min_margin_over_bound_pct']:.1f} % | "
                     f"{'YES (' + str(b['n_samples_outside']) + ' samples)' if b['violated'] else 'no'}"
                     f" | {'-' if pk is None else f'{pk:.3f}'} | {sat} |")
    lines += ["", "ESO lag against the load step (bucket joint): step of x_e3 = -M^-1 tau_f, time until "
              "the estimate stays within 10 %, integral of the estimation error over 0.2 s "
              "(ideal third-order ESO: 3 step / omega_e); incremental barrier gain at the worst "
              "sample times dt^2:", "",
              "| Controller | x_e3 step [rad/s^2] | time to 10 % [ms] | error integral [rad/s] | "
              "barrier gain dt^2 |", "|---|---|---|---|---|"]
    for lbl, e in body["eso"].items():
        if not e:
            continue
        g = body["barrier"].get(lbl, {}).get("barrier_gain_dt2")
        lines.append(f"| {lbl} | {e['x_e3_step'][2]:.1f} | {1e3 * e['time_to_10pct_s'][2]:.0f} | "
                     f"{e['error_integral_0.2s'][2]:.2f} | {'-' if g is None else f'{g:.3f}'} |")
    if "stress" in body:
        st = body["stress"]
        lines += ["", f"Stress study (NOT the thesis scenario): load x{STRESS_LOAD_FACTOR:g} = "
                  f"{st['load_F_d']}, {st['horizon_s']} s:", "",
                  "| Configuration | min margin [mm] | peak after 2.5 s [mm] | samples outside | "
                  "saturated entries | run health |", "|---|---|---|---|---|---|"]
        for lbl, b in st["runs"].items():
            lines.append(f"| {run_label(lbl, b.get('health'))} | {b['min_margin_mm']:.3f} | {b['peak_eps_n_after_onset_mm']:.3f} "
                         f"| {b['n_samples_outside']} | {b['saturated_entries']} | "
                         f"{(b.get('health') or {}).get('reason') or 'ok'} |")
    m = body["setup"]
    lines += ["", f"Setup [A]: arm speed {m['arm_speed']['speed']} rad/s from "
              f"{m['arm_speed']['t_start']} s, q2 from {math.degrees(m['arm_speed']['q2_start']):.1f} "
              f"deg; start eps_n(0) = {m['eps_n0'] * 1e3:.0f} mm; D = {m['damping']} N s/m."]
    return "\n".join(lines)


#: the thesis's figure numbers per case: reference motion, errors (a-c), contour (d), ESO,
#: forces (Figs. 5-6, 5-8..5-10 for case 1; 5-11..5-14 for case 2; Fig. 5-7, the arm-speed
#: signal, is not in the text)
FIGURE_NUMBERS = {"case1": {"reference_motion": "5-6", "errors": "5-8a-c", "contour": "5-8d",
                            "eso": "5-9", "forces": "5-10"},
                  "case2": {"reference_motion": "5-11", "errors": "5-12a-c", "contour": "5-12d",
                            "eso": "5-13", "forces": "5-14"}}
_FIG_WHAT = {"reference_motion": "excavator reference motion",
             "errors": "a) contouring, b) tangential, c) orientation errors",
             "contour": "d) contour shape",
             "eso": "ESO estimation errors of the proposed controller: a) position, "
                    "b) velocity, c) lumped disturbance",
             "forces": "cylinder force control signals: a) boom, b) arm, c) bucket"}


def figure_titles() -> dict:
    """{PNG file name: title} of every figure of the chapter (the thesis's numbers)."""
    return {f"{c}_{k}.png": f"Fig. {n}: {CASES[c].title.split(':')[0]}, {_FIG_WHAT[k]}"
            for c, nums in FIGURE_NUMBERS.items() for k, n in nums.items()}


def _figures(fig_dir, setup: Ch5Setup, runs: dict) -> None:
    """Figures like Figs. 5-6..5-14 for one case."""
    from ..report.figures import distinct_styles, legend_outside, new_figure, save_figure, \
        zoom_inset
    from ..report.tables import health_entry, run_label
    cname = setup.case.name
    titles = figure_titles()
    kin_ref = setup.reference
    main = [c for c in CONTROLLERS if c in runs]
    # the proposed controller and ESO-DCC nearly coincide (decoupling): distinct styles, the
    # proposed one wide beneath the others (both stay visible where they coincide)
    sty = distinct_styles(main, on_top=("Proposed controller",),
                          n_samples=max(len(runs[c].t) for c in main))
    labels = {c: run_label(c, health_entry(runs[c])) for c in main}
    onset = setup.case.onset
    # -- reference motion (Fig. 5-6 / 5-11)
    fig, (ax,) = new_figure(1, 1, title=titles[f"{cname}_reference_motion.png"],
                            size=(7.4, 4.2), sharex=False)
    t_end = max(r.t[-1] for r in runs.values())
    L = (kin_ref.kinematics.L1, kin_ref.kinematics.L2, kin_ref.kinematics.L3)
    for i, tt in enumerate(np.linspace(0.0, t_end, 8)):
        q = kin_ref(float(tt)).q
        a = np.cumsum(q)
        pts = np.vstack([[0.0, 0.0], np.cumsum(np.column_stack([np.multiply(L, np.cos(a)),
                                                                 np.multiply(L, np.sin(a))]),
                                                axis=0)])
        ax.plot(pts[:, 0], pts[:, 1], "-o", ms=2.5, lw=1.2, color=str(0.75 - 0.7 * tt / t_end),
                label=("arm poses, light to dark: t = 0 to " f"{t_end:g} s") if i == 0 else None)
    line = np.array(setup.meta["target_surface"]["points"])
    ax.plot(line[:, 0], line[:, 1], "r--", lw=1.0, label="target surface")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    legend_outside(ax)
    save_figure(fig, fig_dir / f"{cname}_reference_motion.png")
    # -- errors with the bound (Fig. 5-8a-c / 5-12a-c)
    fig, axes = new_figure(4, 1, title=titles[f"{cname}_errors.png"], size=(8.6, 10.0))
    for lbl in main:
        r = runs[lbl]
        e = r.logs["eps"]
        axes[0].plot(r.t, e[:, 0] * 1e3, label=labels[lbl], **sty[lbl])
        axes[1].plot(r.t, e[:, 0] * 1e3, label=labels[lbl], **sty[lbl])
        axes[2].plot(r.t, e[:, 1] * 1e3, label=labels[lbl], **sty[lbl])
        axes[3].plot(r.t, np.degrees(e[:, 2]), label=labels[lbl], **sty[lbl])
    r0 = runs[main[0]]
    for ax in axes[:2]:
        ax.plot(r0.t, r0.logs["k_n"] * 1e3, "k--", lw=0.8, label="+-k_n(t): prescribed bound")
        ax.plot(r0.t, -r0.logs["k_n"] * 1e3, "k--", lw=0.8)
        ax.axvline(onset, color="0.5", lw=0.8, ls=":", label=f"load step at {onset:g} s")
        ax.set_ylabel("eps_n [mm]")
    axes[1].set_ylim(-8, 8)
    axes[1].set_title("a) contouring error, zoom", fontsize=8)
    # the proposed controller's contouring error in the working mode (after the arm-speed step
    # transient, up to the load step) is a fraction of a millimetre: an inset over that stretch
    pr = runs.get("Proposed controller")
    if pr is not None and pr.t[-1] > 1.0:
        t0, t1 = ARM_T_START + 0.2, min(onset, float(pr.t[-1]))
        m = (pr.t >= t0) & (pr.t < t1)
        if m.any():
            z = 1.5 * max(float(np.abs(pr.logs["eps"][m, 0]).max()) * 1e3, 0.02)
            zoom_inset(axes[1], (t0, t1), (-z, z), bounds=(0.3, 0.04, 0.45, 0.4),
                       label=f"zoom {t0:g}-{t1:g} s (working mode before the load step), "
                             f"+-{z:.2g} mm")
    axes[2].set_ylabel("eps_t [mm]")
    axes[2].set_title("b) tangential error", fontsize=8)
    axes[3].set_ylabel("eps_phi [deg]")
    axes[3].set_title("c) orientation error", fontsize=8)
    axes[3].set_xlabel("t [s]")
    legend_outside(axes[0])
    save_figure(fig, fig_dir / f"{cname}_errors.png")
    # -- contour shape (Fig. 5-8d / 5-12d)
    fig, (ax,) = new_figure(1, 1, title=titles[f"{cname}_contour.png"], size=(8.0, 4.4),
                            sharex=False)
    ax.plot(line[:, 0], line[:, 1], "k--", lw=1.0, label="target surface")
    for lbl in main:
        r = runs[lbl]
        rr = r.truth["r"]
        ax.plot(rr[:, 0], rr[:, 1], label=labels[lbl], **sty[lbl])
    rr = runs[main[0]].truth["r"]
    pad = 0.1
    ax.set_xlim(rr[:, 0].min() - pad, rr[:, 0].max() + pad)
    ax.set_ylim(rr[:, 1].min() - pad, rr[:, 1].max() + pad)
    # millimetres against a metre axis: zoom on the tip at the load step
    k = int(np.searchsorted(r0.t, min(onset, float(r0.t[-1]))))
    k = min(k, len(rr) - 1)
    xc, yc = float(rr[k, 0]), float(rr[k, 1])
    ins = zoom_inset(ax, (xc - 0.012, xc + 0.012), (yc - 0.012, yc + 0.012),
                     bounds=(0.62, 0.06, 0.3, 0.55),
                     label=f"zoom +-12 mm at the tip, t = {r0.t[k]:.3g} s")
    ins.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    legend_outside(ax)
    save_figure(fig, fig_dir / f"{cname}_contour.png")
    # -- ESO estimation (Fig. 5-9 / 5-13), proposed controller
    r = runs["Proposed controller"]
    fig, axes = new_figure(3, 1, title=titles[f"{cname}_eso.png"], size=(8.6, 8.0))
    for j, jn in enumerate(("boom", "arm", "bucket")):
        axes[0].plot(r.t, np.degrees(r.x[:, j] - r.logs["q_hat"][:, j]), lw=1.0, label=jn)
        axes[1].plot(r.t, np.degrees(r.x[:, 3 + j] - r.logs["v_hat"][:, j]), lw=1.0, label=jn)
        l, = axes[2].plot(r.t, r.truth["tau_f"][:, j], lw=1.5, alpha=0.5, label=f"{jn} true")
        axes[2].plot(r.t, r.logs["tau_f_hat"][:, j], "--", lw=1.0, color=l.get_color(),
                     label=f"{jn} estimate")
    axes[0].set_ylabel("q - q_hat [deg]")
    axes[1].set_ylabel("v - v_hat [deg/s]")
    axes[2].set_ylabel("tau_f [N m]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        legend_outside(ax, fontsize=7)
    save_figure(fig, fig_dir / f"{cname}_eso.png")
    # -- cylinder forces (Fig. 5-10 / 5-14)
    fig, axes = new_figure(3, 1, title=titles[f"{cname}_forces.png"], size=(8.6, 8.0))
    for lbl in main:
        r = runs[lbl]
        for j in range(3):
            axes[j].plot(r.t, r.u[:, j] * 1e-3, label=labels[lbl], **sty[lbl])
    for j, jn in enumerate(("boom", "arm", "bucket")):
        axes[j].set_ylabel(f"u_{jn} [kN]")
    axes[2].set_xlabel("t [s]")
    legend_outside(axes[0])
    save_figure(fig, fig_dir / f"{cname}_forces.png")


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch5`)."""
    from .robustness import ch5 as study
    return study.jobs(quick)


def robustness_report(d, results: dict, *, quick: bool = False) -> dict:
    """The robustness study's tables and figures into ``d`` (``<out>/ch5/robustness``)."""
    from .robustness import ch5 as study
    return study.report(d, results, quick=quick)


def _chapter():
    from .registry import Chapter
    return Chapter(id="ch5", title="Chapter 5: contouring control of a mini excavator (ESO + "
                   "task frame + BLF)", run=run_chapter, jobs=jobs, report=report,
                   robustness_jobs=robustness_jobs, robustness_report=robustness_report,
                   description="surface flattening, 2 cases x (proposed, PD-CCC, DCC, ESO-DCC)")


CHAPTER = _chapter()
