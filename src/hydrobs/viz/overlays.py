"""Which overlays a run asks for: read the declared signals and the meta of a :class:`SimResult`.

Pure numpy (no meshcat, no Pinocchio): :func:`read_overlays` turns ``result.meta`` and the
signals of ``result.logs`` and ``result.truth`` into plain data (:class:`OverlayData`) that
:mod:`hydrobs.viz.scene` draws. A sampled overlay is found through the run's declarations
(``result.signals``, :mod:`hydrobs.contracts.signals`) by its role alone, whatever the key is
called; a run without declarations (a file of format version 1 or 2, or parts that declare
nothing) gets only the overlays given in ``meta``:

======================== ============== =============================================
role                     group          drawn as
======================== ============== =============================================
contact_force            truth, logs    green arrow: the true force on the task point
                                        (first two entries, thesis plane) [N]
contact_force_estimate   logs           orange arrow: the estimated force [N]
contour_bound            logs, truth    yellow band of half-width k_n(t) about the
                                        target surface [m] (wins over ``meta["k_n"]``)
task_reference           logs           marker at the reference point (first two
                                        entries) and the faint reference path [m]
joint_reference          logs           "ghost" robot at the joint reference [rad]
leakage                  truth          without ``meta["faults"]``: a fault onset where
                                        the true leakage coefficient starts to rise
fault_detection          logs           red halo from the first sample > 0.5 (0/1
                                        flags, one for the system or one per joint)
======================== ============== =============================================

The meta keys (wall, target surface, ``k_n`` formula, faults and detections, display options)
are listed in the :mod:`hydrobs.viz` docstring. A missing signal or key means no overlay; one
that is present but malformed gives a :class:`OverlayWarning` naming it and the expected
form, and that overlay is skipped (a cosmetic overlay never stops a playback). Thesis-plane
coordinates (x forward, y up) are kept here; the scene maps them to world (x, 0, y).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..contracts.signals import GROUPS

#: the result dict of each declaration group
_ATTR = {g: a for g, a in GROUPS.items() if g != "inputs"}


class OverlayWarning(UserWarning):
    """An overlay key is present in a run but not in the documented form; it is skipped."""


def _warn(key: str, expected: str, got: Any) -> None:
    text = repr(got)
    if len(text) > 80:
        text = text[:77] + "..."
    warnings.warn(f"viewer overlay {key}: expected {expected}, got {text}; this overlay is "
                  "skipped (see the key table in the hydrobs.viz docstring)",
                  OverlayWarning, stacklevel=3)


@dataclass(frozen=True)
class Line2:
    """A line in the thesis plane through ``point`` with unit ``direction`` (and the unit
    ``normal`` to its left, pointing to the free side), in m."""
    point: np.ndarray
    direction: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class FaultEvent:
    """A fault of actuator/joint ``joint`` (0-based) starting at ``onset`` [s] (None if only
    its detection is known), detected at ``detected`` [s] (None: not detected)."""
    joint: int
    onset: float | None
    detected: float | None
    label: str


@dataclass
class OverlayData:
    """Everything drawable that a run provides; absent items are None or empty."""
    wall: Line2 | None = None
    wall_side_from_start: bool = False   # wall given as wall_x / wall_y: side chosen later
    surface: Line2 | None = None
    band: np.ndarray | None = None       # (N,) half-width k_n(t) [m] at result.t
    force_true: np.ndarray | None = None  # (N, 2) thesis-plane force [N] on the task point
    force_est: np.ndarray | None = None   # (N, 2)
    q_ref: np.ndarray | None = None       # (N, nq) joint reference [rad]
    p_ref: np.ndarray | None = None       # (N, 2) task-point reference, thesis plane [m]
    faults: list[FaultEvent] = field(default_factory=list)
    trace: bool = True
    ghost: bool = True
    force_scale: float | None = None      # arrow length per force [m/N]; None: automatic

    def names(self) -> list[str]:
        """Names of the overlays present (for messages, legends and tests)."""
        out = []
        for name in ("wall", "surface", "band", "force_true", "force_est", "q_ref", "p_ref"):
            if getattr(self, name) is not None:
                out.append(name)
        if self.faults:
            out.append("faults")
        return out


def _vec2(key: str, v: Any) -> np.ndarray | None:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        _warn(key, "two finite numbers [x, y] in m (thesis plane)", v)
        return None
    return a


def _line_from_normal(point: np.ndarray, normal: np.ndarray) -> Line2:
    n = normal / np.linalg.norm(normal)
    d = np.array([n[1], -n[0]])       # normal is d rotated +90 deg: n = (-d_y, d_x)
    return Line2(point=point, direction=d, normal=n)


def _line_from_angle(point: np.ndarray, angle: float) -> Line2:
    d = np.array([math.cos(angle), math.sin(angle)])
    return Line2(point=point, direction=d, normal=np.array([-d[1], d[0]]))


def _declared(result: Any, role: str, groups: Sequence[str]) -> tuple[str, str] | None:
    """``(result attribute, key)`` of the first signal declared with ``role`` in ``groups``
    (declaration groups, e.g. "truth", "logs") that the run recorded, or None (also for a run
    without declarations)."""
    signals = getattr(result, "signals", None)
    if signals is None:
        return None
    for g in groups:
        for s in signals.signals(g):
            if s.role == role:
                attr = _ATTR[g]
                if s.name in (getattr(result, attr, None) or {}):
                    return attr, s.name
    return None


def _series(result: Any, n: int, groups: Sequence[str], role: str,
            cols: int | None, min_cols: int | None = None) -> tuple[str, np.ndarray] | None:
    """The signal declared with ``role`` in the given declaration groups ("logs", "truth")
    as a float (N, cols) array, or None. ``cols`` None: 1-D (N,). ``min_cols``: take the
    first ``cols`` of at least ``min_cols`` columns."""
    found = _declared(result, role, groups)
    if found is None:
        return None
    g, k = found
    d = getattr(result, g)
    name = f"{g}[{k!r}] (role {role})"
    try:
        a = np.asarray(d[k], dtype=float)
    except (TypeError, ValueError):
        _warn(name, "a numeric array with one row per sample", type(d[k]).__name__)
        return None
    if a.shape[:1] != (n,):
        _warn(name, f"one row per sample ({n} rows)", f"array of shape {a.shape}")
        return None
    if cols is None:
        if a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.ndim != 1:
            _warn(name, f"shape ({n},)", f"array of shape {a.shape}")
            return None
    else:
        if a.ndim == 1 and cols == 1:
            a = a[:, None]
        lo = cols if min_cols is None else min_cols
        if a.ndim != 2 or a.shape[1] < lo or (min_cols is None and a.shape[1] != cols):
            want = f"({n}, {cols})" if min_cols is None else f"({n}, >= {min_cols})"
            _warn(name, f"shape {want}", f"array of shape {a.shape}")
            return None
        a = a[:, :cols]
    return name, a


def _joint_index(key: str, v: Any, joint_names: Sequence[str]) -> int | None:
    if isinstance(v, str):
        if v in joint_names:
            return list(joint_names).index(v)
        _warn(key, f"a joint index or one of {list(joint_names)}", v)
        return None
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 0 <= v < len(joint_names):
        return int(v)
    _warn(key, f"a joint index 0..{len(joint_names) - 1} or a joint name", v)
    return None


def _first_rising(t: np.ndarray, flag: np.ndarray) -> float | None:
    on = np.flatnonzero(np.asarray(flag) > 0.5)
    return float(t[on[0]]) if on.size else None


def _detections(result: Any, t: np.ndarray, onsets: Mapping[int, Any], n_joints: int
                ) -> dict[int, float]:
    """Detection times per joint from the logged signal declared with role
    ``fault_detection`` (0/1 flags, one for the system or one per joint); {} without one."""
    found = _declared(result, "fault_detection", ("logs",))
    if found is None:
        return {}
    g, key = found
    n = t.shape[0]
    a = np.asarray(getattr(result, g)[key], dtype=float)
    name = f"{g}[{key!r}] (role fault_detection)"
    if a.shape[:1] != (n,) or a.ndim > 2:
        _warn(name, f"shape ({n},) or ({n}, n_joints)", f"shape {a.shape}")
        return {}
    if not np.all((a == 0) | (a == 1)):
        _warn(name, "flags 0 or 1", f"values in [{np.nanmin(a):g}, {np.nanmax(a):g}]")
        return {}
    detected: dict[int, float] = {}
    if a.ndim == 1:
        # one flag for the whole system: attribute it to the faulty joints (or joint 0)
        tdet = _first_rising(t, a)
        if tdet is not None:
            for j in (onsets or {0: None}):
                detected[j] = tdet
    else:
        for j in range(min(a.shape[1], n_joints)):
            tdet = _first_rising(t, a[:, j])
            if tdet is not None:
                detected[j] = tdet
    return detected


def read_overlays(result: Any, *, nq: int, joint_names: Sequence[str]) -> OverlayData:
    """Read the overlay keys of ``result`` (see the :mod:`hydrobs.viz` docstring).

    ``nq`` and ``joint_names`` are those of the robot that is played (to check ``q_d`` and to
    resolve joints named in ``meta["faults"]``).
    """
    meta: Mapping[str, Any] = getattr(result, "meta", None) or {}
    t = np.asarray(result.t, dtype=float)
    n = t.shape[0]
    out = OverlayData()

    # display options
    opts = meta.get("viz", {})
    if not isinstance(opts, Mapping):
        _warn("meta['viz']", "a dict of display options", opts)
        opts = {}
    out.trace = bool(opts.get("trace", True))
    out.ghost = bool(opts.get("ghost", True))
    if "force_scale" in opts:
        fs = opts["force_scale"]
        if isinstance(fs, (int, float)) and math.isfinite(fs) and fs > 0:
            out.force_scale = float(fs)
        else:
            _warn("meta['viz']['force_scale']", "a positive number in m/N", fs)

    # wall (chapter 4)
    if "wall" in meta:
        w = meta["wall"]
        if isinstance(w, Mapping) and "point" in w and "normal" in w:
            p = _vec2("meta['wall']['point']", w["point"])
            nv = _vec2("meta['wall']['normal']", w["normal"])
            if p is not None and nv is not None:
                if np.linalg.norm(nv) > 0:
                    out.wall = _line_from_normal(p, nv)
                else:
                    _warn("meta['wall']['normal']", "a non-zero vector", w["normal"])
        else:
            _warn("meta['wall']", "{'point': [x, y], 'normal': [nx, ny]}", w)
    elif "wall_x" in meta or "wall_y" in meta:
        key = "wall_x" if "wall_x" in meta else "wall_y"
        v = meta[key]
        if isinstance(v, (int, float)) and math.isfinite(v):
            if key == "wall_x":
                out.wall = _line_from_normal(np.array([float(v), 0.0]), np.array([-1.0, 0.0]))
            else:
                out.wall = _line_from_normal(np.array([0.0, float(v)]), np.array([0.0, 1.0]))
            out.wall_side_from_start = True
        else:
            _warn(f"meta[{key!r}]", "a finite number in m", v)

    # target surface (chapter 5)
    if "target_surface" in meta:
        s = meta["target_surface"]
        p = ang = None
        if isinstance(s, Mapping):
            if "point" in s:
                p = _vec2("meta['target_surface']['point']", s["point"])
            elif "x0" in s and "y0" in s:
                p = _vec2("meta['target_surface'][x0, y0]", [s["x0"], s["y0"]])
            ang = s.get("angle", s.get("theta"))
            if ang is None and "slope_deg" in s:
                ang = s["slope_deg"] * math.pi / 180.0 if isinstance(
                    s["slope_deg"], (int, float)) else s["slope_deg"]
        if p is not None and isinstance(ang, (int, float)) and math.isfinite(ang):
            out.surface = _line_from_angle(p, float(ang))
        elif p is not None or not isinstance(s, Mapping) or ang is None:
            _warn("meta['target_surface']", "{'point': [x, y] (or 'x0', 'y0'), 'angle' (or "
                  "'theta'): rad (or 'slope_deg': deg)}", s)

    # contouring band: logged k_n(t) wins over the formula in meta
    found = _series(result, n, ("logs", "truth"), "contour_bound", None)
    if found is not None:
        out.band = np.abs(found[1])
    elif "k_n" in meta:
        k = meta["k_n"]
        rate = k.get("l", k.get("rate")) if isinstance(k, Mapping) else None
        if (isinstance(k, Mapping) and isinstance(rate, (int, float))
                and all(isinstance(k.get(c), (int, float)) for c in ("k_0", "k_inf"))):
            out.band = (k["k_0"] - k["k_inf"]) * np.exp(-rate * t) + k["k_inf"]
        else:
            _warn("meta['k_n']", "{'k_0': m, 'k_inf': m, 'l' (or 'rate'): 1/s}", k)
    if out.band is not None and out.surface is None:
        _warn("k_n", "a target surface (meta['target_surface']) to draw the band around",
              "no target surface")
        out.band = None

    # contact forces (chapter 4)
    found = _series(result, n, ("truth", "logs"), "contact_force", 2, min_cols=2)
    out.force_true = found[1] if found else None
    found = _series(result, n, ("logs",), "contact_force_estimate", 2, min_cols=2)
    out.force_est = found[1] if found else None

    # references
    found = _series(result, n, ("logs",), "joint_reference", nq)
    out.q_ref = found[1] if found else None
    found = _series(result, n, ("logs",), "task_reference", 2, min_cols=2)
    out.p_ref = found[1] if found else None

    # faults (chapter 3)
    onsets: dict[int, tuple[float, str]] = {}
    if "faults" in meta:
        fl = meta["faults"]
        if isinstance(fl, Sequence) and not isinstance(fl, str):
            for i, f in enumerate(fl):
                key = f"meta['faults'][{i}]"
                if not (isinstance(f, Mapping) and "joint" in f and "onset" in f):
                    _warn(key, "{'joint': index or name, 'onset': s, 'label': str}", f)
                    continue
                j = _joint_index(key + "['joint']", f["joint"], joint_names)
                on = f["onset"]
                if j is None:
                    continue
                if not (isinstance(on, (int, float)) and math.isfinite(on)):
                    _warn(key + "['onset']", "a time in s", on)
                    continue
                onsets[j] = (float(on), str(f.get("label", f"fault at {joint_names[j]}")))
        else:
            _warn("meta['faults']", "a list of {'joint': ..., 'onset': ...}", fl)
    if not onsets:
        # no fault list: onsets where the true leakage coefficient starts to rise
        found = _declared(result, "leakage", ("truth",))
        if found is not None:
            c = np.asarray(getattr(result, found[0])[found[1]], dtype=float)
            if c.ndim == 1:
                c = c[:, None]
            if c.ndim == 2 and c.shape[0] == n and np.all(np.isfinite(c)):
                for j in range(min(c.shape[1], len(joint_names))):
                    rise = c[:, j] - c[0, j]
                    if rise.max() > 0:
                        on = np.flatnonzero(rise > 1e-6 * rise.max())
                        onsets[j] = (float(t[on[0]]),
                                     f"leakage fault at {joint_names[j]}")
    detected: dict[int, float] = {}
    if "fault_detections" in meta:
        dl = meta["fault_detections"]
        if isinstance(dl, Sequence) and not isinstance(dl, str):
            for i, d in enumerate(dl):
                key = f"meta['fault_detections'][{i}]"
                if not (isinstance(d, Mapping) and "joint" in d and "time" in d):
                    _warn(key, "{'joint': index or name, 'time': s}", d)
                    continue
                j = _joint_index(key + "['joint']", d["joint"], joint_names)
                if j is not None and isinstance(d["time"], (int, float)):
                    detected[j] = float(d["time"])
        else:
            _warn("meta['fault_detections']", "a list of {'joint': ..., 'time': ...}", dl)
    else:
        detected = _detections(result, t, onsets, len(joint_names))
    for j in sorted(set(onsets) | set(detected)):
        on, label = onsets.get(j, (None, f"fault at {joint_names[j]}"))
        out.faults.append(FaultEvent(joint=j, onset=on, detected=detected.get(j), label=label))
    return out
