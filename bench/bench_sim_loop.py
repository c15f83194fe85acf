"""The simulation loop's own cost on the chapter-3 hydraulic leg; prints JSON.

The plant (``--plant``) is by default the chapter-3 table case (``ch3.build_plant(robot,
ch3.CASES["tables"])``, every disturbance and fault on, float path, flat truth) started at rest
at the reference's initial posture; "arm" is the torque-driven HyQ leg (array path); "trivial"
and "trivial-array" an 8-state plant whose calls cost next to nothing (x_dot = 0, the leg's
range tests in post_step / check_state), so that its run time is the loop's own. The controller
is trivial (a constant small valve voltage, empty logs), so that what is timed is the plant and
the loop. Two rate pairs: (dt_plant, dt_ctrl) = (1e-4, 1e-4) (the
chapter-3 scenario: one plant step per tick) and (1e-4, 1e-3) (ten plant steps per tick).

For each pair and each loop (``--old PATH``: a second copy of ``hydrobs/sim/loop.py``, e.g.
``git show HEAD:src/hydrobs/sim/loop.py > /tmp/old_loop.py``, imported by path so both run in
this one process), the whole run's CPU time is measured (best of ``--repeat``, the loops
interleaved), and the plant's and the controller's own calls (``deriv_floats`` x4 and
``post_step`` + ``check_state`` per step; ``measure``, ``controller.step``, ``saturate``,
``truth_flat`` per tick) are timed separately on the same states. The loop's own cost is the
difference; from the two rate pairs it is split into a per-tick and a per-plant-step part
(``own = n_ticks * per_tick + n_steps * per_step``, two equations, two unknowns).

Also: Dormand-Prince 5(4) statistics on the same plant (``--dp-t-end`` s at ``--rtol``):
steps per tick, rejected fraction, derivative calls, CPU per simulated second against RK4.

Run: ``python bench/bench_sim_loop.py [--old /tmp/old_loop.py] [--t-end 0.5] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import time

import numpy as np

import hydrobs
from hydrobs.scenarios import ch3
from hydrobs.sim import Controller, Plant, simulate


class ConstantValves(Controller):
    """u = a constant small valve voltage [V], no logs."""

    def __init__(self, dt: float, u: float = 0.01) -> None:
        self.dt = dt
        self.u = np.array([u, -u])

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return self.u, {}


class Trivial8(Plant):
    """8 states, 2 inputs, x_dot = a constant: the loop's own cost with the plant's removed.
    ``deriv_floats`` (float path) and flat truth like the leg; ``post_step`` / ``check_state``
    doing what the leg's do when nothing is wrong (a range test, no change)."""

    state_labels = tuple(f"x{i}" for i in range(8))
    input_labels = ("u1", "u2")
    truth_layout = (("d", 2),)
    _D = (0.0,) * 8
    _DA = np.zeros(8)

    def deriv(self, t, x, u):
        return self._DA

    def deriv_floats(self, t, x, u):
        return self._D

    def measure(self, t, x):
        a = x.copy()
        return {"q": a[0:2], "P": a[4:8]}

    def truth_flat(self, t, x, u):
        return (0.0, 0.0)

    def truth(self, t, x, u):
        return {"d": np.zeros(2)}

    def post_step(self, x):
        _, _, _, _, a, b, c, d = x
        if -1.0 <= a <= 1.0 and -1.0 <= b <= 1.0 and -1.0 <= c <= 1.0 and -1.0 <= d <= 1.0:
            return 0
        return 0

    def check_state(self, t, x):
        _, _, _, _, a, b, c, d = x
        if -1.0 <= a <= 1.0 and -1.0 <= b <= 1.0 and -1.0 <= c <= 1.0 and -1.0 <= d <= 1.0:
            return None
        return None


class Trivial8Array(Trivial8):
    """:class:`Trivial8` on the array path."""

    deriv_floats = None


def make_plant(kind: str):
    """(plant, x0) for ``kind``: "leg" (chapter 3), "arm" (TorqueDrivenArm on the HyQ leg,
    array path), "trivial" / "trivial-array" (:class:`Trivial8`)."""
    if kind.startswith("trivial"):
        plant = Trivial8() if kind == "trivial" else Trivial8Array()
        return plant, np.zeros(8)
    robot = hydrobs.load_robot("hyq_leg")
    if kind == "arm":
        from hydrobs.plants import JointFriction, TorqueDrivenArm
        return (TorqueDrivenArm(robot, JointFriction(coulomb=1.0, viscous=10.0)),
                np.array([-0.2, 1.4, 0.0, 0.0]))
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    return plant, plant.static_state(ch3.SinusoidalReference()(0.0)[0])


def _load_old(path: str):
    spec = importlib.util.spec_from_file_location("hydrobs.sim._bench_old_loop", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.simulate


def _cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def _per_call(fn, args_list, repeat: int) -> float:
    """Best-of-``repeat`` CPU seconds per call of ``fn(*args)`` over ``args_list``."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        for a in args_list:
            fn(*a)
        best = min(best, (time.process_time() - t0) / len(args_list))
    return best


def component_costs(plant, res, dt_ctrl: float, repeat: int) -> dict:
    """CPU seconds of the plant's and controller's own calls, per plant step and per tick."""
    xs = [tuple(x.tolist()) for x in res.x]
    xa = [np.array(x) for x in res.x]
    us = [tuple(u.tolist()) for u in res.u]
    ua = [np.array(u) for u in res.u]
    t = res.t.tolist()
    h = 1e-4
    stages = (0.0, 0.5, 0.5, 1.0)                   # the RK4 stage-time pattern
    if getattr(plant, "deriv_floats", None) is not None:
        d = _per_call(plant.deriv_floats, [(ti + c * h, x, u) for ti, x, u in zip(t, xs, us)
                                           for c in stages], repeat)
        tr = _per_call(plant.truth_flat, [(ti, x, u) for ti, x, u in zip(t, xs, us)], repeat) \
            if hasattr(plant, "truth_flat") else 0.0
    else:
        d = _per_call(plant.deriv, [(ti + c * h, x, u) for ti, x, u in zip(t, xa, ua)
                                    for c in stages], repeat)
        tr = _per_call(plant.truth, [(ti, x, u) for ti, x, u in zip(t, xa, ua)], repeat)
    post = _per_call(plant.post_step, [(list(x),) for x in xs], repeat)
    check = _per_call(plant.check_state, [(ti, list(x)) for ti, x in zip(t, xs)], repeat)
    meas = _per_call(plant.measure, list(zip(t, xa)), repeat)
    sat = _per_call(plant.saturate, [(u,) for u in ua], repeat)
    ctrl = ConstantValves(dt_ctrl)
    y = plant.measure(0.0, xa[0])
    cs = _per_call(ctrl.step, [(ti, y) for ti in t], repeat)
    return {"step": 4 * d + post + check, "tick": meas + sat + tr + cs,
            "deriv_floats": d, "post_step": post, "check_state": check, "measure": meas,
            "saturate": sat, "truth_flat": tr, "controller_step": cs}


def loop_costs(loops: dict, kind: str, t_end: float, repeat: int) -> dict:
    plant, x0 = make_plant(kind)
    out = {"plant": kind}
    runs = {}
    for dt_ctrl in (1e-4, 1e-3):
        best = {k: math.inf for k in loops}
        ref = {}
        for _ in range(repeat):
            for name, sim in loops.items():
                holder = {}

                def run():
                    holder["r"] = sim(plant, ConstantValves(dt_ctrl), t_end=t_end, x0=x0,
                                      dt_plant=1e-4, dt_ctrl=dt_ctrl)
                best[name] = min(best[name], _cpu(run))
                ref[name] = holder["r"]
        res = next(iter(ref.values()))
        comp = component_costs(plant, res, dt_ctrl, repeat)
        n_ticks = len(res)
        n_steps = int(res.counters["plant_steps"])
        same = all(np.array_equal(r.x, res.x) and np.array_equal(r.x_final, res.x_final)
                   for r in ref.values())
        key = f"dt_ctrl={dt_ctrl:g}"
        out[key] = {"n_ticks": n_ticks, "n_steps": n_steps, "identical_results": bool(same),
                    "components_us": {k: 1e6 * v for k, v in comp.items()}}
        for name in loops:
            own = best[name] - n_ticks * comp["tick"] - n_steps * comp["step"]
            out[key][name] = {"cpu_s": best[name], "per_tick_total_us": 1e6 * best[name] / n_ticks,
                              "loop_own_us_per_tick": 1e6 * own / n_ticks}
            runs.setdefault(name, []).append((n_ticks, n_steps, own))
    split = {}
    for name, rows in runs.items():
        (a1, b1, c1), (a2, b2, c2) = rows
        A = np.array([[a1, b1], [a2, b2]], dtype=float)
        per_tick, per_step = np.linalg.solve(A, [c1, c2])
        split[name] = {"loop_own_per_tick_us": 1e6 * per_tick,
                       "loop_own_per_step_us": 1e6 * per_step}
    out["split"] = split
    return out


def dp_statistics(kind: str, t_end: float, rtol: float, repeat: int) -> dict:
    """RK4 at 1e-4 s against Dormand-Prince 5(4) at ``rtol`` (``atol_i = rtol max(|x0_i|, 1)``
    in each entry's unit) on the same plant and controller, both rate pairs."""
    from hydrobs.sim.integrators import RK4, DormandPrince54
    plant, x0 = make_plant(kind)
    atol = [rtol * max(abs(v), 1.0) for v in x0]
    out = {"plant": kind, "atol": atol}
    for dt_ctrl in (1e-4, 1e-3):
        row = {}
        for name, integ in (("RK4(1e-4)", RK4(1e-4)),
                            (f"DP54(rtol={rtol:g})", DormandPrince54(rtol=rtol, atol=atol))):
            simulate(plant, ConstantValves(dt_ctrl), t_end=2e-3, x0=x0, dt_plant=1e-4,
                     dt_ctrl=dt_ctrl, integrator=integ)                  # compile, warm up
            best, res = math.inf, None
            for _ in range(repeat):
                t0 = time.process_time()
                res = simulate(plant, ConstantValves(dt_ctrl), t_end=t_end, x0=x0,
                               dt_plant=1e-4, dt_ctrl=dt_ctrl, integrator=integ)
                best = min(best, time.process_time() - t0)
            c = res.counters
            tried = c["integrator_steps"] + c["integrator_rejected_steps"]
            row[name] = {"cpu_s_per_sim_s": best / t_end, "steps": c["integrator_steps"],
                         "rejected": c["integrator_rejected_steps"],
                         "deriv_calls": c["integrator_deriv_calls"],
                         "stiff_steps": c.get("integrator_stiff_steps", 0),
                         "steps_per_tick": c["integrator_steps"] / len(res),
                         "rejected_fraction": c["integrator_rejected_steps"] / max(1, tried),
                         "h_min_s": c.get("integrator_h_min_s"),
                         "h_max_s": c.get("integrator_h_max_s"),
                         "x_final": res.x_final.tolist()}
        a, b = row.values()
        xa, xb = np.array(a["x_final"]), np.array(b["x_final"])
        row["final_state_difference"] = {"q_rad": float(np.abs(xa[:2] - xb[:2]).max()),
                                         "v_rad_s": float(np.abs(xa[2:4] - xb[2:4]).max()),
                                         "rest": float(np.abs(xa[4:] - xb[4:]).max())}
        row["cpu_ratio_dp_over_rk4"] = b["cpu_s_per_sim_s"] / a["cpu_s_per_sim_s"]
        out[f"dt_ctrl={dt_ctrl:g}"] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default=None, help="path of a second loop.py to compare with")
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--dp-t-end", type=float, default=1.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--skip-dp", action="store_true")
    ap.add_argument("--plant", default="leg", choices=("leg", "arm", "trivial", "trivial-array"))
    args = ap.parse_args()
    loops = {"new": simulate}
    if args.old:
        loops = {"old": _load_old(args.old), "new": simulate}
    out = {"loop": loop_costs(loops, args.plant, args.t_end, args.repeat)}
    if not args.skip_dp:
        out["dormand_prince"] = dp_statistics(args.plant, args.dp_t_end, args.rtol,
                                              max(1, args.repeat // 2))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
