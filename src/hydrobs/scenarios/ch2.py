"""Chapter 2: the observers side by side (ESO, ESMO, SMO, and De Luca's momentum observer).

The thesis's chapter 2 gives proofs, not a simulation (there are no thesis numbers to compare
with: the "thesis" blocks of metrics.json are empty). This scenario builds the comparison the
chapter implies, on (a) the torque-driven reduced HyQ leg and (b) the UR5 of example-robot-data.

Setting (all choices ours, [A] in MODEL_DATA.md terms)
------------------------------------------------------
* True plant: :class:`hydrobs.plants.arm.TorqueDrivenArm` on a copy of the robot carrying a
  payload the observers' nominal model does not know, plus joint disturbances (table below).
  RK4 at 1e-4 s, controller and observers at 1 kHz, zero-order hold (the thesis's rates).
* Tracking controller: computed torque on the *nominal* model,
  ``u = M(q)(qdd_d + K_p (q_d - q) + K_d (qd_d - v)) + C(q, v) v + G(q)`` with ``K_p = 100``,
  ``K_d = 20`` (1/s^2, 1/s: double pole at -10), closed on the measured q and the TRUE velocity
  (a sensor the observers do not get). No estimate is fed back, so every observer sees exactly
  the same data (q and the applied u) and the comparison is one of estimation alone.
* References: leg ``q_d = [-0.2, 1.4] + 0.5 cos(pi t)`` rad (the offsets and amplitude of the
  thesis's chapter-3 reference, at 0.5 Hz);
  ur5 ``q_d = [0, -1.2, 1.2, -1.0, 1.0, 0] + 0.3 cos(pi t)``.
  The cosine starts at rest, so the observers (reset with v_hat = 0, d_hat = 0) start without a
  velocity error: the switching observers need ``||x2_tilde|| < eta`` to reach their surface
  (eq. 2.15-2.16), and a sine reference (1.6-2.3 rad/s initial velocity error against eta = 0.5)
  made the ESMO diverge in a trial run: the thesis's "parameter selection for initial conditions
  needs to be careful" (2.6). Velocity reversals fall at t = k s; the disturbance step is at
  t = 1.5 s, midway between two, so the 5 % settling after it is not masked by a
  Coulomb-friction reversal.
* Lumped disturbance relative to the nominal model (what all observers estimate):

  ===========================  =========================  ==================================
  term                         hyq_leg                    ur5
  ===========================  =========================  ==================================
  Coulomb, tanh(v / 0.01)      [0.5, 0.3] N m             [2, 2, 1.5, 0.5, 0.5, 0.5] N m
  viscous                      [0.5, 0.3] N m s/rad       [2, 2, 1, 0.2, 0.2, 0.2] N m s/rad
  payload (unmodelled mass)    0.5 kg at the foot         1.0 kg at tool0
  step at t = 1.5 s            [2, 1] N m                 [8, 8, 4, 1, 1, 0.5] N m
  sinusoid, 2 Hz               [0.5, 0.25] N m            [2, 2, 1, 0.25, 0.25, 0.1] N m
  ===========================  =========================  ==================================

  Truth of the lumped disturbance: ``d = qdd_true - forward_dynamics_nominal(q, v, u)`` at every
  controller sample (the true plant's acceleration minus the nominal model's), and
  ``tau_d = M_nominal(q) d``: it includes the payload's inertia, gravity and input-gain error.
* Observers (the same bandwidth for all, omega = 150 rad/s, the thesis's omega_e1 of chapter 3):

  ================  ==========================================================================
  name              law and settings
  ================  ==========================================================================
  ESO               eq. 2.4, omega = 150, Euler
  ESMO              eq. 2.12-2.13, omega = 150, eta = 0.5 rad/s (discontinuous switching)
  ESMO (eq. 4.9)    the same with eps = 5e-4 rad (eta/eps = 1000 1/s, the ratio of chapter 4)
  SMO               eq. 2.24-2.25, omega = 150, eta = 0.5; d_hat = omega v low-pass filtered,
                    tau_f = 1/omega
  MO + Levant       De Luca's momentum observer, K_O = 150 1/s, on the velocity of a 2nd-order
                    Levant differentiator of q (L = 200 rad/s^3, Taylor discretization), so it
                    too sees only q
  MO (true v)       the same observer given the true velocity: a reference with an extra sensor
  ================  ==========================================================================

Reported per observer and joint (metrics.json schema of :mod:`hydrobs.report.tables`):
velocity error v_hat - v [rad/s] and torque-level disturbance error tau_d_hat - tau_d [N m],
window "after transient" (t >= 0.5 s) and window "step" (1.5-1.9 s); extra: the time after the
step until |tau_d_hat - tau_d| enters and stays in 5 % of the step height (within the step window;
null if it does not), the peak error in the step window, the same two for the step response
*alone* (the run minus a twin run without the step, which removes the ambient error of the other
disturbance terms; exact for the linear ESO), and two chattering measures of tau_d_hat after the
transient: sign changes per second of its sample-to-sample increment (a 2 Hz truth gives ~4-10),
and its total variation over that of the truth (1 = as smooth as the truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

OMEGA = 150.0
ETA = 0.5
EPS = 5e-4
K_O = 150.0
LEVANT_L = 200.0
KP, KD = 100.0, 20.0
DT_CTRL, DT_PLANT = 1e-3, 1e-4
T_STEP = 1.5
STEP_WINDOW = 0.4
T_TRANSIENT = 0.5
T_END, T_END_QUICK = 6.0, 2.0
SIN_FREQ = 2.0  # Hz, the sinusoidal disturbance
REF_FREQ = 0.5  # Hz, the reference

OBSERVERS = ("ESO", "ESMO", "ESMO (eq. 4.9)", "SMO", "MO + Levant", "MO (true v)")


@dataclass(frozen=True)
class RobotCase:
    """Data of one robot case (SI units).

    Attributes
    ----------
    robot : str
        name for :func:`hydrobs.load_robot`.
    q_offset, q_amp : tuple
        reference offset [rad] and amplitude [rad] per joint.
    coulomb : tuple
        Coulomb friction level per joint [N m].
    viscous : tuple
        viscous friction per joint [N m s/rad].
    payload_kg : float
        unmodelled point mass at the task frame [kg].
    step : tuple
        joint-torque step at T_STEP [N m].
    sine : tuple
        amplitude of the 2 Hz joint-torque sinusoid [N m].
    """

    robot: str
    q_offset: tuple
    q_amp: tuple
    coulomb: tuple
    viscous: tuple
    payload_kg: float
    step: tuple
    sine: tuple


CASES = {
    "hyq_leg": RobotCase("hyq_leg", (-0.2, 1.4), (0.5, 0.5), (0.5, 0.3), (0.5, 0.3), 0.5,
                         (2.0, 1.0), (0.5, 0.25)),
    "ur5": RobotCase("ur5", (0.0, -1.2, 1.2, -1.0, 1.0, 0.0), (0.3,) * 6,
                     (2.0, 2.0, 1.5, 0.5, 0.5, 0.5), (2.0, 2.0, 1.0, 0.2, 0.2, 0.2), 1.0,
                     (8.0, 8.0, 4.0, 1.0, 1.0, 0.5), (2.0, 2.0, 1.0, 0.25, 0.25, 0.1)),
}


def with_payload(robot, mass: float, frame: str | None = None):
    """A copy of ``robot`` carrying a point mass [kg] at ``frame`` (default: the task frame),
    added to the inertia of the frame's parent joint body."""
    import pinocchio as pin
    true = robot.copy()
    model = true.model
    fid = model.getFrameId(frame or robot.task_frame)
    f = model.frames[fid]
    jid = f.parentJoint if hasattr(f, "parentJoint") else f.parent
    lever = np.array(f.placement.translation)
    model.inertias[jid] = model.inertias[jid] + pin.Inertia(float(mass), lever, np.zeros((3, 3)))
    true.data = model.createData()
    return true


def reference(case: RobotCase, t: float):
    """q_d, qd_d, qdd_d at time t."""
    w = 2 * math.pi * REF_FREQ
    off, amp = np.asarray(case.q_offset), np.asarray(case.q_amp)
    s, c = math.sin(w * t), math.cos(w * t)
    return off + amp * c, -amp * w * s, -amp * w * w * c


def _disturbance_term(case: RobotCase, step: bool):
    """Friction + sinusoid + step as one :class:`~hydrobs.plants.arm.DisturbanceTerm` (one
    call per plant derivative instead of three)."""
    from ..plants.arm import DisturbanceTerm
    from ..timesignals import Onset, SumOfSines

    class Ch2Disturbance(DisturbanceTerm):
        """-(F_c tanh(v/0.01) + b v) + A sin(2 pi f t) + step (t >= T_STEP) [N m]."""

        def __init__(self):
            self.F_c = np.asarray(case.coulomb, dtype=float)
            self.b = np.asarray(case.viscous, dtype=float)
            self.A = np.asarray(case.sine, dtype=float)
            self.step = np.asarray(case.step, dtype=float) if step else 0.0 * self.A
            self.w = 2 * math.pi * SIN_FREQ
            self._sine = SumOfSines(((1.0, self.w, 0.0),))           # sin(2 pi f t)
            self._step = Onset(tuple(np.atleast_1d(self.step).tolist()), t_on=T_STEP)

        def torque(self, t, q, v, robot):
            tau = self.A * self._sine(t) - self.F_c * np.tanh(v / 0.01) - self.b * v
            return tau + self._step(t)       # zeros before T_STEP

        def params(self):
            return {"type": "Ch2Disturbance", "coulomb_Nm": self.F_c.tolist(),
                    "tanh_v_s_rad_s": 0.01, "viscous_Nms_rad": self.b.tolist(),
                    "sine_Nm": self.A.tolist(), "sine_Hz": SIN_FREQ,
                    "step_Nm": np.atleast_1d(self.step).tolist(), "t_step_s": T_STEP}

    return Ch2Disturbance()


def build_plant(case: RobotCase, nominal, step: bool = True):
    """The true plant: the robot with the payload, friction, step (unless ``step=False``, the
    twin run that isolates the step response) and sinusoid."""
    from ..plants.arm import TorqueDrivenArm
    true_robot = with_payload(nominal, case.payload_kg)
    return TorqueDrivenArm(true_robot, _disturbance_term(case, step),
                           measure_velocity=True), true_robot


def make_observers(nominal, dt: float = DT_CTRL) -> dict:
    """The observer bank (module docstring), keyed by name."""
    from ..estimation import (ESMO, ESO, SMO, LevantDifferentiator, MomentumObserver)
    return {
        "ESO": ESO(nominal, omega=OMEGA, dt=dt),
        "ESMO": ESMO(nominal, omega=OMEGA, eta=ETA, eps=0.0, dt=dt),
        "ESMO (eq. 4.9)": ESMO(nominal, omega=OMEGA, eta=ETA, eps=EPS, dt=dt),
        "SMO": SMO(nominal, omega=OMEGA, eta=ETA, dt=dt),
        "MO + Levant": (MomentumObserver(nominal, K_O=K_O, dt=dt),
                        LevantDifferentiator(L=LEVANT_L, dt=dt, order=2, n=nominal.nv)),
        "MO (true v)": MomentumObserver(nominal, K_O=K_O, dt=dt),
    }


#: the log-key prefix of each observer of the bank (signal naming rule of
#: :mod:`hydrobs.contracts.signals`: letters, an index attached to its letter)
LOG_KEYS = {"ESO": "eso", "ESMO": "esmo", "ESMO (eq. 4.9)": "esmo_smooth", "SMO": "smo",
            "MO + Levant": "mo_levant", "MO (true v)": "mo_true_v"}


def log_key(name: str) -> str:
    """The log-key prefix of observer ``name`` (:data:`LOG_KEYS`)."""
    return LOG_KEYS[name]


def observer_log_signals(n: int | str = "n") -> tuple:
    """The declared logs of the observer bank: per observer its estimates at t_k."""
    from ..contracts import Signal
    out = []
    for name in OBSERVERS:
        key = log_key(name)
        out += [Signal(f"{key}_v_hat", (n,), "rad/s", "\\hat{x}_2", f"{name}: joint velocity"),
                Signal(f"{key}_tau_d_hat", (n,), "N m", "M \\hat{d}",
                       f"{name}: lumped disturbance torque"),
                Signal(f"{key}_d_hat", (n,), "rad/s^2", "\\hat{d}",
                       f"{name}: lumped disturbance, acceleration level")]
    return tuple(out)


def _controller_class():
    from ..sim import Controller

    class ObserverBank(Controller):
        """Computed-torque tracking on (measured q, true v) with every observer of the bank
        fed the same (q, u); logs each observer's estimate for the sample time t_k."""

        def __init__(self, case: RobotCase, nominal, dt: float = DT_CTRL) -> None:
            self.case, self.robot, self.dt = case, nominal, dt
            self.log_signals = observer_log_signals()

        def reset(self, t0, y0):
            self.obs = make_observers(self.robot, self.dt)
            q0 = y0["q"]
            for name, o in self.obs.items():
                if name == "MO + Levant":
                    mo, lev = o
                    lev.reset(q0)
                    mo.reset((q0, np.zeros(self.robot.nv)))
                elif name == "MO (true v)":
                    o.reset((q0, y0["v"]))
                else:
                    o.reset(q0)

        def params(self):
            return {"omega": OMEGA, "eta": ETA, "eps": EPS, "K_O": K_O, "levant_L": LEVANT_L,
                    "Kp": KP, "Kd": KD, "velocity_in_loop": "true (measured) velocity"}

        def step(self, t, y):
            r = self.robot
            q, v = y["q"], y["v"]
            qd, vd, ad = reference(self.case, t)
            u = r.M(q) @ (ad + KP * (qd - q) + KD * (vd - v)) + r.nle(q, v)
            logs = {}
            for name, o in self.obs.items():
                key = log_key(name)
                if name == "MO + Levant":
                    mo, lev = o
                    v_lev = lev.current.z[1]         # z_1 for t_k (data up to t_{k-1})
                    est = mo.update((q, v_lev), u)
                    lev.update(q)
                elif name == "MO (true v)":
                    est = o.update((q, v), u)
                else:
                    est = o.current                  # x_hat(t_k), then advance with (q_k, u_k)
                    o.update(q, u)
                logs[f"{key}_v_hat"] = est.v_hat
                logs[f"{key}_tau_d_hat"] = est.tau_d_hat
                logs[f"{key}_d_hat"] = est.d_hat
            return u, logs

    return ObserverBank


def lumped_truth(res, plant, nominal) -> dict:
    """d = qdd_true - fd_nominal(q, v, u) and tau_d = M_nominal d at every recorded sample."""
    n = nominal.nv
    d = np.empty((len(res.t), n))
    tau = np.empty_like(d)
    for k, (t, x, u) in enumerate(zip(res.t, res.x, res.u)):
        q, v = x[:n], x[n:]
        qdd = plant.deriv(t, x, u)[n:]
        d[k] = qdd - nominal.forward_dynamics(q, v, u)
        tau[k] = nominal.M(q) @ d[k]
    return {"d": d, "tau_d": tau, "v": res.x[:, n:].copy()}


def run_case(name: str, *, quick: bool = False, progress: bool = False, step: bool = True,
             t_end: float | None = None, sensors=None):
    """Simulate one robot case; returns (SimResult, truth dict, RobotCase, nominal robot).
    ``step=False``: the twin run without the step (for the isolated step response);
    ``sensors``: a :class:`hydrobs.sim.SensorSet` for the measured q and v (None: ideal)."""
    from ..errors import SimulationError
    from ..robot import load_robot
    from ..sim import simulate
    case = CASES[name]
    nominal = load_robot(case.robot)
    plant, _ = build_plant(case, nominal, step=step)
    ctrl = _controller_class()(case, nominal)
    q0, v0, _ = reference(case, 0.0)
    if t_end is None:
        t_end = T_END_QUICK if quick else T_END
    tag = "" if step else "-nostep"
    try:
        res = simulate(plant, ctrl, t_end=t_end, x0=np.concatenate([q0, v0]),
                       dt_plant=DT_PLANT, dt_ctrl=DT_CTRL, progress=progress,
                       name=f"ch2-{name}{tag}", sensors=sensors,
                       meta={"case": name, "observers": list(OBSERVERS), "quick": quick,
                             "step": step})
    except SimulationError as exc:      # diverged or failed: report what it reached
        if exc.partial_result is None or not len(exc.partial_result.t):
            raise
        res = exc.partial_result
    return res, lumped_truth(res, plant, nominal), case, nominal


def run_twin(name: str, *, progress: bool = False):
    """The run without the step, up to the end of the step window (identical to the main run
    before T_STEP: the simulation is deterministic)."""
    return run_case(name, step=False, t_end=T_STEP + STEP_WINDOW + 2 * DT_CTRL,
                    progress=progress)


def _sign_changes_per_s(x, dt):
    dx = np.diff(x)
    dx = dx[np.abs(dx) > 1e-12 * max(1.0, float(np.abs(x).max()))]
    return float(np.count_nonzero(np.diff(np.sign(dx)))) / (len(x) * dt)


def isolated_step_error(res, truth, twin_res, twin_truth, name: str) -> tuple:
    """(t, e) in the step window of the step response alone: the difference of the tau_d
    errors of the run and its twin without the step (exact for a linear observer on the same
    trajectory; for the others, the response to the step with the ambient error removed)."""
    t = res.t
    m = (t >= T_STEP) & (t <= T_STEP + STEP_WINDOW)
    k = np.flatnonzero(m)
    if k.size == 0 or len(twin_res.t) <= k[-1]:
        return t[m], None
    key = f"{log_key(name)}_tau_d_hat"
    e = res.logs[key][k] - truth["tau_d"][k]
    e0 = twin_res.logs[key][k] - twin_truth["tau_d"][k]
    return t[m], e - e0


def _tv_ratio(x, ref):
    """Total variation of an estimate over that of the truth (1 = as smooth as the truth)."""
    tv_ref = float(np.sum(np.abs(np.diff(ref))))
    return float(np.sum(np.abs(np.diff(x)))) / tv_ref if tv_ref > 0 else float("nan")


def case_metrics(res, truth, case: RobotCase, twin=None) -> dict:
    """{"controllers": {observer: {signal: {window: stats}}}, "step": ..., "chattering": ...};
    ``twin = (twin_res, twin_truth)`` adds the isolated step response."""
    from ..sim.metrics import error_metrics, time_to_band
    t = res.t
    n = truth["v"].shape[1]
    windows = {"after transient": (T_TRANSIENT, None),
               "step": (T_STEP, T_STEP + STEP_WINDOW)}
    if t[-1] < T_STEP:
        windows.pop("step")
    if t[-1] <= T_TRANSIENT:                # a run that stopped before the window
        windows.pop("after transient")
    ctrls, step, chat, tv = {}, {}, {}, {}
    in_step = (t >= T_STEP) & (t <= T_STEP + STEP_WINDOW)
    after = t >= T_TRANSIENT
    for name in OBSERVERS:
        key = log_key(name)
        ev = res.logs[f"{key}_v_hat"] - truth["v"]
        ed = res.logs[f"{key}_tau_d_hat"] - truth["tau_d"]
        sig = {}
        for j in range(n):
            sig[f"velocity joint{j + 1}"] = {w: error_metrics(t, ev[:, j], window=win,
                                                              unit="rad/s")
                                             for w, win in windows.items()}
        for j in range(n):
            sig[f"tau_d joint{j + 1}"] = {w: error_metrics(t, ed[:, j], window=win, unit="N m")
                                          for w, win in windows.items()}
        ctrls[name] = sig
        if in_step.any():
            step[name] = {}
            for j in range(n):
                ts = time_to_band(t[in_step], ed[in_step, j], ref_level=case.step[j], band=0.05,
                                  after=T_STEP)
                step[name][f"joint{j + 1}"] = {
                    "t_5pct_s": ts, "peak_error_Nm": float(np.abs(ed[in_step, j]).max()),
                    "step_Nm": case.step[j]}
            if twin is not None:
                ti, ei = isolated_step_error(res, truth, twin[0], twin[1], name)
                if ei is not None:
                    for j in range(n):
                        step[name][f"joint{j + 1}"]["isolated_t_5pct_s"] = time_to_band(
                            ti, ei[:, j], ref_level=case.step[j], band=0.05, after=T_STEP)
                        step[name][f"joint{j + 1}"]["isolated_peak_Nm"] = float(
                            np.abs(ei[:, j]).max())
        enough = int(after.sum()) >= 3        # None: the run stopped before the window
        chat[name] = {f"joint{j + 1}": _sign_changes_per_s(res.logs[f"{key}_tau_d_hat"][after, j],
                                                           DT_CTRL) if enough else None
                      for j in range(n)}
        tv[name] = {f"joint{j + 1}": _tv_ratio(res.logs[f"{key}_tau_d_hat"][after, j],
                                               truth["tau_d"][after, j]) if enough else None
                    for j in range(n)}
    return {"controllers": ctrls, "thesis": {}, "step": step,
            "chattering_sign_changes_per_s": chat, "total_variation_ratio": tv}


#: estimated wall time per simulated second of one run [s] (job order and time estimate)
COST_PER_SIM_S = {"hyq_leg": 2.9, "ur5": 5.0}


def _run_job(ctx, *, name: str, quick: bool, twin: bool) -> dict:
    """Job: one robot case (``twin``: its run without the step); saves the run (decimated,
    see :mod:`hydrobs.runner`) and returns it whole with its lumped-disturbance truth (1 kHz
    records of a few seconds: small) and its health (:func:`hydrobs.sim.metrics.health_entry`)."""
    from ..sim.metrics import health_entry
    if twin:
        res, truth, _, _ = run_twin(name, progress=ctx.progress)
        ctx.save_run(res, f"{name}_nostep.npz")
    else:
        res, truth, _, _ = run_case(name, quick=quick, progress=ctx.progress)
        ctx.save_run(res, f"{name}.npz")
    return {"res": res, "truth": truth, "health": health_entry(res)}


def jobs(quick: bool = False) -> list:
    """Both robot cases and their twin runs without the step, as independent jobs
    (:mod:`hydrobs.runner`). The twin equals the main run before the step at T_STEP (the
    simulation is deterministic); it is run from t = 0 (no resumable simulation)."""
    from ..runner import Job
    out = []
    t_main = T_END_QUICK if quick else T_END
    t_twin = T_STEP + STEP_WINDOW + 2 * DT_CTRL
    for name in CASES:
        c = COST_PER_SIM_S.get(name, 5.0)
        out.append(Job(name, _run_job, kwargs=dict(name=name, quick=quick, twin=False),
                       cost=c * t_main, t_end=t_main))
        out.append(Job(f"{name}_nostep", _run_job, kwargs=dict(name=name, quick=quick,
                                                               twin=True),
                       cost=c * t_twin, t_end=t_twin))
    return out


def run_chapter(out_dir, *, quick: bool = False, progress: bool = False) -> dict:
    """Run both robot cases into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then the report
    (:func:`hydrobs.report.chapters.ch2.report`, the chapter's hook)."""
    from ..runner import run_serially
    return run_serially(jobs(quick), CHAPTER.report, out_dir, quick=quick, progress=progress)


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch2`)."""
    from .robustness import ch2 as study
    return study.jobs(quick)


def _chapter():
    from .registry import Chapter
    return Chapter(id="ch2", title="Chapter 2: state and disturbance observers compared (ESO, "
                   "ESMO, SMO, momentum observer)", run=run_chapter, jobs=jobs,
                   report="hydrobs.report.chapters.ch2:report",
                   robustness_jobs=robustness_jobs,
                   robustness_report="hydrobs.report.chapters.robustness.ch2:report",
                   description="torque-driven HyQ leg and UR5, friction + payload + step + "
                   "sinusoid; no thesis numbers (the chapter has proofs only)")


CHAPTER = _chapter()
