"""Chapter 5 report: the contouring tables, the ESO, barrier and stress notes, the thesis
claims of sec. 5.5 and Figs. 5-6..5-9 with a study of each claim that does not hold
(:data:`STUDIES`: the quasi-static error model of DCC and PD-CCC, the ESO's lag against the
normal channel's stiffness, the ESO's own settling time, the boom cylinder's static balance),
from the runs the jobs of :mod:`hydrobs.scenarios.ch5` return (the cases, controllers and
metrics are there)."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ...scenarios import ch5 as sc
from ...scenarios.registry import slug
from ..claims import num, study, versus
from ..signals import signal, signal_unit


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
    """The scalars the chapter's claims (:func:`claims`) need beyond
    :func:`~hydrobs.scenarios.ch5.case_metrics` and :func:`~hydrobs.scenarios.ch5.bound_report`,
    from one run; an entry whose window the run did not reach is None.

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
      estimated lumped disturbance over [1 s, t_s) [N m];
    * the numbers of the studies (:data:`STUDIES`), from the run and the model (robot,
      linkage and gains of the run's parameters; absent when they are not there):
      ``settled_error_model`` (DCC and PD-CCC runs): :func:`settled_error_model` over
      ``before`` = [t_s - 0.5 s, t_s), ``overshoot_end`` = the last 10 ms of the overshoot
      window and ``end`` = [t_s + 2.0 s, t_s + 2.5 s]; ``eso_lag`` (ESO runs):
      :func:`eso_lag_data`; ``boom_force_model``: :func:`boom_force_model` over [3 s, 5 s]."""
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
    for te in (sc.ARM_T_START, onset):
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
        m0 = win(0.0, sc.ARM_T_START, False)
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
        m1 = win(sc.ARM_T_START, onset, False)
        rms = (lambda x: None if m1 is None else
               np.sqrt(np.mean(x[m1] ** 2, axis=0)).tolist())
        out["tau_f_rms_before_Nm"] = rms(res.truth["tau_f"])
        out["tau_f_hat_rms_before_Nm"] = rms(res.logs["tau_f_hat"])
    sm = {"before": settled_error_model(res, win(onset - SETTLED_BEFORE, onset, False)),
          "overshoot_end": settled_error_model(res, win(onset + OVERSHOOT_WINDOW - 0.01,
                                                        onset + OVERSHOOT_WINDOW)),
          "end": settled_error_model(res, win(onset + SETTLED_END[0], onset + SETTLED_END[1]))}
    if any(v is not None for v in sm.values()):
        out["settled_error_model"] = sm
    lag = eso_lag_data(res, onset)
    if lag is not None:
        out["eso_lag"] = lag
    bf = boom_force_model(res, mw)
    if bf is not None:
        out["boom_force_model"] = bf
    return out


# ============================================================================ study data
#: the terms of the quasi-static error model (:func:`settled_error_model`)
PARTS = ("gravity", "damping", "load")


#: the window of the boom force's static balance of Fig. 5-14 is :data:`BOOM_SIGN_WINDOW`;
#: the tolerance of :func:`eso_step_settle_time`: the error within this share of the step
ESO_SETTLE_TOL = 0.1


def eso_step_settle_time(omega: float, dt: float, method: str = "euler",
                         horizon: float = 0.5) -> float:
    """Time [s] after which the lumped-disturbance error ``|x3_hat - x_e3|`` of the ESO
    (eq. 2.4, gains 3 omega, 3 omega^2, omega^3, run at the period ``dt`` [s] with
    ``method``) stays within :data:`ESO_SETTLE_TOL` of a unit step of x_e3 at t = 0, the ESO
    starting at the true state: the settling time set by the observer's own error dynamics
    (for dt -> 0 the error is ``exp(-omega t) (1 + omega t + (omega t)^2 / 2)``, which falls
    below 10 % at omega t = 5.32). ``omega`` [rad/s] must make the discrete ESO stable."""
    from ...estimation.discretization import chain_matrices, check_stable_bandwidth
    from ...estimation.eso import eso_error_matrix
    from ..._validation import check_positive
    check_positive("omega", omega, "rad/s")
    check_positive("dt", dt, "s")
    check_stable_bandwidth(float(omega), float(dt), method, eso_error_matrix, "ESO")
    Phi, _, g_y = chain_matrices(3, float(omega), float(dt), method)
    n = int(math.ceil(horizon / dt))
    x = np.zeros(3)
    last = -1
    for k in range(n):
        if abs(x[2] - 1.0) > ESO_SETTLE_TOL:
            last = k
        y = 0.5 * (k * dt) ** 2            # x1 of qdd = 1 (the step of x_e3) from rest
        x = Phi @ x + g_y * y              # the ESO's input a = 0 (no model)
    return (last + 1) * dt


def _model(res):
    """(robot, linkage, T) of a run from its parameters, or None when they are not there."""
    p = getattr(res, "params", None) or {}
    plant, ctrl = p.get("plant") or {}, p.get("controller") or {}
    if "robot" not in plant or "linkage" not in plant or "theta" not in ctrl:
        return None
    return _model_cached(plant["robot"], tuple(sorted(
        (k, tuple(v) if isinstance(v, list) else v) for k, v in plant["linkage"].items())),
        float(ctrl["theta"]))


_MODELS: dict = {}


def _model_cached(robot_name, linkage_items, theta):
    key = (robot_name, linkage_items, theta)
    if key not in _MODELS:
        import hydrobs
        from ...actuators.excavator_laws import ExcavatorLinkage
        from ...control.task_frame import task_transform
        _MODELS[key] = (hydrobs.load_robot(robot_name), ExcavatorLinkage(**dict(linkage_items)),
                        task_transform(theta))
    return _MODELS[key]


def _error_map(res, robot, T, q):
    """The matrix A with settled eps = A tau (tau a joint torque the loop must hold [N m]) of
    the run's controller at q, or None for a controller with disturbance compensation:
    DCC (5.41, gravity compensated, no tau_f_hat): ``eps = diag(1/(1 + k1 k2), 1/k_pt,
    1/k_pphi) T J M^-1 tau``; PD-CCC (5.40, torque reading): ``eps = T J K^-1 tau`` with the
    joint stiffness ``K = K_p + K_cc J^-1 T^-1 P T J`` (P = diag(1, 0, 0): eps_q of the
    normal error)."""
    c = res.params["controller"]
    g = c.get("gains") or {}
    J = robot.task_jacobian(q)
    if c.get("name") == "PD-CCC" and "K_p" in g:
        P = np.diag([1.0, 0.0, 0.0])
        K = np.diag(g["K_p"]) + np.diag(g["K_cc"]) @ np.linalg.solve(J, T.T @ P @ T @ J)
        return T @ J @ np.linalg.inv(K)
    if c.get("compensate") is False and "k1" in g:
        k = np.array([1.0 + g["k1"] * g["k2"], g["k_pt"], g["k_pphi"]])
        return (T @ J @ np.linalg.inv(robot.M(q))) / k[:, None]
    return None


_TASK_SCALE = np.array([1e3, 1e3, 180.0 / math.pi])       # (m, m, rad) -> (mm, mm, deg)


def settled_error_model(res, m) -> dict | None:
    """Quasi-static (settled) task-frame error of a run without disturbance compensation (DCC,
    PD-CCC; else None), over the samples ``m``: the torque the loop must hold, split into
    ``gravity`` (``G(q) + C(q, v) v``, by RNEA; zero for DCC, which compensates it), the
    cylinder ``damping`` (``tau_f - J^T F_d``) and the tip ``load`` (``J^T F_d``), each through
    the controller's error map (:func:`_error_map`, gains of ``res.params``); the mean over
    the window of each part and of the ``predicted`` sum against the ``measured`` mean of
    eps [mm, mm, deg] (normal, tangential, orientation)."""
    mod = _model(res)
    if m is None or mod is None or "tau_f" not in res.truth or "F_d" not in res.truth:
        return None
    robot, _, T = mod
    idx = np.flatnonzero(m)
    if _error_map(res, robot, T, res.x[idx[0], :3]) is None:
        return None
    comp = res.params["controller"].get("compensate") is False
    parts = {k: np.zeros(3) for k in PARTS}
    for i in idx:
        q, v = res.x[i, :3], res.x[i, 3:6]
        A = _error_map(res, robot, T, q)
        load = robot.task_jacobian(q).T @ res.truth["F_d"][i]
        tau = {"gravity": np.zeros(3) if comp else robot.rnea(q, v, np.zeros(3)),
               "damping": res.truth["tau_f"][i] - load, "load": load}
        for k in PARTS:
            parts[k] += A @ tau[k]
    parts = {k: (v / len(idx) * _TASK_SCALE).tolist() for k, v in parts.items()}
    pred = np.sum([parts[k] for k in PARTS], axis=0)
    meas = res.logs["eps"][idx].mean(axis=0) * _TASK_SCALE
    return {"measured": meas.tolist(), "predicted": pred.tolist(), "parts": parts}


def eso_lag_data(res, onset: float) -> dict | None:
    """The load step through an ESO run's normal channel (None without an ESO or a model):
    ``d_n_peak_m_s2``, the uncompensated normal disturbance ``[T J M^-1 (tau_f -
    tau_f_hat)]_n`` of largest size over [t_s, t_s + 0.1 s] [m/s^2] (signed; the load reaches
    the loop before the ESO does); ``stiffness_per_s2``, the normal channel's secant stiffness
    at the sample of peak |eps_n| in that window [1/s^2] (backstepping 5.41: ``1 + k1 k2``;
    BLF 5.19: ``k2 (k1 + lambda_n) + lambda_n_dot + w/(k_n^2 - eps_n^2)``);
    ``quasi_static_peak_mm`` = |d_n_peak| / stiffness [mm]; ``model_settle_s``, the ESO's own
    10 % settling time for a disturbance step at its bandwidth and period
    (:func:`eso_step_settle_time`) [s]."""
    c = (getattr(res, "params", None) or {}).get("controller") or {}
    mod = _model(res)
    if c.get("velocity") != "eso" or mod is None or "tau_f_hat" not in res.logs:
        return None
    robot, _, T = mod
    t = res.t
    out = {"d_n_peak_m_s2": None, "stiffness_per_s2": None, "quasi_static_peak_mm": None,
           "model_settle_s": eso_step_settle_time(float(c["omega_e"]), float(c["dt"]),
                                                  c.get("discretization") or "euler")}
    idx = np.flatnonzero((t >= onset) & (t <= onset + OVERSHOOT_WINDOW))
    if not idx.size or not _reached(t, onset + OVERSHOOT_WINDOW):
        return out
    dn = np.array([(T @ robot.task_jacobian(res.x[i, :3]) @ np.linalg.solve(
        robot.M(res.x[i, :3]), res.truth["tau_f"][i] - res.logs["tau_f_hat"][i]))[0]
        for i in idx])
    g = c["gains"]
    ip = idx[int(np.argmax(np.abs(res.logs["eps"][idx, 0])))]
    e = float(res.logs["eps"][ip, 0])
    bar = c.get("barrier")
    if bar:
        from ...control.contouring_blf import prescribed_bound
        b = c["bound"]
        k, kd, kdd = prescribed_bound(float(t[ip]), b["k_0"], b["k_inf"], b["rate"])
        rk, rkd = kd / k, (kdd * k - kd * kd) / (k * k)
        lam = math.sqrt(rk * rk + g.get("beta", 0.1))
        stiff = g["k2"] * (g["k1"] + lam) + rk * rkd / lam + bar["weight"] / (k * k - e * e)
    else:
        stiff = 1.0 + g["k1"] * g["k2"]
    d = float(dn[int(np.argmax(np.abs(dn)))])
    out.update(d_n_peak_m_s2=d, stiffness_per_s2=float(stiff),
               quasi_static_peak_mm=abs(d) / stiff * 1e3)
    return out


def boom_force_model(res, m) -> dict | None:
    """The static balance of the boom cylinder over the samples ``m`` (None without a model):
    at the sample of smallest boom force, the force ``total_N`` split into the tip ``load``
    part ``(J^T F_d)_1 / J_a11`` (also per load component F_x, F_y, M_z:
    ``load_components_N``), the ``damping`` part ``(tau_f - J^T F_d)_1 / J_a11`` and the
    remainder ``rigid_N`` (gravity, inertia, Coriolis) [N]; ``load_scale_to_flip``: the
    smallest factor s over the window with ``total - load + s load = 0`` (the load scaled by s,
    the rest as recorded), None where the load never pulls a positive rest down."""
    mod = _model(res)
    if m is None or mod is None or "tau_f" not in res.truth or "F_d" not in res.truth:
        return None
    robot, linkage, _ = mod
    idx = np.flatnonzero(m)
    rows = []
    for i in idx:
        q = res.x[i, :3]
        J = robot.task_jacobian(q)
        ja = float(linkage.jacobian(q)[0, 0])
        comp = J[:, 0] * res.truth["F_d"][i] / ja                # (J^T F_d)_1 by component
        load = float(comp.sum())
        damp = float(res.truth["tau_f"][i, 0]) / ja - load
        rows.append((float(res.u[i, 0]), load, damp, comp))
    k = int(np.argmin([r[0] for r in rows]))
    tot, load, damp, comp = rows[k]
    s = [(r[0] - r[1]) / -r[1] for r in rows if r[1] < 0.0 and r[0] - r[1] > 0.0]
    return {"t_s": float(res.t[idx[k]]), "total_N": tot, "load_N": load, "damping_N": damp,
            "rigid_N": tot - load - damp, "load_components_N": comp.tolist(),
            "load_scale_to_flip": min(s) if s else None}


#: what the quick horizon still contains (tables.md banner)
QUICK_CONTAINS = (f"the arm-speed step at {sc.ARM_T_START:g} s and the load step at 2.5 s, "
                  "but only "
                  f"the first {sc.QUICK_T_END - 2.5:.1f} s after it (horizon {sc.QUICK_T_END:g} s "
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
    sc.IMPROVED_LABEL: "named improvement, not a thesis controller: the proposed controller "
                       "and its ESO sampled at 0.1 ms instead of 1 ms, omega_e = 2000 rad/s "
                       "(the thesis's omega_e dt = 0.2), Table 5-3 gains (design step: "
                       "`hydrobs.scenarios.ch5.VARIANTS`)",
    "Proposed [barrier clipped at 0.9 k_n]": "named variant, not a thesis controller: the "
                                             "proposed controller with the barrier term "
                                             "clipped at 0.9 k_n",
}


def report(out_dir, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and figures from the jobs' runs (see
    :func:`~hydrobs.scenarios.ch5.jobs`)."""
    from .. import convergence
    from pathlib import Path
    from ..claims import claims_markdown
    from ...sim.metrics import health_entry
    from ..tables import (keys_markdown, load_metrics_json, tables_markdown,
                          validate_metrics, write_metrics_csv, write_metrics_json)
    from ...sim.result import atomic_write_text, jsonable
    out_dir = Path(out_dir)
    t_end = sc._horizon(quick)
    cases_doc: dict = {}
    notes: dict = {}
    for cname in sc.CASES:
        setup = sc.build_case(cname, t_end=t_end)
        runs = {lbl: results[f"{cname}-{slug(lbl)}"] for lbl in sc._labels(quick)}
        onset = setup.case.onset
        body = {"controllers": {lbl: sc.case_metrics(r) for lbl, r in runs.items()},
                "thesis": {},
                "health": {lbl: health_entry(r) for lbl, r in runs.items()},
                "bound": {lbl: sc.bound_report(r, onset) for lbl, r in runs.items()},
                "eso": {lbl: eso_report(r, onset) for lbl, r in runs.items()},
                "barrier": {lbl: barrier_gain(r, r.params["controller"]["dt"])
                            for lbl, r in runs.items()},
                "claim_data": {lbl: claim_data(r, onset) for lbl, r in runs.items()},
                "saturation": {lbl: {k: r.counters.get(k) for k in
                                     ("saturated_ticks", "saturated_entries")}
                               for lbl, r in runs.items()},
                "setup": setup.meta,
                "horizon_s": t_end, "quick": quick}
        if not quick:
            F = tuple(float(sc.STRESS_LOAD_FACTOR * f) for f in setup.case.F_d)
            body["stress"] = {"load_F_d": list(F), "horizon_s": sc.STRESS_T_END,
                              "runs": {lbl: results[f"{cname}-stress-{slug(lbl)}"]
                                       for lbl in sc.STRESS_CONFIGS}}
        cases_doc[cname] = body
        notes[cname] = _notes(cname, body)
        _figures(out_dir / "figures", setup, runs)
    verdicts = improvement_verdicts(jsonable(cases_doc)) if not quick else []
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
            + (improvements_markdown(verdicts) + "\n" if verdicts else "")
            + keys_markdown(["Thesis claims", *variants], KEYS))
    atomic_write_text(out_dir / "tables.md", text)
    return load_metrics_json(out_dir / "metrics.json")


# ============================================================================ improvements
def improvement_verdicts(cases: Mapping) -> list[dict]:
    """Each configuration of the proposed controller (the thesis's and every named variant of
    :data:`~hydrobs.scenarios.ch5.VARIANTS`) against the improvement targets: the smallest
    margin k_n - |eps_n| at least :data:`~hydrobs.scenarios.ch5.IMPROVEMENT_MARGIN_PCT` % of
    k_n at every sample of every thesis case, and inside the bound at every sample of every
    case of the stress study (3x tip load). ``meets`` is None where a run is missing (no
    stress study, or a configuration it does not run). Pure: reads ``cases`` (the ``"cases"``
    block of metrics.json)."""
    out = []
    for lbl in (_PROPOSED, *sc.VARIANTS):
        stress_lbl = sc.STRESS_THESIS if lbl == _PROPOSED else lbl
        nominal, stress = {}, {}
        for cname, body in cases.items():
            b = (body.get("bound") or {}).get(lbl)
            nominal[cname] = None if b is None else b["min_margin_over_bound_pct"]
            st = ((body.get("stress") or {}).get("runs") or {}).get(stress_lbl)
            stress[cname] = None if st is None else st["min_margin_over_bound_pct"]
        if not any(v is not None for v in nominal.values()):
            continue
        known = [v for v in (*nominal.values(), *stress.values()) if v is not None]
        complete = len(known) == 2 * len(cases)
        meets = (all(v >= sc.IMPROVEMENT_MARGIN_PCT for v in nominal.values())
                 and all(v > 0.0 for v in stress.values())) if complete else None
        out.append({"configuration": lbl, "min_margin_pct": nominal,
                    "stress_min_margin_pct": stress, "meets": meets})
    return out


def improvements_markdown(verdicts: list[dict]) -> str:
    """The table of :func:`improvement_verdicts` with its targets."""
    from ..claims import yes_no
    from ..tables import markdown_table
    cases = list(verdicts[0]["min_margin_pct"]) if verdicts else []
    fmt = lambda v: "-" if v is None else f"{v:.1f} %"  # noqa: E731
    rows = [(v["configuration"], *(fmt(v["min_margin_pct"][c]) for c in cases),
             *(fmt(v["stress_min_margin_pct"][c]) for c in cases),
             yes_no(v["meets"])) for v in verdicts]
    head = ("Configuration", *(f"min margin / k_n, {c}" for c in cases),
            *(f"x{sc.STRESS_LOAD_FACTOR:g} load, {c}" for c in cases), "meets the targets")
    return "\n".join([
        "## Named improvements", "",
        f"Targets (beyond the thesis, same cases): the smallest margin k_n - |eps_n| at least "
        f"{sc.IMPROVEMENT_MARGIN_PCT:g} % of k_n at every sample of both cases, and inside the "
        f"bound at every sample under the x{sc.STRESS_LOAD_FACTOR:g} tip load of the stress "
        f"study. The design step of `{sc.IMPROVED_LABEL}` is in the docstring of "
        "`hydrobs.scenarios.ch5.VARIANTS`.", "", markdown_table(head, rows), ""])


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
    return ", ".join(f"{'proposed' if k == _PROPOSED or k in sc.VARIANTS else k} {num(v)}"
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
    for te in (f"{sc.ARM_T_START:g}", "2.5"):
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
    """The thesis's statements on its chapter-5 results [T 5.5.3] as checked predicates on ``cases``
    (the ``"cases"`` block of metrics.json as :func:`report` builds it); see
    :func:`hydrobs.report.claims.claim`. The default outcome is that of the thesis configuration
    ("Proposed controller"); each named variant of :data:`~hydrobs.scenarios.ch5.VARIANTS` present
    in a case's runs replaces the proposed controller in the same check. A claim whose case or
    window is missing (quick horizon 2.6 s, a run that stopped early) is None (not checked).
    Tolerances: :data:`CLAIM_TOL`. Pure: reads ``cases`` only."""
    from ..claims import claim, explain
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
        for v in sc.VARIANTS:
            if with_variants and v in runs:
                variants[v], e = check(body, v)
                if not holds and variants[v] is not None:
                    vev.append(f"{v}: {e}")
        if quick and holds is None:
            ev += f" (quick horizon {sc.QUICK_T_END:g} s)"
        out.append(claim(cid, text, source, pred, holds, variants=variants,
                         evidence="; ".join([ev] + vev),
                         figure=f"figures/{cname}_{fig}.png" if fig else None))
    return explain(out, STUDIES, cases)


# ============================================================================ studies
def _sem(body, lbl, window):
    """One window of a run's :func:`settled_error_model` (None if absent)."""
    return (_cd(body, lbl, "settled_error_model") or {}).get(window)


def _reversed_load(w) -> list:
    """The predicted error of a :func:`settled_error_model` window with the load part's sign
    reversed (F_d read as the force on the tip instead of a load on the left of (5.4))."""
    p = w["parts"]
    return [g + d - l for g, d, l in zip(p["gravity"], p["damping"], p["load"])]


def _f(x, unit="", signed=False):
    s = "-" if x is None else (f"{x:+.3g}" if signed else f"{x:.3g}")
    return s + (f" {unit}" if unit and x is not None else "")


def _s_overshoot(cases):
    """case1.pdccc_largest_overshoot: PD-CCC's window peak against the model's error before
    and at the end of the window; ESO-DCC's and the proposed controller's ESO lag against
    their normal stiffness; DCC's quasi-static error; the reversed load."""
    b = cases.get("case1") or {}
    peaks = {lbl: _cd(b, lbl, "peak_eps_n_overshoot_mm") for lbl in (_PROPOSED, *BASELINES)}
    pb, po = _sem(b, "PD-CCC", "before"), _sem(b, "PD-CCC", "overshoot_end")
    do = _sem(b, "DCC", "overshoot_end")
    le, lp = _cd(b, "ESO-DCC", "eso_lag") or {}, _cd(b, _PROPOSED, "eso_lag") or {}
    if (any(v is None for v in peaks.values()) or None in (pb, po, do)
            or le.get("stiffness_per_s2") is None or lp.get("stiffness_per_s2") is None):
        return None
    worst = max(peaks, key=peaks.get)
    g, ld = po["parts"]["gravity"][0], po["parts"]["load"][0]
    rev = abs(_reversed_load(po)[0])
    ev = (f"peak |eps_n| over [2.5, {2.5 + OVERSHOOT_WINDOW:g}] s: {_listing(peaks, 'mm')}; "
          f"PD-CCC mean eps_n before the step / at {2.5 + OVERSHOOT_WINDOW:g} s measured "
          f"{_f(pb['measured'][0], signed=True)} / {_f(po['measured'][0], 'mm', True)}, "
          f"quasi-static from its gains, RNEA and the lumped disturbance "
          f"{_f(pb['predicted'][0], signed=True)} / {_f(po['predicted'][0], 'mm', True)} "
          f"(gravity {_f(g, signed=True)}, load {_f(ld, 'mm', True)}); uncompensated normal "
          f"disturbance at the step ESO-DCC / proposed {_f(le['d_n_peak_m_s2'])} / "
          f"{_f(lp['d_n_peak_m_s2'], 'm/s^2')}, normal stiffness at the peak "
          f"{le['stiffness_per_s2']:.0f} / {lp['stiffness_per_s2']:.0f} 1/s^2 (quasi-static "
          f"{_f(le['quasi_static_peak_mm'])} / {_f(lp['quasi_static_peak_mm'], 'mm')}); DCC "
          f"quasi-static |eps_n| at {2.5 + OVERSHOOT_WINDOW:g} s {_f(abs(do['predicted'][0]))}"
          f" mm (measured {_f(abs(do['measured'][0]), 'mm')}); load reversed: PD-CCC "
          f"quasi-static |eps_n| at {2.5 + OVERSHOOT_WINDOW:g} s {_f(rev, 'mm')}")
    fig = "figures/case1_errors.png"
    if g * ld < 0.0 and peaks["PD-CCC"] <= 1.1 * abs(pb["measured"][0]):
        cause = (f"PD-CCC does not overshoot: the load pushes the tip against its gravity sag, "
                 f"so its error swings through zero and its peak in the window is the sag it "
                 f"had before the step. The largest peak is {worst}'s"
                 + (": it meets the load step before the ESO does, as the proposed controller "
                    "does, but with the backstepping stiffness 1 + k1 k2 only, where the barrier "
                    "stiffens the proposed controller's normal channel" if worst == "ESO-DCC"
                    else "") +
                 f". With the load's sign reversed, PD-CCC's quasi-static error at "
                 f"{2.5 + OVERSHOOT_WINDOW:g} s would "
                 + ("exceed every other peak" if rev > max(v for k, v in peaks.items()
                                                          if k != "PD-CCC")
                    else "still not exceed the other peaks"))
    else:
        cause = ("PD-CCC's error does overshoot (its load part does not oppose its gravity sag, "
                 f"or its peak exceeds its error before the step), yet {worst}'s peak is "
                 "larger; the quasi-static model does not single out a cause")
    return study(cause, ev, fig)


def _s_after_load(cases):
    """case1.pdccc_largest_error_after_load: the settled errors over [4.5, 5] s against the
    quasi-static model, by term; the reversed load."""
    b = cases.get("case1") or {}
    de, pe = _sem(b, "DCC", "end"), _sem(b, "PD-CCC", "end")
    if de is None or pe is None:
        return None
    err = max(abs(w["predicted"][0] - w["measured"][0]) / max(abs(w["measured"][0]), 1e-12)
              for w in (de, pe))
    pp, dp = pe["parts"], de["parts"]
    rev_p, rev_d = abs(_reversed_load(pe)[0]), abs(_reversed_load(de)[0])
    ev = (f"mean eps_n over [{2.5 + SETTLED_END[0]:g}, {2.5 + SETTLED_END[1]:g}] s measured / "
          f"quasi-static: DCC {_f(de['measured'][0], signed=True)} / "
          f"{_f(de['predicted'][0], 'mm', True)} (damping {_f(dp['damping'][0], signed=True)},"
          f" load {_f(dp['load'][0], 'mm', True)}: d_n / (1 + k1 k2)), PD-CCC "
          f"{_f(pe['measured'][0], signed=True)} / "
          f"{_f(pe['predicted'][0], 'mm', True)} (gravity {_f(pp['gravity'][0], signed=True)}"
          f", damping {_f(pp['damping'][0], signed=True)}, load "
          f"{_f(pp['load'][0], 'mm', True)}); model within {100 * err:.1f} % of the measured "
          f"means; load reversed: DCC {_f(rev_d)}, PD-CCC {_f(rev_p, 'mm')}")
    if err > 0.1:
        return study("the quasi-static model misses the settled errors by more than 10 %: "
                     "they are not settled, or not set by the gains and the load; no cause "
                     "established", ev, "figures/case1_errors.png")
    cause = ("The settled errors follow from the gains and the lumped disturbance: DCC, "
             "without disturbance compensation, settles at the load's d_n/(1 + k1 k2)")
    if pp["gravity"][0] * pp["load"][0] < 0.0:
        cause += (", while PD-CCC's gravity sag and the load's push have opposite signs and "
                  "partly cancel")
    cause += (". With the load's sign reversed (F_d read as the force on the tip), PD-CCC's "
              "predicted error would " + ("be the largest" if rev_p > rev_d
                                          else "still not be the largest"))
    return study(cause, ev, "figures/case1_errors.png")


def _s_tangential_rank(cases):
    """case1.same_ranking_tangential_orientation: the worst tangential / orientation RMSE
    and the settled tangential / orientation errors of DCC and PD-CCC by term."""
    b = cases.get("case1") or {}
    sigs = (("tangential error", "mm", 1), ("orientation error", "deg", 2))
    rm = {s: {lbl: _rmse(b, lbl, s) for lbl in (_PROPOSED, *BASELINES)} for s, _, _ in sigs}
    if any(v is None for r in rm.values() for v in r.values()):
        return None
    worst = {s: max(r, key=r.get) for s, r in rm.items()}
    de, pe = _sem(b, "DCC", "end"), _sem(b, "PD-CCC", "end")
    if de is None or pe is None:
        return None
    ev = "; ".join(f"{s} RMSE (t >= 1 s): {_listing(rm[s], u)}" for s, u, _ in sigs)
    if set(worst.values()) != {"DCC"}:
        return study("the worst tangential / orientation tracking is "
                     f"{', '.join(sorted(set(worst.values())))}; the quasi-static model of "
                     "DCC and PD-CCC does not explain it", ev, "figures/case1_errors.png")
    ev += "".join(
        f"; settled {s} over [{2.5 + SETTLED_END[0]:g}, {2.5 + SETTLED_END[1]:g}] s measured /"
        f" quasi-static: DCC {_f(de['measured'][j], signed=True)} / "
        f"{_f(de['predicted'][j], u, True)} (load {_f(de['parts']['load'][j], u, True)}), "
        f"PD-CCC {_f(pe['measured'][j], signed=True)} / {_f(pe['predicted'][j], u, True)} "
        f"(gravity {_f(pe['parts']['gravity'][j], signed=True)}, load "
        f"{_f(pe['parts']['load'][j], u, True)})" for s, u, j in sigs)
    from ...control.contouring_blf import ContouringGains
    g = ContouringGains()
    return study("DCC, not PD-CCC, tracks worst: without disturbance compensation its "
                 "tangential and orientation errors settle at the load's d_t/k_pt and "
                 f"d_phi/k_pphi (Table 5-3: k_pt = {g.k_pt:g}, k_pphi = {g.k_pphi:g} 1/s^2), "
                 "while PD-CCC's stiff joint PD lets the same load move its errors far less; "
                 "the load's sign does not "
                 "change the sizes", ev, "figures/case1_errors.png")


def _s_eso_fast(cases):
    """case1.eso_converges_in_ms: the ESO's own step settling time at each configuration's
    bandwidth and period against the measured start settling."""
    b = cases.get("case1") or {}
    rows = []
    for lbl in (_PROPOSED, *sc.VARIANTS):
        lag, s = _cd(b, lbl, "eso_lag") or {}, _cd(b, lbl, "eso_start_settle_s")
        if lag.get("model_settle_s") is not None and s is not None:
            rows.append((lbl, lag["model_settle_s"], s))
    if not rows or rows[0][0] != _PROPOSED:
        return None
    lim = CLAIM_TOL["few_ms_s"]
    ev = ("10 % settling of the lumped-disturbance error, the ESO's own step response / "
          "measured start transient: " + "; ".join(
              f"{'thesis configuration' if lbl == _PROPOSED else lbl} "
              f"{1e3 * m:.3g} / {1e3 * s:.3g} ms" for lbl, m, s in rows)
          + f" (limit {1e3 * lim:g} ms)")
    m0, s0 = rows[0][1], rows[0][2]
    ok = [lbl for lbl, _, s in rows[1:] if s <= lim]
    if m0 > lim:
        cause = (f"At the thesis's bandwidth the ESO itself cannot settle in a few "
                 f"milliseconds: its error dynamics (a triple pole at -omega_e, run at the "
                 f"controller period) take {1e3 * m0:.3g} ms to bring a disturbance step within "
                 f"10 %, above the {1e3 * lim:g} ms limit; the start transient, no clean "
                 f"step, takes {s0 / m0:.2g} x that")
    else:
        cause = (f"The ESO's own step response settles in {1e3 * m0:.3g} ms, within the limit; "
                 f"the measured {1e3 * s0:.3g} ms are the start transient of the loop, which "
                 "this model does not contain")
    if ok:
        cause += "; the settling scales with 1/omega_e, and " + ", ".join(ok) + " meets it"
    return study(cause, ev, "figures/case1_eso.png")


def _s_only_proposed_bound(cases):
    """case2.only_proposed_keeps_bound: the margins of the baselines that keep the bound and
    why (ESO-DCC's ESO lag against its stiffness; PD-CCC's quasi-static errors)."""
    b = cases.get("case2") or {}
    bd = b.get("bound") or {}
    if any(lbl not in bd for lbl in BASELINES):
        return None
    k_inf = 1e3 * float(((b.get("setup") or {}).get("k_n") or {}).get("k_inf", 0.005))
    keep = [lbl for lbl in BASELINES if _leaves_bound(b, lbl) is False]
    ev = ["smallest margin k_n - |eps_n| (share of k_n): " + ", ".join(
        f"{lbl} {_f(bd[lbl]['min_margin_mm'], 'mm')} ({bd[lbl]['min_margin_over_bound_pct']:.1f}"
        f" %)" for lbl in BASELINES) + f"; k_n = {k_inf:g} mm after 1 s"]
    lag = _cd(b, "ESO-DCC", "eso_lag") or {}
    if lag.get("quasi_static_peak_mm") is not None:
        ev.append(f"ESO-DCC: uncompensated normal disturbance at the step "
                  f"{_f(lag['d_n_peak_m_s2'], 'm/s^2')} over the stiffness "
                  f"{lag['stiffness_per_s2']:.0f} 1/s^2 = {_f(lag['quasi_static_peak_mm'], 'mm')}"
                  f" (peak {_f(bd['ESO-DCC']['peak_eps_n_after_onset_mm'], 'mm')})")
    for lbl in ("PD-CCC", "DCC"):
        w0, w1 = _sem(b, lbl, "before"), _sem(b, lbl, "end")
        if w0 and w1:
            ev.append(f"{lbl} settled eps_n before / after the load measured "
                      f"{_f(w0['measured'][0], signed=True)} / {_f(w1['measured'][0], 'mm', True)}"
                      f", quasi-static {_f(w0['predicted'][0], signed=True)} / "
                      f"{_f(w1['predicted'][0], 'mm', True)}")
    w1 = _sem(cases.get("case1") or {}, "PD-CCC", "before")
    if w1:
        ev.append(f"case 1 PD-CCC before the load {_f(w1['measured'][0], 'mm', True)}")
    why = []
    if "ESO-DCC" in keep:
        why.append("ESO-DCC shares the proposed controller's ESO, so the load reaches its "
                   "normal channel only until the ESO catches up, and that lag's quasi-static "
                   "error stays below k_n (a thin margin: "
                   f"{bd['ESO-DCC']['min_margin_over_bound_pct']:.1f} % of k_n)")
    if "PD-CCC" in keep:
        why.append("PD-CCC's settled errors, its gravity sag and the load's push partly "
                   "cancelling, stay below k_n on the 45 deg slope")
    if not why:
        return study("every baseline leaves the bound in this run; the claim fails on the "
                     "proposed controller's side", "; ".join(ev), "figures/case2_errors.png")
    return study("; ".join(why) + " (only DCC, without disturbance compensation, settles "
                 "outside)" * ("DCC" not in keep), "; ".join(ev), "figures/case2_errors.png")


def _s_boom_sign(cases):
    """case2.boom_force_changes_sign: the boom cylinder's static balance over [3, 5] s by
    term and the load scale that would flip its sign (case 1 beside it)."""
    b = cases.get("case2") or {}
    bf = _cd(b, _PROPOSED, "boom_force_model")
    if bf is None:
        return None
    c1 = _cd(cases.get("case1") or {}, _PROPOSED, "boom_force_model") or {}
    F = (b.get("setup") or {}).get("F_d")
    comp = ", ".join(f"{n} {x:+.0f}" for n, x in zip(("F_x", "F_y", "M_z"),
                                                      bf["load_components_N"]))
    s = bf["load_scale_to_flip"]
    ev = (f"boom force at its minimum over [{BOOM_SIGN_WINDOW[0]:g}, {BOOM_SIGN_WINDOW[1]:g}] s "
          f"(t = {bf['t_s']:.3g} s): {bf['total_N']:.0f} N = rigid body (gravity, inertia) "
          f"{bf['rigid_N']:+.0f} + damping {bf['damping_N']:+.0f} + tip load "
          f"{bf['load_N']:+.0f} N ({comp} N); F_d = {F} would have to be scaled by "
          f"{'-' if s is None else f'{s:.2f}'} for the force to reach zero"
          + (f"; case 1 (its load, F_x twice case 2's): scale {c1['load_scale_to_flip']:.2f}"
             if c1.get("load_scale_to_flip") is not None else ""))
    if s is None:
        return study("the tip load does not pull the boom force down in this run (its part is "
                     "positive), so no load of this direction changes the sign", ev,
                     "figures/case2_forces.png")
    if s <= 1.0:
        return study("the load does outweigh the boom's weight at some sample by the static "
                     "balance, but the recorded force stays positive: the balance does not "
                     "explain it", ev, "figures/case2_forces.png")
    return study("The case-2 tip load is too small to outweigh the boom's weight: by the boom "
                 f"cylinder's static balance it would have to be {s:.2g} x the thesis's F_d "
                 "(sec. 5.5.3.2, the same F_d as ours) for the force to reach zero; reversing "
                 "its sign would raise the force instead", ev, "figures/case2_forces.png")


#: claim id -> its study (:func:`hydrobs.report.claims.explain`): every claim that does not
#: hold in the default configuration
STUDIES = {
    "case1.pdccc_largest_overshoot": _s_overshoot,
    "case1.pdccc_largest_error_after_load": _s_after_load,
    "case1.same_ranking_tangential_orientation": _s_tangential_rank,
    "case1.eso_converges_in_ms": _s_eso_fast,
    "case2.only_proposed_keeps_bound": _s_only_proposed_bound,
    "case2.boom_force_changes_sign": _s_boom_sign,
}


def _notes(cname: str, body: dict) -> str:
    from ..tables import markdown_table, run_label
    rows = []
    for lbl, b in body["bound"].items():
        sat = body["saturation"][lbl]["saturated_entries"]
        pk = b["peak_eps_n_after_onset_mm"]
        rows.append((run_label(lbl, body.get("health", {}).get(lbl)), f"{b['min_margin_mm']:.3f}",
                     f"{b['t_min_margin_s']:.3f}", f"{b['min_margin_over_bound_pct']:.1f} %",
                     f"YES ({b['n_samples_outside']} samples)" if b["violated"] else "no",
                     "-" if pk is None else f"{pk:.3f}", sat))
    lines = ["The thesis gives Figs. 5-8/5-12 only, no numbers: the thesis columns are empty.",
             "", "Prescribed bound |eps_n(t)| < k_n(t) (smallest margin k_n - |eps_n| over the "
             "run, peak |eps_n| after the load step at 2.5 s):", "",
             markdown_table(("Controller", "min margin [mm]", "at t [s]", "min margin / k_n",
                             "left the bound", "peak after 2.5 s [mm]", "saturated entries"),
                            rows)]
    rows = []
    for lbl, e in body["eso"].items():
        if not e:
            continue
        g = body["barrier"].get(lbl, {}).get("barrier_gain_dt2")
        rows.append((lbl, f"{e['x_e3_step'][2]:.1f}", f"{1e3 * e['time_to_10pct_s'][2]:.0f}",
                     f"{e['error_integral_0.2s'][2]:.2f}", "-" if g is None else f"{g:.3f}"))
    lines += ["ESO lag against the load step (bucket joint): step of x_e3 = -M^-1 tau_f, time "
              "until the estimate stays within 10 %, integral of the estimation error over 0.2 s "
              "(ideal third-order ESO: 3 step / omega_e); incremental barrier gain at the worst "
              "sample times dt^2:", "",
              markdown_table(("Controller", "x_e3 step [rad/s^2]", "time to 10 % [ms]",
                              "error integral [rad/s]", "barrier gain dt^2"), rows)]
    if "stress" in body:
        st = body["stress"]
        rows = [(run_label(lbl, b.get("health")), f"{b['min_margin_mm']:.3f}",
                 f"{b['peak_eps_n_after_onset_mm']:.3f}", b["n_samples_outside"],
                 b["saturated_entries"], (b.get("health") or {}).get("reason") or "ok")
                for lbl, b in st["runs"].items()]
        lines += [f"Stress study (NOT the thesis scenario): load x{sc.STRESS_LOAD_FACTOR:g} = "
                  f"{st['load_F_d']}, {st['horizon_s']} s:", "",
                  markdown_table(("Configuration", "min margin [mm]", "peak after 2.5 s [mm]",
                                  "samples outside", "saturated entries", "run health"), rows)]
    m = body["setup"]
    lines += [f"Setup [A]: arm speed {m['arm_speed']['speed']} rad/s from "
              f"{m['arm_speed']['t_start']} s, q2 from "
              f"{math.degrees(m['arm_speed']['q2_start']):.1f} deg; start eps_n(0) = "
              f"{m['eps_n0'] * 1e3:.0f} mm; D = {m['damping']} N s/m."]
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
    return {f"{c}_{k}.png": f"Fig. {n}: {sc.CASES[c].title.split(':')[0]}, {_FIG_WHAT[k]}"
            for c, nums in FIGURE_NUMBERS.items() for k, n in nums.items()}


def _figures(fig_dir, setup: sc.Ch5Setup, runs: dict) -> None:
    """Figures like Figs. 5-6..5-14 for one case."""
    from ..figures import distinct_styles, legend_outside, new_figure, save_figure, \
        zoom_inset
    from ...sim.metrics import health_entry
    from ..tables import run_label
    cname = setup.case.name
    titles = figure_titles()
    kin_ref = setup.reference
    main = [c for c in sc.CONTROLLERS if c in runs]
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
        e = signal(r, "contour_error", "logs")
        axes[0].plot(r.t, e[:, 0] * 1e3, label=labels[lbl], **sty[lbl])
        axes[1].plot(r.t, e[:, 0] * 1e3, label=labels[lbl], **sty[lbl])
        axes[2].plot(r.t, e[:, 1] * 1e3, label=labels[lbl], **sty[lbl])
        axes[3].plot(r.t, np.degrees(e[:, 2]), label=labels[lbl], **sty[lbl])
    r0 = runs[main[0]]
    for ax in axes[:2]:
        k_n = signal(r0, "contour_bound", "logs")
        ax.plot(r0.t, k_n * 1e3, "k--", lw=0.8, label="+-k_n(t): prescribed bound")
        ax.plot(r0.t, -k_n * 1e3, "k--", lw=0.8)
        ax.axvline(onset, color="0.5", lw=0.8, ls=":", label=f"load step at {onset:g} s")
        ax.set_ylabel("eps_n [mm]")
    axes[1].set_ylim(-8, 8)
    axes[1].set_title("a) contouring error, zoom", fontsize=8)
    # the proposed controller's contouring error in the working mode (after the arm-speed step
    # transient, up to the load step) is a fraction of a millimetre: an inset over that stretch
    pr = runs.get("Proposed controller")
    if pr is not None and pr.t[-1] > 1.0:
        t0, t1 = sc.ARM_T_START + 0.2, min(onset, float(pr.t[-1]))
        m = (pr.t >= t0) & (pr.t < t1)
        if m.any():
            eps_p = signal(pr, "contour_error", "logs")
            z = 1.5 * max(float(np.abs(eps_p[m, 0]).max()) * 1e3, 0.02)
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
    v_hat = signal(r, "joint_velocity_estimate", "logs")
    tau_f, tau_f_hat = signal(r, "disturbance", "truth"), signal(r, "disturbance_estimate", "logs")
    for j, jn in enumerate(("boom", "arm", "bucket")):
        axes[0].plot(r.t, np.degrees(r.x[:, j] - r.logs["q_hat"][:, j]), lw=1.0, label=jn)
        axes[1].plot(r.t, np.degrees(r.x[:, 3 + j] - v_hat[:, j]), lw=1.0, label=jn)
        l, = axes[2].plot(r.t, tau_f[:, j], lw=1.5, alpha=0.5, label=f"{jn} true")
        axes[2].plot(r.t, tau_f_hat[:, j], "--", lw=1.0, color=l.get_color(),
                     label=f"{jn} estimate")
    axes[0].set_ylabel("q - q_hat [deg]")
    axes[1].set_ylabel("v - v_hat [deg/s]")
    axes[2].set_ylabel(f"tau_f [{signal_unit(r, 'disturbance', 'truth')}]")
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
