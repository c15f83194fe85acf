"""A cheap run builder for the sweep tests (importable by the pool's and Dask's worker
processes: the tests put this folder on PYTHONPATH): a mass-spring-damper under a PD
controller, no Pinocchio, a run of 0.2 s in a few milliseconds.

Plant: m x'' = u - k x - c x' (state [x, v], measured both); controller u = kp (r - x) - kd v.
A negative ``kp`` beyond the spring makes the closed loop unstable: the state grows without
bound and the run diverges (non-finite state) before ``t_end``.

Test hooks: ``sleep_s`` makes the build sleep (a slow run, to interrupt a sweep mid-way);
``hang_file``: on the first attempt (the file does not exist yet) the worker writes its pid
into it and sleeps 120 s, to be killed by the test; the retried attempt finds the file and runs
normally. ``gate_file``: a run whose ``kp`` exceeds ``gate_kp`` waits in the build until that
file exists (at most 120 s), so that a sweep can be stopped mid-way whatever the machine's
load. ``fail`` raises in the build (a failing run).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from hydrobs.sim import Controller, Plant, simulate
from hydrobs.sweep import Param, builder


class Oscillator(Plant):
    state_labels = ("x", "v")
    input_labels = ("u",)

    def __init__(self, m: float, k: float, c: float) -> None:
        self.m, self.k, self.c = m, k, c

    def deriv(self, t, x, u):
        return np.array([x[1], (u[0] - self.k * x[0] - self.c * x[1]) / self.m])

    def measure(self, t, x):
        return {"x": np.array([x[0]]), "v": np.array([x[1]])}

    def params(self):
        return {"m": self.m, "k": self.k, "c": self.c}


class PD(Controller):
    def __init__(self, kp: float, kd: float, r: float, dt: float, noise: float,
                 seed: int) -> None:
        self.kp, self.kd, self.r, self.dt = kp, kd, r, dt
        self.noise, self.seed = noise, seed

    def reset(self, t0, y0):
        self.rng = np.random.default_rng(self.seed)

    def step(self, t, y):
        x = float(y["x"][0]) + self.noise * float(self.rng.standard_normal())
        u = self.kp * (self.r - x) - self.kd * float(y["v"][0])
        return np.array([u]), {"e": np.array([self.r - x])}


@builder({"m": Param(1.0, "float", "kg", "mass", 1e-6, 1e6),
          "k": Param(100.0, "float", "N/m", "spring", 0.0, 1e9),
          "c": Param(1.0, "float", "N s/m", "damper", 0.0, 1e9),
          "kp": Param(400.0, "float", "N/m", "P gain", -1e12, 1e12),
          "kd": Param(40.0, "float", "N s/m", "D gain", -1e12, 1e12),
          "r": Param(1.0, "float", "m", "set point", -1e3, 1e3),
          "noise": Param(0.0, "float", "m", "measurement noise std", 0.0, 1.0),
          "t_end": Param(0.2, "float", "s", "horizon", 1e-3, 100.0),
          "sleep_s": Param(0.0, "float", "s", "sleep in the build", 0.0, 600.0),
          "hang_file": Param("", "str", doc="kill-me file (module docstring)"),
          "gate_file": Param("", "str", doc="gate of the runs above gate_kp (module docstring)"),
          "gate_kp": Param(0.0, "float", "N/m", "the runs above it wait for the gate", -1e12,
                           1e12),
          "fail": Param(False, "bool", doc="raise in the build")},
         name="oscillator")
def build(params, seed=0):
    p = params
    if p["fail"]:
        raise RuntimeError("the toy build was asked to fail")
    if p["hang_file"] and not os.path.exists(p["hang_file"]):
        with open(p["hang_file"] + ".tmp", "w") as f:
            f.write(str(os.getpid()))
        os.replace(p["hang_file"] + ".tmp", p["hang_file"])
        time.sleep(120.0)
    if p["gate_file"] and p["kp"] > p["gate_kp"]:
        deadline = time.time() + 120.0
        while not os.path.exists(p["gate_file"]) and time.time() < deadline:
            time.sleep(0.02)
    if p["sleep_s"]:
        time.sleep(p["sleep_s"])
    plant = Oscillator(p["m"], p["k"], p["c"])
    ctrl = PD(p["kp"], p["kd"], p["r"], 1e-3, p["noise"], seed)
    return plant, ctrl, np.zeros(2), {"t_end": p["t_end"], "dt_plant": 1e-4, "dt_ctrl": 1e-3}


def final_error(res):
    """A user metric: the final tracking error and its RMS."""
    e = res.logs["e"][:, 0]
    return {"final": float(e[-1]), "rms": float(math.sqrt(np.mean(e * e)))}


# the toy itself behaves as documented (so the sweep tests rest on something checked)
def test_toy_converges_and_the_negative_gain_diverges():
    from hydrobs.errors import SimulationDivergedError
    plant, ctrl, x0, opts = build({"m": 1.0, "k": 100.0, "c": 1.0, "kp": 400.0, "kd": 40.0,
                                   "r": 1.0, "noise": 0.0, "t_end": 1.0, "sleep_s": 0.0,
                                   "hang_file": "", "gate_file": "", "gate_kp": 0.0,
                                   "fail": False})
    res = simulate(plant, ctrl, x0=x0, **opts)
    assert abs(res.x_final[0] - 400.0 / 500.0) < 1e-3       # static gain kp / (k + kp)
    plant, ctrl, x0, opts = build({"m": 1.0, "k": 100.0, "c": 1.0, "kp": -1e6, "kd": 0.0,
                                   "r": 1.0, "noise": 0.0, "t_end": 1.0, "sleep_s": 0.0,
                                   "hang_file": "", "gate_file": "", "gate_kp": 0.0,
                                   "fail": False})
    with pytest.raises(SimulationDivergedError) as ei:
        simulate(plant, ctrl, x0=x0, **opts)
    assert 0.0 < ei.value.time < 1.0


@builder({"t_end": Param(0.2, "float", "s", "horizon", 1e-3, 100.0)}, name="nan_start")
def build_nan_start(params, seed=0):
    """The toy with a NaN start position: ``simulate`` refuses it before the run."""
    plant = Oscillator(1.0, 100.0, 1.0)
    ctrl = PD(400.0, 40.0, 1.0, 1e-3, 0.0, seed)
    return plant, ctrl, np.array([math.nan, 0.0]), {"t_end": params["t_end"]}


def test_a_start_state_refused_before_the_run_is_a_failed_record_at_t0():
    from hydrobs.sweep.worker import execute
    rec = execute({"id": "nan", "builder": "test_sweep_toy:build_nan_start",
                   "params": {"t_end": 0.2}, "seed": 0, "metrics": ["basic"], "context": None,
                   "keep": "none", "decimate": 1})
    assert rec["status"] == "failed" and rec["error_type"] == "NonFiniteError"
    assert rec["message"].startswith("refused before the run:") and "nan" in rec["message"]
    assert rec["t_sim_s"] == 0.0 and rec["metrics"] == {}
