"""Shared pieces of the compiled controller ticks (control/_kernels.py): the Pinocchio
evaluator of the task-space terms against the robot's checked API, and the small solve."""

import numpy as np
import pytest

import hydrobs
from hydrobs import _jit
from hydrobs.control._kernels import (TaskTerms, gauss_solve_into, matvec, solve_square,
                                      task_coordinates)


def _robots():
    names = ["hyq_leg", "mini_excavator"]
    from hydrobs.robot import available_robots
    if "ur5" in available_robots():
        names.append("ur5")
    return names


@pytest.mark.parametrize("name", _robots())
def test_task_terms_equal_the_checked_api(name):
    robot = hydrobs.load_robot(name)
    tt = TaskTerms(robot)
    rng = np.random.default_rng(2)
    for _ in range(4):
        q = rng.uniform(-1.0, 1.0, robot.nq)
        v = rng.normal(0, 0.7, robot.nv)
        M, nle, J6, p, acc6 = tt.evaluate(q, v)
        J, r, jdv = task_coordinates(J6, p, acc6, q, tt.task_map, tt.phi0, tt.S)
        np.testing.assert_allclose(M, robot.M(q), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(nle, robot.nle(q, v), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(J, robot.task_jacobian(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(r, robot.task_pose(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(jdv, robot.task_jacobian_dot_v(q, v), rtol=0, atol=1e-12)
        J6b, pb = tt.jacobian_only(q)
        J2, r2, _ = task_coordinates(J6b, pb, acc6, q, tt.task_map, tt.phi0, tt.S)
        np.testing.assert_allclose(J2, J, rtol=0, atol=1e-14)
        np.testing.assert_allclose(r2, r, rtol=0, atol=1e-14)


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_solve_square_against_lapack(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        A = rng.normal(0, 1, (n, n))
        b = rng.normal(0, 1, n)
        np.testing.assert_allclose(solve_square(A, b), np.linalg.solve(A, b), rtol=1e-9,
                                   atol=1e-12)
    # a zero leading pivot needs the row exchange
    A = np.eye(n)[::-1] + 0.1 * np.triu(np.ones((n, n)), 1)
    A[0, 0] = 0.0
    b = np.arange(1.0, n + 1)
    np.testing.assert_allclose(A @ solve_square(A, b), b, rtol=1e-12)
    D = np.diag(rng.uniform(0.5, 2.0, n))
    if n > 2:       # elimination on a diagonal matrix is the exact division
        assert np.array_equal(solve_square(D, b), b / np.diag(D))
    else:           # the 2x2 closed form (Cramer) rounds differently
        np.testing.assert_allclose(solve_square(D, b), b / np.diag(D), rtol=1e-15)
    np.testing.assert_allclose(matvec(A, b), A @ b, rtol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_gauss_solve_against_lapack(n):
    """The elimination alone (2x2 included: the chapter-3 tick's M^-1 z_2) with partial
    pivoting; A and b are left as they were, and x may be b itself."""
    rng = np.random.default_rng(10 + n)
    for _ in range(20):
        A = rng.normal(0, 1, (n, n))
        b = rng.normal(0, 1, n)
        A0, b0 = A.copy(), b.copy()
        x = np.empty(n)
        gauss_solve_into(A, b, x)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
        assert np.array_equal(A, A0) and np.array_equal(b, b0)
        gauss_solve_into(A, b, b)
        assert np.array_equal(b, x)
    if n > 1:       # a zero leading pivot needs the row exchange
        A = np.eye(n)[::-1] + 0.1 * np.triu(np.ones((n, n)), 1)
        A[0, 0] = 0.0
        b = np.arange(1.0, n + 1)
        x = np.empty(n)
        gauss_solve_into(A, b, x)
        np.testing.assert_allclose(A @ x, b, rtol=1e-12)
    # on a diagonal matrix the elimination is the exact division, 2x2 too
    D = np.diag(rng.uniform(0.5, 2.0, n))
    b = rng.normal(0, 1, n)
    x = np.empty(n)
    gauss_solve_into(D, b, x)
    assert np.array_equal(x, b / np.diag(D))


@pytest.mark.skipif(not _jit.jit_enabled(), reason="numba not available or HYDROBS_JIT=0")
def test_compiled_equal_python():
    @_jit.kernel(cache=False)
    def both(A, b):
        return solve_square(A, b), matvec(A, b)

    @_jit.kernel(cache=False)
    def gauss(A, b):
        x = np.empty(b.shape[0])
        gauss_solve_into(A, b, x)
        return x

    rng = np.random.default_rng(9)
    for n in (2, 3, 5):
        A, b = rng.normal(0, 1, (n, n)), rng.normal(0, 1, n)
        for x, y in zip(both(A, b), both.py_func(A, b)):
            assert np.array_equal(x, y)
        assert np.array_equal(gauss(A, b), gauss.py_func(A, b))
