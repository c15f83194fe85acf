"""The excavator linkage laws of eq. 5.7 (actuators/excavator_laws.py): values against a
second (numpy) form of the printed equations, J_a against finite differences, the compiled
laws against their Python form, and the four-bar's range."""

import math

import numpy as np
import pytest

from hydrobs import _jit
from hydrobs.actuators.excavator_laws import (ExcavatorLinkage, ExcavatorLinkageParams,
                                                 arm_cylinder, boom_cylinder, bucket_cylinder,
                                                 linkage_jacobian_diagonal, linkage_lengths)
from hydrobs.errors import ParameterError

MM = 1e-3
TABLE_5_2 = dict(a1=220 * MM, a2=840 * MM, a3=681 * MM, b1=825 * MM, b2=240 * MM, b3=185 * MM,
                 d3=141 * MM, e3=128 * MM, f3=200 * MM, alpha=(1.05, 0.27, 0.6, 2.67, 1.66, 2.86))


@pytest.fixture(scope="module")
def link():
    return ExcavatorLinkage(**TABLE_5_2)


def _grid(link, n=9):
    """Joint angles inside the smooth ranges (both bucket intervals)."""
    (a1, b1), (a2, b2) = link.q3_ranges()
    q3 = np.concatenate([np.linspace(a1 + 0.05, b1 - 0.05, n), np.linspace(a2 + 0.05, b2 - 0.05, n)])
    g = np.meshgrid(np.linspace(-1.0, 1.2, n), np.linspace(-2.8, -0.3, n), q3)
    return np.array(g).reshape(3, -1).T


def _numpy_form(q, p):
    """Eq. 5.7 and its chain-rule derivative, vectorised with numpy (the second form)."""
    al = p["alpha"]
    th1 = q[:, 0] + al[0] + al[1]
    c1 = np.sqrt(p["a1"] ** 2 + p["b1"] ** 2 - 2 * p["a1"] * p["b1"] * np.cos(th1))
    j1 = p["a1"] * p["b1"] * np.sin(th1) / c1
    th2 = np.pi - al[2] - al[3] - q[:, 1]
    c2 = np.sqrt(p["a2"] ** 2 + p["b2"] ** 2 - 2 * p["a2"] * p["b2"] * np.cos(th2))
    j2 = -p["a2"] * p["b2"] * np.sin(th2) / c2
    d3, e3, f3, a3, b3 = p["d3"], p["e3"], p["f3"], p["a3"], p["b3"]
    th3 = np.pi - al[4] - q[:, 2]
    k3 = np.sqrt(d3 ** 2 + e3 ** 2 - 2 * d3 * e3 * np.cos(th3))
    X1 = (d3 ** 2 + k3 ** 2 - e3 ** 2) / (2 * d3 * k3)
    X2 = (b3 ** 2 + k3 ** 2 - f3 ** 2) / (2 * b3 * k3)
    phi = al[5] - np.arccos(X1) - np.arccos(X2)
    c3 = np.sqrt(a3 ** 2 + b3 ** 2 - 2 * a3 * b3 * np.cos(phi))
    dk3 = -d3 * e3 * np.sin(th3) / k3
    db1 = -((k3 ** 2 - d3 ** 2 + e3 ** 2) / (2 * d3 * k3 ** 2)) / np.sqrt(1 - X1 ** 2)
    db2 = -((k3 ** 2 - b3 ** 2 + f3 ** 2) / (2 * b3 * k3 ** 2)) / np.sqrt(1 - X2 ** 2)
    j3 = a3 * b3 * np.sin(phi) * (-(db1 + db2) * dk3) / c3
    return np.column_stack([c1, c2, c3]), np.column_stack([j1, j2, j3])


def test_laws_match_the_numpy_form_of_eq_5_7(link):
    q = _grid(link)
    c_ref, j_ref = _numpy_form(q, TABLE_5_2)
    p = link.params
    c = np.array([linkage_lengths(p, *row) for row in q])
    j = np.array([linkage_jacobian_diagonal(p, *row) for row in q])
    np.testing.assert_allclose(c, c_ref, rtol=1e-13)
    np.testing.assert_allclose(j, j_ref, rtol=1e-10, atol=1e-14)
    # the class's array API is the same laws
    for row in q[::17]:
        assert np.array_equal(link.lengths(row), [boom_cylinder(p, row[0])[0],
                                                  arm_cylinder(p, row[1])[0],
                                                  bucket_cylinder(p, row[2])[0]])
        assert np.array_equal(np.diag(link.jacobian(row)), link.jacobian_diagonal(row))


def test_jacobian_is_the_derivative_of_the_lengths(link):
    h = 1e-6
    p = link.params
    for row in _grid(link, 7):
        J = np.array(linkage_jacobian_diagonal(p, *row))
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            fd = (np.array(linkage_lengths(p, *(row + e)))
                  - np.array(linkage_lengths(p, *(row - e)))) / (2 * h)
            assert fd[i] == pytest.approx(J[i], rel=1e-6, abs=1e-9)
            assert np.all(np.delete(fd, i) == 0.0)      # c_i depends on q_i only


def test_record_of_any_linkage_object(link):
    rec = ExcavatorLinkageParams.from_linkage(link)
    assert rec == link.params
    assert rec.alpha6 == TABLE_5_2["alpha"][5] and rec.f3 == TABLE_5_2["f3"]


def test_four_bar_outside_its_range(link):
    al5 = link.alpha[4]
    q3_bad = math.pi - al5                     # theta3 = 0: the b3-k3-f3 triangle cannot close
    c3, j3 = bucket_cylinder(link.params, q3_bad)
    assert math.isnan(c3) and math.isnan(j3)
    with pytest.raises(ParameterError, match="four-bar"):
        link.lengths([0.0, -1.5, q3_bad])
    with pytest.raises(ParameterError, match="millimetres"):
        ExcavatorLinkage(**dict(TABLE_5_2, a1=220.0))
    with pytest.raises(ParameterError, match="6 angles"):
        ExcavatorLinkage(**dict(TABLE_5_2, alpha=(1.0, 2.0)))


@pytest.mark.skipif(not _jit.jit_enabled(), reason="numba not available or HYDROBS_JIT=0")
def test_compiled_laws_equal_their_python_form(link):
    @_jit.kernel(cache=False)
    def both(P, q1, q2, q3, out):
        p = ExcavatorLinkageParams(P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8], P[9],
                                   P[10], P[11], P[12], P[13], P[14])
        c = linkage_lengths(p, q1, q2, q3)
        j = linkage_jacobian_diagonal(p, q1, q2, q3)
        for i in range(3):
            out[i] = c[i]
            out[3 + i] = j[i]

    P = np.array(tuple(link.params))
    for row in _grid(link, 5):
        a, b = np.empty(6), np.empty(6)
        both(P, *row, a)
        both.py_func(P, *row, b)
        assert np.array_equal(a, b)
