"""The readings of chapter 3's printed matched disturbance (ch3.MATCHED_READINGS): each puts
f = A_1 w_1 - A_2 w_2 where its formula says, the default is the reproduction's, a typo is
refused with the choices, and the sweep's ``matched_reading`` reaches the plant; (slow) the
controller-rate reading: at chapter 5's 1 kHz the sampling alone exceeds the thesis's knee
error."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.errors import ParameterError
from hydrobs.scenarios import ch3


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def _s(t):
    return 3.75e7 * math.sin(2 * math.pi * t / 3) + 1.25e7 * math.sin(4 * math.pi * t / 3)


@pytest.mark.parametrize("reading, f_of", [
    ("same_sign", lambda A1, A2, s: (A1 - A2) * s),
    ("opposite_sign", lambda A1, A2, s: (A1 + A2) * s),
    ("chamber1", lambda A1, A2, s: A1 * s),
    ("load_force_rate", lambda A1, A2, s: s + 0.0 * A1),
])
def test_each_reading_puts_the_printed_signal_where_its_formula_says(robot, reading, f_of):
    plant = ch3.build_plant(robot, None, faults=False, matched_reading=reading)
    act = plant.actuators
    x = plant.static_state([-0.2, 1.4])
    for t in (0.1, 0.37, 1.9):
        f_w = plant.truth(t, x, np.zeros(2))["f_w"]
        np.testing.assert_allclose(f_w, f_of(act.A1, act.A2, _s(t)), rtol=1e-12)


def test_the_default_reading_is_same_sign_in_the_plant_and_the_sweep(robot):
    from hydrobs.sweep import BUILDERS
    assert ch3.MATCHED_READING == "same_sign"
    a = ch3.build_plant(robot, None, faults=False)
    b = ch3.build_plant(robot, None, faults=False, matched_reading="same_sign")
    assert a.params()["matched_disturbance"] == b.params()["matched_disturbance"]
    assert a.params()["matched_disturbance"]["w2_gain"] == [1.0, 1.0]
    assert BUILDERS["ch3"].params()["matched_reading"].default == "same_sign"


@pytest.mark.parametrize("reading", ["same_sign", "opposite_sign", "chamber1"])
def test_control_authority_follows_the_reading(robot, reading):
    a = ch3.control_authority(robot, reading)
    act = ch3.build_plant(robot, None, faults=False, matched_reading=reading).actuators
    g = {"same_sign": act.A1 - act.A2, "opposite_sign": act.A1 + act.A2,
         "chamber1": act.A1}[reading]
    np.testing.assert_allclose(a["f_peak_N_per_s"], np.abs(g) * a["w_peak_Pa_per_s"],
                               rtol=1e-12)


def test_an_unknown_reading_is_refused_with_the_choices(robot):
    with pytest.raises(ParameterError, match="opposite_sign"):
        ch3.build_plant(robot, None, matched_reading="opposite")


def test_the_sweep_reading_reaches_the_plant():
    from hydrobs.sweep import BUILDERS
    b = BUILDERS["ch3"]
    p = b.full_params({"controller": "BC2", "matched_reading": "opposite_sign"})
    b.check(p)
    setup = b.make(p, 0, None)
    assert setup.plant.params()["matched_disturbance"]["w2_gain"] == [-1.0, -1.0]
    from hydrobs.sweep import SpecError
    from hydrobs.sweep.params import check_value
    with pytest.raises(SpecError, match="opposite_sign"):
        check_value("matched_reading", b.params()["matched_reading"], "sideways")


@pytest.mark.slow
def test_at_1_khz_the_sampling_alone_exceeds_the_thesis_knee_error(robot):
    """The controller-rate reading (module docstring, "Sampling"): with every disturbance,
    friction and fault off, BC2 at chapter 5's 1 kHz tracks the knee worse than Table 3-6's
    whole healthy RMSE with every disturbance on; at the default 10 kHz it tracks 100x
    better."""
    rmse = {}
    for dt in (ch3.DT_CTRL, 1e-3):
        plant = ch3.build_plant(robot, None, faults=False, joint_friction=False,
                                cylinder_friction=False, foot_load=False, matched=False)
        res = ch3._simulate(plant, ch3.build_controller(robot, "BC2", dt=dt), 10.0)
        e = np.degrees(res.logs["z1"][res.t >= 4.0])
        rmse[dt] = np.sqrt(np.mean(e ** 2, axis=0))
    np.testing.assert_allclose(rmse[1e-3], [0.07321, 0.32486], rtol=1e-3)
    thesis_knee = ch3.THESIS_TABLES["FTC"]["joint2"]["healthy"]["rmse"]       # 0.219 deg
    assert rmse[1e-3][1] > thesis_knee
    assert rmse[ch3.DT_CTRL][1] < 0.01 * thesis_knee
