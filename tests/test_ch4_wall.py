"""Case-2 environment through the plant: the wall force is stiffness x penetration and acts on
the leg through J^T."""

import numpy as np
import pytest

import hydrobs
from hydrobs.report.chapters import ch4 as ch4_report
from hydrobs.scenarios import ch4


@pytest.fixture(scope="module")
def setup():
    robot = hydrobs.load_robot("hyq_leg")
    act = ch4.hyq_actuators(4)
    case = ch4.build_case("case2")
    return robot, act, case, ch4.make_plant(case, robot, act)


@pytest.mark.parametrize("delta", [0.0, 1e-4, 2.5e-3, 1.2e-2])
def test_wall_force_is_stiffness_times_penetration(setup, delta):
    robot, act, case, plant = setup
    p = np.array([0.01, ch4.WALL_Y - delta])
    x = ch4.initial_state(plant, p)
    np.testing.assert_allclose(robot.task_pose(x[:2]), p, atol=1e-12)
    tr = plant.truth(0.0, x, np.zeros(2))
    np.testing.assert_allclose(tr["F_contact"], [0.0, ch4.WALL_STIFFNESS * delta], atol=1e-9)
    np.testing.assert_allclose(tr["penetration"], [delta], atol=1e-12)


def test_no_force_above_the_wall_and_force_enters_through_JT(setup):
    robot, act, case, plant = setup
    above = ch4.initial_state(plant, [0.0, ch4.WALL_Y + 1e-3])
    assert np.all(plant.truth(0.0, above, np.zeros(2))["F_contact"] == 0.0)
    delta = 4e-3
    x = ch4.initial_state(plant, [0.0, ch4.WALL_Y - delta])
    x[2:4] = [0.0, 0.0]
    free = ch4.make_plant(ch4.build_case("case1m"), robot, act)   # same leg, no wall, F_d = 0
    a_wall = plant.deriv(0.0, x, np.zeros(2))[2:4]
    a_free = free.deriv(0.0, x, np.zeros(2))[2:4]
    q = x[:2]
    expected = np.linalg.solve(robot.M(q), robot.task_jacobian(q).T @ [0.0, 1e4 * delta])
    np.testing.assert_allclose(a_wall - a_free, expected, rtol=1e-9)


def test_reference_reaches_the_wall_at_4s():
    case = ch4.build_case("case2")
    assert case.meta["reference_reaches_wall_at"] == pytest.approx(4.0)
    ref = case.reference
    assert ref(1.0)[0][1] == pytest.approx(-0.595)
    assert ref(4.0)[0][1] == pytest.approx(ch4.WALL_Y, abs=1e-12)
    assert ref(7.0)[0][1] == pytest.approx(-0.655)


def test_case1_as_printed_is_outside_the_workspace():
    note = ch4_report._case1_reach_note()
    assert note["norm_p_c_m"] > note["reach_m"] > note["reach_at_knee_limit_m"]
    mirrored = np.array(ch4.P_D) - np.array(ch4.CASE1_FORCE) / 100.0
    assert np.linalg.norm(mirrored) < note["reach_at_knee_limit_m"]
