"""Public names of hydrobs.estimation, hydrobs.actuators and hydrobs.sim that no other test
called, each tested against numbers computed here."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hydrobs.errors import ParameterError


# ---- hydrobs.estimation: Estimate, JointObserver ------------------------------------------
class _FakeRobot:
    """nq = nv = 2, M = diag(2, 4), forward dynamics a = M^-1 (tau - v)."""

    nq = nv = 2
    name = "fake"

    def M(self, q):
        return np.diag([2.0, 4.0]) * (1.0 + 0.0 * q[0])

    def forward_dynamics(self, q, v, tau):
        return (np.asarray(tau) - np.asarray(v)) / np.array([2.0, 4.0])


def test_joint_observer_base_and_estimate():
    from hydrobs.errors import HydrobsError, ObserverStateError
    from hydrobs.estimation import Estimate, JointObserver, JointObserverState

    class Hold(JointObserver):
        """x_hat follows q; d_hat = the known acceleration of the last update."""
        law = "hold"

        def _law_init(self, q0, v0, d0):
            return (q0, v0, d0)

        def _law_step(self, x, q, tau):
            return (q, x[1], self.known_acceleration(q, x[1], tau))

        def _parts(self, x):
            return x

    obs = Hold(_FakeRobot(), dt=1e-3)
    with pytest.raises(ObserverStateError, match="reset"):
        obs.update([0.0, 0.0], [0.0, 0.0])
    assert issubclass(ObserverStateError, HydrobsError) and issubclass(ObserverStateError,
                                                                       RuntimeError)
    e0 = obs.reset([0.1, 0.2])
    assert isinstance(e0, Estimate) and isinstance(obs.state, JointObserverState)
    np.testing.assert_array_equal(e0.v_hat, [0.0, 0.0])          # v0, d0 default to 0
    np.testing.assert_array_equal(e0.d_hat, [0.0, 0.0])
    obs.reset([0.1, 0.2], v0=[1.0, 2.0])
    e = obs.update([0.3, 0.4], [3.0, 6.0])
    np.testing.assert_allclose(e.q_hat, [0.3, 0.4])
    np.testing.assert_allclose(e.d_hat, [(3.0 - 1.0) / 2.0, (6.0 - 2.0) / 4.0])  # a_known
    np.testing.assert_allclose(e.tau_d_hat, [2.0 * 1.0, 4.0 * 1.0])       # M(q) d_hat
    with pytest.raises(Exception):
        e.q_hat = None                                                   # frozen record


# ---- hydrobs.estimation.leakage_identification ----------------------------------------------
def test_load_force_rate_prediction_is_eq_3_24():
    from hydrobs.estimation.leakage_identification import load_force_rate_prediction
    # z_hat = f_1 u - f_2 - f_3 C_hat
    assert load_force_rate_prediction(10.0, 3.0, 2e9, 1e-9) == pytest.approx(5.0, abs=1e-12)
    np.testing.assert_allclose(load_force_rate_prediction(np.array([1.0, 2.0]),
                                                          np.array([0.5, -1.0]),
                                                          np.array([2.0, 4.0]),
                                                          np.array([0.25, 0.5])),
                               [0.0, 1.0], atol=1e-15)


# ---- hydrobs.actuators: HyQLegMounting, check_pressure, check_leakage_coefficient -----------
def test_hyq_leg_mounting_geometry():
    from hydrobs.actuators import HyQLegMounting
    from hydrobs.actuators.presets import hyq_actuators
    mnt = hyq_actuators(3).mounting
    assert isinstance(mnt, HyQLegMounting)
    q = np.array([-0.6, 1.2])
    c = mnt.lengths(q)
    for i, m in enumerate(mnt.mounts):           # law of cosines, theta = theta0 + sign q
        th = m.theta0 + m.sign * q[i]
        assert c[i] == pytest.approx(math.sqrt(m.a ** 2 + m.b ** 2 - 2 * m.a * m.b
                                               * math.cos(th)), rel=1e-14)
    h = 1e-6
    fd = np.array([(mnt.lengths(q + h * np.eye(2)[i]) - mnt.lengths(q - h * np.eye(2)[i]))[i]
                   / (2 * h) for i in range(2)])
    np.testing.assert_allclose(mnt.jacobian(q), fd, rtol=1e-7)
    fd2 = np.array([(mnt.jacobian(q + h * np.eye(2)[i]) - mnt.jacobian(q - h * np.eye(2)[i]))[i]
                    / (2 * h) for i in range(2)])
    np.testing.assert_allclose(mnt.jacobian_derivative(q), fd2, rtol=1e-6)
    np.testing.assert_allclose(mnt.piston_positions(q), c - mnt.c_min, rtol=1e-15)
    np.testing.assert_array_equal(mnt.jacobian_matrix(q), np.diag(mnt.jacobian(q)))
    with pytest.raises(ParameterError, match="TriangleMount"):
        HyQLegMounting(hfe=mnt.hfe, kfe="knee")


def test_check_pressure_and_leakage_coefficient():
    from hydrobs.actuators.leakage import check_leakage_coefficient
    from hydrobs.actuators.valve import check_pressure
    assert check_pressure("P_s", 16e6) == 16e6
    assert check_pressure("P_s", 1e5) == 1e5 and check_pressure("P_s", 1e8) == 1e8
    with pytest.raises(ParameterError, match="bar passed as Pa"):
        check_pressure("P_s", 160.0)
    with pytest.raises(ParameterError, match="MPa passed as Pa"):
        check_pressure("P_s", 16.0 * 0.1)
    with pytest.raises(ParameterError, match="outside"):
        check_pressure("P_s", 2e8)
    assert check_leakage_coefficient("C_t", 0.0) == 0.0
    assert check_leakage_coefficient("C_t", 1e-5) == 1e-5
    with pytest.raises(ParameterError, match="plausible range"):
        check_leakage_coefficient("C_t", 2e-5)
    with pytest.raises(ParameterError):
        check_leakage_coefficient("C_t", -1e-9)


# ---- hydrobs.sim: Integrator, resolve_integrator ------------------------------------------------
def test_resolve_integrator():
    from hydrobs.sim import RK4, DormandPrince54, Integrator
    from hydrobs.sim.integrators import resolve_integrator
    assert isinstance(resolve_integrator(None), RK4)
    dp = DormandPrince54(rtol=1e-8)
    assert resolve_integrator(dp) is dp and isinstance(dp, Integrator)
    with pytest.raises(ParameterError, match="not an integrator"):
        resolve_integrator("rk4")


# ---- hydrobs.control.admittance: valve_terms is control_terms at the mount -------------------
def test_valve_terms_is_control_terms_at_the_mount():
    from hydrobs.actuators.laws import (CylinderParams, chamber_volumes, control_terms,
                                        triangle_mount, TriangleMountParams)
    from hydrobs.control.admittance import valve_terms
    # table row (admittance._hydraulic_table): a, b, theta0, sign, c_min, A1, A2, V01, V02,
    # x_ref, k, P_s, P_r, u_max, C0
    H = np.array([[0.3, 0.1, 1.0, -1.0, 0.2, 2e-4, 1e-4, 1e-5, 2e-5, 0.01, 1e-8, 16e6, 0.0,
                   0.0, 1e-12]])
    q, v, P1, P2, beta = 0.3, 0.5, 8e6, 4e6, 1e9
    f1, f2 = valve_terms(H, 0, 1.0, q, v, P1, P2, beta)
    m = TriangleMountParams(0.3, 0.1, 1.0, -1.0, 0.2)
    c, Ja, _ = triangle_mount(m, q)
    cyl = CylinderParams(2e-4, 1e-4, 1e-5, 2e-5, 0.01, 0.0, 0.0, 0.0)
    V1, V2 = chamber_volumes(cyl, c - 0.2)
    r1, r2, _ = control_terms(1.0, beta, V1, V2, 2e-4, 1e-4, Ja * v, P1, P2, 1e-8, 16e6, 0.0,
                              1e-12)
    assert (f1, f2) == (r1, r2)
    # eq. 3.11 by hand, u >= 0 ports: f1 = k (A1 beta/V1 sqrt(P_s - P1) + A2 beta/V2 sqrt(P2))
    assert f1 == pytest.approx(1e-8 * (2e-4 * beta / V1 * math.sqrt(8e6)
                                       + 1e-4 * beta / V2 * math.sqrt(4e6)), rel=1e-13)
    dP = P1 - P2
    assert f2 == pytest.approx(2e-4 * beta / V1 * (2e-4 * Ja * v + 1e-12 * dP)
                               + 1e-4 * beta / V2 * (1e-4 * Ja * v + 1e-12 * dP), rel=1e-13)
