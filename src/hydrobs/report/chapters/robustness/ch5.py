"""Report of the chapter-5 robustness study (:mod:`hydrobs.scenarios.robustness.ch5`): the
table of robust limits, its figure and the headline, from the study's rows."""

from __future__ import annotations

from pathlib import Path

from ....scenarios.robustness import ch5 as _study
from . import fmt, write_study


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch5_robustness.{json,csv}``, ``d/ch5_<case>_margin.png`` and ``d/README.md``."""
    g = _study._grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch5 prescribed bound under encoder resolution and measurement delay",
           "quick": bool(quick), "t_end_s": g["t_end"], "seed": _study.SEED,
           "bits": list(g["bits"]),
           "delays_periods": list(g["delays"]), "dt_ctrl_s": 1e-3,
           "controllers": list(g["controllers"]), "cases": list(g["cases"]),
           "limits": robust_limits(rows)}
    doc["headline"] = headline(rows)
    write_study(d, "ch5_robustness", doc, rows)
    figures(doc, rows, Path(d))
    _markdown(doc, rows, Path(d))
    return doc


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
    from ...tables import markdown_table
    from ....sim.result import atomic_write_text
    lines = ["# Chapter 5: the prescribed bound under real encoders (beyond the thesis)", ""]
    if doc["quick"]:
        lines += [f"**Quick mode**: a reduced grid and a {doc['t_end_s']:g} s horizon; run "
                  "without --quick for the study.", ""]
    lines += [_study.__doc__.split("\n\n")[1].replace("\n", " "), "",
              f"Horizon {doc['t_end_s']:g} s (load step at 2.5 s), delay in controller "
              f"periods of {doc['dt_ctrl_s'] * 1e3:g} ms. Margin k_n - |eps_n| from the true "
              "tip (the controller's own, on the sensed angles, beside it); negative: the "
              "bound is violated by that much.", ""]
    order = {c: i for i, c in enumerate(_study.CONTROLLERS)}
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
    atomic_write_text(d / "README.md", text)


def figures(doc: dict, rows, d: Path) -> None:
    """``ch5_<case>_margin.png``: the smallest true margin against the delay, one line per
    controller and encoder (a symlog axis: violations below 0 stay visible)."""
    from ...figures import _pyplot, save_figure
    plt = _pyplot()
    styles = {"Proposed controller": "-", "ESO-DCC": "--", "DCC": ":"}
    for case in dict.fromkeys(r["case"] for r in rows):
        fig, ax = plt.subplots(1, 1, figsize=(9, 5))
        bits = sorted({r["bits"] for r in rows if r["case"] == case})
        for c in _study.CONTROLLERS:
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
