"""Chapter 3 report: Tables 3-3..3-6 (ours beside the thesis's), the ranking and fault texts,
Figs. 3-6..3-14 and the thesis claims of sec. 3.5.3 with the studies of those that do not
hold (:data:`STUDIES`), from the values the jobs of :mod:`hydrobs.scenarios.ch3` return (the
setup, cases and runs are there)."""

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
    "improved": "named improvement (beyond the thesis; same plant, disturbances and faults): "
                "FTC with the gains of hydrobs.scenarios.ch3.IMPROVED_GAINS (two stated "
                "rules: omega_e1 dt = 0.2, k_3 = 2 k_2), its own thresholds, on the table run "
                "(the quick run in quick mode)",
    "Named improvement": "the named improvement's FTC beside the thesis's proposed "
                         "controller (Table 3-6's RMSE; the other three statistics in "
                         "metrics.json), and the detection and identification it keeps",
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
#: change" = a chamber pressure whose mean over a whole common period (:func:`common_period_s`)
#: moves by at least PRESSURE_SHIFT_BAR (a mean over part of a period carries the phase of the
#: pressures' swing: 2 bar on the knee's chamber 2 over the figure run's 5-15 s).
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
    ``pressure_mean_bar`` ({"P1": per cylinder, "P2": per cylinder} [bar]); ``by_period``:
    the numbers per whole common period of the run (:func:`by_period`, for the studies)."""
    wins = {"healthy": tuple(case.windows["healthy"]),
            "single_fault": (float(case.onsets[0]), float(case.onsets[1])),
            "faulty": tuple(case.windows["faulty"])}
    out: dict = {"windows_s": {k: list(v) for k, v in wins.items()}, "u_rms_V": {},
                 "by_period": by_period(results, case)}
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


def common_period_s() -> float:
    """The common period [s] of the reference (2 pi / omega = 1.5 s) and the matched
    disturbance's sines (3 s and 1.5 s): 3 s. A mean over whole multiples of it, starting at
    a multiple of it, has the same phase of every periodic signal of the run, so two such
    means differ only by what is not periodic (the faults, the foot load's settling)."""
    omegas = [sc.SinusoidalReference().omega] + [w for _, w, _ in sc.MATCHED_TERMS]
    base = min(omegas)
    for w in omegas:
        if abs(w / base - round(w / base)) > 1e-9:
            from ...errors import ParameterError
            raise ParameterError(f"omega = {w} rad/s is not a whole multiple of {base} rad/s: "
                                 "the run has no common period; give the reference and the "
                                 "matched disturbance commensurate frequencies")
    return 2.0 * math.pi / base


def by_period(results: dict, case: sc.Ch3Case) -> dict:
    """Numbers per whole common period (:func:`common_period_s`, 3 s) of the figure runs
    ``{controller: SimResult}`` of ``case``, the k-th period being [k T, (k + 1) T]
    (None where a run stopped before its end): ``tracking_rmse_deg[controller]`` (per
    period, per joint [deg]); for FTC ``pressure_mean_bar`` ({"P1", "P2"}: per period, per
    cylinder [bar]), ``load_force_mean_N`` (A_1 P_1 - A_2 P_2 per cylinder [N]) and
    ``leak_flow_mean_cm3_per_s`` (the fault leakage C_t sgn(P_1 - P_2) sqrt|P_1 - P_2| of
    eq. 3.7 from chamber 1 to chamber 2, per cylinder [cm^3/s]; negative: from 2 to 1)."""
    from ...actuators.presets import hyq_actuators
    T = common_period_s()
    n = int(math.floor(case.t_end / T + 1e-9))
    wins = [(k * T, (k + 1) * T) for k in range(n)]
    out: dict = {"period_s": T, "t0_s": [w[0] for w in wins], "tracking_rmse_deg": {}}
    for mode, r in results.items():
        e = np.degrees(r.logs["z1"])
        out["tracking_rmse_deg"][mode] = [_rms_in(r.t, e, w) if sc.window_reached(r, w)
                                          else None for w in wins]
    keys = ("pressure_mean_bar", "load_force_mean_N", "leak_flow_mean_cm3_per_s")
    for k in keys:
        out[k] = None
    r = results.get("FTC")
    if r is None:
        return out
    act = hyq_actuators(3)
    A1, A2 = (np.asarray(a, float) for a in (act.A1, act.A2))
    P1 = np.column_stack([r.state(f"P1_{a}") for a in ("hfe", "kfe")])
    P2 = np.column_stack([r.state(f"P2_{a}") for a in ("hfe", "kfe")])
    dP = P1 - P2
    series = {"P1": P1 / 1e5, "P2": P2 / 1e5, "force": A1 * P1 - A2 * P2,
              "leak": np.asarray(r.truth["C_t"], float) * np.sign(dP) * np.sqrt(np.abs(dP))
              * 1e6}

    def means(v):
        return [np.mean(v[(r.t >= w[0]) & (r.t <= w[1])], axis=0).tolist()
                if sc.window_reached(r, w) else None for w in wins]
    out["pressure_mean_bar"] = {p: means(series[p]) for p in ("P1", "P2")}
    out["load_force_mean_N"] = means(series["force"])
    out["leak_flow_mean_cm3_per_s"] = means(series["leak"])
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


def _largest_deviation(ours: Mapping, other: str, window: str) -> float | None:
    """Largest |FTC - other| / other over the four statistics of both joints in ``window``
    (None where no statistic is there)."""
    dev = []
    for j in _JOINTS:
        for k in _STATS:
            a, b = _stat(ours, "FTC", j, window, k), _stat(ours, other, j, window, k)
            if a is not None and b is not None and b:
                dev.append(abs(a - b) / b)
    return max(dev) if dev else None


def _matches(case: Mapping, check: str, other: str, window: str):
    """The ranking check ``check`` of :func:`ranking_checks` (FTC within CLAIM_TOL of
    ``other``) in all four statistics of both joints."""
    ours = case.get("controllers", {})
    rc = ranking_checks(ours, tol=CLAIM_TOL)
    vals = {k: v[check] for k, v in rc.items()}
    ok = None if any(v is None for v in vals.values()) else all(vals.values())
    dev = _largest_deviation(ours, other, window)
    ev = (f"largest |FTC - {other}| / {other} {num(None if dev is None else dev * 100, 2)} %"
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


def _whole_periods(case):
    """(healthy k, faulty k, by_period) for the pressure claim: the last whole common period
    before the first onset and the last one inside the faulty window; None where the run has
    none (the quick horizon is shorter than a period before its onset)."""
    bp, wins = _fig(case, "by_period"), _fig(case, "windows_s")
    if not bp or not wins or not _g(bp, "pressure_mean_bar"):
        return None
    on = wins["single_fault"]                          # [first onset, second onset]
    kh = _period_index(bp, wins["healthy"][0], on[0])
    kf = _period_index(bp, on[-1], wins["faulty"][1])
    if kh is None or kf is None or bp["pressure_mean_bar"]["P1"][kf] is None:
        return None
    return kh, kf, bp


def _p_pressures_change(case):
    per = _whole_periods(case)
    if per is None:
        return None, "no whole common period before the first onset and in the faulty window"
    kh, kf, bp = per
    P, T = bp["pressure_mean_bar"], bp["period_s"]
    shift = {f"{p} cyl {i + 1}": abs(P[p][kf][i] - P[p][kh][i]) for p in ("P1", "P2")
             for i in range(2)}
    ev = (f"mean shift over one whole {T:g} s period each ({bp['t0_s'][kh]:g}-"
          f"{bp['t0_s'][kh] + T:g} s and {bp['t0_s'][kf]:g}-{bp['t0_s'][kf] + T:g} s) "
          + ", ".join(f"{k} {v:.3g}" for k, v in shift.items())
          + f" bar (at least {PRESSURE_SHIFT_BAR:g})")
    h, f = (_fig(case, "pressure_mean_bar", w) for w in ("healthy", "faulty"))
    if h is not None and f is not None:
        ev += ("; over the metric windows, which are not whole periods: " + ", ".join(
            f"{p} cyl {i + 1} {abs(f[p][i] - h[p][i]):.3g}" for p in ("P1", "P2")
            for i in range(2)) + " bar")
    return min(shift.values()) >= PRESSURE_SHIFT_BAR, ev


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
    :func:`report` builds them); entries of :func:`hydrobs.report.claims.claim`, each claim
    that does not hold with its study (:data:`STUDIES`; None where the runs it needs are not
    in ``cases``, e.g. in quick mode).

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
    from ..claims import claim, explain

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
         "mean P1 and P2 of each cylinder over one whole common period (3 s: the reference's "
         "and the matched disturbance's) before the first onset and one at the end differ by "
         f"at least {PRESSURE_SHIFT_BAR:g} bar (FTC, figure run)", _p_pressures_change,
         fig_case, (),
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
    return explain(out, STUDIES, cases, quick)


# ------------------------------------------------------------------------------ studies
# Why the claims that do not hold in the default configuration fail (:data:`STUDIES`,
# attached by :func:`hydrobs.report.claims.explain`). Each study reads the same ``cases`` as
# the claims and returns a :func:`hydrobs.report.claims.study` or None when the runs it
# needs are not there (quick mode, a missing case, a figure run without ``by_period``).

#: the run without the joint friction of Table 3-1 (the variant the studies compare with)
NO_FRICTION = "tables_no_joint_friction"


def _cells_over(ours: Mapping, lim: float) -> list:
    """(controller, joint, window, max |e|) of every cell whose max |e| exceeds ``lim``."""
    return [(c, j, w, _stat(ours, c, j, w, "max")) for c in sc.CONTROLLERS for j in _JOINTS
            for w in ("healthy", "faulty")
            if _stat(ours, c, j, w, "max") is not None and _stat(ours, c, j, w, "max") > lim]


def _worst_max(ours: Mapping):
    """(value, controller, joint, window) of the largest max |e|, or None."""
    vals = [(_stat(ours, c, j, w, "max"), c, j, w) for c in sc.CONTROLLERS for j in _JOINTS
            for w in ("healthy", "faulty") if _stat(ours, c, j, w, "max") is not None]
    return max(vals) if vals else None


def _study_follows(cases: Mapping, quick: bool = False):
    """tracking.follows: which cells exceed the limit, the same cells without the joint
    friction, and the figure run's worst cell against the same cell of the table run."""
    from ..claims import study
    tab = None if quick else cases.get("tables")
    if tab is None:
        return None
    lim = math.degrees(FOLLOW_SHARE * max(sc.SinusoidalReference().amplitude))
    ours = tab.get("controllers", {})
    over = _cells_over(ours, lim)
    if not over:
        return None
    nf = _g(cases, NO_FRICTION, "controllers")
    cells = "; ".join(f"{c} {j} {w} {num(v)} deg" + (
        f" ({num(_stat(nf, c, j, w, 'max'))} without joint friction)" if nf else "")
        for c, j, w, v in over)
    th = max(v[j][w]["max"] for v in sc.THESIS_TABLES.values() for j in _JOINTS
             for w in ("healthy", "faulty"))
    ev = (f"limit {lim:.3g} deg; over it in the table run: {cells}; the thesis's largest "
          f"max |e| {num(th)} deg")
    nf_worst = _worst_max(nf) if nf else None
    if nf_worst is not None:
        ev += (f"; without joint friction the largest is {num(nf_worst[0])} deg "
               f"({nf_worst[1]} {nf_worst[2]} {nf_worst[3]})")
    fw = _worst_max(_g(cases, "figures", "controllers") or {})
    fig_part = ""
    if fw is not None and fw[0] > lim:
        same = _stat(ours, fw[1], fw[2], fw[3], "max")

        def after_onset(name):
            on = _g(cases, name, "extra", "fault_onsets_s")
            win = _g(cases, name, "extra", "windows_s", fw[3])
            return (f" ({win[0] - on[-1]:g}-{win[1] - on[-1]:g} s after the last onset)"
                    if on and win and fw[3] == "faulty" else "")
        ev += (f"; figure run: {fw[1]} {fw[2]} {fw[3]} {num(fw[0])} deg"
               f"{after_onset('figures')}, the same cell {num(same)} deg in the table run"
               f"{after_onset('tables')}")
        fig_part = (f" The figure run's larger value ({fw[2]}) is the fault transient its "
                    f"{fw[3]} window{after_onset('figures')} still contains: the table run's "
                    "later window gives the same cell the smaller value.")
    knee = all(j == "joint2" for _, j, _, _ in over)
    who = ("the knee's (joint 2) faulty-window maxima"
           if knee and all(w == "faulty" for _, _, w, _ in over) else "the cells listed")
    if nf_worst is None:
        return study(f"Over the limit: {who}. Not established: the run without the joint "
                     "friction, the modelling difference known to set the knee's error, is not "
                     "in these runs.", ev, "fig3-6_tracking_figures.png")
    if nf_worst[0] <= lim:
        return study(f"Over the limit: {who}. The joint friction of Table 3-1 on the light "
                     "lower leg sets them: the same run without it keeps every cell under the "
                     "limit." + fig_part, ev, "fig3-7_errors_figures.png")
    return study(f"Over the limit: {who}. Not the joint friction alone: without it the "
                 f"largest max |e| is still {num(nf_worst[0])} deg, over the {lim:.3g} deg "
                 "limit; the cause is not established by these runs.", ev,
                 "fig3-7_errors_figures.png")


def _healthy_fails(ours: Mapping) -> dict:
    """joint -> the statistics in which FTC or BC2 is not below BCA in the healthy window."""
    out: dict = {}
    for j in _JOINTS:
        for k in _STATS:
            b = _stat(ours, "BCA", j, "healthy", k)
            for c in ("FTC", "BC2"):
                a = _stat(ours, c, j, "healthy", k)
                if a is not None and b is not None and not a < b:
                    out.setdefault(j, [])
                    if k not in out[j]:
                        out[j].append(k)
    return out


def _authority_text(cases: Mapping) -> str:
    a = _g(cases, "authority", "extra")
    if not a or a.get("ratio") is None:
        return ""
    return (f"; the matched term ({a['matched_reading']} reading) peaks at "
            f"{num(max(a['f_peak_N_per_s']))} N/s, {num(max(a['ratio']) * 100, 2)} % of the "
            f"valve authority f_1 u_max ({num(min(a['f1_umax_N_per_s']))} N/s)")


def _study_healthy_beat(cases: Mapping, quick: bool = False):
    """healthy.ftc_bc2_beat_bca: the healthy error the joint friction adds to BC2 against
    what BC2's matched compensation saves it over BCA without the friction."""
    from ..claims import study
    tab = None if quick else cases.get("tables")
    if tab is None:
        return None
    ours = tab.get("controllers", {})
    fails = _healthy_fails(ours)
    if not fails:
        return None
    where = "; ".join(f"{j}: {', '.join(ks)}" for j, ks in fails.items())
    nf = _g(cases, NO_FRICTION, "controllers")

    def r(o, c, j):
        return _stat(o, c, j, "healthy", "rmse")

    ev = ["not below BCA in the table run: " + where]
    for j in fails:
        ev.append(f"{j} healthy RMSE BC2 {versus(r(ours, 'BC2', j), r(ours, 'BCA', j))} BCA "
                  "deg")
    if nf is None or any(r(nf, c, j) is None for c in ("BC2", "BCA") for j in fails):
        return study("Where FTC and BC2 are not below BCA: " + where + ". Not established: "
                     "the run without the joint friction is not in these runs.",
                     "; ".join(ev) + _authority_text(cases))
    dominated, parts = [], []
    for j in fails:
        add = r(ours, "BC2", j) - r(nf, "BC2", j)
        save = r(nf, "BCA", j) - r(nf, "BC2", j)
        parts.append(f"{j}: the joint friction adds {num(add)} deg to BC2's RMSE "
                     f"({versus(r(nf, 'BC2', j), r(ours, 'BC2', j))} deg without / with it), "
                     f"the matched compensation saves BC2 {num(save)} deg against BCA without "
                     f"the friction ({versus(r(nf, 'BC2', j), r(nf, 'BCA', j))} deg)")
        dominated.append(add > save > 0.0)
    nf_ok = _beats(cases[NO_FRICTION], ("FTC", "BC2"), "BCA", "healthy")[0]
    ev = "; ".join(ev + parts) + _authority_text(cases)
    if nf_ok and all(dominated):
        return study("The matched disturbance is not the main problem of our healthy runs: "
                     "the joint friction of Table 3-1 is. On every joint where the claim "
                     "fails the friction adds more to BC2's error than BC2's matched "
                     "compensation saves over BCA, and without the friction the claim holds "
                     "in all 16 comparisons. Why BCA then ends slightly below BC2 (a "
                     "difference small against the friction's share) these runs do not "
                     "isolate.", ev, "fig3-7_errors_figures.png")
    return study("Not established: " + ("the claim fails without the joint friction too"
                                        if not nf_ok else "the friction's share is not the "
                                        "larger on every failing joint") + ".", ev)


def _inheritance(ours: Mapping):
    """Largest |FTC - BC2| / BC2 in the healthy window and |FTC - BCA| / BCA in the faulty
    one over the four statistics and both joints (None where a window is missing)."""
    return {w: _largest_deviation(ours, other, w)
            for w, other in (("healthy", "BC2"), ("faulty", "BCA"))}


def _study_rmse_best(cases: Mapping, quick: bool = False):
    """rmse.ftc_best: FTC inherits BC2 before a detection and BCA after, so it is best only
    where the inherited controller is the better one; the cells where it is not, per run."""
    from ..claims import study
    tab = None if quick else cases.get("tables")
    if tab is None:
        return None
    inh = _inheritance(tab.get("controllers", {}))
    if inh["healthy"] is None or inh["faulty"] is None:
        return None
    inherit = {"healthy": ("BC2", "BCA"), "faulty": ("BCA", "BC2")}
    per_run, other_cause = [], []
    for name in ("tables", NO_FRICTION, "figures"):
        o = _g(cases, name, "controllers")
        if not o:
            continue
        bad = []
        for j in _JOINTS:
            for w in ("healthy", "faulty"):
                f, mine, other = (_stat(o, c, j, w, "rmse") for c in ("FTC", *inherit[w]))
                if None in (f, mine, other) or f <= (1.0 + CLAIM_TOL) * min(mine, other):
                    continue
                if other < mine:
                    bad.append(f"{j} {w} ({inherit[w][1]} {num(other)} < {inherit[w][0]} "
                               f"{num(mine)} deg)")
                else:
                    other_cause.append(f"{name} {j} {w}")
        if bad:
            per_run.append(f"{name}: " + ", ".join(bad))
    ev = (f"largest |FTC - BC2| / BC2 healthy {num(inh['healthy'] * 100, 2)} %, |FTC - BCA| "
          f"/ BCA faulty {num(inh['faulty'] * 100, 2)} % (table run); cells where the other "
          "controller is better: " + ("; ".join(per_run) or "none"))
    if other_cause or not per_run:
        return study("Not established: in " + (", ".join(other_cause) or "no cell")
                     + " FTC is off the controller it should inherit.", ev)
    nf = _g(cases, NO_FRICTION, "controllers")
    cause = ("FTC is BC2 until its detection and BCA after it (largest differences in the "
             "evidence), so its "
             "RMSE is the best only where BC2 beats BCA before the faults and BCA beats BC2 "
             "after them; the cells listed break one of the two: healthy, the joint friction "
             "(healthy.ftc_bc2_beat_bca)")
    rb = [_stat(nf, c, "joint2", w, "rmse") for c, w in (("BC2", "healthy"), ("BCA", "healthy"),
                                                      ("BC2", "faulty"))] if nf else []
    if rb and None not in rb and any(NO_FRICTION in p and "faulty" in p for p in per_run):
        cause += (", and faulty (without the joint friction), the matched observer "
                  "switched off after a detection (Remark 3): BCA runs without matched "
                  "compensation")
    fon, fwin = (_g(cases, "figures", "extra", k) for k in ("fault_onsets_s", "windows_s"))
    if any(p.startswith("figures:") and "faulty" in p for p in per_run):
        when = (f" ({fwin['faulty'][0] - fon[-1]:g}-{fwin['faulty'][1] - fon[-1]:g} s after "
                "the last onset)" if fon and fwin and fwin.get("faulty") else "")
        cause += f"; the figure run's faulty window{when} also holds the fault transients"
        ev += (f"; without the joint friction the knee's missing matched compensation costs "
               f"BCA {num(rb[1] - rb[0])} deg already before the faults (BCA "
               f"{versus(rb[1], rb[0])} BC2 deg), more than the knee's fault costs BC2 "
               f"({num(rb[2] - rb[0])} deg: {versus(rb[0], rb[2])} deg healthy / faulty)")
    return study(cause, ev)


def _period_index(bp: Mapping, t0: float, t1: float, last: bool = True):
    """Index of the last (or first) whole period of ``bp`` inside [t0, t1], or None."""
    T = bp["period_s"]
    ks = [k for k, s in enumerate(bp["t0_s"]) if s >= t0 - 1e-9 and s + T <= t1 + 1e-9]
    return (ks[-1] if last else ks[0]) if ks else None


def _study_pressures(cases: Mapping, quick: bool = False):
    """pressures.change_after_fault: which chamber means move by less than the threshold over
    whole periods, beside the load force the controller holds and the leakage flow (the
    physics of the shift)."""
    from ..claims import study
    fig = None if quick else cases.get("figures")
    per = _whole_periods(fig) if fig else None
    if per is None:
        return None
    kh, kf, bp = per
    P, F, q = (bp[k] for k in ("pressure_mean_bar", "load_force_mean_N",
                               "leak_flow_mean_cm3_per_s"))
    sh = {(p, i): P[p][kf][i] - P[p][kh][i] for p in ("P1", "P2") for i in range(2)}
    small = [k for k, v in sh.items() if abs(v) < PRESSURE_SHIFT_BAR]
    if not small:
        return None
    from ...actuators.presets import hyq_actuators
    act = hyq_actuators(3)
    area = float(np.asarray(act.A2, float)[0] / np.asarray(act.A1, float)[0])
    ev = ("shift over whole periods " + ", ".join(f"{p} cyl {i + 1} {sh[(p, i)]:+.3g}"
                                                  for p, i in sh)
          + " bar; load force A_1 P_1 - A_2 P_2 " + ", ".join(
              f"cyl {i + 1} {versus(F[kh][i], F[kf][i], 'N')}" for i in range(2))
          + "; leakage flow at the end " + ", ".join(f"cyl {i + 1} {num(q[kf][i])} cm^3/s"
                                                     for i in range(2))
          + " (negative: chamber 2 to 1); dP_1 / dP_2 " + ", ".join(
              f"cyl {i + 1} {num(sh[('P1', i)] / sh[('P2', i)])}" for i in range(2)
              if sh[("P2", i)]) + f" against A_2 / A_1 = {area:.3g}")
    return study("Over whole periods, " + ", ".join(f"{p} of cylinder {i + 1}"
                                                    for p, i in small)
                 + f" moves by less than {PRESSURE_SHIFT_BAR:g} bar: the controller holds the "
                 "load force, so the leakage shifts the two chambers in about the ratio A_2 / "
                 "A_1 and by as much as its flow asks (numbers below)", ev,
                 "fig3-13_pressures2_figures.png")


def _study_other_unaffected(cases: Mapping, quick: bool = False):
    """pressures.other_actuator_unaffected: joint 2's RMSE per whole period between the two
    onsets against its healthy periods, for FTC and BC2, beside joint 1's (its transient)."""
    from ..claims import study
    fig = None if quick else cases.get("figures")
    bp = _fig(fig, "by_period") if fig else None
    R = _g(bp, "tracking_rmse_deg")
    on = _g(fig, "extra", "fault_onsets_s") if fig else None
    if not R or not on or "FTC" not in R:
        return None
    wins = _fig(fig, "windows_s")
    T = bp["period_s"]
    hk = [k for k, s in enumerate(bp["t0_s"])
          if s >= wins["healthy"][0] - 1e-9 and s + T <= on[0] + 1e-9]
    sk = [k for k, s in enumerate(bp["t0_s"]) if s >= on[0] - 1e-9 and s + T <= on[1] + 1e-9]
    if not hk or not sk or any(R["FTC"][k] is None for k in hk + sk):
        return None

    def healthy(c, j):
        return math.sqrt(sum(R[c][k][j] ** 2 for k in hk) / len(hk))

    ratio = {c: [R[c][k][1] / healthy(c, 1) for k in sk] for c in sc.CONTROLLERS
             if c in R and all(R[c][k] is not None for k in hk + sk)}
    spans = [f"{bp['t0_s'][k]:g}-{bp['t0_s'][k] + T:g} s" for k in sk]
    ev = ("joint 2 RMSE per period / the controller's healthy RMSE (" + ", ".join(spans)
          + "): " + "; ".join(f"{c} " + ", ".join(f"{x:.3g}" for x in v)
                              for c, v in ratio.items())
          + f" (FTC healthy {num(healthy('FTC', 1))} deg); joint 1 RMSE per period "
          + "; ".join(f"{c} " + ", ".join(f"{R[c][k][0]:.3g}" for k in sk)
                      for c in ratio) + f" deg (FTC healthy {num(healthy('FTC', 0))} deg)")
    det = _g(fig, "extra", "fault_detection", "detection_delay_s")
    if det and det[0] is not None:
        ev += f"; FTC's joint 1 switched to BCA at {on[0] + det[0]:.4g} s"
    f = ratio["FTC"]
    transient = f[-1] <= UNAFFECTED_MAX_RATIO < max(f)
    bc2 = ratio.get("BC2")
    if transient and bc2 is not None and max(bc2) <= UNAFFECTED_MAX_RATIO:
        j1_bc2 = max(R["BC2"][k][0] for k in sk)
        also = (" and with BCA (whose identification acts from t = 0)" if "BCA" in ratio
                and max(ratio["BCA"]) > UNAFFECTED_MAX_RATIO else "")
        return study("Joint 2's excess is a transient after fault 1, not a lasting loss: by "
                     f"the last period before fault 2 it is back at {f[-1]:.3g} x its healthy "
                     "RMSE. It appears with FTC once joint 1 has switched to the "
                     f"identification{also}, not with joint 1's error as such: BC2, whose "
                     f"joint 1 error grows to {j1_bc2:.3g} deg without compensation, keeps "
                     f"joint 2 at or below {max(bc2):.3g} x healthy. The path of that coupling "
                     "(the leg's dynamics or the joint-space control law) these runs do not "
                     "separate", ev, "fig3-7_errors_figures.png")
    if transient:
        return study("Joint 2's excess is a transient after fault 1: by the last period "
                     f"before fault 2 it is back at {f[-1]:.3g} x its healthy RMSE; its source "
                     "is not established (no BC2 run to compare with)", ev)
    return study("Not established: joint 2's ratio does not decay within the single-fault "
                 "interval (numbers below)", ev)


#: claim id -> its study (:func:`hydrobs.report.claims.explain`): the claims that do not hold
#: in the default configuration of the landed full run
STUDIES = {
    "tracking.follows": _study_follows,
    "healthy.ftc_bc2_beat_bca": _study_healthy_beat,
    "rmse.ftc_best": _study_rmse_best,
    "pressures.change_after_fault": _study_pressures,
    "pressures.other_actuator_unaffected": _study_other_unaffected,
}


#: what the named improvement must keep (:func:`improvement_checks`): the claims' limits
IMPROVEMENT_KEEPS = "both faults detected within DETECT_MAX_S, no false alarm, identification " \
    "within IDENT_MAX_REL"


def improvement_checks(block: Mapping) -> dict:
    """The named improvement's verdicts from its metrics.json block (``cases["improved"]``):
    ``cells`` {"joint/window": {"ours", "thesis", "below"}} for Table 3-6's FTC RMSE (None
    where the thesis has no number, e.g. in quick mode), ``detected`` (both faults within
    :data:`DETECT_MAX_S`), ``no_false_alarm``, ``identified`` (within :data:`IDENT_MAX_REL`)
    and ``all`` (every cell below the thesis and the three kept; None when a cell has no
    thesis number)."""
    ours, thesis = block["controllers"]["FTC"], _g(block, "thesis", "FTC")
    cells = {}
    for j in _JOINTS:
        for w in ("healthy", "faulty"):
            a = _g(ours, j, w, "rmse")
            b = _g(thesis, j, w, "rmse") if thesis else None
            cells[f"{j}/{w}"] = {"ours": a, "thesis": b,
                                 "below": None if a is None or b is None else a < b}
    case = {"extra": block["extra"]}
    out = {"cells": cells, "detected": _p_detected(case)[0],
           "no_false_alarm": _p_no_false_alarm(case)[0], "identified": _p_identified(case)[0]}
    flags = [c["below"] for c in cells.values()] + [out["detected"], out["no_false_alarm"],
                                                     out["identified"]]
    out["all"] = None if any(f is None for f in flags) else all(flags)
    return out


def improvement_markdown(block: Mapping, checks: Mapping, default: Mapping | None) -> str:
    """The "Named improvement" section: Table 3-6's FTC RMSE of the improvement beside the
    thesis's and beside our thesis configuration's (``default``: the table case's block), then
    what it keeps."""
    from ..claims import yes_no
    from ..tables import markdown_table
    rows = []
    for key, c in checks["cells"].items():
        j, w = key.split("/")
        ref = _stat(default["controllers"], "FTC", j, w, "rmse") if default else None
        rows.append([j, w, num(c["ours"], 4), num(c["thesis"], 4), num(ref, 4),
                     yes_no(c["below"])])
    ex = block["extra"]
    fd = ex["fault_detection"]
    rho = _g(ex, "thresholds", "rho_N_per_s") or []
    kept = (f"Detection delays {', '.join(num(d) for d in fd['detection_delay_s'])} s "
            f"({yes_no(checks['detected'])}: within {DETECT_MAX_S:g} s), false alarms "
            f"{fd['false_alarm']} ({yes_no(checks['no_false_alarm'])}: none), identification "
            "max relative error " + ", ".join(
                f"{x * 100:.2g} %" for x in _g(fd, "identification", "max_rel_error") or [])
            + f" ({yes_no(checks['identified'])}: within {IDENT_MAX_REL * 100:g} %); "
            f"thresholds rho {', '.join(f'{r:.0f}' for r in rho)} N/s from its own healthy "
            "calibration.")
    verdict = {True: "below the thesis's proposed controller in every cell, with both "
                     "detections, no false alarm and the identification kept",
               False: "NOT below the thesis in every cell or not keeping the detection and "
                      "identification (rows above)",
               None: "not compared (no thesis numbers in this run)"}[checks["all"]]
    return (f"## Named improvement\n\n`{ex['label']}` (beyond the thesis; same plant, "
            "disturbances, joint friction, faults and ideal sensors; "
            "`hydrobs.scenarios.ch3.IMPROVED_GAINS`, rules in its module docstring): FTC RMSE "
            f"[deg] of the {dict(tables='table').get(ex['case'], ex['case'])} run against Table "
            "3-6's proposed controller and our run "
            "of the thesis's gains.\n\n"
            + markdown_table(["joint", "window", "RMSE (improvement)", "RMSE (thesis, Table "
                              "3-6)", "RMSE (ours, thesis gains)", "below the thesis"], rows)
            + f"\n{kept}\n\nVerdict: {verdict}.\n")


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
    from ...sim.result import atomic_write_text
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
    imp = results.get(sc.improved_job(quick))
    if imp is not None:
        from dataclasses import asdict
        cal = results[sc.IMPROVED_CALIBRATION]
        main = doc_cases.get("quick" if quick else "tables")
        block = {"controllers": {"FTC": imp["ours"]},
                 "thesis": {} if quick else {"FTC": sc.THESIS_TABLES["FTC"]},
                 "health": {k: v for k, v in (("FTC", imp.get("health")),
                                              ("calibration", cal.get("health"))) if v},
                 "extra": {"label": sc.IMPROVED_LABEL, "case": "quick" if quick else "tables",
                           "gains": asdict(sc.IMPROVED_GAINS),
                           "fault_detection": imp["faults"], "thresholds": cal["info"],
                           "fault_onsets_s": main["extra"]["fault_onsets_s"],
                           "windows_s": main["extra"]["windows_s"],
                           "counters": {"FTC": imp["counters"]}}}
        checks = improvement_checks(block)
        block["extra"]["checks"] = checks
        doc_cases["improved"] = block
        md.append(improvement_markdown(block, checks, main))
        md.append(keys_markdown(["Named improvement", "improved"], KEYS))
    items = claims(doc_cases, quick=quick)
    md.insert(intro_end, claims_markdown(items) + "\n"
              + keys_markdown(["Thesis claims"] + [v for v in CLAIM_VARIANTS
                                                   if v in doc_cases], KEYS))
    doc = write_metrics_json(out_dir / "metrics.json", "ch3", doc_cases, quick=quick,
                             claims=items)
    write_metrics_csv(out_dir / "metrics.csv", "ch3", doc_cases)
    text = "\n".join(md)
    atomic_write_text(out_dir / "tables.md", text)
    return doc
