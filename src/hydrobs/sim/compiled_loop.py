"""Whole runs of controller ticks in one compiled call: the compiled tick loop.

When every part of a tick has a compiled form, :func:`hydrobs.sim.simulate` runs the ticks
after the first in blocks of :data:`BLOCK` ticks through one compiled call (the loop of
:func:`make_tick_run`) instead of calling each part from Python. A tick there is the Python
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

Compiling and caching: the loop is a closure over the parts' plain functions
(:func:`make_tick_run`; a kernel's ``py_func``, :func:`hydrobs._jit.law`), which numba compiles
into the loop's own code; one loop is built per set of parts and process. It is cached on
disk, so that a new process loads it, when numba's cache key is sound for it
(:func:`hydrobs._jit.why_not_cached`): every function it closes over is hydrobs's own code and
pickles the same way in every process, and no argument is typed as a dispatcher. Otherwise it
is compiled in each process (``TickLoop.caching`` says why).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import (arg_type, entry_point, jit_enabled, kernel, law, names_a_dispatcher,
                    why_not_cached)
from ..contracts.controller import CompiledStep
from .integrators import _kernels, _rk4_run, _rk4_stage, _rk4_update, _with_item
from .recorder import flat_layout

__all__ = ["BLOCK", "TickLoop", "bind", "make_tick_run"]

#: ticks per compiled call (Ctrl-C and progress are seen between calls)
BLOCK = 10_000

#: statuses of the loop (:func:`make_tick_run`)
DONE, LEFT_BOX, NONFINITE, BAD_COMMAND = 0, 1, 2, 3


def make_tick_run(f, meas, ctl, sat, tru):
    """The tick loop over these parts (plain functions numba compiles into it): the right-hand
    side ``f(t, x, u, *fa)``, ``meas(t, x, y, *ma)``, the controller step
    ``ctl(t, y, out, *ca)``, ``sat(u_cmd, u, *sa)`` and ``tru(t, x, u, tr, *ta)`` (module
    docstring). The loop is a plain Python function; compiled (``kernel``) it is the compiled
    tick loop."""
    _kernels()                      # registers _rk4_run, its stage functions and _with_item

    def tick_run(i, i_end, i0, x, u, ratio, n_steps, rate, h, fa, buf, box, ma, ca, sa, ta, X,
                 Y, U, UC, out, u_row, LOG, TR, cnt):
        """Ticks ``i`` to ``i_end - 1`` (module docstring) from the state ``x`` (a tuple;
        ``buf[0]`` holds it) at tick ``i``; ``u`` is a tuple of the input's length (its values
        unused); the measurement of tick ``j`` goes to row ``j - i0`` of ``Y``. Returns
        ``(x, i, k, status)``: status :data:`DONE`: ``x`` the state at tick ``i = i_end``
        (step ``k``); :data:`LEFT_BOX` / :data:`NONFINITE`: tick ``i`` is recorded and its
        steps reached step ``k`` with the state ``x`` outside the box / not finite (before
        the plant's hooks); :data:`BAD_COMMAND`: the command of tick ``i`` is not finite (tick
        ``i`` not recorded, ``x`` its state). ``cnt`` counts the ticks and entries clipped by
        ``sat``."""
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
            xn, k, status = _rk4_run(f, fa, buf, x, u, k, k1, rate, h, box, _rk4_stage,
                                     _rk4_update)
            if status:
                return xn, i, k, status
            x = xn
            i += 1
        return x, i, k, DONE

    return tick_run


_LOOPS: dict = {}


def _loop_kernel(parts: tuple, cache: bool):
    """The compiled :func:`make_tick_run` over ``parts`` (plain functions), one per process
    (and per ``cache``)."""
    key = (parts, cache)
    k = _LOOPS.get(key)
    if k is None:
        k = _LOOPS[key] = kernel(make_tick_run(*parts), cache=cache)
    return k


class TickLoop:
    """The compiled tick loop bound to one run's parts and record (:func:`bind`); counts the
    clipped inputs into the run's ``inputs`` (``ticks``, ``entries``)."""

    def __init__(self, plant, step: CompiledStep, stepper, rec, clock, inputs, layout) -> None:
        self.stepper, self.rec, self.inputs, self.layout = stepper, rec, inputs, layout
        f, fa, box, _, _ = stepper._run_args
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
        #: the parts' plain functions, in make_tick_run's order
        self.laws = tuple(law(p) for p in (f, meas, step.fn, sat, tru))
        #: each part's own arguments, by the part's name
        self.part_args = {"right-hand side": fa, "measure": tuple(ma),
                          "controller step": tuple(step.args), "saturate": tuple(sa),
                          "truth": tuple(ta)}
        a = self.part_args
        self._head = (clock.ratio, clock.n_steps, clock.rate, clock.dt_plant, fa, stepper.buf,
                      box, a["measure"], a["controller step"], a["saturate"], a["truth"])
        # a controller without logs writes none (an empty block of log rows)
        LOG = rec.LOG if rec.LOG is not None else np.zeros((0, 1, step.out_shape[1]))
        self._tail = (rec.X, self.Y, rec.U, rec.UC, self.out, self.u_row, LOG, rec.TR, self.cnt)
        self._ep = None
        #: where the compiled loop is kept once bound: "disk" (a new process loads it) or
        #: "process: <why not on disk>"
        self.caching = None

    def _why_not_cached(self) -> str | None:
        """None if this loop may be cached on disk, else why not (module docstring)."""
        why = why_not_cached(self.laws)
        if why is not None:
            return f"a part's code: {why}"
        typer = _kernels()["_store"]
        for name, args in self.part_args.items():
            if any(names_a_dispatcher(arg_type(typer, a)) for a in args):
                return (f"the {name}'s arguments hold a compiled function (typed as a "
                        "dispatcher, which no disk cache can key on)")
        return None

    def _bind(self, x: tuple, u: tuple) -> None:
        """The entry point of the loop for this run's types."""
        why = self._why_not_cached()
        self.caching = "disk" if why is None else f"process: {why}"
        self._ep = entry_point(_loop_kernel(self.laws, why is None),
                               *((0, 0, 0, x, u) + self._head + self._tail))

    def run(self, x: tuple, u: tuple, i: int, i_end: int):
        """Ticks ``i`` to ``i_end - 1`` (at most :attr:`block`) from the state ``x`` at tick
        ``i`` (``u`` the last held input, for its length): ``(x, i, k, status)`` as
        :func:`make_tick_run`'s loop, the measurements of the ticks run copied into the record
        and the plant stepper's count of steps updated. The caller counts the controller calls
        and hands a status other than DONE on as the Python loop would."""
        rec, stepper = self.rec, self.stepper
        rec.flush()                 # the Python ticks' pending rows first
        if x is not stepper._x:
            stepper._store(stepper.buf, 0, x)
        stepper._x = None
        if self._ep is None:
            self._bind(x, u)
        args = (i, i_end, i, x, u) + self._head + self._tail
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
