"""CPU cost of one tick of the chapter-3 controller (``BacksteppingFTC``, FTC mode) in its
closed loop; prints JSON.

The loop is the chapter-3 one: the table-case plant (``ch3.build_plant(robot,
ch3.CASES["tables"])``, every disturbance on; the faults start at 40 s, after the horizon),
plant RK4 at 1e-4 s, controller at 1e-4 s (``ch3.DT_CTRL``), thresholds rho from a short
healthy calibration (``ch3.calibrate_thresholds``, ``--cal-t`` s) unless ``--rho`` is given.
Each ``controller.step`` is timed with ``time.process_time_ns`` (CPU time; the timer's own
cost, measured here, is reported and not subtracted).

Variants, run interleaved ``--repeat`` times in this one process: ``compiled`` (the default
controller: one compiled call per tick, Pinocchio through the bridge ``hydrobs._native`` when
this machine has it), ``bindings`` (``native=False``: two compiled kernels around Pinocchio's
Python bindings), ``python`` (``compiled=False``: the same kernels' ``py_func``, on a
``--python-t-end`` horizon) and, with ``--old DIR``, another
version of the controller: ``DIR`` is a package holding ``backstepping_ftc.py`` and the modules
it imports relatively, for example the committed one::

    mkdir -p /tmp/old/ftcold && touch /tmp/old/ftcold/__init__.py
    for f in control/backstepping_ftc estimation/levant estimation/eso estimation/discretization \\
             estimation/fault_detection estimation/leakage_identification; do
        git show HEAD:src/hydrobs/$f.py > /tmp/old/ftcold/$(basename $f).py; done
    # then make its "from ..x import" lines absolute ("from hydrobs.x import") except those of
    # the copied modules, which become "from .levant import" etc.

In the compiled tick loop (``hydrobs.sim.compiled_loop``, what ``simulate`` runs for this
controller and plant) the step is not a Python call; ``step_in_compiled_loop`` times it there:
the compiled step (``BacksteppingFTC.compiled_step``) of a fresh controller replays the
measurement rows of the ``compiled`` run from a compiled driver, in blocks of ``--block``
ticks (CPU time per block / block, median over the blocks).

Breakdown (on the compiled controller, replaying the measurements recorded in its run): the
two Pinocchio calls of a tick (``aba``, ``computeRNEADerivatives``, on the tick's own inputs and
``Data``) and the reference call, each timed alone; ``share`` = their median over the median
step.

Run: ``python bench/bench_ftc.py [--t-end 1.0] [--repeat 3] [--old DIR]``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import hydrobs
from hydrobs.actuators.presets import hyq_actuators
from hydrobs.scenarios import ch3
from hydrobs.sim import Controller, simulate

_ns = time.process_time_ns


class Timed(Controller):
    """Wraps a controller and records the CPU time of each ``step`` [ns]."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.dt = inner.dt
        self.ns: list[int] = []

    def reset(self, t0, y0):
        self.inner.reset(t0, y0)

    def step(self, t, y):
        t0 = _ns()
        out = self.inner.step(t, y)
        self.ns.append(_ns() - t0)
        return out

    def params(self):
        return self.inner.params()


def _stats(ns) -> dict:
    us = np.asarray(ns, dtype=float) / 1e3
    return {"median_us": float(np.median(us)), "mean_us": float(np.mean(us)),
            "p10_us": float(np.percentile(us, 10)), "p90_us": float(np.percentile(us, 90)),
            "n": int(us.size)}


def _timer_overhead_ns(n: int = 20000) -> float:
    d = []
    for _ in range(n):
        t0 = _ns()
        d.append(_ns() - t0)
    return float(np.median(d))


def _closed_loop(robot, make, t_end: float):
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    ctrl = Timed(make())
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    res = simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=ch3.DT_PLANT, dt_ctrl=ctrl.dt)
    return ctrl.ns, res


def _breakdown(robot, make, res) -> dict:
    """Replay the run's measurements through a fresh compiled controller; time the two
    Pinocchio calls on each tick's own inputs, and the reference."""
    c = make()
    y = {k: np.asarray(v) for k, v in res.y.items()}
    n = len(res.t)
    c.reset(float(res.t[0]), {k: v[0] for k, v in y.items()})
    tk = c._tick
    model = c.model
    pin_ns, aba_ns, rnea_ns, ref_ns = [], [], [], []
    for i in range(n):
        t = float(res.t[i])
        yi = {k: v[i] for k, v in y.items()}
        c.step(t, yi)
        q = np.asarray(yi["q"], dtype=float)
        t0 = _ns()
        pin.aba(model, tk.data_aba, q, tk.v_bar, tk.tau)
        t1 = _ns()
        pin.computeRNEADerivatives(model, tk.data_rnea, q, tk.v_bar, tk.beta)
        t2 = _ns()
        c.reference(t)
        t3 = _ns()
        aba_ns.append(t1 - t0)
        rnea_ns.append(t2 - t1)
        pin_ns.append(t2 - t0)
        ref_ns.append(t3 - t2)
    return {"pinocchio_pair": _stats(pin_ns), "aba": _stats(aba_ns),
            "computeRNEADerivatives": _stats(rnea_ns), "reference": _stats(ref_ns)}


def _drive(fn, args, T, Y, out, i0, i1):
    for i in range(i0, i1):
        fn(T[i], Y[i], out, *args)


def _in_compiled_loop(robot, make, res, block: int) -> dict:
    """The compiled step's CPU time per tick replaying ``res``'s measurements (module
    docstring)."""
    from hydrobs._jit import entry_point, kernel
    from hydrobs.sim.recorder import flat_layout
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    layout, _ = flat_layout(plant.measure_layout)
    n = len(res.t)
    Y = np.concatenate([np.asarray(res.y[k], dtype=float).reshape(n, -1)
                        for k, *_ in layout], axis=1)
    T = np.asarray(res.t, dtype=float)
    c = make()
    c.reset(float(T[0]), {k: res.y[k][0] for k, *_ in layout})
    step = c.compiled_step(layout)
    if isinstance(step, str):
        return {"skipped": step}
    out = np.zeros(step.out_shape)
    # the step's kernel is an argument of the driving loop (a dispatcher: compiled into it)
    args = tuple(step.args)
    drive = entry_point(kernel(_drive, cache=False), step.fn, args, T, Y, out, 0, 0)
    per = []
    for i0 in range(0, n - block + 1, block):
        t0 = _ns()
        drive(step.fn, args, T, Y, out, i0, i0 + block)
        per.append((_ns() - t0) / block)
    st = _stats(per)
    st["block_ticks"] = block
    return st


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--t-end", type=float, default=1.0, help="closed-loop horizon [s]")
    ap.add_argument("--python-t-end", type=float, default=0.05,
                    help="horizon of the uncompiled (py_func) variant [s]; 0 skips it")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cal-t", type=float, default=2.0, help="calibration horizon [s]")
    ap.add_argument("--rho", type=str, default=None, help="thresholds 'r1,r2' [N/s]")
    ap.add_argument("--old", type=str, default=None, help="package dir of another version")
    ap.add_argument("--block", type=int, default=1000,
                    help="ticks per timed block of the compiled-loop replay")
    a = ap.parse_args(argv)

    robot = hydrobs.load_robot("hyq_leg")
    if a.rho:
        rho = np.array([float(x) for x in a.rho.split(",")])
    else:
        rho = ch3.calibrate_thresholds(robot, t_end=a.cal_t)[0]
    from hydrobs.control.backstepping_ftc import BacksteppingFTC

    def factory(cls, **kw):
        return lambda: cls(robot, hyq_actuators(3), ch3.SinusoidalReference(), mode="FTC",
                           rho=rho, t_arm=ch3.T_ARM, dt=ch3.DT_CTRL, **kw)

    variants = {"compiled": (factory(BacksteppingFTC), a.t_end),
                "bindings": (factory(BacksteppingFTC, native=False), a.t_end)}
    if a.python_t_end > 0:
        variants["python"] = (factory(BacksteppingFTC, compiled=False), a.python_t_end)
    if a.old:
        p = Path(a.old).resolve()
        sys.path.insert(0, str(p.parent))
        old = importlib.import_module(f"{p.name}.backstepping_ftc")
        variants["old"] = (factory(old.BacksteppingFTC), a.t_end)
    samples = {k: [] for k in variants}
    runs = {}
    for _ in range(a.repeat):
        for name, (make, t_end) in variants.items():
            ns, res = _closed_loop(robot, make, t_end)
            samples[name].extend(ns)
            runs[name] = res
    out = {"case": "ch3 tables, FTC mode, dt_plant = dt_ctrl = 1e-4 s", "t_end_s": a.t_end,
           "repeat": a.repeat, "rho_N_per_s": np.asarray(rho).tolist(),
           "step": {k: _stats(v) for k, v in samples.items()},
           "timer_overhead_us": _timer_overhead_ns() / 1e3}
    st = out["step"]
    out["tick_path"] = {k: make().tick_path for k, (make, _) in variants.items()}
    for k in ("python", "old", "bindings"):
        if k in st:
            out[f"ratio_{k}_to_compiled_median"] = st[k]["median_us"] / st["compiled"]["median_us"]
    make = variants["compiled"][0]
    bd = _breakdown(robot, make, runs["compiled"])
    med = st["compiled"]["median_us"]
    bd["share_of_median_step"] = {k: bd[k]["median_us"] / med
                                  for k in ("pinocchio_pair", "reference")}
    out["breakdown"] = bd
    out["step_in_compiled_loop"] = _in_compiled_loop(robot, make, runs["compiled"], a.block)
    if "old" in runs:
        o, n_ = runs["old"], runs["compiled"]
        m = min(len(o.t), len(n_.t))

        def rel(A, B):
            s = np.max(np.abs(A), axis=0)
            s[s == 0] = 1.0
            return float(np.max(np.abs(A - B) / s))
        out["old_vs_compiled_max_rel_diff"] = {
            "z1": rel(o.logs["z1" if "z1" in o.logs else "z_1"][:m], n_.logs["z1"][:m]),
            "u": rel(o.u_cmd[:m], n_.u_cmd[:m]),
            "C_hat": rel(o.logs["C_hat"][:m], n_.logs["C_hat"][:m]),
            "s_equal": bool(np.array_equal(o.logs["s"][:m], n_.logs["s"][:m]))}
    out["platform"] = {"python": platform.python_version(), "machine": platform.machine(),
                       "load_average": list(os.getloadavg()),
                       "numba": hydrobs._jit.jit_enabled() if hasattr(hydrobs, "_jit")
                       else None}
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
