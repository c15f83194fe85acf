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

import numpy as np

from .. import ch4
from . import leg_sensors, study_in_process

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
    from ...timesignals import Onset
    if not 0.0 < t_on < t_off < t_end:
        raise ParameterError(f"force window [{t_on:g}, {t_off:g}] s and horizon {t_end:g} s: "
                             "need 0 < t_on < t_off < t_end")
    base = ch4.build_case("case1m", quick=True)
    F = tuple(-f for f in ch4.CASE1_FORCE)
    steps = tuple((t_on, F[i], i) for i in range(2)) + tuple((t_off, -F[i], i)
                                                             for i in range(2))
    return dataclasses.replace(base, t_end=t_end, window=(T_FROM, t_end),
                               foot_force=Onset(F, t_on=t_on, t_off=t_off), steps=steps,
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


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for,
                            "hydrobs.report.chapters.robustness.ch4:report", out_dir,
                            quick=quick)


