"""The multi-rate sample-and-hold simulation loop: :func:`simulate`.

Semantics (written down exactly, as Drake's ``ZeroOrderHold`` does)
------------------------------------------------------------------
* Time is an integer plant-step counter ``k``; ``t_k = k / f_plant`` with
  ``f_plant = 1 / dt_plant`` rounded to an integer when it is one (within 1e-9, as for the
  thesis's 1e-4 s), so ``t_k`` is the double nearest to the exact ``k * dt_plant`` and time
  never accumulates round-off (100 s at 1e-4 s ends at exactly ``t = 100.0``).
* The controller period is ``dt_ctrl = r * dt_plant`` with an integer ``r`` (within 1e-9
  relative, else :class:`ParameterError`). Controller tick ``i`` is plant step ``k = i r``.
* At t = 0: ``y0 = plant.measure(0, x0)``, ``controller.reset(0, y0)``, then at every tick
  ``t_i`` (including t = 0): ``y = plant.measure(t_i, x)``; ``u_cmd, logs = controller.step(t_i,
  y)``; ``u, n = plant.saturate(u_cmd)`` (``n`` clipped entries are counted); the sample
  ``(t_i, x, u, u_cmd, y, logs, plant.truth(t_i, x, u))`` is recorded; then ``u`` is held
  constant (zero-order hold) over the ``r`` plant steps to the next tick. The controller is not
  called at ``t_end`` (a 100 s run at 1 kHz makes 100 000 calls, samples at 0 ... 99.999 s); the
  state at ``t_end`` is ``result.x_final`` (``result.t_final == t_end``).
* Plant step: classical fixed-step RK4 (4 ``deriv`` calls, stage times ``t_k``,
  ``t_k + h/2``, ``t_k + h/2``, ``t_{k+1}``, input held). After each step the new state is
  checked for NaN/inf (a fast dot-product test, confirmed entry by entry), then
  ``plant.post_step(x)`` may clamp it in place (counted) and ``plant.check_state(t, x)`` may
  report a physical divergence. Any bad value stops the run with
  :class:`~hydrobs.errors.SimulationDivergedError` naming the time, the subsystem ("plant" or
  "controller"), the index and label, and carrying the partial :class:`SimResult` (every sample
  recorded before the failure; ``x_final`` = last good state). A non-finite controller output
  is the same error with subsystem "controller" (the failing tick is not recorded).
* Ctrl-C (KeyboardInterrupt) during the loop: by default (``on_interrupt="raise"``) a
  :class:`SimulationInterrupted` (a KeyboardInterrupt subclass, so a command-line run still
  stops) is raised carrying ``partial_result`` (status "interrupted"); with
  ``on_interrupt="return"`` that partial result is returned instead.
* Deterministic: no randomness and no wall-clock dependence, so the same inputs give
  bit-identical arrays (only ``counters["wall_time_s"]`` differs between runs).

Float path: a plant may also define ``deriv_floats(t, x, u) -> sequence of floats`` taking
``x`` as a list and ``u`` as a tuple of Python floats (same values as ``deriv``). The loop then
runs the same RK4 formulas on lists of floats, in the same operation order, so the results are
bit-identical to the array path while skipping the array round trips that dominate a small
state (8 entries). On this path ``post_step`` and ``check_state`` receive the state as a list
of floats (index access; ``post_step`` assigns entries in place), so a plant with
``deriv_floats`` must accept lists in its hooks.

Flat truth: a plant may also define ``truth_layout`` (a tuple of ``(key, shape)`` pairs) and
``truth_flat(t, x, u) -> sequence of floats`` (``x`` a list, ``u`` a tuple of Python floats):
the entries of ``truth(t, x, u)`` raveled and concatenated in layout order (same values). The
loop then records the truth of a tick as one row of one array, instead of one write per key,
and splits it into the ``truth`` dict of named arrays at the end; ``truth`` itself is not
called.

Speed: the inner loop makes 4 ``deriv`` calls and about 12 small array operations per plant
step, with every attribute lookup hoisted; the hooks ``post_step`` / ``check_state`` are only
called when the plant overrides them. Recording happens at the controller rate into arrays
allocated once from the first sample.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from typing import Any, Mapping

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import ParameterError, ShapeError, SimulationDivergedError
from .interfaces import Controller, Plant
from .result import SimResult, jsonable, library_versions

_REL_TOL = 1e-9


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`simulate`; ``partial_result`` holds every sample recorded so far
    (status "interrupted")."""

    def __init__(self, message: str, partial_result: SimResult) -> None:
        super().__init__(message)
        self.partial_result = partial_result


def _overrides(obj: Any, name: str) -> bool:
    """True if ``obj`` defines ``name`` other than the do-nothing default of :class:`Plant`."""
    meth = getattr(type(obj), name, None)
    if meth is None:
        return False
    return meth is not getattr(Plant, name)


def _integer_ratio(name: str, value: float, what: str, fix: str) -> int:
    n = round(value)
    if n < 1 or abs(value - n) > _REL_TOL * max(abs(value), 1.0):
        raise ParameterError(f"{name} = {value!r} must be a whole number >= 1 ({what}); {fix}")
    return int(n)


def _alloc(group: str, sample: Mapping[str, Any], n: int) -> dict[str, np.ndarray]:
    if not isinstance(sample, Mapping):
        raise ShapeError(f"{group} must be a dict of named arrays, got {type(sample).__name__}")
    out = {}
    for k, v in sample.items():
        a = np.asarray(v)
        if a.dtype.kind not in "biuf":
            raise ShapeError(f"{group}[{k!r}] has dtype {a.dtype}; record only numbers or bools")
        out[str(k)] = np.zeros((n,) + a.shape, dtype=bool if a.dtype.kind == "b" else float)
    return out


def _flat_layout(layout) -> tuple[list, int]:
    """[(key, shape, offset, size)], total width of a ``truth_layout``."""
    out, off = [], 0
    try:
        for key, shape in layout:
            shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(n) for n in shape)
            size = int(np.prod(shape)) if shape else 1
            out.append((str(key), shape, off, size))
            off += size
    except (TypeError, ValueError):
        raise ShapeError(f"plant.truth_layout must be a tuple of (key, shape) pairs, got "
                         f"{layout!r}") from None
    return out, off


def _record(group: str, store: dict[str, np.ndarray], sample: Mapping[str, Any], i: int,
            t: float) -> None:
    if len(sample) != len(store):
        raise ShapeError(f"{group} at t = {t:g} s has keys {sorted(sample)}, but the first sample "
                         f"had {sorted(store)}; return the same keys at every call")
    for k, arr in store.items():
        arr[i] = sample[k]


class _StepsInterrupted(KeyboardInterrupt):
    """Ctrl-C inside the float path's plant steps, with the last completed step."""

    def __init__(self, xl, k_done, n_cl):
        super().__init__()
        self.xl, self.k_done, self.n_cl = xl, k_done, n_cl


@functools.lru_cache(maxsize=None)
def _float_advancer(nx: int):
    """The float path's plant-step loop for an ``nx``-entry state, with the RK4 arithmetic
    written out entry by entry (generated once per state size, like ``collections.namedtuple``
    does), which halves the loop's own cost against list comprehensions. Each entry uses the
    operation order of the array path (``x + h2 * k1``; ``x + h6 * (k1 + k4) + h3 * (k2 +
    k3)``), so both paths give bit-identical states.

    ``advance(f, xl, ul, k, k_end, rate, h, h2, h3, h6, post, check, XP)`` integrates steps
    ``k .. k_end - 1`` and returns ``(xl, k_done, n_clamped, bad)``; ``bad`` is None or
    ``(t, index, what)`` for the first bad step (``xl``, ``k_done``: the last good state).
    """
    X = [f"x{j}" for j in range(nx)]

    def row(fmt):
        return ", ".join(fmt.format(j=j) for j in range(nx))

    src = f"""
def advance(f, xl, ul, k, k_end, rate, h, h2, h3, h6, post, check, XP):
    isf = _isfinite
    n_cl = 0
    k_done = k
    {", ".join(X)}, = xl
    tn = k / rate
    try:
        while k < k_end:
            tk = tn                 # = k / rate
            tm = (k + 0.5) / rate
            k += 1
            tn = k / rate
            {row("a{j}")}, = f(tk, xl, ul)
            {row("b{j}")}, = f(tm, [{row("x{j} + h2 * a{j}")}], ul)
            {row("c{j}")}, = f(tm, [{row("x{j} + h2 * b{j}")}], ul)
            {row("d{j}")}, = f(tn, [{row("x{j} + h * c{j}")}], ul)
            xn = [{row("x{j} + h6 * (a{j} + d{j}) + h3 * (b{j} + c{j})")}]
            if not isf(sum(xn)):
                bad = [j for j, a in enumerate(xn) if not isf(a)]
                if bad:
                    return xl, k_done, n_cl, (tn, bad[0],
                                              f"state became non-finite (value {{xn[bad[0]]}})")
            if post is not None:
                n_cl += post(xn)
            if check is not None:
                r = check(tn, xn)
                if r is not None:
                    return xl, k_done, n_cl, (tn, int(r[0]), f"state diverged ({{r[1]}})")
            xl = xn
            k_done = k
            {", ".join(X)}, = xl
            if XP is not None:
                XP[k] = xl
    except KeyboardInterrupt:
        raise _StepsInterrupted(xl, k_done, n_cl) from None
    return xl, k_done, n_cl, None
"""
    ns = {"_isfinite": math.isfinite, "_StepsInterrupted": _StepsInterrupted}
    exec(compile(src, f"<hydrobs.sim.loop float RK4, nx={nx}>", "exec"), ns)
    return ns["advance"]


def simulate(plant: Plant, controller: Controller, *, t_end: float, x0,
             dt_plant: float = 1e-4, dt_ctrl: float = 1e-3, progress: bool = False,
             name: str = "", record_plant_rate: bool = False,
             meta: Mapping[str, Any] | None = None, on_interrupt: str = "raise",
             use_floats: bool = True) -> SimResult:
    """Run ``plant`` under ``controller`` from ``x0`` over [0, ``t_end``] (semantics in the
    module docstring).

    Parameters
    ----------
    plant : Plant
        The continuous "true" system (``deriv``, ``measure``, optional hooks).
    controller : Controller
        Sampled controller; its ``dt`` must equal ``dt_ctrl``.
    t_end : float
        Horizon [s]; a whole number of plant steps.
    x0 : array_like, shape (plant.nx,)
        Initial true state.
    dt_plant : float
        Plant RK4 step [s] (thesis: 1e-4 s).
    dt_ctrl : float
        Controller period [s] (thesis: 1e-3 s); an integer multiple of ``dt_plant``.
    progress : bool
        Print a progress line to stderr about every 5 %.
    name : str
        Run name (recorded; used in progress lines and file names by the scenarios).
    record_plant_rate : bool
        Also record the state after every plant step (``result.t_plant``, ``result.x_plant``).
    meta : dict, optional
        Free-form JSON-able scenario data stored in ``result.meta`` (``"robot"`` is filled from
        ``plant.params()["robot"]`` when absent).
    on_interrupt : {"raise", "return"}
        What Ctrl-C does: raise :class:`SimulationInterrupted` (default) or return the partial
        result.

    use_floats : bool
        Use the plant's ``deriv_floats`` when it has one (the float path, see the module
        docstring); False forces the array path (same numbers, bit for bit).

    Returns
    -------
    SimResult
        Status "completed" (or "interrupted" with ``on_interrupt="return"``).

    Raises
    ------
    ParameterError
        Bad step sizes, horizon, rate ratio or controller period (before any integration).
    SimulationDivergedError
        Non-finite/diverging plant state or non-finite controller output, with the partial
        result.
    """
    # ------------------------------------------------------------------ checks (before running)
    for attr in ("deriv", "measure", "state_labels", "input_labels"):
        if not hasattr(plant, attr):
            raise ParameterError(f"plant {type(plant).__name__} has no {attr!r}; derive it "
                                 "from hydrobs.sim.Plant")
    for attr in ("reset", "step"):
        if not hasattr(controller, attr):
            raise ParameterError(f"controller {type(controller).__name__} has no {attr!r}; "
                                 "derive it from hydrobs.sim.Controller")
    if on_interrupt not in ("raise", "return"):
        raise ParameterError(f"on_interrupt = {on_interrupt!r}; use 'raise' or 'return'")
    x_labels = [str(s) for s in plant.state_labels]
    u_labels = [str(s) for s in plant.input_labels]
    nx, nu = len(x_labels), len(u_labels)
    if nx == 0:
        raise ParameterError(f"plant {type(plant).__name__} has no state_labels; give one label "
                             "per state entry")
    x = as_vector("x0", x0, nx).copy()
    h = check_positive("dt_plant", dt_plant, "s", "The thesis uses 1e-4 s.")
    dt_c = check_positive("dt_ctrl", dt_ctrl, "s", "The thesis uses 1e-3 s.")
    t_end = check_positive("t_end", t_end, "s")
    ratio = _integer_ratio("dt_ctrl/dt_plant", dt_c / h, "the controller period must be a whole "
                           "number of plant steps", "choose e.g. dt_plant=1e-4, dt_ctrl=1e-3")
    n_steps = _integer_ratio("t_end/dt_plant", t_end / h, "the horizon must be a whole number "
                             "of plant steps", f"round t_end to a multiple of {h:g} s")
    c_dt = getattr(controller, "dt", None)
    try:
        c_dt = float(c_dt)
    except (TypeError, ValueError):
        raise ParameterError(f"controller {type(controller).__name__} has dt = {c_dt!r}; set "
                             f"its period attribute dt to dt_ctrl = {dt_c:g} s") from None
    if not abs(c_dt - dt_c) <= _REL_TOL * dt_c:
        raise ParameterError(f"controller.dt = {c_dt:g} s differs from dt_ctrl = {dt_c:g} s; the "
                             "controller must be built for the period it is run at")
    rate = 1.0 / h
    if abs(rate - round(rate)) <= _REL_TOL * rate:
        rate = float(round(rate))
    n_ticks = -(-n_steps // ratio)

    # ------------------------------------------------------------------ storage
    T = np.empty(n_ticks)
    X = np.empty((n_ticks, nx))
    U = np.empty((n_ticks, nu))
    UC = np.empty((n_ticks, nu))
    XP = np.empty((n_steps + 1, nx)) if record_plant_rate else None
    if XP is not None:
        XP[0] = x
    ys = logs_s = truth_s = None
    truth_flat = getattr(plant, "truth_flat", None) if hasattr(plant, "truth") else None
    TR = None
    if truth_flat is not None:
        tr_layout, tr_width = _flat_layout(getattr(plant, "truth_layout", None) or ())
        TR = np.empty((n_ticks, tr_width))
    counters: dict[str, Any] = {"plant_steps": 0, "controller_calls": 0, "saturated_ticks": 0,
                                "saturated_entries": 0, "clamped_entries": 0}
    p_params = dict(plant.params()) if hasattr(plant, "params") else {}
    c_params = dict(controller.params()) if hasattr(controller, "params") else {}
    params = {"plant": jsonable(p_params), "controller": jsonable(c_params),
              "plant_type": f"{type(plant).__module__}.{type(plant).__qualname__}",
              "controller_type": f"{type(controller).__module__}.{type(controller).__qualname__}",
              "rates": {"dt_plant": h, "dt_ctrl": dt_c, "t_end": t_end, "ratio": ratio,
                        "integrator": "RK4 (classical, fixed step)", "hold": "zero-order"},
              "x0": x.tolist()}
    meta_d = dict(jsonable(dict(meta or {})))
    if "robot" not in meta_d and p_params.get("robot") is not None:
        meta_d["robot"] = jsonable(p_params["robot"])
    wall0 = time.perf_counter()

    def build(status: str, message: str, n: int, k_last: int, x_last: np.ndarray) -> SimResult:
        counters["plant_steps"] = k_last
        counters["wall_time_s"] = time.perf_counter() - wall0
        return SimResult(
            t=T[:n].copy(), x=X[:n].copy(), u=U[:n].copy(), u_cmd=UC[:n].copy(),
            y={k: v[:n].copy() for k, v in (ys or {}).items()},
            logs={k: v[:n].copy() for k, v in (logs_s or {}).items()},
            truth=({k: v[:n].copy() for k, v in (truth_s or {}).items()} if TR is None else
                   {k: TR[:n, off:off + size].reshape((n,) + shape).copy()
                    for k, shape, off, size in tr_layout}),
            labels={"x": x_labels, "u": u_labels}, status=status, message=message,
            counters=dict(counters), params=params, versions=library_versions(), meta=meta_d,
            name=name, t_final=k_last / rate, x_final=np.array(x_last),
            t_plant=(np.arange(k_last + 1) / rate) if XP is not None else None,
            x_plant=XP[:k_last + 1].copy() if XP is not None else None)

    def diverged(t: float, subsystem: str, index: int, what: str, n_rec: int, k_last: int,
                 x_last: np.ndarray) -> SimulationDivergedError:
        label = (x_labels if subsystem == "plant" else u_labels)[index]
        var = "x" if subsystem == "plant" else "u_cmd"
        msg = (f"{subsystem} {what} at t = {t:.6g} s: {var}[{index}] ({label}); the run stopped "
               f"and err.partial_result holds the {n_rec} samples recorded before. "
               + ("Check the gains and the plant parameters, or reduce dt_plant."
                  if subsystem == "plant" else "Check the controller's gains and inputs."))
        return SimulationDivergedError(msg, time=t, subsystem=subsystem, index=index,
                                       partial_result=build("diverged", msg, n_rec, k_last, x_last))

    deriv = plant.deriv
    fast = getattr(plant, "deriv_floats", None) if use_floats else None
    advance = _float_advancer(nx) if fast is not None else None
    measure = plant.measure
    saturate = plant.saturate if hasattr(plant, "saturate") else None
    truth = plant.truth if hasattr(plant, "truth") else None
    post = plant.post_step if _overrides(plant, "post_step") else None
    check = plant.check_state if _overrides(plant, "check_state") else None
    isfinite = math.isfinite
    h2, h3, h6 = 0.5 * h, h / 3.0, h / 6.0
    report_every = max(1, n_ticks // 20) if progress else n_ticks + 1
    label = name or type(plant).__name__

    n_rec = k_done = 0
    xl = None            # the state as a list of floats inside a tick on the float path
    x_fl = None          # the state at the tick as a list of floats, when known
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            y = measure(0.0, x)
            controller.reset(0.0, y)
            for i in range(n_ticks):
                k0 = i * ratio
                t = k0 / rate
                if i:
                    y = measure(t, x)
                u_cmd, logs = controller.step(t, y)
                counters["controller_calls"] += 1
                u_cmd = np.asarray(u_cmd, dtype=float)
                if u_cmd.shape != (nu,):
                    raise ShapeError(f"controller.step returned an input of shape {u_cmd.shape} "
                                     f"at t = {t:g} s; the plant takes shape ({nu},) "
                                     f"({', '.join(u_labels)})")
                if not isfinite(sum(u_cmd.tolist())):      # a finite sum: all finite
                    bad = np.flatnonzero(~np.isfinite(u_cmd))
                    if bad.size:
                        raise diverged(t, "controller", int(bad[0]),
                                       f"output became non-finite (u_cmd = {u_cmd.tolist()})",
                                       n_rec, k_done, x)
                if saturate is not None:
                    u, n_clip = saturate(u_cmd)
                    u = np.array(u, dtype=float)
                else:
                    u, n_clip = u_cmd.copy(), 0
                if n_clip:
                    counters["saturated_ticks"] += 1
                    counters["saturated_entries"] += int(n_clip)
                u.flags.writeable = False      # the held input: the plant must not change it
                ul = tuple(u.tolist())
                if TR is not None:
                    if x_fl is None:
                        x_fl = x.tolist()
                    tr = truth_flat(t, x_fl, ul)
                    if len(tr) != tr_width:
                        raise ShapeError(f"plant.truth_flat returned {len(tr)} values at t = "
                                         f"{t:g} s; plant.truth_layout has {tr_width}")
                    TR[i] = tr
                else:
                    tr = truth(t, x, u) if truth is not None else {}
                if i == 0:
                    ys = _alloc("plant.measure()", y, n_ticks)
                    logs_s = _alloc("controller logs", logs, n_ticks)
                    if TR is None:
                        truth_s = _alloc("plant.truth()", tr, n_ticks)
                T[i] = t
                X[i] = x
                U[i] = u
                UC[i] = u_cmd
                _record("plant.measure()", ys, y, i, t)
                _record("controller logs", logs_s, logs, i, t)
                if TR is None:
                    _record("plant.truth()", truth_s, tr, i, t)
                n_rec = i + 1
                if progress and (i % report_every == 0) and i:
                    wall = time.perf_counter() - wall0
                    print(f"{label}: {100.0 * i / n_ticks:5.1f} %  t = {t:.3f} / {t_end:g} s  "
                          f"({wall:.1f} s wall, {t / wall:.2f}x real time)", file=sys.stderr,
                          flush=True)

                # ---------------------------------------------- plant steps, input held
                k_end = min(k0 + ratio, n_steps)
                k = k0
                if fast is None:
                    while k < k_end:
                        tk = k / rate
                        tm = (k + 0.5) / rate
                        k += 1
                        tn = k / rate
                        k1 = deriv(tk, x, u)
                        k2 = deriv(tm, x + h2 * k1, u)
                        k3 = deriv(tm, x + h2 * k2, u)
                        k4 = deriv(tn, x + h * k3, u)
                        xn = x + h6 * (k1 + k4) + h3 * (k2 + k3)
                        if not isfinite(xn @ xn):
                            bad = np.flatnonzero(~np.isfinite(xn))
                            if bad.size:
                                raise diverged(tn, "plant", int(bad[0]),
                                               f"state became non-finite (value {xn[bad[0]]})",
                                               n_rec, k_done, x)
                        if post is not None:
                            n_cl = post(xn)
                            if n_cl:
                                counters["clamped_entries"] += int(n_cl)
                        if check is not None:
                            r = check(tn, xn)
                            if r is not None:
                                raise diverged(tn, "plant", int(r[0]), f"state diverged ({r[1]})",
                                               n_rec, k_done, x)
                        x = xn
                        k_done = k
                        if XP is not None:
                            XP[k] = x
                    x_fl = None
                else:
                    xl = x.tolist() if x_fl is None else x_fl
                    if i == 0:
                        n_out = len(fast(t, xl, ul))
                        if n_out != nx:
                            raise ShapeError(f"plant.deriv_floats returned {n_out} values; the "
                                             f"state has {nx} ({', '.join(x_labels)})")
                    xl, k_done, n_cl, bad = advance(fast, xl, ul, k, k_end, rate,
                                                    h, h2, h3, h6, post, check, XP)
                    if n_cl:
                        counters["clamped_entries"] += int(n_cl)
                    if bad is not None:
                        raise diverged(bad[0], "plant", bad[1], bad[2], n_rec, k_done,
                                       np.array(xl))
                    x = np.array(xl)
                    x_fl = xl
                    xl = None
    except KeyboardInterrupt as exc:
        if isinstance(exc, _StepsInterrupted):       # inside the float path's steps
            xl, k_done = exc.xl, exc.k_done
            counters["clamped_entries"] += exc.n_cl
        msg = f"interrupted at t = {k_done / rate:.6g} s after {n_rec} samples"
        res = build("interrupted", msg, n_rec, k_done, x if xl is None else np.array(xl))
        if on_interrupt == "return":
            print(f"{label}: {msg}", file=sys.stderr, flush=True)
            return res
        raise SimulationInterrupted(msg, res) from None
    if progress:
        wall = time.perf_counter() - wall0
        print(f"{label}: 100.0 %  t = {t_end:g} s  ({wall:.1f} s wall, "
              f"{t_end / wall:.2f}x real time)", file=sys.stderr, flush=True)
    return build("completed", "", n_rec, k_done, x)
