"""The filtered backward difference (DCC / PD-CCC velocities) against its closed forms."""

import math

import numpy as np

from hydrobs.estimation.filtered_difference import filtered_difference_step


def test_ramp_converges_to_the_slope_with_the_exact_first_order_lag():
    dt, w, slope = 1e-3, 500.0, 0.7
    a = math.exp(-w * dt)
    v = np.zeros(1)
    q_prev = np.zeros(1)
    for k in range(1, 21):
        q = np.array([slope * k * dt])
        v = filtered_difference_step(v, q, q_prev, dt, w)
        q_prev = q
        # a constant raw difference through the exact ZOH low-pass: slope (1 - a^k)
        assert abs(v[0] - slope * (1 - a ** k)) < 1e-12


def test_infinite_bandwidth_is_the_raw_difference():
    v = filtered_difference_step(np.array([5.0]), np.array([0.3]), np.array([0.1]), 0.1, math.inf)
    assert abs(v[0] - 2.0) < 1e-15


def test_scalar_law_and_compiled_form():
    from hydrobs import _jit
    from hydrobs.estimation.filtered_difference import (filtered_difference,
                                                        filtered_difference_gain)
    dt, w = 1e-3, 500.0
    a = filtered_difference_gain(w, dt)
    assert a == math.exp(-w * dt) and filtered_difference_gain(math.inf, dt) == 0.0
    v = filtered_difference_step(np.array([0.2, -0.1]), np.array([0.31, 0.05]),
                                 np.array([0.3, 0.06]), dt, w)
    assert v[0] == a * 0.2 + (1 - a) * ((0.31 - 0.3) / dt)
    assert v[1] == filtered_difference(-0.1, 0.05, 0.06, dt, a)
    if not _jit.jit_enabled():
        return

    @_jit.kernel(cache=False)
    def f(v, q, qp, dt, a):
        return filtered_difference(v, q, qp, dt, a)

    for args in ((0.2, 0.31, 0.3, dt, a), (0.2, 0.31, 0.3, dt, 0.0)):
        assert f(*args) == f.py_func(*args)
