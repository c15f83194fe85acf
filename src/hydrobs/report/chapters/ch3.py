"""Chapter 3 report: Tables 3-3..3-6 (ours beside the thesis's), the ranking and fault texts,
Figs. 3-6..3-14 and the thesis claims of sec. 3.5.3, from the values the jobs of
:mod:`hydrobs.scenarios.ch3` return (the setup, cases and runs are there)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from ...scenarios import ch3 as sc
from ..claims import num, versus
from ..signals import signal, signal_unit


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
    from ..tables import markdown_table, run_label
    titles = {"max": "Table 3-3: Maximum of the tracking errors",
              "mean": "Table 3-4: Average (mean of |e|) of the tracking errors",
              "std": "Table 3-5: Standard deviation (of |e|) of the tracking errors",
              "rmse": "Table 3-6: RMSE of the tracking errors"}
    lines = [f"## Case `{case_name}`\n", "Cells read `ours / thesis` [deg].\n"]
    for k, title in titles.items():
        lines.append(f"### {title}\n")
        rows = []
        for c in sc.CONTROLLERS:
            if c not in ours:
                continue
            cells = [run_label(sc.THESIS_NAMES[c], (health or {}).get(c))]
            for j in ("joint1", "joint2"):
                for w in ("healthy", "faulty"):
                    o = _stat(ours, c, j, w, k)
                    th = sc.THESIS_TABLES[c][j][w][k]
                    cells.append(("–" if o is None else f"{o:.4f}") + f" / {th:.4f}")
            rows.append(cells)
        lines.append(markdown_table(("Control strategies", "Joint 1 Healthy", "Joint 1 Faulty",
                                     "Joint 2 Healthy", "Joint 2 Faulty"), rows))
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
    from ..figures import save_figure
    axes = [ax for ax in fig.axes if ax.get_label() != "inset_axes"]
    for ax in axes[:-1]:
        ax.set_xlabel("")
    return save_figure(fig, path)


def _figures(results: dict, case: sc.Ch3Case, fig_dir: Path) -> list[str]:
    from ..figures import (distinct_styles, legend_outside, new_figure, plot_signals,
                           shade_windows)
    written = []
    faults = [(on, case.t_end) for on in case.onsets]
    fault_label = "fault active (from its onset)"
    tag = f"{case.name}"
    # FTC equals BC2 until its first detection: distinct styles, FTC wide beneath the others
    sty = distinct_styles(list(sc.CONTROLLERS), on_top=("FTC",))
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
        q_d = signal(longest, "joint_reference", "logs")
        plot_signals(ax, longest.t, {"reference": np.degrees(q_d[:, j])},
                     styles=sty, legend=False, xlabel="")
        each_run(ax, lambda r: np.degrees(signal(r, "joint_angle", "measurements")[:, j]),
                 f"q{j + 1} [deg]",
                 "t [s]" if j == 1 else "")
        shade_windows(ax, faults, label=fault_label)
    legend_outside(axes[0])
    written.append(_save(fig, fig_dir / f"fig3-6_tracking_{tag}.png"))
    # 3-7 errors
    fig, axes = new_figure(2, 1, title=_fig_title("fig3-7_errors", tag), size=size)
    for j, ax in enumerate(axes):
        each_run(ax, lambda r: np.degrees(signal(r, "tracking_error", "logs")[:, j]),
                 f"e{j + 1} [deg]",
                 "t [s]" if j == 1 else "")
        shade_windows(ax, faults, label=fault_label)
    legend_outside(axes[0])
    written.append(_save(fig, fig_dir / f"fig3-7_errors_{tag}.png"))
    if "FTC" in results:
        r = results["FTC"]
        pair = distinct_styles(["a", "b"], on_top=("b",))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-8_detection", tag),
                               size=size)
        s_flags, C_t = signal(r, "fault_detection", "logs"), signal(r, "leakage", "truth")
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {f"switch s{j + 1}": s_flags[:, j],
                                   f"true C_t{j + 1} / final value": C_t[:, j]
                                   / max(case.C_final[j], 1e-30)}, ylabel="[-]",
                         styles={f"switch s{j + 1}": pair["b"],
                                 f"true C_t{j + 1} / final value": pair["a"]},
                         legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-8_detection_{tag}.png"))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-9_identification", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {"true C_t": signal(r, "leakage", "truth")[:, j] * 1e9,
                                   "identified": signal(r, "leakage_estimate", "logs")[:, j] * 1e9},
                         ylabel=f"C_t{j + 1} [1e-9 m^3/(s Pa)]",
                         styles={"true C_t": pair["a"], "identified": pair["b"]},
                         legend="outside")
        written.append(_save(fig, fig_dir / f"fig3-9_identification_{tag}.png"))
        fig, axes = new_figure(2, 1, title=_fig_title("fig3-10_mismatched", tag),
                               size=size)
        for j, ax in enumerate(axes):
            plot_signals(ax, r.t, {"true d": signal(r, "disturbance", "truth")[:, j],
                                   "estimate": signal(r, "disturbance_estimate", "logs")[:, j]},
                         ylabel=f"d{j + 1} [{signal_unit(r, 'disturbance', 'truth')}]",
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
    u_unit = signal_unit(longest, "control_input", "inputs")
    fig, axes = new_figure(2, 1, title=_fig_title("fig3-14_controls", tag), size=size)
    for j, ax in enumerate(axes):
        each_run(ax, lambda r: r.u[:, j], f"u{j + 1} [{u_unit}]", "t [s]" if j == 1 else "")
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
    needs a window some run did not reach (:func:`~hydrobs.scenarios.ch3.case_metrics`) is None (not
    checked)."""
    out = {}

    def check(a, b, test):
        return None if a is None or b is None else bool(test(a, b))

    for j in ("joint1", "joint2"):
        for k in ("max", "mean", "std", "rmse"):
            f = {c: _stat(ours, c, j, "faulty", k) for c in sc.CONTROLLERS}
            h = {c: _stat(ours, c, j, "healthy", k) for c in sc.CONTROLLERS}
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
        return None if o is None else o / sc.THESIS_TABLES[c][j][w][k]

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
    (:func:`~hydrobs.scenarios.ch3.fault_report`); a fault the run stopped before is "not reached".
    """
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


def figure_numbers(results: dict, case: sc.Ch3Case) -> dict:
    """The numbers behind the claims that only the figures show (Figs. 3-10..3-14), from the figure
    runs ``{controller: SimResult}`` (decimated; :data:`~hydrobs.scenarios.ch3.FIGURE_HZ`) of
    ``case``.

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
        out["u_rms_V"][m] = {w: _rms_in(r.t, r.u, win) if sc.window_reached(r, win) else None
                             for w, win in wins.items()}
    r = results.get("FTC")
    keys = ("tracking_rmse_deg", "tau_d_error_rel", "x5_error_rel", "pressure_mean_bar")
    for k in keys:
        out[k] = {w: None for w in wins}
    if r is None:
        return out
    for w, win in wins.items():
        if not sc.window_reached(r, win):
            continue
        m = (r.t >= win[0]) & (r.t <= win[1])
        out["tracking_rmse_deg"][w] = _rms_in(r.t, np.degrees(r.logs["z1"]), win)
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
    lim = math.degrees(FOLLOW_SHARE * max(sc.SinusoidalReference().amplitude))
    vals = [_stat(ours, c, j, w, "max") for c in sc.CONTROLLERS for j in _JOINTS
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
    if not u or any(_g(u, c, w) is None for c in sc.CONTROLLERS for w in ("healthy", "faulty")):
        return None, "no figure run of every controller over both windows"
    fails = [f"{c} u{j + 1}" for c in sc.CONTROLLERS for j in range(2)
             if not u[c]["faulty"][j] > u[c]["healthy"][j]]
    ev = "; ".join(f"{c} " + ", ".join(versus(u[c]["healthy"][j], u[c]["faulty"][j])
                                       for j in range(2)) for c in sc.CONTROLLERS)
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
    from ..claims import claim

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


PREFIX_NOTE = ("Every run starts at t = 0. Bit-identical prefixes are recomputed (143 of the "
               "708 simulated seconds): the calibration equals the table run's BC2 over its "
               "first 9 s, the figure runs equal the table runs up to 15 s and FTC equals BC2 "
               "until its first detection (the leakage is exactly 0 before its onset); reusing "
               "them needs a simulation that resumes from a checkpoint (see the chapter's "
               "module docstring).")


def report(out_dir: Path, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and the figures from the jobs' values (see
    :func:`~hydrobs.scenarios.ch3.jobs`)."""
    import hydrobs
    from .. import convergence
    from ..claims import claims_markdown
    from ..tables import (health_markdown, keys_markdown, quick_banner,
                                 write_metrics_csv, write_metrics_json)
    from ...sim.result import atomic_write
    out_dir = Path(out_dir)
    robot = hydrobs.load_robot("hyq_leg")
    t_cal = sc._calibration_t(quick)
    doc_cases = {}
    md = ["# Chapter 3: active fault-tolerant control of the hydraulic HyQ leg"
          + (" (quick mode)" if quick else "") + "\n"]
    if quick:
        md.append(quick_banner(sc.QUICK_CONTAINS))
    md.append(f"Plant RK4 step {sc.DT_PLANT:g} s, controller period {sc.DT_CTRL:g} s. "
              f"Thresholds: {sc.RHO_MARGIN} x the healthy peak of |x5_hat| after "
              f"{sc.T_ARM:g} s of a {t_cal:g} s healthy run. Statistics from every "
              f"{sc.DT_CTRL:g} s sample, figures drawn at {sc.FIGURE_HZ:g} Hz."
              + ("" if quick else f" {PREFIX_NOTE}") + "\n")
    md.append(convergence.statement("ch3", quick=quick))
    intro_end = len(md)
    for cname, case in sc._cases(quick).items():
        cal = results[sc._calibration_name(case)]
        rho = cal["rho"]
        runs = {m: results[f"{cname}-{m}"] for m in sc.CONTROLLERS}
        ours = {m: r["ours"] for m, r in runs.items()}
        signed = {m: r["signed"] for m, r in runs.items()}
        faults = runs["FTC"]["faults"]
        thesis = {c: sc.THESIS_TABLES[c] for c in sc.CONTROLLERS} if case.thesis else {}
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
                      "dt_plant_s": sc.DT_PLANT, "dt_ctrl_s": sc.DT_CTRL,
                      "counters": {m: r["counters"] for m, r in runs.items()}},
        }
        if cname in sc.FIGURE_CASES:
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
        md.append(keys_markdown([cname] + [sc.THESIS_NAMES[c] for c in sc.CONTROLLERS]
                                + list(sc.CONTROLLERS) + list(health), KEYS))
        md.append(health_markdown(health))
        md.append(ranking_text(cname, ranking_checks(ours)))
        md.append(fault_text(cname, rho, faults))
        if cname in sc.FIGURE_CASES:
            _figures({m: r["figure_run"] for m, r in runs.items()}, case, out_dir / "figures")
    doc_cases.setdefault("authority", {"controllers": {}, "thesis": {},
                                       "extra": sc.control_authority(robot)})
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
