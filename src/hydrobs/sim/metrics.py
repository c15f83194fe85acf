"""Error metrics over time windows, in the layout of the thesis's tables, and the time and
peak helpers the chapters need.

Definitions (per component j of an error signal e, over the samples with t0 <= t <= t1, after
multiplying by ``scale`` to reach the reported unit):

================ ============================================================
key              value
================ ============================================================
``max``          max_k |e_k|                      (maximum absolute error)
``mean``         (1/N) sum_k |e_k|                (mean of the ABSOLUTE error)
``std``          sqrt((1/N) sum_k (|e_k| - mean|e|)^2)  (of the ABSOLUTE error,
                 population form, ddof = 0; ``std_of="signed"`` gives the std of e)
``rmse``         sqrt((1/N) sum_k e_k^2)
``unit``         the unit string given
================ ============================================================

Why the std of |e|: every row of the thesis's Tables 3-3 to 3-6 satisfies
RMSE^2 = mean^2 + std^2 (to the printed digits), the identity of the mean and standard
deviation of |e| (E[e^2] = E[|e|]^2 + Var|e|); the std of the signed error does not satisfy it.
The same definition is used for the chapter-4 tables, which print no RMSE to check.

The samples are weighted equally (the simulator records on a uniform grid), as a
``max/mean/std`` over the logged samples in MATLAB would.

Run health (:func:`run_health`): the run's counters (``SimResult.counters``) as numbers a
chapter stores per run beside its error metrics, so that clamps and saturations are not
quiet. ``clamped_per_step`` = clamped entries / plant steps (``post_step`` projections, e.g.
chamber pressures clipped to [P_r, P_s]; an upper bound of the share of plant steps with a
clamp, as one step may clip several entries); ``saturated_share`` = saturated ticks /
controller ticks (ticks whose command the plant's ``saturate`` clipped). The run is
``flagged`` when it did not complete, when ``clamped_per_step`` exceeds
:data:`CLAMP_SHARE_LIMIT` (0.01: beyond 1 % of the steps the result depends on the projection,
not on the flow law, which is only defined inside the clamp range) or when
``saturated_share`` exceeds :data:`SATURATION_SHARE_LIMIT` (0.5: an input held at its limit
for half the run is not under the control law's authority; short saturations in transients
are part of the thesis's design, eq. 3.46).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .._validation import check_finite_scalar
from ..errors import NonFiniteError, ParameterError, ShapeError

STAT_KEYS = ("max", "mean", "std", "rmse")


def _time_axis(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ShapeError(f"t must be a non-empty 1-D array of times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise NonFiniteError("t contains NaN or infinity")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise ParameterError("t must be non-decreasing (sample times in order)")
    return t


def window_mask(t, window: tuple[float | None, float | None] | None) -> np.ndarray:
    """Boolean mask of ``t0 <= t <= t1`` (closed window; None for an open end)."""
    t = _time_axis(t)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    if len(window) != 2:
        raise ParameterError(f"window = {window!r} must be a pair (t0, t1) in s")
    t0, t1 = window
    m = np.ones(t.shape, dtype=bool)
    if t0 is not None:
        m &= t >= check_finite_scalar("window[0]", t0)
    if t1 is not None:
        m &= t <= check_finite_scalar("window[1]", t1)
    if t0 is not None and t1 is not None and t1 < t0:
        raise ParameterError(f"window = ({t0:g}, {t1:g}) s ends before it starts; give t0 <= t1")
    if not m.any():
        raise ParameterError(f"window = {window!r} s contains no sample (t spans "
                             f"[{t[0]:g}, {t[-1]:g}] s); choose a window inside the run")
    return m


def _stats(e: np.ndarray, unit: str, std_of: str) -> dict:
    a = np.abs(e)
    return {"max": float(a.max()), "mean": float(a.mean()),
            "std": float(a.std() if std_of == "abs" else e.std()),
            "rmse": float(math.sqrt(float(np.mean(e * e)))), "unit": unit}


def error_metrics(t, e, window: tuple[float | None, float | None] | None = None,
                  scale: float = 1.0, unit: str = "", std_of: str = "abs"):
    """Thesis-table statistics of an error signal over a time window.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    e : array_like, shape (N,) or (N, m)
        Error signal (one column per component), in SI units.
    window : (t0, t1), optional
        Closed time window [s]; None (or a None end) for the whole record.
    scale : float
        Factor applied to ``e`` before the statistics (e.g. ``1 / hydrobs.units.DEG`` for
        degrees, ``1 / hydrobs.units.MM`` for millimetres).
    unit : str
        Unit label of the scaled values ("deg", "mm").
    std_of : {"abs", "signed"}
        ``"abs"`` (default, the thesis's tables): std of |e|; ``"signed"``: std of e.

    Returns
    -------
    dict or list of dict
        ``{"max", "mean", "std", "rmse", "unit"}`` (see the module docstring: ``mean`` and, by
        default, ``std`` are of |e|, population form); one dict for a 1-D ``e``, a list of one
        dict per column for a 2-D ``e``.
    """
    if std_of not in ("abs", "signed"):
        raise ParameterError(f"std_of = {std_of!r} must be 'abs' (std of |e|, the thesis's "
                             "tables) or 'signed' (std of e)")
    t = _time_axis(t)
    e = np.asarray(e, dtype=float)
    if e.ndim not in (1, 2) or e.shape[0] != t.shape[0]:
        raise ShapeError(f"e must have shape ({t.shape[0]},) or ({t.shape[0]}, m) to match t, "
                         f"got {e.shape}")
    scale = check_finite_scalar("scale", scale)
    if scale == 0.0:
        raise ParameterError("scale = 0 would report every error as 0; give the factor to the "
                             "reported unit (e.g. 180/pi for deg, 1000 for mm; negative flips "
                             "the sign)")
    m = window_mask(t, window)
    sel = e[m] * scale
    if not np.all(np.isfinite(sel)):
        raise NonFiniteError("e contains NaN or infinity inside the window; the run may have "
                             "diverged (check result.status)")
    if e.ndim == 1:
        return _stats(sel, unit, std_of)
    return [_stats(sel[:, j], unit, std_of) for j in range(sel.shape[1])]


def time_to_band(t, err, ref_level: float, band: float = 0.05, after: float = 0.0,
                 stay: bool = True) -> float | None:
    """Settling time: how long after ``after`` the error enters the band
    ``|err| <= band * |ref_level|`` (a relative band, e.g. 5 % of a step of height
    ``ref_level``) and, with ``stay=True``, stays in it to the end of the record.

    Returns the time [s] measured from ``after`` (0.0 if already inside from ``after`` on), or
    None if it never settles within the record.
    """
    t = _time_axis(t)
    err = np.asarray(err, dtype=float)
    if err.shape != t.shape:
        raise ShapeError(f"err must have shape {t.shape} like t, got {err.shape}")
    ref_level = check_finite_scalar("ref_level", ref_level)
    band = check_finite_scalar("band", band)
    if band <= 0 or ref_level == 0:
        raise ParameterError(f"band * |ref_level| = {band * abs(ref_level):g} must be > 0; give "
                             "the step height as ref_level and a positive relative band")
    after = check_finite_scalar("after", after)
    m = t >= after
    if not m.any():
        return None
    tt, inside = t[m], np.abs(err[m]) <= band * abs(ref_level)
    if stay:
        if not inside[-1]:
            return None
        outside = np.flatnonzero(~inside)
        first = 0 if outside.size == 0 else int(outside[-1]) + 1
    else:
        idx = np.flatnonzero(inside)
        if idx.size == 0:
            return None
        first = int(idx[0])
    return float(tt[first] - after)


def peak(t, e, window: tuple[float | None, float | None] | None = None) -> tuple[float, float]:
    """Largest |e| in the window: ``(t_peak, e(t_peak))`` (signed value at the peak)."""
    t = _time_axis(t)
    e = np.asarray(e, dtype=float)
    if e.shape != t.shape:
        raise ShapeError(f"e must have shape {t.shape} like t, got {e.shape}")
    m = window_mask(t, window)
    idx = np.flatnonzero(m)
    j = idx[int(np.argmax(np.abs(e[m])))]
    return float(t[j]), float(e[j])


def overshoot(t, y, y_final: float, y_initial: float,
              window: tuple[float | None, float | None] | None = None) -> float:
    """Overshoot of a step response as a fraction of the step height ``y_final - y_initial``
    (0.0 when the response never passes ``y_final``)."""
    t = _time_axis(t)
    y = np.asarray(y, dtype=float)
    step = float(y_final) - float(y_initial)
    if step == 0:
        raise ParameterError("y_final equals y_initial: no step to measure an overshoot of")
    m = window_mask(t, window)
    excess = (y[m] - y_final) / step
    return float(max(0.0, excess.max()))


def first_crossing(t, s, level: float, after: float = 0.0, direction: str = "up") -> float | None:
    """First time >= ``after`` at which ``s`` crosses ``level`` (``direction`` "up": from
    below to >= level; "down": to <= level; "any"); None if it never does. Useful for
    detection times (a fault flag rising, a contact force exceeding a threshold)."""
    t = _time_axis(t)
    s = np.asarray(s, dtype=float)
    if s.shape != t.shape:
        raise ShapeError(f"s must have shape {t.shape} like t, got {s.shape}")
    if direction not in ("up", "down", "any"):
        raise ParameterError(f"direction = {direction!r}; use 'up', 'down' or 'any'")
    m = t >= after
    tt, ss = t[m], s[m]
    if direction == "up":
        hit = ss >= level
    elif direction == "down":
        hit = ss <= level
    else:
        hit = (ss >= level) if ss.size and ss[0] < level else (ss <= level)
    idx = np.flatnonzero(hit)
    return float(tt[idx[0]]) if idx.size else None


def metrics_table(t, e, windows: dict[str, tuple[float | None, float | None] | None],
                  names: Sequence[str], scale: float = 1.0, unit: str = "") -> dict:
    """``{name_j: {window_name: stats}}`` for every column j of ``e`` and every named window:
    the ``"<signal>": {"<window>": {...}}`` level of metrics.json in one call."""
    e = np.asarray(e, dtype=float)
    if e.ndim == 1:
        e = e[:, None]
    if len(names) != e.shape[1]:
        raise ShapeError(f"names has {len(names)} entries but e has {e.shape[1]} columns")
    out: dict = {n: {} for n in names}
    for wname, w in windows.items():
        stats = error_metrics(t, e, window=w, scale=scale, unit=unit)
        for n, s in zip(names, stats):
            out[n][wname] = s
    return out


#: default limit of :func:`run_health`: clamped entries per plant step
CLAMP_SHARE_LIMIT = 0.01
#: default limit of :func:`run_health`: share of controller ticks with a saturated input
SATURATION_SHARE_LIMIT = 0.5


def _share_limit(name: str, value) -> float:
    v = check_finite_scalar(name, value)
    if not 0.0 <= v <= 1.0:
        raise ParameterError(f"{name} = {v!r} must be a share in [0, 1], e.g. {name}=0.01")
    return v


def run_health(res, *, clamp_share_limit: float = CLAMP_SHARE_LIMIT,
               saturation_share_limit: float = SATURATION_SHARE_LIMIT) -> dict:
    """Clamps, saturations and status of one run as a JSON-able dict (module docstring).

    Parameters
    ----------
    res : SimResult
        A result of :func:`hydrobs.sim.simulate` (complete or partial).
    clamp_share_limit : float
        Largest accepted ``clamped_per_step`` (default :data:`CLAMP_SHARE_LIMIT` = 0.01).
    saturation_share_limit : float
        Largest accepted ``saturated_share`` (default :data:`SATURATION_SHARE_LIMIT` = 0.5).

    Returns
    -------
    dict
        ``status``, ``ticks`` (controller calls), ``plant_steps``, ``saturated_ticks``,
        ``saturated_entries``, ``saturated_share``, ``clamped_entries``,
        ``clamped_per_step``, the two limits, ``flagged`` (bool) and ``reason`` ("" when not
        flagged, else every exceeded limit, "; "-separated).
    """
    clamp_lim = _share_limit("clamp_share_limit", clamp_share_limit)
    sat_lim = _share_limit("saturation_share_limit", saturation_share_limit)
    c = dict(getattr(res, "counters", None) or {})
    if "controller_calls" not in c or "plant_steps" not in c:
        raise ParameterError("run_health needs a SimResult with counters (controller_calls, "
                             f"plant_steps, ...); got counters {sorted(c)}")
    ticks, steps = int(c["controller_calls"]), int(c["plant_steps"])
    sat_t, sat_e = int(c.get("saturated_ticks", 0)), int(c.get("saturated_entries", 0))
    clamped = int(c.get("clamped_entries", 0))
    sat_share = sat_t / ticks if ticks else 0.0
    clamp_share = clamped / steps if steps else 0.0
    status = str(getattr(res, "status", "completed"))
    reasons = []
    if status != "completed":
        reasons.append(f"status {status!r}: {str(getattr(res, 'message', '')).splitlines()[0]}"
                       if getattr(res, "message", "") else f"status {status!r}")
    if clamp_share > clamp_lim:
        reasons.append(f"{clamped} clamped entries in {steps} plant steps ({clamp_share:.3g} per "
                       f"step > limit {clamp_lim:g})")
    if sat_share > sat_lim:
        reasons.append(f"input saturated at {sat_t} of {ticks} ticks ({sat_share:.3g} > limit "
                       f"{sat_lim:g})")
    return {"status": status, "ticks": ticks, "plant_steps": steps,
            "saturated_ticks": sat_t, "saturated_entries": sat_e,
            "saturated_share": sat_share, "clamped_entries": clamped,
            "clamped_per_step": clamp_share, "clamp_share_limit": clamp_lim,
            "saturation_share_limit": sat_lim, "flagged": bool(reasons),
            "reason": "; ".join(reasons)}


def health_entry(res) -> dict:
    """:func:`run_health` of ``res`` with ``t_final_s``, the time [s] the
    run reached (where it stopped, for a run that did not complete): one entry of a case's
    ``health`` block. Small and picklable: a job computes it and returns it."""
    h = run_health(res)
    t = getattr(res, "t_final", None)
    if t is None and len(getattr(res, "t", ())):
        t = res.t[-1]
    h["t_final_s"] = None if t is None or not math.isfinite(float(t)) else float(t)
    return h
