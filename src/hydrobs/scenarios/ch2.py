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
from pathlib import Path

import numpy as np

from .registry import slug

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

    class Ch2Disturbance(DisturbanceTerm):
        """-(F_c tanh(v/0.01) + b v) + A sin(2 pi f t) + step (t >= T_STEP) [N m]."""

        def __init__(self):
            self.F_c = np.asarray(case.coulomb, dtype=float)
            self.b = np.asarray(case.viscous, dtype=float)
            self.A = np.asarray(case.sine, dtype=float)
            self.step = np.asarray(case.step, dtype=float) if step else 0.0 * self.A
            self.w = 2 * math.pi * SIN_FREQ

        def torque(self, t, q, v, robot):
            tau = self.A * math.sin(self.w * t) - self.F_c * np.tanh(v / 0.01) - self.b * v
            return tau + self.step if t >= T_STEP else tau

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


def _controller_class():
    from ..sim import Controller

    class ObserverBank(Controller):
        """Computed-torque tracking on (measured q, true v) with every observer of the bank
        fed the same (q, u); logs each observer's estimate for the sample time t_k."""

        def __init__(self, case: RobotCase, nominal, dt: float = DT_CTRL) -> None:
            self.case, self.robot, self.dt = case, nominal, dt

        def reset(self, t0, y0):
            self.obs = make_observers(self.robot, self.dt)
            q0 = y0["q"]
            for name, o in self.obs.items():
                if name == "MO + Levant":
                    mo, lev = o
                    lev.reset(q0)
                    mo.reset(q0, np.zeros(self.robot.nv))
                elif name == "MO (true v)":
                    o.reset(q0, y0["v"])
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
                key = slug(name)
                if name == "MO + Levant":
                    mo, lev = o
                    v_lev = lev.estimate[1]          # z_1 for t_k (data up to t_{k-1})
                    est = mo.update(q, u, v_lev)
                    lev.update(q)
                elif name == "MO (true v)":
                    est = o.update(q, u, v)
                else:
                    est = o.estimate                 # x_hat(t_k), then advance with (q_k, u_k)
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
    key = f"{slug(name)}_tau_d_hat"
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
        key = slug(name)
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


def summary_rows(body: dict, n: int) -> list[list]:
    """Compact per-observer rows: RMS/max over joints of the velocity and tau_d errors (after
    the transient), the slowest 5 % settling time and largest peak in the step window."""
    rows = []
    for name in OBSERVERS:
        sig = body["controllers"][name]

        def worst(signal, stat):               # "-" for a run that stopped before the window
            vals = [sig[f"{signal} joint{j + 1}"].get("after transient", {}).get(stat)
                    for j in range(n)]
            return "–" if None in vals else f"{max(vals):.3g}"

        st = body.get("step", {}).get(name, {})

        def slowest(key):
            ts = [st[k].get(key, "absent") for k in st]
            if not ts or "absent" in ts:
                return "–"
            return "not settled" if any(x is None for x in ts) else f"{1e3 * max(ts):.0f}"

        def largest(key):
            pk = [st[k].get(key) for k in st]
            return f"{max(pk):.3g}" if pk and None not in pk else "–"

        ch = body["chattering_sign_changes_per_s"][name]
        tv = body["total_variation_ratio"][name]
        rows.append([name, worst("velocity", "rmse"), worst("velocity", "max"),
                     worst("tau_d", "rmse"), worst("tau_d", "max"), slowest("t_5pct_s"),
                     largest("peak_error_Nm"),
                     slowest("isolated_t_5pct_s"), largest("isolated_peak_Nm"),
                     "–" if None in ch.values() else f"{max(ch.values()):.0f}",
                     "–" if None in tv.values() else f"{max(tv.values()):.2g}"])
    return rows


READING = """Reading the table. "t 5 %" is the time after the step until |tau_d_hat - tau_d|
enters and stays in 5 % of the step height within the step window (all disturbance terms
present); "step only" is the same for the step response alone (run minus a twin run without the
step). Theory for a pure step: ESO (triple pole at -omega) 6.3/omega = 42 ms at acceleration
level, ESMO reduced dynamics (double pole) 4.7/omega = 32 ms, momentum observer (first order)
3/K_O = 20 ms. The discontinuous ESMO and the SMO switch between +-eta every sample at 1 kHz; the
ESMO integrates that with gain omega^2 (about omega^2 eta dt = 11 rad/s^2 per sample), the SMO's
filter sees omega eta: both disturbance estimates chatter (sign changes ~ 1/(2 dt), total
variation hundreds of times the truth's); eq. 4.9 (eps > 0) removes it. The SMO's velocity is
biased by about d/omega (eq. 2.29). "MO (true v)" uses the true velocity, a sensor the others do
not have; its velocity error is 0 by construction.
"""

SUMMARY_HEADERS = ["Observer", "vel RMS [rad/s]", "vel max [rad/s]", "tau_d RMS [N m]",
                   "tau_d max [N m]", "t 5 % [ms]", "peak in step [N m]",
                   "t 5 % step only [ms]", "peak step only [N m]", "sign changes [1/s]",
                   "TV ratio"]


#: label -> meaning: the "Key" under every table of tables.md (cases, observers, runs)
KEYS = {
    "hyq_leg": "the torque-driven reduced HyQ leg (2 joints: hip and knee flexion/extension), "
               "with payload, friction, torque step and sinusoid",
    "ur5": "the UR5 arm of example-robot-data (6 joints), same kind of disturbances",
    "hyq_leg_nostep": "twin run of hyq_leg without the torque step (isolates the step response)",
    "ur5_nostep": "twin run of ur5 without the torque step (isolates the step response)",
    "ESO": "extended state observer, eq. 2.4 (the thesis's ESO), omega = 150 rad/s",
    "ESMO": "extended sliding mode observer, eq. 2.12-2.13 (the thesis's ESMO), discontinuous "
            "switching, eta = 0.5 rad/s",
    "ESMO (eq. 4.9)": "the ESMO with the boundary layer of eq. 4.9 (eps = 5e-4 rad, as in "
                      "chapter 4): no chattering",
    "SMO": "sliding mode observer, eq. 2.24-2.25 (the thesis's SMO), disturbance from the "
           "low-pass filtered switching term",
    "MO + Levant": "De Luca's generalized momentum observer (the thesis's baseline, "
                   "K_O = 150 1/s) on a Levant-differentiated velocity: sees q only",
    "MO (true v)": "the momentum observer given the true velocity (an extra sensor the others "
                   "lack): a reference, not a competitor",
}

#: what the quick horizon still contains (tables.md banner)
QUICK_CONTAINS = (f"the disturbance step at t = {T_STEP:g} s and its whole {STEP_WINDOW:g} s "
                  f"step window (quick horizon {T_END_QUICK:g} s instead of {T_END:g} s)")

_FIG_KINDS = {"velocity": "velocity estimates against the truth",
              "tau_d": "torque-level disturbance estimates against the truth",
              "step_error": "disturbance estimation error around the torque step",
              "step_only": "response to the step alone (run minus twin without the step)"}


def figure_titles() -> dict:
    """{PNG file name: title} of every figure of the chapter. Chapter 2 of the thesis has no
    simulation and no figures: ours are numbered "Fig. 2-S<n>" (S: supplementary, ours)."""
    out, n = {}, 1
    for name in CASES:
        for kind, what in _FIG_KINDS.items():
            out[f"{name}_{kind}.png"] = f"Fig. 2-S{n}: {name}, {what} (ours, no thesis figure)"
            n += 1
    return out


def _clip_to_smooth(ax, peak: float, band: float) -> None:
    """y range of the smooth observers (the chattering ESMO and SMO run off it, said in the
    axes)."""
    if peak > 0.0:
        y = 1.3 * max(peak, band)
        ax.set_ylim(-y, y)
        ax.text(0.99, 0.03, "y range of the smooth observers; ESMO, SMO clipped",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=6, color="0.3")


def _figures(fig_dir: Path, name: str, res, truth, case: RobotCase, twin=None) -> None:
    from ..report.figures import distinct_styles, legend_outside, new_figure, save_figure
    titles = figure_titles()
    t = res.t
    n = truth["v"].shape[1]
    joints = [0, 1] if n <= 2 else [0, 1, 4]
    truth_style = dict(color="k", lw=2.0, alpha=0.5, zorder=1)
    # the two discontinuous observers chatter: draw them first and faint, so the smooth ones
    # stay visible on top; the smooth ones get their own line style and marker
    order = ("ESMO", "SMO") + tuple(o for o in OBSERVERS if o not in ("ESMO", "SMO"))
    sty = distinct_styles(order)
    for k in ("ESMO", "SMO"):
        sty[k].update(alpha=0.35, marker="", zorder=1.5)
    size = (8.0, 0.8 + 2.2 * len(joints))
    for kind, tkey, unit in (("velocity", "v", "rad/s"), ("tau_d", "tau_d", "N m")):
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_{kind}.png"], size=size)
        for ax, j in zip(axes, joints):
            field_ = "v_hat" if kind == "velocity" else "tau_d_hat"
            for obs in order:
                ax.plot(t, res.logs[f"{slug(obs)}_{field_}"][:, j], label=obs, **sty[obs])
            ax.plot(t, truth[tkey][:, j], label="truth", **truth_style)
            ax.set_ylabel(f"joint {j + 1} [{unit}]")
        legend_outside(axes[0], fontsize=7)
        axes[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{name}_{kind}.png")
    if t[-1] > T_STEP:
        m = (t >= T_STEP - 0.05) & (t <= T_STEP + STEP_WINDOW)
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_step_error.png"],
                               size=size)
        lim = {}
        for ax, j in zip(axes, joints):
            for obs in order:
                e = res.logs[f"{slug(obs)}_tau_d_hat"][m, j] - truth["tau_d"][m, j]
                ax.plot(t[m], e, label=obs, **sty[obs])
                if obs not in ("ESMO", "SMO"):
                    lim[j] = max(lim.get(j, 0.0), float(np.abs(e).max()))
            band = 0.05 * abs(case.step[j])
            _clip_to_smooth(ax, lim.get(j, 0.0), band)
            ax.axhspan(-band, band, color="0.85", zorder=0, label="+-5 % of the step height")
            ax.axvline(T_STEP, color="0.3", lw=0.8, ls="--", label=f"step at {T_STEP:g} s")
            ax.set_ylabel(f"joint {j + 1} [N m]")
        legend_outside(axes[0], fontsize=7)
        axes[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{name}_step_error.png")
    if twin is not None and t[-1] > T_STEP:
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_step_only.png"],
                               size=size)
        lim = {}
        for ax, j in zip(axes, joints):
            for obs in order:
                ti, ei = isolated_step_error(res, truth, twin[0], twin[1], obs)
                if ei is not None:
                    ax.plot(ti, ei[:, j], label=obs, **sty[obs])
                    if obs not in ("ESMO", "SMO"):
                        lim[j] = max(lim.get(j, 0.0), float(np.abs(ei[:, j]).max()))
            band = 0.05 * abs(case.step[j])
            _clip_to_smooth(ax, lim.get(j, 0.0), band)
            ax.axhspan(-band, band, color="0.85", zorder=0, label="+-5 % of the step height")
            ax.set_ylabel(f"joint {j + 1} [N m]")
        legend_outside(axes[0], fontsize=7)
        axes[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{name}_step_only.png")


#: estimated wall time per simulated second of one run [s] (job order and time estimate)
COST_PER_SIM_S = {"hyq_leg": 2.9, "ur5": 5.0}


def _run_job(ctx, *, name: str, quick: bool, twin: bool) -> dict:
    """Job: one robot case (``twin``: its run without the step); saves the run (decimated,
    see :mod:`hydrobs.runner`) and returns it whole with its lumped-disturbance truth (1 kHz
    records of a few seconds: small) and its health (:func:`hydrobs.report.tables.health_entry`)."""
    from ..report.tables import health_entry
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


def report(out_dir, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and figures from the jobs' runs (see :func:`jobs`)."""
    from . import convergence
    from ..report.tables import (health_entry, keys_markdown, load_metrics_json, markdown_table,
                                 write_metrics_csv, write_metrics_json, write_tables_md)
    from ..robot import load_robot
    out_dir = Path(out_dir)
    cases_doc, notes = {}, {}
    for name in CASES:
        case = CASES[name]
        res, truth = results[name]["res"], results[name]["truth"]
        tw = results[f"{name}_nostep"]
        twin = (tw["res"], tw["truth"])
        nv = load_robot(case.robot).nv
        body = case_metrics(res, truth, case, twin=twin)
        body["setup"] = {"robot": case.robot, "case": {k: getattr(case, k) for k in
                                                      case.__dataclass_fields__},
                         "omega": OMEGA, "eta": ETA, "eps": EPS, "K_O": K_O,
                         "levant_L": LEVANT_L, "Kp": KP, "Kd": KD, "t_step": T_STEP,
                         "step_window_s": STEP_WINDOW, "t_transient": T_TRANSIENT,
                         "t_end": float(res.t_final if hasattr(res, "t_final") else res.t[-1]),
                         "quick": quick, "status": res.status}
        body["thesis_note"] = ("chapter 2 of the thesis has no simulation: no thesis values")
        # one run serves every observer: its health is the case's (the heading carries the mark)
        body["health"] = {name: results[name].get("health") or health_entry(res),
                          f"{name}_nostep": tw.get("health") or health_entry(tw["res"])}
        cases_doc[name] = body
        notes[name] = ("Summary (max over joints; errors after the transient, t >= "
                       f"{T_TRANSIENT} s):\n\n"
                       + markdown_table(SUMMARY_HEADERS, summary_rows(body, nv))
                       + "\n" + keys_markdown(OBSERVERS, KEYS)
                       + "\n" + READING
                       + "\nChapter 2 of the thesis has no simulation: no thesis values.")
        _figures(out_dir / "figures", name, res, truth, case, twin=twin)
    write_metrics_json(out_dir / "metrics.json", "ch2", cases_doc, quick=quick)
    write_metrics_csv(out_dir / "metrics.csv", "ch2", cases_doc)
    write_tables_md(out_dir / "tables.md", "ch2",
                    {k: {"controllers": v["controllers"], "health": v["health"]}
                     for k, v in cases_doc.items()},
                    title="Chapter 2: ESO, ESMO, SMO and the momentum observer compared"
                    + (" (quick mode)" if quick else ""), notes=notes,
                    preamble=convergence.statement("ch2", quick=quick), quick=quick,
                    quick_contains=QUICK_CONTAINS, keys=KEYS)
    return load_metrics_json(out_dir / "metrics.json")


def run_chapter(out_dir, *, quick: bool = False, progress: bool = False) -> dict:
    """Run both robot cases into ``out_dir`` (metrics.json, tables.md, figures/, runs/): the
    jobs of :func:`jobs` one after another in this process, then :func:`report`."""
    from ..runner import run_serially
    return run_serially(jobs(quick), report, out_dir, quick=quick, progress=progress)


def robustness_jobs(quick: bool = False) -> list:
    """The jobs of the robustness study (:mod:`hydrobs.scenarios.robustness.ch2`)."""
    from .robustness import ch2 as study
    return study.jobs(quick)


def robustness_report(d, results: dict, *, quick: bool = False) -> dict:
    """The robustness study's tables and figures into ``d`` (``<out>/ch2/robustness``)."""
    from .robustness import ch2 as study
    return study.report(d, results, quick=quick)


def _chapter():
    from .registry import Chapter
    return Chapter(id="ch2", title="Chapter 2: state and disturbance observers compared (ESO, "
                   "ESMO, SMO, momentum observer)", run=run_chapter, jobs=jobs, report=report,
                   robustness_jobs=robustness_jobs, robustness_report=robustness_report,
                   description="torque-driven HyQ leg and UR5, friction + payload + step + "
                   "sinusoid; no thesis numbers (the chapter has proofs only)")


CHAPTER = _chapter()
