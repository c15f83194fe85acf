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

import numpy as np

from .. import ch2
from . import study_in_process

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
        log_signals = ()      # it logs nothing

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
        mo.reset((q[0], v0))
        for k in range(n_t):
            e = mo.update((q[k], lev.current.z[1]), u[k])
            lev.update(q[k])
            V[k], D[k] = e.v_hat, e.tau_d_hat
        return V, D
    est.reset(q[0], v0=v0)
    for k in range(n_t):
        e = est.current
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


def study(out_dir, *, quick: bool = False) -> dict:
    """The whole study in this process (no runner) into ``out_dir/robustness/``."""
    return study_in_process(jobs(quick), _rows_for,
                            "hydrobs.report.chapters.robustness.ch2:report", out_dir,
                            quick=quick)


if __name__ == "__main__":                     # pragma: no cover - a study run by hand
    import argparse
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="out/ch2")
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    d = study(a.out, quick=a.quick)
    print(d["headline"])
