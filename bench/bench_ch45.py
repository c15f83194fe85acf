"""CPU cost per tick of the chapter-4 and chapter-5 controllers and per step of the chapter-5
excavator plant, against the bare Pinocchio floor of the same calls; prints JSON.

Each controller is run on its chapter's scenario setting (chapter 4: case 1m at 1 kHz, case 2
at 5 kHz with 4 observer sub-steps, Proposed-eta5 with 10; chapter 5: both cases, 1 kHz) for a
short horizon; its recorded measurements are then replayed into a fresh controller and the
replay is timed (``time.process_time``, best of ``--repeat``). In the same process:

* ``pinocchio_floor_us``: the Pinocchio calls one tick of the new implementation makes, bare,
  on prebuilt arguments (chapter 4: three times ``computeAllTerms`` + ``updateFramePlacement``
  + ``getFrameJacobian`` + ``getFrameClassicalAcceleration``, plus one ``aba`` per further
  observer sub-step; chapter-5 ESO controllers and DCC: one such set; PD-CCC:
  ``computeFrameJacobian`` + ``updateFramePlacement``);
* ``kernels_us``: the compiled kernels of one tick, called through their entry points on a
  snapshot of the state (restored between calls, the restore timed and subtracted);
* ``ratio_to_floor = tick_us / (pinocchio_floor_us + kernels_us)`` (target: <= 2).
* chapter 4 also: ``ratio_to_one_set_floor``, the same against the strictest floor, one
  rigid-body evaluation per tick (the sample's; as if the derivative alpha2' cost no Pinocchio
  call), and ``alpha2_derivative``: the central difference's two extra evaluations against
  the derivative algorithms an exact alpha2' needs at the least (``exact_algorithms_at_least``;
  which of the two is fewer decides the floor the target means), and
  ``ratio_to_fewest_floor``: the tick against one evaluation plus the cheaper way to alpha2'
  plus the kernels (best-round times).

The three are measured one after the other inside each of ``--repeat`` rounds (the machine is
shared: rounds interleave the measurements so that a busy moment hits all three); the times
are the best round's, ``ratio_to_floor`` the median over the rounds of the round's ratio.
A second estimate, free of preemption by other processes: ``tick_min_us`` (each tick's
minimum wall time over the rounds, averaged over the ticks), ``pinocchio_floor_min_us`` and
``kernels_min_us`` (minimum single-call wall times) and ``ratio_to_floor_min``.

Plant: ``deriv_floats`` with the tip load off and on, and a whole plant step inside
``simulate`` (the loop's RK4 on floats, 4 derivatives; a held constant input), against 4 bare
``aba`` (+ 4 ``computeFrameJacobian`` with the load on).

``--old-tree DIR`` (default: ``git archive HEAD`` of this repository into a temporary folder)
runs the same measurements on that tree's implementation in a subprocess (``PYTHONPATH``), so
the old tick is compared with its own process's floor: ``speedup = (old tick / old-process
floor) / (new tick / new floor)``; ``--no-old`` skips it.

Run: ``python bench/bench_ch45.py [--repeat 5] [--ticks 300] [--no-old] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
REPO = Path(__file__).resolve().parents[1]


def _cpu_per_call(fn, n: int, repeat: int) -> float:
    """Best over ``repeat`` of the CPU time of ``n`` calls of fn, per call [us]."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, time.process_time() - t0)
    return 1e6 * best / n


def _replay_cost(make, t, ys, repeat: int) -> float:
    """CPU time per tick [us] of a fresh controller replaying the measurements ys."""
    best = math.inf
    for _ in range(repeat):
        c = make()
        c.reset(0.0, ys[0])
        t0 = time.process_time()
        for tk, y in zip(t, ys):
            c.step(float(tk), y)
        best = min(best, time.process_time() - t0)
    return 1e6 * best / len(ys)


def _replay_per_tick(make, t, ys, rounds: int) -> float:
    """Per-tick wall time [us] of replays of ys into fresh controllers, the minimum over
    ``rounds`` replays of each tick (preemption by other processes removed), averaged over
    the ticks."""
    pc = time.perf_counter_ns
    best = np.full(len(ys), np.inf)
    for _ in range(rounds):
        c = make()
        c.reset(0.0, ys[0])
        dt = np.empty(len(ys))
        for i, (tk, y) in enumerate(zip(t, ys)):
            t0 = pc()
            c.step(float(tk), y)
            dt[i] = pc() - t0
        best = np.minimum(best, dt)
    return float(best.mean()) * 1e-3


def _min_per_call(fn, n: int, rounds: int) -> float:
    """Per-call wall time [us] of fn, the minimum over ``n * rounds`` single timed calls."""
    pc = time.perf_counter_ns
    best = math.inf
    for _ in range(n * rounds):
        t0 = pc()
        fn()
        best = min(best, pc() - t0)
    return best * 1e-3


def _recorded(res):
    return [{k: np.array(res.y[k][i]) for k in res.y} for i in range(len(res.t))], res.t


def _pin_set(robot):
    """The four calls of one rigid-body evaluation, bare, on prebuilt arguments."""
    m = robot.model
    d = m.createData()
    fid = m.getFrameId(robot.task_frame)
    q = pin.neutral(m) + 0.1
    v = np.full(robot.nv, 0.2)

    def once():
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacement(m, d, fid)
        pin.getFrameJacobian(m, d, fid, LWA)
        pin.getFrameClassicalAcceleration(m, d, fid, LWA)
    return once


def _kernel_cost(calls, state_arrays, n: int, repeat: int) -> float:
    """CPU time per tick [us] of the kernel calls ``calls`` (callables), the state restored
    between ticks (restore cost subtracted)."""
    snap = [a.copy() for a in state_arrays]

    def restore():
        for a, s in zip(state_arrays, snap):
            a[:] = s

    def tick():
        for c in calls:
            c()
        restore()
    return max(_cpu_per_call(tick, n, repeat) - _cpu_per_call(restore, n, repeat), 0.0)


def _kernel_min(calls, state_arrays, n: int) -> float:
    """Minimum single-tick wall time [us] of the kernel calls, the state restored between
    ticks (outside the timed interval)."""
    pc = time.perf_counter_ns
    snap = [a.copy() for a in state_arrays]
    best = math.inf
    for _ in range(n):
        t0 = pc()
        for c in calls:
            c()
        best = min(best, pc() - t0)
        for a, s in zip(state_arrays, snap):
            a[:] = s
    return best * 1e-3


# ------------------------------------------------------------------------------ chapter 4
def _rounds(measures: dict, repeat: int) -> dict:
    """Run the named measurements (callables returning us) once per round, ``repeat`` rounds;
    the best of each and the per-round values."""
    per = {k: [] for k in measures}
    for _ in range(repeat):
        for k, f in measures.items():
            per[k].append(f())
    return {k: (min(v), v) for k, v in per.items()}


def _row(rounds: dict, new: bool, tick_min=None) -> dict:
    """CPU times (best round), their per-round ratio (median), and the preemption-free
    estimate: per-tick minimum wall times over the rounds against the minimum single-call
    wall times of the floor and the kernels (``*_min_us``, ``ratio_to_floor_min``)."""
    row = {k + "_us": v[0] for k, v in rounds.items()}
    if tick_min is not None:
        row["tick_min_us"] = tick_min
    if new:
        ratios = [t / (f + k) for t, f, k in zip(rounds["tick"][1], rounds["pinocchio_floor"][1],
                                                 rounds["kernels"][1])]
        row["ratio_to_floor"] = float(np.median(ratios))
        if tick_min is not None:
            row["ratio_to_floor_min"] = row["tick_min_us"] / (row["pinocchio_floor_min_us"]
                                                              + row["kernels_min_us"])
    return row


def bench_ch4(args, new: bool) -> dict:
    import hydrobs
    from hydrobs.actuators.presets import hyq_actuators
    from hydrobs.scenarios import ch4
    robot = hydrobs.load_robot("hyq_leg")
    act = hyq_actuators(4)
    pin_once = _pin_set(robot)
    m, d = robot.model, robot.model.createData()
    q0, v0, tau0 = np.array([-0.5, 1.1]), np.zeros(2), np.zeros(2)
    out = {}
    for cname, ctrls in (("case1m", ("ESOLCC", "ESOC", "Proposed-eta5")),
                         ("case2", ("Proposed", "ESOLCC", "ESOC"))):
        case = ch4.build_case(cname, quick=True)
        for ctrl in ctrls:
            params = ch4.controller_params(case, ctrl)
            res = ch4.run_one(case, ctrl, robot=robot, actuators=act,
                              t_end=args.ticks * case.dt_ctrl)
            ys, t = _recorded(res)
            ns = params.observer_substeps

            def make():
                return ch4.AdmittanceController(robot, act, params, case.reference)

            def floor_calls():
                pin_once()
                pin_once()
                pin_once()
                for _ in range(ns - 1):
                    pin.aba(m, d, q0, v0, tau0)

            def one_set_calls():
                pin_once()
                for _ in range(ns - 1):
                    pin.aba(m, d, q0, v0, tau0)
            meas = {"tick": lambda: _replay_cost(make, t, ys, 1),
                    "pinocchio_floor": lambda: _cpu_per_call(floor_calls, 1000, 1)}
            if new:
                c = make()
                c.reset(0.0, ys[0])
                for tk, y in zip(t[:-1], ys[:-1]):
                    c.step(float(tk), y)
                calls = _ch4_kernel_calls(c, t[-1], ys[-1])
                meas["kernels"] = lambda: _kernel_cost(calls, [c._S, c._W], 1000, 1)
                meas["pinocchio_floor_min"] = lambda: _min_per_call(floor_calls, 300, 1)
                meas["kernels_min"] = lambda: _kernel_min(calls, [c._S, c._W], 300)
                meas["pinocchio_one_set"] = lambda: _cpu_per_call(one_set_calls, 1000, 1)
            rd = _rounds(meas, args.repeat)
            row = _row(rd, new, _replay_per_tick(make, t, ys, args.repeat) if new else None)
            if new:
                # against the strictest floor: one rigid-body evaluation (the sample's), as if
                # alpha2' cost no Pinocchio call at all
                row["ratio_to_one_set_floor"] = float(np.median(
                    [tk / (f + k) for tk, f, k in zip(rd["tick"][1], rd["pinocchio_one_set"][1],
                                                      rd["kernels"][1])]))
            row.update(observer_substeps=ns, dt_ctrl_s=case.dt_ctrl, status=res.status)
            out[f"{cname} {ctrl}"] = row
    if new:
        a2 = out["alpha2_derivative"] = _alpha2_derivative_calls(robot, args.repeat)
        # the fewest Pinocchio calls the law needs: the sample's evaluation and the cheaper
        # way to alpha2' (best-round times)
        extra = min(a2["difference_extra_us"], a2["exact_algorithms_at_least_us"])
        for row in out.values():
            if "pinocchio_one_set_us" in row:
                row["ratio_to_fewest_floor"] = row["tick_us"] / (
                    row["pinocchio_one_set_us"] + extra + row["kernels_us"])
    return out


def _alpha2_derivative_calls(robot, repeat: int) -> dict:
    """What alpha2' costs in Pinocchio calls either way [us]: the central difference's two
    extra rigid-body evaluations (this implementation), against the algorithms an exact
    chain-rule derivative needs at the least (d(C v + G)/dt: ``computeRNEADerivatives``;
    dJ/dt: ``computeJointJacobiansTimeVariation`` + ``getFrameJacobianTimeVariation``;
    d(J_dot v)/dt: ``computeForwardKinematicsDerivatives`` +
    ``getFrameAccelerationDerivatives``; dM/dt not even counted), bare."""
    m = robot.model
    d = m.createData()
    fid = m.getFrameId(robot.task_frame)
    q, v, a = pin.neutral(m) + 0.1, np.full(robot.nv, 0.2), np.full(robot.nv, 0.3)
    one = _pin_set(robot)

    def difference():
        one()
        one()

    def exact():
        pin.computeRNEADerivatives(m, d, q, v, a)
        pin.computeJointJacobiansTimeVariation(m, d, q, v)
        pin.getFrameJacobianTimeVariation(m, d, fid, LWA)
        pin.computeForwardKinematicsDerivatives(m, d, q, v, a)
        pin.getFrameAccelerationDerivatives(m, d, fid, LWA)
    rd = _rounds({"difference": lambda: _cpu_per_call(difference, 2000, 1),
                  "exact_at_least": lambda: _cpu_per_call(exact, 2000, 1)}, repeat)
    return {"difference_extra_us": rd["difference"][0],
            "exact_algorithms_at_least_us": rd["exact_at_least"][0],
            "ratio_exact_to_difference": float(np.median(
                [e / f for e, f in zip(rd["exact_at_least"][1], rd["difference"][1])]))}


def _ch4_kernel_calls(c, t, y):
    """The kernels of one tick of an AdmittanceController (new implementation), on the
    arguments of the tick at (t, y)."""
    n = c.n
    q, P1, P2 = y["q"], y["P1"], y["P2"]
    F = y["F"] if c.config.load_cells else P1
    t0, tp, tm = c._terms
    tc = t0.evaluate(q, c._v_hat)
    S, W, C, CM, R = c._S, c._W, c._C, c._CM, c._R
    tail = (t0.task_map, t0.phi0, t0.S, S, W, C, CM, R)
    args_d = (float(t), q, P1, P2, F) + tc + tail
    c._k_dir(*args_d)
    pp = tuple(np.array(a, order="K") for a in tp.evaluate(c._qp, c._vp))
    mm = tuple(np.array(a, order="K") for a in tm.evaluate(c._qm, c._vm))
    o = np.empty((16, n))
    args_t = (float(t), q, P1, P2, F) + pp + mm + tail + (o,)
    a0 = np.zeros(n)
    calls = [lambda: c._k_dir(*args_d), lambda: c._k_tick(*args_t)]
    for i in range(1, c.config.observer_substeps):
        calls.append(lambda i=i: c._k_sub(i, q, a0, S, W, C, CM))
    return calls


# ------------------------------------------------------------------------------ chapter 5
def bench_ch5(args, new: bool) -> dict:
    from hydrobs.scenarios import ch5
    out = {}
    for cname in ("case1", "case2"):
        setup = ch5.build_case(cname, t_end=2.6)
        pin_once = _pin_set(setup.robot)
        m = setup.robot.model
        d = m.createData()
        fid = m.getFrameId(setup.robot.task_frame)
        q = np.array([0.1, -1.5, 2.8])

        def pd_floor():
            pin.computeFrameJacobian(m, d, q, fid, LWA)
            pin.updateFramePlacement(m, d, fid)
        for ctrl in ch5.CONTROLLERS:
            res = ch5.run_one(setup, ctrl, t_end=args.ticks * 1e-3)
            ys, t = _recorded(res)
            floor = pd_floor if ctrl == "PD-CCC" else pin_once
            meas = {"tick": lambda: _replay_cost(lambda: ch5.make_controller(setup, ctrl), t,
                                                 ys, 1),
                    "pinocchio_floor": lambda: _cpu_per_call(floor, 2000, 1)}
            if new:
                c = ch5.make_controller(setup, ctrl)
                c.reset(0.0, ys[0])
                for tk, y in zip(t[:-1], ys[:-1]):
                    c.step(float(tk), y)
                calls = _ch5_kernel_calls(c, t[-1], ys[-1])
                meas["kernels"] = lambda: _kernel_cost(calls, [c._X, c._R], 2000, 1)
                meas["pinocchio_floor_min"] = lambda: _min_per_call(floor, 600, 1)
                meas["kernels_min"] = lambda: _kernel_min(calls, [c._X, c._R], 600)
            row = _row(_rounds(meas, args.repeat), new, _replay_per_tick(
                lambda: ch5.make_controller(setup, ctrl), t, ys, args.repeat) if new else None)
            row["status"] = res.status
            out[f"{cname} {ctrl}"] = row
        out[f"{cname} plant"] = bench_plant(setup, args, new)
    return out


def _ch5_kernel_calls(c, t, y):
    q = y["q"]
    if hasattr(c, "_v_view"):                          # the task-frame controllers
        M, nle, J6, p, acc6 = (np.array(a, order="K") for a in c._terms.evaluate(q, c._v_view))
        o = np.empty((13, 3))
        args = c._tick_args(float(t), q, M, nle, J6, p, acc6, c._C, o)
        calls = [lambda: c._tick(*args)]
        if c.velocity == "difference":
            calls.insert(0, lambda: c._pre(q, c._X, c._a_filter, c.dt))
        return calls
    J6, p = (np.array(a, order="K") for a in c._terms.jacobian_only(q))
    o = np.empty((9, 3))
    args = c._tick_args(float(t), q, J6, p, o)
    return [lambda: c._tick(*args)]


class _Hold:
    """A controller that holds one force command (for timing the plant alone)."""

    def __init__(self, u, dt):
        self.u, self.dt = np.asarray(u, dtype=float), dt

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return self.u, {}


def bench_plant(setup, args, new: bool) -> dict:
    from hydrobs.sim import simulate
    plant = setup.plant
    m, d = plant.robot.model, plant.robot.model.createData()
    fid = m.getFrameId(plant.robot.task_frame)
    x = setup.x0.copy()
    q, v, tau = x[:3].copy(), x[3:].copy(), np.zeros(3)
    u = np.array([2.0e4, 5.0e3, 3.0e3])
    onset = plant.load.t_on if plant.load is not None else 0.0
    t_off, t_on = 0.5 * onset, onset + 0.1
    n_steps = 2000

    def plant_step():
        t0 = time.process_time()
        simulate(plant, _Hold(u, 1e-3), t_end=n_steps * 1e-4, x0=x, dt_plant=1e-4,
                 dt_ctrl=1e-3)
        return 1e6 * (time.process_time() - t0) / n_steps

    meas = {"aba": lambda: _cpu_per_call(lambda: pin.aba(m, d, q, v, tau), 10000, 1),
            "aba_plus_jacobian": lambda: _cpu_per_call(
                lambda: (pin.computeFrameJacobian(m, d, q, fid, LWA), pin.aba(m, d, q, v, tau)),
                10000, 1),
            "deriv_array_load_off": lambda: _cpu_per_call(lambda: plant.deriv(t_off, x, u),
                                                          3000, 1),
            "deriv_array_load_on": lambda: _cpu_per_call(lambda: plant.deriv(t_on, x, u),
                                                         3000, 1),
            "plant_step": plant_step}
    if new:
        xl, ul = x.tolist(), tuple(u.tolist())
        meas["deriv_floats_load_off"] = lambda: _cpu_per_call(
            lambda: plant.deriv_floats(t_off, xl, ul), 10000, 1)
        meas["deriv_floats_load_on"] = lambda: _cpu_per_call(
            lambda: plant.deriv_floats(t_on, xl, ul), 10000, 1)
    r = _rounds(meas, args.repeat)
    out = {k + "_us": v[0] for k, v in r.items()}
    out["plant_step_floor_us_load_off"] = 4 * out["aba_us"]
    out["plant_step_floor_us_load_on"] = 4 * out["aba_plus_jacobian_us"]
    if new:
        out["ratio_deriv_to_floor_load_off"] = float(np.median(
            [a / b for a, b in zip(r["deriv_floats_load_off"][1], r["aba"][1])]))
        out["ratio_deriv_to_floor_load_on"] = float(np.median(
            [a / b for a, b in zip(r["deriv_floats_load_on"][1], r["aba_plus_jacobian"][1])]))
    return out


# ------------------------------------------------------------------------------ driver
def measure(args, new: bool) -> dict:
    import hydrobs
    t0 = time.process_time()
    res = {"ch4": bench_ch4(args, new), "ch5": bench_ch5(args, new)}
    res["meta"] = {"hydrobs_file": hydrobs.__file__, "cpu_s": time.process_time() - t0}
    return res


def _old_tree(path: str | None) -> Path:
    if path:
        return Path(path)
    tmp = Path(tempfile.mkdtemp(prefix="hydrobs_old_"))
    arch = subprocess.run(["git", "-C", str(REPO), "archive", "HEAD"], check=True,
                          capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=arch, check=True)
    return tmp


def _speedups(new: dict, old: dict) -> dict:
    out = {}
    for ch in ("ch4", "ch5"):
        for k, row in new[ch].items():
            o = old.get(ch, {}).get(k)
            if not o:
                continue
            if "tick_us" in row:
                out[f"{ch} {k}"] = {
                    "old_tick_us": o["tick_us"], "new_tick_us": row["tick_us"],
                    "speedup_floor_normalised": (o["tick_us"] / o["pinocchio_floor_us"])
                    / (row["tick_us"] / row["pinocchio_floor_us"])}
            else:
                out[f"{ch} {k}"] = {
                    "old_plant_step_us": o["plant_step_us"], "new_plant_step_us":
                    row["plant_step_us"], "speedup_floor_normalised":
                    (o["plant_step_us"] / o["aba_us"]) / (row["plant_step_us"] / row["aba_us"])}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--ticks", type=int, default=300, help="ticks replayed per controller")
    ap.add_argument("--old-tree", default=None, help="source tree of the old implementation")
    ap.add_argument("--no-old", action="store_true", help="skip the old implementation")
    ap.add_argument("--measure-only", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--old", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None, help="also write the JSON to this file")
    args = ap.parse_args(argv)
    if args.measure_only:
        print(json.dumps(measure(args, new=not args.old)))
        return 0
    doc = {"machine": {"python": platform.python_version(), "pinocchio": pin.__version__,
                       "cpus": os.cpu_count()},
           "settings": {"repeat": args.repeat, "ticks": args.ticks}}
    doc["new"] = measure(args, new=True)
    if not args.no_old:
        tree = _old_tree(args.old_tree)
        env = dict(os.environ, PYTHONPATH=str(tree / "src"),
                   HYDROBS_CACHE_DIR=str(tree / ".numba_cache"))
        r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--measure-only",
                            "--old", "--repeat", str(args.repeat), "--ticks", str(args.ticks)],
                           env=env, capture_output=True, text=True, cwd=str(tree))
        if r.returncode != 0:
            doc["old"] = {"error": r.stderr[-2000:]}
        else:
            doc["old"] = json.loads(r.stdout.strip().splitlines()[-1])
            doc["old_vs_new"] = _speedups(doc["new"], doc["old"])
    text = json.dumps(doc, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
