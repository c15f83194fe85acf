"""Chapter-4 force-channel observers (eqs. 4.7-4.9, 4.12): static push, reaching condition,
discrete stability."""

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators.presets import hyq_actuators
from hydrobs.errors import NonFiniteError, ParameterError
from hydrobs.estimation.esmo_force import ForceChannelObserver, esmo_linearized_matrix


@pytest.fixture(scope="module")
def leg():
    return hydrobs.load_robot("hyq_leg"), hyq_actuators(4)


def _static_push(robot, act, obs, F_c, T=2.0):
    """Leg at rest, the load cells reading the force that balances gravity and the push:
    J_a^T F = G - J^T F_c. Returns the F_c_hat history."""
    q = np.array([-0.5548, 1.1096])
    J = robot.task_jacobian(q)
    Ja = act.jacobian(q)
    F = (robot.G(q) - J.T @ F_c) / Ja
    obs.reset(q)
    out = []
    for _ in range(int(round(T / obs.dt))):
        out.append(obs.contact_force(q))
        obs.update(q, Ja * F)
    return np.array(out)


@pytest.mark.parametrize("law", ["esmo", "eso"])
def test_static_push_converges(leg, law):
    robot, act = leg
    F_c = np.array([-1.0, 1.0])      # small push: x4 within the ESMO's reach (see below)
    obs = ForceChannelObserver(robot, act, law, omega=20.0, dt=1e-3, eta=1.0, eps=1e-3)
    Fh = _static_push(robot, act, obs, F_c)
    np.testing.assert_allclose(Fh[-1], F_c, atol=2e-3)
    # ESO with all poles at -20: error below 0.1 % from w t = 11.2, i.e. after 0.56 s
    if law == "eso":
        k = int(0.6 / 1e-3)
        assert np.max(np.abs(Fh[k:] - F_c)) < 5e-3 * np.max(np.abs(F_c)) * 10


def test_esmo_reaching_condition_decides_convergence(leg):
    """On the sliding surface the ESMO absorbs a disturbance step only while
    |x4 step| < 2 omega eta (eq. 2.14 with ||x2_tilde|| < eta). A 10 N push on the foot is a
    knee-acceleration step of about 110 rad/s^2 > 2*20*1 = 40: the thesis's eta = 1 loses
    sliding and does not settle; eta = 5 (sub-stepped for its boundary layer) does."""
    robot, act = leg
    q = np.array([-0.5548, 1.1096])
    F_c = np.array([-10.0, 10.0])
    x4 = np.linalg.solve(robot.M(q), robot.task_jacobian(q).T @ F_c)
    assert np.max(np.abs(x4)) > 2 * 20 * 1.0 * 2
    bad = ForceChannelObserver(robot, act, "esmo", omega=20.0, dt=1e-3, eta=1.0, eps=1e-3)
    try:
        Fh_bad = _static_push(robot, act, bad, F_c, T=3.0)
        settled = bool(np.max(np.abs(Fh_bad[-500:] - F_c)) < 1.0)
    except NonFiniteError:          # the relay-like reaching phase winds up without bound
        settled = False
    assert not settled
    good = ForceChannelObserver(robot, act, "esmo", omega=20.0, dt=1e-3, eta=5.0, eps=1e-3,
                                substeps=10)
    Fh = _static_push(robot, act, good, F_c, T=3.0)
    np.testing.assert_allclose(Fh[-1], F_c, atol=1e-2)


def test_discrete_stability_of_case2_bandwidth(leg):
    robot, act = leg
    # boundary-layer linearization at omega = 1500, eta/eps = 1000: poles -793, -103 +- 1681j
    lam = np.linalg.eigvals(esmo_linearized_matrix(1500.0, 1.0, 1e-3))
    assert np.min(lam.real) == pytest.approx(-793.35, abs=0.5)
    assert np.max(lam.real) == pytest.approx(-103.3, abs=0.5)
    # Euler at 1 kHz is unstable (rho ~ 1.9) and rejected; 20 sub-steps are stable
    with pytest.raises(ParameterError, match="unstable"):
        ForceChannelObserver(robot, act, "esmo", omega=1500.0, dt=1e-3)
    ok = ForceChannelObserver(robot, act, "esmo", omega=1500.0, dt=1e-3, substeps=20)
    assert ok.spectral_radius() < 1.0
    # the ESO at 1500 rad/s and 1 kHz: |1 - w dt| = 0.5
    eso = ForceChannelObserver(robot, act, "eso", omega=1500.0, dt=1e-3)
    assert eso.spectral_radius() == pytest.approx(0.5, abs=1e-3)  # defective: eig to ~eps^(1/3)


def test_bad_input(leg):
    robot, act = leg
    with pytest.raises(ParameterError, match="law"):
        ForceChannelObserver(robot, act, "kalman", omega=20.0, dt=1e-3)
    with pytest.raises(ParameterError, match="omega"):
        ForceChannelObserver(robot, act, "eso", omega=-1.0, dt=1e-3)
