"""Whole runs of controller ticks in one compiled call: the compiled tick loop.

When every part of a tick has a compiled form, :func:`hydrobs.sim.simulate` runs the ticks
after the first in blocks of :data:`BLOCK` ticks through one compiled call,
:func:`_tick_run`, instead of calling each part from Python. A tick there is the Python
loop's tick (:mod:`hydrobs.sim.loop`), part for part and in the same order:

    X[i] = x;  y = measure(t_i, x);  out = controller step(t_i, y);  u_cmd = out[u_row]
    (non-finite: stop);  u = saturate(u_cmd) (clipped entries counted);  logs = out[:keys]
    recorded;  truth(t_i, x, u) recorded;  RK4 steps over the hold interval
    (:func:`hydrobs.sim.integrators._rk4_run`, inside the plant's box)

so the numbers are the Python loop's, bit for bit (``tests/test_compiled_loop.py``). The
first tick runs in Python: it allocates the record and checks what the parts return.

What the parts offer (each optional; without one the run stays on the Python loop, and
``result.counters["tick_loop"]`` says why):

- ``plant.compiled_rhs = (f, fa, box)``: the right-hand side (:class:`~hydrobs.sim.integrators.
  RK4`'s compiled runs of steps), the integrator RK4, no plant-rate recording;
- ``plant.compiled_measure = (fn, args)``: ``fn(t, x, y, *args)`` writes the measurement row
  ``y``, the entries of ``plant.measure(t, x)`` in the order of ``plant.measure_layout``
  (``(key, shape)`` pairs);
- ``plant.compiled_saturate = (fn, args)``: ``fn(u_cmd, u, *args)`` writes the held input
  ``u`` and returns how many entries it clipped (:meth:`~hydrobs.sim.Plant.saturate`);
- ``plant.compiled_truth = (fn, args)``: ``fn(t, x, u, tr, *args)`` writes the flat truth
  row ``tr`` (``plant.truth_flat``, in the order of ``plant.truth_layout``);
- ``controller.compiled_step(layout)``: given the measurement row's layout (``(key, shape,
  offset, size)`` per key), a :class:`~hydrobs.contracts.CompiledStep` ``(fn, args,
  out_shape, u_row, log_keys)``, ``fn(t, y, out, *args)`` writing ``out``, whose row
  ``u_row`` is the command and whose first ``len(log_keys)`` rows are the logs (the
  controller's ``step`` returns ``out[u_row], LogRows(log_keys, out[:len(log_keys)])``), or
  a string saying why not;
- no sensor models (``sensors=None``).

Failures keep the Python loop's behaviour: a state that leaves the plant's box or is not
finite hands the rest of that hold interval back to the Python stepper (the plant's own
checks and hooks, then on), a non-finite command is the same
:class:`~hydrobs.errors.SimulationDivergedError` (tick not recorded). An exception raised
inside a block (a compiled law's ``ZeroDivisionError``, say) stops the run with the samples
before the block; so does Ctrl-C, which Python sees when the block returns (a block of the
chapter-3 loop takes about 0.1 s).

Typing and caching: the parts reach :func:`_tick_run` typed by the signatures of their calls
(:class:`hydrobs._jit.Fn`, numba's first-class function type), not as the dispatchers they
are. The loop then calls each part through its address: it is compiled without re-optimizing
the parts' code (about 2 s instead of 11) and cached on disk, so a new process loads it (a
dispatcher type names one object of one process and cannot key a disk cache). Each block's
call unboxes the parts' addresses, about 0.15 ms per function (numba rebuilds the signature
and looks the overload up), hence blocks of :data:`BLOCK` ticks. The parts keep the
dispatcher typing (a loop compiled per process; ``TickLoop.typing`` says why) when a part's
arguments hold a compiled function as a plain dispatcher (give it as
:func:`hydrobs._jit.fn_arg` instead), when the right-hand side does not return a tuple of the
state's type, or when numba cannot type a part so.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import arg_type, entry_point, fn_arg, jit_enabled, kernel, names_a_dispatcher, values
from ..contracts.controller import CompiledStep
from .integrators import _kernels, _with_item
from .recorder import flat_layout

__all__ = ["BLOCK", "TickLoop", "bind"]

#: ticks per compiled call (Ctrl-C and progress are seen between calls)
BLOCK = 10_000

#: statuses of :func:`_tick_run`
DONE, LEFT_BOX, NONFINITE, BAD_COMMAND = 0, 1, 2, 3


def _tick_run(i, i_end, i0, x, u, ratio, n_steps, rate, h, run, f, fa, buf, box, stage,
              update, meas, ma, ctl, ca, sat, sa, tru, ta, X, Y, U, UC, out, u_row, LOG, TR,
              cnt):
    """Ticks ``i`` to ``i_end - 1`` (module docstring) from the state ``x`` (a tuple; ``buf[0]``
    holds it) at tick ``i``; ``u`` is a tuple of the input's length (its values unused); the
    measurement of tick ``j`` goes to row ``j - i0`` of ``Y``. Returns ``(x, i, k, status)``:
    status :data:`DONE`: ``x`` the state at tick ``i = i_end`` (step ``k``);
    :data:`LEFT_BOX` / :data:`NONFINITE`: tick ``i`` is recorded and its steps reached step
    ``k`` with the state ``x`` outside the box / not finite (before the plant's hooks);
    :data:`BAD_COMMAND`: the command of tick ``i`` is not finite (tick ``i`` not recorded,
    ``x`` its state). ``cnt`` counts the ticks and entries clipped by ``sat``."""
    nx = len(x)
    nu = len(u)
    k = i * ratio
    while i < i_end:
        k = i * ratio
        t = k / rate
        for j in range(nx):
            X[i, j] = x[j]
        y = Y[i - i0]
        meas(t, x, y, *ma)
        ctl(t, y, out, *ca)
        s = 0.0
        for j in range(nu):
            s += out[u_row, j]
        if not math.isfinite(s):
            return x, i, k, BAD_COMMAND
        for j in range(nu):
            UC[i, j] = out[u_row, j]
        n = sat(out[u_row], U[i], *sa)
        if n:
            cnt[0] += 1
            cnt[1] += n
        for j in range(nu):
            u = _with_item(u, j, U[i, j])
        for r in range(LOG.shape[0]):
            for j in range(LOG.shape[2]):
                LOG[r, i, j] = out[r, j]
        tru(t, x, u, TR[i], *ta)
        k1 = k + ratio
        if k1 > n_steps:
            k1 = n_steps
        xn, k, status = run(f, fa, buf, x, u, k, k1, rate, h, box, stage, update)
        if status:
            return xn, i, k, status
        x = xn
        i += 1
    return x, i, k, DONE


_KERNEL: dict = {}


def _kernel(typed: bool = True):
    """:func:`_tick_run` compiled: ``typed``, for parts typed by their signatures
    (:class:`~hydrobs._jit.Fn`), cached on disk like any kernel; else for parts typed as the
    dispatchers they are (compiled once per process: numba cannot key a disk cache on a
    dispatcher)."""
    if typed not in _KERNEL:
        _KERNEL[typed] = kernel(_tick_run, cache=typed)
    return _KERNEL[typed]


class _Untyped(Exception):
    """Why the parts keep the dispatcher typing."""


def _typed_parts(parts, x: tuple, u: tuple, Y, out, U, TR):
    """The compiled functions among ``parts`` (the tick loop's arguments after ``u``, up to
    the recorder's arrays) typed by the signatures of their calls in :func:`_tick_run` and
    :func:`~hydrobs.sim.integrators._rk4_run` (:func:`~hydrobs._jit.fn_arg`). Raises
    :class:`_Untyped` when that cannot give a loop keyed by value: a part's arguments hold a
    compiled function as a dispatcher, or the right-hand side does not return the state's
    type (a tuple of nx floats)."""
    (ratio, n_steps, rate, h, run, f, fa, buf, box, stage, update, meas, ma, ctl, ca, sat, sa,
     tru, ta) = parts
    for name, args in (("right-hand side", fa), ("measure", ma), ("controller step", ca),
                       ("saturate", sa), ("truth", ta)):
        if any(names_a_dispatcher(arg_type(f, a)) for a in args):
            raise _Untyped(f"the {name}'s arguments hold a compiled function that is not typed "
                           "by its signature (pass it as hydrobs._jit.fn_arg(...))")
    f_t = fn_arg(f, 0.0, x, u, *fa)
    if f_t.type.signature.return_type != arg_type(f, x):
        raise _Untyped("the right-hand side does not return a tuple of the state's type")
    stage_t = fn_arg(stage, buf, 1, x, 0.5)
    update_t = fn_arg(update, buf, x, 0.5, 0.5)
    k = ratio * 0
    run_t = fn_arg(_kernels()["_rk4_run_typed"], f_t, fa, buf, x, u, k, k, rate, h, box,
                   stage_t, update_t)
    return (ratio, n_steps, rate, h, run_t, f_t, fa, buf, box, stage_t, update_t,
            fn_arg(meas, 0.0, x, Y[0], *ma), ma, fn_arg(ctl, 0.0, Y[0], out, *ca), ca,
            fn_arg(sat, out[0], U[0], *sa), sa, fn_arg(tru, 0.0, x, u, TR[0], *ta), ta)


class TickLoop:
    """The compiled tick loop bound to one run's parts and record (:func:`bind`); counts the
    clipped inputs into the run's ``inputs`` (``ticks``, ``entries``)."""

    def __init__(self, plant, step: CompiledStep, stepper, rec, clock, inputs, layout) -> None:
        self.stepper, self.rec, self.inputs, self.layout = stepper, rec, inputs, layout
        f, fa, box, stage, update = stepper._run_args
        meas, ma = plant.compiled_measure
        sat, sa = plant.compiled_saturate
        tru, ta = plant.compiled_truth
        width = sum(size for _, _, _, size in layout)
        #: ticks per compiled call (:data:`BLOCK` when bound)
        self.block = int(BLOCK)
        self.Y = np.zeros((self.block, width))
        self.out = np.zeros(step.out_shape)
        self.cnt = np.zeros(2, dtype=np.int64)
        self.u_row = int(step.u_row)
        self._parts = (clock.ratio, clock.n_steps, clock.rate, clock.dt_plant,
                       _kernels()["_rk4_run"], f, fa, stepper.buf, box, stage, update,
                       meas, tuple(ma), step.fn, tuple(step.args), sat, tuple(sa), tru,
                       tuple(ta))
        # a controller without logs writes none (an empty block of log rows)
        LOG = rec.LOG if rec.LOG is not None else np.zeros((0, 1, step.out_shape[1]))
        self._tail = (rec.X, self.Y, rec.U, rec.UC, self.out, self.u_row, LOG, rec.TR, self.cnt)
        self._ep = None
        #: how the parts are typed once bound: "signature" (the loop is cached on disk) or
        #: "dispatcher: <why>"
        self.typing = None

    def _bind(self, x: tuple, u: tuple) -> None:
        """The entry point of :func:`_tick_run` for this run's types: the parts typed by their
        signatures (cached kernel; each block's call then unboxes every function, some
        hundred microseconds), else as dispatchers (a kernel compiled in this process)."""
        rec = self.rec
        why = ""
        try:
            typed = _typed_parts(self._parts, x, u, self.Y, self.out, rec.U, rec.TR)
        except _Untyped as exc:
            typed, why = None, str(exc)
        except Exception as exc:      # a part numba cannot type so: the dispatchers then
            typed, why = None, f"typing the parts by signature raised {exc!r}"[:300]
        parts = typed if typed is not None else self._parts
        self.typing = "signature" if typed is not None else f"dispatcher: {why}"
        self._ep = entry_point(_kernel(typed is not None),
                               *((0, 0, 0, x, u) + parts + self._tail))
        self._values = values(parts)

    def run(self, x: tuple, u: tuple, i: int, i_end: int):
        """Ticks ``i`` to ``i_end - 1`` (at most :attr:`block`) from the state ``x`` at tick
        ``i`` (``u`` the last held input, for its length): ``(x, i, k, status)`` as
        :func:`_tick_run`, the measurements of the ticks run copied into the record and the
        plant stepper's count of steps updated. The caller counts the controller calls and
        hands a status other than DONE on as the Python loop would."""
        rec, stepper = self.rec, self.stepper
        rec.flush()                 # the Python ticks' pending rows first
        if x is not stepper._x:
            stepper._store(stepper.buf, 0, x)
        stepper._x = None
        if self._ep is None:
            self._bind(x, u)
        args = (i, i_end, i, x, u) + self._values + self._tail
        self.cnt[:] = 0
        xo, i1, k, status = self._ep(*args)
        n_y = i1 - i + (1 if status in (LEFT_BOX, NONFINITE) else 0)
        for key, shape, off, size in self.layout:
            rec.y[key][i:i + n_y] = self.Y[:n_y, off:off + size].reshape((n_y,) + shape)
        clipped_ticks, clipped_entries = self.cnt.tolist()
        self.inputs.ticks += clipped_ticks
        self.inputs.entries += clipped_entries
        stepper.k_done = k
        if status == DONE:
            stepper._x = xo
        return xo, i1, k, status


def bind(plant, controller, stepper, rec, clock, inputs, sensors) -> TickLoop | str:
    """The compiled tick loop for this run after its first (Python) tick, or why not (a
    string: the run stays on the Python loop)."""
    if not jit_enabled():
        return "numba is not installed or HYDROBS_JIT=0"
    if sensors is not None:
        return "sensor models run in Python"
    if getattr(stepper, "_run_args", None) is None:
        return ("the integrator is not RK4 over a compiled right-hand side "
                "(plant.compiled_rhs), or the plant-rate state is recorded")
    for name in ("compiled_measure", "compiled_saturate", "compiled_truth"):
        if getattr(plant, name, None) is None:
            return f"the plant has no {name}"
    layout, _ = flat_layout(getattr(plant, "measure_layout", None) or ())
    if sorted(k for k, *_ in layout) != sorted(rec.y) or any(
            rec.y[k].shape[1:] != shape for k, shape, _, _ in layout):
        return "plant.measure_layout does not match what plant.measure returned"
    if rec.TR is None:
        return "the plant has no flat truth (truth_flat, truth_layout)"
    make = getattr(controller, "compiled_step", None)
    if make is None:
        return f"controller {type(controller).__name__} has no compiled_step"
    step = make(layout)
    if isinstance(step, str):
        return step
    if len(step.out_shape) != 2 or not (
            (rec.LOG is not None and rec._log_index is None
             and rec._log_keys == tuple(step.log_keys)
             and rec.LOG.shape[2:] == tuple(step.out_shape[1:]))
            or (not step.log_keys and not rec.logs)):
        return "the controller's logs are not the rows of its compiled step's output"
    return TickLoop(plant, step, stepper, rec, clock, inputs, layout)
