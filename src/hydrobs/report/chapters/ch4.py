"""Chapter 4 report: the error tables beside Tables 4-3 and 4-4, the force-estimation,
steady-deflection, control-signal and discrete-stability notes, the rankings, the thesis claims
of sec. 4.4.3 and Figs. 4-3..4-8, from the runs the jobs of :mod:`hydrobs.scenarios.ch4`
return (the cases, controllers and metrics are there)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from ...control.admittance_filter import AdmittanceParams
from ...scenarios import ch4 as sc
from ...scenarios.registry import slug
from ...units import MM
from ..claims import num, versus
from ..signals import signal, signal_unit


def force_estimation_report(case: sc.Ch4Case, res) -> dict:
    """Contact-force estimation error per axis: RMS, peak (whole window) and, for each force
    step, the time after it until |error| stays within 5 % of the step height."""
    from ...sim.metrics import time_to_band
    t = res.t
    Fh = np.asarray(signal(res, "contact_force_estimate", "logs"))
    F = sc.true_contact_force(res)
    err = Fh - F
    m = (t >= case.window[0]) & (t <= case.window[1])
    out = {}
    for axis in case.axes:
        j = "xy".index(axis)
        ent = {"rms_N": float(np.sqrt(np.mean(err[m, j] ** 2))),
               "peak_N": float(np.max(np.abs(err[m, j])))}
        steps = [s for s in case.steps if s[2] == j]
        times = [s[0] for s in steps] + [t[-1] + 1.0]
        for i, (ts, height, _) in enumerate(steps):
            sel = (t >= ts) & (t < times[i + 1])
            if sel.sum() < 2:
                continue
            tt = time_to_band(t[sel], err[sel, j], ref_level=height, band=0.05, after=ts)
            ent[f"t5_after_{ts:g}s"] = tt
        out[axis] = ent
    if case.wall is not None:
        for wname, (a, b) in (("free_motion", (0.0, case.meta["reference_reaches_wall_at"])),
                              ("contact", (case.meta["reference_reaches_wall_at"], t[-1]))):
            s = (t >= a) & (t <= b)
            if s.any():
                out[f"y_{wname}"] = {"rms_N": float(np.sqrt(np.mean(err[s, 1] ** 2))),
                                     "peak_N": float(np.max(np.abs(err[s, 1])))}
    return out


def steady_deflection_check(case: sc.Ch4Case, res, settle: float = 3.0) -> dict | None:
    """Admittance behaviour: in steady contact the foot deflection p - p_d equals K_d^-1 F_c.
    Averages over the last second before the force is released (case 1) or the end of the
    run (case 2), at least ``settle`` s after the last change."""
    t = res.t
    K = AdmittanceParams.thesis().K_d
    if case.foot_force is not None:
        t1 = case.meta["t_off"]
    else:
        t1 = t[-1]
    t0 = t1 - 1.0
    if case.foot_force is not None and t0 < case.meta["t_on"] + min(settle, 0.5 * (
            case.meta["t_off"] - case.meta["t_on"])):
        return None
    m = (t >= t0) & (t < t1)
    if not m.any() or res.status != "completed":
        return None
    p = np.asarray(res.logs["p"])[m].mean(axis=0)
    p_d = np.asarray(signal(res, "task_reference", "logs"))[m].mean(axis=0)
    F = sc.true_contact_force(res)[m].mean(axis=0)
    expected = np.linalg.solve(K, F)
    dev = p - p_d
    return {"window_s": [float(t0), float(t1)], "deflection_mm": (dev / MM).tolist(),
            "K_d^-1 F_c_mm": (expected / MM).tolist(), "F_c_N": F.tolist(),
            "difference_mm": ((dev - expected) / MM).tolist()}


#: length of the transient window after each force step in which the control signals are
#: compared (Fig. 4-5) [s]
CONTROL_TRANSIENT_S = 0.5


#: the valves, in the column order of ``res.u``
VALVES = ("hip", "knee")


def control_signal_report(case: sc.Ch4Case, runs: dict, reference: str = "ESOLCC") -> dict:
    """The valve commands of Fig. 4-5, per completed run and valve [V]: ``peak_abs_V_after_<t>s``
    = max |u| in the :data:`CONTROL_TRANSIENT_S` after each force step (cut at the next step);
    ``steady_mean_V`` = mean u over the steady window of :func:`steady_deflection_check` (None
    where that window overlaps the step's transient, e.g. in quick mode);
    ``rms_diff_vs_<reference>_V`` = RMS of u - u_reference over the case window (None for the
    reference itself, or when the two records do not share their time axis). Empty for a case
    without foot force steps."""
    if case.foot_force is None:
        return {}
    ok = {c: r for c, r in runs.items() if r.status == "completed"}
    t_on, t_off = case.meta["t_on"], case.meta["t_off"]
    t0_steady = t_off - 1.0
    steady_ok = t0_steady >= t_on + min(3.0, 0.5 * (t_off - t_on))
    ref = ok.get(reference)
    out = {}
    for c, r in ok.items():
        t, u = np.asarray(r.t), np.asarray(r.u, dtype=float)
        win = (t >= case.window[0]) & (t <= case.window[1])
        same_axis = (ref is not None and c != reference and len(ref.t) == len(t)
                     and np.allclose(np.asarray(ref.t), t))
        ent = {}
        for j, valve in enumerate(VALVES):
            v = {}
            for ts, t_next in ((t_on, t_off), (t_off, t[-1] + 1.0)):
                m = (t >= ts) & (t < min(ts + CONTROL_TRANSIENT_S, t_next))
                v[f"peak_abs_V_after_{ts:g}s"] = (float(np.max(np.abs(u[m, j])))
                                                  if m.any() else None)
            ms = (t >= t0_steady) & (t < t_off)
            v["steady_mean_V"] = float(np.mean(u[ms, j])) if steady_ok and ms.any() else None
            v[f"rms_diff_vs_{reference}_V"] = (
                float(np.sqrt(np.mean((u[win, j] - np.asarray(ref.u, dtype=float)[win, j]) ** 2)))
                if same_axis else None)
            ent[valve] = v
        out[c] = ent
    return out


#: length of the window after each force step that the step split of the errors counts as the
#: step's transient (:func:`step_split_report`) [s]
STEP_TRANSIENT_S = 1.0


def _rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def _max_abs(x) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else None


def step_split_report(case: sc.Ch4Case, res, transient: float = STEP_TRANSIENT_S
                      ) -> dict | None:
    """The errors of a case with force steps split into the steps' transients and the rest of
    the case window, per axis: the force-estimation error F_c_hat - F_c [N] and the admittance
    error p - p_ideal [mm], over ``"transient"`` (the union of [t_s, t_s + ``transient``) for
    every step t_s, inside the window) and ``"rest"`` (the rest of the window):
    ``force_rms_N``, ``admittance_max_mm``, ``admittance_rms_mm``, ``admittance_mean_part_mm``
    (sum of |e| over the part / the window's sample count: the two parts add up to the
    window's mean |e|) and each error's ``*_sumsq_share_transient`` (the transient's share of
    the window's sum of squares, 0..1). Per step (``"after_steps"``, keyed by t_s in s):
    ``t_half_s``, per axis the time after t_s until the estimate has moved from its value at
    t_s by half the step [s] (None: not before the next step), and ``max_inner_mm``, per axis
    max |p - p_c| in the :data:`CONTROL_TRANSIENT_S` after t_s. None for a case without force
    steps or a run that did not complete."""
    from ...errors import ParameterError
    if not (isinstance(transient, (int, float)) and math.isfinite(transient)
            and transient > 0.0):
        raise ParameterError(f"step_split_report: transient = {transient!r} s must be a "
                             "finite number > 0 (the default is STEP_TRANSIENT_S = 1 s)")
    if case.foot_force is None or not case.steps or res.status != "completed":
        return None
    t = np.asarray(res.t)
    F_hat = np.asarray(signal(res, "contact_force_estimate", "logs"), dtype=float)
    f_err = F_hat - sc.true_contact_force(res)
    errs = sc.error_signals(res)
    adm, inner = errs["admittance"] / MM, errs["inner"] / MM
    win = (t >= case.window[0]) & (t <= case.window[1])
    starts = sorted({s[0] for s in case.steps})
    tr = np.zeros_like(win)
    for ts in starts:
        tr |= (t >= ts) & (t < ts + transient)
    tr &= win
    rest = win & ~tr
    n_win = int(win.sum())
    out: dict = {"transient_s": float(transient), "steps_s": [float(s) for s in starts]}
    for axis in case.axes:
        j = "xy".index(axis)
        fe, e = f_err[:, j], np.abs(adm[:, j])
        ss_f, ss_e = float(np.sum(fe[win] ** 2)), float(np.sum(e[win] ** 2))
        out[axis] = {
            "force_rms_N": {"transient": _rms(fe[tr]), "rest": _rms(fe[rest])},
            "force_sumsq_share_transient": float(np.sum(fe[tr] ** 2)) / ss_f if ss_f else None,
            "admittance_max_mm": {"transient": _max_abs(e[tr]), "rest": _max_abs(e[rest])},
            "admittance_rms_mm": {"transient": _rms(e[tr]), "rest": _rms(e[rest])},
            "admittance_mean_part_mm": {"transient": float(e[tr].sum()) / n_win,
                                        "rest": float(e[rest].sum()) / n_win},
            "admittance_sumsq_share_transient": (float(np.sum(e[tr] ** 2)) / ss_e
                                                 if ss_e else None),
        }
    after = {}
    for i, ts in enumerate(starts):
        t_next = starts[i + 1] if i + 1 < len(starts) else t[-1] + 1.0
        seg = (t >= ts) & (t < t_next)
        if not seg.any():
            continue
        k0 = int(np.argmax(seg))
        ent = {"t_half_s": {}, "max_inner_mm": {}}
        for axis in case.axes:
            j = "xy".index(axis)
            height = sum(s[1] for s in case.steps if s[0] == ts and s[2] == j)
            moved = np.abs(F_hat[seg, j] - F_hat[k0, j]) >= 0.5 * abs(height)
            ent["t_half_s"][axis] = (float(t[seg][np.argmax(moved)] - ts)
                                     if height and moved.any() else None)
            m = seg & (t < ts + CONTROL_TRANSIENT_S)
            ent["max_inner_mm"][axis] = _max_abs(inner[m, j])
        after[f"{ts:g}"] = ent
    out["after_steps"] = after
    return out


#: the true normal wall force above which the foot is in contact (case 2) [N]
CONTACT_ON_N = 0.01


def contact_friction_report(case: sc.Ch4Case, res, robot=None, actuators=None) -> dict | None:
    """Case 2 (the wall): the force-estimation error on y against the cylinder friction mapped
    to the foot. An observer without load cells (ESOC) drives its model with x3 instead of the
    load-cell force F = x3 - F_a, so its estimate is F_c - J^-T J_a^T F_a
    (:mod:`hydrobs.estimation.esmo_force`). Returns ``reference_reaches_wall_s`` (where the
    claims' contact phase starts) and ``first_contact_s`` (the first sample with the true
    normal force above :data:`CONTACT_ON_N`; None: no contact) [s];
    ``force_rms_contact_phase_N`` and ``force_rms_after_first_contact_N``: RMS of
    F_c_hat_y - F_c,y over the contact phase and from the first contact on;
    ``mean_estimate_before_touch_N``: mean F_c_hat_y between the two times (None when the
    foot touches first); ``friction_at_foot_rms_N``: RMS of (J^-T J_a^T F_a)_y and
    ``error_minus_friction_rms_N``: RMS of (F_c_hat - F_c + J^-T J_a^T F_a)_y over the contact
    phase (near 0 when the error is the friction) [N], these two on at most 4000 evenly
    spaced samples. None for a case without a wall or a run that did not complete."""
    if case.wall is None or res.status != "completed":
        return None
    import hydrobs
    from ...actuators.presets import hyq_actuators
    robot = robot if robot is not None else hydrobs.load_robot("hyq_leg")
    actuators = actuators if actuators is not None else hyq_actuators(4)
    t = np.asarray(res.t)
    F = sc.true_contact_force(res)
    F_hat = np.asarray(signal(res, "contact_force_estimate", "logs"), dtype=float)
    err = F_hat[:, 1] - F[:, 1]
    t_ref = float(case.meta["reference_reaches_wall_at"])
    on = F[:, 1] > CONTACT_ON_N
    t_first = float(t[np.argmax(on)]) if on.any() else None
    phase = t >= t_ref
    before = (t >= t_ref) & (t < t_first) if t_first is not None else phase
    idx = np.flatnonzero(phase)
    idx = idx[::max(1, int(math.ceil(idx.size / 4000)))]
    q = np.asarray(res.x)[idx, :robot.nv]
    F_a = np.asarray(res.truth["F_a"], dtype=float)[idx]
    f_foot = np.array([np.linalg.solve(robot.task_jacobian(qq).T, actuators.jacobian(qq) * fa)
                       for qq, fa in zip(q, F_a)]).reshape(-1, 2)
    return {"reference_reaches_wall_s": t_ref, "first_contact_s": t_first,
            "force_rms_contact_phase_N": _rms(err[phase]),
            "force_rms_after_first_contact_N": (_rms(err[t >= t_first])
                                                if t_first is not None else None),
            "mean_estimate_before_touch_N": (float(np.mean(F_hat[before, 1]))
                                             if before.any() else None),
            "friction_at_foot_rms_N": _rms(f_foot[:, 1]),
            "error_minus_friction_rms_N": _rms(err[idx] + f_foot[:, 1])}


def peak_time_report(case: sc.Ch4Case, res) -> dict | None:
    """Per axis: the time of max |p - p_ideal| over the case window [s] (where a table's
    maximum sits, e.g. in case 2's start-up transient). None for a run that did not complete."""
    if res.status != "completed":
        return None
    t = np.asarray(res.t)
    e = np.abs(sc.error_signals(res)["admittance"])
    win = (t >= case.window[0]) & (t <= case.window[1])
    return {axis: float(t[win][np.argmax(e[win, "xy".index(axis)])]) for axis in case.axes}


def discrete_stability_report() -> dict:
    """Spectral radii of the explicit-Euler error dynamics of the observers, per period, at
    1 kHz (plain Euler) and at the case-2 setting (CASE2_DT_CTRL with CASE2_SUBSTEPS
    sub-steps); the ESMO entries are its boundary-layer linearization (eta = 1, eps = 1e-3).
    Closed-loop finding (simulation, not this linear analysis): at 1 kHz the loop with
    1500 rad/s observers is unstable (ESOLCC diverges from the start for omega >= 1200; stable
    at 900), which is why case 2 runs its controllers at 5 kHz."""
    from ...estimation.discretization import spectral_radius, transition_matrix
    from ...estimation.eso import eso_error_matrix
    from ...estimation.esmo_force import esmo_linearized_matrix
    from ...estimation.matched_disturbance import matched_error_matrix

    def rho(A, dt, ns):
        return spectral_radius(np.linalg.matrix_power(transition_matrix(A, dt / ns, "euler"),
                                                      ns))
    rep = {}
    for w in (20.0, sc.CASE2_OMEGA):
        A_eso = eso_error_matrix(w)
        A_esmo = esmo_linearized_matrix(w, 1.0, 1e-3)
        lam = np.linalg.eigvals(A_esmo)
        rep[f"omega_{w:g}"] = {
            "ESO_poles": [float(x) for x in np.linalg.eigvals(A_eso).real.round(3)],
            "ESMO_boundary_layer_poles": [f"{z.real:.2f}{z.imag:+.2f}j" for z in lam],
            "ESMO_max_stable_euler_step_s": float(np.min(-2.0 * lam.real / np.abs(lam) ** 2)),
            "ESO_rho_euler_1sub": rho(A_eso, 1e-3, 1),
            "ESMO_rho_euler_1sub": rho(A_esmo, 1e-3, 1),
            "ESO_rho_case2_setting": rho(A_eso, sc.CASE2_DT_CTRL, sc.CASE2_SUBSTEPS),
            "ESMO_rho_case2_setting": rho(A_esmo, sc.CASE2_DT_CTRL, sc.CASE2_SUBSTEPS),
        }
    rep["matched_omega_200_rho_euler_1kHz"] = spectral_radius(transition_matrix(
        matched_error_matrix(200.0), 1e-3, "euler"))
    rep["case2_setting"] = {"dt_ctrl_s": sc.CASE2_DT_CTRL, "substeps": sc.CASE2_SUBSTEPS,
                            "observer_step_s": sc.CASE2_DT_CTRL / sc.CASE2_SUBSTEPS}
    return rep


def ranking(metrics: dict, signal_kind: str, axes, controllers=sc.CONTROLLERS,
            window: str | None = None) -> dict:
    """Per axis: the controllers ordered by max error, and whether the thesis's ranking
    (the first of ``controllers``, the proposed one, smallest; ESOC largest) holds."""
    out = {}
    for axis in axes:
        sig = sc._signal_name(axis, signal_kind)
        vals = {}
        for c in controllers:
            body = metrics.get(c, {}).get(sig)
            if body:
                vals[c] = (body[window] if window else next(iter(body.values())))["max"]
        order = sorted(vals, key=vals.get)
        out[axis] = {"order_by_max": order, "max_mm": vals,
                     "thesis_ranking_holds": bool(len(order) == 3 and order[0] == controllers[0]
                                                  and order[-1] == "ESOC")}
    return out


def _rankings(case: sc.Ch4Case, metrics: dict) -> dict:
    """"<error> | <controller set> | <window>" -> per-axis ranking by max."""
    out = {}
    for w in sc._windows(case):
        wn = sc._win_name(w)
        for kind, label in (("admittance", "p - p_ideal"), ("inner", "p - p_c")):
            for sname, ctrls in (("thesis controllers", sc.CONTROLLERS),
                                 *((f"{v} as the proposed", (v, "ESOLCC", "ESOC"))
                                   for v in sc.VARIANTS)):
                out[f"{label} | {sname} | {wn}"] = ranking(metrics, kind, case.axes, ctrls, wn)
    return out


#: the named variants of the claims table: the controller that plays the proposed one and which
#: window of case 2 (0: the whole run, 1: from :data:`~hydrobs.scenarios.ch4.CASE2_SETTLE` s on)
CLAIM_VARIANTS = {"Proposed-eta5": {"proposed": "Proposed-eta5", "window": 0},
                  sc.IMPROVED: {"proposed": sc.IMPROVED, "window": 0},
                  "after start-up": {"proposed": "Proposed", "window": 1}}


#: "high-quality" force estimation (case 1): the error settles into 5 % of each step within
#: this time after it [s]
T5_GOOD_S = 1.0


#: steady admittance behaviour: |p - p_d - K_d^-1 F_c| within this share of |K_d^-1 F_c|
STEADY_REL_TOL = 0.01


#: "the control signals remain the same" in steady state: mean valve commands within [V]
STEADY_U_TOL_V = 0.01


#: "the force estimation error of ESOC exists" in free motion (case 2): its RMS is at least
#: this many times that of every load-cell observer
FREE_MOTION_RATIO = 10.0


#: "all estimates track the contact force" (case 2): contact-phase RMS error below this share
#: of the steady contact force
CONTACT_TRACK_REL = 0.2


_TABLE_STATS = ("max", "mean", "std")


class _Cfg:
    """One configuration of a case for the claims: its body in ``cases``, the controller in
    the proposed one's role, and the statistics window."""

    def __init__(self, body: Mapping, proposed: str, window: int) -> None:
        self.body, self.proposed = body, proposed
        self.ex = body.get("extra") or {}
        self.ctrl = body.get("controllers") or {}
        wins = []
        for sigs in self.ctrl.values():
            for w in sigs.values():
                wins += [k for k in w if k not in wins]
        main = self.ex.get("window_s")
        if main is not None:
            mn = sc._win_name(main)
            wins = [mn] + [k for k in wins if k != mn]
        self.window = wins[window] if window < len(wins) else None

    def role(self, c: str) -> str:
        return self.proposed if c == "Proposed" else c

    def missing(self, ctrls) -> str | None:
        """Why the claim cannot be checked on ``ctrls`` (roles) here, or None."""
        if self.window is None:
            return "no statistics window"
        status = self.ex.get("status") or {}
        div = self.ex.get("diverged_at_s") or {}
        for c in ctrls:
            name = self.role(c)
            if name not in self.ctrl or status.get(name, "completed") != "completed":
                at = f" at {div[name]:.3g} s" if name in div else ""
                return f"{name} {status.get(name, 'not run')}{at}"
        return None

    def stat(self, c: str, signal: str, stat: str) -> float:
        return self.ctrl[self.role(c)][signal][self.window][stat]

    def fe(self, c: str) -> dict:
        return (self.ex.get("force_estimation") or {}).get(self.role(c)) or {}


def _check(cases: Mapping, case: str, variants, ctrls, fn, window_variants: bool = True):
    """Run ``fn(cfg) -> (outcome, evidence)`` in the default configuration and in each named
    variant that changes something for ``ctrls``; returns (holds, {variant: outcome},
    evidence)."""
    body = cases.get(case)
    configs = {"default": {"proposed": "Proposed", "window": 0}}
    for v in variants:
        spec = CLAIM_VARIANTS[v]
        if spec["window"] and (not window_variants or case != "case2"):
            continue
        if spec["proposed"] != "Proposed" and "Proposed" not in ctrls:
            continue
        if isinstance(body, Mapping) and spec["proposed"] != "Proposed" and not (
                spec["proposed"] in (body.get("controllers") or {})
                or spec["proposed"] in ((body.get("extra") or {}).get("status") or {})):
            continue            # a variant these runs do not hold (e.g. older metrics)
        configs[v] = spec
    out, ev = {}, []
    for name, spec in configs.items():
        if not isinstance(body, Mapping):
            res, text = None, f"{case} not in the runs"
        else:
            cfg = _Cfg(body, spec["proposed"], spec["window"])
            why = cfg.missing(ctrls)
            if why is None:
                try:
                    res, text = fn(cfg)
                except (KeyError, TypeError, IndexError) as exc:
                    res, text = None, f"numbers missing ({exc!r})"
            else:
                res, text = None, f"not checked ({why})"
        out[name] = None if res is None else bool(res)
        ev.append(f"{name}: {text}")
    holds = out.pop("default")
    return holds, out, "; ".join(ev)


def _order_text(vals: Mapping[str, float], unit: str = "") -> str:
    return " < ".join(f"{c} {num(v)}" for c, v in sorted(vals.items(), key=lambda kv: kv[1])) \
        + (f" {unit}" if unit else "")


def _t5_key(ts: float) -> str:
    return f"t5_after_{ts:g}s"


def _steps(cfg: _Cfg):
    s = cfg.ex.get("setup") or {}
    return (s["t_on"], s["t_off"])


def _c1_loadcell_good(cfg):
    parts, ok = [], True
    for c in ("Proposed", "ESOLCC"):
        for a in ("x", "y"):
            ts5 = [cfg.fe(c)[a].get(_t5_key(ts)) for ts in _steps(cfg)]
            ok &= all(v is not None and v <= T5_GOOD_S for v in ts5)
            parts.append(f"{cfg.role(c)} {a} " + "/".join(
                "never" if v is None else num(v) for v in ts5))
    return ok, "t5 on/off [s] " + ", ".join(parts)


def _c1_esmo_fastest(cfg):
    parts, ok = [], True
    for a in ("x", "y"):
        for ts in _steps(cfg):
            v = {c: cfg.fe(c)[a].get(_t5_key(ts)) for c in ("Proposed", "ESOLCC", "ESOC")}
            inf = {c: math.inf if x is None else x for c, x in v.items()}
            ok &= v["Proposed"] is not None and inf["Proposed"] < min(inf["ESOLCC"], inf["ESOC"])
            parts.append(f"{a} at {ts:g} s: " + " / ".join(
                f"{num(v[c])}" for c in ("Proposed", "ESOLCC", "ESOC")))
    return ok, f"t5 [s] {cfg.proposed} / ESOLCC / ESOC: " + "; ".join(parts)


def _c1_esoc_force_worst(cfg):
    parts, ok = [], True
    for a in ("x", "y"):
        v = {cfg.role(c): cfg.fe(c)[a]["rms_N"] for c in ("Proposed", "ESOLCC", "ESOC")}
        ok &= v["ESOC"] > max(x for c, x in v.items() if c != "ESOC")
        parts.append(f"{a}: {_order_text(v, 'N')}")
    return ok, "RMS force error " + "; ".join(parts)


def _c1_esoc_steady(cfg):
    t_on = _steps(cfg)[0]
    v = {a: cfg.fe("ESOC")[a].get(_t5_key(t_on)) for a in ("x", "y")}
    ok = all(x is not None for x in v.values())
    return ok, ("ESOC error within 5 % of the step from " + ", ".join(
        f"{a}: {'never' if x is None else num(x) + ' s'}" for a, x in v.items())
        + f" after the step at {t_on:g} s, to the release")


def _steady_ok(cfg, ctrls, axes):
    parts, ok = [], True
    for c in ctrls:
        sd = (cfg.ex.get("steady_deflection") or {}).get(cfg.role(c))
        if not sd:
            return None, f"no steady window for {cfg.role(c)}"
        for a in axes:
            j = "xy".index(a)
            exp, diff = sd["K_d^-1 F_c_mm"][j], sd["difference_mm"][j]
            ok &= abs(diff) <= STEADY_REL_TOL * abs(exp) if exp else abs(diff) <= 1e-3
            parts.append(f"{cfg.role(c)} {a} {num(diff)}")
    return ok, "p - p_d - K_d^-1 F_c [mm]: " + ", ".join(parts)


def _ranks_all(cfg, axes, who: str, largest: bool):
    parts, ok = [], True
    for a in axes:
        sig = sc._signal_name(a, "admittance")
        for s in _TABLE_STATS:
            v = {cfg.role(c): cfg.stat(c, sig, s) for c in ("Proposed", "ESOLCC", "ESOC")}
            name = cfg.role(who)
            others = [x for c, x in v.items() if c != name]
            ok &= v[name] > max(others) if largest else v[name] < min(others)
            parts.append(f"{a} {s}: {_order_text(v)}")
    return ok, f"p - p_ideal [mm], {cfg.window}: " + "; ".join(parts)


def _order_holds(cfg, axis: str, stat: str, order):
    sig = sc._signal_name(axis, "admittance")
    v = {cfg.role(c): cfg.stat(c, sig, stat) for c in order}
    vals = [v[cfg.role(c)] for c in order]
    return all(a < b for a, b in zip(vals, vals[1:])), (
        f"{stat} |p_{axis} - p_ideal|, {cfg.window}: {_order_text(v, 'mm')}")


def _u(cfg, c):
    return (cfg.ex.get("control_signals") or {}).get(cfg.role(c))


def _c1_control_similar(cfg):
    up, uc = _u(cfg, "Proposed"), _u(cfg, "ESOC")
    if not up or not uc:
        return None, "no control-signal statistics in the runs"
    parts, ok = [], True
    for valve in VALVES:
        a, b = up[valve]["rms_diff_vs_ESOLCC_V"], uc[valve]["rms_diff_vs_ESOLCC_V"]
        if a is None or b is None:
            return None, "no common time axis"
        ok &= a < b
        parts.append(f"{valve} {versus(a, b, 'V')}")
    return ok, f"RMS of u - u_ESOLCC, {cfg.proposed} vs ESOC: " + ", ".join(parts)


def _c1_control_transient(cfg):
    up, ul = _u(cfg, "Proposed"), _u(cfg, "ESOLCC")
    if not up or not ul:
        return None, "no control-signal statistics in the runs"
    parts, ok = [], True
    for valve in VALVES:
        for ts in _steps(cfg):
            k = f"peak_abs_V_after_{ts:g}s"
            a, b = up[valve][k], ul[valve][k]
            if a is None or b is None:
                return None, f"no samples after {ts:g} s"
            ok &= a > b
            parts.append(f"{valve} at {ts:g} s {versus(a, b, 'V')}")
    return ok, (f"max |u| in the {CONTROL_TRANSIENT_S:g} s after each step, {cfg.proposed} vs "
                "ESOLCC: " + ", ".join(parts))


def _c1_control_steady(cfg):
    up, ul = _u(cfg, "Proposed"), _u(cfg, "ESOLCC")
    if not up or not ul:
        return None, "no control-signal statistics in the runs"
    parts, ok = [], True
    for valve in VALVES:
        a, b = up[valve]["steady_mean_V"], ul[valve]["steady_mean_V"]
        if a is None or b is None:
            return None, "no steady window (horizon too short)"
        ok &= abs(a - b) <= STEADY_U_TOL_V
        parts.append(f"{valve} {versus(a, b, 'V', 5)}")
    return ok, f"mean u before the release, {cfg.proposed} vs ESOLCC: " + ", ".join(parts)


def _c2_esoc_free(cfg):
    v = {cfg.role(c): cfg.fe(c)["y_free_motion"]["rms_N"] for c in ("Proposed", "ESOLCC", "ESOC")}
    worst_lc = max(x for c, x in v.items() if c != "ESOC")
    return (v["ESOC"] >= FREE_MOTION_RATIO * worst_lc,
            f"RMS force error before contact: {_order_text(v, 'N')}")


def _c2_all_track(cfg):
    parts, ok = [], True
    for c in ("Proposed", "ESOLCC", "ESOC"):
        sd = (cfg.ex.get("steady_deflection") or {}).get(cfg.role(c))
        if not sd:
            return None, f"no steady contact force for {cfg.role(c)}"
        F = abs(sd["F_c_N"][1])
        e = cfg.fe(c)["y_contact"]["rms_N"]
        ok &= F > 0 and e < CONTACT_TRACK_REL * F
        parts.append(f"{cfg.role(c)} {num(e)} of {num(F)} N")
    return ok, "RMS force error in contact, of the steady contact force: " + ", ".join(parts)


def _c2_esmo_best(cfg):
    v = {cfg.role(c): cfg.fe(c)["y_contact"]["rms_N"] for c in ("Proposed", "ESOLCC", "ESOC")}
    return (v[cfg.proposed] < min(x for c, x in v.items() if c != cfg.proposed),
            f"RMS force error in contact: {_order_text(v, 'N')}")


def _c2_proposed_best(cfg):
    parts, ok = [], True
    sig = sc._signal_name("y", "admittance")
    for s in ("max", "std"):
        v = {cfg.role(c): cfg.stat(c, sig, s) for c in ("Proposed", "ESOLCC", "ESOC")}
        ok &= v[cfg.proposed] < min(x for c, x in v.items() if c != cfg.proposed)
        parts.append(f"{s} |p_y - p_ideal|, {cfg.window}: {_order_text(v, 'mm')}")
    return ok, "; ".join(parts)


def claims(cases: Mapping, *, quick: bool = False) -> list[dict]:
    """The rankings and qualitative statements of sec. 4.4.3 (cases 1 and 2, Tables 4-3 and
    4-4, Figs. 4-3..4-8) as checked predicates on ``cases`` (the "cases" part of
    metrics.json, as :func:`report` builds it); entries of :func:`hydrobs.report.claims.claim`.

    Default configuration: the thesis's controllers (the proposed one with eta = 1) and, for case 2,
    the whole-run window. Named variants (:data:`CLAIM_VARIANTS`): "Proposed-eta5" (eta = 5 with the
    observer sub-stepped, in the proposed controller's role) and, for case 2's error tables, "after
    start-up" (eta = 1, the window from :data:`~hydrobs.scenarios.ch4.CASE2_SETTLE` s, after the
    matched observer's start-up transient). Case 1 is the mirrored-force case "case1m" (the tables'
    case 1). Errors are ``p - p_ideal`` (the signal the thesis's tables fit, see the module
    docstring). A claim needing a run that did not complete is None (not checked) in that
    configuration. ``quick``: the runs are the compressed quick ones (noted in the evidence;
    predicates unchanged, so claims needing a steady window are not checked)."""
    from ..claims import claim, explain
    V = tuple(CLAIM_VARIANTS)
    tag = " [quick horizons]" if quick else ""
    out = []
    for cid, case, ctrls, fn, text, source, pred, fig in _claim_specs():
        # the window variant changes only the error statistics (case 2's tables)
        window_variants = cid.split(".")[1] in ("tracking", "table4_4")
        holds, var, ev = _check(cases, case, V, ctrls, fn, window_variants=window_variants)
        out.append(claim(cid, text, source, pred + f" ({case})", holds, variants=var,
                         evidence=ev + tag, figure=fig))
    return explain(out, STUDIES, cases)


def _claim_specs() -> list[tuple]:
    """(id, case, controllers, predicate, statement, source, what is checked, figure) of every
    claim of :func:`claims`; ``predicate(cfg) -> (outcome, evidence)`` on a :class:`_Cfg`."""
    three = ("Proposed", "ESOLCC", "ESOC")
    s1, s2 = "sec. 4.4.3.1", "sec. 4.4.3.2"
    return [
        ("c1.force.loadcell_observers_good", "case1m", ("Proposed", "ESOLCC"), _c1_loadcell_good,
         "Both the ESMO and the ESO with load cells estimate the contact force well",
         f"{s1}, Fig. 4-3",
         f"the Proposed and ESOLCC force errors settle within 5 % of each force step (on and "
         f"off, x and y) within {T5_GOOD_S:g} s", "case1_contact_force_steps.png"),
        ("c1.force.esmo_fastest_at_steps", "case1m", three, _c1_esmo_fastest,
         "The ESMO estimates best at the force steps (5 s, 15 s) thanks to its switching action",
         f"{s1}, Fig. 4-3",
         "after each step on each axis, the Proposed force error enters (and stays in) the 5 % "
         "band sooner than those of ESOLCC and ESOC", "case1_contact_force_steps.png"),
        ("c1.force.esoc_worst", "case1m", three, _c1_esoc_force_worst,
         "The ESO without load cells (ESOC) estimates the contact force worst (cylinder friction)",
         f"{s1}, Fig. 4-3",
         "ESOC's RMS force-estimation error over the window is the largest of the three, on x "
         "and on y", "case1_contact_force.png"),
        ("c1.force.esoc_converges_in_steady_state", "case1m", ("ESOC",), _c1_esoc_steady,
         "In steady state the ESOC estimate converges to the actual force (little friction at "
         "low sliding velocity)", f"{s1}, Fig. 4-3",
         "ESOC's force error settles within 5 % of the step (0.5 N) after the force is applied "
         "and stays there until the release, on x and on y", "case1_contact_force.png"),
        ("c1.admittance.steady_deflection", "case1m", three,
         lambda cfg: _steady_ok(cfg, three, ("x", "y")),
         "Under the contact force the controllers deviate from the reference and follow the "
         "desired admittance behaviour", f"{s1}, Fig. 4-4",
         f"in the last second before the release, p - p_d equals K_d^-1 F_c within "
         f"{100 * STEADY_REL_TOL:g} % on x and y, for every controller", "case1_position.png"),
        ("c1.tracking.proposed_best", "case1m", three,
         lambda cfg: _ranks_all(cfg, ("x", "y"), "Proposed", largest=False),
         "The proposed controller (ESMO) tracks the admittance behaviour best",
         f"{s1}, Fig. 4-4, Table 4-3",
         "Proposed has the smallest max, mean and std of |p - p_ideal| of the three, on x and "
         "y (all six columns of Table 4-3)", "case1_position.png"),
        ("c1.tracking.esoc_worst", "case1m", three,
         lambda cfg: _ranks_all(cfg, ("x", "y"), "ESOC", largest=True),
         "ESOC tracks the admittance behaviour worst (poor force estimate)",
         f"{s1}, Fig. 4-4, Table 4-3",
         "ESOC has the largest max, mean and std of |p - p_ideal| of the three, on x and y "
         "(all six columns of Table 4-3)", "case1_position.png"),
        ("c1.control.loadcell_signals_similar", "case1m", three, _c1_control_similar,
         "The proposed controller and ESOLCC give similar valve signals, with small deviation",
         f"{s1}, Fig. 4-5",
         "on each valve, the RMS of u_Proposed - u_ESOLCC over the window is below that of "
         "u_ESOC - u_ESOLCC", "case1_control.png"),
        ("c1.control.proposed_larger_in_transient", "case1m", ("Proposed", "ESOLCC"),
         _c1_control_transient,
         "The proposed controller's valve signal is larger than ESOLCC's during the transient "
         "(its ESMO sees the force sooner)", f"{s1}, Fig. 4-5",
         f"on each valve, max |u| in the {CONTROL_TRANSIENT_S:g} s after each force step is "
         "larger for Proposed than for ESOLCC", "case1_control.png"),
        ("c1.control.same_in_steady_state", "case1m", ("Proposed", "ESOLCC"),
         _c1_control_steady,
         "In steady state the valve signals of the proposed controller and ESOLCC are the same",
         f"{s1}, Fig. 4-5",
         f"on each valve, the mean u over the last second before the release differs by at "
         f"most {STEADY_U_TOL_V:g} V", "case1_control.png"),
        ("c2.force.esoc_error_in_free_motion", "case2", three, _c2_esoc_free,
         "Before contact only the ESOC force estimate has an error (friction without load "
         "cells)", f"{s2}, Fig. 4-7",
         f"before the reference reaches the wall, ESOC's RMS force error is at least "
         f"{FREE_MOTION_RATIO:g}x that of each load-cell observer", "case2_contact_force.png"),
        ("c2.force.all_track_contact", "case2", three, _c2_all_track,
         "In contact all observers track the contact force", f"{s2}, Fig. 4-7",
         f"each controller's RMS force error during contact is below "
         f"{100 * CONTACT_TRACK_REL:g} % of its steady contact force",
         "case2_contact_force.png"),
        ("c2.force.esmo_best_in_contact", "case2", three, _c2_esmo_best,
         "In contact the ESMO gives the best contact-force estimate", f"{s2}, Fig. 4-7",
         "Proposed's RMS force error during contact is the smallest of the three",
         "case2_contact_force.png"),
        ("c2.tracking.proposed_best", "case2", three, _c2_proposed_best,
         "The proposed controller has the best admittance accuracy, illustrated by Table 4-4",
         f"{s2}, Fig. 4-8, Table 4-4",
         "Proposed has the smallest max and std of |p_y - p_ideal| of the three (the columns "
         "where Table 4-4 puts it first)", "case2_position.png"),
        ("c2.table4_4.max_order", "case2", three,
         lambda cfg: _order_holds(cfg, "y", "max", three),
         "Table 4-4 by the maximum error: Proposed < ESOLCC < ESOC", f"{s2}, Table 4-4",
         "max |p_y - p_ideal|: Proposed < ESOLCC < ESOC", "case2_position.png"),
        ("c2.table4_4.mean_order", "case2", three,
         lambda cfg: _order_holds(cfg, "y", "mean", ("ESOLCC", "Proposed", "ESOC")),
         "Table 4-4 by the mean error: ESOLCC < Proposed < ESOC (as printed)", f"{s2}, Table 4-4",
         "mean |p_y - p_ideal|: ESOLCC < Proposed < ESOC", "case2_position.png"),
        ("c2.table4_4.std_order", "case2", three,
         lambda cfg: _order_holds(cfg, "y", "std", three),
         "Table 4-4 by the std of the error: Proposed < ESOLCC < ESOC", f"{s2}, Table 4-4",
         "std |p_y - p_ideal|: Proposed < ESOLCC < ESOC", "case2_position.png"),
    ]


# ------------------------------------------------------- studies of the claims that fail
def _extra(cases: Mapping, case: str) -> dict:
    body = cases.get(case)
    return (body.get("extra") or {}) if isinstance(body, Mapping) else {}


def _in_variants(cases: Mapping, cid: str) -> list[tuple[str, bool | None, str]]:
    """(variant, outcome, evidence) of claim ``cid``'s predicate in each named variant that
    plays the proposed controller and whose runs ``cases`` hold."""
    spec = {s[0]: s for s in _claim_specs()}[cid]
    _, case, ctrls, fn = spec[:4]
    body = cases.get(case)
    if not isinstance(body, Mapping):
        return []
    out = []
    for v, vs in CLAIM_VARIANTS.items():
        if vs["window"] or vs["proposed"] not in (body.get("controllers") or {}):
            continue
        cfg = _Cfg(body, vs["proposed"], 0)
        why = cfg.missing(ctrls)
        if why is not None:
            out.append((v, None, f"not checked ({why})"))
            continue
        try:
            res, text = fn(cfg)
        except (KeyError, TypeError, IndexError) as exc:
            res, text = None, f"numbers missing ({exc!r})"
        out.append((v, None if res is None else bool(res), text))
    return out


def _sliding_study(cid: str, first: str):
    """The study of a case-1 claim that the thesis's Proposed cannot check because it
    diverged: the ESMO's sliding condition at the force step (:func:`sliding_condition`,
    :func:`sliding_report`; in full for the claim ``first``, by reference to it for the
    others) and the claim's own numbers in the variants that satisfy it."""
    def fn(cases: Mapping) -> dict | None:
        from ..claims import study
        ex = _extra(cases, "case1m")
        if (ex.get("status") or {}).get("Proposed", "completed") == "completed":
            return None                 # the cause (the lost sliding mode) is absent
        cond, sl = ex.get("sliding_condition") or {}, ex.get("sliding") or {}
        per = cond.get("controllers") or {}
        if "Proposed" not in per or "x4_jump_rad_per_s2" not in cond:
            return None
        jump, p = cond["x4_jump_rad_per_s2"], per["Proposed"]
        at = (ex.get("diverged_at_s") or {}).get("Proposed")
        t_on = (ex.get("setup") or {}).get("t_on")
        after = ((sl.get("Proposed") or {}).get("max_x2_tilde_after_steps_rad_per_s") or {})
        x2 = after.get(f"{t_on:g}") if t_on is not None else None
        var = _in_variants(cases, cid)
        held = [v for v, ok, _ in var if ok]
        holds_in = f"holds in {' and '.join(held)}" if held else "holds in none of them"
        own = [f"the claim in {v} ({'holds' if ok else 'does not hold'}): {text}"
               for v, ok, text in var]
        if cid != first:
            return study(f"The thesis's Proposed (eta = {num(p['eta'])}) diverges at "
                         f"{num(at)} s, so the claim cannot be checked in the default: its "
                         f"ESMO loses the sliding mode at the force step, as the study of "
                         f"`{first}` shows; in the variants whose switching exceeds the jump "
                         f"of x4 the claim {holds_in}", "; ".join(own),
                         "case1_contact_force_steps.png")
        cause = (f"The thesis's Proposed (eta = {num(p['eta'])}) diverges at {num(at)} s, so "
                 "the claim cannot be checked in the default: at the force step at "
                 f"{num(t_on)} s its ESMO loses the sliding mode. The switching absorbs a jump "
                 f"of the lumped disturbance x4 of at most 2 omega_e1 eta = "
                 f"{num(p['capacity_rad_per_s2'])} rad/s^2, and the step makes x4 = "
                 f"M^-1 J^T F_c jump by {num(jump)} rad/s^2; the variants whose switching "
                 "exceeds the jump keep the sliding mode, and the claim " + holds_in
                 + ". The divergence does not depend on the controller rate (1-10 kHz: module "
                 "docstring of hydrobs.scenarios.ch4, \"Discretization\")")
        parts = [f"Proposed max |x2_tilde| {num(x2)} rad/s after the step against eta = "
                 f"{num(p['eta'])} (eq. 2.14 needs it below eta)"]
        for v, ent in per.items():
            if v == "Proposed":
                continue
            kept = (sl.get(v) or {}).get("kept")
            parts.append(f"{v}: 2 omega_e1 eta = {num(ent['capacity_rad_per_s2'])} rad/s^2, "
                         f"max |x2_tilde| {num((sl.get(v) or {}).get('max_x2_tilde_rad_per_s'))}"
                         f" vs eta {num(ent['eta'])} rad/s (sliding mode "
                         f"{'kept' if kept else 'lost'})")
        return study(cause, "; ".join(parts + own), "case1_contact_force_steps.png")
    return fn


def _split(cases: Mapping, c: str) -> dict:
    return (_extra(cases, "case1m").get("step_split") or {}).get(c) or {}


def _study_esoc_force_worst(cases: Mapping) -> dict | None:
    """c1.force.esoc_worst: the force error's RMS split into the steps' transients and the
    rest (:func:`step_split_report`), ESOC against ESOLCC on each axis where ESOC's is not
    the larger."""
    from ..claims import study
    fe = _extra(cases, "case1m").get("force_estimation") or {}
    so, sl = _split(cases, "ESOC"), _split(cases, "ESOLCC")
    if not so or not sl or "ESOC" not in fe or "ESOLCC" not in fe:
        return None
    axes = [a for a in ("x", "y") if a in so and fe["ESOC"][a]["rms_N"] <= fe["ESOLCC"][a]["rms_N"]]
    if not axes:
        return None
    T = so["transient_s"]
    causes, ev = [], []
    for a in axes:
        o, l_ = so[a], sl[a]
        tr = (o["force_rms_N"]["transient"], l_["force_rms_N"]["transient"])
        re = (o["force_rms_N"]["rest"], l_["force_rms_N"]["rest"])
        sh = o["force_sumsq_share_transient"]
        ev.append(f"{a}: RMS ESOC vs ESOLCC over the window "
                  f"{versus(fe['ESOC'][a]['rms_N'], fe['ESOLCC'][a]['rms_N'], 'N')}, in the "
                  f"{num(T)} s after the steps {versus(*tr, 'N')}, in the rest "
                  f"{versus(*re, 'N')}; the transients hold {num(100 * sh)} % of ESOC's sum of "
                  "squares")
        if tr[0] <= tr[1] and re[0] > re[1] and sh >= 0.9:
            causes.append(f"on {a} the RMS over the window is set by the force-step "
                          f"transients ({num(100 * sh)} % of ESOC's sum of squares in the "
                          f"{num(T)} s after the steps), where the two ESOs (the same observer, "
                          "the same bandwidth) lag the step alike and ESOC's error is not "
                          f"larger ({versus(*tr, 'N')}); ESOC's friction error shows only in "
                          f"the rest of the window ({num(re[0] / re[1], 2)}x ESOLCC's, "
                          f"{versus(*re, 'N')}), too small to move the RMS")
        else:
            causes.append(f"on {a} the split into transients and rest does not explain it "
                          "(checked: the transient and the rest RMS, see the evidence)")
    return study("ESOC's RMS force error is not the largest: " + "; ".join(causes),
                 "; ".join(ev), "case1_contact_force_steps.png")


def _study_esoc_tracking_worst(cases: Mapping) -> dict | None:
    """c1.tracking.esoc_worst: the admittance error split into the steps' transients and the
    rest, ESOC against ESOLCC, for each column of Table 4-3 where ESOC is not the largest."""
    from ..claims import study
    body = cases.get("case1m")
    so, sl = _split(cases, "ESOC"), _split(cases, "ESOLCC")
    if not isinstance(body, Mapping) or not so or not sl:
        return None
    cfg = _Cfg(body, "Proposed", 0)
    if cfg.window is None or "ESOC" not in cfg.ctrl or "ESOLCC" not in cfg.ctrl:
        return None
    failing = [(a, s) for a in ("x", "y") for s in _TABLE_STATS
               if cfg.stat("ESOC", sc._signal_name(a, "admittance"), s)
               <= cfg.stat("ESOLCC", sc._signal_name(a, "admittance"), s)]
    if not failing:
        return None
    T = so["transient_s"]
    causes, ev = [], []
    for a in sorted({a for a, _ in failing}):
        o, l_ = so[a], sl[a]
        stats = [s for aa, s in failing if aa == a]
        win = {s: versus(cfg.stat("ESOC", sc._signal_name(a, "admittance"), s),
                         cfg.stat("ESOLCC", sc._signal_name(a, "admittance"), s), "mm")
               for s in _TABLE_STATS}
        mx = (o["admittance_max_mm"]["transient"], l_["admittance_max_mm"]["transient"])
        rms_t = (o["admittance_rms_mm"]["transient"], l_["admittance_rms_mm"]["transient"])
        sh = (o["admittance_sumsq_share_transient"], l_["admittance_sumsq_share_transient"])
        mean_r = (o["admittance_mean_part_mm"]["rest"], l_["admittance_mean_part_mm"]["rest"])
        ev.append(f"{a}, ESOC vs ESOLCC: " + ", ".join(f"{s} {win[s]}" for s in _TABLE_STATS)
                  + f"; in the {num(T)} s after the steps max {versus(*mx, 'mm')}, RMS "
                  f"{versus(*rms_t, 'mm')}, share of the sum of squares {num(100 * sh[0])} vs "
                  f"{num(100 * sh[1])} %; part of the window's mean from the rest "
                  f"{versus(*mean_r, 'mm')}")
        in_tr = mx[0] >= o["admittance_max_mm"]["rest"] and mx[1] >= l_["admittance_max_mm"]["rest"]
        if in_tr and min(sh) >= 0.8 and mx[0] <= mx[1] and mean_r[0] > mean_r[1]:
            causes.append(
                f"on {a} the {' and '.join(stats)} of |p - p_ideal| are set by the force-step "
                f"transients (both maxima sit in the {num(T)} s after a step; "
                f"{num(100 * sh[0])} % / {num(100 * sh[1])} % of the sums of squares), where "
                "the two ESOs lag the force alike and ESOC's error is not larger; ESOC's "
                "friction error shows in the rest of the window (its part of the mean there is "
                f"{num(mean_r[0] / mean_r[1], 2)}x ESOLCC's), which makes its mean the largest "
                f"but not its {' and '.join(stats)}")
        else:
            causes.append(f"on {a} the split into transients and rest does not explain the "
                          f"{' and '.join(stats)} (checked, see the evidence)")
    return study("ESOC is not the worst in every column of Table 4-3: " + "; ".join(causes),
                 "; ".join(ev), "case1_position.png")


def _study_valve_transient(cases: Mapping) -> dict | None:
    """c1.control.proposed_larger_in_transient: per proposed role that completed, the time
    its estimate takes to move by half the step, the inner-loop error max |p - p_c| and the
    valve peak after each step, against ESOLCC."""
    from ..claims import study
    ex = _extra(cases, "case1m")
    u = ex.get("control_signals") or {}
    roles = [v["proposed"] for v in CLAIM_VARIANTS.values() if not v["window"]]
    roles = [r for r in ["Proposed", *roles] if r in u and _split(cases, r)]
    if "ESOLCC" not in u or not _split(cases, "ESOLCC") or not roles:
        return None
    ref = _split(cases, "ESOLCC")["after_steps"]
    ev, consistent = [], True
    for r in roles:
        own = _split(cases, r)["after_steps"]
        for ts, ent in own.items():
            th = [(ent["t_half_s"][a], ref[ts]["t_half_s"][a]) for a in ("x", "y")]
            zi = [(ent["max_inner_mm"][a], ref[ts]["max_inner_mm"][a]) for a in ("x", "y")]
            k = f"peak_abs_V_after_{ts}s"
            up = [(u[r][v][k], u["ESOLCC"][v][k]) for v in VALVES]
            if any(x is None or y is None for x, y in th + zi + up):
                consistent = False
                continue
            consistent &= all(x < y for x, y in th) and all(x < y for x, y in zi) and all(
                x < y for x, y in up)
            ev.append(f"{r} vs ESOLCC after {ts} s: estimate at half the step after "
                      + " / ".join(versus(*x, 's') for x in th) + " (x / y), max |p - p_c| "
                      + " / ".join(versus(*x, 'mm') for x in zi) + ", max |u| "
                      + " / ".join(versus(*x, 'V') for x in up) + " (hip / knee)")
    if not ev:
        return None
    if consistent:
        cause = ("The ESMO does see the force sooner, but that makes its valve signal smaller, "
                 "not larger: its sooner estimate moves the admittance reference p_c with the "
                 "foot sooner, so the inner-loop position error |p - p_c| that drives the "
                 "backstepping loops (z1, z2, z3 of eq. 4.15) down to u stays smaller; in "
                 f"every variant that completes ({', '.join(roles)}) the estimate is sooner, "
                 "|p - p_c| smaller and max |u| smaller than ESOLCC's after both steps on both "
                 "valves (the thesis's Proposed diverges, see the sliding condition)")
    else:
        cause = ("Not established: a sooner estimate, a smaller inner-loop error and a smaller "
                 "valve peak do not go together after every step (checked, see the evidence)")
    return study(cause, "; ".join(ev), "case1_control.png")


def _study_contact_tracking(cases: Mapping) -> dict | None:
    """c2.force.all_track_contact: each controller's contact-phase error against the
    cylinder friction mapped to the foot and its own first contact
    (:func:`contact_friction_report`)."""
    from ..claims import study
    ex = _extra(cases, "case2")
    cf, fe, sd = (ex.get("contact_friction") or {}, ex.get("force_estimation") or {},
                  ex.get("steady_deflection") or {})
    bad = []
    for c in ("Proposed", "ESOLCC", "ESOC"):
        if not (cf.get(c) and fe.get(c) and sd.get(c)):
            return None
        if fe[c]["y_contact"]["rms_N"] >= CONTACT_TRACK_REL * abs(sd[c]["F_c_N"][1]):
            bad.append(c)
    if not bad:
        return None
    causes, ev = [], []
    for c in bad:
        r, F = cf[c], abs(sd[c]["F_c_N"][1])
        e, rest = r["force_rms_contact_phase_N"], r["error_minus_friction_rms_N"]
        t1, t0 = r["first_contact_s"], r["reference_reaches_wall_s"]
        after = r["force_rms_after_first_contact_N"]
        share = 100 * after / F if after is not None and F else None
        ev.append(f"{c}: RMS error in the contact phase (from {num(t0)} s) {num(e)} N of "
                  f"{num(F)} N; the friction at the foot, RMS of (J^-T J_a^T F_a)_y, "
                  f"{num(r['friction_at_foot_rms_N'])} N; the error with it added back "
                  f"{num(rest)} N; first contact at {num(t1)} s; mean estimate before it "
                  f"{num(r['mean_estimate_before_touch_N'])} N; RMS error from the first "
                  f"contact on {num(after)} N ({num(share)} % of the steady force)")
        if rest < 0.1 * e and t1 is not None and t1 > t0:
            causes.append(
                f"{c}'s error in the contact phase is the cylinder friction mapped to the foot "
                f"(F_c_hat - F_c + J^-T J_a^T F_a leaves {num(rest)} of {num(e)} N RMS): "
                "without load cells the friction of the downward motion reads as an upward "
                f"contact force ({num(r['mean_estimate_before_touch_N'])} N on average before "
                "touching), the admittance lifts the commanded position by it, and the foot "
                f"touches the wall at {num(t1)} s, {num(t1 - t0)} s after the reference does "
                f"(where the claim's contact phase starts). From its own first contact on its "
                f"RMS error is {num(after)} N, "
                + ("within" if after is not None and after < CONTACT_TRACK_REL * F else "above")
                + f" the {num(100 * CONTACT_TRACK_REL)} % of its steady force the claim allows")
        else:
            causes.append(f"{c}: the friction mapped to the foot and the contact timing do not "
                          "explain its error (checked, see the evidence)")
    return study("; ".join(causes), "; ".join(ev), "case2_contact_force.png")


def _study_case2_max(cases: Mapping) -> dict | None:
    """c2.tracking.proposed_best and c2.table4_4.max_order: where the whole-run maximum of
    |p_y - p_ideal| sits (:func:`peak_time_report`) and the maxima from
    :data:`~hydrobs.scenarios.ch4.CASE2_SETTLE` s on."""
    from ..claims import study
    body = cases.get("case2")
    if not isinstance(body, Mapping):
        return None
    c0, c1 = _Cfg(body, "Proposed", 0), _Cfg(body, "Proposed", 1)
    pt = (body.get("extra") or {}).get("peak_time_s") or {}
    if (c0.missing(("Proposed", "ESOLCC")) or c1.window is None or c1.window == c0.window
            or not pt.get("Proposed") or not pt.get("ESOLCC")):
        return None
    sig = sc._signal_name("y", "admittance")
    m0 = {c: c0.stat(c, sig, "max") for c in ("Proposed", "ESOLCC")}
    m1 = {c: c1.stat(c, sig, "max") for c in ("Proposed", "ESOLCC")}
    if m0["Proposed"] < m0["ESOLCC"]:
        return None                  # the max order holds: not this cause
    tp = {c: pt[c]["y"] for c in m0}
    ev = (f"max |p_y - p_ideal| over {c0.window}: Proposed {versus(m0['Proposed'], m0['ESOLCC'])}"
          f" mm ESOLCC, at t = {num(tp['Proposed'])} / {num(tp['ESOLCC'])} s; over "
          f"{c1.window}: {versus(m1['Proposed'], m1['ESOLCC'], 'mm')}")
    if all(t < sc.CASE2_SETTLE for t in tp.values()) and m1["Proposed"] < m1["ESOLCC"]:
        cause = (f"The whole-run maximum of both load-cell controllers sits in the start-up "
                 f"transient (at {num(tp['Proposed'])} and {num(tp['ESOLCC'])} s, before "
                 f"{sc.CASE2_SETTLE:g} s: the matched observer, the same in both, starts with "
                 "x5_hat = 0 while the leakage acts from t = 0), where the two differ by "
                 f"{num(100 * (m0['Proposed'] / m0['ESOLCC'] - 1), 2)} % "
                 f"({versus(m0['Proposed'], m0['ESOLCC'], 'mm')}); after it Proposed's maximum "
                 f"is the smaller ({versus(m1['Proposed'], m1['ESOLCC'], 'mm')})")
    else:
        cause = ("Not established: the whole-run maximum is not (only) the start-up transient "
                 "(checked: where the maxima sit and the maxima after it, see the evidence)")
    return study(cause, ev, "case2_position.png")


def _study_mean_order(cases: Mapping, table: Mapping | None = None) -> dict | None:
    """c2.table4_4.mean_order: the printed Table 4-4 (``table``, default
    :data:`~hydrobs.scenarios.ch4.THESIS_TABLE_4_4`) against the thesis's text and its own
    other columns, and our means."""
    from ..claims import study
    table = sc.THESIS_TABLE_4_4 if table is None else table
    P, L = table["Proposed"]["y"], table["ESOLCC"]["y"]
    rms = {c: math.hypot(v["y"][1], v["y"][2]) for c, v in table.items()}
    others_first = P[0] < L[0] and P[2] < L[2] and rms["Proposed"] < rms["ESOLCC"]
    if not (L[1] < P[1] and others_first):
        return None                  # the printed table does not contradict itself this way
    # each printed row by itself is possible: std^2 <= mean (max - mean) for |e| in [0, max]
    possible = all(v["y"][2] ** 2 <= v["y"][1] * (v["y"][0] - v["y"][1]) for v in table.values())
    body = cases.get("case2")
    ours, our_l = [], "–"
    if isinstance(body, Mapping):
        sig = sc._signal_name("y", "admittance")
        for name, prop, w in (("default", "Proposed", 0),
                              *((v, s["proposed"], s["window"]) for v, s in
                                CLAIM_VARIANTS.items())):
            cfg = _Cfg(body, prop, w)
            if cfg.missing(("Proposed", "ESOLCC")) is None:
                if name == "default":
                    our_l = f"{versus(cfg.stat('ESOLCC', sig, 'mean'), L[1], 'mm')} printed"
                pair = (cfg.stat("Proposed", sig, "mean"), cfg.stat("ESOLCC", sig, "mean"))
                ours.append(f"{name} ({cfg.window}): {prop} {versus(*pair)} mm ESOLCC")
    cause = ("The printed mean column contradicts the thesis's own text and its other columns: "
             "the text (sec. 4.4.3.2) says the proposed controller has the best admittance "
             "accuracy, \"also illustrated by performance indices in Table 4-4\"; the printed "
             "max "
             f"({versus(P[0], L[0])} mm) and std ({versus(P[2], L[2])} mm) put Proposed first, "
             "and so does the RMS they imply, sqrt(mean^2 + std^2) = "
             f"{versus(rms['Proposed'], rms['ESOLCC'], 'mm')}; only the printed mean "
             f"({versus(P[1], L[1])} mm) puts ESOLCC first. Our runs follow the text: our "
             f"ESOLCC mean is near the printed one ({our_l}), our Proposed mean is below "
             "ESOLCC's in every configuration. Which printed number is off cannot be told from "
             "the table: "
             + ("each printed row is possible by itself (std^2 <= mean (max - mean) holds)"
                if possible else "a printed row is impossible by itself (std^2 > mean (max - "
                "mean))"))
    ev = (f"printed Proposed / ESOLCC max {versus(P[0], L[0])}, mean {versus(P[1], L[1])}, std "
          f"{versus(P[2], L[2])}, implied RMS {versus(rms['Proposed'], rms['ESOLCC'])} mm; ours, "
          "mean |p_y - p_ideal|: " + "; ".join(ours))
    return study(cause, ev, "case2_position.png")


#: claim id -> its study (:func:`hydrobs.report.claims.explain`): for every claim that does not
#: hold in the default configuration of the full run
#: the case-1 claims the thesis's Proposed cannot check because it diverges (the first, in
#: the claims table's order, carries the sliding-condition study in full)
SLIDING_CLAIMS = ("c1.force.loadcell_observers_good", "c1.force.esmo_fastest_at_steps",
                  "c1.admittance.steady_deflection", "c1.tracking.proposed_best",
                  "c1.control.loadcell_signals_similar", "c1.control.same_in_steady_state")
STUDIES = {
    **{cid: _sliding_study(cid, SLIDING_CLAIMS[0]) for cid in SLIDING_CLAIMS},
    "c1.force.esoc_worst": _study_esoc_force_worst,
    "c1.tracking.esoc_worst": _study_esoc_tracking_worst,
    "c1.control.proposed_larger_in_transient": _study_valve_transient,
    "c2.force.all_track_contact": _study_contact_tracking,
    "c2.tracking.proposed_best": _study_case2_max,
    "c2.table4_4.max_order": _study_case2_max,
    "c2.table4_4.mean_order": _study_mean_order,
}


#: label -> meaning: the "Key" under every table of tables.md (cases, controllers, variant)
KEYS = {
    "case1m": "the tables' case 1 (Table 4-3) with the contact force mirrored, F_c = [-10, +10] "
              "N from 5 s to 15 s (the printed force is infeasible on this leg)",
    "case1": "case 1 as printed, F_c = [10, -10] N: infeasible on this leg (beyond its reach); "
             "run 8 s, reported under extra only",
    "case2": "case 2 (Table 4-4): the foot pushed into a 10 000 N/m spring wall (floor) below "
             "it, omega_e1 = 1500 rad/s",
    "Proposed": "the thesis's proposed controller: admittance control with the ESMO (eq. 4.9) "
                "force observer and load cells, eta = 1",
    "ESOLCC": "the thesis's ESOLCC: the same admittance control with an ESO force observer and "
              "load cells",
    "ESOC": "the thesis's ESOC (Table 4-3's 'ESO' row): an ESO on the chamber pressures, no "
            "load cells",
    "Proposed-eta5": "named variant, not a thesis controller: the proposed controller with "
                     "eta = 5 instead of 1, observer sub-stepped 10x (with eta = 1 the ESMO "
                     "loses sliding on the 10 N step)",
    sc.IMPROVED: "named improvement, not a thesis controller: the proposed controller with "
                 "its observer gains from two stated rules (each observer 2x faster than the "
                 "loop it feeds; eta = 2x what the sliding condition needs for the force "
                 "steps): case 1 omega_e1 = 34.1, omega_e2 = 400, eta = 3.23; case 2 "
                 "omega_e2 = 400 (hydrobs.scenarios.ch4.improved_observer)",
    "Thesis claims": "the rankings and statements of sec. 4.4.3 checked on our runs "
                     "(hydrobs.report.chapters.ch4.claims; errors p - p_ideal, case 1 = case1m); "
                     "default = the thesis's controllers, eta = 1",
    "after start-up": "claims variant for case 2's error tables: the proposed controller "
                      "(eta = 1) with the statistics from 0.5 s on (after the matched "
                      "observer's start-up transient)",
}


def quick_contains() -> str:
    """What the quick horizons still contain (tables.md banner)."""
    c1, c2 = sc.build_case("case1m", quick=True), sc.build_case("case2", quick=True)
    return (f"case1m: the force step on at {c1.meta['t_on']:g} s and off at "
            f"{c1.meta['t_off']:g} s (horizon {c1.t_end:g} s instead of {sc.CASE1_T_END:g} s); "
            f"case2: the reference moving down from {c2.meta['reference_times'][1]:g} s, "
            f"reaching the wall at {c2.meta['reference_reaches_wall_at']:.2g} s, then steady "
            f"contact until {c2.t_end:g} s (instead of {sc.CASE2_T_END:g} s)")


def report(out_dir, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and figures from the jobs' runs (see
    :func:`~hydrobs.scenarios.ch4.jobs`)."""
    from .. import convergence
    from ..claims import claims_markdown
    from ...sim.metrics import health_entry
    from ..tables import (keys_markdown, load_metrics_json, write_metrics_csv,
                          write_metrics_json, write_tables_md)
    out_dir = Path(out_dir)
    cases_doc: dict = {}
    notes: dict = {}
    all_runs: dict = {}
    for cname in sc._case_names(quick):
        case = sc.build_case(cname, quick=quick)
        runs = {ctrl: results[f"{cname}-{slug(ctrl)}"] for ctrl in sc._controller_names(cname)}
        all_runs[cname] = (case, runs)
        status = {c: r.status for c, r in runs.items()}
        ok = {c: r for c, r in runs.items() if r.status == "completed"}
        metrics = {c: sc.case_metrics(case, r) for c, r in ok.items()}
        body = {
            "controllers": metrics,
            "thesis": {} if quick else sc.thesis_block(case),
            "health": {c: health_entry(r) for c, r in runs.items()},
            "extra": {
                "status": status,
                "diverged_at_s": {c: float(r.t[-1]) for c, r in runs.items()
                                  if r.status != "completed"},
                "force_estimation": {c: force_estimation_report(case, r) for c, r in ok.items()},
                "steady_deflection": {c: steady_deflection_check(case, r) for c, r in ok.items()},
                "control_signals": control_signal_report(case, runs),
                "rankings": _rankings(case, metrics),
                "saturated_entries": {c: r.counters.get("saturated_entries")
                                      for c, r in runs.items()},
                "setup": case.meta,
                "horizon_s": case.t_end, "window_s": list(case.window),
            },
        }
        if cname != "case1":
            body["extra"]["improved_observer"] = sc.improved_observer(case)
            etas = {c: controller_eta(case, c) for c in runs}
            body["extra"]["sliding"] = {c: sliding_report(case, r, etas[c])
                                        for c, r in runs.items() if etas[c] is not None}
            body["extra"]["sliding_condition"] = sliding_condition(case, runs)
            body["extra"]["peak_time_s"] = {c: peak_time_report(case, r) for c, r in ok.items()}
        if case.foot_force is not None and cname != "case1":
            body["extra"]["step_split"] = {c: step_split_report(case, r) for c, r in ok.items()}
        if cname == "case2":
            body["extra"]["discrete_stability"] = discrete_stability_report()
            body["extra"]["contact_friction"] = {c: contact_friction_report(case, r)
                                                 for c, r in ok.items()}
        if cname == "case1":
            # the literal case goes to "extra" only (it is infeasible on this leg)
            body = {"controllers": {}, "health": body["health"],
                    "extra": dict(body["extra"], metrics=metrics,
                                  infeasible=_case1_reach_note())}
        cases_doc[cname] = body
        notes[cname] = _notes(cname, case, body)
    _figures(out_dir / "figures", all_runs)
    claim_list = claims(cases_doc, quick=quick)
    write_metrics_json(out_dir / "metrics.json", "ch4", cases_doc, quick=quick,
                       claims=claim_list)
    write_metrics_csv(out_dir / "metrics.csv", "ch4", cases_doc)
    write_tables_md(out_dir / "tables.md", "ch4",
                    {k: {kk: v[kk] for kk in ("controllers", "thesis", "health") if kk in v}
                     for k, v in cases_doc.items() if v.get("controllers") or v.get("health")},
                    title="Chapter 4: force-sensorless admittance control of the HyQ leg"
                    + (" (quick mode)" if quick else ""),
                    notes=notes,
                    preamble=convergence.statement("ch4", quick=quick) + "\n"
                    + claims_markdown(claim_list) + "\n"
                    + ("" if quick else improvement_markdown(improvement_rows(cases_doc))
                       + "\n")
                    + keys_markdown(["Thesis claims", *CLAIM_VARIANTS], KEYS), quick=quick,
                    quick_contains=quick_contains(), keys=KEYS)
    return load_metrics_json(out_dir / "metrics.json")


def controller_eta(case: sc.Ch4Case, cname: str) -> float | None:
    """The switching gain eta of ``cname`` on ``case`` (None: not an ESMO)."""
    p = sc.controller_params(case, cname)
    return p.eta if p.observer == "esmo" else None


def sliding_condition(case: sc.Ch4Case, controllers) -> dict:
    """The ESMO's sliding condition at the force steps as a model quantity: the largest jump of
    x4 = M^-1 J^T F_c at the steps (:func:`~hydrobs.scenarios.ch4.acceleration_jumps`, 0 for a
    case without steps) against what each ESMO's switching absorbs in the x2 channel,
    2 omega_e1 eta (eq. 4.8, |v| <= eta) [rad/s^2]; ``satisfied``: the capacity exceeds the
    jump. ``controllers``: names (or a dict keyed by them); the non-ESMO ones are left out."""
    jumps = sc.acceleration_jumps(case)
    jump = float(jumps.max()) if jumps.size else 0.0
    per = {}
    for c in controllers:
        p = sc.controller_params(case, c)
        if p.observer != "esmo":
            continue
        cap = 2.0 * float(p.omega_e1) * float(p.eta)
        per[c] = {"omega_e1": float(p.omega_e1), "eta": float(p.eta),
                  "capacity_rad_per_s2": cap, "satisfied": bool(cap > jump)}
    return {"x4_jump_rad_per_s2": jump, "controllers": per}


def sliding_report(case: sc.Ch4Case, res, eta: float) -> dict:
    """Whether the ESMO kept its sliding mode: the sliding condition of eq. 2.14 needs the
    velocity-estimation error |x2_tilde| = |v_hat - v| below eta; its largest value over the
    recorded run and in the 0.5 s after each force step [rad/s], against eta."""
    v_err = np.abs(np.asarray(res.logs["v_hat"]) - np.asarray(res.x)[:, 2:4]).max(axis=1)
    t = res.t
    after = {}
    for t_s in sorted({s[0] for s in case.steps}):
        m = (t >= t_s) & (t < t_s + 0.5)
        if m.any():
            after[f"{t_s:g}"] = float(v_err[m].max())
    peak = float(v_err.max()) if v_err.size else None
    return {"eta_rad_per_s": eta, "max_x2_tilde_rad_per_s": peak,
            "max_x2_tilde_after_steps_rad_per_s": after, "status": res.status,
            "kept": bool(res.status == "completed" and peak is not None and peak < eta)}


def improvement_rows(cases: Mapping) -> list[dict]:
    """The named improvement (:data:`~hydrobs.scenarios.ch4.IMPROVED`) against the thesis's
    proposed controller in Tables 4-3 (case1m) and 4-4 (case2): per case and axis, our max,
    mean and std of |p - p_ideal| over the table window beside the thesis's, and ``beats``:
    every one of the three below the thesis's, with the run completed and its sliding mode
    kept (:func:`sliding_report`). None where the run or numbers are missing. Pure: reads
    ``cases`` (the ``"cases"`` block :func:`report` builds)."""
    out = []
    for cname, table in (("case1m", sc.THESIS_TABLE_4_3), ("case2", sc.THESIS_TABLE_4_4)):
        body = cases.get(cname) or {}
        ex = body.get("extra") or {}
        win = ex.get("window_s")
        ours = ((body.get("controllers") or {}).get(sc.IMPROVED) or {})
        slide = (ex.get("sliding") or {}).get(sc.IMPROVED) or {}
        for axis, thesis in table["Proposed"].items():
            leaf = (ours.get(f"p_{axis} - p_ideal") or {}).get(
                sc._win_name(win) if win else None)
            vals = None if leaf is None else tuple(leaf[k] for k in ("max", "mean", "std"))
            beats = None
            if vals is not None and slide:
                beats = bool(slide.get("kept")) and all(a < b for a, b in zip(vals, thesis))
            out.append({"case": cname, "axis": axis, "ours": vals, "thesis": tuple(thesis),
                        "sliding_kept": slide.get("kept"), "beats": beats})
    return out


def improvement_markdown(rows: list[dict]) -> str:
    """The table of :func:`improvement_rows` with its rule."""
    from ..claims import yes_no
    from ..tables import markdown_table
    f = lambda v: "-" if v is None else " / ".join(f"{x:.4g}" for x in v)  # noqa: E731
    body = [(r["case"], r["axis"], f(r["ours"]), f(r["thesis"]), yes_no(r["sliding_kept"]),
             yes_no(r["beats"])) for r in rows]
    return "\n".join([
        "## Named improvement", "",
        f"`{sc.IMPROVED}` (beyond the thesis, same cases, forces, leakage, friction and ideal "
        "sensors): the proposed controller with its observer gains from two stated rules "
        "(`hydrobs.scenarios.ch4.improved_observer`). Its |p - p_ideal| [mm] over the table "
        "window against the thesis's proposed controller (Tables 4-3 and 4-4), and whether "
        "the ESMO kept its sliding mode (|x2_tilde| < eta at every sample):", "",
        markdown_table(("case", "axis", "max / mean / std (ours)",
                        "max / mean / std (thesis)", "sliding mode kept",
                        "below the thesis in all three"), body), ""])


def _case1_reach_note() -> dict:
    K = np.array([100.0, 100.0])
    p_c = np.array(sc.P_D) + np.array(sc.CASE1_FORCE) / K
    return {"p_c_steady_m": p_c.tolist(), "norm_p_c_m": float(np.linalg.norm(p_c)),
            "reach_m": 0.70, "reach_at_knee_limit_m": float(2 * 0.35 * math.cos(math.radians(10)))}


def _notes(cname: str, case: sc.Ch4Case, body: dict) -> str:
    ex = body["extra"]
    lines = []
    if cname == "case1":
        inf = ex["infeasible"]
        lines.append(f"Case 1 as printed (F_c = [10, -10] N) commands p_c = {inf['p_c_steady_m']}"
                     f" m, |p_c| = {inf['norm_p_c_m']:.4f} m > reach 0.70 m: infeasible; run for "
                     f"{case.t_end:g} s only, statuses {ex['status']}.")
        return "\n".join(lines)
    lines.append(f"Statuses: {ex['status']}" + (f"; diverged at {ex['diverged_at_s']} s"
                                                if ex["diverged_at_s"] else ""))
    lines.append("")
    if case.meta.get("quick"):
        lines.append("Quick mode: horizons compressed, the thesis's values are not shown.")
    lines.append("Ranking by the maximum error (smallest first; the thesis: proposed smallest, "
                 "ESOC largest):")
    lines.append("")
    for key, rk in ex["rankings"].items():
        lines.append(f"- {key}: " + "; ".join(
            f"{a}: {' < '.join(v['order_by_max'])} "
            f"({'holds' if v['thesis_ranking_holds'] else 'does not hold'})"
            for a, v in rk.items()))
    lines.append("")
    lines.append("Contact-force estimation error (RMS / peak [N], time to 5 % after each step [s]):")
    lines.append("")
    for c, rep in ex["force_estimation"].items():
        parts = []
        for a, v in rep.items():
            if not isinstance(v, dict):
                continue
            s = f"{a}: {v['rms_N']:.3g} / {v['peak_N']:.3g}"
            t5 = [f"{k[9:]}: {'never' if vv is None else f'{vv:.3g}'}" for k, vv in v.items()
                  if k.startswith("t5_after_")]
            if t5:
                s += " (" + ", ".join(t5) + ")"
            parts.append(s)
        lines.append(f"- {c}: " + "; ".join(parts))
    sd = {c: v for c, v in ex["steady_deflection"].items() if v}
    if sd:
        lines.append("")
        lines.append("Steady contact, deflection p - p_d against K_d^-1 F_c [mm]:")
        lines.append("")
        for c, v in sd.items():
            lines.append(f"- {c}: {np.round(v['deflection_mm'], 3).tolist()} vs "
                         f"{np.round(v['K_d^-1 F_c_mm'], 3).tolist()} (difference "
                         f"{np.round(v['difference_mm'], 3).tolist()})")
    return "\n".join(lines)


#: {PNG file name: title} of the chapter's figures, with the thesis's numbers (Figs. 4-3..4-8;
#: "4-S<n>": ours, the thesis has no such figure)
FIGURE_TITLES = {
    "case1_contact_force.png": "Fig. 4-3: contact force estimation, case 1 (mirrored force)",
    "case1_contact_force_steps.png": "Fig. 4-3 (zoom): contact force estimate at the force "
                                     "steps, case 1 (mirrored force)",
    "case1_position.png": "Fig. 4-4: position of the end-effector and its errors, case 1 "
                          "(mirrored force)",
    "case1_control.png": "Fig. 4-5: control signals of the servo valves, case 1 (mirrored force)",
    "case2_reference.png": "Fig. 4-6: reference trajectory and environment (wall) position, "
                           "case 2 (our levels and timing)",
    "case2_contact_force.png": "Fig. 4-7: contact force estimation and its error (y axis), "
                               "case 2",
    "case2_position.png": "Fig. 4-8: admittance tracking and position errors (y axis), case 2",
    "case2_control.png": "Fig. 4-S1: control signals of the servo valves, case 2 (ours; the "
                         "thesis's Fig. 4-5 shows case 1 only)",
    "case1_literal_contact_force.png": "Fig. 4-S2: contact force estimation, case 1 as printed "
                                       "(infeasible on this leg; cf. Fig. 4-3)",
    "case1_literal_contact_force_steps.png": "Fig. 4-S3: contact force estimate at the force "
                                             "step, case 1 as printed (cf. Fig. 4-3)",
    "case1_literal_position.png": "Fig. 4-S4: position of the end-effector, case 1 as printed "
                                  "(driven into the stretched leg; cf. Fig. 4-4)",
    "case1_literal_control.png": "Fig. 4-S5: control signals, case 1 as printed (cf. Fig. 4-5)",
}


def _figures(fig_dir, all_runs: dict) -> None:
    from ..figures import (distinct_styles, legend_outside, new_figure, save_figure,
                           zoom_inset)
    fig_dir = Path(fig_dir)
    sty = distinct_styles(sc.CONTROLLERS + tuple(sc.VARIANTS), on_top=("Proposed-eta5",))
    for cname, (case, runs) in all_runs.items():
        ok = {c: r for c, r in runs.items() if len(r.t) > 1}

        def lab(c, r):
            return c if r.status == "completed" else f"{c} ({r.status} at t = {r.t[-1]:.3g} s)"

        tag = {"case1m": "case1", "case2": "case2", "case1": "case1_literal"}[cname]
        axes_idx = [("xy".index(a), a) for a in case.axes]
        # contact force (Figs. 4-3, 4-7)
        fig, axs = new_figure(len(axes_idx) * (2 if cname == "case2" else 1), 1,
                              title=FIGURE_TITLES[f"{tag}_contact_force.png"], size=(8.0, 4.6))
        r0 = next(iter(ok.values()))
        for i, (j, a) in enumerate(axes_idx):
            ax = axs[i]
            Ftrue = sc.true_contact_force(r0)[:, j]
            ax.plot(r0.t, Ftrue, "k", lw=2.0, alpha=0.5, label="true", zorder=1)
            for c, r in ok.items():
                F_hat = np.asarray(signal(r, "contact_force_estimate", "logs"))
                ax.plot(r.t, F_hat[:, j], label=lab(c, r), **sty[c])
            ax.set_ylim(min(Ftrue.min(), 0.0) - 3.0, max(Ftrue.max(), 0.0) + 3.0)
            f_unit = signal_unit(r0, "contact_force_estimate", "logs")
            ax.set_ylabel(f"F_{a} [{f_unit}]")
            if cname == "case2":
                ax2 = axs[i + 1]
                for c, r in ok.items():
                    ax2.plot(r.t, np.asarray(signal(r, "contact_force_estimate", "logs"))[:, j]
                             - sc.true_contact_force(r)[:, j], label=lab(c, r), **sty[c])
                ax2.set_ylabel(f"error F_{a} [{f_unit}]")
        legend_outside(axs[0], fontsize=7)
        axs[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{tag}_contact_force.png")
        if case.foot_force is not None:
            # zoom on the force steps (where the observers differ)
            fig, axs = new_figure(len(axes_idx), 2,
                                  title=FIGURE_TITLES[f"{tag}_contact_force_steps.png"],
                                  sharex=False, size=(9.0, 4.8))
            for i, (j, a) in enumerate(axes_idx):
                for k, ts in enumerate((case.meta["t_on"], case.meta["t_off"])):
                    ax = axs[2 * i + k]
                    m = (r0.t >= ts - 0.1) & (r0.t <= ts + 1.2)
                    ax.plot(r0.t[m], sc.true_contact_force(r0)[m, j], "k", lw=2.0, alpha=0.5,
                            label="true", zorder=1)
                    for c, r in ok.items():
                        mm = (r.t >= ts - 0.1) & (r.t <= ts + 1.2)
                        F_hat = np.asarray(signal(r, "contact_force_estimate", "logs"))
                        ax.plot(r.t[mm], F_hat[mm, j], label=lab(c, r),
                                **sty[c])
                    ax.set_ylim(-13.0, 13.0)
                    ax.set_ylabel(f"F_{a} [{signal_unit(r0, 'contact_force_estimate', 'logs')}]")
                    ax.set_xlabel("t [s]")
                    ax.set_title(f"step {'on' if k == 0 else 'off'} at {ts:g} s", fontsize=8)
            legend_outside(axs[1], fontsize=7)
            save_figure(fig, fig_dir / f"{tag}_contact_force_steps.png")
        # positions (Figs. 4-4, 4-8): one legend entry per controller colour (solid: p, dotted:
        # p_c), outside the axes
        fig, axs = new_figure(2 * len(axes_idx), 1, title=FIGURE_TITLES[f"{tag}_position.png"],
                              size=(8.6, 0.8 + 2.4 * 2 * len(axes_idx)))
        for i, (j, a) in enumerate(axes_idx):
            ax = axs[2 * i]
            p_d = np.asarray(signal(r0, "task_reference", "logs"))
            ax.plot(r0.t, p_d[:, j], "k--", lw=1, label="p_d (reference)")
            ax.plot(r0.t, sc.error_signals(r0)["p_ideal"][:, j], "k", lw=2.0, alpha=0.4,
                    label="p_ideal (ideal admittance response)")
            for c, r in ok.items():
                st = dict(sty[c])
                ax.plot(r.t, np.asarray(r.logs["p"])[:, j], label=f"p {lab(c, r)}", **st)
                st.update(ls=":", marker="", lw=0.8)
                ax.plot(r.t, np.asarray(r.logs["p_c"])[:, j], label=f"p_c {c}", **st)
            if case.wall is not None:
                ax.axhline(sc.WALL_Y, color="0.5", lw=0.8, ls="-.",
                           label=f"wall surface y = {sc.WALL_Y:g} m")
            ax.set_ylabel(f"p_{a} [m]")
            legend_outside(ax, fontsize=6)
            ax = axs[2 * i + 1]
            lim, small = 0.0, []
            for c, r in ok.items():
                e = sc.error_signals(r)
                if r.status == "completed":
                    small.append(float(np.max(np.abs(e["admittance"][:, j]))) / MM)
                st = dict(sty[c])
                ax.plot(r.t, e["admittance"][:, j] / MM, label=f"p - p_ideal {c}", **st)
                st.update(ls=":", marker="", lw=0.8)
                ax.plot(r.t, e["inner"][:, j] / MM, label=f"p - p_c {c}", **st)
                if r.status == "completed":
                    lim = max(lim, float(np.max(np.abs(e["admittance"][:, j]))) / MM)
            if lim > 0.0:
                ax.set_ylim(-1.2 * lim, 1.2 * lim)
            if small and lim > 0.0 and min(small) < 0.1 * lim:
                # errors of a millimetre or less against the worst controller's axis: zoom
                z = 1.5 * sorted(small)[min(1, len(small) - 1)]
                zoom_inset(ax, (float(r0.t[0]), float(r0.t[-1])), (-z, z),
                           bounds=(0.55, 0.06, 0.4, 0.32), label=f"zoom +-{z:.2g} mm")
            ax.set_ylabel(f"error {a} [mm]")
            legend_outside(ax, fontsize=6)
        axs[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{tag}_position.png")
        # control signals (Fig. 4-5)
        fig, axs = new_figure(2, 1, title=FIGURE_TITLES[f"{tag}_control.png"], size=(8.0, 4.6))
        for j, jn in enumerate(("hip f/e", "knee f/e")):
            for c, r in ok.items():
                axs[j].plot(r.t, np.asarray(r.u)[:, j], label=lab(c, r), **sty[c])
            axs[j].set_ylabel(f"u {jn} [V]")
        legend_outside(axs[0], fontsize=7)
        axs[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{tag}_control.png")
        if case.wall is not None:
            fig, axs = new_figure(1, 1, title=FIGURE_TITLES["case2_reference.png"],
                                  size=(7.0, 3.0))
            p_d = np.asarray(signal(r0, "task_reference", "logs"))
            axs[0].plot(r0.t, p_d[:, 1], "k", label="p_d,y (reference)")
            axs[0].axhline(sc.WALL_Y, color="0.5", ls="-.",
                           label=f"wall surface y = {sc.WALL_Y:g} m")
            axs[0].set_ylabel("y [m]")
            axs[0].set_xlabel("t [s]")
            legend_outside(axs[0], fontsize=7)
            save_figure(fig, fig_dir / "case2_reference.png")
