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
    obs = ForceChannelObserver(robot, act, law=law, omega=20.0, dt=1e-3, eta=1.0, eps=1e-3)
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
    bad = ForceChannelObserver(robot, act, law="esmo", omega=20.0, dt=1e-3, eta=1.0, eps=1e-3)
    try:
        Fh_bad = _static_push(robot, act, bad, F_c, T=3.0)
        settled = bool(np.max(np.abs(Fh_bad[-500:] - F_c)) < 1.0)
    except NonFiniteError:          # the relay-like reaching phase winds up without bound
        settled = False
    assert not settled
    good = ForceChannelObserver(robot, act, law="esmo", omega=20.0, dt=1e-3, eta=5.0, eps=1e-3,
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
        ForceChannelObserver(robot, act, law="esmo", omega=1500.0, dt=1e-3)
    ok = ForceChannelObserver(robot, act, law="esmo", omega=1500.0, dt=1e-3, substeps=20)
    assert ok.spectral_radius() < 1.0
    # the ESO at 1500 rad/s and 1 kHz: |1 - w dt| = 0.5
    eso = ForceChannelObserver(robot, act, law="eso", omega=1500.0, dt=1e-3)
    assert eso.spectral_radius() == pytest.approx(0.5, abs=1e-3)  # defective: eig to ~eps^(1/3)


def test_bad_input(leg):
    robot, act = leg
    with pytest.raises(ParameterError, match="law"):
        ForceChannelObserver(robot, act, law="kalman", omega=20.0, dt=1e-3)
    with pytest.raises(ParameterError, match="omega"):
        ForceChannelObserver(robot, act, law="eso", omega=-1.0, dt=1e-3)


def test_laws_equal_the_joint_space_cores():
    """force_channel_rates / force_channel_update are the ESMO (eqs. 2.12, 4.9) and ESO cores
    of hydrobs.estimation.esmo / eso, to the bit."""
    from types import SimpleNamespace

    from hydrobs.estimation.esmo import ESMOState, esmo_deriv, esmo_step
    from hydrobs.estimation.eso import ESOParams, ESOState, eso_deriv, eso_gains, eso_step
    from hydrobs.estimation.discretization import chain_matrices
    from hydrobs.estimation.esmo_force import force_channel_rates, force_channel_update
    rng = np.random.default_rng(4)
    w, eta, eps, h = 30.0, 2.0, 1e-3, 2.5e-4
    g = eso_gains(w)
    Phi, ga, gy = chain_matrices(3, w, h, "euler")
    p_esmo = SimpleNamespace(omega=w, eta=eta, dt=h, eps=eps)     # the law's fields, unchecked
    p_eso = ESOParams(omega=w, dt=h, method="euler")
    for _ in range(10):
        x1, x2, x4, y, a = (rng.normal(0, s, 2) for s in (1.0, 0.5, 20.0, 1.0, 30.0))
        y = x1 + rng.normal(0, 1e-3, 2)
        d = force_channel_rates(0.0, x1, x2, x4, y, a, w, eta, eps, g)
        ref = esmo_deriv(ESMOState(x1, x2, x4), y, a, w, eta, eps)
        for u, v in zip(d, ref):
            assert np.array_equal(u, v)
        s = force_channel_update(0.0, x1, x2, x4, y, a, w, eta, eps, g, h, Phi, ga, gy)
        for u, v in zip(s, esmo_step(ESMOState(x1, x2, x4), y, a, p_esmo)):
            assert np.array_equal(u, v)
        d = force_channel_rates(1.0, x1, x2, x4, y, a, w, eta, eps, g)
        for u, v in zip(d, eso_deriv(ESOState(x1, x2, x4), y, a, w)):
            assert np.array_equal(u, v)
        s = force_channel_update(1.0, x1, x2, x4, y, a, w, eta, eps, g, h, Phi, ga, gy)
        for u, v in zip(s, eso_step(ESOState(x1, x2, x4), y, a, p_eso)):
            assert np.array_equal(u, v)
    # at e = 0 with eps = 0 the switching is 0 (eq. 2.13), not NaN
    z = np.zeros(2)
    d = force_channel_rates(0.0, z, z, z, z, z, w, eta, 0.0, g)
    assert np.all(d[0] == 0.0) and np.all(np.isfinite(d[1]))


def test_compiled_laws_equal_python():
    from hydrobs import _jit
    from hydrobs.estimation.discretization import chain_matrices
    from hydrobs.estimation.eso import eso_gains
    from hydrobs.estimation.esmo_force import force_channel_update
    if not _jit.jit_enabled():
        pytest.skip("numba not available or HYDROBS_JIT=0")

    @_jit.kernel(cache=False)
    def step(law, x1, x2, x4, y, a, w, eta, eps, g, h, Phi, ga, gy):
        return force_channel_update(law, x1, x2, x4, y, a, w, eta, eps, g, h, Phi, ga, gy)

    rng = np.random.default_rng(5)
    w, h = 1500.0, 5e-5
    Phi, ga, gy = chain_matrices(3, w, h, "euler")
    for law in (0.0, 1.0):
        args = (law, *(rng.normal(0, 1, 2) for _ in range(5)), w, 1.0, 1e-3, eso_gains(w), h,
                Phi, ga, gy)
        for u, v in zip(step(*args), step.py_func(*args)):
            assert np.array_equal(u, v)
