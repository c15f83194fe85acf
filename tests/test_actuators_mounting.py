"""Mounting kinematics: HyQ triangle mounts and the excavator linkage (eq. 5.7): J_a against
finite differences over the joint ranges, the sign of the torque, and power consistency."""

from __future__ import annotations

import re

import numpy as np
import pytest

from hydrobs import ParameterError
from hydrobs.actuators import (ExcavatorLinkage, TriangleMount, excavator_linkage,
                               hyq_actuators, hyq_mounting)
from hydrobs.units import DEG, MM

# joint ranges of the HyQ hind leg (MODEL_DATA.md sec. 1)
HFE = (-70 * DEG, 50 * DEG)
KFE = (20 * DEG, 140 * DEG)


def _central(f, q, h):
    return (f(q + h) - f(q - h)) / (2 * h)


def test_hyq_jacobian_vs_finite_difference():
    m = hyq_mounting()
    for mount, (lo, hi) in ((m.hfe, HFE), (m.kfe, KFE)):
        q = np.linspace(lo, hi, 241)
        fd = _central(mount.length, q, 1e-6)
        np.testing.assert_allclose(mount.jacobian(q), fd, rtol=1e-7, atol=1e-11)
    q = np.array([-0.3, 1.1])
    fd = np.array([_central(lambda s: m.lengths([s, q[1]])[0], q[0], 1e-6),
                   _central(lambda s: m.lengths([q[0], s])[1], q[1], 1e-6)])
    np.testing.assert_allclose(m.jacobian(q), fd, rtol=1e-7)
    np.testing.assert_allclose(m.jacobian_matrix(q), np.diag(fd), rtol=1e-7, atol=1e-15)


def test_hyq_stroke_and_lever_arms_match_model_data():
    """MODEL_DATA.md: over the full joint ranges the stroke used is 1.0 to 79.2 mm; the lever
    arm |J_a| is at most b = 45 mm and about 22 mm at the ends of the ranges."""
    m = hyq_mounting()
    q1 = np.linspace(*HFE, 2001)
    q2 = np.linspace(*KFE, 2001)
    xp = np.concatenate([m.hfe.length(q1), m.kfe.length(q2)]) - 0.281
    assert xp.min() == pytest.approx(1.0 * MM, abs=0.1 * MM)
    assert xp.max() == pytest.approx(79.2 * MM, abs=0.1 * MM)
    assert np.all((xp > 0) & (xp < 80 * MM))
    for mount, q in ((m.hfe, q1), (m.kfe, q2)):
        J = np.abs(mount.jacobian(q))
        assert J.max() <= mount.b + 1e-12
        assert J.max() > 0.99 * mount.b
        assert 0.02 < J[0] < 0.025 and 0.02 < J[-1] < 0.025


def test_hyq_torque_sign():
    """tau = J_a^T F with F > 0 extending: extending the hip cylinder raises q1 (J_a,11 > 0),
    extending the knee cylinder lowers q2 (J_a,22 < 0), over the whole ranges."""
    m = hyq_mounting()
    assert np.all(m.hfe.jacobian(np.linspace(*HFE, 101)) > 0)
    assert np.all(m.kfe.jacobian(np.linspace(*KFE, 101)) < 0)
    act = hyq_actuators()
    tau = act.joint_torque([0.0, 1.4], [100.0, 100.0])
    assert tau[0] > 0 > tau[1]


def test_power_consistency_hyq():
    """tau^T q_dot = F^T c_dot with c_dot from a finite difference of c along the motion."""
    rng = np.random.default_rng(3)
    act = hyq_actuators()
    h = 1e-6
    for _ in range(200):
        q = rng.uniform([HFE[0], KFE[0]], [HFE[1], KFE[1]])
        qd = rng.uniform(-3, 3, 2)
        F = rng.uniform(-3000, 3000, 2)
        c_dot = (act.mounting.lengths(q + h * qd) - act.mounting.lengths(q - h * qd)) / (2 * h)
        tau = act.joint_torque(q, F)
        assert tau @ qd == pytest.approx(F @ c_dot, rel=1e-7, abs=1e-9)


def _excavator_grids(L, n):
    """Grids over the joint ranges of robots/urdf/mini_excavator (boom [-60, 70] deg, arm
    [-160, -15] deg, bucket [110, 260] deg) and over the other smooth branch of the bucket
    four-bar (q3 in its first interval of q3_ranges, 0.05 rad inside each end)."""
    import hydrobs
    r = hydrobs.load_robot("mini_excavator")
    lo, hi = r.q_min, r.q_max
    assert L.q3_range(lo[2])[0] <= lo[2] and hi[2] <= L.q3_range(lo[2])[1]
    a, b = L.q3_ranges()[0]
    robot_grid = [np.linspace(lo[i], hi[i], n) for i in range(3)]
    other = robot_grid[:2] + [np.linspace(a + 0.05, b - 0.05, n)]
    return robot_grid, other


def test_excavator_lengths_match_eq_5_7():
    """Eq. 5.7 written out again with numpy, as a second form."""
    L = excavator_linkage()
    a = L.alpha
    grids = _excavator_grids(L, 7)
    for q in np.concatenate([np.array(np.meshgrid(*g)).reshape(3, -1).T for g in grids]):
        c1 = np.sqrt(.22 ** 2 + .825 ** 2 - 2 * .22 * .825 * np.cos(q[0] + a[0] + a[1]))
        c2 = np.sqrt(.84 ** 2 + .24 ** 2 - 2 * .84 * .24 * np.cos(np.pi - a[2] - a[3] - q[1]))
        k3 = np.sqrt(.141 ** 2 + .128 ** 2 - 2 * .141 * .128 * np.cos(np.pi - a[4] - q[2]))
        b1 = np.arccos((.141 ** 2 + k3 ** 2 - .128 ** 2) / (2 * .141 * k3))
        b2 = np.arccos((.185 ** 2 + k3 ** 2 - .2 ** 2) / (2 * .185 * k3))
        c3 = np.sqrt(.681 ** 2 + .185 ** 2 - 2 * .681 * .185 * np.cos(a[5] - b1 - b2))
        np.testing.assert_allclose(L.lengths(q), [c1, c2, c3], rtol=1e-13)


def test_excavator_jacobian_vs_finite_difference():
    L = excavator_linkage()
    h = 1e-6
    grids = _excavator_grids(L, 9)
    for q in np.concatenate([np.array(np.meshgrid(*g)).reshape(3, -1).T for g in grids]):
        J = L.jacobian(q)
        fd = np.column_stack([(L.lengths(q + h * e) - L.lengths(q - h * e)) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9)
        assert J[0, 1] == J[0, 2] == J[1, 0] == J[1, 2] == J[2, 0] == J[2, 1] == 0.0


def test_excavator_power_consistency_and_range():
    L = excavator_linkage()
    rng = np.random.default_rng(5)
    (a1, b1), (a2, b2) = L.q3_ranges()
    al5 = L.alpha[4]
    # the kinks of the printed formula (theta3 = 0, pi) bound the two smooth intervals
    assert a1 == pytest.approx(-al5, abs=1e-2) and b2 == pytest.approx(2 * np.pi - al5, abs=1e-2)
    assert b1 < np.pi - al5 < a2
    h = 1e-6
    for lo3, hi3 in ((a1, b1), (a2, b2)):
        for _ in range(100):
            q = rng.uniform([-1.0, -2.8, lo3 + 0.05], [1.2, -0.3, hi3 - 0.05])
            qd = rng.uniform(-1, 1, 3)
            F = rng.uniform(-5e4, 5e4, 3)
            c_dot = (L.lengths(q + h * qd) - L.lengths(q - h * qd)) / (2 * h)
            tau = L.jacobian(q).T @ F
            assert tau @ qd == pytest.approx(F @ c_dot, rel=1e-6, abs=1e-6)
    # near theta3 = 0 the four-bar cannot close
    with pytest.raises(ParameterError, match="four-bar"):
        L.lengths([0.0, -1.5, np.pi - al5])
    assert np.isnan(L.q3_range(np.pi - al5)[0])
    assert L.q3_range(0.0) == (a1, b1)
    assert L.q3_range(3.0) == (a2, b2)
    assert L.q3_range(3.0 - 2 * np.pi) == pytest.approx((a2 - 2 * np.pi, b2 - 2 * np.pi))


@pytest.mark.parametrize("make, fragment", [
    (lambda: TriangleMount(a=321.9, b=0.045, theta0=1.0, sign=1, c_min=0.281), "millimetres"),
    (lambda: TriangleMount(a=0.3219, b=0.045, theta0=96.0, sign=1, c_min=0.281), "degrees"),
    (lambda: TriangleMount(a=0.3219, b=0.045, theta0=1.0, sign=0, c_min=0.281), "+1 or -1"),
    (lambda: TriangleMount(a=0.045, b=0.045, theta0=1.0, sign=1, c_min=0.281), "must differ"),
    (lambda: TriangleMount(a=-0.3, b=0.045, theta0=1.0, sign=1, c_min=0.281), "> 0"),
    (lambda: ExcavatorLinkage(220, 840, 681, 825, 240, 185, 141, 128, 200,
                              (1.05, 0.27, 0.6, 2.67, 1.66, 2.86)), "millimetres"),
    (lambda: ExcavatorLinkage(.22, .84, .681, .825, .24, .185, .141, .128, .2,
                              (1.05, 0.27, 0.6)), "6 angles"),
])
def test_bad_mounting_parameters(make, fragment):
    with pytest.raises(ParameterError, match=re.escape(fragment)):
        make()
