"""Chapter 3 scenario: the thesis tables as transcribed, the reading of the matched
disturbance, tracking with everything off, detection + identification on a short faulty run,
and a short-horizon regression of the metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.scenarios import ch3


@pytest.fixture(scope="module")
def robot():
    return hydrobs.load_robot("hyq_leg")


def test_thesis_sigma_is_the_std_of_the_absolute_error():
    """Every row of Tables 3-4..3-6 satisfies RMSE^2 = mu^2 + sigma^2 to the printed digits:
    sigma is the std of |e| (this fixes our "std"). Also guards the transcription."""
    for c, joints in ch3.THESIS_TABLES.items():
        for j, wins in joints.items():
            for w, v in wins.items():
                assert math.hypot(v["mean"], v["std"]) == pytest.approx(v["rmse"], abs=2.5e-4), \
                    (c, j, w)
                assert v["max"] > v["rmse"] > v["mean"] > 0


def test_thesis_tables_transcription_spot_values():
    t = ch3.THESIS_TABLES
    assert t["BC2"]["joint2"]["faulty"]["max"] == 1.8136
    assert t["FTC"]["joint1"]["healthy"]["rmse"] == 0.1490
    assert t["BCA"]["joint2"]["healthy"]["std"] == 0.1580
    assert t["BCA"]["joint1"]["faulty"]["mean"] == 0.1555


def test_matched_disturbance_reading_is_within_control_authority(robot):
    a = ch3.control_authority(robot)
    # as pressure-rate error per chamber: a few percent of what the valve delivers at 12 V
    assert max(a["ratio"]) < 0.05
    # read as a force rate in N/s it would exceed the valve's authority many times over
    assert min(a["f_as_N_per_s_ratio"]) > 5.0


def test_reference_derivatives():
    r = ch3.SinusoidalReference()
    h = 1e-6
    for t in (0.0, 0.37, 1.2):
        q, v, a, j = r(t)
        np.testing.assert_allclose(v, (r(t + h)[0] - r(t - h)[0]) / (2 * h), rtol=1e-6)
        np.testing.assert_allclose(a, (r(t + h)[1] - r(t - h)[1]) / (2 * h), rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(j, (r(t + h)[2] - r(t - h)[2]) / (2 * h), rtol=1e-6, atol=1e-6)


def test_tracks_within_0p05_deg_with_disturbances_and_faults_off(robot):
    """FTC at the thesis gains (no detection possible: huge thresholds), every disturbance and
    fault off: after the start-up transient (the reference starts at 2.1 rad/s with the leg
    at rest) the error stays below 0.05 deg."""
    plant = ch3.build_plant(robot, None, faults=False, joint_friction=False,
                            cylinder_friction=False, foot_load=False, matched=False)
    ctrl = ch3.build_controller(robot, "FTC", rho=[1e12, 1e12])
    res = ch3._simulate(plant, ctrl, 1.5)
    assert res.status == "completed"
    m = res.t >= 1.0
    err = np.degrees(np.abs(res.logs["z_1"][m]))
    assert np.max(err) < 0.05, np.max(err, axis=0)
