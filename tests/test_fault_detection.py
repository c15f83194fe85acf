"""Threshold fault detection (eq. 3.33) with latch and arming."""

from __future__ import annotations

import numpy as np
import pytest

from hydrobs.estimation.fault_detection import FaultDetector, fault_switch


def test_switch_is_eq_3_33():
    rho = np.array([10.0, 5.0])
    np.testing.assert_array_equal(fault_switch([9.99, -5.0], rho), [0.0, 1.0])
    np.testing.assert_array_equal(fault_switch([-10.0, 4.9], rho), [1.0, 0.0])


def test_latch_arming_and_detection_time():
    d = FaultDetector([10.0, 10.0], t_arm=1.0)
    assert d.update(0.5, [50.0, 50.0]).tolist() == [0.0, 0.0]       # not armed yet
    assert d.update(1.0, [5.0, 50.0]).tolist() == [0.0, 1.0]
    assert d.update(1.1, [20.0, 0.0]).tolist() == [1.0, 1.0]        # latched
    assert d.update(1.2, [0.0, 0.0]).tolist() == [1.0, 1.0]
    np.testing.assert_allclose(d.t_detect, [1.1, 1.0])
    d.reset()
    assert d.s.tolist() == [0.0, 0.0] and np.all(np.isnan(d.t_detect))


def test_without_latch_it_follows_the_estimate():
    d = FaultDetector([10.0], latch=False)
    assert d.update(0.0, [20.0]).tolist() == [1.0]
    assert d.update(0.1, [2.0]).tolist() == [0.0]


@pytest.mark.parametrize("rho", [[0.0, 1.0], [-1.0, 1.0], [np.nan, 1.0]])
def test_bad_thresholds_raise(rho):
    with pytest.raises(ValueError, match="rho"):
        FaultDetector(rho)
