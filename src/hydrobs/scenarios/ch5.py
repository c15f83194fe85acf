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
  The other sign would make sec. 5.5.3.1's two PD-CCC statements hold (the chapter report's
  studies of those claims give its quasi-static errors: PD-CCC 11.9 mm settled against DCC's
  7.76), but it contradicts the sign printed in (5.4) and sec. 5.5.3.2's reading of Fig. 5-14
  (the load works against gravity on the boom, whose force it should turn negative; reversed,
  it raises that force), so the printed sign stays.
* DCC velocities: first-order filtered backward difference, 500 rad/s.
* PD-CCC: joint-torque PD mapped to cylinder forces through J_a^-T, eps_q = J^-1 T^-1
  [eps_n, 0, 0] (see :mod:`hydrobs.control.pd_ccc`). Open reading, settled: (5.40) writes
  u = ... without saying whether u is a joint torque or a cylinder force
  (:data:`hydrobs.control.pd_ccc.PDCCC_FORMS`, ``pdccc_form`` of :func:`make_controller` and of the ch5 sweep
  builder). Read as cylinder forces, with the Table 5-3 gains, the loop diverges in both cases
  (case 1 at 0.23 s, case 2 at 0.34 s, the force limits saturated from the start: J_a22 =
  dc2/dq2 < 0 turns the arm's PD into positive feedback), against the thesis's Fig. 5-8/5-12,
  where PD-CCC tracks; the torque reading tracks (contouring RMSE 2.74 / 1.21 mm for t >= 1 s).
  So the torque form is the default.
* phi = 60 deg is used as printed: with eq. 5.1 it puts the bucket pin 0.50 m below the tip
  (the tip points up and forward); the plant has no ground contact, so only the kinematics
  matter, and the URDF's bucket range [110, 260] deg is built for it.
* metrics windows: the whole run (its max is the 20 mm start), ``t >= 1 s`` (working mode) and
  ``t >= 2.5 s`` (after the load step).

What a run shows is in its ``tables.md``: the tables of Tables 5-4 and 5-5 with the thesis's
numbers beside ours, the smallest barrier margin of every controller and the claims table
(each statement of sec. 5.5 checked on the runs), and the stress study (3x load, not the
thesis scenario).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..sim.metrics import health_entry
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
    orientation), by Newton iterations on eq. 5.1 (:meth:`Manipulator.inverse_kinematics`) from
    the reference's own joint angles; zero velocity."""
    from ..control.task_frame import TaskFrame
    ref = reference(0.0)
    frame = TaskFrame(theta)
    r_target = ref.r - frame.to_cartesian(np.array([eps_n0, 0.0, 0.0]))
    q = robot.inverse_kinematics(r_target, ref.q)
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
    from ..plants.excavator import ForceDrivenExcavator
    from ..timesignals import Onset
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
                                 load=Onset(case.F_d, t_on=case.onset) if load else None)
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
                    barrier=None, discretization: str = "euler", pdccc_form: str = "torque"):
    """One of the four controllers of the comparison, with the Table 5-3 gains;
    ``omega_e``, ``barrier`` and ``discretization`` (of the ESO) configure the proposed
    controller, ``pdccc_form`` the reading of PD-CCC's output
    (:data:`hydrobs.control.pd_ccc.PDCCC_FORMS`)."""
    from ..control.contouring_blf import BLFContouringController
    from ..control.dcc import DCCController, ESODCCController
    from ..control.pd_ccc import PDCCCController
    args = (setup.robot.copy(), setup.linkage, setup.reference, setup.case.theta)
    if name == "Proposed controller":
        return BLFContouringController(*args, bound=setup.bound, dt=dt, omega_e=omega_e,
                                       barrier=barrier, discretization=discretization)
    if name == "ESO-DCC":
        return ESODCCController(*args, dt=dt, omega_e=omega_e, bound=setup.bound)
    if name == "DCC":
        return DCCController(*args, dt=dt, bound=setup.bound)
    if name == "PD-CCC":
        return PDCCCController(*args, dt=dt, bound=setup.bound, form=pdccc_form)
    raise ParameterError(f"unknown controller {name!r}; choose one of {CONTROLLERS}")


# ============================================================================ running
#: Windows of the statistics [s]: whole run, working mode (after the arm-speed step), and
#: after the load step.
WINDOWS = {"whole run": (0.0, None), "t >= 1 s": (1.0, None), "t >= 2.5 s": (2.5, None)}

#: Named variants of the proposed controller run beside the thesis configuration (full mode).
#: The barrier clipped at 0.9 k_n is not one: in both thesis cases the error never comes near
#: 0.9 k_n, so its runs equal the thesis configuration's sample for sample; it acts only in
#: the stress study below, where it is kept.
#:
#: "Proposed [10 kHz, omega_e = 2000]" is the named improvement (beyond the thesis; same
#: cases, loads, force limits and ideal sensors). Its design step: the thesis configuration's
#: smallest margin sits just after the load step (2.51 s) and is set by the ESO's lag (an
#: ideal third-order ESO integrates an error of 3 x step / omega_e after a disturbance step,
#: ``eso_report``), so the bandwidth is the lever. At the thesis's 1 ms period it is capped by
#: the sampled loop, not by the observer: omega_e = 400 (omega_e dt = 0.4) lifts the margins to
#: 60 % / 70 % of k_n, 800 drives the loop into the force limits (every margin below -1000 %),
#: and the exact zero-order-hold ESO (``discretization="zoh"``) does worse than Euler at 400
#: (case 1: -575 %). So the controller and its ESO are sampled at the plant's step,
#: :data:`IMPROVED_DT` = 1e-4 s (the thesis's simulation "sampling time 1e-4 s"), and the
#: bandwidth keeps the thesis's ratio omega_e dt = 200 rad/s x 1 ms = 0.2: omega_e = 2000
#: rad/s. Every other gain is Table 5-3's. Measured: 90.0 % / 90.0 % of k_n in cases 1 / 2,
#: 76.6 % / 82.8 % under the 3x tip load (``tables.md``, "Named improvements").
IMPROVED_DT = 1e-4
IMPROVED_LABEL = "Proposed [10 kHz, omega_e = 2000]"
VARIANTS = {
    "Proposed [omega_e = 400]": {"omega_e": 400.0},
    IMPROVED_LABEL: {"dt_ctrl": IMPROVED_DT, "omega_e": 0.2 / IMPROVED_DT},
}
#: targets of the named improvement: the smallest margin k_n - |eps_n| at least this share of
#: k_n at every sample of both thesis cases [%], and inside the bound (margin > 0) at every
#: sample of both cases of the stress study
IMPROVEMENT_MARGIN_PCT = 50.0

#: Stress study (full mode only; NOT the thesis scenario): the load tripled, 3 s horizon, the
#: thesis configuration against the two variants combined. It shows how the sampled BLF loop
#: fails once the ESO lag is large enough, and what the guard changes.
STRESS_LOAD_FACTOR = 3.0
STRESS_T_END = 3.0
#: the stress study's label of the thesis configuration
STRESS_THESIS = "Proposed (thesis configuration)"
STRESS_CONFIGS = {
    STRESS_THESIS: {},
    "Proposed [omega_e = 400]": {"omega_e": 400.0},
    "Proposed [barrier clipped at 0.9 k_n]": {"barrier": {"guard": "clip", "rho": 0.9}},
    "Proposed [omega_e = 400, barrier clipped at 0.9 k_n]":
        {"omega_e": 400.0, "barrier": {"guard": "clip", "rho": 0.9}},
    IMPROVED_LABEL: VARIANTS[IMPROVED_LABEL],
}

def run_one(setup: Ch5Setup, controller_name: str, *, t_end: float, progress: bool = False,
            omega_e: float = 200.0, barrier=None, dt_ctrl: float = 1e-3, label: str | None = None,
            sensors=None, discretization: str = "euler"):
    """Simulate one controller on one case; a diverged run returns its partial result.
    ``sensors``: a :class:`hydrobs.sim.SensorSet` between the plant's measured joint angles
    ("q") and the controller (None: ideal sensors)."""
    from ..control.contouring_blf import BarrierTerm
    from ..errors import SimulationDivergedError
    from ..sim import loop
    if isinstance(barrier, dict):
        barrier = BarrierTerm(**barrier)
    ctrl = make_controller(setup, controller_name, dt=dt_ctrl, omega_e=omega_e, barrier=barrier,
                           discretization=discretization)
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


#: estimated wall time per simulated second of one run [s] and of the compile job [s] (job
#: order and time estimate)
COST_PER_SIM_S = 0.6
COMPILE_COST_S = 25.0
#: cost of a run at a 0.1 ms controller period against 1 ms (measured: 27 s against 4.5 s for
#: a 5 s case)
COST_FACTOR_10KHZ = 6.0


def _cost(kwargs: dict) -> float:
    """Estimated wall time per simulated second of a run with these ``run_one`` arguments."""
    return COST_PER_SIM_S * (COST_FACTOR_10KHZ if kwargs.get("dt_ctrl", 1e-3) < 1e-3 else 1.0)


#: name of the job that compiles the chapter's kernels before its runs start
COMPILE_JOB = "compile"
QUICK_T_END = 2.6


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
                           deps=(COMPILE_JOB,), cost=_cost(kw) * t_end, t_end=t_end))
        if not quick:
            for lbl, kw in STRESS_CONFIGS.items():
                out.append(Job(f"{cname}-stress-{slug(lbl)}", _stress_job,
                               kwargs=dict(case_name=cname, label=lbl, kwargs=kw),
                               deps=(COMPILE_JOB,), cost=_cost(kw) * STRESS_T_END,
                               t_end=STRESS_T_END))
    return out


def run_chapter(out_dir, *, quick: bool = False, progress: bool = False) -> dict:
    """Reproduce chapter 5 into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then the report
    (:func:`hydrobs.report.chapters.ch5.report`, the chapter's hook)."""
    from ..runner import run_serially
    return run_serially(jobs(quick), CHAPTER.report, out_dir, quick=quick, progress=progress)


def _stress_setup(cname: str) -> Ch5Setup:
    """The case with the load of the stress study (:data:`STRESS_LOAD_FACTOR`)."""
    from ..plants.excavator import ForceDrivenExcavator
    from ..timesignals import Onset
    setup = build_case(cname, t_end=STRESS_T_END)
    F = tuple(float(STRESS_LOAD_FACTOR * f) for f in setup.case.F_d)
    setup.plant = ForceDrivenExcavator(setup.robot, setup.linkage, damping=DAMPING,
                                       load=Onset(F, t_on=setup.case.onset))
    return setup


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch5`)."""
    from .robustness import ch5 as study
    return study.jobs(quick)


def _chapter():
    from .registry import Chapter
    return Chapter(id="ch5", title="Chapter 5: contouring control of a mini excavator (ESO + "
                   "task frame + BLF)", run=run_chapter, jobs=jobs,
                   report="hydrobs.report.chapters.ch5:report",
                   robustness_jobs=robustness_jobs,
                   robustness_report="hydrobs.report.chapters.robustness.ch5:report",
                   description="surface flattening, 2 cases x (proposed, PD-CCC, DCC, ESO-DCC)")


CHAPTER = _chapter()
