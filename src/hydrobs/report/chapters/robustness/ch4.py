"""Report of the chapter-4 robustness study (:mod:`hydrobs.scenarios.robustness.ch4`): the
table, its figure and the headline, from the study's rows."""

from __future__ import annotations

from pathlib import Path

from ....scenarios.robustness import ch4 as _study
from . import fmt, write_study


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch4_robustness.{json,csv}``, ``d/ch4_robustness.png`` and ``d/README.md``."""
    g = _study._grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch4 robustness to load-cell noise and encoder resolution",
           "quick": bool(quick), "t_on_s": g["t_on"], "t_off_s": g["t_off"],
           "t_end_s": g["t_end"], "t_from_s": _study.T_FROM, "seed": _study.SEED,
           "bits": list(g["bits"]), "lc_noise_N": list(g["noise"]),
           "controllers": list(g["controllers"])}
    doc["headline"] = headline(rows)
    write_study(d, "ch4_robustness", doc, rows)
    figures(doc, rows, Path(d))
    _markdown(doc, rows, Path(d))
    return doc


def _lookup(rows, controller, bits, noise):
    return next((r for r in rows if r["controller"] == controller and r["bits"] == bits
                 and (r["lc_noise_N"] == noise or not r["load_cells"])), None)


def headline(rows) -> str:
    """One line: per controller, the contact-force RMS error and the maximum admittance error
    with the finest sensors of the grid (finest encoder, least load-cell noise) and the worst
    setting of the grid for each (with that setting); runs that did not complete, counted."""
    parts = []
    for c in _study.CONTROLLERS:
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
    from ...tables import markdown_table
    from ....sim.result import atomic_write_text
    lines = ["# Chapter 4: admittance control under real load cells and encoders "
             "(beyond the thesis)", ""]
    if doc["quick"]:
        lines += [f"**Quick mode**: a reduced grid and a {doc['t_end_s']:g} s horizon (force "
                  f"on at {doc['t_on_s']:g} s, off at {doc['t_off_s']:g} s); run without "
                  "--quick for the study.", ""]
    lines += [_study.__doc__.split("\n\n")[1].replace("\n", " "), "",
              f"Case 1 (mirrored force), F_c on from {doc['t_on_s']:g} s to "
              f"{doc['t_off_s']:g} s, horizon {doc['t_end_s']:g} s; errors over t >= "
              f"{doc['t_from_s']:g} s, the larger axis; 'late contact' from "
              f"{doc['t_on_s'] + 0.5:g} s to {doc['t_off_s']:g} s (the force estimate has "
              "settled; the admittance response is still settling); pressures ideal; seed "
              f"{doc['seed']}.", ""]
    order = {c: i for i, c in enumerate(_study.CONTROLLERS)}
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
    atomic_write_text(d / "README.md", text)


def figures(doc: dict, rows, d: Path) -> None:
    """``ch4_robustness.png``: the contact-force error (RMS over the late contact and over
    the window) and the maximum admittance error against the load-cell noise (one line per
    load-cell controller and encoder) and against the encoder resolution (noise-free load
    cells; ESOC without)."""
    from ...figures import _pyplot, save_figure
    plt = _pyplot()
    panels = (("force_rms_contact_N", "F_c error RMS, late contact [N]"),
              ("force_rms_N", "F_c error RMS, whole window [N]"),
              ("adm_max_mm", "max |p - p_ideal| [mm]"))
    fig, axs = plt.subplots(len(panels), 2, figsize=(12, 3.4 * len(panels)))
    bits = sorted({r["bits"] for r in rows})
    styles = {"Proposed-eta5": "-", "ESOLCC": "--", "ESOC": ":"}
    for i, (key, ylab) in enumerate(panels):
        ax = axs[i, 0]
        for c in _study.LOAD_CELL_CONTROLLERS:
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
        for c in _study.CONTROLLERS:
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
