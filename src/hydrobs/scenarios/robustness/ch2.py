"""Robustness to real sensors: the chapter-2 observers under quantized, noisy joint encoders.

The thesis runs every observer on exact measurements and names the sampling and sensor effects
its main limitation (Remark 4). This study asks the question a user has: at a given encoder
resolution and noise, how good is each estimator's velocity and disturbance estimate, and which
bandwidth is best? (The trade-off of Remark 4 made quantitative: a high bandwidth tracks the
disturbance faster and amplifies the measurement error more.)

Setting (chapter 2's, :mod:`hydrobs.scenarios.ch2`): the same true plants (payload, friction,
2 Hz sinusoid, torque step at 1.5 s) and computed-torque tracking closed on the *sensed* angles
and the true velocity, 1 kHz control, RK4 at 1e-4 s. The joint angles pass through
:class:`hydrobs.sim.Sensor.encoder` of ``bits`` bits plus white noise of ``noise`` rad (seeded);
nothing else is changed. No estimate is fed back, so each estimator is replayed on the recorded
(sensed q, applied u) of one closed-loop run per sensor setting, exactly as it would have run in
the loop, once per bandwidth of the grid.

Estimators (``omega`` the bandwidth axis of the grid, rad/s):

=================  ============================================================================
name               law and settings
=================  ============================================================================
ESO                eq. 2.4, poles at -omega, Euler
ESMO (eq. 4.9)     smoothed ESMO, omega, eta = 0.5 rad/s, eps = 5e-4 rad
SMO                eq. 2.24-2.25, omega, eta = 0.5
MO + Levant        momentum observer K_O = omega on a 2nd-order Levant differentiator of q
                   (L = 200 rad/s^3)
high-gain          linear high-gain observer, double pole at -omega (no disturbance state)
Kalman             steady-state Kalman filter with a random-walk disturbance, R from the sensor
                   (noise^2 + step^2 / 12) and q_d = R dt omega^6: for the triple integrator the
                   filter's bandwidth is then about omega, so the grid compares like with like
backward diff.     filtered backward difference of q, cut-off omega (velocity only)
=================  ============================================================================

Errors (after the start transient, t >= 0.5 s): RMS of v_hat - v [rad/s] and of tau_d_hat -
tau_d [N m], the largest over the joints. For each estimator and sensor the bandwidth with the
smallest velocity error is reported (``best omega``; the error at the thesis's 150 rad/s
beside it); for MO + Levant, whose velocity is the differentiator's whatever K_O, the one with
the smallest disturbance error. A bandwidth whose discretized error dynamics are unstable is "unstable" (not run);
an estimate that turns non-finite on the sensed data is "diverged" (the switching observers on
coarse encoders).

Outputs (``hydrobs reproduce ch2 --robustness``): ``<out>/ch2/robustness/ch2_robustness.json``
and ``.csv`` (one row per robot, sensor, estimator, bandwidth), ``README.md`` (the best-bandwidth
table) and ``ch2_<robot>_best.png``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import ch2
from . import study_in_process, write_study

ENCODER_BITS = (12, 14, 16, 17, 18, 20)
NOISE_RAD = (0.0, 1e-5, 1e-4)
OMEGAS = (25.0, 50.0, 75.0, 100.0, 150.0, 200.0, 300.0, 450.0)
ESTIMATORS = ("ESO", "ESMO (eq. 4.9)", "SMO", "MO + Levant", "high-gain", "Kalman",
              "backward diff.")
T_END, T_FROM = 2.0, 0.5
ROBOTS = ("hyq_leg", "ur5")
QUICK = {"bits": (12, 16, 20), "noise": (0.0, 1e-4), "omegas": (50.0, 150.0, 300.0),
         "robots": ("hyq_leg",), "t_end": 1.0}
SEED = 2026
#: the error that picks an estimator's best bandwidth when not the velocity's: the momentum
#: observer's velocity is the Levant differentiator's, which its K_O does not change
BEST_BY = {"MO + Levant": "tau_d_rmse"}


def _tracking_controller(case, nominal):
    from ...sim import Controller

    class Tracking(Controller):
        """Computed torque of chapter 2 on the sensed q and the true v (no observers)."""

        dt = ch2.DT_CTRL

        def reset(self, t0, y0):
            pass

        def step(self, t, y):
            r = nominal
            q, v = y["q"], y["v"]
            qd, vd, ad = ch2.reference(case, t)
            return r.M(q) @ (ad + ch2.KP * (qd - q) + ch2.KD * (vd - v)) + r.nle(q, v), {}

    return Tracking()


def closed_loop(robot: str, bits: int, noise: float, t_end: float):
    """One run of the chapter-2 plant under sensed encoders: (result, truth, nominal)."""
    from ...robot import load_robot
    from ...sim import Sensor, SensorSet, simulate
    case = ch2.CASES[robot]
    nominal = load_robot(case.robot)
    plant, _ = ch2.build_plant(case, nominal)
    q0, v0, _ = ch2.reference(case, 0.0)
    sensors = SensorSet({"q": Sensor.encoder(bits, noise_std=noise)}, seed=SEED)
    res = simulate(plant, _tracking_controller(case, nominal), t_end=t_end,
                   x0=np.concatenate([q0, v0]), dt_plant=ch2.DT_PLANT, dt_ctrl=ch2.DT_CTRL,
                   sensors=sensors, name=f"ch2-robust-{robot}-{bits}b-{noise:g}")
    return res, ch2.lumped_truth(res, plant, nominal), nominal


def make_estimator(name: str, nominal, omega: float, R: float):
    """One estimator of the table at bandwidth ``omega`` (None where it is unstable)."""
    from ...errors import ParameterError
    from ...estimation import (ESMO, ESO, SMO, HighGainObserver, KalmanObserver,
                              LevantDifferentiator, MomentumObserver)
    dt = ch2.DT_CTRL
    try:
        if name == "ESO":
            return ESO(nominal, omega=omega, dt=dt)
        if name == "ESMO (eq. 4.9)":
            return ESMO(nominal, omega=omega, eta=ch2.ETA, eps=ch2.EPS, dt=dt)
        if name == "SMO":
            return SMO(nominal, omega=omega, eta=ch2.ETA, dt=dt)
        if name == "MO + Levant":
            return (MomentumObserver(nominal, K_O=omega, dt=dt),
                    LevantDifferentiator(L=ch2.LEVANT_L, dt=dt, order=2, n=nominal.nv))
        if name == "high-gain":
            return HighGainObserver(nominal, omega=omega, dt=dt)
        if name == "Kalman":
            return KalmanObserver(nominal, dt=dt, noise_std=math.sqrt(R), q_d=R * dt * omega ** 6)
        if name == "backward diff.":
            return ("fd", omega)
    except ParameterError:
        return None
    raise KeyError(name)


def replay(est, q, u, v0) -> tuple[np.ndarray, np.ndarray | None]:
    """(v_hat, tau_d_hat) per sample of the estimator on the recorded sensed q and applied u,
    in the order the chapter-2 bank runs it (estimate for t_k, then update with (q_k, u_k))."""
    from ...estimation.filtered_difference import filtered_difference_step
    n_t, n = q.shape
    V = np.empty((n_t, n))
    if isinstance(est, tuple) and est[0] == "fd":
        v_f, q_prev = np.zeros(n), q[0]
        for k in range(n_t):
            v_f = filtered_difference_step(v_f, q[k], q_prev, ch2.DT_CTRL, est[1])
            q_prev = q[k]
            V[k] = v_f
        return V, None
    D = np.empty((n_t, n))
    if isinstance(est, tuple):
        mo, lev = est
        lev.reset(q[0])
        mo.reset(q[0], v0)
        for k in range(n_t):
            e = mo.update(q[k], u[k], lev.estimate[1])
            lev.update(q[k])
            V[k], D[k] = e.v_hat, e.tau_d_hat
        return V, D
    est.reset(q[0], v0)
    for k in range(n_t):
        e = est.estimate
        est.update(q[k], u[k])
        V[k], D[k] = e.v_hat, e.tau_d_hat
    return V, D


def _rms(e: np.ndarray, mask) -> float:
    return float(np.max(np.sqrt(np.mean(e[mask] ** 2, axis=0))))


def _rows_for(robot: str, bits: int, noises, omegas, t_end: float, progress=None) -> list:
    """The rows of one robot and encoder resolution, every noise level and bandwidth."""
    from ...errors import HydrobsError
    rows = []
    for i_noise, noise in enumerate(noises):
        res, truth, nominal = closed_loop(robot, bits, noise, t_end)
        step = 2 * math.pi / 2 ** bits
        R = noise ** 2 + step ** 2 / 12.0
        q, u = np.asarray(res.y["q"]), np.asarray(res.u)
        mask = res.t >= T_FROM
        v0 = truth["v"][0]
        for name in ESTIMATORS:
            for w in omegas:
                est = make_estimator(name, nominal, w, R)
                row = {"robot": robot, "bits": bits, "noise_rad": noise, "estimator": name,
                       "omega": w, "status": "ok" if est is not None else "unstable",
                       "v_rmse": None, "tau_d_rmse": None}
                if est is not None:
                    try:
                        with np.errstate(all="ignore"):
                            V, D = replay(est, q, u, v0)
                    except HydrobsError:              # its estimate turned non-finite
                        row["status"] = "diverged"
                    else:
                        row["v_rmse"] = _rms(V - truth["v"], mask)
                        if D is not None:
                            row["tau_d_rmse"] = _rms(D - truth["tau_d"], mask)
                        if not math.isfinite(row["v_rmse"]):
                            row["status"], row["v_rmse"] = "diverged", None
                rows.append(row)
        if progress is not None:
            progress(i_noise + 1, len(noises))
    return rows


def _grid(quick: bool) -> dict:
    if quick:
        return dict(QUICK)
    return {"bits": ENCODER_BITS, "noise": NOISE_RAD, "omegas": OMEGAS, "robots": ROBOTS,
            "t_end": T_END}


def _setting_job(ctx, *, robot: str, bits: int, noises: tuple, omegas: tuple,
                 t_end: float) -> list:
    return _rows_for(robot, bits, list(noises), omegas, t_end,
                     progress=lambda i, n: ctx.progress(i * t_end, n * t_end))


def jobs(quick: bool = False) -> list:
    """One job per robot and encoder resolution (every noise level and bandwidth inside)."""
    from ...runner import Job
    g = _grid(quick)
    per_run = 4.0 if quick else 10.0                 # [s] a closed loop and its replays
    return [Job(f"robustness-{robot}-{bits}bit", _setting_job,
                kwargs={"robot": robot, "bits": bits, "noises": tuple(g["noise"]),
                        "omegas": tuple(g["omegas"]), "t_end": g["t_end"]},
                cost=per_run * len(g["noise"]) * len(g["omegas"]) * (3 if robot == "ur5" else 1))
            for robot in g["robots"] for bits in g["bits"]]


def report(d, results: dict, *, quick: bool = False) -> dict:
    """``d/ch2_robustness.{json,csv}``, ``d/ch2_<robot>_best.png`` and ``d/README.md`` (the
    best-bandwidth table and the headline) from the jobs' rows."""
    g = _grid(quick)
    rows = [r for v in results.values() for r in v]
    doc = {"study": "ch2 robustness to encoder resolution and noise", "quick": bool(quick),
           "t_end_s": g["t_end"], "t_from_s": T_FROM, "seed": SEED, "omegas": list(g["omegas"]),
           "best": best_bandwidths(rows)}
    doc["headline"] = headline(doc)
    write_study(d, "ch2_robustness", doc, rows)
    figures(doc, Path(d))
    _markdown(doc, Path(d))
    return doc


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for, report, out_dir, quick=quick)


def _markdown(doc: dict, d: Path) -> None:
    from ...report.tables import markdown_table
    from ...sim.result import atomic_write
    lines = ["# Chapter 2: observers under real encoders", ""]
    if doc["quick"]:
        lines += ["**Quick mode**: a reduced grid and a 1 s horizon; run without --quick for "
                  "the study.", ""]
    lines += [__doc__.split("\n\n")[1].replace("\n", " "), "",
              "Best bandwidth per estimator and sensor (the smallest velocity RMS error after "
              "0.5 s; the error at the thesis's omega = 150 rad/s beside it):", ""]
    rows = [[b["robot"], b["bits"], f"{b['noise_rad']:g}", b["estimator"],
             f"{b['best_omega']:g}", f"{b['v_rmse']:.3g}",
             "–" if b["v_rmse_at_150"] is None else f"{b['v_rmse_at_150']:.3g}",
             "–" if b["tau_d_rmse"] is None else f"{b['tau_d_rmse']:.3g}"] for b in doc["best"]]
    lines.append(markdown_table(["robot", "bits", "noise [rad]", "estimator", "best omega "
                                 "[rad/s]", "v RMS [rad/s]", "v RMS at 150", "tau_d RMS [N m]"],
                                rows))
    lines += ["", f"Headline (ESO, noise-free encoders): {doc['headline']}", ""]
    text = "\n".join(lines)
    atomic_write(d / "README.md", lambda f: f.write(text.encode("utf-8")))


def best_bandwidths(rows) -> list[dict]:
    """Per robot, sensor and estimator: the bandwidth with the smallest velocity error (the
    error of :data:`BEST_BY` for the estimators named there), that error, and the velocity
    error at the thesis's omega = 150 rad/s."""
    out = []
    keys = sorted({(r["robot"], r["bits"], r["noise_rad"], r["estimator"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[2], ESTIMATORS.index(k[3])))
    for key in keys:
        cand = [r for r in rows if (r["robot"], r["bits"], r["noise_rad"], r["estimator"]) == key
                and r["v_rmse"] is not None and math.isfinite(r["v_rmse"])]
        if not cand:
            continue
        by = BEST_BY.get(key[3], "v_rmse")
        ranked = [r for r in cand if r[by] is not None and math.isfinite(r[by])] or cand
        b = min(ranked, key=lambda r: r[by] if r[by] is not None else r["v_rmse"])
        at150 = next((r["v_rmse"] for r in cand if r["omega"] == 150.0), None)
        out.append({"robot": key[0], "bits": key[1], "noise_rad": key[2], "estimator": key[3],
                    "best_omega": b["omega"], "v_rmse": b["v_rmse"],
                    "tau_d_rmse": b["tau_d_rmse"], "v_rmse_at_150": at150})
    return out


def figures(doc: dict, d: Path) -> None:
    """``ch2_<robot>_best.png``: best velocity error and best bandwidth against encoder bits,
    one line per estimator (noise-free encoders solid, the largest noise dashed)."""
    from ...report.figures import _pyplot, save_figure
    plt = _pyplot()
    best = doc["best"]
    noises = sorted({b["noise_rad"] for b in best})
    for robot in sorted({b["robot"] for b in best}):
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
        for i, name in enumerate(ESTIMATORS):
            for noise, ls in ((noises[0], "-"), (noises[-1], "--")):
                pts = sorted((b["bits"], b["v_rmse"], b["best_omega"]) for b in best
                             if b["robot"] == robot and b["estimator"] == name
                             and b["noise_rad"] == noise)
                if not pts:
                    continue
                x = [p[0] for p in pts]
                a1.semilogy(x, [p[1] for p in pts], ls, marker="o", color=f"C{i}",
                            label=f"{name}, noise {noise:g} rad")
                a2.plot(x, [p[2] for p in pts], ls, marker="o", color=f"C{i}")
        a1.set_xlabel("encoder resolution [bits]")
        a1.set_ylabel("velocity error RMS at the best bandwidth [rad/s]")
        a2.set_xlabel("encoder resolution [bits]")
        a2.set_ylabel("best bandwidth [rad/s]")
        a2.axhline(150.0, color="0.5", lw=0.8, label="thesis omega = 150 rad/s")
        a2.legend(loc="upper left", fontsize=8)
        fig.legend(*a1.get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.0, 0.5),
                   fontsize=7)
        fig.suptitle(f"Chapter 2 observers under real encoders ({robot}; beyond the thesis, "
                     "cf. Remark 4)" + (" [quick]" if doc["quick"] else ""))
        save_figure(fig, d / f"ch2_{robot}_best.png", dpi=110)


def headline(doc: dict) -> str:
    """One line for the README: the ESO's best bandwidth and error at 17 bits against 12."""
    best = [b for b in doc["best"] if b["estimator"] == "ESO" and b["noise_rad"] == 0.0]
    parts = []
    for robot in sorted({b["robot"] for b in best}):
        by = {b["bits"]: b for b in best if b["robot"] == robot}
        parts.append(", ".join(f"{k} bits: best omega {v['best_omega']:g} rad/s "
                               f"(v RMS {v['v_rmse']:.3g} rad/s; at 150: "
                               f"{v['v_rmse_at_150']:.3g})" for k, v in sorted(by.items())))
    return "; ".join(parts)


if __name__ == "__main__":                     # pragma: no cover - a study run by hand
    import argparse
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/ch2")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    d = study(a.out, quick=a.quick)
    print(d["headline"])
