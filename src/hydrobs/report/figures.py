"""Common matplotlib helpers for the chapters' figures: one style, the Agg backend, atomic PNG
saves. matplotlib is imported inside the functions (``import hydrobs`` stays light).

Typical use in a chapter::

    fig, axes = new_figure(2, 1, title="Joint tracking")
    plot_signals(axes[0], res.t, {"BC2": e1_bc2, "proposed": e1}, ylabel="e1 [deg]")
    save_figure(fig, out_dir / "figures" / "fig3_7_tracking_error.png")
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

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
    import matplotlib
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
                 legend: bool = True) -> None:
    """Plot each named 1-D series against ``t`` on ``ax`` (a legend entry per name)."""
    for name, y in series.items():
        ax.plot(t, np.asarray(y), label=name, **(styles or {}).get(name, {}))
    if ylabel:
        ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    if legend and series:
        ax.legend(loc="best", fontsize=STYLE["legend.fontsize"], frameon=False)


def shade_windows(ax, windows: Sequence[tuple[float, float]], color: str = "0.9") -> None:
    """Shade time windows (e.g. the fault period) behind the curves."""
    for t0, t1 in windows:
        ax.axvspan(t0, t1, color=color, zorder=0, lw=0)


def save_figure(fig, path: str | Path, *, dpi: int | None = None) -> Path:
    """Save ``fig`` as PNG at ``path`` (parent folders created; written to a temporary file and
    renamed, so a crash never leaves a truncated image), close it and return the path."""
    from ..sim.result import atomic_write
    plt = _pyplot()
    path = Path(path)
    if path.suffix.lower() != ".png":
        path = path.with_name(path.name + ".png")
    fig.tight_layout()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi or STYLE["savefig.dpi"]))
    finally:
        plt.close(fig)
    return path
