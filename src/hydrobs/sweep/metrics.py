"""Metrics kept per run: functions of the :class:`~hydrobs.sim.SimResult`, flattened.

A metric is any function ``fn(result) -> number | dict | list`` (nested dicts and lists are
flattened to dotted keys: ``{"joint1": {"faulty": {"rmse": 0.2}}}`` -> ``joint1.faulty.rmse``;
list entries get their index, ``detection_delay_s.0``; keys named ``unit`` are dropped, the
units are in this table). A spec names metrics by set name (below) or as
``"package.module:function"`` (its keys are prefixed with the function's name).

Sets that come ready (the chapter metrics of ``metrics.json``):

=========  =================================================================================
set        keys [unit]
=========  =================================================================================
basic      ``t_final`` [s] (simulated time reached), ``samples``, ``controller_calls``,
           ``saturated_ticks``, ``saturated_entries``, ``clamped_entries`` (the run's counters,
           without its wall time, so that equal runs give equal rows)
ch3        ``joint{1,2}.{healthy,faulty}.{max,mean,std,rmse}`` [deg]: the thesis statistics of
           Tables 3-3..3-6 (:func:`hydrobs.scenarios.ch3.thesis_stats`, std of |e|) over the
           run's windows; FTC runs also ``fault.detection_delay_s.{0,1}`` [s] (null: not
           detected), ``fault.false_alarm.{0,1}``, ``fault.false_alarm_samples.{0,1}``,
           ``fault.identification.{max_rel_error,mean_rel_error}.{0,1}``, ``fault.
           identification.final_C_hat.{0,1}``, ``final_C_t`` [m^3/(s sqrt(Pa))]
           (:func:`hydrobs.scenarios.ch3.fault_report`). A window the run did not reach
           (diverged) is left out.
ch5        ``bound.*`` (:func:`hydrobs.scenarios.ch5.bound_report`: ``min_margin_mm`` [mm],
           ``t_min_margin_s`` [s], ``violated``, ``n_samples_outside``,
           ``min_margin_after_onset_mm``, ``peak_eps_n_after_onset_mm`` [mm],
           ``min_margin_over_bound_pct`` [%]) and ``{contouring,tangential,orientation}_error.
           <window>.{max,mean,std,rmse}`` [mm, mm, deg] (:func:`hydrobs.scenarios.ch5.
           case_metrics`, window names slugged: ``whole_run``, ``t_1_s``, ``t_2.5_s``)
ch2        ``velocity.joint<j>.<window>.{max,mean,std,rmse}`` [rad/s] and ``tau_d.joint<j>.
           <window>.*`` [N m] (estimate minus the lumped truth of ch2: true acceleration minus
           the nominal model's, times M), windows ``after_transient`` (t >= 0.5 s) and
           ``step`` (1.5-1.9 s, when reached); ``velocity.<window>.rms`` and ``tau_d.<window>.
           rms`` (RMS over joints of the joint RMSEs), ``tau_d.<window>.max`` (over joints)
=========  =================================================================================
"""

from __future__ import annotations

import math
import re
from typing import Any, Callable

import numpy as np

from .builders import import_reference
from .params import SpecError

__all__ = ["METRIC_SETS", "resolve_metric", "flatten", "compute_metrics", "basic",
           "ch3_metrics", "ch5_metrics", "ch2_metrics"]


def flatten(obj: Any, prefix: str = "") -> dict:
    """Nested dicts/lists -> ``{dotted.key: scalar}`` (numpy scalars to Python; ``unit``
    keys dropped)."""
    out: dict = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k == "unit":
                continue
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, (list, tuple)) or (isinstance(obj, np.ndarray) and obj.ndim > 0):
        for i, v in enumerate(list(obj)):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
    else:
        if isinstance(obj, np.generic):
            obj = obj.item()
        if isinstance(obj, float) and not math.isfinite(obj):
            obj = None if math.isnan(obj) else obj
        out[prefix or "value"] = obj
    return out


def _slug(s: str) -> str:
    return re.sub(r"[^0-9A-Za-z.]+", "_", str(s)).strip("_")


# ============================================================================ sets
def basic(res) -> dict:
    """Simulated time reached, sample count and the run's counters (no wall time)."""
    c = res.counters
    return {"t_final": float(res.t_final), "samples": int(len(res)),
            **{k: int(c.get(k, 0)) for k in ("controller_calls", "saturated_ticks",
                                            "saturated_entries", "clamped_entries")}}


def _reached(res, window) -> bool:
    return len(res) > 0 and float(res.t_final) >= float(window[1])


def ch3_metrics(res) -> dict:
    """Chapter-3 statistics (module table); needs ``result.meta["ch3_case"]`` (the sweep's
    chapter-3 builder records it)."""
    from ..scenarios import ch3
    c = res.meta["ch3_case"]
    windows = {k: tuple(v) for k, v in c["windows"].items()}
    case = ch3.Ch3Case("sweep", float(c["t_end"]), tuple(c["onsets"]), tuple(c["C_final"]),
                       float(c["rate"]), windows=windows)
    e = np.degrees(res.logs["z1"]) if len(res) else None
    out: dict = {}
    for j in range(2):
        for w, win in windows.items():
            if _reached(res, win):
                leaf, _ = ch3.thesis_stats(res.t, e[:, j], win)
                out.setdefault(f"joint{j + 1}", {})[w] = leaf
    if res.meta.get("controller") == "FTC" and _reached(res, windows["faulty"]):
        rep = ch3.fault_report(res, case)
        rep["identification"].pop("window_s", None)
        out["fault"] = rep
    return out


def ch5_metrics(res) -> dict:
    """Chapter-5 bound report and contouring statistics (module table)."""
    from ..scenarios import ch5
    out: dict = {}
    if len(res):
        b = ch5.bound_report(res, float(res.meta["onset"]))
        b.pop("status", None)
        b.pop("samples", None)
        out["bound"] = b
        for sig, wins in ch5.case_metrics(res).items():
            for w, stats in wins.items():
                out.setdefault(_slug(sig), {})[_slug(w)] = stats
    return out


def ch2_metrics(res) -> dict:
    """Observer errors of the chapter-2 builder against the lumped truth (module table)."""
    from ..sim.metrics import error_metrics
    m = res.meta["ch2"]
    out: dict = {}
    if not len(res):
        return out
    n = res.logs["v_hat"].shape[1]
    ev = res.logs["v_hat"] - res.x[:, n:2 * n]
    ed = res.logs["tau_d_hat"] - res.truth["lumped_tau_d"]
    windows = {"after_transient": (m["t_transient"], float(res.t_final)),
               "step": (m["t_step"], m["t_step"] + m["step_window"])}
    for w, win in windows.items():
        if not _reached(res, win) or not np.any(res.t >= win[0]):
            continue
        for sig, err, unit in (("velocity", ev, "rad/s"), ("tau_d", ed, "N m")):
            rm = []
            for j in range(n):
                st = error_metrics(res.t, err[:, j], window=win, unit=unit)
                out.setdefault(sig, {}).setdefault(f"joint{j + 1}", {})[w] = st
                rm.append(st)
            agg = {"rms": float(math.sqrt(sum(s["rmse"] ** 2 for s in rm) / n))}
            if sig == "tau_d":
                agg["max"] = float(max(s["max"] for s in rm))
            out[sig][w] = agg
    return out


#: metric sets by name (module table)
METRIC_SETS: dict[str, Callable] = {"basic": basic, "ch3": ch3_metrics, "ch5": ch5_metrics,
                                    "ch2": ch2_metrics}


def resolve_metric(ref: str) -> tuple[str, Callable]:
    """``(prefix, fn)`` for a set name or ``"module:function"`` (prefix "" for a set)."""
    if ref in METRIC_SETS:
        return "", METRIC_SETS[ref]
    if ":" not in ref:
        raise SpecError(f"metric {ref!r} is not known; use one of {sorted(METRIC_SETS)} or "
                        f"'package.module:function'")
    mod, _, attr = ref.partition(":")
    fn = import_reference(ref, f"metric {ref!r}", "function")
    if not callable(fn):
        raise SpecError(f"metric {ref!r}: {mod!r} has no function {attr!r}")
    return attr, fn


def compute_metrics(res, refs) -> tuple[dict, dict]:
    """``(values, errors)``: every metric of ``refs`` flattened, and ``{ref: message}`` for
    those that raised."""
    values: dict = {}
    errors: dict = {}
    for ref in refs:
        prefix, fn = resolve_metric(ref)
        try:
            v = fn(res)
        except Exception as exc:           # a metric that raises is reported, not fatal
            errors[ref] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            continue
        if isinstance(v, (dict, list, tuple, np.ndarray)):
            values.update(flatten(v, prefix))
        else:
            values.update(flatten(v, prefix or ref))
    return values, errors
