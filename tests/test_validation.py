"""The shared argument checks refuse what is not a real number instead of converting it."""

import math

import numpy as np
import pytest

from hydrobs._validation import (check_finite_scalar, check_nonnegative, check_positive,
                                 check_range)
from hydrobs.errors import ParameterError


@pytest.mark.parametrize("bad", [True, False, np.bool_(True), "0.1", b"1", "nan", None, [1.0]])
@pytest.mark.parametrize("check", [check_finite_scalar, check_positive, check_nonnegative])
def test_non_numbers_refused_with_their_name(check, bad):
    with pytest.raises(ParameterError, match="omega"):
        check("omega", bad)


def test_numbers_of_every_numeric_type_pass():
    for v in (2, 2.0, np.float32(2.0), np.float64(2.0), np.int64(2)):
        assert check_positive("omega", v) == 2.0
    assert check_range("x", 0.5, 0.0, 1.0) == 0.5


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_refused(bad):
    with pytest.raises(ParameterError, match="not finite"):
        check_finite_scalar("t_end", bad)


def test_range_names_the_bounds():
    with pytest.raises(ParameterError, match=r"\[0, 1\]"):
        check_range("x", 2.0, 0.0, 1.0)


@pytest.mark.parametrize("bad", ["50", b"50", True, np.bool_(False), np.array([True, False]),
                                 ["1.0", 2.0], None, [[1.0], [1.0, 2.0]], {"a": 1}])
def test_numeric_array_refuses_what_is_not_numbers(bad):
    from hydrobs._validation import numeric_array
    with pytest.raises(ParameterError, match="K_O"):
        numeric_array("K_O", bad)


def test_numeric_array_keeps_numbers():
    from hydrobs._validation import numeric_array
    assert numeric_array("x", 3).tolist() == 3.0
    assert numeric_array("x", [1, 2.5]).tolist() == [1.0, 2.5]
    a = np.arange(3.0)
    assert numeric_array("x", a) is a                       # no copy of a float array
    assert numeric_array("x", np.arange(3)).dtype == float


@pytest.mark.parametrize("bad", ["yes", 1, 0.0, None])
def test_check_flag_refuses_non_bools(bad):
    from hydrobs._validation import check_flag
    with pytest.raises(ParameterError, match="flag_name"):
        check_flag("flag_name", bad)
    assert check_flag("f", np.bool_(True)) is True


def test_one_or_each_broadcasts_one_value_and_names_a_wrong_shape():
    from hydrobs._validation import one_or_each
    from hydrobs.errors import ShapeError
    assert one_or_each("rho", 2.0, 3).tolist() == [2.0, 2.0, 2.0]
    a = np.array([1.0, 2.0])
    out = one_or_each("rho", a, 2)
    assert out.tolist() == [1.0, 2.0] and out is not a            # a new array
    with pytest.raises(ShapeError, match=r"rho has shape \(3,\).*per joint \(2,\), one for all, "
                                         r"or 'urdf'"):
        one_or_each("rho", [1.0] * 3, 2, "N m", "joint", also="or 'urdf'")
    with pytest.raises(ParameterError, match="'1'"):
        one_or_each("rho", "1", 2)
