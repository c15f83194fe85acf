"""Integrators of the plant over one hold interval: :class:`RK4` (classical, fixed step; the
default and the thesis's), :class:`ProjectedRK4` (RK4 on the projected ODE of a plant that clips
its state to a box: the crossings located within the step, for clamped plants) and
:class:`DormandPrince54` (embedded 5(4) pair with error control), chosen with
``simulate(..., integrator=...)``.

Between two controller ticks ``t_i`` and ``t_{i+1}`` the input ``u`` is held (zero-order hold,
see :mod:`hydrobs.sim.loop`), so the plant is the smooth (or piecewise smooth) ODE
``x_dot = f(t, x, u)`` with ``u`` constant. The simulator asks the integrator's *stepper* to
carry the state from ``t_i`` to ``t_{i+1}`` (:meth:`Stepper.advance`); every stage time lies in
``[t_i, t_{i+1}]`` and the last step lands exactly on ``t_{i+1}``.

Clock (:class:`Clock`): time is an integer plant-step counter ``k``, ``t_k = k / f_plant``
with ``f_plant = 1 / dt_plant``; tick ``i`` is ``k = i r`` (``r = dt_ctrl / dt_plant``).

RK4 (``h = dt_plant``), one step from ``t_k`` (``h2 = h / 2``, ``h3 = h / 3``, ``h6 = h / 6``)::

    k1 = f(t_k, x)                  k2 = f(t_k + h/2, x + h2 k1)
    k3 = f(t_k + h/2, x + h2 k2)    k4 = f(t_{k+1}, x + h k3)
    x_{k+1} = x + h6 (k1 + k4) + h3 (k2 + k3)

with the stage times from the counter (``(k + 1/2) / f_plant``, ``(k + 1) / f_plant``) and each
entry computed in exactly this operation order. The last stage is evaluated at the left limit
of ``t_{k+1}`` (the largest float below it, ``math.nextafter``): a step integrates over
``[t_k, t_{k+1})``, so a signal that switches at a step boundary (a disturbance step, a force
step, a fault onset on the time grid, written ``t >= T``) acts from the step that starts
there and not already in the last stage of the step before (which made the error of such a
run first order in the step, not fourth). This is how Simulink's fixed-step solvers treat a
Step block (its output is held through a major step). A smooth signal sees its time moved by
one ulp. Dormand-Prince evaluates the stages that fall on the tick end the same way.

Dormand-Prince 5(4) (Dormand & Prince 1980; Hairer, Norsett & Wanner, *Solving ODEs I*,
sec. II.4-5, code DOPRI5), one trial step of size ``h`` from ``(t, x)``::

    k_1 = f(t, x),   k_s = f(t + c_s h, y_s),   y_s = x + h sum_{j<s} a_sj k_j  (s = 2..6)
    x_new = x + h sum_j b_j k_j,   k_7 = f(t + h, x_new),   e = h sum_j (b_j - b^_j) k_j
    err = sqrt(mean_i (e_i / (atol_i + rtol max(|x_i|, |x_new,i|)))^2)

(tableau ``_C``, ``_A``, ``_B``, ``_E`` below: Hairer et al. Table II.5.2; the 5th-order
solution is propagated, the embedded 4th-order one ``b^`` only measures the error). The step
is accepted when ``err <= 1``; ``k_7`` is the next step's ``k_1`` (first same as last).
Step size: Hairer's PI controller, ``h_new = h / fac``, ``fac = err^(0.2 - 0.75 beta) /
err_old^beta / 0.9`` with ``beta = 0.04``, ``fac`` limited to [1/10, 5] (the step grows at
most 10x and shrinks at most 5x), no growth right after a rejection, a rejected step retried
with ``h / min(5, err^0.17 / 0.9)``.

Restart at each tick: the input changed, so ``k_1`` is evaluated afresh and the controller's
memory ``err_old`` is reset; the step size carries over (capped by ``h_max``) and the last
step of the interval is set to end exactly on ``t_{i+1}`` (shortened, or stretched by at most
1 % rather than leaving a sliver). Non-smooth plants: ``post_step`` and ``check_state`` run
after every accepted step (if ``post_step`` changed the state, ``k_1`` of the next step is
evaluated afresh). A stage or trial state that is not finite rejects the step without
evaluating ``f`` there (the step shrinks 5x); a step below ten units in the last place of
``t_{i+1}`` stops the run as a divergence. Stiffness diagnostic (Hairer's test):
``h |lambda| ~ h ||k_7 - k_6|| / ||x_new - y_6||`` above 3.25 means the step was limited by
stability, not accuracy; such accepted steps are counted
(``counters["integrator_stiff_steps"]``): many of them say the plant is stiff at this
tolerance, where the fixed-step RK4 (or a looser tolerance) is cheaper.

==========  ==============================================================================
symbol      meaning
==========  ==============================================================================
t_i         controller tick i [s]; the hold interval is [t_i, t_{i+1}]
h           step [s] (RK4: ``dt_plant``; DP54: chosen by the error control)
x, u        plant state (the plant's units), held input
k_j         stage derivatives f(t + c_j h, y_j, u)
rtol, atol  relative tolerance [1], absolute tolerance per state entry [entry's unit]
err         scaled RMS norm of the embedded error estimate [1]
==========  ==============================================================================

Arithmetic: both methods compute on tuples of Python floats with small compiled kernels
(:func:`hydrobs._jit.kernel`; uncompiled they are the same functions run by Python). The state
and the stage derivatives of the current step sit in the rows of a small array, so each
derivative, which arrives as a tuple, is read once. The kernels are the same on the float path
(``plant.deriv_floats``) and the array path (``plant.deriv``, fed with arrays made from the
tuples), so both paths give bit-identical states. Floating-point operations are IEEE (no
fast-math, no fused multiply-add), so RK4 gives the same bits as the formulas above evaluated
with numpy arrays or Python floats.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Callable, NamedTuple

import numpy as np

from .._jit import entry_point, jit_enabled, kernel
from ..errors import ParameterError

__all__ = ["Clock", "Integrator", "Stepper", "RK4", "ProjectedRK4", "DormandPrince54",
           "resolve_integrator"]


class Clock(NamedTuple):
    """The simulator's integer clock (see :mod:`hydrobs.sim.loop`).

    Attributes
    ----------
    rate : float
        ``f_plant = 1 / dt_plant`` [1/s] (rounded to an integer when it is one within 1e-9).
    dt_plant : float
        Plant clock period [s].
    dt_ctrl : float
        Controller period [s] (``ratio`` plant periods).
    ratio : int
        Plant periods per controller period.
    n_steps : int
        Plant periods in the horizon (``t_end = n_steps / rate``).
    n_ticks : int
        Controller ticks (calls) in the horizon.
    t_end : float
        The horizon [s] as given (``n_steps / rate`` within 1e-9 relative).
    """

    rate: float
    dt_plant: float
    dt_ctrl: float
    ratio: int
    n_steps: int
    n_ticks: int
    t_end: float


# ---------------------------------------------------------------------------------- kernels
# The state and the stage derivatives of the current step live in the rows of a float array
# ``buf`` (row 0: the state x), so that each derivative, which arrives as a tuple, is read
# (unboxed) once; each kernel returns the next stage state as a tuple for the plant.

def _with_item(tup, i, v):
    """``tup`` with entry ``i`` replaced by ``v`` (compiled: numba's ``tuple_setitem``)."""
    return tup[:i] + (v,) + tup[i + 1:]


def _store(buf, row, x):
    """``buf[row] = x`` (``x`` a tuple)."""
    for i in range(len(x)):
        buf[row, i] = x[i]


def _rk4_stage(buf, j, k, c):
    """RK4: ``buf[j] = k`` and the next stage state ``x + c k`` (``x = buf[0]``), entry by
    entry."""
    out = k
    for i in range(len(k)):
        buf[j, i] = k[i]
        out = _with_item(out, i, buf[0, i] + c * k[i])
    return out


def _rk4_update(buf, k4, h3, h6):
    """RK4: ``x + h6 (k1 + k4) + h3 (k2 + k3)`` entry by entry (``x, k1, k2, k3 = buf[0:4]``),
    stored in ``buf[0]``; returns ``(x_new, finite)``, ``finite`` True when the sum of the new
    entries is finite (then every entry is)."""
    out = k4
    s = 0.0
    for i in range(len(k4)):
        v = buf[0, i] + h6 * (buf[1, i] + k4[i]) + h3 * (buf[2, i] + buf[3, i])
        s += v
        buf[0, i] = v
        out = _with_item(out, i, v)
    return out, math.isfinite(s)


def _rk_stage(buf, j, k, h, a, rows, dest):
    """Explicit Runge-Kutta stage: ``buf[j] = k``, then ``y = x + h (a_0 k_r0 + a_1 k_r1 + ...)``
    (``x = buf[0]``, ``k_rm = buf[rows[m]]``, the sum from the left) entry by entry, stored in
    ``buf[dest]``; returns ``(y, finite)`` as :func:`_rk4_update`."""
    out = k
    s = 0.0
    for i in range(len(k)):
        buf[j, i] = k[i]
    for i in range(len(k)):
        acc = a[0] * buf[rows[0], i]
        for m in range(1, len(a)):
            acc = acc + a[m] * buf[rows[m], i]
        v = buf[0, i] + h * acc
        s += v
        buf[dest, i] = v
        out = _with_item(out, i, v)
    return out, math.isfinite(s)


def _rk_error(buf, j, k, h, e, rows, xn, y6, atol, rtol):
    """Embedded error estimate: ``buf[j] = k``; ``err = h (e_0 k_r0 + e_1 k_r1 + ...)`` scaled
    entry by entry by ``atol_i + rtol max(|x_i|, |xn_i|)`` (``x = buf[0]``, ``xn = buf[xn]``),
    RMS norm; and Hairer's stiffness quotient parts ``num = sum (k - k_{r-2})^2`` (the last two
    stages) and ``den = sum (xn - y6)^2`` (``y6 = buf[y6]``, the last stage state). Returns
    ``(err, num, den)``; NaN/inf in: err not finite."""
    n = len(k)
    for i in range(n):
        buf[j, i] = k[i]
    s = 0.0
    num = 0.0
    den = 0.0
    last, prev = rows[len(rows) - 1], rows[len(rows) - 2]
    for i in range(n):
        acc = e[0] * buf[rows[0], i]
        for m in range(1, len(e)):
            acc = acc + e[m] * buf[rows[m], i]
        sc = atol[i] + rtol * max(abs(buf[0, i]), abs(buf[xn, i]))
        r = h * acc / sc
        s += r * r
        d = buf[last, i] - buf[prev, i]
        num += d * d
        d = buf[xn, i] - buf[y6, i]
        den += d * d
    return math.sqrt(s / n), num, den


def _rk4_step(f, fa, buf, x, u, k, rate, h, stage, update):
    """One RK4 step from ``t_k = k / rate`` (module docstring): the stage times from the
    counter, the last stage at the left limit of ``t_{k+1}``; ``f(t, x, u, *fa)`` the
    right-hand side, ``stage`` and ``update`` the kernels :func:`_rk4_stage` and
    :func:`_rk4_update` (``buf[0]`` holds ``x``). Returns ``(x_new, finite)``. The Python
    stepper and the compiled run (:func:`_rk4_run`) both take their steps here."""
    tk = k / rate
    tm = (k + 0.5) / rate
    tn = (k + 1) / rate
    a = f(tk, x, u, *fa)
    b = f(tm, stage(buf, 1, a, 0.5 * h), u, *fa)
    c = f(tm, stage(buf, 2, b, 0.5 * h), u, *fa)
    d = f(math.nextafter(tn, -math.inf), stage(buf, 3, c, h), u, *fa)
    return update(buf, d, h / 3.0, h / 6.0)


def _rk4_run(f, fa, buf, x, u, k, k_end, rate, h, box, stage, update):
    """RK4 steps (:func:`_rk4_step`) from step ``k`` towards ``k_end`` in one compiled call, for
    a plant whose right-hand side ``f`` is itself compiled, while each new state lies inside
    ``box`` (nx, 2: ``box[i, 0] <= x_i <= box[i, 1]``), where the plant guarantees that its
    ``post_step`` and ``check_state`` change and refuse nothing. Returns ``(x, k, status)``:
    after a step whose state left the box or is not finite it stops (``x`` is that
    state, before the plant's hooks; the caller handles that step as the Python loop does):
    ``status`` 0 (done), 1 (left the box) or 2 (not finite)."""
    while k < k_end:
        xn, finite = _rk4_step(f, fa, buf, x, u, k, rate, h, stage, update)
        k += 1
        status = _step_status(xn, finite, box)
        if status:
            return xn, k, status
        x = xn
    return x, k, 0


def _step_status(xn, finite, box):
    """A run of steps' status after one step: 2 (the new state is not finite), 1 (it left
    ``box``) or 0 (go on)."""
    if not finite:
        return 2
    for i in range(len(xn)):
        if not (box[i, 0] <= xn[i] <= box[i, 1]):
            return 1
    return 0


# ---------------------------------------------------------- RK4 on the projected ODE (kernels)
# ProjectedRK4 (below): a plant's ``post_step`` that clips entries to a box [lo, hi] makes
# every fixed step size converge at first order only (the overshoot of the step that crosses a
# bound is cut at the step's end). As the step shrinks, the clipped run converges to the
# projected ODE: an entry on a bound whose derivative points outwards stays there (its rate is
# 0), and it leaves again when the derivative points inwards. These kernels integrate that
# ODE with RK4: the held entries' stage derivatives are zeroed (the right-hand side is smooth
# between events), and a step that carries a free entry beyond its bound is cut at the
# crossing, located by regula falsi (Illinois) on the RK4 sub-step from the step's start.

def _held(k, x, lo, hi, held):
    """The entries held at a (sub-)step start: ``held[i]`` = 1 when ``x_i >= hi_i`` and
    ``k_i > 0`` (on the upper bound, pushed out), -1 when ``x_i <= lo_i`` and ``k_i < 0``,
    else 0 (free: inside, or on a bound and pushed inwards); returns ``k`` with the held
    entries zeroed. ``k``: the unconstrained derivative at ``x``."""
    out = k
    for i in range(len(k)):
        if x[i] >= hi[i] and k[i] > 0.0:
            held[i] = 1
            out = _with_item(out, i, 0.0)
        elif x[i] <= lo[i] and k[i] < 0.0:
            held[i] = -1
            out = _with_item(out, i, 0.0)
        else:
            held[i] = 0
    return out


def _zero_held(k, held):
    """``k`` with the entries ``held`` marks zeroed."""
    out = k
    for i in range(len(k)):
        if held[i] != 0:
            out = _with_item(out, i, 0.0)
    return out


def _prk4_sub(f, fa, buf, a, u, tm, h, te, held, stage, update):
    """One RK4 step of size ``h`` from ``buf[0]`` with first stage ``a`` (held entries
    zeroed), the other stages at the times ``tm`` (the middle two) and ``te`` (the last),
    every stage's held entries zeroed; returns ``(x_new, finite)`` (:func:`_rk4_update`)."""
    b = _zero_held(f(tm, stage(buf, 1, a, 0.5 * h), u, *fa), held)
    c = _zero_held(f(tm, stage(buf, 2, b, 0.5 * h), u, *fa), held)
    d = _zero_held(f(te, stage(buf, 3, c, h), u, *fa), held)
    return update(buf, d, h / 3.0, h / 6.0)


def _first_crossing(x, xn, lo, hi, held):
    """The free entry that crosses a bound first in the step ``x -> xn`` (by the linear
    estimate of the crossing fraction ``s``): ``(j, s, side)``, ``side`` +1 (upper) or -1
    (lower); ``j`` = -1 when none crosses."""
    j, s, side = -1, 2.0, 0
    for i in range(len(x)):
        if held[i] != 0:
            continue
        if xn[i] > hi[i]:
            d = xn[i] - x[i]
            si = (hi[i] - x[i]) / d if d > 0.0 else 0.0
            if si < s:
                j, s, side = i, si, 1
        elif xn[i] < lo[i]:
            d = xn[i] - x[i]
            si = (lo[i] - x[i]) / d if d < 0.0 else 0.0
            if si < s:
                j, s, side = i, si, -1
    return j, s, side


def _prk4_step(f, fa, buf, x, u, k, rate, h, lo, hi, tol, held, cnt, stage, update):
    """One step of :class:`ProjectedRK4` from ``t_k`` to ``t_{k+1}`` (``buf[0]`` holds ``x``,
    every entry within ``[lo, hi]``). While no bound is met it is :func:`_rk4_step` operation
    for operation (the same bits). A free entry that the step carries beyond its bound cuts
    the step at the crossing (regula falsi, Illinois variant, on the sub-step size, until the
    entry is within ``tol`` of the bound, at most 50 trials): the entry is set on the bound,
    and the rest of the step starts afresh (new first stage, new held set). ``cnt``:
    [crossings located, extra derivative evaluations, entries clipped because a step held
    more crossings than it may locate (4 n + 4)]. Returns ``(x_new, finite)``."""
    t = k / rate
    t1 = (k + 1) / rate
    te = math.nextafter(t1, -math.inf)
    hs = h
    a = _held(f(t, x, u, *fa), x, lo, hi, held)
    xn, finite = _prk4_sub(f, fa, buf, a, u, (k + 0.5) / rate, hs, te, held, stage, update)
    events = 0
    while finite:
        j, s, side = _first_crossing(x, xn, lo, hi, held)
        if j < 0:
            return xn, finite
        bnd = hi[j] if side > 0 else lo[j]
        if events >= 4 * len(x) + 4:          # a chattering step: clip what is left
            for i in range(len(xn)):
                if held[i] == 0 and (xn[i] > hi[i] or xn[i] < lo[i]):
                    xn = _with_item(xn, i, min(max(xn[i], lo[i]), hi[i]))
                    cnt[2] += 1
            _store(buf, 0, xn)
            return xn, finite
        # regula falsi on g(s) = side (x_j(s) - bound): g(0) <= 0 < g(1)
        sa, ga = 0.0, side * (x[j] - bnd)
        sb, gb = 1.0, side * (xn[j] - bnd)
        if not 0.0 < s < 1.0:
            s = 0.5
        last = 0
        xs = xn
        for _ in range(50):
            _store(buf, 0, x)
            xs, finite = _prk4_sub(f, fa, buf, a, u, t + 0.5 * s * hs, s * hs, t + s * hs,
                                   held, stage, update)
            cnt[1] += 3
            if not finite:
                break
            g = side * (xs[j] - bnd)
            if abs(g) <= tol[j] or sb - sa <= 1e-15:
                break
            if g > 0.0:
                sb, gb = s, g
                if last == 1:
                    ga *= 0.5
                last = 1
            else:
                sa, ga = s, g
                if last == -1:
                    gb *= 0.5
                last = -1
            s = sa - ga * (sb - sa) / (gb - ga)
        if not finite:
            return xs, finite
        # the crossing: the entry on its bound, the rest of the step afresh
        cnt[0] += 1
        events += 1
        x = _with_item(xs, j, bnd)
        for i in range(len(x)):                # another entry beyond its bound by round-off
            if x[i] > hi[i] or x[i] < lo[i]:
                x = _with_item(x, i, min(max(x[i], lo[i]), hi[i]))
        _store(buf, 0, x)
        t = t + s * hs
        hs = t1 - t
        if hs <= 0.0:
            return x, finite
        a = _held(f(t, x, u, *fa), x, lo, hi, held)
        cnt[1] += 1
        xn, finite = _prk4_sub(f, fa, buf, a, u, t + 0.5 * hs, hs, te, held, stage, update)
        cnt[1] += 3
    return xn, finite


def _prk4_run(f, fa, buf, x, u, k, k_end, rate, h, box, lo, hi, tol, held, cnt, stage,
              update):
    """:func:`_rk4_run` with :func:`_prk4_step`: ProjectedRK4 steps in one compiled call while
    each new state stays inside ``box``; returns ``(x, k, status)`` as :func:`_rk4_run`."""
    while k < k_end:
        xn, finite = _prk4_step(f, fa, buf, x, u, k, rate, h, lo, hi, tol, held, cnt, stage,
                                update)
        k += 1
        status = _step_status(xn, finite, box)
        if status:
            return xn, k, status
        x = xn
    return x, k, 0


@functools.lru_cache(maxsize=None)
def _kernels() -> dict[str, Callable]:
    """The kernels, compiled (numba) or as the Python functions above."""
    if jit_enabled():
        from numba.cpython.unsafe.tuple import tuple_setitem
        from numba.extending import overload, register_jitable

        @overload(_with_item)
        def _with_item_nb(tup, i, v):
            def impl(tup, i, v):
                return tuple_setitem(tup, i, v)
            return impl

        # laws other kernels call: the compiled tick loop calls _rk4_run with the stage and
        # update functions (hydrobs.sim.compiled_loop)
        for fn in (_rk4_step, _step_status, _store, _held, _zero_held, _prk4_sub,
                   _first_crossing, _prk4_step, _rk4_run, _rk4_stage, _rk4_update):
            register_jitable(fn)
    ks = {f.__name__: kernel(f) for f in (_store, _rk4_stage, _rk4_update, _rk_stage,
                                           _rk_error)}
    # compiled per process: its argument f is a compiled function, a type numba cannot key a
    # disk cache on (each process would add an entry)
    ks["_rk4_run"] = kernel(_rk4_run, cache=False)
    ks["_prk4_run"] = kernel(_prk4_run, cache=False)
    return ks


# --------------------------------------------------------------------------- the interfaces
class _Diverged(Exception):
    """A bad state or input: raised inside the loop, turned into SimulationDivergedError (with
    the partial result) by the simulator. ``x_last`` / ``t_last``: the last good state and its
    time (None: the state at the current tick)."""

    def __init__(self, t: float, subsystem: str, index: int, what: str, x_last=None,
                 t_last: float | None = None) -> None:
        super().__init__(what)
        self.t, self.subsystem, self.index, self.what = t, subsystem, index, what
        self.x_last, self.t_last = x_last, t_last


class _Failed(Exception):
    """An exception raised by a plant's or controller's own code (or a recorded signal that
    changed its keys or shape) inside the loop, turned into a
    :class:`~hydrobs.errors.SimulationError` (with the partial result) by the simulator.
    ``component``: what raised (``"plant.deriv_floats"``, ``"plant.post_step"``,
    ``"controller logs['e']"``, ...); ``t``: the time it was called at [s]; ``cause``: the
    original exception; ``x_last`` / ``t_last``: the last good state and its time (None: the
    state at the current tick); ``t_step``: the end of the integration step it failed in, if
    known."""

    def __init__(self, component: str, t: float, cause: BaseException, x_last=None,
                 t_last: float | None = None, t_step: float | None = None) -> None:
        super().__init__(component)
        self.component, self.t, self.cause = component, t, cause
        self.x_last, self.t_last, self.t_step = x_last, t_last, t_step


class _StepsInterrupted(KeyboardInterrupt):
    """Ctrl-C inside a stepper, with the last accepted state and its time."""

    def __init__(self, x_last, t_last: float) -> None:
        super().__init__()
        self.x_last, self.t_last = x_last, t_last


class Stepper:
    """One integrator bound to one run (made by :meth:`Integrator.stepper`).

    ``advance(x, u, k0, k1)`` carries the state ``x`` (a tuple of floats) from ``t_{k0}`` to
    ``t_{k1}`` (clock times) with the held input ``u`` (in the form ``rhs`` takes) and returns
    the new state. A bad state raises ``_Diverged`` (with the last good state), an exception
    in the plant's code ``_Failed`` (with the last good state; ``rhs.component`` names the
    right-hand side), Ctrl-C raises ``_StepsInterrupted``. ``stats()`` -> the counters of the
    run so far (``steps``, ``rejected_steps``, ``deriv_calls`` and method-specific ones)."""

    def advance(self, x: tuple, u, k0: int, k1: int) -> tuple:  # pragma: no cover - abstract
        raise NotImplementedError

    def stats(self) -> dict[str, Any]:  # pragma: no cover - abstract
        raise NotImplementedError


class Integrator:
    """Base of the integrators ``simulate`` accepts. Subclasses define ``name``, ``method``,
    :meth:`settings`, :meth:`for_clock` (the integrator as it runs on a clock, checked before
    any integration) and :meth:`stepper`."""

    name: str = ""
    fixed_step: bool = False
    method: str = ""

    def settings(self) -> dict[str, Any]:
        """The settings, JSON-able (recorded in the result)."""
        return {}

    def describe(self) -> dict[str, Any]:
        """``{"name", "method", **settings}``: ``result.params["rates"]["integrator"]``."""
        return {"name": self.name, "method": self.method, **self.settings()}

    def for_clock(self, clock: Clock, *, record_plant_rate: bool) -> "Integrator":
        """The integrator as it runs on ``clock`` (settings taken from the clock filled in);
        ParameterError if it cannot run there."""
        return self

    def stepper(self, rhs, checker, clock: Clock, XP=None) -> Stepper:  # pragma: no cover
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.settings().items())
        return f"{type(self).__name__}({args})"


def _positive(name: str, value, unit: str, fix: str, *, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(f"{name} = {value!r} must be a positive number [{unit}], not a "
                             f"{type(value).__name__}; {fix}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} must be a positive number [{unit}]; "
                             f"{fix}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise ParameterError(f"{name} = {value!r} must be positive and finite [{unit}]; {fix}")
    return v


# ------------------------------------------------------------------------------------ RK4
class RK4(Integrator):
    """Classical fixed-step Runge-Kutta 4 (module docstring), the default of ``simulate``.

    Parameters
    ----------
    dt : float or None
        Step [s]. It is the simulator's ``dt_plant`` (the plant clock): None takes it from
        ``simulate(dt_plant=...)``; a value must equal ``dt_plant`` (within 1e-9 relative).
    """

    name = "RK4"
    fixed_step = True
    method = "classical Runge-Kutta 4, fixed step"

    def __init__(self, dt: float | None = None) -> None:
        self.dt = _positive("RK4 dt", dt, "s", "the thesis uses 1e-4 s", allow_none=True)

    def settings(self) -> dict[str, Any]:
        return {"dt": self.dt}

    def for_clock(self, clock: Clock, *, record_plant_rate: bool) -> "RK4":
        if self.dt is not None and not abs(self.dt - clock.dt_plant) <= 1e-9 * clock.dt_plant:
            raise ParameterError(
                f"RK4(dt={self.dt:g}) differs from dt_plant = {clock.dt_plant:g} s; the RK4 step "
                f"is the plant clock: pass dt_plant={self.dt:g} to simulate, or RK4() / "
                f"RK4({clock.dt_plant:g})")
        return RK4(clock.dt_plant)

    def stepper(self, rhs, checker, clock: Clock, XP=None) -> Stepper:
        return _RK4Stepper(rhs, checker, clock, XP)


class _RK4Stepper(Stepper):
    """RK4 over a hold interval: step by step in Python through :func:`_rk4_step`, or, for a
    plant that offers a compiled right-hand side (``plant.compiled_rhs``: ``(f, fa, box)``, see
    :func:`_rk4_run`; ``rhs.compiled``) and no plant-rate recording, as many steps per
    compiled call as stay inside the plant's box (the same steps, bit for bit)."""

    def __init__(self, rhs, checker, clock: Clock, XP) -> None:
        self.rhs, self.checker, self.XP = rhs, checker, XP
        self.rate = clock.rate
        self.h = clock.dt_plant
        self.k_done = 0
        self.buf = np.zeros((4, rhs.nx))          # x, k1, k2, k3 of the current step
        self._x = None                            # the state whose values are in buf[0]
        ks = _kernels()
        x = (0.0,) * rhs.nx
        self._store = entry_point(ks["_store"], self.buf, 0, x)
        self._stage = entry_point(ks["_rk4_stage"], self.buf, 1, x, 0.5)
        self._update = entry_point(ks["_rk4_update"], self.buf, x, 0.5, 0.5)
        self._run = self._run_args = None
        compiled = getattr(rhs, "compiled", None) if XP is None else None
        if compiled is not None and jit_enabled():
            f, fa, box = compiled
            self._run_args = (f, fa, box, ks["_rk4_stage"], ks["_rk4_update"])
            self._run = self._first_run

    def _first_run(self, x, u, k, k_end):
        """The compiled run's first call: resolve its entry point for these argument types."""
        f, fa, box, stage, update = self._run_args
        ep = entry_point(_kernels()["_rk4_run"], f, fa, self.buf, x, u, k, k, self.rate,
                         self.h, box, stage, update)
        buf, rate, h = self.buf, self.rate, self.h

        def run(x, u, k, k_end):
            return ep(f, fa, buf, x, u, k, k_end, rate, h, box, stage, update)
        self._run = run
        return run(x, u, k, k_end)

    def _py_step(self, f, x, u, k):
        """One step in Python (``buf[0]`` holds ``x``): ``(x_new, finite)``."""
        return _rk4_step(f, (), self.buf, x, u, k, self.rate, self.h, self._stage,
                         self._update)

    def advance(self, x, u, k, k_end, pending=None):
        """The state at step ``k_end`` from ``x`` at step ``k`` under the held input ``u``.
        ``pending = (xn, k_n, finite)``: a step to ``k_n`` already taken by a compiled run
        (:func:`_rk4_run`'s state and status, ``buf[0]`` holding ``xn``) whose state left the
        box or is not finite: it gets the plant's checks and hooks first, then the steps go
        on to ``k_end``."""
        f = self.rhs.f
        buf, store, stage, update = self.buf, self._store, self._stage, self._update
        hooks = self.checker.hooks
        XP = self.XP
        rate, h = self.rate, self.h
        run = self._run
        py_step = self._py_step
        if x is not self._x and pending is None:
            store(buf, 0, x)
        self._x = None
        k_done = k
        try:
            while k < k_end or pending is not None:
                if pending is not None:
                    xn, k, finite = pending
                    pending = None
                elif run is not None:
                    xn, k, status = run(x, u, k, k_end)
                    if status == 0:
                        x = xn
                        k_done = k
                        break
                    finite = status == 1
                    run = self._run
                else:
                    xn, finite = py_step(f, x, u, k)
                    k += 1
                tn = k / rate
                if not finite:
                    bad = self.checker.nonfinite(xn)
                    if bad is not None:
                        raise _Diverged(tn, "plant", bad[0], bad[1], x, k_done / rate)
                if hooks is not None:
                    xh = hooks(tn, xn)
                    if xh is not xn:
                        if xh is None:
                            raise _Diverged(tn, "plant", *self.checker.bad, x, k_done / rate)
                        store(buf, 0, xh)
                        xn = xh
                x = xn
                k_done = k
                if XP is not None:
                    XP[k] = x
        except KeyboardInterrupt:
            raise _StepsInterrupted(x, k_done / rate) from None
        except _Diverged:
            raise
        except _Failed as exc:                      # post_step / check_state raised
            exc.x_last, exc.t_last = x, k_done / rate
            raise
        except Exception as exc:                    # the right-hand side raised
            raise _Failed(self.rhs.component, k_done / rate, exc, x, k_done / rate,
                          (k_done + 1) / rate) from exc
        finally:
            self.k_done = k_done
        self._x = x
        return x

    def stats(self) -> dict[str, Any]:
        return {"steps": self.k_done, "rejected_steps": 0, "deriv_calls": 4 * self.k_done}


# ------------------------------------------------------------------------- ProjectedRK4
class ProjectedRK4(RK4):
    """RK4 on the *projected* ODE of a plant whose ``post_step`` clips entries to a box: the
    crossings of the box are located within the step instead of being cut at its end.

    A plant that clips (``post_step``) declares its box with ``plant.projection_bounds()``
    (``(lo, hi)``, one pair per state entry, infinite where it clips nothing; the chapter-3
    leg's chamber pressures, [P_r, P_s]). Under :class:`RK4` the step that crosses a bound
    carries its overshoot to the step's end, where it is cut: the result converges only at
    first order in the step (measured on the leg's saturating stress case: RK4 at 2e-6 s
    and at 1e-6 s differ by 0.36 bar). As the step shrinks, that run converges to the projected
    ODE, which this integrator solves directly:

    * an entry on a bound whose derivative points outwards is *held* (its rate is 0) and
      leaves when its derivative points inwards (decided at each step or sub-step start from
      the unconstrained derivative there);
    * a step that carries a free entry beyond its bound is cut at the crossing: the sub-step
      size ``s h`` is found by regula falsi (Illinois), each trial an RK4 step of ``s h``
      from the step's start, until the entry is within ``xtol * max(|bound|, 1)`` of the
      bound; the entry is set on the bound and the step goes on from there to ``t_{k+1}``
      (a new first stage, a new held set). A step may locate up to ``4 nx + 4`` crossings;
      beyond that the rest is clipped (``counters["integrator_clipped"]``).

    While no bound is met a step is :class:`RK4`'s, operation for operation (the same bits);
    the steps stay on the plant clock (``dt`` = ``dt_plant``), the ticks are never stepped
    across, and ``post_step`` then finds nothing to clip (``clamped_entries`` stays 0 unless
    the fallback clipped). The leaving of a bound is found at the next step start, so a
    release costs a local error of order ``h^2``; a crossing costs the location's tolerance.
    Counters: ``integrator_located_crossings``, ``integrator_extra_deriv_calls`` (the trials
    and fresh first stages beyond 4 evaluations per step), ``integrator_clipped``.

    This is another reading of the plant's clamp (the relief and anti-cavitation valves acting
    instantly, as a limited integrator in Simulink), not the thesis reproduction's default:
    select it by name (``simulate(..., integrator=ProjectedRK4())``).

    Parameters
    ----------
    dt : float or None
        Step [s]: the plant clock, as for :class:`RK4`.
    xtol : float
        Relative tolerance of a located crossing (> 0, < 1e-2; default 1e-9): the entry lies
        within ``xtol * max(|bound|, 1)`` (in the entry's unit) of its bound when it is set
        on it.
    """

    name = "ProjectedRK4"
    method = ("classical Runge-Kutta 4, fixed step, on the projected ODE of the plant's "
              "projection bounds: crossings located within the step (Illinois regula falsi), "
              "entries held on a bound while pushed outwards")

    def __init__(self, dt: float | None = None, xtol: float = 1e-9) -> None:
        super().__init__(dt)
        self.xtol = _positive("xtol", xtol, "1", "e.g. xtol=1e-9")
        if not self.xtol < 1e-2:
            raise ParameterError(f"xtol = {xtol!r} must be below 1e-2 (a relative tolerance "
                                 "of the located crossing), e.g. xtol=1e-9")

    def settings(self) -> dict[str, Any]:
        return {"dt": self.dt, "xtol": self.xtol}

    def for_clock(self, clock: Clock, *, record_plant_rate: bool) -> "ProjectedRK4":
        rk4 = RK4.for_clock(self, clock, record_plant_rate=record_plant_rate)
        return ProjectedRK4(rk4.dt, self.xtol)

    def stepper(self, rhs, checker, clock: Clock, XP=None) -> Stepper:
        return _ProjectedRK4Stepper(rhs, checker, clock, XP, self.xtol)


class _ProjectedRK4Stepper(_RK4Stepper):
    """:class:`ProjectedRK4` over a hold interval: :class:`_RK4Stepper`'s loop (the plant's
    hooks after each step, a compiled run of steps when the plant has ``compiled_rhs``) with
    :func:`_prk4_step` for the step. The compiled tick loop does not take it (it runs plain
    RK4): ``_run_args`` stays None."""

    def __init__(self, rhs, checker, clock: Clock, XP, xtol: float) -> None:
        bounds = getattr(checker, "bounds", None)
        if bounds is None:
            raise ParameterError(
                "ProjectedRK4 needs the plant's projection bounds (plant.projection_bounds() "
                "returning (lo, hi)); this plant declares none: use RK4()")
        super().__init__(rhs, checker, clock, XP)
        lo, hi = bounds
        self.lo, self.hi = lo, hi
        scale = np.maximum(np.maximum(np.where(np.isfinite(lo), np.abs(lo), 0.0),
                                      np.where(np.isfinite(hi), np.abs(hi), 0.0)), 1.0)
        self.tol = xtol * scale
        self.held = np.zeros(rhs.nx, dtype=np.int8)
        #: [crossings located, extra derivative evaluations, entries clipped]
        self.cnt = np.zeros(3, dtype=np.int64)
        self._prun_args, self._run_args = self._run_args, None
        if self._prun_args is not None:
            self._run = self._first_run

    def _py_step(self, f, x, u, k):
        return _prk4_step(f, (), self.buf, x, u, k, self.rate, self.h, self.lo, self.hi,
                          self.tol, self.held, self.cnt, self._stage, self._update)

    def _first_run(self, x, u, k, k_end):
        f, fa, box, stage, update = self._prun_args
        args = (self.lo, self.hi, self.tol, self.held, self.cnt)
        ep = entry_point(_kernels()["_prk4_run"], f, fa, self.buf, x, u, k, k, self.rate,
                         self.h, box, *args, stage, update)
        buf, rate, h = self.buf, self.rate, self.h

        def run(x, u, k, k_end):
            return ep(f, fa, buf, x, u, k, k_end, rate, h, box, *args, stage, update)
        self._run = run
        return run(x, u, k, k_end)

    def stats(self) -> dict[str, Any]:
        located, extra, clipped = (int(v) for v in self.cnt)
        return {"steps": self.k_done, "rejected_steps": 0,
                "deriv_calls": 4 * self.k_done + extra, "located_crossings": located,
                "extra_deriv_calls": extra, "clipped": clipped}


# ------------------------------------------------------------------------ Dormand-Prince 5(4)
#: Butcher tableau of Dormand-Prince 5(4) (Hairer, Norsett & Wanner, Table II.5.2).
_C = (1 / 5, 3 / 10, 4 / 5, 8 / 9)
_A = ((1 / 5,),
      (3 / 40, 9 / 40),
      (44 / 45, -56 / 15, 32 / 9),
      (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
      (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656))
#: 5th-order weights of k1, k3, k4, k5, k6 (b2 = b7 = 0).
_B = (35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84)
#: error weights e = b - b_hat of k1, k3, k4, k5, k6, k7 (e2 = 0).
_E = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)
#: buffer rows of the stage derivatives each stage sums (row j holds k_j)
_ROWS = ((1,), (1, 2), (1, 2, 3), (1, 2, 3, 4), (1, 2, 3, 4, 5))
_ROWS_B = (1, 3, 4, 5, 6)
_ROWS_E = (1, 3, 4, 5, 6, 7)

_SAFETY = 0.9
_FAC_MIN = 0.2          # smallest step-size factor per step
_FAC_MAX = 10.0         # largest step-size factor per step
_BETA = 0.04            # PI (Lund) stabilisation exponent
_EXPO = 0.2 - 0.75 * _BETA
_STIFF = 3.25           # h |lambda| above which a step is stability-limited (Hairer's test)


class DormandPrince54(Integrator):
    """Embedded Dormand-Prince 5(4) with error control, restarted at each controller tick
    (module docstring).

    Parameters
    ----------
    rtol : float
        Relative tolerance (> 0, >= 1e-13).
    atol : float or sequence of float
        Absolute tolerance per state entry, in the entry's unit (a scalar: the same for all);
        > 0.
    h_max : float or None
        Largest step [s]; None: the hold interval (``dt_ctrl``).
    h0 : float or None
        First step [s]; None: Hairer's starting-step estimate (one extra derivative call).
    max_steps : int
        Most accepted + rejected steps within one hold interval before the run stops as a
        divergence (a collapsing step size).

    On this integrator ``simulate``'s ``dt_plant`` is only the clock's resolution (``t_end``
    and ``dt_ctrl`` are whole numbers of it); the steps are chosen by the error control
    between the ticks, and ``record_plant_rate`` is not available.

    Where it pays: smooth dynamics over long hold intervals (it takes the steps the tolerance
    needs, at least one of 7 derivative calls per tick, against RK4's 4 per ``dt_plant``). The
    error control does not see ``post_step``: where a projection acts (pressure clamps), the
    result depends on the step sequence at first order, as for RK4 at its step, and a right-hand
    side that is not Lipschitz at the bound (orifice flow ~ sqrt(P)) drives the steps down to a
    small fraction of ``dt_plant``; there the fixed-step RK4 is the cheaper choice, and
    ``counters["integrator_stiff_steps"]`` and the step statistics show it.
    """

    name = "DormandPrince54"
    fixed_step = False
    method = ("Dormand-Prince 5(4), embedded error control (PI step-size controller), "
              "restarted at each controller tick")

    def __init__(self, rtol: float = 1e-6, atol=1e-9, h_max: float | None = None,
                 h0: float | None = None, max_steps: int = 100_000) -> None:
        self.rtol = _positive("rtol", rtol, "1", "e.g. rtol=1e-6")
        if self.rtol < 1e-13:
            raise ParameterError(f"rtol = {rtol!r} is below 1e-13, under the round-off of "
                                 "double precision; use rtol >= 1e-13")
        try:
            a = [float(v) for v in atol] if hasattr(atol, "__len__") else float(atol)
        except (TypeError, ValueError):
            raise ParameterError(f"atol = {atol!r} must be a number or a sequence of numbers "
                                 "(one per state entry)") from None
        vals = a if isinstance(a, list) else [a]
        if not vals or not all(v > 0.0 and math.isfinite(v) for v in vals):
            raise ParameterError(f"atol = {atol!r} must be positive and finite (one value, or "
                                 "one per state entry in that entry's unit), e.g. atol=1e-9")
        self.atol = a
        self.h_max = _positive("h_max", h_max, "s", "or None for the hold interval",
                               allow_none=True)
        self.h0 = _positive("h0", h0, "s", "or None for the automatic first step",
                            allow_none=True)
        if int(max_steps) != max_steps or max_steps < 1:
            raise ParameterError(f"max_steps = {max_steps!r} must be a whole number >= 1")
        self.max_steps = int(max_steps)

    def settings(self) -> dict[str, Any]:
        return {"rtol": self.rtol, "atol": self.atol, "h_max": self.h_max, "h0": self.h0,
                "max_steps": self.max_steps}

    def for_clock(self, clock: Clock, *, record_plant_rate: bool) -> "DormandPrince54":
        if record_plant_rate:
            raise ParameterError("record_plant_rate needs a fixed-step integrator (RK4): "
                                 "DormandPrince54 chooses its own steps between the ticks; "
                                 "record at the controller rate, or use integrator=RK4()")
        return self

    def stepper(self, rhs, checker, clock: Clock, XP=None) -> Stepper:
        nx = rhs.nx
        atol = self.atol if isinstance(self.atol, list) else [self.atol] * nx
        if len(atol) != nx:
            raise ParameterError(f"DormandPrince54 atol has {len(atol)} entries; the state has "
                                 f"{nx} ({', '.join(rhs.labels)})")
        return _DP54Stepper(self, rhs, checker, clock, tuple(atol))


class _DP54Stepper(Stepper):
    def __init__(self, cfg: DormandPrince54, rhs, checker, clock: Clock, atol: tuple) -> None:
        self.rhs, self.checker, self.rate = rhs, checker, clock.rate
        self.rtol, self.atol = cfg.rtol, atol
        self._atol = np.array(atol, dtype=float)
        self.h_max = min(cfg.h_max or math.inf, clock.dt_ctrl)
        self.h = cfg.h0            # carried from interval to interval; None: estimate first
        self.max_steps = cfg.max_steps
        self.steps = self.rejected = self.calls = self.stiff = 0
        self.h_lo, self.h_hi = math.inf, 0.0
        # rows: 0 x, 1..7 k1..k7, 8 the last stage state (y6 after stage 6), 9 x_new
        self.buf = np.zeros((10, rhs.nx))
        self._x = None
        ks = _kernels()
        x = (0.0,) * rhs.nx
        b = self.buf
        self._store = entry_point(ks["_store"], b, 0, x)
        self._stages = [entry_point(ks["_rk_stage"], b, 1, x, 0.5, a, _ROWS[s], 8)
                        for s, a in enumerate(_A)]
        self._sol = entry_point(ks["_rk_stage"], b, 6, x, 0.5, _B, _ROWS_B, 9)
        self._err = entry_point(ks["_rk_error"], b, 7, x, 0.5, _E, _ROWS_E, 9, 8, self._atol,
                                0.5)

    def _initial_step(self, t, x, k1, u, t1) -> float:
        """Hairer's starting step (Solving ODEs I, II.4): from ||x||, ||f|| and a difference
        estimate of the second derivative, in the error norm's scaling."""
        sc = [a + self.rtol * abs(v) for a, v in zip(self.atol, x)]
        n = len(x)

        def norm(v):
            return math.sqrt(math.fsum((a / s) ** 2 for a, s in zip(v, sc)) / n)

        d0, d1 = norm(x), norm(k1)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, self.h_max, t1 - t)
        x1 = tuple(a + h0 * b for a, b in zip(x, k1))
        k2 = self.rhs.f(min(t + h0, t1), x1, u)
        self.calls += 1
        d2 = norm([b - a for a, b in zip(k1, k2)]) / h0
        dm = max(d1, d2)
        h1 = max(1e-6, h0 * 1e-3) if dm <= 1e-15 else (0.01 / dm) ** 0.2
        return min(100.0 * h0, h1, self.h_max)

    def advance(self, x, u, k0, k_end):
        rate = self.rate
        t, t1 = k0 / rate, k_end / rate
        t1m = math.nextafter(t1, -math.inf)      # the stages at the tick end: its left limit
        f = self.rhs.f
        checker = self.checker
        hooks = checker.hooks
        buf, store = self.buf, self._store
        S2, S3, S4, S5, S6 = self._stages
        sol, errn = self._sol, self._err
        A2, A3, A4, A5, A6 = _A
        R2, R3, R4, R5, R6 = _ROWS
        c2, c3, c4, c5 = _C
        rtol, atol = self.rtol, self._atol
        h_max = self.h_max
        h_floor = 10.0 * 2.220446049250313e-16 * abs(t1)      # ten ulps of the tick time
        steps = rejected = calls = stiff = 0
        h_lo, h_hi = self.h_lo, self.h_hi
        facold = 1e-4
        after_reject = False
        n_try = 0
        y = x
        if x is not self._x:
            store(buf, 0, x)
        self._x = None
        try:
            k1 = f(t, x, u)
            calls += 1
            h = self.h
            if h is None:
                h = self._initial_step(t, x, k1, u, t1)
            h = min(h, h_max)
            while True:
                n_try += 1
                if n_try > self.max_steps:
                    raise _Diverged(t, "plant", 0, f"needs more than {self.max_steps} steps in "
                                    f"one hold interval (step size {h:.3g} s)", x, t)
                h_free = h
                last = t + 1.01 * h >= t1
                if last:
                    h = t1 - t
                    tn = t1
                else:
                    tn = t + h
                if h <= h_floor:
                    raise _Diverged(t, "plant", checker.first_nonfinite(y, 0), f"step size fell "
                                    f"to {h:.3g} s: the state is not finite or changes faster "
                                    "than the tolerance allows", x, t)
                # the stages; a non-finite stage state rejects the step without evaluating f
                y, ok = S2(buf, 1, k1, h, A2, R2, 8)
                if ok:
                    k2 = f(min(t + c2 * h, t1m), y, u)
                    calls += 1
                    y, ok = S3(buf, 2, k2, h, A3, R3, 8)
                if ok:
                    k3 = f(min(t + c3 * h, t1m), y, u)
                    calls += 1
                    y, ok = S4(buf, 3, k3, h, A4, R4, 8)
                if ok:
                    k4 = f(min(t + c4 * h, t1m), y, u)
                    calls += 1
                    y, ok = S5(buf, 4, k4, h, A5, R5, 8)
                if ok:
                    k5 = f(min(t + c5 * h, t1m), y, u)
                    calls += 1
                    y, ok = S6(buf, 5, k5, h, A6, R6, 8)
                if ok:
                    k6 = f(min(tn, t1m), y, u)
                    calls += 1
                    y, ok = sol(buf, 6, k6, h, _B, _ROWS_B, 9)
                err = math.inf
                if ok:
                    xn = y
                    k7 = f(min(tn, t1m), xn, u)
                    calls += 1
                    err, num, den = errn(buf, 7, k7, h, _E, _ROWS_E, 9, 8, atol, rtol)
                if not err <= 1.0:                        # rejected (NaN/inf included)
                    rejected += 1
                    fac = err ** _EXPO / _SAFETY if err < math.inf else 1.0 / _FAC_MIN
                    h = h / min(1.0 / _FAC_MIN, fac)
                    after_reject = True
                    continue
                # accepted: the next step size (PI controller)
                fac11 = err ** _EXPO
                fac = max(1.0 / _FAC_MAX, min(1.0 / _FAC_MIN, fac11 / facold ** _BETA / _SAFETY))
                h_new = h / fac
                if after_reject:
                    h_new = min(h_new, h)
                facold = max(err, 1e-4)
                after_reject = False
                if den > 0.0 and h * h * num > _STIFF * _STIFF * den:
                    stiff += 1
                if hooks is not None:
                    xh = hooks(tn, xn)
                    if xh is not xn:
                        if xh is None:
                            raise _Diverged(tn, "plant", *checker.bad, x, t)
                        xn = xh
                        k7 = None                         # projected: k7 is not f(tn, xn)
                store(buf, 0, xn)
                steps += 1
                if h < h_lo:
                    h_lo = h
                if h > h_hi:
                    h_hi = h
                x, t = xn, tn
                if last:
                    h = max(h_new, h_free)
                    break
                if k7 is None:
                    k7 = f(t, x, u)
                    calls += 1
                k1 = k7
                h = min(h_new, h_max)
        except KeyboardInterrupt:
            raise _StepsInterrupted(x, t) from None
        except _Diverged:
            raise
        except _Failed as exc:                      # post_step / check_state raised
            exc.x_last, exc.t_last = x, t
            raise
        except Exception as exc:                    # the right-hand side raised
            raise _Failed(self.rhs.component, t, exc, x, t) from exc
        finally:
            self.steps += steps
            self.rejected += rejected
            self.calls += calls
            self.stiff += stiff
            self.h_lo, self.h_hi = h_lo, h_hi
        self.h = h
        self._x = x
        return x

    def stats(self) -> dict[str, Any]:
        return {"steps": self.steps, "rejected_steps": self.rejected, "deriv_calls": self.calls,
                "stiff_steps": self.stiff,
                "h_min_s": self.h_lo if self.steps else None,
                "h_max_s": self.h_hi if self.steps else None}


def resolve_integrator(integrator) -> Integrator:
    """``None`` -> ``RK4()`` (the step from ``dt_plant``); an :class:`Integrator` as is."""
    if integrator is None:
        return RK4()
    if not isinstance(integrator, Integrator):
        raise ParameterError(f"integrator = {integrator!r} is not an integrator; pass "
                             "hydrobs.sim.integrators.RK4(), ProjectedRK4() or "
                             "DormandPrince54(rtol, atol)")
    return integrator
