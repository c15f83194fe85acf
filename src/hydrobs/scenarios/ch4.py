"""Chapter 4 reproduced: force-sensorless admittance control of the hydraulic HyQ leg.

Cases (section 4.4.1, MODEL_DATA.md sec. 1 "Chapter 4 cases")
--------------------------------------------------------------
``case1`` (as printed) [T]
    contact force F_c = [10, -10] N on the foot from 5 s to 15 s, p_d = [0, -0.595] m, metrics
    over 1-25 s. **Infeasible on this leg**: the admittance deflects the commanded position by
    K_d^-1 F_c = [0.1, -0.1] m, to p_c = [0.1, -0.695] m, |p_c| = 0.7021 m, beyond the reach
    l1 + l2 = 0.70 m (and beyond 0.689 m, the reach at the knee's 20 deg limit). The foot is
    driven into the stretched-leg singularity (J^-1 of eq. 4.15 blows up). It is run for its
    first :data:`LITERAL_T_END` seconds to show this and reported under "extra" only.
``case1m`` (mirrored force, the tables' case 1) [A]
    the same with the force reversed, F_c = [-10, +10] N (the thesis's numbers read as the
    force the foot exerts on the environment): p_c = [-0.1, -0.495] m, well inside the
    workspace. Everything else as printed.
``case2`` [T + A]
    a floor-like spring wall (10 000 N/m, normal +y) below the foot; observer bandwidths
    omega_e1 = 1500. Fig. 4-6 is not in the text; the levels and timing chosen [A]: p_d constant
    at [0, -0.595] m for 0-2 s, moving down linearly to [0, -0.655] m over 2-5 s (20 mm/s),
    constant after 5 s, the kinks rounded by C^2 blends of :data:`CASE2_BLEND` s (a sharp
    kink is an acceleration impulse that saturates the valves through alpha2'); wall surface
    at y_w = -0.635 m, reached by the reference at 4 s; run 0-8 s; metrics (y axis) over the
    whole run and over 0.5-8 s (after the start-up transient of the matched observer, whose
    x5_hat starts at 0 while the leakage acts from t = 0: it sets the maximum of the whole-run
    window for the load-cell controllers).
Matched uncertainty in every case: the turbulent leakage of eq. 4.21 with C_l = 1.5e-10 in both
cylinders (the plant models it with the physical sign, see :mod:`hydrobs.actuators.leakage`).
Cylinder friction: the Simscape law (F_C = 5 N, F_brk = 10 N, f_v = 50 N s/m, v_brk = 0.01 m/s
[A], ``hyq_cylinder_friction(4)``); no joint friction (chapter 4 names only F_a). The plant and
the controllers use the same rigid-body and actuator parameters: the only unknowns are F_c,
F_a and the leakage.

Initial state [A]: the foot at p_d(0) at rest, the joint torque holding gravity, and chamber
pressures at the valve's null-flow equilibrium ``P_1 + P_2 = P_s + P_r`` with
``A_1 P_1 - A_2 P_2 = J_a^-T G(q_0)``.

Controllers (section 4.4.2): "Proposed" (ESMO + load cells), "ESOLCC" (ESO + load cells),
"ESOC" (ESO on the pressures), thesis gains. Named variant (not the thesis's numbers):
"Proposed-eta5": eta = 5 instead of 1 with the observer sub-stepped 10x (foh). Why: with eta = 1
the ESMO cannot stay on its sliding surface through a 10 N step: the knee's acceleration jump
``x4 = M^-1 J^T F_c`` is about 110 rad/s^2, while the switching can only absorb
``2 omega eta = 40 rad/s^2`` (eq. 2.14 needs ||x2_tilde|| < eta); the estimate then winds up
(open loop too, and for any sub-step size) and the loop diverges. eta >= 110/40 = 2.75 would
suffice; 5 leaves a margin, and its boundary layer (eta/eps = 5000 1/s) needs a sub-step
below 2/5000 s.

Named improvement (beyond the thesis; same cases, forces, leakage, friction, ideal sensors):
"Proposed-bound" (:data:`IMPROVED`), the proposed controller with its observer gains from two
stated rules (:func:`improved_observer`): each observer twice as fast as the loop it feeds
(force observer: 2 x the admittance filter's fastest pole, 34.1 rad/s in case 1; matched
observer: 2 x k3 = 400 rad/s), and eta twice what the sliding condition needs for the largest
jump of x4 at the force steps (:func:`acceleration_jumps`, 110.3 rad/s^2: eta = 3.23 in case 1;
1, the thesis's, in case 2, which has no steps). It keeps its sliding mode and is below the
thesis's proposed controller in every cell of Tables 4-3 and 4-4 (``tables.md``, "Named
improvement").

Discretization [A, the thesis gives no sample times for chapter 4]: plant RK4 at 1e-4 s; case 1
controllers at 1 kHz, plain explicit Euler for every observer. The rate is the one the thesis
states in chapter 5 ("the sampling time of controllers and observers is set as 10^-3 s"); the
other natural reading, a continuous-time design run at the plant step, was run too (case1m,
controllers at 1, 2, 5 and 10 kHz): the thesis's Proposed (eta = 1) diverges at 7.389, 7.380,
7.373 and 7.371 s, so its divergence is the lost sliding mode, not the sampling; ESOLCC's
Table 4-3 maxima move by 0.45 % at most (x 25.89 mm at 1 kHz, 25.77 at 5 kHz). The outcome does
not depend on the reading, so the stated rate stays (``tests/test_ch4_rates.py``, slow). Case 2
at 10 kHz instead of its 5 kHz (below) gives the same rankings of Table 4-4: maxima Proposed
0.2487, ESOLCC 0.2485, ESOC 28.62 mm against 0.2500, 0.2483, 28.62 (measured once, not under
test). Case 2's 1500 rad/s observers: with
explicit Euler at 1 kHz the ESO's error dynamics (triple eigenvalue -1500) give ``|1 - omega dt| =
0.5`` (stable), but the smoothed ESMO's boundary-layer linearization (gains eta/eps (1, 2w, w^2))
has poles -793, -103 +- 1681j and ``|1 + s dt| = 1.9`` (unstable; Euler needs a step below 7.3e-5
s). In closed loop even the ESO is unstable at 1 kHz (ESOLCC diverges from the start for omega_e1 >=
1200, runs at 900) and at 2 kHz the sub-stepped ESMO diverges in 0.2 s. So case 2 runs its
controllers at 5 kHz (:data:`CASE2_DT_CTRL`), every force observer with :data:`CASE2_SUBSTEPS` Euler
sub-steps (5e-5 s) and the measured angle extrapolated linearly inside the period ("foh", see
:mod:`hydrobs.estimation.esmo_force`: holding it biases a sub-stepped high-gain observer by about
1-2.5 N at 0.1 rad/s), the same for all three;
:func:`~hydrobs.report.chapters.ch4.discrete_stability_report` gives the linear numbers.

Errors reported (both, for every controller)
--------------------------------------------
- inner-loop error ``p - p_c`` (what Theorem 3 bounds; p_c from the *estimated* force);
- admittance error ``p - p_ideal``, p_ideal = p_d + the response of the same admittance filter
  (eqs. 4.13-4.14, same discretization) to the *true* contact force recorded by the plant.
Statistics as the thesis's tables: max |e|, mean |e|, std of |e| (see
:mod:`hydrobs.sim.metrics`), RMSE, in mm. Force-estimation
error F_c_hat - F_c: RMS, peak, and time to 5 % of the step after each step (case 1).

Findings -------- ``tables.md`` of a run holds the numbers, the thesis's beside them and the claims
table (each statement of sec. 4.4 checked on the runs);
:func:`~hydrobs.report.chapters.ch4.force_estimation_report`,
:func:`~hydrobs.report.chapters.ch4.steady_deflection_check` and
:func:`~hydrobs.report.chapters.ch4.discrete_stability_report` compute the explanations the report
gives (force-estimation errors and the cylinder friction read as contact force; the discrete
stability of the observers)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..actuators.presets import hyq_actuators, hyq_cylinder_friction
from ..control.admittance import (AdmittanceController, AdmittanceControllerParams,
                                  ConstantReference, PiecewiseLinearReference)
from ..control.admittance_filter import AdmittanceFilter, AdmittanceParams
from ..errors import SimulationDivergedError
from ..timesignals import Onset
from ..units import MM
from .registry import slug

#: reference foot position of both cases [m] (section 4.4.1)
P_D = (0.0, -0.595)
#: case 1 contact force [N], as printed, and its window [s]
CASE1_FORCE = (10.0, -10.0)
CASE1_ON, CASE1_OFF, CASE1_T_END = 5.0, 15.0, 25.0
CASE1_WINDOW = (1.0, 25.0)
#: the literal case 1 is run only this long (it reaches the singular stretched leg)
LITERAL_T_END = 8.0
#: leakage coefficient of eq. 4.21 [m^3/(s sqrt(Pa))]
C_L = 1.5e-10
#: case 2 wall and reference [A] (Fig. 4-6 is not in the text)
WALL_STIFFNESS = 1.0e4
WALL_Y = -0.635
CASE2_TIMES = (0.0, 2.0, 5.0)
CASE2_Y = (-0.595, -0.595, -0.655)
CASE2_T_END = 8.0
#: width of the C^2 blends that round the reference's kinks [s] [A]
CASE2_BLEND = 0.1
#: start of case 2's second window [s]: after the start-up transient of the matched observer
#: (x5_hat starts at 0 while the leakage of eq. 4.21 acts from t = 0)
CASE2_SETTLE = 0.5
CASE2_OMEGA = 1500.0
CASE2_SUBSTEPS = 4
#: case 2 controller period [s] [A]: 5 kHz (1 kHz is unstable with 1500 rad/s observers)
CASE2_DT_CTRL = 2e-4
#: case 1 controller period [s] [A]
CASE1_DT_CTRL = 1e-3
#: plant RK4 step [s] (the controller period is the case's ``dt_ctrl``)
DT_PLANT = 1e-4
#: thesis controllers and the named variants. "Proposed-bound" is the named improvement
#: (:func:`improved_observer`: its gains follow from two stated rules, not from a search)
CONTROLLERS = ("Proposed", "ESOLCC", "ESOC")
IMPROVED = "Proposed-bound"
VARIANTS = {"Proposed-eta5": {"base": "Proposed", "eta": 5.0, "substeps_min": 10},
            IMPROVED: {"base": "Proposed", "rule": "improved_observer", "substeps_min": 10}}
#: the improvement's rules: every observer this many times faster than the loop it feeds, and
#: the switching gain this many times what the sliding condition needs
SEPARATION = 2.0
SLIDING_MARGIN = 2.0

#: Tables 4-3 and 4-4 [mm], transcribed from the thesis text (Table 4-3's "ESO" row is ESOC)
THESIS_TABLE_4_3 = {
    "Proposed": {"x": (17.23, 0.693, 2.660), "y": (17.94, 0.993, 3.182)},
    "ESOLCC": {"x": (23.97, 1.011, 3.758), "y": (25.75, 1.449, 4.555)},
    "ESOC": {"x": (25.45, 1.489, 4.180), "y": (51.46, 7.722, 12.86)},
}
THESIS_TABLE_4_4 = {
    "Proposed": {"y": (0.1740, 0.0157, 0.0233)},
    "ESOLCC": {"y": (0.1953, 0.0138, 0.0284)},
    "ESOC": {"y": (8.3688, 1.6958, 2.7478)},
}


# ---------------------------------------------------------------------------------- cases
@dataclass
class Ch4Case:
    """One chapter-4 case: reference, environment, horizon, windows and observer settings."""

    name: str
    t_end: float
    reference: Callable
    window: tuple[float, float]
    axes: tuple[str, ...]
    foot_force: Callable | None = None
    wall: object = None
    omega_e1: float = 20.0
    substeps: int = 1
    dt_ctrl: float = CASE1_DT_CTRL
    steps: tuple = ()                 # (time, height [N], axis index) of force steps
    controller_overrides: dict = field(default_factory=dict)
    extra_windows: tuple = ()          # further (t0, t1) windows for the tables
    meta: dict = field(default_factory=dict)


def build_case(name: str, *, quick: bool = False) -> Ch4Case:
    """``"case1"`` (as printed), ``"case1m"`` (mirrored force) or ``"case2"``; ``quick``
    compresses the time axis (for tests and ``--quick``)."""
    from ..plants.contact import SpringWall
    if name in ("case1", "case1m"):
        sgn = 1.0 if name == "case1" else -1.0
        F = tuple(sgn * f for f in CASE1_FORCE)
        if quick:
            t_on, t_off, t_end, win = 0.3, 1.0, 1.5, (0.1, 1.5)
        else:
            t_on, t_off, t_end, win = CASE1_ON, CASE1_OFF, CASE1_T_END, CASE1_WINDOW
        if name == "case1" and not quick:
            t_end = LITERAL_T_END
            win = (CASE1_WINDOW[0], t_end)
        steps = tuple((t_on, F[i], i) for i in range(2)) + tuple((t_off, -F[i], i)
                                                                   for i in range(2))
        return Ch4Case(name=name, t_end=t_end, reference=ConstantReference(P_D), window=win,
                       axes=("x", "y"), foot_force=Onset(F, t_on=t_on, t_off=t_off), steps=steps,
                       meta={"F_c": list(F), "t_on": t_on, "t_off": t_off, "p_d": list(P_D),
                             "C_l": C_L, "mirrored": name == "case1m", "quick": quick})
    if name == "case2":
        if quick:
            times, t_end = (0.0, 0.3, 1.2), 1.6
        else:
            times, t_end = CASE2_TIMES, CASE2_T_END
        pts = [[0.0, y] for y in CASE2_Y]
        ref = PiecewiseLinearReference(times, pts, blend=CASE2_BLEND)
        wall = SpringWall(stiffness=WALL_STIFFNESS, point=(0.0, WALL_Y), normal=(0.0, 1.0))
        t_contact = times[1] + (times[2] - times[1]) * (CASE2_Y[0] - WALL_Y) / (
            CASE2_Y[0] - CASE2_Y[2])
        return Ch4Case(name=name, t_end=t_end, reference=ref, window=(0.0, t_end), axes=("y",),
                       extra_windows=((CASE2_SETTLE if not quick else 0.1, t_end),),
                       wall=wall, omega_e1=CASE2_OMEGA, substeps=CASE2_SUBSTEPS,
                       dt_ctrl=CASE2_DT_CTRL,
                       meta={"reference_times": list(times), "reference_y": list(CASE2_Y),
                             "wall_y": WALL_Y, "wall_stiffness": WALL_STIFFNESS,
                             "reference_reaches_wall_at": t_contact, "C_l": C_L,
                             "omega_e1": CASE2_OMEGA, "observer_substeps": CASE2_SUBSTEPS,
                             "dt_ctrl": CASE2_DT_CTRL, "blend_s": CASE2_BLEND,
                             "quick": quick})
    raise ValueError(f"unknown chapter-4 case {name!r}: choose 'case1', 'case1m' or 'case2'")


def make_plant(case: Ch4Case, robot=None, actuators=None):
    """The true leg of chapter 4 for ``case``."""
    import hydrobs
    from ..plants.hydraulic_leg import HydraulicLeg
    robot = robot if robot is not None else hydrobs.load_robot("hyq_leg")
    actuators = actuators if actuators is not None else hyq_actuators(4)
    return HydraulicLeg(robot, actuators, cylinder_friction=hyq_cylinder_friction(4),
                        foot_force=case.foot_force, leakage=(C_L, C_L), contact=case.wall)


#: the start guess of the knee-positive branch of the hind leg (inverse kinematics)
Q_BRANCH = (-0.5, 1.0)


def initial_state(plant, p0) -> np.ndarray:
    """Rest at the foot position p0 [m] (knee-positive branch), gravity held, the pressures at
    the null-flow equilibrium P1 + P2 = P_s + P_r (module docstring)."""
    return plant.static_state(plant.robot.inverse_kinematics(p0, Q_BRANCH), null_flow=True)


def acceleration_jumps(case: Ch4Case, robot=None) -> np.ndarray:
    """|x4| jump [rad/s^2] per joint at each of ``case.steps`` (all axes stepping at once):
    ``M(q)^-1 J(q)^T dF`` at the case's start pose, the jump the ESMO's switching must absorb
    (module docstring); (0, n) for a case without force steps."""
    import hydrobs
    robot = robot if robot is not None else hydrobs.load_robot("hyq_leg")
    q = robot.inverse_kinematics(np.asarray(case.reference(0.0)[0], dtype=float), Q_BRANCH)
    by_time: dict = {}
    for t, dF, axis in case.steps:
        by_time.setdefault(t, np.zeros(2))[axis] += dF
    M, J = robot.M(q), robot.task_jacobian(q)
    return np.array([np.abs(np.linalg.solve(M, J.T @ dF)) for dF in by_time.values()]
                    ).reshape(-1, robot.nv)


def improved_observer(case: Ch4Case, robot=None) -> dict:
    """The observer gains of the named improvement :data:`IMPROVED` on ``case``, from two
    rules (beyond the thesis; everything else is the thesis's proposed controller):

    * separation: each observer :data:`SEPARATION` times faster than the loop it feeds. The
      force observer feeds the admittance filter, whose fastest pole is |s| = 17.1 1/s
      (M_d s^2 + C_d s + K_d per axis, section 4.4's 2 kg, 40 N s/m, 100 N/m): omega_e1 =
      max(the case's, 2 x 17.1) (case 1: 34.1 instead of 20; case 2 keeps 1500). The matched
      observer feeds the force loop of gain k3 = 200 1/s: omega_e2 = 400 instead of 200. (The
      thesis's own ratios are 20 / 17.1 = 1.2 and 200 / 200 = 1.)
    * sliding: the ESMO keeps its sliding mode through a force step when 2 omega_e1 eta
      exceeds the jump of x4 = M^-1 J^T F_c (eq. 2.14); with the stated bound, the largest
      jump of :func:`acceleration_jumps` (110.3 rad/s^2 on the knee for case 1's 10 N steps),
      eta = :data:`SLIDING_MARGIN` x jump / (2 omega_e1), never below the thesis's 1 (case 1:
      3.23; case 2, without steps: 1).

    Returns the gains with the numbers they come from."""
    adm = AdmittanceParams.thesis()
    fastest = max(float(np.max(np.abs(np.roots([adm.M_d[i, i], adm.C_d[i, i], adm.K_d[i, i]]))))
                  for i in range(adm.M_d.shape[0]))
    base = AdmittanceControllerParams.proposed()
    omega_e1 = max(case.omega_e1, SEPARATION * fastest)
    omega_e2 = SEPARATION * base.gains.k3
    jumps = acceleration_jumps(case, robot)
    jump = float(jumps.max()) if jumps.size else 0.0
    eta = max(base.eta, SLIDING_MARGIN * jump / (2.0 * omega_e1))
    return {"omega_e1": omega_e1, "omega_e2": omega_e2, "eta": eta,
            "admittance_fastest_pole_per_s": fastest, "k3_per_s": base.gains.k3,
            "x4_jump_rad_per_s2": jump, "separation": SEPARATION,
            "sliding_margin": SLIDING_MARGIN}


def controller_params(case: Ch4Case, cname: str) -> AdmittanceControllerParams:
    """Thesis parameters of ``cname`` for ``case`` (or the named variant)."""
    if cname in VARIANTS:
        v = VARIANTS[cname]
        gains = {"omega_e1": case.omega_e1, "eta": v.get("eta")}
        if v.get("rule") == "improved_observer":
            g = improved_observer(case)
            gains = {k: g[k] for k in ("omega_e1", "omega_e2", "eta")}
        kw = dict(case.controller_overrides, **gains)
        return AdmittanceControllerParams.by_name(
            v["base"], name=cname, dt=case.dt_ctrl,
            observer_substeps=max(case.substeps, v["substeps_min"]), **kw)
    return AdmittanceControllerParams.by_name(cname, omega_e1=case.omega_e1, dt=case.dt_ctrl,
                                              observer_substeps=case.substeps,
                                              **case.controller_overrides)


def run_one(case: Ch4Case, cname: str, *, progress: bool = False, robot=None,
            actuators=None, t_end: float | None = None, sensors=None):
    """Simulate one controller on one case; a diverged run returns its partial result
    (status "diverged"). ``sensors``: a :class:`hydrobs.sim.SensorSet` between the plant's
    measurements ("q", "P1", "P2", "F") and the controller (None: ideal sensors)."""
    import hydrobs
    robot = robot if robot is not None else hydrobs.load_robot("hyq_leg")
    actuators = actuators if actuators is not None else hyq_actuators(4)
    plant = make_plant(case, robot, actuators)
    ctrl = AdmittanceController(robot, actuators, controller_params(case, cname), case.reference)
    x0 = initial_state(plant, case.reference(0.0)[0])
    try:
        return hydrobs.simulate(plant, ctrl, t_end=case.t_end if t_end is None else t_end,
                                dt_plant=DT_PLANT, dt_ctrl=case.dt_ctrl, x0=x0,
                                progress=progress, sensors=sensors,
                                name=f"ch4 {case.name} {cname}",
                                meta=dict(case.meta, robot="hyq_leg", case=case.name,
                                          controller=cname))
    except SimulationDivergedError as exc:
        return exc.partial_result


# ---------------------------------------------------------------------------- evaluation
def true_contact_force(res) -> np.ndarray:
    """Total force on the foot (foot load + wall) recorded by the plant, (N, 2) [N]."""
    return np.asarray(res.truth["F_ext"], dtype=float)


def ideal_deflection(res, admittance: AdmittanceParams | None = None, dt: float | None = None):
    """e_ideal: the admittance filter (same discretization as the controllers) driven by the
    TRUE contact force at the controller samples, (N, 2) [m]."""
    adm = admittance or AdmittanceParams.thesis()
    if dt is None:
        dt = float(np.round(res.t[1] - res.t[0], 12))
    return AdmittanceFilter(adm, dt, "zoh").run(true_contact_force(res))[0]


def error_signals(res) -> dict:
    """{"inner": p - p_c, "admittance": p - p_ideal, "p_ideal": ...} (N, 2) [m]."""
    L = res.logs
    p = np.asarray(L["p"])
    p_d = np.asarray(L["p_d"])
    p_ideal = p_d + ideal_deflection(res)
    return {"inner": p - np.asarray(L["p_c"]), "admittance": p - p_ideal, "p_ideal": p_ideal}


def _stats_mm(t, e, window):
    from ..sim.metrics import error_metrics
    return error_metrics(t, e, window=window, scale=1.0 / MM, unit="mm")


def _signal_name(axis: str, kind: str) -> str:
    return f"p_{axis} - p_c" if kind == "inner" else f"p_{axis} - p_ideal"


def _windows(case: Ch4Case):
    return (case.window,) + tuple(case.extra_windows)


def _win_name(w) -> str:
    return f"{w[0]:g}-{w[1]:g} s"


def case_metrics(case: Ch4Case, res) -> dict:
    """{signal: {window: stats}} for both errors on the case's axes (mm)."""
    errs = error_signals(res)
    out = {}
    for kind in ("admittance", "inner"):
        for axis in case.axes:
            j = "xy".index(axis)
            out[_signal_name(axis, kind)] = {
                _win_name(w): _stats_mm(res.t, errs[kind][:, j], w) for w in _windows(case)}
    return out


def thesis_block(case: Ch4Case) -> dict:
    """The thesis's values beside both of our error signals (which one they fit is decided
    in the notes)."""
    table = THESIS_TABLE_4_3 if case.name.startswith("case1") else THESIS_TABLE_4_4
    out = {}
    for cname, axes in table.items():
        out[cname] = {}
        for axis, (mx, mu, sd) in axes.items():
            leaf = {"max": mx, "mean": mu, "std": sd, "rmse": None, "unit": "mm"}
            for kind in ("admittance", "inner"):
                out[cname][_signal_name(axis, kind)] = {_win_name(w): dict(leaf)
                                                        for w in _windows(case)}
    return out


#: estimated wall time per simulated second of one run [s] and of the compile job [s] (job
#: order and time estimate)
COST_PER_SIM_S = {"case1m": 0.7, "case1": 0.7, "case2": 1.2}
COMPILE_COST_S = 45.0
#: name of the job that compiles the chapter's kernels before its runs start
COMPILE_JOB = "compile"


def _case_names(quick: bool) -> tuple:
    return ("case1m", "case2") if quick else ("case1m", "case2", "case1")


def _controller_names(cname: str) -> tuple:
    return CONTROLLERS if cname == "case1" else CONTROLLERS + tuple(VARIANTS)


def _compile_job(ctx, *, quick: bool) -> dict:
    """Job: every controller on every case for a few controller periods, so that the
    compiled kernels are on disk before the runs start (the runs then load them instead of
    compiling them in every worker process at the same time)."""
    import hydrobs
    robot, act = hydrobs.load_robot("hyq_leg"), hyq_actuators(4)
    n = 0
    for cname in _case_names(quick):
        case = build_case(cname, quick=quick)
        for ctrl in _controller_names(cname):
            run_one(case, ctrl, robot=robot, actuators=act, t_end=3 * case.dt_ctrl)
            n += 1
    return {"configurations": n}


def _run_job(ctx, *, case_name: str, controller: str, quick: bool):
    """Job: one controller on one case; saves the run (decimated, see :mod:`hydrobs.runner`)
    and returns it whole (1-5 kHz records of a few seconds: small)."""
    import hydrobs
    case = build_case(case_name, quick=quick)
    res = run_one(case, controller, progress=ctx.progress,
                  robot=hydrobs.load_robot("hyq_leg"), actuators=hyq_actuators(4))
    ctx.save_run(res, f"{case_name}_{slug(controller)}.npz")
    return res


def jobs(quick: bool = False) -> list:
    """Every controller on every case as an independent job (:mod:`hydrobs.runner`), after a
    short job compiling the kernels (:func:`_compile_job`)."""
    from ..runner import Job
    out = [Job(COMPILE_JOB, _compile_job, kwargs=dict(quick=quick), cost=COMPILE_COST_S)]
    for cname in _case_names(quick):
        case = build_case(cname, quick=quick)
        for ctrl in _controller_names(cname):
            out.append(Job(f"{cname}-{slug(ctrl)}", _run_job,
                           kwargs=dict(case_name=cname, controller=ctrl, quick=quick),
                           deps=(COMPILE_JOB,),
                           cost=COST_PER_SIM_S.get(cname, 2.0) * case.t_end, t_end=case.t_end))
    return out


def run_chapter(out_dir, *, quick: bool = False, progress: bool = False) -> dict:
    """Reproduce chapter 4 into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then the report
    (:func:`hydrobs.report.chapters.ch4.report`, the chapter's hook)."""
    from ..runner import run_serially
    return run_serially(jobs(quick), CHAPTER.report, out_dir, quick=quick, progress=progress)


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch4`)."""
    from .robustness import ch4 as study
    return study.jobs(quick)


def _make_chapter():
    from .registry import Chapter
    return Chapter(id="ch4", title="Chapter 4: force-sensorless admittance control of the "
                   "hydraulic HyQ leg (ESMO with load cells vs ESOLCC, ESOC)",
                   run=run_chapter, jobs=jobs,
                   report="hydrobs.report.chapters.ch4:report",
                   robustness_jobs=robustness_jobs,
                   robustness_report="hydrobs.report.chapters.robustness.ch4:report",
                   description="Tables 4-3/4-4 for p - p_ideal and p - p_c, contact-force "
                   "estimation, wall contact")


CHAPTER = _make_chapter()
