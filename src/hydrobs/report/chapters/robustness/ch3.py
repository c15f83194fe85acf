"""Report of the chapter-3 robustness study (:mod:`hydrobs.scenarios.robustness.ch3`): the
detection and tracking tables, their figures, the summary and the headline, from the study's
rows."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ....scenarios import ch3
from ....scenarios.robustness import ch3 as _study
from . import write_study


def _sort_rows(rows: list[dict]) -> list[dict]:
    det = [r for r in rows if r["kind"] == "detection"]
    trk = [r for r in rows if r["kind"] == "tracking"]
    order = {"perfect": 0, "pressure": 1, "realistic": 2}
    det.sort(key=lambda r: (order[r["sensors"]], r["noise_bar"] if r["noise_bar"] is not None
                            else math.inf, abs(r["bias_bar"] or 0.0), -(r["bias_bar"] or 0.0),
                            r["thresholds"] != "recalibrated"))
    trk.sort(key=lambda r: (order[r["sensors"]], ch3.CONTROLLERS.index(r["controller"])))
    return det + trk


def _setting_label(r: dict) -> str:
    if r["sensors"] == "perfect":
        return "perfect"
    if r["sensors"] == "realistic":
        return "realistic set"
    parts = []
    if r["noise_bar"]:
        parts.append(f"noise {r['noise_bar']:g} bar")
    if r["bias_bar"]:
        parts.append(f"bias {r['bias_bar']:+g} bar")
    return ", ".join(parts) or "perfect"


def summary(rows: list[dict]) -> dict:
    """Facts the README states, computed from the rows (and tested)."""
    det = [r for r in rows if r["kind"] == "detection"]
    recal = [r for r in det if r["thresholds"] == "recalibrated"]
    perf = [r for r in det if r["thresholds"] == "perfect-sensor"]

    def fa(r):
        return r["false_alarm_1"] or r["false_alarm_2"]

    def detected(r):
        return r["delay_1_s"] is not None and r["delay_2_s"] is not None
    return {
        "recalibrated_false_alarms": [_setting_label(r) for r in recal if fa(r)],
        "recalibrated_missed": [_setting_label(r) for r in recal if not fa(r)
                                and not detected(r)],
        "perfect_threshold_false_alarms": [_setting_label(r) for r in perf if fa(r)],
        "perfect_threshold_clean": [_setting_label(r) for r in perf if not fa(r)],
        "max_recalibrated_delay_s": max((max(r["delay_1_s"], r["delay_2_s"]) for r in recal
                                         if detected(r)), default=None),
    }


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch3_robustness.{json,csv}``, the two figures and ``d/README.md`` from the jobs'
    rows (the calibration jobs' thresholds are in the rows)."""
    g = _study._grid(quick)
    rows = _sort_rows([r for v in results.values() if isinstance(v, list) for r in v])
    case = g["case"]
    doc = {"study": "ch3 robustness to pressure-sensor noise and bias and to the realistic "
                    "sensor set", "quick": bool(quick), "case": case.name,
           "t_end_s": case.t_end, "fault_onsets_s": list(case.onsets),
           "windows_s": {k: list(v) for k, v in case.windows.items()},
           "calibration_t_s": g["calibration_t"], "seed": _study.SEED, "cal_seed": _study.CAL_SEED,
           "settings_bar": [list(s) for s in g["settings"]],
           "summary": summary(rows)}
    doc["headline"] = headline(rows)
    d = Path(d)
    write_study(d, "ch3_robustness", doc, rows)
    figures(rows, d, quick=quick)
    _markdown(doc, rows, d)
    return doc


def _f(v, fmt=".3f", none="–"):
    return none if v is None else format(v, fmt)


def _pct(v):
    return "–" if v is None else f"{100 * v:.1f}"


def headline(rows: list[dict]) -> str:
    """One line: detection at 0.3 bar noise (recalibrated vs perfect-sensor thresholds) and
    the FTC's knee RMSE under the realistic set against perfect sensors."""
    det = {(r["sensors"], r["noise_bar"], r["bias_bar"], r["thresholds"]): r
           for r in rows if r["kind"] == "detection"}
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    parts = []
    r = det.get(("pressure", 0.3, 0.0, "recalibrated"))
    if r is not None:
        fa = r["false_alarm_1"] or r["false_alarm_2"]
        parts.append("with 0.3 bar pressure noise and recalibrated thresholds the FTC "
                     + ("raises a false alarm" if fa else
                        f"detects both faults within {max(r['delay_1_s'], r['delay_2_s']):.3f} s"
                        if r["delay_1_s"] is not None and r["delay_2_s"] is not None
                        else "misses a fault")
                     + (", no false alarm" if not fa else "")
                     + f", identification error {100 * r['id_error_1']:.1f} % / "
                     f"{100 * r['id_error_2']:.1f} % (C_t1 / C_t2, mean over the faulty window)")
    s = summary(rows)
    if s["perfect_threshold_false_alarms"]:
        parts.append("the perfect-sensor thresholds raise false alarms with "
                     + ", ".join(s["perfect_threshold_false_alarms"])
                     + (" (none with " + ", ".join(s["perfect_threshold_clean"]) + ")"
                        if s["perfect_threshold_clean"] else "")
                     + ", the recalibrated ones "
                     + ("with " + ", ".join(s["recalibrated_false_alarms"])
                        if s["recalibrated_false_alarms"] else "never"))
    f, p = trk.get(("realistic", "FTC")), trk.get(("perfect", "FTC"))
    if f is not None and p is not None:
        parts.append(f"FTC knee RMSE under the realistic sensors "
                     f"{f['rmse_joint2_healthy']:.3f} / {f['rmse_joint2_faulty']:.3f} deg "
                     f"(healthy / faulty) vs {p['rmse_joint2_healthy']:.3f} / "
                     f"{p['rmse_joint2_faulty']:.3f} perfect")
    return "; ".join(parts)


def _markdown(doc: dict, rows: list[dict], d: Path) -> None:
    from ...tables import markdown_table, quick_banner
    from ....sim.result import atomic_write_text
    lines = ["# Chapter 3: fault-tolerant control under real sensors (beyond the thesis)", ""]
    if doc["quick"]:
        lines += [quick_banner(ch3.QUICK_CONTAINS), "The quick grid is reduced to the settings "
                  "of the detection table below; run without --quick for the study.", ""]
    import re
    paras = [re.sub(r":\w+:`~?([^`]*)`", r"`\1`", p).replace("``", "`")
             for p in _study.__doc__.split("\n\n")[1:5]]
    for p in paras:
        lines += [p if p.startswith("- ") else p.replace("\n", " "), ""]
    lines += [f"Case: {doc['t_end_s']:g} s, fault onsets {doc['fault_onsets_s']} s, windows "
              f"{doc['windows_s']} s; calibration runs {doc['calibration_t_s']:g} s; seeds: test "
              f"runs {doc['seed']}, calibration runs {doc['cal_seed']}.", ""]
    lines += ["## Detection and identification", "",
              "Delay [s] from the onset to the first detection; FA = false alarm (detection "
              "before the onset, the delay is then undefined); identification error = mean "
              "relative error of C_hat over the faulty window [%].", ""]
    det = [r for r in rows if r["kind"] == "detection"]
    lines.append(markdown_table(
        ["sensors", "thresholds", "rho_1 [N/s]", "rho_2 [N/s]", "delay 1 [s]", "delay 2 [s]",
         "false alarm 1", "false alarm 2", "id. error 1 [%]", "id. error 2 [%]"],
        [[_setting_label(r), r["thresholds"], f"{r['rho_1']:.0f}", f"{r['rho_2']:.0f}",
          _f(r["delay_1_s"]), _f(r["delay_2_s"]), "FA" if r["false_alarm_1"] else "no",
          "FA" if r["false_alarm_2"] else "no", _pct(r["id_error_1"]), _pct(r["id_error_2"])]
         for r in det]))
    s = doc["summary"]
    lines += ["", "Recalibrated thresholds: false alarms with "
              f"{', '.join(s['recalibrated_false_alarms']) or 'no setting'}; a fault missed with "
              f"{', '.join(s['recalibrated_missed']) or 'no setting'}; longest delay "
              f"{_f(s['max_recalibrated_delay_s'])} s. Perfect-sensor thresholds on the same "
              f"sensors: false alarms with "
              f"{', '.join(s['perfect_threshold_false_alarms']) or 'no setting'}.", ""]
    lines += ["## Tracking RMSE [deg] of the true joint angles", "",
              f"The faulty window ends {doc['windows_s']['faulty'][1] - doc['fault_onsets_s'][1]:g}"
              " s after the second onset: the identified leakages are still converging (the "
              "identification error above), so this table compares sensors, not controllers "
              "(the chapter's 100 s table run is where the thesis's ranking is checked).", ""]
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    cols = ["rmse_joint1_healthy", "rmse_joint1_faulty", "rmse_joint2_healthy",
            "rmse_joint2_faulty"]
    body = []
    for c in ch3.CONTROLLERS:
        for s_ in ("perfect", "realistic"):
            r = trk.get((s_, c))
            if r is not None:
                body.append([c, s_] + [f"{r[k]:.4f}" for k in cols])
    lines.append(markdown_table(["controller", "sensors", "joint 1 healthy", "joint 1 faulty",
                                 "joint 2 healthy", "joint 2 faulty"], body))
    lines += ["", f"Headline: {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write_text(d / "README.md", text)


def figures(rows: list[dict], d: Path, *, quick: bool = False) -> list[str]:
    """``ch3_robustness_detection.png`` (thresholds, delays with false alarms marked,
    identification error per setting) and ``ch3_robustness_tracking.png`` (RMSE bars)."""
    from ...figures import _pyplot, save_figure
    plt = _pyplot()
    q = " [quick]" if quick else ""
    written = []
    det = [r for r in rows if r["kind"] == "detection"]
    labels = list(dict.fromkeys(_setting_label(r) for r in det))
    x = {lab: i for i, lab in enumerate(labels)}
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    styles = {"recalibrated": dict(color="C0", marker="o"),
              "perfect-sensor": dict(color="C3", marker="s")}
    for thr, st in styles.items():
        rs = [r for r in det if r["thresholds"] == thr]
        if not rs:
            continue
        for i, (mk, off) in enumerate(((st["marker"], -0.08), ("^", 0.08))):
            xs = [x[_setting_label(r)] + off for r in rs]
            axes[0].plot(xs, [r[f"rho_{i + 1}"] for r in rs], ls="none", marker=mk,
                         color=st["color"], label=f"rho_{i + 1}, {thr}")
            delays = [r[f"delay_{i + 1}_s"] for r in rs]
            axes[1].plot([a for a, v in zip(xs, delays) if v is not None],
                         [v for v in delays if v is not None], ls="none", marker=mk,
                         color=st["color"], label=f"fault {i + 1}, {thr} thresholds")
            fa = [a for a, r in zip(xs, rs) if r[f"false_alarm_{i + 1}"]]
            if fa:
                axes[1].plot(fa, [0.0] * len(fa), ls="none", marker="x", ms=10,
                             color=st["color"], label=f"fault {i + 1}: false alarm, {thr}")
            axes[2].plot(xs, [100 * r[f"id_error_{i + 1}"] for r in rs], ls="none", marker=mk,
                         color=st["color"], label=f"C_t{i + 1}, {thr} thresholds")
    axes[0].set_ylabel("threshold rho [N/s]")
    axes[1].set_ylabel("detection delay [s]\n(x at 0: false alarm)")
    axes[2].set_ylabel("identification error\n(mean, faulty window) [%]")
    axes[2].set_xticks(range(len(labels)))
    axes[2].set_xticklabels(labels, rotation=25, ha="right")
    axes[2].set_xlabel("pressure sensors (rows of the detection table)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7)
    fig.suptitle("Chapter 3 FTC: fault detection under pressure-sensor noise and bias "
                 f"(beyond the thesis){q}")
    written.append(str(save_figure(fig, d / "ch3_robustness_detection.png", dpi=110)))
    trk = {(r["sensors"], r["controller"]): r for r in rows if r["kind"] == "tracking"}
    cols = [("rmse_joint1_healthy", "joint 1 healthy"), ("rmse_joint1_faulty", "joint 1 faulty"),
            ("rmse_joint2_healthy", "joint 2 healthy"), ("rmse_joint2_faulty", "joint 2 faulty")]
    fig, axes = plt.subplots(1, 4, figsize=(13, 4))
    w = 0.38
    for ax, (k, title) in zip(axes, cols):
        for i, s_ in enumerate(("perfect", "realistic")):
            vals = [trk[(s_, c)][k] if (s_, c) in trk else np.nan for c in ch3.CONTROLLERS]
            ax.bar(np.arange(3) + (i - 0.5) * w, vals, w, color=f"C{i}",
                   label=f"{s_} sensors")
        ax.set_xticks(range(3))
        ax.set_xticklabels(ch3.CONTROLLERS)
        ax.set_title(title)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("RMSE of the true joint angle [deg]")
    axes[-1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8)
    fig.suptitle("Chapter 3: tracking under the realistic leg sensors vs perfect sensors "
                 f"(beyond the thesis){q}")
    written.append(str(save_figure(fig, d / "ch3_robustness_tracking.png", dpi=110)))
    return written
