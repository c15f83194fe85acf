"""Chapter 2 report: the per-observer summary tables, their keys and reading, and the
supplementary figures (velocity and disturbance estimates, step errors), from the runs the
jobs of :mod:`hydrobs.scenarios.ch2` return (the cases, observers and metrics are there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...scenarios import ch2 as sc


def summary_rows(body: dict, n: int) -> list[list]:
    """Compact per-observer rows: RMS/max over joints of the velocity and tau_d errors (after
    the transient), the slowest 5 % settling time and largest peak in the step window."""
    rows = []
    for name in sc.OBSERVERS:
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
QUICK_CONTAINS = (f"the disturbance step at t = {sc.T_STEP:g} s and its whole {sc.STEP_WINDOW:g} s "
                  f"step window (quick horizon {sc.T_END_QUICK:g} s instead of {sc.T_END:g} s)")


_FIG_KINDS = {"velocity": "velocity estimates against the truth",
              "tau_d": "torque-level disturbance estimates against the truth",
              "step_error": "disturbance estimation error around the torque step",
              "step_only": "response to the step alone (run minus twin without the step)"}


def figure_titles() -> dict:
    """{PNG file name: title} of every figure of the chapter. Chapter 2 of the thesis has no
    simulation and no figures: ours are numbered "Fig. 2-S<n>" (S: supplementary, ours)."""
    out, n = {}, 1
    for name in sc.CASES:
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


def _figures(fig_dir: Path, name: str, res, truth, case: sc.RobotCase, twin=None) -> None:
    from ..figures import distinct_styles, legend_outside, new_figure, save_figure
    titles = figure_titles()
    t = res.t
    n = truth["v"].shape[1]
    joints = [0, 1] if n <= 2 else [0, 1, 4]
    truth_style = dict(color="k", lw=2.0, alpha=0.5, zorder=1)
    # the two discontinuous observers chatter: draw them first and faint, so the smooth ones
    # stay visible on top; the smooth ones get their own line style and marker
    order = ("ESMO", "SMO") + tuple(o for o in sc.OBSERVERS if o not in ("ESMO", "SMO"))
    sty = distinct_styles(order)
    for k in ("ESMO", "SMO"):
        sty[k].update(alpha=0.35, marker="", zorder=1.5)
    size = (8.0, 0.8 + 2.2 * len(joints))
    for kind, tkey, unit in (("velocity", "v", "rad/s"), ("tau_d", "tau_d", "N m")):
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_{kind}.png"], size=size)
        for ax, j in zip(axes, joints):
            field_ = "v_hat" if kind == "velocity" else "tau_d_hat"
            for obs in order:
                ax.plot(t, res.logs[f"{sc.log_key(obs)}_{field_}"][:, j], label=obs, **sty[obs])
            ax.plot(t, truth[tkey][:, j], label="truth", **truth_style)
            ax.set_ylabel(f"joint {j + 1} [{unit}]")
        legend_outside(axes[0], fontsize=7)
        axes[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{name}_{kind}.png")
    if t[-1] > sc.T_STEP:
        m = (t >= sc.T_STEP - 0.05) & (t <= sc.T_STEP + sc.STEP_WINDOW)
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_step_error.png"],
                               size=size)
        lim = {}
        for ax, j in zip(axes, joints):
            for obs in order:
                e = res.logs[f"{sc.log_key(obs)}_tau_d_hat"][m, j] - truth["tau_d"][m, j]
                ax.plot(t[m], e, label=obs, **sty[obs])
                if obs not in ("ESMO", "SMO"):
                    lim[j] = max(lim.get(j, 0.0), float(np.abs(e).max()))
            band = 0.05 * abs(case.step[j])
            _clip_to_smooth(ax, lim.get(j, 0.0), band)
            ax.axhspan(-band, band, color="0.85", zorder=0, label="+-5 % of the step height")
            ax.axvline(sc.T_STEP, color="0.3", lw=0.8, ls="--", label=f"step at {sc.T_STEP:g} s")
            ax.set_ylabel(f"joint {j + 1} [N m]")
        legend_outside(axes[0], fontsize=7)
        axes[-1].set_xlabel("t [s]")
        save_figure(fig, fig_dir / f"{name}_step_error.png")
    if twin is not None and t[-1] > sc.T_STEP:
        fig, axes = new_figure(len(joints), 1, title=titles[f"{name}_step_only.png"],
                               size=size)
        lim = {}
        for ax, j in zip(axes, joints):
            for obs in order:
                ti, ei = sc.isolated_step_error(res, truth, twin[0], twin[1], obs)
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


def report(out_dir, results: dict, *, quick: bool = False) -> dict:
    """metrics.json, tables.md and figures from the jobs' runs (see
    :func:`~hydrobs.scenarios.ch2.jobs`)."""
    from .. import convergence
    from ...sim.metrics import health_entry
    from ..tables import (keys_markdown, load_metrics_json, markdown_table,
                          write_metrics_csv, write_metrics_json, write_tables_md)
    from ...robot import load_robot
    out_dir = Path(out_dir)
    cases_doc, notes = {}, {}
    for name in sc.CASES:
        case = sc.CASES[name]
        res, truth = results[name]["res"], results[name]["truth"]
        tw = results[f"{name}_nostep"]
        twin = (tw["res"], tw["truth"])
        nv = load_robot(case.robot).nv
        body = sc.case_metrics(res, truth, case, twin=twin)
        body["setup"] = {"robot": case.robot, "case": {k: getattr(case, k) for k in
                                                      case.__dataclass_fields__},
                         "omega": sc.OMEGA, "eta": sc.ETA, "eps": sc.EPS, "K_O": sc.K_O,
                         "levant_L": sc.LEVANT_L, "Kp": sc.KP, "Kd": sc.KD, "t_step": sc.T_STEP,
                         "step_window_s": sc.STEP_WINDOW, "t_transient": sc.T_TRANSIENT,
                         "t_end": float(res.t_final if hasattr(res, "t_final") else res.t[-1]),
                         "quick": quick, "status": res.status}
        body["thesis_note"] = ("chapter 2 of the thesis has no simulation: no thesis values")
        # one run serves every observer: its health is the case's (the heading carries the mark)
        body["health"] = {name: results[name].get("health") or health_entry(res),
                          f"{name}_nostep": tw.get("health") or health_entry(tw["res"])}
        cases_doc[name] = body
        notes[name] = ("Summary (max over joints; errors after the transient, t >= "
                       f"{sc.T_TRANSIENT} s):\n\n"
                       + markdown_table(SUMMARY_HEADERS, summary_rows(body, nv))
                       + "\n" + keys_markdown(sc.OBSERVERS, KEYS)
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
