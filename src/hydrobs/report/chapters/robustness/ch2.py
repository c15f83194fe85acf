"""Report of the chapter-2 robustness study (:mod:`hydrobs.scenarios.robustness.ch2`): the
best-bandwidth table, its figure and the headline, from the study's rows."""

from __future__ import annotations

import math
from pathlib import Path

from ....scenarios.robustness import ch2 as _study
from . import write_study


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch2_robustness.{json,csv}``, ``d/ch2_<robot>_best.png`` and ``d/README.md`` (the
    best-bandwidth table and the headline) from the jobs' rows."""
    g = _study._grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch2 robustness to encoder resolution and noise", "quick": bool(quick),
           "t_end_s": g["t_end"], "t_from_s": _study.T_FROM, "seed": _study.SEED,
           "omegas": list(g["omegas"]),
           "best": best_bandwidths(rows)}
    doc["headline"] = headline(doc)
    write_study(d, "ch2_robustness", doc, rows)
    figures(doc, Path(d))
    _markdown(doc, Path(d))
    return doc


def _markdown(doc: dict, d: Path) -> None:
    from ...tables import markdown_table
    from ....sim.result import atomic_write_text
    lines = ["# Chapter 2: observers under real encoders", ""]
    if doc["quick"]:
        lines += ["**Quick mode**: a reduced grid and a 1 s horizon; run without --quick for "
                  "the study.", ""]
    lines += [_study.__doc__.split("\n\n")[1].replace("\n", " "), "",
              "Best bandwidth per estimator and sensor (the smallest velocity RMS error after "
              "0.5 s; the error at the thesis's omega = 150 rad/s beside it):", ""]
    rows = [[b["robot"], b["bits"], f"{b['noise_rad']:g}", b["estimator"],
             f"{b['best_omega']:g}", f"{b['v_rmse']:.3g}",
             "–" if b["v_rmse_at_150"] is None else f"{b['v_rmse_at_150']:.3g}",
             "–" if b["tau_d_rmse"] is None else f"{b['tau_d_rmse']:.3g}"] for b in doc["best"]]
    lines.append(markdown_table(["robot", "bits", "noise [rad]", "estimator", "best omega "
                                 "[rad/s]", "v RMS [rad/s]", "v RMS at 150", "tau_d RMS [N m]"],
                                rows))
    lines += ["", f"Headline (ESO, noise-free encoders): {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write_text(d / "README.md", text)


def best_bandwidths(rows) -> list[dict]:
    """Per robot, sensor and estimator: the bandwidth with the smallest velocity error (the error of
    :data:`~hydrobs.scenarios.robustness.ch2.BEST_BY` for the estimators named there), that error,
    and the velocity error at the thesis's omega = 150 rad/s."""
    out = []
    keys = sorted({(r["robot"], r["bits"], r["noise_rad"], r["estimator"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[2], _study.ESTIMATORS.index(k[3])))
    for key in keys:
        cand = [r for r in rows if (r["robot"], r["bits"], r["noise_rad"], r["estimator"]) == key
                and r["v_rmse"] is not None and math.isfinite(r["v_rmse"])]
        if not cand:
            continue
        by = _study.BEST_BY.get(key[3], "v_rmse")
        ranked = [r for r in cand if r[by] is not None and math.isfinite(r[by])] or cand
        b = min(ranked, key=lambda r: r[by] if r[by] is not None else r["v_rmse"])
        at150 = next((r["v_rmse"] for r in cand if r["omega"] == 150.0), None)
        out.append({"robot": key[0], "bits": key[1], "noise_rad": key[2], "estimator": key[3],
                    "best_omega": b["omega"], "v_rmse": b["v_rmse"],
                    "tau_d_rmse": b["tau_d_rmse"], "v_rmse_at_150": at150})
    return out


def figures(doc: dict, d: Path) -> None:
    """``ch2_<robot>_best.png``: best velocity error and best bandwidth against encoder bits,
    one line per estimator (noise-free encoders solid, the largest noise dashed)."""
    from ...figures import _pyplot, save_figure
    plt = _pyplot()
    best = doc["best"]
    noises = sorted({b["noise_rad"] for b in best})
    for robot in sorted({b["robot"] for b in best}):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        for i, name in enumerate(_study.ESTIMATORS):
            for noise, ls in ((noises[0], "-"), (noises[-1], "--")):
                pts = sorted((b["bits"], b["v_rmse"], b["best_omega"]) for b in best
                             if b["robot"] == robot and b["estimator"] == name
                             and b["noise_rad"] == noise)
                if not pts:
                    continue
                x = [p[0] for p in pts]
                a1.semilogy(x, [p[1] for p in pts], ls, marker="o", color=f"C{i}",
                            label=f"{name}, noise {noise:g} rad")
                a2.plot(x, [p[2] for p in pts], ls, marker="o", color=f"C{i}")
        a1.set_xlabel("encoder resolution [bits]")
        a1.set_ylabel("velocity error RMS at the best bandwidth [rad/s]")
        a2.set_xlabel("encoder resolution [bits]")
        a2.set_ylabel("best bandwidth [rad/s]")
        a2.axhline(150.0, color="0.5", lw=0.8, label="thesis omega = 150 rad/s")
        a2.legend(loc="upper left", fontsize=8)
        fig.legend(*a1.get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.0, 0.5),
                   fontsize=7)
        fig.suptitle(f"Chapter 2 observers under real encoders ({robot}; beyond the thesis, "
                     "cf. Remark 4)" + (" [quick]" if doc["quick"] else ""))
        save_figure(fig, d / f"ch2_{robot}_best.png", dpi=110)


def headline(doc: dict) -> str:
    """One line for the README: the ESO's best bandwidth and error at 17 bits against 12."""
    best = [b for b in doc["best"] if b["estimator"] == "ESO" and b["noise_rad"] == 0.0]
    parts = []
    for robot in sorted({b["robot"] for b in best}):
        by = {b["bits"]: b for b in best if b["robot"] == robot}
        parts.append(", ".join(f"{k} bits: best omega {v['best_omega']:g} rad/s "
                               f"(v RMS {v['v_rmse']:.3g} rad/s; at 150: "
                               f"{v['v_rmse_at_150']:.3g})" for k, v in sorted(by.items())))
    return "; ".join(parts)
