"""Chapter 4's controller rate (module docstring of ``hydrobs.scenarios.ch4``, "Discretization"):
the thesis gives none for chapter 4; its chapter 5 runs controllers at 1 kHz, the reading case 1
uses. Slow: the continuous-time reading (the controller at the 1e-4 s plant step) changes
neither the thesis's proposed controller's divergence nor ESOLCC's Table 4-3 numbers."""

from __future__ import annotations

import dataclasses

import pytest

from hydrobs.scenarios import ch4

pytestmark = pytest.mark.slow


def _at(rate_dt: float):
    return dataclasses.replace(ch4.build_case("case1m"), dt_ctrl=rate_dt)


def test_the_proposed_controller_diverges_at_the_same_time_at_10_khz():
    r = ch4.run_one(_at(ch4.DT_PLANT), "Proposed")
    assert r.status == "diverged"
    assert 7.30 < r.t[-1] < 7.45                     # 7.389 s at 1 kHz, 7.371 s at 10 kHz


def test_esolcc_tracks_the_same_at_10_khz():
    case = _at(ch4.DT_PLANT)
    m = ch4.case_metrics(case, ch4.run_one(case, "ESOLCC"))
    ref = {"p_x - p_ideal": 25.892, "p_y - p_ideal": 22.594}      # 1 kHz, max [mm]
    for sig, at_1khz in ref.items():
        got = m[sig]["1-25 s"]["max"]
        assert abs(got - at_1khz) / at_1khz < 0.01, (sig, got)
