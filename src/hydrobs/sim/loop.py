"""The multi-rate sample-and-hold simulation loop: :func:`simulate`.

Semantics (written down exactly, as Drake's ``ZeroOrderHold`` does)
------------------------------------------------------------------
* Time is an integer plant-clock counter ``k``; ``t_k = k / f_plant`` with
  ``f_plant = 1 / dt_plant`` rounded to an integer when it is one (within 1e-9, as for the
  thesis's 1e-4 s), so ``t_k`` is the double nearest to the exact ``k * dt_plant`` and time
  never accumulates round-off (100 s at 1e-4 s ends at exactly ``t = 100.0``).
* The controller period is ``dt_ctrl = r * dt_plant`` with an integer ``r`` (within 1e-9
  relative, else :class:`ParameterError`). Controller tick ``i`` is clock count ``k = i r``.
* At t = 0: ``y0 = plant.measure(0, x0)``, ``controller.reset(0, y0)``, then at every tick
  ``t_i`` (including t = 0): ``y = plant.measure(t_i, x)``; ``u_cmd, logs = controller.step(t_i,
  y)``; ``u, n = plant.saturate(u_cmd)`` (``n`` clipped entries are counted); the sample
  ``(t_i, x, u, u_cmd, y, logs, plant.truth(t_i, x, u))`` is recorded; then ``u`` is held
  constant (zero-order hold) while the integrator carries the state to the next tick. The
  controller is not called at ``t_end`` (a 100 s run at 1 kHz makes 100 000 calls, samples at
  0 ... 99.999 s); the state at ``t_end`` is ``result.x_final`` (``result.t_final == t_end``).
* Plant integration (:mod:`hydrobs.sim.integrators`): by default classical fixed-step RK4 with
  ``h = dt_plant`` (4 ``deriv`` calls per step, stage times ``t_k``, ``t_k + h/2``,
  ``t_k + h/2`` and the left limit of ``t_{k+1}``: a step integrates over ``[t_k, t_{k+1})``);
  ``integrator=DormandPrince54(rtol, atol)`` chooses its steps
  by error control within each hold interval, restarted at each tick, never stepping across
  one (then ``dt_plant`` is only the clock's resolution). Either way no stage time leaves the
  hold interval and the input is the held one.
* After each accepted step the new state is checked for NaN/inf (a fast sum test, confirmed
  entry by entry), then ``plant.post_step(x)`` may project it in place (clamped entries
  counted) and ``plant.check_state(t, x)`` may report a physical divergence. Any bad value
  stops the run with :class:`~hydrobs.errors.SimulationDivergedError` naming the time, the
  subsystem ("plant" or "controller"), the index and label, and carrying the partial
  :class:`SimResult` (every sample recorded before the failure; ``x_final`` / ``t_final`` = last
  good state and its time). A non-finite controller output is the same error with subsystem
  "controller" (the failing tick is not recorded).
* Any other exception raised inside the run by the plant's or the controller's own code
  (``plant.measure``, ``controller.reset`` / ``controller.step`` (also an output of the wrong
  shape), ``plant.saturate``, ``plant.deriv`` / ``deriv_floats``, ``plant.post_step``,
  ``plant.check_state``, ``plant.truth`` / ``truth_flat``, the progress callable) or by the
  recording of a sample (a dict whose keys, shape or type differ from the first sample's, e.g.
  a log that changes shape) stops the run with a :class:`~hydrobs.errors.SimulationError`
  (status "failed"): its message names the component (e.g. ``"controller logs['e']"``), the
  time and the tick; ``err.time``, ``err.tick``, ``err.component`` hold them, ``__cause__`` is
  the original exception (with its traceback), and ``partial_result`` every sample of the
  ticks completed before (``x_final`` / ``t_final`` = the last good state and its time: the
  state at the failing tick, or the last accepted plant step when the plant's integration
  failed). The error keeps the original's category (a ``ValueError`` or a hydrobs
  ``ShapeError`` etc. comes out as a SimulationError subclass deriving from it, see
  :func:`hydrobs.errors.simulation_error_for`). The checks of the arguments (rates, ``x0``,
  the plant's :meth:`~hydrobs.sim.Plant.check_initial_state`) run before any of this and raise
  their own errors (ParameterError, ShapeError) with nothing run.
* Declared signals (:mod:`hydrobs.contracts.signals`): the plant's ``input_signals``,
  ``measurement_signals``, ``truth_signals`` and the controller's ``log_signals`` are read
  before the run (a malformed declaration raises ParameterError) and copied into
  ``result.signals``; at the end of a completed run every declared key must have been recorded
  with its declared shape, else a SimulationError (component "signal declarations", a
  ShapeError) carrying the result; a recorded key a declared group does not list gives an
  ``UndeclaredSignalWarning``. Undeclared groups are recorded as they come.
* Ctrl-C (KeyboardInterrupt) during the loop: by default (``on_interrupt="raise"``) a
  :class:`SimulationInterrupted` (a KeyboardInterrupt subclass, so a command-line run still
  stops) is raised carrying ``partial_result`` (status "interrupted"); with
  ``on_interrupt="return"`` that partial result is returned instead.
* Deterministic: no randomness and no wall-clock dependence of the numbers, so the same inputs
  give bit-identical arrays (only ``counters["wall_time_s"]`` differs between runs; the
  progress hook is called on wall-clock time but cannot change the run).

State, float path and array path (:mod:`hydrobs.sim.plant_calls`): the loop keeps the state as
a tuple of Python floats. A plant may define ``deriv_floats(t, x, u) -> sequence of floats``
(``x`` a tuple of floats, ``u`` the held input as a tuple of floats; same values as
``deriv``); the loop then calls it directly (the float path). Otherwise (or with
``use_floats=False``) it calls ``deriv(t, x, u)`` with an array made from the tuple and the
held input as a read-only array (the array path). The integrators compute on the tuples with
the same kernels on both paths, so the two give bit-identical results. ``post_step`` gets a
mutable copy of the new state (a list on the float path, an array on the array path) that it
may change in place, ``check_state`` that same object after it; ``measure`` and ``truth`` get
the state as an array.

Flat truth: a plant may also define ``truth_layout`` (a tuple of ``(key, shape)`` pairs) and
``truth_flat(t, x, u) -> sequence of floats`` (``x``, ``u`` tuples of floats, on both paths):
the entries of ``truth(t, x, u)`` raveled and concatenated in
layout order (same values). The loop then records the truth of a tick as one row of one array
and splits it into the ``truth`` dict of named arrays at the end; ``truth`` itself is not
called.

Progress: ``progress=True`` prints a line to stderr about every 5 % of the ticks and at the
end; a callable ``progress(t_sim, t_end)`` is called at most every :data:`PROGRESS_INTERVAL_S`
of wall time (the loop looks at the clock every few ticks, not at every one) and once when the
run ends, however it ends.

Compiled tick loop (:mod:`hydrobs.sim.compiled_loop`): when every part of a tick has a
compiled form, the ticks after the first run in blocks of :data:`~hydrobs.sim.compiled_loop.
BLOCK` in one compiled call each, with the semantics above bit for bit (a state leaving the
plant's box hands the rest of its hold interval back to the Python stepper; progress and
Ctrl-C are seen between blocks; an exception inside a block stops the run as component
"compiled tick loop" with the samples before the block). ``compiled_loop=False`` keeps every
tick in Python; ``result.counters["tick_loop"]`` says which ran and why.

Structure: :func:`simulate` is a scheduler over the controller ticks; the pieces are helpers:
the integrator's stepper (:mod:`~hydrobs.sim.integrators`), the
:class:`~hydrobs.sim.recorder.Recorder` (arrays allocated once, one row per tick), the state
checker and right-hand side (:mod:`~hydrobs.sim.plant_calls`), the input stage (shape and NaN
checks, saturation count), the progress reporter and the result builder (result, divergence
error, interruption). Per tick the loop writes the state into its row of the record (the array
the plant's ``measure`` reads), buffers the input and flat-truth rows for block writes, and
calls ``post_step`` / ``check_state`` only when the plant overrides them.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Mapping

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import (ParameterError, ShapeError, SimulationDivergedError, SimulationError,
                      simulation_error_for)
from .integrators import (Clock, Integrator, _Diverged, _Failed, _StepsInterrupted,
                          resolve_integrator)
from ..contracts import Controller, Plant, SignalSet
from .compiled_loop import BAD_COMMAND, DONE, LEFT_BOX, bind as bind_ticks
from .plant_calls import PlantRHS, StateChecker, overrides
from .recorder import Recorder
from ..contracts.signals import GROUPS, signal_problems
from .result import SimResult, jsonable, library_versions
from .sensors import SensorSet, sensed_measure

_REL_TOL = 1e-9
#: shortest wall-clock interval [s] between two calls of a progress callable
PROGRESS_INTERVAL_S = 0.2


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`simulate`; ``partial_result`` holds every sample recorded so far
    (status "interrupted")."""

    def __init__(self, message: str, partial_result: SimResult) -> None:
        super().__init__(message)
        self.partial_result = partial_result


# ------------------------------------------------------------------------ checks, clock
def _integer_ratio(name: str, value: float, what: str, fix: str) -> int:
    n = round(value)
    if n < 1 or abs(value - n) > _REL_TOL * max(abs(value), 1.0):
        raise ParameterError(f"{name} = {value!r} must be a whole number >= 1 ({what}); {fix}")
    return int(n)


def _labels(plant, controller, on_interrupt: str) -> tuple[list[str], list[str]]:
    """The state and input labels, after checking the two parts' methods."""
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
    if not x_labels:
        raise ParameterError(f"plant {type(plant).__name__} has no state_labels; give one label "
                             "per state entry")
    return x_labels, [str(s) for s in plant.input_labels]


def _clock(dt_plant: float, dt_ctrl: float, t_end: float, controller) -> Clock:
    h = check_positive("dt_plant", dt_plant, "s", "The thesis uses 1e-4 s.")
    dt_c = check_positive("dt_ctrl", dt_ctrl, "s", "The thesis uses 1e-3 s.")
    t_end = check_positive("t_end", t_end, "s")
    ratio = _integer_ratio(f"dt_ctrl/dt_plant = {dt_c:g} s / {h:g} s", dt_c / h,
                           "the controller period must be a whole number of plant steps",
                           "choose e.g. dt_plant=1e-4, dt_ctrl=1e-3")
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
    return Clock(rate=rate, dt_plant=h, dt_ctrl=dt_c, ratio=ratio, n_steps=n_steps,
                 n_ticks=-(-n_steps // ratio), t_end=t_end)


# ------------------------------------------------------------------------ per-tick helpers
class _Inputs:
    """Controller output -> ``(u_cmd, uc_row, u, uh, u_row)``: the command as a float array
    (shape and NaN checked) and as a list of floats, the saturated held input as an array
    (a read-only copy when the plant receives it as an array: array path, or ``truth`` as a
    dict), the same in the form the plant's right-hand side takes, and as a tuple of floats
    (recorded, and given to ``truth_flat``); saturations counted."""

    def __init__(self, plant, u_labels: list[str], floats: bool, truth_dict: bool) -> None:
        self.saturate = plant.saturate if hasattr(plant, "saturate") else None
        self.labels = u_labels
        self.shape = (len(u_labels),)
        self.floats = floats
        self.read_only = not floats or truth_dict
        self.ticks = self.entries = 0

    def __call__(self, t: float, u_cmd):
        u_cmd = np.asarray(u_cmd, dtype=float)
        if u_cmd.shape != self.shape:
            raise ShapeError(f"controller.step returned an input of shape {u_cmd.shape} at "
                             f"t = {t:g} s; the plant takes shape ({len(self.labels)},) "
                             f"({', '.join(self.labels)})")
        uc_row = u_cmd.tolist()
        if not math.isfinite(sum(uc_row)):      # a finite sum: all finite
            bad = np.flatnonzero(~np.isfinite(u_cmd))
            if bad.size:
                raise _Diverged(t, "controller", int(bad[0]),
                                f"output became non-finite (u_cmd = {uc_row})")
        if self.saturate is not None:
            try:
                u, n_clip = self.saturate(u_cmd)
            except Exception as exc:
                raise _Failed("plant.saturate", t, exc) from exc
            if n_clip:
                self.ticks += 1
                self.entries += int(n_clip)
            if self.read_only:
                u = np.array(u, dtype=float)
                u.flags.writeable = False      # the held input: the plant must not change it
            elif type(u) is not np.ndarray or u.dtype != np.float64:
                u = np.asarray(u, dtype=float)
            u_row = u.tolist()
        else:
            u_row = uc_row
            if self.read_only:
                u = u_cmd.copy()
                u.flags.writeable = False
            else:
                u = u_cmd
        u_row = tuple(u_row)
        return u_cmd, uc_row, u, u_row if self.floats else u, u_row


class _Progress:
    """``progress=True``: a line on stderr about every 5 % of the ticks and at the end;
    ``progress=callable``: ``progress(t_sim, t_end)`` at most every
    :data:`PROGRESS_INTERVAL_S` of wall time and once at the end. ``next`` is the tick at which
    the loop next calls :meth:`update`."""

    def __init__(self, progress, clock: Clock, t_end: float, label: str, wall0: float) -> None:
        self.cb = progress if callable(progress) else None
        self.printing = bool(progress) and self.cb is None
        self.t_end, self.label, self.wall0 = t_end, label, wall0
        self.n = clock.n_ticks
        self.every = max(1, self.n // 20)
        self.stride = 1
        self.last_call = wall0
        self.next = self.every if self.printing else (1 if self.cb else self.n + 1)

    def update(self, i: int, t: float) -> int:
        now = time.perf_counter()
        if self.printing:
            wall = now - self.wall0
            print(f"{self.label}: {100.0 * i / self.n:5.1f} %  t = {t:.3f} / {self.t_end:g} s  "
                  f"({wall:.1f} s wall, {t / wall:.2f}x real time)", file=sys.stderr, flush=True)
            return i + self.every
        if now - self.last_call >= PROGRESS_INTERVAL_S:
            self.cb(t, self.t_end)
            self.last_call = now
        # look at the clock again after about a tenth of the interval
        rate = i / max(now - self.wall0, 1e-9)
        self.stride = max(1, min(int(0.1 * PROGRESS_INTERVAL_S * rate), 100_000))
        return i + self.stride

    def finish(self, t: float, completed: bool) -> None:
        if self.cb is not None:
            self.cb(t, self.t_end)
        elif self.printing and completed:
            wall = time.perf_counter() - self.wall0
            print(f"{self.label}: 100.0 %  t = {self.t_end:g} s  ({wall:.1f} s wall, "
                  f"{self.t_end / wall:.2f}x real time)", file=sys.stderr, flush=True)


def _finish_after_failure(prog: _Progress, t: float, component: str) -> None:
    """The progress report's last call after a failure (skipped when the progress callable was
    what failed; a second failure of it is dropped: the first error is the one raised)."""
    if component == "progress":
        return
    try:
        prog.finish(t, completed=False)
    except Exception:               # noqa: BLE001 - the run's own error is being raised
        pass


class _Results:
    """Builds the :class:`SimResult` of a run (any status) and its divergence error."""

    def __init__(self, plant, controller, clock: Clock, integ: Integrator, labels: dict,
                 x0: list, name: str, meta, rec: Recorder, stepper, checker: StateChecker,
                 inputs: _Inputs, wall0: float) -> None:
        self.clock, self.integ, self.labels, self.name = clock, integ, labels, name
        self.rec, self.stepper, self.checker, self.inputs, self.wall0 = (rec, stepper, checker,
                                                                         inputs, wall0)
        #: how the ticks ran (``counters["tick_loop"]``): "compiled" (after the first, see
        #: :mod:`hydrobs.sim.compiled_loop`) or "python: <why>"
        self.tick_loop = "python"
        p_params = dict(plant.params()) if hasattr(plant, "params") else {}
        c_params = dict(controller.params()) if hasattr(controller, "params") else {}
        self.params = {
            "plant": jsonable(p_params), "controller": jsonable(c_params),
            "plant_type": f"{type(plant).__module__}.{type(plant).__qualname__}",
            "controller_type": f"{type(controller).__module__}.{type(controller).__qualname__}",
            "rates": {"dt_plant": clock.dt_plant, "dt_ctrl": clock.dt_ctrl,
                      "t_end": clock.t_end, "ratio": clock.ratio,
                      "integrator": jsonable(integ.describe()), "hold": "zero-order"},
            "x0": list(x0)}
        self.signals = SignalSet.of(plant, controller)     # a bad declaration raises here
        self.meta = dict(jsonable(dict(meta or {})))
        if "robot" not in self.meta and p_params.get("robot") is not None:
            self.meta["robot"] = jsonable(p_params["robot"])

    def counters(self, n_calls: int) -> dict[str, Any]:
        st = self.stepper.stats()
        c = {"plant_steps": st["steps"], "controller_calls": n_calls,
             "saturated_ticks": self.inputs.ticks, "saturated_entries": self.inputs.entries,
             "clamped_entries": self.checker.clamped, "integrator": self.integ.name,
             "integrator_settings": jsonable(self.integ.settings())}
        c.update({f"integrator_{k}": v for k, v in st.items()})
        c["tick_loop"] = self.tick_loop
        c["wall_time_s"] = time.perf_counter() - self.wall0
        return c

    def result(self, status: str, message: str, n: int, n_calls: int, t_final: float,
               x_final) -> SimResult:
        clock = self.clock
        n_plant = self.stepper.stats()["steps"] if self.rec.XP is not None else None
        a = self.rec.arrays(n, n_plant)
        res = SimResult(
            t=np.arange(n) * clock.ratio / clock.rate, x=a["x"], u=a["u"], u_cmd=a["u_cmd"],
            y=a["y"], logs=a["logs"], truth=a["truth"], labels=self.labels, status=status,
            message=message, counters=self.counters(n_calls), params=self.params,
            versions=library_versions(), meta=self.meta, name=self.name, t_final=t_final,
            x_final=np.array(x_final, dtype=float),
            t_plant=np.arange(n_plant + 1) / clock.rate if n_plant is not None else None,
            x_plant=a["x_plant"], signals=self.signals)
        if n and status != "completed":
            # a partial result: keys listed, not checked (the run has already failed)
            _, und = signal_problems(self.signals, res.recorded_shapes())
            res.signals = SignalSet(**{g: getattr(self.signals, g) for g in GROUPS},
                                    undeclared=und)
        return res

    def diverged(self, d: _Diverged, n: int, n_calls: int, x, t: float, tick: int
                 ) -> SimulationDivergedError:
        label = self.labels["x" if d.subsystem == "plant" else "u"][d.index]
        var = "x" if d.subsystem == "plant" else "u_cmd"
        msg = (f"{d.subsystem} {d.what} at t = {d.t:.6g} s: {var}[{d.index}] ({label}); the run "
               f"stopped and err.partial_result holds the {n} samples recorded before. "
               + ("Check the gains and the plant parameters, or reduce dt_plant."
                  if d.subsystem == "plant" else "Check the controller's gains and inputs."))
        x_last, t_last = (x, t) if d.x_last is None else (d.x_last, d.t_last)
        part = self.result("diverged", msg, n, n_calls, t_last, x_last)
        return SimulationDivergedError(msg, time=d.t, subsystem=d.subsystem, index=d.index,
                                       partial_result=part, tick=tick)

    def failed(self, component: str, cause: BaseException, t_call: float, tick: int, n: int,
               n_calls: int, x_last, t_last: float, t_step: float | None = None
               ) -> SimulationError:
        """The :class:`SimulationError` (category kept) for ``cause`` raised by ``component``
        at ``t_call`` during tick ``tick``, carrying the partial result (``n`` samples, last
        good state ``x_last`` at ``t_last``)."""
        where = (f"in the plant step from t = {t_call:.6g} s to {t_step:.6g} s"
                 if t_step is not None else f"at t = {t_call:.6g} s")
        what = str(cause).strip() or "(no message)"
        msg = (f"{component} raised {type(cause).__name__} {where} (controller tick {tick}, "
               f"t_{tick} = {tick * self.clock.ratio / self.clock.rate:.6g} s): {what}. The run "
               f"stopped; err.partial_result holds the {n} samples recorded before the failure "
               f"and the last good state (t = {t_last:.6g} s); err.__cause__ is the original "
               "exception with its traceback.")
        part = self.result("failed", msg, n, n_calls, t_last, x_last)
        return simulation_error_for(cause)(msg, time=t_call, component=component, tick=tick,
                                           partial_result=part)


# ------------------------------------------------------------------------ the scheduler
def simulate(plant: Plant, controller: Controller, *, t_end: float, x0,
             dt_plant: float = 1e-4, dt_ctrl: float = 1e-3,
             integrator: Integrator | None = None,
             progress: bool | Callable[[float, float], Any] = False,
             name: str = "", record_plant_rate: bool = False,
             meta: Mapping[str, Any] | None = None, on_interrupt: str = "raise",
             use_floats: bool = True, sensors: SensorSet | None = None,
             compiled_loop: bool = True) -> SimResult:
    """Run ``plant`` under ``controller`` from ``x0`` over [0, ``t_end``] (semantics in the
    module docstring).

    Parameters
    ----------
    plant : Plant
        The continuous "true" system (``deriv``, ``measure``, optional hooks).
    controller : Controller
        Sampled controller; its ``dt`` must equal ``dt_ctrl``.
    t_end : float
        Horizon [s]; a whole number of ``dt_plant``.
    x0 : array_like, shape (plant.nx,)
        Initial true state.
    dt_plant : float
        Plant clock period [s] (thesis: 1e-4 s): the RK4 step; with an adaptive integrator
        only the resolution of the clock (the tick times and ``t_end`` are multiples of it).
    dt_ctrl : float
        Controller period [s] (thesis: 1e-3 s); an integer multiple of ``dt_plant``; the hold
        interval.
    integrator : Integrator, optional
        :class:`~hydrobs.sim.integrators.RK4` (None: ``RK4(dt_plant)``, the thesis's) or
        :class:`~hydrobs.sim.integrators.DormandPrince54` (error-controlled).
    progress : bool or callable
        True: print a progress line to stderr about every 5 % of the run. A callable
        ``progress(t_sim, t_end)`` is called at most every 0.2 s of wall time and once at the
        end (also when the run stops early), e.g. to update one line per job.
    name : str
        Run name (recorded; used in progress lines and file names by the scenarios).
    record_plant_rate : bool
        Also record the state after every plant step (``result.t_plant``, ``result.x_plant``);
        fixed-step integrators only.
    meta : dict, optional
        Free-form JSON-able scenario data stored in ``result.meta`` (``"robot"`` is filled from
        ``plant.params()["robot"]`` when absent).
    on_interrupt : {"raise", "return"}
        What Ctrl-C does: raise :class:`SimulationInterrupted` (default) or return the partial
        result.
    use_floats : bool
        Use the plant's ``deriv_floats`` when it has one (the float path, see the module
        docstring); False forces the array path (same numbers, bit for bit).
    sensors : SensorSet, optional
        What the controller's measurements go through (:mod:`hydrobs.sim.sensors`:
        quantization, noise, bias and drift, delay, sensor faults; seeded). None: ideal
        sensors, ``plant.measure`` called directly. Recorded in ``result.meta["sensors"]``;
        ``result.y`` holds what the controller saw.
    compiled_loop : bool
        Run the ticks after the first in compiled blocks when every part of a tick has a
        compiled form (:mod:`hydrobs.sim.compiled_loop`; the same numbers, bit for bit);
        False keeps every tick in Python. ``result.counters["tick_loop"]`` says which ran
        and, for Python, why.

    Returns
    -------
    SimResult
        Status "completed" (or "interrupted" with ``on_interrupt="return"``); ``counters``
        hold the plant steps, controller calls, saturated and clamped entries and the
        integrator's name, settings and statistics (``integrator_steps``,
        ``integrator_rejected_steps``, ``integrator_deriv_calls``, ...).

    Raises
    ------
    ParameterError
        Bad step sizes, horizon, rate ratio, controller period or integrator (before any
        integration).
    SimulationDivergedError
        Non-finite/diverging plant state or non-finite controller output, with the partial
        result.
    SimulationError
        Any other exception raised during the run by the plant, the controller, the progress
        callable or the recording of a sample (its ``__cause__``), with the partial result
        (see the module docstring).
    """
    x_labels, u_labels = _labels(plant, controller, on_interrupt)
    x = tuple(as_vector("x0", x0, len(x_labels)).tolist())
    measure = sensed_measure(sensors, plant.measure)
    if sensors is not None:
        meta = {**dict(meta or {}), "sensors": sensors.describe()}
    clock = _clock(dt_plant, dt_ctrl, t_end, controller)
    if overrides(plant, "check_initial_state"):
        plant.check_initial_state(np.array(x))     # raises before anything runs
    integ = resolve_integrator(integrator).for_clock(clock, record_plant_rate=record_plant_rate)
    rhs = PlantRHS(plant, x_labels, use_floats)
    checker = StateChecker(plant, rhs.floats)
    has_truth = hasattr(plant, "truth")
    truth_flat = getattr(plant, "truth_flat", None) if has_truth else None
    rec = Recorder(clock.n_ticks, len(x_labels), len(u_labels),
                   truth=plant.truth if has_truth else None, truth_flat=truth_flat,
                   truth_layout=getattr(plant, "truth_layout", None) or (),
                   n_plant=clock.n_steps if record_plant_rate else None)
    if rec.XP is not None:
        rec.XP[0] = x
    stepper = integ.stepper(rhs, checker, clock, rec.XP)
    inputs = _Inputs(plant, u_labels, rhs.floats, has_truth and truth_flat is None)
    wall0 = time.perf_counter()
    out = _Results(plant, controller, clock, integ, {"x": x_labels, "u": u_labels}, list(x),
                   name, meta, rec, stepper, checker, inputs, wall0)
    prog = _Progress(progress, clock, clock.t_end, name or type(plant).__name__, wall0)

    step, advance, X = controller.step, stepper.advance, rec.X
    rate, ratio, n_steps, n_ticks = clock.rate, clock.ratio, clock.n_steps, clock.n_ticks
    next_report = prog.next
    n_rec = n_calls = i = 0
    t = 0.0
    ticks = None
    if not compiled_loop:
        out.tick_loop = "python: compiled_loop=False"
    # each call of a part is wrapped so that a failure names it (try costs nothing in the
    # no-error path); the recorder and the steppers name their own parts
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            try:
                y = measure(0.0, np.array(x))
            except Exception as exc:
                raise _Failed("plant.measure", 0.0, exc) from exc
            try:
                controller.reset(0.0, y)
            except Exception as exc:
                raise _Failed("controller.reset", 0.0, exc) from exc
            while i < n_ticks:
                if ticks is not None:      # a block of ticks in one compiled call
                    t = i * ratio / rate
                    try:
                        xo, i1, k, status = ticks.run(x, uh, i, min(i + ticks.block, n_ticks))
                    except Exception as exc:
                        raise _Failed("compiled tick loop", t, exc) from exc
                    n_calls += i1 - i
                    if status == BAD_COMMAND:
                        n_rec, x, t = i1, xo, i1 * ratio / rate
                        n_calls += 1
                        uc_row = ticks.out[ticks_u_row].tolist()
                        raise _Diverged(t, "controller", StateChecker.first_nonfinite(uc_row),
                                        f"output became non-finite (u_cmd = {uc_row})")
                    if status != DONE:     # the plant left its box: Python ends the interval
                        n_calls += 1
                        n_rec, i = i1 + 1, i1
                        x, t = tuple(X[i1].tolist()), i1 * ratio / rate
                        uh = tuple(rec.U[i1].tolist())
                        k1 = (i1 + 1) * ratio
                        x = advance(x, uh, i1 * ratio, k1 if k1 < n_steps else n_steps,
                                    pending=(xo, k, status == LEFT_BOX))
                        i1 += 1
                    else:
                        x = xo
                    i = n_rec = i1
                    t = i * ratio / rate       # x is the state at tick i (not yet recorded)
                    if i - 1 >= next_report:
                        try:
                            next_report = prog.update(i - 1, (i - 1) * ratio / rate)
                        except Exception as exc:
                            raise _Failed("progress", t, exc) from exc
                    continue
                k0 = i * ratio
                t = k0 / rate
                X[i] = x                   # the state at the tick, recorded and measured
                xa = X[i]
                if i:
                    try:
                        y = measure(t, xa)
                    except Exception as exc:
                        raise _Failed("plant.measure", t, exc) from exc
                try:
                    u_cmd, logs = step(t, y)
                    n_calls += 1
                    u_cmd, uc_row, u, uh, u_row = inputs(t, u_cmd)
                except (_Diverged, _Failed):
                    raise
                except Exception as exc:   # raised in step, or its output has a bad shape
                    raise _Failed("controller.step", t, exc) from exc
                rec.record(i, t, x, xa, u, u_row, uc_row, y, logs)
                n_rec = i + 1
                if i >= next_report:
                    try:
                        next_report = prog.update(i, t)
                    except Exception as exc:
                        raise _Failed("progress", t, exc) from exc
                k1 = k0 + ratio
                x = advance(x, uh, k0, k1 if k1 < n_steps else n_steps)
                if i == 0 and compiled_loop:
                    try:
                        ticks = bind_ticks(plant, controller, stepper, rec, clock, inputs,
                                           sensors)
                    except Exception as exc:   # e.g. a user's compiled_step: Python runs on
                        ticks = (f"binding the compiled loop raised {type(exc).__name__}: "
                                 f"{exc}")
                    if isinstance(ticks, str):
                        out.tick_loop, ticks = f"python: {ticks}", None
                    else:
                        out.tick_loop, ticks_u_row = "compiled", ticks.u_row
                i += 1
    except _Diverged as d:
        err = out.diverged(d, n_rec, n_calls, x, t, i)
        _finish_after_failure(prog, err.partial_result.t_final, d.subsystem)
        raise err from None
    except _Failed as f:
        x_last, t_last = (x, t) if f.x_last is None else (f.x_last, f.t_last)
        err = out.failed(f.component, f.cause, f.t, i, n_rec, n_calls, x_last, t_last, f.t_step)
        _finish_after_failure(prog, t_last, f.component)
        raise err from f.cause
    except KeyboardInterrupt as exc:
        if isinstance(exc, _StepsInterrupted):       # inside the integrator's steps
            x, t = exc.x_last, exc.t_last
        msg = f"interrupted at t = {t:.6g} s after {n_rec} samples"
        res = out.result("interrupted", msg, n_rec, n_calls, t, x)
        prog.finish(t, completed=False)
        if on_interrupt == "return":
            print(f"{prog.label}: {msg}", file=sys.stderr, flush=True)
            return res
        raise SimulationInterrupted(msg, res) from None
    except Exception as exc:        # not named by a part: the simulator's own code
        err = out.failed("simulator", exc, t, i, n_rec, n_calls, x, t)
        _finish_after_failure(prog, t, "simulator")
        raise err from exc
    t_final = n_steps / rate
    try:
        prog.finish(t_final, completed=True)
    except Exception as exc:        # the progress callable's last call raised
        raise out.failed("progress", exc, t_final, clock.n_ticks, n_rec, n_calls, x,
                         t_final) from exc
    res = out.result("completed", "", n_rec, n_calls, t_final, x)
    try:
        res.check_signals()
    except ShapeError as exc:       # a declaration and the recorded keys differ
        raise out.failed("signal declarations", exc, t_final, clock.n_ticks, n_rec, n_calls,
                         x, t_final) from exc
    return res
