"""The simulator's flat truth recording (plant.truth_flat + plant.truth_layout): the same
recorded truth as the per-key path, on the float and the array path; wrong lengths and
layouts are clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydrobs.errors import ShapeError
from hydrobs.sim import Controller, Plant, simulate


class Osc(Plant):
    """q_dd = -q + u, with truth {"energy" (1,), "state2" (2,), "m" (2, 2)}."""

    state_labels = ("q", "v")
    input_labels = ("u",)

    def deriv(self, t, x, u):
        return np.array([x[1], -x[0] + u[0]])

    def measure(self, t, x):
        return {"q": x[:1].copy()}

    def truth(self, t, x, u):
        q, v = float(x[0]), float(x[1])
        return {"energy": np.array([0.5 * (q * q + v * v)]), "state2": np.array([q, v]),
                "m": np.array([[q, u[0]], [math.sin(t), v * u[0]]])}


class OscFlat(Osc):
    truth_layout = (("energy", 1), ("state2", (2,)), ("m", (2, 2)))

    def truth_flat(self, t, x, u):
        q, v = x
        return (0.5 * (q * q + v * v), q, v, q, u[0], math.sin(t), v * u[0])


class OscFlatFloats(OscFlat):
    def deriv_floats(self, t, x, u):
        return (x[1], -x[0] + u[0])


class Kick(Controller):
    dt = 1e-3

    def reset(self, t0, y0):
        pass

    def step(self, t, y):
        return np.array([math.cos(7.0 * t) - 0.3 * y["q"][0]]), {}


@pytest.mark.parametrize("flat_cls", [OscFlat, OscFlatFloats])
def test_flat_truth_records_the_same_as_per_key_truth(flat_cls):
    ref = simulate(Osc(), Kick(), t_end=0.05, x0=[1.0, 0.0])
    res = simulate(flat_cls(), Kick(), t_end=0.05, x0=[1.0, 0.0])
    assert list(res.truth) == ["energy", "state2", "m"] == list(ref.truth)
    for k in ref.truth:
        assert res.truth[k].shape == ref.truth[k].shape
        assert res.truth[k].tobytes() == ref.truth[k].tobytes(), k
    assert res.x.tobytes() == ref.x.tobytes()
    assert res.truth["m"].shape == (50, 2, 2)


def test_flat_truth_wrong_length_or_layout_is_a_shape_error():
    class Short(OscFlat):
        def truth_flat(self, t, x, u):
            return (1.0, 2.0)

    with pytest.raises(ShapeError, match="truth_flat returned 2 values"):
        simulate(Short(), Kick(), t_end=0.01, x0=[1.0, 0.0])

    class BadLayout(OscFlat):
        truth_layout = ("energy", "m")

    with pytest.raises(ShapeError, match="truth_layout"):
        simulate(BadLayout(), Kick(), t_end=0.01, x0=[1.0, 0.0])
