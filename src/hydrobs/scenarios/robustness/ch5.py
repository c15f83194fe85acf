"""Robustness to real sensors: the chapter-5 contouring controllers' prescribed bound under
quantized and delayed joint encoders.

The thesis's BLF controller promises ``|eps_n(t)| < k_n(t)`` at every instant on exact,
instantaneous joint angles. Its only sensors are the joint encoders (the plant measures "q"
only; velocities come from the ESO or, for DCC, a filtered difference). This study asks how
much encoder resolution and measurement delay the promise survives, and where it breaks, by
how much and when.

Setting (chapter 5's cases, :mod:`hydrobs.scenarios.ch5`, on a short horizon that still holds
the load step at 2.5 s and the smallest margin after it): the same plants, references, start
(eps_n(0) = -20 mm), Table 5-3 gains, ESO 200 rad/s, 1 kHz control, RK4 at 1e-4 s, run to
:data:`T_END` s. The joint angles pass through :meth:`hydrobs.sim.Sensor.encoder` of ``bits``
bits with a transport delay of ``delay`` whole controller periods (1 ms each); nothing else
changes.

Controllers: the proposed ESO + BLF controller, and for comparison ESO-DCC (the same ESO, no
barrier) and DCC (no observer: filtered-difference velocities).

Margin: ``k_n(t) - |eps_n(t)|`` at every controller sample, as chapter 5 reports it, but from
the TRUE tip (the plant's recorded tip pose against the reference): the controller's own
logged margin is computed on the sensed angles and is reported beside it (``sensed``). A
run violates the bound where the true margin is <= 0: the study gives the smallest margin
(negative: the largest excursion beyond the bound), the time of the first violation and the
number of samples outside. A run that diverges ends early (``status``); its margin is over the
samples it has. Outputs (``hydrobs reproduce ch5 --robustness``):
``<out>/ch5/robustness/ch5_robustness.json`` and ``.csv`` (one row per case, controller,
encoder, delay), ``README.md`` and ``ch5_<case>_margin.png``.
"""

from __future__ import annotations

import numpy as np

from .. import ch5
from . import study_in_process

ENCODER_BITS = (12, 14, 17, 20)
DELAYS = (0, 1, 2, 5)
CONTROLLERS = ("Proposed controller", "ESO-DCC", "DCC")
CASES = ("case1", "case2")
T_END = 3.0
QUICK = {"bits": (12, 17), "delays": (0, 2), "controllers": ("Proposed controller", "ESO-DCC"),
         "cases": ("case1",), "t_end": 2.7}
SEED = 2026
#: row fields (the CSV's columns)
FIELDS = ("case", "controller", "bits", "delay", "status", "t_last_s", "min_margin_mm",
          "t_min_margin_s", "violated", "first_violation_s", "n_samples_outside",
          "min_margin_sensed_mm")
#: estimated wall time per simulated second of one run [s]
COST_PER_SIM_S = 1.8


def _grid(quick: bool) -> dict:
    if quick:
        return dict(QUICK)
    return {"bits": ENCODER_BITS, "delays": DELAYS, "controllers": CONTROLLERS,
            "cases": CASES, "t_end": T_END}


def sensors_for(bits: int, delay: int):
    """The encoder set of one grid point (seeded; no noise, so nothing is drawn)."""
    from ...sim import Sensor, SensorSet
    return SensorSet({"q": Sensor.encoder(bits, delay=delay)}, seed=SEED)


def true_margin(setup, res) -> np.ndarray:
    """``k_n(t) - |eps_n(t)|`` [m] per controller sample, eps_n from the plant's true tip
    ``res.truth["r"]`` against the reference ``res.logs["r_d"]`` (eq. 5.13)."""
    from ...control.task_frame import TaskFrame
    T = TaskFrame(setup.case.theta).T
    e = np.asarray(res.logs["r_d"]) - np.asarray(res.truth["r"])
    eps_n = e @ T[0]
    return np.asarray(res.logs["k_n"]) - np.abs(eps_n)


def margin_metrics(setup, res) -> dict:
    """The study's margin figures of one run (module docstring)."""
    t = res.t
    with np.errstate(all="ignore"):
        m = true_margin(setup, res)
        ms = np.asarray(res.logs["margin"])
    fin = np.isfinite(m)
    out = {"status": res.status, "t_last_s": float(t[-1])}
    if not fin.any():
        return dict(out, min_margin_mm=None, t_min_margin_s=None, violated=True,
                    first_violation_s=float(t[0]), n_samples_outside=int(len(t)),
                    min_margin_sensed_mm=None)
    mm = np.where(fin, m, -np.inf)
    i = int(np.argmin(mm))
    bad = np.flatnonzero(~(m > 0.0))          # <= 0 or non-finite
    sfin = np.isfinite(ms)
    return dict(out, min_margin_mm=float(m[i] * 1e3) if fin[i] else None,
                t_min_margin_s=float(t[i]), violated=bool(bad.size),
                first_violation_s=float(t[bad[0]]) if bad.size else None,
                n_samples_outside=int(bad.size),
                min_margin_sensed_mm=float(ms[sfin].min() * 1e3) if sfin.any() else None)


def _rows_for(case: str, controller: str, bits: int, delays, t_end: float,
              progress=None) -> list:
    """The rows of one case, controller and encoder, every delay of the grid."""
    setup = ch5.build_case(case, t_end=t_end)
    rows = []
    for i, dl in enumerate(delays):
        res = ch5.run_one(setup, controller, t_end=t_end, sensors=sensors_for(bits, dl),
                          label=f"robust {controller} {bits}b d{dl}")
        rows.append({"case": case, "controller": controller, "bits": int(bits),
                     "delay": int(dl), **margin_metrics(setup, res)})
        if progress is not None:
            progress(i + 1, len(delays))
    return rows


def _setting_job(ctx, *, case: str, controller: str, bits: int, delays: tuple,
                 t_end: float) -> list:
    return _rows_for(case, controller, bits, delays, t_end,
                     progress=lambda i, n: ctx.progress(i * t_end, n * t_end))


def jobs(quick: bool = False) -> list:
    """One job per case, controller and encoder resolution (every delay inside), after
    chapter 5's kernel-compiling job."""
    from ...runner import Job
    g = _grid(quick)
    n = len(g["delays"])
    return [Job(f"robustness-{c}-{ch5.slug(ctrl)}-{b}bit", _setting_job,
                kwargs={"case": c, "controller": ctrl, "bits": b, "delays": tuple(g["delays"]),
                        "t_end": g["t_end"]},
                deps=(ch5.COMPILE_JOB,), cost=COST_PER_SIM_S * g["t_end"] * n,
                t_end=g["t_end"] * n)
            for c in g["cases"] for ctrl in g["controllers"] for b in g["bits"]]


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for,
                            "hydrobs.report.chapters.robustness.ch5:report", out_dir,
                            quick=quick)


