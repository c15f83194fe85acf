"""A one-joint oscillator under a PD controller: the small closed loop the CLI and runner tests
run as a chapter's job (imported by tests/test_cli.py and tests/test_runner.py); and
:class:`Zero`, a controller that holds u = 0 (the integrator tests)."""

from __future__ import annotations

import numpy as np

from hydrobs.sim import Controller, Plant


class Osc(Plant):
    state_labels = ("q1", "v1")
    input_labels = ("tau1",)

    def deriv(self, t, x, u):
        return np.array([x[1], -4.0 * x[0] + u[0]])

    def measure(self, t, x):
        return {"q": x[:1].copy()}


class PD(Controller):
    def __init__(self, kp, dt=1e-3):
        self.kp, self.dt = kp, dt

    def reset(self, t0, y0):
        self.q_prev = float(y0["q"][0])

    def step(self, t, y):
        q = float(y["q"][0])
        v_hat = (q - self.q_prev) / self.dt
        self.q_prev = q
        return np.array([self.kp * (1.0 - q) - 2.0 * v_hat]), {"v_hat": np.array(v_hat)}

    def params(self):
        return {"kp": self.kp}


class Zero(Controller):
    """Holds one zero input at period ``dt`` (a plant's own dynamics under simulate)."""

    def __init__(self, dt):
        self.dt = dt

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return np.zeros(1), {}


#: a module constant the runner's overrides replace in the jobs (tests/test_runner.py)
KP_SCALE = 1.0
