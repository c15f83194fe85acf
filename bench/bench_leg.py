"""Speed benchmark of the simulation engine on the hydraulic HyQ leg; prints JSON.

Figures (thesis rates: plant RK4 at 1e-4 s, controller at 1e-3 s, 10 s simulated):

* ``rtf``: real-time factor of the whole run (simulated s per wall s) of
  ``HydraulicLeg`` (chapter-3 joint and cylinder friction, foot load
  F_d = [10, -20](1 - e^-t) N, end stops and pressure clamps on, leakage off; truth recorded)
  under a fixed-gain PD controller (joint-angle error to valve voltage, velocity by backward
  difference) tracking sinusoids; target >= 5.
* ``floor_rtf``: the same number of bare ``pin.aba`` calls (4 per plant step) timed in the same
  process, the floor of this design; ``floor_ratio`` = run wall time / floor wall time,
  target <= 5.
* ``cost_per_tick_us``: wall time per controller tick (10 plant steps + the controller side).
* a breakdown: one ``deriv`` call (the plant's hot path: the numba kernel of the hydraulics
  plus one ``pin.aba``, ``hot_path`` = "numba"; the generated pure-Python law it falls back
  to; the readable reference law both are tested against), the loop's own RK4 overhead per
  plant step (same loop on a trivial 8-state plant, array path and float path), the plant
  hooks per step (post_step, check_state), and the controller side per tick (measure, step,
  saturate, truth as the loop records it: ``truth_flat`` when the plant has it).

Wall times on a shared machine vary; each figure is the best of ``--repeat`` runs (default 3),
and the CPU-time versions (``rtf_cpu``, ``floor_ratio_cpu``) are less sensitive to other load.
Run: ``python bench/bench_leg.py [--t-end 10] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time

import numpy as np
import pinocchio as pin

import hydrobs
from hydrobs.actuators import hyq_cylinder_friction, hyq_joint_friction
from hydrobs.plants import HydraulicLeg
from hydrobs.sim import Controller, Plant, simulate


class PDValve(Controller):
    """u = K_p (q_d - q) - K_d v_hat [V], v_hat the backward difference of q; q_d sinusoids
    around a mid-range posture."""

    def __init__(self, dt: float = 1e-3, K_p: float = 40.0, K_d: float = 1.0) -> None:
        self.dt, self.K_p, self.K_d = dt, K_p, K_d

    def q_d(self, t: float) -> np.ndarray:
        return np.array([-0.2 + 0.3 * math.sin(2 * math.pi * 0.5 * t),
                         1.4 + 0.3 * math.sin(2 * math.pi * 0.5 * t + 1.0)])

    def reset(self, t0, y0):
        self.q_prev = np.array(y0["q"], dtype=float)

    def step(self, t, y):
        q = y["q"]
        v_hat = (q - self.q_prev) / self.dt
        self.q_prev = q
        e = self.q_d(t) - q
        return self.K_p * e - self.K_d * v_hat, {"e": e}

    def params(self):
        return {"K_p": self.K_p, "K_d": self.K_d}


def foot_load(t: float) -> tuple[float, float]:
    """F_d(t) = [10, -20](1 - e^-t) N (chapter 3), on floats: the plant evaluates time signals
    twice per plant step, and a numpy version (``np.array([10, -20]) * (1 - exp(-t))``) costs
    about 10 % of the whole run."""
    s = 1.0 - math.exp(-t)
    return 10.0 * s, -20.0 * s


class Trivial(Plant):
    """8 states, x_dot = constant zero array: isolates the loop's own cost."""

    state_labels = tuple(f"x{i}" for i in range(8))
    input_labels = ("u1", "u2")

    def __init__(self):
        self._z = np.zeros(8)

    def deriv(self, t, x, u):
        return self._z

    def measure(self, t, x):
        return {"q": x[:2].copy()}


class TrivialFloats(Trivial):
    """The same on the float path (``deriv_floats``)."""

    _zt = (0.0,) * 8

    def deriv_floats(self, t, x, u):
        return self._zt


_CPU: dict = {}


def _best(fn, repeat, key=None):
    """Best wall time of ``repeat`` calls (and, under ``key``, the best CPU time)."""
    best = best_cpu = math.inf
    out = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    if key:
        _CPU[key] = best_cpu
    return best, out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    t_end, dt_p, dt_c = args.t_end, 1e-4, 1e-3
    n_steps = round(t_end / dt_p)
    n_ticks = round(t_end / dt_c)

    robot = hydrobs.load_robot("hyq_leg")

    def make_plant():
        return HydraulicLeg(robot, cylinder_friction=hyq_cylinder_friction(3),
                            joint_friction=hyq_joint_friction(),
                            foot_force=foot_load)

    plant = make_plant()
    x0 = plant.static_state([-0.2, 1.4])

    def run():
        return simulate(make_plant(), PDValve(), t_end=t_end, x0=x0, dt_plant=dt_p,
                        dt_ctrl=dt_c)

    wall_run, res = _best(run, args.repeat, "run")

    # floor: the same number of bare pin.aba calls on the same model
    model, data = robot.model, robot.model.createData()
    q, v, tau = np.array([-0.2, 1.4]), np.zeros(2), np.array([1.0, -2.0])
    aba = pin.aba

    def floor():
        for _ in range(4 * n_steps):
            aba(model, data, q, v, tau)

    wall_floor, _ = _best(floor, args.repeat, "floor")

    # breakdown
    xs = res.x[len(res) // 2].copy()
    us = np.array(res.u[len(res) // 2])
    n_d = 100_000
    p2 = make_plant()

    fd = getattr(p2, "deriv_floats", None)
    fref = getattr(p2, "_deriv_floats_reference", None)
    xsl, usl = xs.tolist(), tuple(us.tolist())

    def derivs():
        # a new t at every call, as in the run (the plant caches time signals per t)
        if fd is not None:
            for i in range(n_d):
                fd(i * 5e-5, xsl, usl)
        else:
            for i in range(n_d):
                p2.deriv(i * 5e-5, xs, us)

    wall_deriv, _ = _best(derivs, args.repeat, "deriv")

    def derivs_ref():
        for i in range(n_d):
            fref(i * 5e-5, xsl, usl)

    if fref:                       # its CPU time is reported (_CPU["deriv_ref"])
        _best(derivs_ref, args.repeat, "deriv_ref")
    fpy = getattr(p2, "_deriv_floats_python", None)

    def derivs_py():
        for i in range(n_d):
            fpy(i * 5e-5, xsl, usl)

    if fpy is not None:
        _best(derivs_py, args.repeat, "deriv_py")
    hp, hc = p2.post_step, p2.check_state

    def hooks():
        for i in range(n_d):
            hp(xsl)
            hc(0.5, xsl)

    wall_hooks, _ = _best(hooks, args.repeat)
    wall_triv, _ = _best(lambda: simulate(Trivial(), PDValve(), t_end=t_end, x0=np.zeros(8),
                                          dt_plant=dt_p, dt_ctrl=dt_c), args.repeat)
    wall_triv_f, _ = _best(lambda: simulate(TrivialFloats(), PDValve(), t_end=t_end,
                                            x0=np.zeros(8), dt_plant=dt_p, dt_ctrl=dt_c),
                           args.repeat)
    c = PDValve()
    c.reset(0.0, p2.measure(0.0, xs))
    n_c = 5_000

    tflat = getattr(p2, "truth_flat", None)

    def ctrl_side():
        for i in range(n_c):
            y = p2.measure(0.5, xs)
            u_cmd, _ = c.step(0.5, y)
            u, _ = p2.saturate(u_cmd)
            if tflat is not None:
                tflat(0.5, xsl, tuple(u.tolist()))
            else:
                p2.truth(0.5, xs, u)

    wall_ctrl, _ = _best(ctrl_side, args.repeat)

    out = {
        "benchmark": "hydraulic HyQ leg, PD valve controller, RK4",
        "t_end_s": t_end, "dt_plant_s": dt_p, "dt_ctrl_s": dt_c,
        "plant_steps": res.counters["plant_steps"], "controller_ticks": len(res),
        "status": res.status,
        "float_path": hasattr(plant, "deriv_floats"),
        "hot_path": getattr(plant, "hot_path", None),
        "wall_s": round(wall_run, 4),
        "rtf": round(t_end / wall_run, 3),
        "floor_wall_s": round(wall_floor, 4),
        "floor_rtf": round(t_end / wall_floor, 3),
        "floor_ratio": round(wall_run / wall_floor, 3),
        "cpu_s": round(_CPU["run"], 4),
        "floor_cpu_s": round(_CPU["floor"], 4),
        "rtf_cpu": round(t_end / _CPU["run"], 3),
        "floor_ratio_cpu": round(_CPU["run"] / _CPU["floor"], 3),
        "cost_per_tick_us": round(1e6 * wall_run / n_ticks, 2),
        "cost_per_tick_us_cpu": round(1e6 * _CPU["run"] / n_ticks, 2),
        "cost_per_plant_step_us": round(1e6 * wall_run / n_steps, 3),
        "cost_per_plant_step_us_cpu": round(1e6 * _CPU["run"] / n_steps, 3),
        "breakdown_us": {
            "pin_aba_call": round(1e6 * wall_floor / (4 * n_steps), 3),
            "pin_aba_call_cpu": round(1e6 * _CPU["floor"] / (4 * n_steps), 3),
            "plant_deriv_call": round(1e6 * wall_deriv / n_d, 3),
            "plant_deriv_call_cpu": round(1e6 * _CPU["deriv"] / n_d, 3),
            "plant_deriv_call_generated_python_cpu": (round(1e6 * _CPU["deriv_py"] / n_d, 3)
                                                      if fpy else None),
            "plant_deriv_call_reference_law_cpu": (round(1e6 * _CPU["deriv_ref"] / n_d, 3)
                                                   if fref else None),
            "plant_hooks_per_plant_step": round(1e6 * wall_hooks / n_d, 3),
            "loop_overhead_per_plant_step_array_path": round(1e6 * wall_triv / n_steps, 3),
            "loop_overhead_per_plant_step_float_path": round(1e6 * wall_triv_f / n_steps, 3),
            "controller_side_per_tick": round(1e6 * wall_ctrl / n_c, 2),
        },
        "targets": {"rtf_min": 5.0, "floor_ratio_max": 5.0},
        "meets_targets": bool(t_end / wall_run >= 5.0 and wall_run / wall_floor <= 5.0),
        "meets_targets_cpu": bool(t_end / _CPU["run"] >= 5.0
                                  and _CPU["run"] / _CPU["floor"] <= 5.0),
        "repeat": args.repeat,
        "versions": {"hydrobs": hydrobs.__version__, "numpy": np.__version__,
                     "pinocchio": pin.__version__, "python": platform.python_version()},
        "machine": platform.machine(),
    }
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
