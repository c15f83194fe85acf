"""Trajectory generation of the surface-flattening task (eqs. 5.36-5.38) on both thesis cases."""

import math

import numpy as np
import pytest

import hydrobs
from hydrobs.control.surface_flattening import (ArmSpeedProfile, ExcavatorKinematics,
                                                SurfaceFlatteningReference, TargetSurface,
                                                boom_angle)
from hydrobs.errors import ParameterError
from hydrobs.scenarios.ch5 import ARM_Q2_START, ARM_SPEED, CASES


def _reference(case):
    return SurfaceFlatteningReference(TargetSurface(case.theta, case.x0, case.y0), case.phi,
                                      ArmSpeedProfile(ARM_Q2_START, ARM_SPEED, 1.0))


@pytest.mark.parametrize("name", sorted(CASES))
def test_tip_on_target_line_and_orientation(name):
    case = CASES[name]
    ref = _reference(case)
    s = ref.surface
    worst = 0.0
    for t in np.linspace(0.0, 5.0, 501):
        r = ref(float(t))
        worst = max(worst, abs(s.residual(r.r[0], r.r[1])))
        assert r.r[2] == pytest.approx(case.phi, abs=1e-12)
        # the reference velocity and acceleration stay along the line
        n = np.array([-math.sin(case.theta), math.cos(case.theta)])
        assert abs(n @ r.rd[:2]) < 1e-12 and abs(n @ r.rdd[:2]) < 1e-10
    assert worst < 1e-9


@pytest.mark.parametrize("name", sorted(CASES))
def test_reference_derivatives_match_finite_differences(name):
    ref = _reference(CASES[name])
    h = 1e-6
    for t in (0.3, 1.5, 3.2, 4.9):
        a, p, m = ref(t), ref(t + h), ref(t - h)
        assert np.allclose(a.qd, (p.q - m.q) / (2 * h), atol=1e-7)
        assert np.allclose(a.qdd, (p.qd - m.qd) / (2 * h), atol=1e-6)
        assert np.allclose(a.rd, (p.r - m.r) / (2 * h), atol=1e-7)
        assert np.allclose(a.rdd, (p.rd - m.rd) / (2 * h), atol=1e-6)
    # the arm-speed step at 1 s: q2 continuous, qdot_2 jumps
    assert ref(0.999).qd[1] == 0.0 and ref(1.0).qd[1] == ARM_SPEED


def test_kinematics_match_robot_model():
    robot = hydrobs.load_robot("mini_excavator")
    kin = ExcavatorKinematics()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot.q_min, robot.q_max)
        v = rng.normal(0, 0.5, 3)
        assert np.allclose(kin.pose(q), robot.task_pose(q), atol=1e-12)
        assert np.allclose(kin.jacobian(q), robot.task_jacobian(q), atol=1e-12)
        assert np.allclose(kin.jacobian_dot_v(q, v), robot.task_jacobian_dot_v(q, v), atol=1e-12)


@pytest.mark.parametrize("name", sorted(CASES))
def test_references_inside_joint_limits(name):
    robot = hydrobs.load_robot("mini_excavator")
    _reference(CASES[name]).check_range(5.0, robot.q_min, robot.q_max)


def test_unreachable_line_raises():
    with pytest.raises(ParameterError, match="cannot be reached"):
        boom_angle(-1.9, 1.0, TargetSurface(0.0, 0.0, -5.0), ExcavatorKinematics())
    with pytest.raises(ParameterError):
        SurfaceFlatteningReference(TargetSurface(0.0, 0.0, -0.6), 1.0,
                                   ArmSpeedProfile(-1.9, 0.2), branch=0)


def test_arm_profile_leaving_the_workable_linkage_range_raises():
    from hydrobs.scenarios.ch5 import build_case
    build_case("case1", t_end=0.01)                           # the documented profile is fine
    with pytest.raises(ParameterError, match="singular pose"):
        build_case("case1", arm_speed=0.3)                    # opens the arm to q2 = -41 deg
    with pytest.raises(ParameterError, match="joint limits"):
        build_case("case1", arm_speed=0.45)                   # bucket below its URDF limit


def test_compiled_reference_equals_python():
    """surface_flattening_sample compiled and in Python give the same sample, and the
    generator's __call__ is that law."""
    from hydrobs import _jit
    from hydrobs.control.surface_flattening import surface_flattening_sample
    ref = _reference(CASES["case2"])
    for t in (0.0, 0.7, 1.0, 2.2, 4.9):
        out = np.empty(18)
        surface_flattening_sample(t, *ref.law_constants(), out)
        s = ref(t)
        assert np.array_equal(out, np.concatenate((s.q, s.qd, s.qdd, s.r, s.rd, s.rdd)))
    if not _jit.jit_enabled():
        return

    @_jit.kernel(cache=False)
    def f(t, c, out):
        surface_flattening_sample(t, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8],
                                  c[9], c[10], out)

    c = np.array(ref.law_constants())
    for t in (0.3, 1.5, 4.0):
        a, b = np.empty(18), np.empty(18)
        f(t, c, a)
        f.py_func(t, c, b)
        assert np.array_equal(a, b)
