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
