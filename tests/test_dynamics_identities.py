"""Rigid-body identities on the two thesis robots and UR5, at 200 random states each.

Each identity fails if the corresponding method is wrong (a transposed C, a gravity sign, a
non-symmetrized CRBA, a J^T f_ext applied with the wrong sign or Jacobian):

* M(q) symmetric positive definite;
* C(q, v) v + G(q) = nle(q, v);
* ABA: forward_dynamics(q, v, tau) = M^-1 (tau - nle) (a linear solve, not ABA again);
* rnea(q, v, forward_dynamics(q, v, tau)) = tau;
* dM/dt - 2C skew-symmetric, dM/dt by a central difference along v;
* forward_dynamics with f_ext = solve(M, tau + J^T f_ext - nle);
* J_dot v equals the central difference of J(q) along v, times v.

Tolerances, relative to the largest entry of the quantity compared (measured worst case over the
three robots in brackets): 1e-12 for the exact identities (symmetry 0, C v + G 8e-16, ABA 1.6e-15,
RNEA 6e-15; cond(M) <= 3e2 here); central differences with step 1e-6: 1e-6 for dM/dt - 2C
(1.3e-8), 1e-7 for J and J_dot v (6e-10).
"""

from __future__ import annotations

import numpy as np
import pytest

import hydrobs

N_STATES = 200
ROBOTS = ["hyq_leg", "mini_excavator", "ur5"]
EXACT_RTOL = 1e-12
FD_RTOL = 1e-6      # dM/dt by central difference
JAC_RTOL = 1e-7     # J, J_dot v by central difference
FD_STEP = 1e-6


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return hydrobs.load_robot(request.param)


def _states(robot, seed=1):
    rng = np.random.default_rng(seed)
    vmax = np.minimum(robot.v_max, 3.0)
    tmax = np.minimum(robot.tau_max, 200.0)
    for _ in range(N_STATES):
        q = robot.random_configuration(rng)
        v = rng.uniform(-vmax, vmax)
        tau = rng.uniform(-tmax, tmax)
        yield q, v, tau


def _rel(err, ref):
    return float(np.max(np.abs(err))) / max(float(np.max(np.abs(ref))), 1e-300)


def test_mass_matrix_symmetric_positive_definite(robot):
    worst_sym, worst_eig = 0.0, np.inf
    for q, _, _ in _states(robot):
        M = robot.M(q)
        worst_sym = max(worst_sym, _rel(M - M.T, M))
        np.linalg.cholesky(M)  # raises LinAlgError unless positive definite
        worst_eig = min(worst_eig, np.linalg.eigvalsh(M)[0])
    assert worst_sym <= EXACT_RTOL
    assert worst_eig > 0.0


def test_coriolis_times_v_plus_gravity_is_nle(robot):
    for q, v, _ in _states(robot):
        nle = robot.nle(q, v)
        lhs = robot.C(q, v) @ v + robot.G(q)
        assert _rel(lhs - nle, nle) <= EXACT_RTOL


def test_aba_is_linear_solve_with_M(robot):
    for q, v, tau in _states(robot):
        qdd = robot.forward_dynamics(q, v, tau)
        ref = np.linalg.solve(robot.M(q), tau - robot.nle(q, v))
        assert _rel(qdd - ref, ref) <= EXACT_RTOL


def test_rnea_inverts_aba(robot):
    for q, v, tau in _states(robot):
        back = robot.rnea(q, v, robot.forward_dynamics(q, v, tau))
        assert _rel(back - tau, tau) <= EXACT_RTOL


def test_mdot_minus_2c_is_skew_symmetric(robot):
    h = FD_STEP
    largest_dM = 0.0
    for q, v, _ in _states(robot):
        dM = (robot.M(q + h * v) - robot.M(q - h * v)) / (2 * h)
        C = robot.C(q, v)
        N = dM - 2 * C
        scale = max(np.abs(dM).max(), np.abs(C).max())
        assert np.max(np.abs(N + N.T)) <= FD_RTOL * scale
        largest_dM = max(largest_dM, np.abs(dM).max())
    # not vacuous: dM/dt is far from zero on these states (a C with the wrong transpose fails)
    assert largest_dM > 1e-2


def test_forward_dynamics_with_task_force(robot):
    rng = np.random.default_rng(7)
    for q, v, tau in _states(robot, seed=3):
        f = rng.normal(0.0, 50.0, robot.task_dim)
        J = robot.task_jacobian(q)
        qdd = robot.forward_dynamics(q, v, tau, f_ext=f)
        ref = np.linalg.solve(robot.M(q), tau + J.T @ f - robot.nle(q, v))
        assert _rel(qdd - ref, ref) <= EXACT_RTOL


def test_task_jacobian_matches_finite_difference(robot):
    h = FD_STEP
    for q, _, _ in _states(robot, seed=5):
        J = robot.task_jacobian(q)
        Jfd = np.column_stack([(robot.task_pose(q + h * e) - robot.task_pose(q - h * e)) / (2 * h)
                               for e in np.eye(robot.nv)])
        assert _rel(J - Jfd, J) <= JAC_RTOL


def test_task_jacobian_dot_v_matches_finite_difference(robot):
    h = FD_STEP
    for q, v, _ in _states(robot, seed=6):
        jdv = robot.task_jacobian_dot_v(q, v)
        dJ = (robot.task_jacobian(q + h * v) - robot.task_jacobian(q - h * v)) / (2 * h)
        ref = dJ @ v
        assert np.max(np.abs(jdv - ref)) <= JAC_RTOL * max(np.abs(ref).max(), 1.0)


def test_frame_jacobian_matches_finite_difference_of_frame_position(robot):
    h = FD_STEP
    for q, _, _ in list(_states(robot, seed=8))[:50]:
        J = robot.frame_jacobian(q, robot.task_frame)
        Jfd = np.column_stack([(robot.frame_position(q + h * e, robot.task_frame)
                                - robot.frame_position(q - h * e, robot.task_frame)) / (2 * h)
                               for e in np.eye(robot.nv)])
        assert _rel(J[:3] - Jfd, J[:3]) <= JAC_RTOL
