"""The two thesis robots against independent closed forms, and loading of every robot.

* hyq_leg: M, C, G against the two-link planar formulas written out here from the thesis's link
  parameters (Table 3-1, MODEL_DATA.md sec. 1), foot position against the HyQ hind-leg
  kinematics, and against the HyQ URDF of example-robot-data itself (same joint-axis sense);
* mini_excavator: task_pose against eq. 5.1 written out here; M, G and C against a planar
  Lagrangian model written out here straight from Table 5-1 (thesis link frames);
* every robot of the name table loads, with its meshes resolved from the installed package.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import hydrobs
from hydrobs.robot import available_robots, example_robot_data_share

N_STATES = 200
GRAV = 9.81
RTOL = 1e-12

# --------------------------------------------------------------------------- thesis data
# Table 3-1 (masses, J_C about the joint axis, lengths) and MODEL_DATA.md sec. 1 (COM distances)
LEG = dict(m1=1.77, m2=1.48, JC1=0.0704, JC2=0.0486, l1=0.35, l2=0.35, d1=0.164, d2=0.122)
# Table 5-1 (kg, kg mm^2, mm): thesis link frames, x along the link, y counter-clockwise normal
EXC_M = (36.863, 13.138, 9.008)
EXC_JZ = (7306759.708e-6, 1178748.843e-6, 348927.380e-6)
EXC_RC = ((848.173e-3, 213.106e-3), (336.525e-3, 65.798e-3), (210.471e-3, 154.244e-3))
EXC_L = (1.692, 0.851, 0.580)


def _rel(err, ref):
    return float(np.max(np.abs(err))) / max(float(np.max(np.abs(ref))), 1e-300)


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg")


@pytest.fixture(scope="module")
def exc():
    return hydrobs.load_robot("mini_excavator")


def _leg_states(robot, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(N_STATES):
        yield robot.random_configuration(rng), rng.uniform(-5.0, 5.0, 2)


# --------------------------------------------------------------------------- hyq_leg
def leg_closed_form(q, v):
    """Two-link planar arm, relative joint angles, both about the same axis, gravity g.

    COM i at distance d_i along link i; I_i about the COM = J_Ci - m_i d_i^2 (J_C about the
    joint axis). Heights of the COMs (q = 0 straight down): z1 = -d1 cos q1,
    z2 = -l1 cos q1 - d2 cos(q1 + q2).
    """
    m1, m2, l1, d1, d2 = LEG["m1"], LEG["m2"], LEG["l1"], LEG["d1"], LEG["d2"]
    I1 = LEG["JC1"] - m1 * d1 ** 2
    I2 = LEG["JC2"] - m2 * d2 ** 2
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    M11 = I1 + m1 * d1 ** 2 + I2 + m2 * (l1 ** 2 + d2 ** 2 + 2 * l1 * d2 * c2)
    M12 = I2 + m2 * (d2 ** 2 + l1 * d2 * c2)
    M22 = I2 + m2 * d2 ** 2
    M = np.array([[M11, M12], [M12, M22]])
    h = -m2 * l1 * d2 * s2
    C = np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])
    G = GRAV * np.array([m1 * d1 * math.sin(q[0]) + m2 * (l1 * math.sin(q[0])
                                                           + d2 * math.sin(q[0] + q[1])),
                         m2 * d2 * math.sin(q[0] + q[1])])
    return M, C, G


def leg_foot(q):
    """HyQ hind-leg sense: both axes along world +y, so a positive angle swings the foot back
    (-x). Thesis plane (x forward, y up)."""
    l1, l2 = LEG["l1"], LEG["l2"]
    return np.array([-l1 * math.sin(q[0]) - l2 * math.sin(q[0] + q[1]),
                     -l1 * math.cos(q[0]) - l2 * math.cos(q[0] + q[1])])


def test_leg_M_C_G_match_two_link_closed_form(leg):
    for q, v in _leg_states(leg):
        M, C, G = leg_closed_form(q, v)
        assert _rel(leg.M(q) - M, M) <= RTOL
        assert np.max(np.abs(leg.C(q, v) - C)) <= RTOL * max(np.abs(C).max(), 1.0)
        assert _rel(leg.G(q) - G, G) <= RTOL


def test_leg_inertia_about_joint_axis_is_table_3_1(leg):
    # M22 is the lower leg's inertia about the knee axis: J_C2 of Table 3-1 at every q
    for q in ([0.0, 0.5], [-0.6, 2.0]):
        assert leg.M(q)[1, 1] == pytest.approx(LEG["JC2"], rel=1e-12)
    # the 2D inertia of each link is iyy (axis normal to the x-z motion plane)
    I = leg.model.inertias
    assert I[1].mass == pytest.approx(LEG["m1"]) and I[2].mass == pytest.approx(LEG["m2"])
    assert I[1].inertia[1, 1] == pytest.approx(LEG["JC1"] - LEG["m1"] * LEG["d1"] ** 2)
    assert I[2].inertia[1, 1] == pytest.approx(LEG["JC2"] - LEG["m2"] * LEG["d2"] ** 2)


def test_leg_foot_kinematics_and_conventions(leg):
    for q, _ in _leg_states(leg, seed=2):
        assert np.max(np.abs(leg.task_pose(q) - leg_foot(q))) <= 1e-14
    assert np.allclose(leg.task_pose([0.0, 0.0]), [0.0, -0.70], atol=1e-15)  # straight down
    deg = math.pi / 180
    assert np.allclose(leg.q_min, [-70 * deg, 20 * deg], atol=1e-12)
    assert np.allclose(leg.q_max, [50 * deg, 140 * deg], atol=1e-12)
    assert leg.joint_names == ["hfe", "kfe"]
    # the thesis references (ch. 3) lie inside the limits: q1 in [-0.7, 0.3], q2 in [0.9, 1.9]
    assert leg.q_min[0] < -0.7 and 0.3 < leg.q_max[0]
    assert leg.q_min[1] < 0.9 and 1.9 < leg.q_max[1]


def test_leg_chapter_4_foot_reference_is_reachable(leg):
    q2 = 2 * math.acos(0.595 / (LEG["l1"] + LEG["l2"]))
    q = np.array([-q2 / 2, q2])  # foot straight below the hip, positive knee
    assert np.all(q >= leg.q_min) and np.all(q <= leg.q_max)
    assert np.allclose(leg.task_pose(q), [0.0, -0.595], atol=1e-14)


def test_leg_matches_hyq_hind_leg_of_example_robot_data(leg):
    """Same joint-axis sense and link length as HyQ's right-hind HFE/KFE (HyQ's shank is 0.346 m
    to the foot centre; the thesis's l2 = 0.35 m, so the foot is compared by direction)."""
    share = example_robot_data_share()
    path = share / "example-robot-data/robots/hyq_description/robots/hyq_no_sensors.urdf"
    m = pin.buildModelFromUrdf(str(path))
    d = m.createData()
    jh, jk = m.getJointId("rh_hfe_joint"), m.getJointId("rh_kfe_joint")
    foot = m.getFrameId("rh_foot")
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = leg.random_configuration(rng)
        qh = pin.neutral(m)
        qh[m.joints[jh].idx_q], qh[m.joints[jk].idx_q] = q
        pin.framesForwardKinematics(m, d, qh)
        hip = d.oMi[jh].translation
        knee_h = d.oMi[jk].translation - hip
        foot_h = d.oMf[foot].translation - d.oMi[jk].translation
        pin.framesForwardKinematics(leg.model, leg.data, q)
        knee = leg.data.oMi[2].translation
        shank = leg.data.oMf[leg.model.getFrameId("foot")].translation - knee
        assert np.allclose(knee, knee_h, atol=1e-9)
        assert np.allclose(shank / np.linalg.norm(shank), foot_h / np.linalg.norm(foot_h),
                           atol=1e-9)


def test_leg_visual_meshes_resolve_from_installed_package(leg):
    share = example_robot_data_share()
    gm = leg.visual_model()
    meshes = [Path(g.meshPath) for g in gm.geometryObjects if g.meshPath.endswith(".dae")]
    assert sorted(p.name for p in meshes) == ["hipassembly.dae", "lowerleg.dae", "upperleg.dae"]
    for p in meshes:
        assert p.is_file() and share in p.parents
    assert leg.collision_model().ngeoms >= 3


# --------------------------------------------------------------------------- mini_excavator
def eq_5_1(q):
    L1, L2, L3 = EXC_L
    q1, q2, q3 = q
    return np.array([L1 * math.cos(q1) + L2 * math.cos(q1 + q2) + L3 * math.cos(q1 + q2 + q3),
                     L1 * math.sin(q1) + L2 * math.sin(q1 + q2) + L3 * math.sin(q1 + q2 + q3),
                     q1 + q2 + q3])


def eq_5_3(q):
    """J = dr/dq of eq. 5.1, written out."""
    L1, L2, L3 = EXC_L
    a1, a2, a3 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    s1, s2, s3 = L1 * math.sin(a1), L2 * math.sin(a2), L3 * math.sin(a3)
    c1, c2, c3 = L1 * math.cos(a1), L2 * math.cos(a2), L3 * math.cos(a3)
    return np.array([[-s1 - s2 - s3, -s2 - s3, -s3],
                     [c1 + c2 + c3, c2 + c3, c3],
                     [1.0, 1.0, 1.0]])


def excavator_lagrangian(q):
    """M(q) and G(q) of the planar serial boom-arm-bucket from Table 5-1 (thesis plane).

    Link i turns by theta_i = q1 + ... + qi; joint i sits at p_i; the COM of link i is at
    p_i + R(theta_i) r_ci (r_ci of Table 5-1, thesis link frame). M = sum m_i Jc_i^T Jc_i +
    Jz_i jw_i^T jw_i, G = g sum m_i (d y_ci / dq).
    """
    theta = np.cumsum(q)
    p = [np.zeros(2)]
    for i in range(2):
        p.append(p[-1] + EXC_L[i] * np.array([math.cos(theta[i]), math.sin(theta[i])]))
    M = np.zeros((3, 3))
    G = np.zeros(3)
    for i in range(3):
        c, s = math.cos(theta[i]), math.sin(theta[i])
        rc = np.array([[c, -s], [s, c]]) @ np.array(EXC_RC[i])
        com = p[i] + rc
        Jc = np.zeros((2, 3))
        jw = np.zeros(3)
        for j in range(i + 1):
            r = com - p[j]
            Jc[:, j] = [-r[1], r[0]]
            jw[j] = 1.0
        M += EXC_M[i] * Jc.T @ Jc + EXC_JZ[i] * np.outer(jw, jw)
        G += GRAV * EXC_M[i] * Jc[1]
    return M, G


def test_excavator_task_pose_is_eq_5_1(exc):
    rng = np.random.default_rng(10)
    for _ in range(N_STATES):
        q = exc.random_configuration(rng)
        assert np.max(np.abs(exc.task_pose(q) - eq_5_1(q))) <= 1e-14
        # phi is also the orientation of Pinocchio's bucket-tip frame (about world -y)
        R = exc.data.oMf[exc.model.getFrameId("bucket_tip")].rotation
        phi = math.atan2(R[2, 0], R[0, 0])
        assert math.remainder(exc.task_pose(q)[2] - phi, 2 * math.pi) == pytest.approx(0.0,
                                                                                       abs=1e-12)
        assert np.allclose(exc.task_jacobian(q), eq_5_3(q), rtol=0, atol=1e-14)


def test_excavator_task_jacobian_over_joint_ranges_finite_difference(exc):
    """J and J_dot v against central differences on a grid spanning the joint ranges."""
    h = 1e-6
    grid = np.linspace(exc.q_min, exc.q_max, 9)
    rng = np.random.default_rng(11)
    for q in grid:
        J = exc.task_jacobian(q)
        Jfd = np.column_stack([(exc.task_pose(q + h * e) - exc.task_pose(q - h * e)) / (2 * h)
                               for e in np.eye(3)])
        assert np.max(np.abs(J - Jfd)) <= 1e-8
        v = rng.uniform(-1.5, 1.5, 3)
        ref = (exc.task_jacobian(q + h * v) - exc.task_jacobian(q - h * v)) / (2 * h) @ v
        assert np.max(np.abs(exc.task_jacobian_dot_v(q, v) - ref)) <= 1e-7
        # eq. 5.2 at zero joint acceleration: r_ddot = J_dot v, J_dot from eq. 5.3 written out
        ref_53 = (eq_5_3(q + h * v) - eq_5_3(q - h * v)) / (2 * h) @ v
        assert np.max(np.abs(exc.task_jacobian_dot_v(q, v) - ref_53)) <= 1e-7


def test_excavator_M_G_C_from_table_5_1(exc):
    rng = np.random.default_rng(12)
    h = 1e-6
    for k in range(N_STATES):
        q = exc.random_configuration(rng)
        M, G = excavator_lagrangian(q)
        assert _rel(exc.M(q) - M, M) <= 1e-12
        assert _rel(exc.G(q) - G, G) <= 1e-12
        if k < 40:  # Christoffel symbols of the closed-form M by central differences
            v = rng.uniform(-1.5, 1.5, 3)
            dM = np.stack([(excavator_lagrangian(q + h * e)[0]
                            - excavator_lagrangian(q - h * e)[0]) / (2 * h) for e in np.eye(3)])
            # dM[k, i, j] = dM_ij / dq_k
            C = np.zeros((3, 3))
            for i in range(3):
                for j in range(3):
                    C[i, j] = 0.5 * sum((dM[kk, i, j] + dM[j, i, kk] - dM[i, j, kk]) * v[kk]
                                        for kk in range(3))
            assert np.max(np.abs(exc.C(q, v) - C)) <= 1e-6 * np.abs(C).max()


def test_excavator_limits_cover_chapter_5_flattening_pose(exc):
    # case 1 of 5.5.3 (phi = 60 deg, tip on y = -0.6 m): q2 = -80 deg, q1 from eq. 5.37-5.38
    L1, L2, L3 = EXC_L
    phi, theta, x0, y0 = math.radians(60), 0.0, 0.0, -0.6
    for q2deg in (-100, -80, -60, -40):
        q2 = math.radians(q2deg)
        g1 = math.atan2(L2 * math.sin(q2) * math.sin(theta) + (L1 + L2 * math.cos(q2))
                        * math.cos(theta), (L1 + L2 * math.cos(q2)) * math.sin(theta)
                        - L2 * math.sin(q2) * math.cos(theta))
        g = math.acos(((L3 * math.sin(phi) - y0) * math.cos(theta) - (L3 * math.cos(phi) - x0)
                       * math.sin(theta)) / math.sqrt(L1 ** 2 + L2 ** 2 + 2 * L1 * L2
                                                      * math.cos(q2)))
        q1 = g - g1
        q = np.array([q1, q2, phi - q1 - q2])
        assert np.all(q >= exc.q_min) and np.all(q <= exc.q_max), np.degrees(q)
        assert exc.task_pose(q)[1] == pytest.approx(y0, abs=1e-12)


def test_excavator_external_moment_enters_as_jacobian_transpose(exc):
    """A pure moment Mz at the tip is a torque Mz on every joint (J's phi row is [1, 1, 1])."""
    q = np.array([0.2, -1.5, 2.5])
    v = np.zeros(3)
    tau = exc.G(q)
    qdd = exc.forward_dynamics(q, v, tau, f_ext=[0.0, 0.0, 300.0])
    assert np.allclose(exc.M(q) @ qdd, [300.0, 300.0, 300.0], rtol=1e-12)


# --------------------------------------------------------------------------- loading
def test_name_table_robots_load_with_meshes():
    from hydrobs._urdf_checks import load_urdf_description
    names = available_robots()
    assert {"hyq_leg", "mini_excavator", "ur5", "panda"} <= set(names)
    share = example_robot_data_share()
    rng = np.random.default_rng(0)
    for name in names:
        r = hydrobs.load_robot(name)
        q = r.random_configuration(rng)
        np.linalg.cholesky(r.M(q))
        assert r.task_pose(q).shape == (r.task_dim,)
        assert r.task_jacobian(q).shape == (r.task_dim, r.nv)
        # every package:// mesh resolves in the installed example-robot-data (cheap: no loading)
        for link in load_urdf_description(r.urdf_path).links:
            for vis in link.visuals:
                mesh = vis.geometry.mesh
                if mesh is not None and mesh.filename.startswith("package://"):
                    assert (share / mesh.filename[len("package://"):]).is_file(), (name, mesh)
    # and Pinocchio builds the visual model of one of them with those package dirs
    gm = hydrobs.load_robot("ur5").visual_model()
    assert gm.ngeoms >= 6 and all(Path(g.meshPath).is_file() for g in gm.geometryObjects)


def test_example_robot_data_found_at_run_time():
    share = example_robot_data_share()
    assert (share / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf").is_file()
    ur5 = hydrobs.load_robot("ur5")
    assert ur5.nv == 6 and ur5.task_frame == "tool0" and str(share) in ur5.package_dirs
    panda = hydrobs.load_robot("panda")
    assert panda.nv == 9 and panda.task_dim == 3


def test_load_by_path_and_copy_is_independent(leg):
    r = hydrobs.load_robot(leg.urdf_path)
    assert r.nv == 2 and r.task_frame == "foot" and r.task_dim == 3  # generic: 3-D position
    r2 = hydrobs.load_robot(str(leg.urdf_path), task_frame="upper_leg")
    assert r2.task_frame == "upper_leg"
    c = leg.copy()
    assert c.data is not leg.data and c.model is not leg.model
    q = np.array([0.1, 1.0])
    assert np.array_equal(c.M(q), leg.M(q)) and c.task_dim == 2
    c.model.inertias[2].mass = 3.0
    assert leg.model.inertias[2].mass == pytest.approx(1.48)
    with pytest.raises(ValueError):
        leg.q_min[0] = 0.0  # limits are read-only


def test_import_hydrobs_stays_light():
    import subprocess
    import sys
    code = ("import sys, hydrobs; r = hydrobs.load_robot('hyq_leg'); "
            "bad = [m for m in ('matplotlib', 'meshcat', 'numba') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def _readme_python_blocks() -> list[str]:
    """The ```python blocks of README.md, in order (the README is the source, not a copy)."""
    import re
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_snippet(capsys):
    """The README's examples run as written; the ten-line one prints the closed-form values."""
    blocks = _readme_python_blocks()
    assert len(blocks) >= 2, "README.md lost its examples"
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    ns_obs = {"np": np, "hydrobs": hydrobs}    # the observer example reuses the imports
    exec(compile(blocks[1], "README.md", "exec"), ns_obs)
    assert np.allclose(ns_obs["est"].tau_d_hat, ns_obs["tau_d"], rtol=0, atol=1e-9)
    out = capsys.readouterr().out
    assert "M(q) =" in out and "G(q) =" in out and "foot (x, y) =" in out
    M, C, G = leg_closed_form(ns["q"], ns["v"])
    leg = ns["leg"]
    assert np.allclose(leg.M(ns["q"]), M, rtol=1e-12) and np.allclose(leg.G(ns["q"]), G)
    assert np.allclose(leg.C(ns["q"], ns["v"]), C, atol=1e-15)
