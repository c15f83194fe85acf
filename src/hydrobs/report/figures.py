"""Common matplotlib helpers for the chapters' figures: one style, the Agg backend, atomic PNG
saves. matplotlib is imported inside the functions (``import hydrobs`` stays light).

Typical use in a chapter::

    fig, axes = new_figure(2, 1, title="Fig. 3-7: joint tracking errors")
    plot_signals(axes[0], res.t, {"BC2": e1_bc2, "proposed": e1}, ylabel="e1 [deg]")
    save_figure(fig, out_dir / "figures" / "fig3_7_tracking_error.png")

Conventions for a first-time reader: every title starts with the thesis's figure number
("Fig. 4-5: ...", :data:`FIG_TITLE`; a figure the thesis does not have is numbered "Fig. 2-S1"
and says so); traces that may coincide get distinct line styles and markers
(:func:`distinct_styles`); long legends go outside the data area (:func:`legend_outside`);
errors of millimetres against a large axis get a zoom inset (:func:`zoom_inset`); every band
and threshold line has a legend entry. :func:`save_figure` stores the title in the PNG's
``Title`` text chunk, so a test can read it back (:func:`png_title`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import re

import numpy as np

#: a title with the thesis's figure number: "Fig. 3-7: ..." or, for a figure the thesis does
#: not have, "Fig. 2-S1: ..." (S = supplementary, ours)
FIG_TITLE = re.compile(r"^Fig\. [2-5]-(S)?[0-9]+[a-d]?")

#: line styles and markers that stay distinguishable where traces coincide
_LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)))
_MARKERS = ("o", "s", "^", "v", "D", "x", "P", "*")

STYLE = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 9,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.2,
    "legend.fontsize": 8,
    "legend.frameon": False,
}


def _pyplot():
    """pyplot, on the Agg backend only when nothing chose a backend yet (scripts, worker
    processes); a Jupyter or IPython session keeps its own (inline figures)."""
    import os
    import sys

    from .._optional import require
    matplotlib = require("matplotlib", "plots", "hydrobs.report.figures")
    if "MPLBACKEND" not in os.environ and "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def new_figure(nrows: int = 1, ncols: int = 1, *, title: str | None = None,
               size: tuple[float, float] | None = None, sharex: bool = True):
    """A figure in the hydrobs style; returns ``(fig, axes)`` with ``axes`` always a flat
    list. ``size`` in inches (default 6.4 wide, 2.2 per row)."""
    plt = _pyplot()
    size = size or (6.4, 0.6 + 2.2 * nrows)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(nrows, ncols, figsize=size, sharex=sharex, squeeze=False)
    if title:
        fig.suptitle(title)
    for ax in axes.ravel():
        ax.grid(True, alpha=STYLE["grid.alpha"])
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    return fig, list(axes.ravel())


def plot_signals(ax, t, series: Mapping[str, np.ndarray], *, ylabel: str = "",
                 xlabel: str = "t [s]", styles: Mapping[str, dict] | None = None,
                 legend: bool | str = True) -> None:
    """Plot each named 1-D series against ``t`` on ``ax`` (a legend entry per name);
    ``legend``: True (inside, "best" place), ``"outside"`` (:func:`legend_outside`) or
    False."""
    for name, y in series.items():
        ax.plot(t, np.asarray(y), label=name, **(styles or {}).get(name, {}))
    if ylabel:
        ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    if legend == "outside" and series:
        legend_outside(ax)
    elif legend and series:
        ax.legend(loc="best", fontsize=STYLE["legend.fontsize"], frameon=False)


def distinct_styles(names: Sequence[str], *, n_markers: int = 12,
                    on_top: Sequence[str] = (), n_samples: int | None = None) -> dict:
    """One style per name: its own colour, line style and marker (about ``n_markers`` markers
    along the trace, offset per name so they do not overlap). The names in ``on_top`` (e.g.
    the proposed controller, which may coincide with a baseline) are emphasized: a wide,
    slightly transparent line drawn *beneath* the thin ones, so that where two traces coincide
    both stay visible (the wide one shows on both sides of the thin one). ``n_samples``: the
    traces' length, to place the markers by sample index (a chattering trace would otherwise
    collect markers, which are spaced by drawn length)."""
    out = {}
    for i, n in enumerate(names):
        frac = 0.02 + 0.9 * i / max(len(names), 1) / n_markers
        every = (frac, 1.0 / n_markers) if not n_samples else (
            int(frac * n_samples), max(1, int(n_samples / n_markers)))
        st = {"color": f"C{i % 10}", "ls": _LINESTYLES[i % len(_LINESTYLES)],
              "marker": _MARKERS[i % len(_MARKERS)], "ms": 3.5, "markevery": every,
              "zorder": 3 + i * 0.01, "lw": 1.0}
        if n in on_top:
            st.update(zorder=2, lw=3.0, alpha=0.6, ls="-", ms=5.0)
        out[n] = st
    return out


def legend_outside(ax, *, ncol: int = 1, fontsize: float | None = None, where: str = "right",
                   **kw):
    """The legend of ``ax`` outside its data area: to the right of the axes (``where="right"``)
    or below it (``"below"``), so it never hides a trace."""
    if where == "below":
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=ncol,
                         fontsize=fontsize or STYLE["legend.fontsize"], frameon=False, **kw)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, ncol=ncol,
                     fontsize=fontsize or STYLE["legend.fontsize"], frameon=False, **kw)


def zoom_inset(ax, xlim: tuple[float, float], ylim: tuple[float, float], *,
               bounds: Sequence[float] = (0.55, 0.5, 0.42, 0.45), label: str = "zoom"):
    """A zoom inset of ``ax`` over ``xlim`` x ``ylim`` (data units) at ``bounds`` (axes
    fraction: x0, y0, width, height): the lines of ``ax`` redrawn with their styles, the zoomed
    rectangle marked on ``ax``. Returns the inset axes."""
    ins = ax.inset_axes(list(bounds))
    for ln in ax.get_lines():
        ins.plot(ln.get_xdata(), ln.get_ydata(), color=ln.get_color(), ls=ln.get_linestyle(),
                 lw=ln.get_linewidth(), marker=ln.get_marker(), ms=ln.get_markersize(),
                 markevery=ln.get_markevery(), zorder=ln.get_zorder(), alpha=ln.get_alpha())
    ins.set_xlim(*xlim)
    ins.set_ylim(*ylim)
    ins.tick_params(labelsize=6)
    ins.grid(True, alpha=STYLE["grid.alpha"])
    ins.set_title(label, fontsize=6, pad=2)
    ax.indicate_inset_zoom(ins, edgecolor="0.4")
    return ins


def figure_title(fig) -> str:
    """The figure's suptitle ("" if none)."""
    st = getattr(fig, "_suptitle", None)
    return st.get_text() if st is not None else ""


def png_title(path: str | Path) -> str:
    """The ``Title`` text chunk :func:`save_figure` wrote into the PNG at ``path`` ("" if
    none); read with the standard library only."""
    import struct
    import zlib
    data = Path(path).read_bytes()
    i = 8
    while i + 8 <= len(data):
        n, kind = struct.unpack(">I4s", data[i:i + 8])
        body = data[i + 8:i + 8 + n]
        if kind == b"tEXt" and body.startswith(b"Title\0"):
            return body[6:].decode("latin-1")
        if kind == b"iTXt" and body.startswith(b"Title\0"):
            rest = body[6:]
            flag = rest[0]
            rest = rest[2:]
            rest = rest.split(b"\0", 2)[2]
            return (zlib.decompress(rest) if flag else rest).decode("utf-8")
        if kind == b"IEND":
            break
        i += 12 + n
    return ""


def shade_windows(ax, windows: Sequence[tuple[float, float]], color: str = "0.9",
                  label: str | None = None) -> None:
    """Shade time windows (e.g. the fault period) behind the curves; the first gets the
    legend entry ``label`` (None: no entry)."""
    for i, (t0, t1) in enumerate(windows):
        ax.axvspan(t0, t1, color=color, zorder=0, lw=0, label=label if i == 0 else None)


def save_figure(fig, path: str | Path, *, dpi: int | None = None) -> Path:
    """Save ``fig`` as PNG at ``path`` (parent folders created; written to a temporary file and
    renamed, so a crash never leaves a truncated image), close it and return the path."""
    from ..sim.result import atomic_write
    plt = _pyplot()
    path = Path(path)
    if path.suffix.lower() != ".png":
        path = path.with_name(path.name + ".png")
    fig.tight_layout()
    meta = {"Title": figure_title(fig)} if figure_title(fig) else {}
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi or STYLE["savefig.dpi"],
                                                 bbox_inches="tight", metadata=meta))
    finally:
        plt.close(fig)
    return path
