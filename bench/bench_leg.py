"""Speed of hydrobs on the chapter-3 hydraulic leg, against the bare Pinocchio floor and against
what a SciPy user writes instead; prints JSON. Every ratio is measured in this one process.

(a) ``closed_loop``: the chapter-3 FTC closed loop at its scenario rates (plant RK4 at 1e-4 s,
    controller at 1e-4 s, table-case plant with every disturbance, detection thresholds from a
    short healthy calibration): real-time factor (simulated s per CPU s), cost per tick.
(b) ``replay``: the chapter-3 plant driven by the valve commands recorded from a 1 kHz BC2 run
    (so only the plant integration is timed: a tracking, non-saturating loop), RK4 at 1e-4 s:
    real-time factor and the ratio to the floor, the same number of bare ``pin.aba`` calls
    (4 per plant step) timed here from Python, and to the algorithm's own floor, the same
    calls from a compiled loop through the Pinocchio bridge (``bridge_floor_ratio``).
(c) ``peer``: on the replay of (b) ("smooth") and on a stress case ("non_smooth": a stiff PD
    valve loop that saturates the valves and drives the chamber pressures onto their clamps),
    the CPU time per simulated second of each integrator at its cheapest setting whose error
    against a converged reference stays within the case's tolerance (smooth: 1e-8 rad and
    0.01 bar; non-smooth: 1e-5 rad and 0.1 bar), over the settings listed in ``SETTINGS``:
    hydrobs's RK4, ProjectedRK4 and Dormand-Prince 5(4), and SciPy's ``solve_ivp`` (LSODA and
    BDF) restarted over each hold interval on the same ``plant.deriv``, the plant's clamp
    applied at the end of each interval; on the non-smooth case SciPy integrates the projected
    right-hand side (:func:`projected`: ProjectedRK4's hold rule, what a SciPy user writes for
    a clamped state). The reference is ProjectedRK4 at 2e-6 s: the clamped plant's solution as
    the step goes to 0 (RK4 with the clamp after each step converges to it only at first
    order: at 2e-6 s it is 0.36 bar from its own half step), and RK4's bits while no clamp
    bound is met (the smooth case). ``reference_vs_half_step``: the reference against the same
    at 1e-6 s, how far it is from convergence itself (``tolerance_below_it``: the case's
    tolerance is tighter than that, so no method that converges can meet it).

CPU times (``time.process_time``), best of ``--repeat`` (a run of (c) over 30 s is timed once).
Run:
``python bench/bench_leg.py [--t-end 1.0] [--repeat 3] [--quick]``.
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
from hydrobs._jit import kernel
from hydrobs.contracts import CompiledStep
from hydrobs.sim import Controller, simulate

BAR = 1e5


def _replay_row(t, y, out, U, I):
    """Row ``I[0]`` of ``U`` (the last one after the end) into ``out[0]``; ``I[0] += 1``."""
    i = I[0]
    if i > U.shape[0] - 1:
        i = U.shape[0] - 1
    for j in range(U.shape[1]):
        out[0, j] = U[i, j]
    I[0] += 1


_replay_kernel = kernel(_replay_row, cache=False)


class Replay(Controller):
    """Plays back a recorded input sequence, one row per tick; compiled in the compiled tick
    loop (``compiled_step``: the same row), so that only the plant is timed."""

    def __init__(self, u, dt: float) -> None:
        self.u = np.ascontiguousarray(u, dtype=float)
        self.dt = dt
        self.i = np.zeros(1, dtype=np.int64)

    def reset(self, t0, y0):
        self.i[0] = 0

    def step(self, t, y):
        out = np.empty((1, self.u.shape[1]))
        _replay_row(t, None, out, self.u, self.i)
        return out[0], {}

    def compiled_step(self, layout):
        return CompiledStep(_replay_kernel, (self.u, self.i), (1, self.u.shape[1]), 0, ())


class StiffPD(Controller):
    """Stress case: u = K_p (q_d - q) with a high gain, so the valves saturate and the chamber
    pressures hit their clamps (not a controller anyone should use)."""

    def __init__(self, dt: float = 1e-3, K_p: float = 400.0) -> None:
        self.dt, self.K_p = dt, K_p

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        q_d = np.array([-0.2 + 0.3 * math.sin(math.pi * t), 1.4 + 0.3 * math.sin(math.pi * t + 1)])
        return self.K_p * (q_d - y["q"]), {}


def _cpu(fn, repeat: int):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def _error(x, ref):
    """(max joint-angle error [rad], max pressure error [bar]) between two state histories."""
    x, ref = np.asarray(x), np.asarray(ref)
    return float(np.max(np.abs(x[:, :2] - ref[:, :2]))), float(np.max(np.abs(x[:, 4:] - ref[:, 4:])) / BAR)


def projected(plant, u):
    """The projected right-hand side of ``plant`` under the held input ``u``, as a SciPy user
    writes it: an entry on a bound of ``plant.projection_bounds()`` whose derivative points
    outwards gets rate 0 (ProjectedRK4's rule)."""
    lo, hi = plant.projection_bounds()

    def f(t, x):
        d = plant.deriv(t, x, u)
        d[((x >= hi) & (d > 0.0)) | ((x <= lo) & (d < 0.0))] = 0.0
        return d
    return f


def scipy_run(plant, ctrl, x0, t_end: float, dt_ctrl: float, method: str, rtol: float,
              project: bool = False):
    """solve_ivp restarted over each hold interval, the controller sampled at the ticks; the
    plant's clamp (``post_step``) at each interval's end; ``project``: on the projected
    right-hand side (:func:`projected`)."""
    from scipy.integrate import solve_ivp
    n = int(round(t_end / dt_ctrl))
    x = np.array(x0, dtype=float)
    X = np.empty((n + 1, x.size))
    X[0] = x
    ctrl.reset(0.0, plant.measure(0.0, x))
    nfev = 0
    for i in range(n):
        t = i * dt_ctrl
        u, _ = ctrl.step(t, plant.measure(t, x))
        u, _ = plant.saturate(np.asarray(u, dtype=float))
        rhs = projected(plant, u) if project else (lambda tt, xx: plant.deriv(tt, xx, u))
        sol = solve_ivp(rhs, (t, t + dt_ctrl), x, method=method,
                        rtol=rtol, atol=rtol * np.maximum(np.abs(x), 1e-3))
        nfev += sol.nfev
        x = sol.y[:, -1].copy()
        plant.post_step(x)
        X[i + 1] = x
    return X, {"nfev": nfev}


def hydrobs_run(plant, ctrl, x0, t_end: float, dt_ctrl: float, integrator, dt_plant: float):
    res = simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=dt_plant, dt_ctrl=dt_ctrl,
                   integrator=integrator)
    X = np.vstack([res.x, res.x_final[None, :]])
    return X, {k: v for k, v in res.counters.items() if k.startswith("integrator")}


SETTINGS = {
    "RK4": [1e-4, 5e-5, 2.5e-5, 1e-5, 5e-6],                    # dt [s]
    "ProjectedRK4": [1e-4, 5e-5, 2.5e-5, 1e-5, 5e-6],           # dt [s]
    "DormandPrince54": [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10],   # rtol
    "LSODA": [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10],             # rtol
    "BDF": [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10],
}
TOLERANCES = {"smooth": (1e-8, 0.01), "non_smooth": (1e-5, 0.1)}   # (rad, bar)


def _setup(robot):
    from hydrobs.scenarios import ch3
    plant = ch3.build_plant(robot, ch3.CASES["tables"])
    x0 = plant.static_state(ch3.SinusoidalReference()(0.0)[0])
    return ch3, plant, x0


def closed_loop(robot, t_end: float, repeat: int) -> dict:
    """(a): the FTC closed loop at the chapter-3 rates."""
    ch3, plant, x0 = _setup(robot)
    rho, _ = ch3.calibrate_thresholds(robot, t_end=min(2.0, t_end) + 1.0)
    ctrl = ch3.build_controller(robot, "FTC", rho=rho)
    run = lambda: simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=ch3.DT_PLANT,  # noqa: E731
                           dt_ctrl=ctrl.dt)
    cpu, res = _cpu(run, repeat)
    n = res.counters["controller_calls"]
    return {"t_end_s": t_end, "dt_plant_s": ch3.DT_PLANT, "dt_ctrl_s": ctrl.dt,
            "cpu_s": cpu, "rtf": t_end / cpu, "cpu_per_tick_us": cpu / n * 1e6,
            "tick_loop": res.counters["tick_loop"],
            "saturated_ticks": res.counters["saturated_ticks"],
            "clamped_entries": res.counters["clamped_entries"]}


def recorded_commands(robot, t_end: float):
    """Valve commands of a 1 kHz BC2 run on the table case (a tracking loop)."""
    ch3, plant, x0 = _setup(robot)
    ctrl = ch3.build_controller(robot, "BC2", dt=1e-3)
    res = simulate(plant, ctrl, t_end=t_end, x0=x0, dt_plant=1e-4, dt_ctrl=1e-3)
    return res.u.copy(), res.counters


def replay(robot, u, t_end: float, repeat: int) -> dict:
    """(b): the plant under the recorded commands, RK4 at 1e-4, against the pin.aba floor."""
    ch3, plant, x0 = _setup(robot)
    run = lambda: simulate(plant, Replay(u, 1e-3), t_end=t_end, x0=x0,  # noqa: E731
                           dt_plant=1e-4, dt_ctrl=1e-3)
    cpu, res = _cpu(run, repeat)
    model = robot.model
    data = model.createData()
    q, v, tau = x0[:2].copy(), np.zeros(2), np.zeros(2)
    n_aba = 4 * res.counters["plant_steps"]

    def floor():
        for _ in range(n_aba):
            pin.aba(model, data, q, v, tau)
    floor_cpu, _ = _cpu(floor, repeat)
    out = {"t_end_s": t_end, "cpu_s": cpu, "rtf": t_end / cpu, "floor_cpu_s": floor_cpu,
           "floor_rtf": t_end / floor_cpu, "floor_ratio": cpu / floor_cpu,
           "cpu_per_plant_step_us": cpu / res.counters["plant_steps"] * 1e6,
           "pin_aba_us": floor_cpu / n_aba * 1e6,
           "rigid_body_path": plant.rigid_body_path, "tick_loop": res.counters["tick_loop"],
           "saturated_ticks": res.counters["saturated_ticks"],
           "clamped_entries": res.counters["clamped_entries"]}
    # the algorithm's own floor: the same number of aba calls from a compiled loop through the
    # Pinocchio bridge (no Python per call)
    from hydrobs import _native
    rb = _native.rigid_body(model)
    if rb is not None:
        from hydrobs._jit import kernel

        @kernel(cache=False)
        def loop(h, n, q, v, tau, out):
            for _ in range(n):
                _native.rb_aba(h, q, v, tau, out)
        ddq = np.zeros(2)
        loop(rb.handle, 10, q, v, tau, ddq)
        bridge_cpu, _ = _cpu(lambda: loop(rb.handle, n_aba, q, v, tau, ddq), repeat)
        out.update({"bridge_floor_cpu_s": bridge_cpu, "bridge_aba_us": bridge_cpu / n_aba * 1e6,
                    "bridge_floor_ratio": cpu / bridge_cpu})
    return out


def peer(robot, case: str, make_ctrl, t_end: float, repeat: int, quick: bool) -> dict:
    """(c): each integrator at its cheapest setting within the case's tolerance."""
    from hydrobs.sim import RK4, DormandPrince54, ProjectedRK4
    ch3, plant, x0 = _setup(robot)
    dt_c = 1e-3
    ref, info = hydrobs_run(plant, make_ctrl(), x0, t_end, dt_c, ProjectedRK4(), 2e-6)
    tol_q, tol_p = TOLERANCES[case]
    out = {"tolerance": {"rad": tol_q, "bar": tol_p},
           "reference": "ProjectedRK4 at 2e-6 s (RK4's bits while no clamp bound is met)",
           "reference_located_crossings": info["integrator_located_crossings"],
           "t_end_s": t_end, "methods": {}}
    # how far the reference itself is from convergence: the same at half its step
    half, _ = hydrobs_run(plant, make_ctrl(), x0, t_end, dt_c, ProjectedRK4(), 1e-6)
    eq, ep = _error(half, ref)
    out["reference_vs_half_step"] = {"err_rad": eq, "err_bar": ep,
                                     "tolerance_below_it": bool(eq > tol_q or ep > tol_p)}
    project = case == "non_smooth"
    for method, settings in SETTINGS.items():
        tried = []
        for s in settings:
            if method in ("RK4", "ProjectedRK4"):
                integ = RK4() if method == "RK4" else ProjectedRK4()
                fn = lambda: hydrobs_run(plant, make_ctrl(), x0, t_end, dt_c, integ, s)  # noqa
            elif method == "DormandPrince54":
                fn = lambda: hydrobs_run(plant, make_ctrl(), x0, t_end, dt_c,  # noqa: E731
                                         DormandPrince54(rtol=s, atol=s * 1e-3), 1e-6)
            else:
                fn = lambda: scipy_run(plant, make_ctrl(), x0, t_end, dt_c,  # noqa: E731
                                       method, s, project)
            t0 = time.process_time()
            try:
                X, info = fn()
            except Exception as e:          # a setting that fails is reported, not fatal
                tried.append({"setting": s, "error": f"{type(e).__name__}: {e}"[:200]})
                continue
            cpu1 = time.process_time() - t0
            eq, ep = _error(X, ref)
            row = {"setting": s, "err_rad": eq, "err_bar": ep, "cpu_s": cpu1, **info}
            tried.append(row)
            if eq <= tol_q and ep <= tol_p:
                if repeat > 1 and cpu1 < 30.0:      # a slow run is timed once
                    row["cpu_s"] = min(cpu1, _cpu(fn, repeat - 1)[0])
                row["cpu_per_sim_s"] = row["cpu_s"] / t_end
                break
            if quick or cpu1 > 60.0:        # too slow to refine further
                break
        ok = [r for r in tried if "cpu_per_sim_s" in r]
        out["methods"][method] = {"cheapest": ok[0] if ok else None, "tried": tried}
    best = {m: v["cheapest"]["cpu_per_sim_s"] for m, v in out["methods"].items()
            if v["cheapest"] is not None}
    ours = [best[m] for m in ("RK4", "ProjectedRK4", "DormandPrince54") if m in best]
    theirs = [best[m] for m in ("LSODA", "BDF") if m in best]
    out["speedup_vs_fastest_scipy"] = (min(theirs) / min(ours)) if ours and theirs else None
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="best of N (CPU time)")
    ap.add_argument("--quick", action="store_true", help="short runs, fewer settings")
    args = ap.parse_args(argv)
    t_end = 0.2 if args.quick else args.t_end
    repeat = 2 if args.quick else args.repeat      # the first run of each may compile
    robot = hydrobs.load_robot("hyq_leg")
    u, counters = recorded_commands(robot, t_end)
    out = {"machine": {"python": platform.python_version(), "processor": platform.processor(),
                       "cpus": __import__("os").cpu_count()},
           "closed_loop": closed_loop(robot, t_end, repeat),
           "replay": {**replay(robot, u, t_end, repeat),
                      "recorded_from": {"saturated_ticks": counters["saturated_ticks"],
                                        "clamped_entries": counters["clamped_entries"]}},
           "peer": {"smooth": peer(robot, "smooth", lambda: Replay(u, 1e-3), t_end, repeat,
                                   args.quick),
                    "non_smooth": peer(robot, "non_smooth", StiffPD, t_end, repeat, args.quick)}}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
