"""Robustness to real sensors: the chapter-4 admittance controllers under noisy load cells and
quantized joint encoders.

The thesis's controllers are force-sensorless for the *contact* force (no foot force sensor:
F_c_hat = J^-T M x4_hat, eq. 4.12), but the proposed controller and ESOLCC drive their
mismatched observer with the cylinder load cells' force ``F`` (eq. 4.2: ``J_a^T F``) and use
``x3 - F`` (the measured cylinder friction) in alpha2; ESOC has no load cells and uses the
force ``x3`` from the chamber pressures instead. Every controller reads the joint angles ``q``
(encoders) and the pressures (the matched observer, eq. 4.11). So the sensors the design
depends on are the encoders and, for the load-cell controllers, the load cells: this study
varies those two and keeps the pressures ideal (they are common to all three controllers).

Setting (chapter 4's case 1 with the mirrored force, :mod:`hydrobs.scenarios.ch4`, on a short
horizon that still holds both force steps): F_c = [-10, +10] N on the foot from
:data:`T_ON` to :data:`T_OFF`, run to :data:`T_END` (full) / :data:`QUICK` (quick), the
thesis's gains, 1 kHz control, RK4 at 1e-4 s, cylinder friction and leakage as in chapter 4.
The joint angles pass through :meth:`hydrobs.sim.Sensor.encoder` of ``bits`` bits, the load
cells through :meth:`hydrobs.sim.Sensor.load_cell` (+-5 kN, 16-bit ADC, step 0.15 N) with
white noise of ``lc_noise_N`` std (seeded, :data:`SEED`), from
:func:`hydrobs.scenarios.robustness.leg_sensors`.

Controllers: "Proposed-eta5" (ESMO + load cells with eta = 5, the working variant of the
proposed controller: with the thesis's eta = 1 the ESMO loses sliding at the 10 N step and the
loop diverges even with ideal sensors, see :mod:`hydrobs.scenarios.ch4`), "ESOLCC" (ESO + load
cells), and "ESOC" (no load cells: only the encoder axis of the grid applies).

Metrics (window t >= :data:`T_FROM`, the larger of the two axes): contact-force estimation
error F_c_hat - F_c, RMS over the window and over the late contact (``T_ON + 0.5`` s to
``T_OFF``: after the estimate's step transient, so mostly what the sensors add), and its
peak; admittance error ``p - p_ideal`` (p_ideal: the admittance filter driven by the true
force, as chapter 4 reports it), max and RMS over the window and RMS over the late contact
[mm]. Outputs (``hydrobs reproduce ch4 --robustness``):
``<out>/ch4/robustness/ch4_robustness.json`` and ``.csv`` (one row per controller, encoder
and load-cell noise), ``README.md`` and ``ch4_robustness.png``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import ch4
from . import fmt, leg_sensors, study_in_process, write_study

ENCODER_BITS = (12, 14, 17, 20)
LC_NOISE_N = (0.0, 1.0, 5.0, 20.0)
CONTROLLERS = ("Proposed-eta5", "ESOLCC", "ESOC")
#: controllers that read the load cells (the noise axis applies to them only)
LOAD_CELL_CONTROLLERS = ("Proposed-eta5", "ESOLCC")
#: force steps and horizon [s] of the study's case (case 1, mirrored force, shortened)
T_ON, T_OFF, T_END = 0.5, 2.0, 2.8
T_FROM = 0.1
QUICK = {"bits": (12, 17), "noise": (0.0, 20.0), "controllers": ("Proposed-eta5", "ESOC"),
         "t_on": 0.3, "t_off": 1.0, "t_end": 1.4}
SEED = 2026
#: row fields (the CSV's columns)
FIELDS = ("controller", "load_cells", "bits", "lc_noise_N", "status", "t_last_s",
          "force_rms_N", "force_rms_contact_N", "force_peak_N", "adm_max_mm", "adm_rms_mm",
          "adm_rms_contact_mm")
#: estimated wall time per simulated second of one run [s]
COST_PER_SIM_S = 1.3


def _grid(quick: bool) -> dict:
    if quick:
        return dict(QUICK)
    return {"bits": ENCODER_BITS, "noise": LC_NOISE_N, "controllers": CONTROLLERS,
            "t_on": T_ON, "t_off": T_OFF, "t_end": T_END}


def study_case(t_on: float = T_ON, t_off: float = T_OFF, t_end: float = T_END) -> "ch4.Ch4Case":
    """Chapter 4's case 1 (mirrored force) with the force steps at ``t_on``/``t_off`` and the
    horizon ``t_end`` [s]."""
    import dataclasses
    from ...errors import ParameterError
    if not 0.0 < t_on < t_off < t_end:
        raise ParameterError(f"force window [{t_on:g}, {t_off:g}] s and horizon {t_end:g} s: "
                             "need 0 < t_on < t_off < t_end")
    base = ch4.build_case("case1m", quick=True)
    F = tuple(-f for f in ch4.CASE1_FORCE)
    steps = tuple((t_on, F[i], i) for i in range(2)) + tuple((t_off, -F[i], i)
                                                             for i in range(2))
    return dataclasses.replace(base, t_end=t_end, window=(T_FROM, t_end),
                               foot_force=ch4.StepForce(F, t_on, t_off), steps=steps,
                               meta=dict(base.meta, t_on=t_on, t_off=t_off,
                                         robustness_study=True))


def sensors_for(controller: str, bits: int, lc_noise: float):
    """The sensor set of one grid point: the encoder on ``q`` and, for the load-cell
    controllers, the load cell on ``F`` (pressures ideal)."""
    if controller in LOAD_CELL_CONTROLLERS:
        return leg_sensors(SEED, encoder_bits=bits, load_cell_noise=lc_noise, keys=("q", "F"))
    return leg_sensors(SEED, encoder_bits=bits, keys=("q",))


def run_metrics(case, res) -> dict:
    """The study's metrics of one run (module docstring; None where the run has no sample)."""
    t = res.t
    F = ch4.true_contact_force(res)
    err = np.asarray(res.logs["F_c_hat"]) - F
    adm = ch4.error_signals(res)["admittance"]
    m = t >= T_FROM
    mc = (t >= case.meta["t_on"] + 0.5) & (t < case.meta["t_off"])
    out = {"status": res.status, "t_last_s": float(t[-1])}

    def rms(e, sel):
        return float(np.max(np.sqrt(np.mean(e[sel] ** 2, axis=0)))) if sel.any() else None

    with np.errstate(all="ignore"):
        out["force_rms_N"] = rms(err, m)
        out["force_rms_contact_N"] = rms(err, mc)
        out["force_peak_N"] = float(np.max(np.abs(err[m]))) if m.any() else None
        out["adm_max_mm"] = float(np.max(np.abs(adm[m]))) / 1e-3 if m.any() else None
        out["adm_rms_mm"] = rms(adm, m) / 1e-3 if m.any() else None
        out["adm_rms_contact_mm"] = rms(adm, mc) / 1e-3 if mc.any() else None
    for k, v in list(out.items()):
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
    return out


def _rows_for(controller: str, bits: int, noises, t_on: float, t_off: float, t_end: float,
              progress=None) -> list:
    """The rows of one controller and encoder, every load-cell noise level of the grid (one
    run for ESOC, which reads no load cell)."""
    import hydrobs
    from ...actuators.presets import hyq_actuators
    case = study_case(t_on, t_off, t_end)
    robot, act = hydrobs.load_robot("hyq_leg"), hyq_actuators(4)
    lc = controller in LOAD_CELL_CONTROLLERS
    levels = list(noises) if lc else [None]
    rows = []
    for i, noise in enumerate(levels):
        res = ch4.run_one(case, controller, robot=robot, actuators=act,
                          sensors=sensors_for(controller, bits, noise or 0.0))
        rows.append({"controller": controller, "load_cells": lc, "bits": int(bits),
                     "lc_noise_N": noise, **run_metrics(case, res)})
        if progress is not None:
            progress(i + 1, len(levels))
    return rows


def _setting_job(ctx, *, controller: str, bits: int, noises: tuple, t_on: float, t_off: float,
                 t_end: float) -> list:
    return _rows_for(controller, bits, noises, t_on, t_off, t_end,
                     progress=lambda i, n: ctx.progress(i * t_end, n * t_end))


def jobs(quick: bool = False) -> list:
    """One job per controller and encoder resolution (every load-cell noise level inside),
    after chapter 4's kernel-compiling job."""
    from ...runner import Job
    g = _grid(quick)
    out = []
    for c in g["controllers"]:
        n = len(g["noise"]) if c in LOAD_CELL_CONTROLLERS else 1
        for b in g["bits"]:
            out.append(Job(f"robustness-{ch4.slug(c)}-{b}bit", _setting_job,
                           kwargs={"controller": c, "bits": b, "noises": tuple(g["noise"]),
                                   "t_on": g["t_on"], "t_off": g["t_off"], "t_end": g["t_end"]},
                           deps=(ch4.COMPILE_JOB,), cost=COST_PER_SIM_S * g["t_end"] * n,
                           t_end=g["t_end"] * n))
    return out


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch4_robustness.{json,csv}``, ``d/ch4_robustness.png`` and ``d/README.md``."""
    g = _grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch4 robustness to load-cell noise and encoder resolution",
           "quick": bool(quick), "t_on_s": g["t_on"], "t_off_s": g["t_off"],
           "t_end_s": g["t_end"], "t_from_s": T_FROM, "seed": SEED,
           "bits": list(g["bits"]), "lc_noise_N": list(g["noise"]),
           "controllers": list(g["controllers"])}
    doc["headline"] = headline(rows)
    write_study(d, "ch4_robustness", doc, rows)
    figures(doc, rows, Path(d))
    _markdown(doc, rows, Path(d))
    return doc


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for, report, out_dir, quick=quick)


def _lookup(rows, controller, bits, noise):
    return next((r for r in rows if r["controller"] == controller and r["bits"] == bits
                 and (r["lc_noise_N"] == noise or not r["load_cells"])), None)


def headline(rows) -> str:
    """One line: per controller, the contact-force RMS error and the maximum admittance error
    with the finest sensors of the grid (finest encoder, least load-cell noise) and the worst
    setting of the grid for each (with that setting); runs that did not complete, counted."""
    parts = []
    for c in CONTROLLERS:
        rs = [r for r in rows if r["controller"] == c]
        if not rs:
            continue
        base = min(rs, key=lambda r: (-r["bits"], r["lc_noise_N"] or 0.0))
        s = f"{c}" + ("" if base["load_cells"] else " (no load cells)") + ": "
        items = []
        for key, what, unit in (("force_rms_N", "contact-force RMS error", "N"),
                                ("adm_max_mm", "max p - p_ideal", "mm")):
            done = [r for r in rs if r[key] is not None]
            if not done or base[key] is None:
                continue
            w = max(done, key=lambda r: r[key])
            at = f"{w['bits']} bits" + ("" if w["lc_noise_N"] is None else
                                        f", {w['lc_noise_N']:g} N noise")
            items.append(f"{what} {fmt(base[key])} {unit} with the finest sensors, at most "
                         f"{fmt(w[key])} {unit} ({at})")
        s += "; ".join(items)
        bad = [r for r in rs if r["status"] != "completed"]
        if bad:
            s += f"; {len(bad)} of {len(rs)} runs did not complete"
        parts.append(s)
    return " | ".join(parts) if parts else "no rows"


def _markdown(doc: dict, rows, d: Path) -> None:
    from ...report.tables import markdown_table
    from ...sim.result import atomic_write
    lines = ["# Chapter 4: admittance control under real load cells and encoders "
             "(beyond the thesis)", ""]
    if doc["quick"]:
        lines += [f"**Quick mode**: a reduced grid and a {doc['t_end_s']:g} s horizon (force "
                  f"on at {doc['t_on_s']:g} s, off at {doc['t_off_s']:g} s); run without "
                  "--quick for the study.", ""]
    lines += [__doc__.split("\n\n")[1].replace("\n", " "), "",
              f"Case 1 (mirrored force), F_c on from {doc['t_on_s']:g} s to "
              f"{doc['t_off_s']:g} s, horizon {doc['t_end_s']:g} s; errors over t >= "
              f"{doc['t_from_s']:g} s, the larger axis; 'late contact' from "
              f"{doc['t_on_s'] + 0.5:g} s to {doc['t_off_s']:g} s (the force estimate has "
              "settled; the admittance response is still settling); pressures ideal; seed "
              f"{doc['seed']}.", ""]
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    rs = sorted(rows, key=lambda r: (order.get(r["controller"], 99), -r["bits"],
                                     r["lc_noise_N"] or 0.0))
    table = [[r["controller"], "yes" if r["load_cells"] else "no", r["bits"],
              "–" if r["lc_noise_N"] is None else f"{r['lc_noise_N']:g}", r["status"],
              fmt(r["force_rms_N"]), fmt(r["force_rms_contact_N"]), fmt(r["force_peak_N"]),
              fmt(r["adm_max_mm"]), fmt(r["adm_rms_mm"]), fmt(r["adm_rms_contact_mm"])]
             for r in rs]
    lines.append(markdown_table(["controller", "load cells", "encoder [bits]",
                                 "load-cell noise std [N]", "status", "F_c error RMS [N]",
                                 "F_c error RMS, late contact [N]", "F_c error peak [N]",
                                 "max p - p_ideal [mm]", "RMS p - p_ideal [mm]",
                                 "RMS p - p_ideal, late contact [mm]"], table))
    lines += ["", f"Headline: {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write(d / "README.md", lambda f: f.write(text.encode("utf-8")))


def figures(doc: dict, rows, d: Path) -> None:
    """``ch4_robustness.png``: the contact-force error (RMS over the late contact and over
    the window) and the maximum admittance error against the load-cell noise (one line per
    load-cell controller and encoder) and against the encoder resolution (noise-free load
    cells; ESOC without)."""
    from ...report.figures import _pyplot, save_figure
    plt = _pyplot()
    panels = (("force_rms_contact_N", "F_c error RMS, late contact [N]"),
              ("force_rms_N", "F_c error RMS, whole window [N]"),
              ("adm_max_mm", "max |p - p_ideal| [mm]"))
    fig, axs = plt.subplots(len(panels), 2, figsize=(12, 3.4 * len(panels)))
    bits = sorted({r["bits"] for r in rows})
    styles = {"Proposed-eta5": "-", "ESOLCC": "--", "ESOC": ":"}
    for i, (key, ylab) in enumerate(panels):
        ax = axs[i, 0]
        for c in LOAD_CELL_CONTROLLERS:
            for bi, b in enumerate(bits):
                pts = sorted((r["lc_noise_N"], r[key]) for r in rows if r["controller"] == c
                             and r["bits"] == b and r[key] is not None)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], styles[c],
                            marker="o", color=f"C{bi}", label=f"{c}, {b} bits")
        ax.set_xlabel("load-cell noise std [N]")
        ax.set_ylabel(ylab)
        ax.legend(fontsize=7)
        ax = axs[i, 1]
        for c in CONTROLLERS:
            pts = sorted((r["bits"], r[key]) for r in rows if r["controller"] == c
                         and (r["lc_noise_N"] in (0.0, None)) and r[key] is not None)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], styles[c], marker="s",
                        color="k" if c == "ESOC" else ("C3" if c == "ESOLCC" else "C0"),
                        label=c + (" (no load cells)" if c == "ESOC" else
                                   ", noise-free load cells"))
        ax.set_xlabel("encoder resolution [bits]")
        ax.set_xticks(bits)
        ax.set_ylabel(ylab)
        ax.legend(fontsize=7)
    fig.suptitle("Chapter 4 admittance control under real load cells and encoders (beyond the "
                 "thesis)" + (" [quick]" if doc["quick"] else ""))
    save_figure(fig, d / "ch4_robustness.png", dpi=110)
