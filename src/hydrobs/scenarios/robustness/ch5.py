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

from pathlib import Path

import numpy as np

from .. import ch5
from . import fmt, study_in_process, write_study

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


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch5_robustness.{json,csv}``, ``d/ch5_<case>_margin.png`` and ``d/README.md``."""
    g = _grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch5 prescribed bound under encoder resolution and measurement delay",
           "quick": bool(quick), "t_end_s": g["t_end"], "seed": SEED, "bits": list(g["bits"]),
           "delays_periods": list(g["delays"]), "dt_ctrl_s": 1e-3,
           "controllers": list(g["controllers"]), "cases": list(g["cases"]),
           "limits": robust_limits(rows)}
    doc["headline"] = headline(rows)
    write_study(d, "ch5_robustness", doc, rows)
    figures(doc, rows, Path(d))
    _markdown(doc, rows, Path(d))
    return doc


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for, report, out_dir, quick=quick)


def robust_limits(rows) -> list[dict]:
    """Per case and controller: the coarsest encoder that keeps the bound without delay, the
    largest delay that keeps it at the finest encoder, and every violating setting."""
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        for ctrl in dict.fromkeys(r["controller"] for r in rows if r["case"] == case):
            rs = [r for r in rows if r["case"] == case and r["controller"] == ctrl]
            bits = sorted({r["bits"] for r in rs})
            delays = sorted({r["delay"] for r in rs})
            ok0 = [r["bits"] for r in rs if r["delay"] == delays[0] and not r["violated"]]
            okd = [r["delay"] for r in rs if r["bits"] == bits[-1] and not r["violated"]]
            out.append({"case": case, "controller": ctrl,
                        "coarsest_bits_kept_at_delay_%d" % delays[0]: min(ok0) if ok0 else None,
                        "largest_delay_kept_at_%d_bits" % bits[-1]: max(okd) if okd else None,
                        "kept_everywhere": not any(r["violated"] for r in rs),
                        "violations": [{k: r[k] for k in ("bits", "delay", "min_margin_mm",
                                                          "first_violation_s", "status")}
                                       for r in rs if r["violated"]]})
    return out


def headline(rows) -> str:
    """One line per case for the proposed controller: the coarsest encoder that keeps the
    margin > 0 without delay, the largest delay that keeps it at the finest encoder, and the
    violations at the smallest violating delay (finest encoder) and without delay (depth,
    time of the first violation)."""
    parts = []
    for case in dict.fromkeys(r["case"] for r in rows):
        rs = [r for r in rows if r["case"] == case and r["controller"] == "Proposed controller"]
        if not rs:
            continue
        bits = sorted({r["bits"] for r in rs})
        delays = sorted({r["delay"] for r in rs})
        fine, d0 = bits[-1], delays[0]
        ok0 = [r["bits"] for r in rs if r["delay"] == d0 and not r["violated"]]
        okd = [r["delay"] for r in rs if r["bits"] == fine and not r["violated"]]
        s = f"{case}: the proposed controller keeps the margin > 0 "
        s += (f"down to {min(ok0)} bits with {d0} periods of delay" if ok0 else
              f"at no encoder with {d0} periods of delay")
        s += (f" and up to {max(okd)} periods of delay at {fine} bits" if okd else
              f" and at no delay at {fine} bits")
        bad_d = sorted((r for r in rs if r["bits"] == fine and r["violated"]),
                       key=lambda r: r["delay"])
        bad_0 = sorted((r for r in rs if r["delay"] == d0 and r["violated"]),
                       key=lambda r: -r["bits"])
        for r in ([bad_d[0]] if bad_d else []) + bad_0[:1]:
            s += (f"; at {r['bits']} bits and {r['delay']} periods it violates the bound by "
                  f"{_depth(r)} (first at t = {r['first_violation_s']:.3f} s")
            s += ")" if r["status"] == "completed" else f"; {r['status']} at {r['t_last_s']:.3g} s)"
        div = [r for r in rs if r["status"] != "completed"]
        if div:
            s += (f"; {len(div)} of {len(rs)} settings do not complete (at "
                  + ", ".join(str(d) for d in sorted({r["delay"] for r in div})) + " periods)")
        parts.append(s)
    return "; ".join(parts) if parts else "no rows of the proposed controller"


def _depth(r) -> str:
    m = r["min_margin_mm"]
    return "a non-finite error" if m is None else f"{-m:.3g} mm"


def _markdown(doc: dict, rows, d: Path) -> None:
    from ...report.tables import markdown_table
    from ...sim.result import atomic_write
    lines = ["# Chapter 5: the prescribed bound under real encoders (beyond the thesis)", ""]
    if doc["quick"]:
        lines += [f"**Quick mode**: a reduced grid and a {doc['t_end_s']:g} s horizon; run "
                  "without --quick for the study.", ""]
    lines += [__doc__.split("\n\n")[1].replace("\n", " "), "",
              f"Horizon {doc['t_end_s']:g} s (load step at 2.5 s), delay in controller "
              f"periods of {doc['dt_ctrl_s'] * 1e3:g} ms. Margin k_n - |eps_n| from the true "
              "tip (the controller's own, on the sensed angles, beside it); negative: the "
              "bound is violated by that much.", ""]
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    rs = sorted(rows, key=lambda r: (r["case"], order.get(r["controller"], 99), -r["bits"],
                                     r["delay"]))
    table = [[r["case"], r["controller"], r["bits"], r["delay"], r["status"],
              fmt(r["min_margin_mm"]), fmt(r["t_min_margin_s"], ".3f"),
              "YES" if r["violated"] else "no", fmt(r["first_violation_s"], ".3f"),
              r["n_samples_outside"], fmt(r["min_margin_sensed_mm"])] for r in rs]
    lines.append(markdown_table(["case", "controller", "encoder [bits]", "delay [periods]",
                                 "status", "min margin [mm]", "at t [s]", "violated",
                                 "first violation t [s]", "samples outside",
                                 "min margin, sensed [mm]"], table))
    lines += ["", f"Headline: {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write(d / "README.md", lambda f: f.write(text.encode("utf-8")))


def figures(doc: dict, rows, d: Path) -> None:
    """``ch5_<case>_margin.png``: the smallest true margin against the delay, one line per
    controller and encoder (a symlog axis: violations below 0 stay visible)."""
    from ...report.figures import _pyplot, save_figure
    plt = _pyplot()
    styles = {"Proposed controller": "-", "ESO-DCC": "--", "DCC": ":"}
    for case in dict.fromkeys(r["case"] for r in rows):
        fig, ax = plt.subplots(1, 1, figsize=(9, 5))
        bits = sorted({r["bits"] for r in rows if r["case"] == case})
        for c in CONTROLLERS:
            for bi, b in enumerate(bits):
                pts = sorted((r["delay"], r["min_margin_mm"]) for r in rows
                             if r["case"] == case and r["controller"] == c and r["bits"] == b
                             and r["min_margin_mm"] is not None)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], styles[c], marker="o",
                            color=f"C{bi}", label=f"{c}, {b} bits")
        ax.axhline(0.0, color="r", lw=1.0, label="bound: margin = 0")
        ax.set_xticks(sorted({r["delay"] for r in rows if r["case"] == case}))
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("encoder delay [controller periods of 1 ms]")
        ax.set_ylabel("smallest margin k_n - |eps_n| (true tip) [mm]")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
        ax.set_title(f"Chapter 5 prescribed bound under real encoders, {case} (beyond the "
                     "thesis)" + (" [quick]" if doc["quick"] else ""), fontsize=10)
        save_figure(fig, d / f"ch5_{case}_margin.png", dpi=110)
