"""The force-driven excavator plant (eqs. 5.4-5.9)."""

import numpy as np
import pytest

import hydrobs
from hydrobs.actuators import presets
from hydrobs.errors import ParameterError
from hydrobs.plants.excavator import ForceDrivenExcavator
from hydrobs.timesignals import Onset


@pytest.fixture(scope="module")
def parts():
    return hydrobs.load_robot("mini_excavator"), presets.excavator_linkage()


def _state(rng):
    q = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-1.9, -1.1), rng.uniform(2.3, 3.5)])
    return q, rng.normal(0, 0.4, 3)


def test_joint_torque_is_Ja_transpose_force_virtual_work(parts):
    """tau = J_a^T F: the joint power tau . v equals the cylinder power F . c_dot, and
    c_dot = J_a v is the finite-difference rate of the cylinder lengths."""
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, damping=(0.0, 0.0, 0.0))
    rng = np.random.default_rng(1)
    for _ in range(4):
        q, v = _state(rng)
        u = rng.normal(0, 1e4, 3)
        qdd = plant.deriv(0.0, np.concatenate((q, v)), u)[3:]
        tau = robot.rnea(q, v, qdd)                       # the torque the ABA saw
        c_dot = linkage.jacobian(q) @ v
        h = 1e-7
        c_dot_fd = (linkage.lengths(q + h * v) - linkage.lengths(q - h * v)) / (2 * h)
        assert np.allclose(c_dot, c_dot_fd, atol=1e-8)
        assert tau @ v == pytest.approx(u @ c_dot, rel=1e-9)
        assert np.allclose(tau, linkage.jacobian(q).T @ u, atol=1e-6)


def test_dynamics_with_damping_and_tip_load(parts):
    """M qdd + C v + G + tau_f = J_a^T u with tau_f = J^T F_d + J_a^T D J_a v (5.9)."""
    robot, linkage = parts
    load = Onset((-300.0, -100.0, -300.0), t_on=1.0)
    plant = ForceDrivenExcavator(robot, linkage, damping=(500.0, 800.0, 1000.0), load=load)
    rng = np.random.default_rng(2)
    q, v = _state(rng)
    u = rng.normal(0, 1e4, 3)
    J_a = linkage.jacobian(q)
    for t in (0.5, 1.5):
        qdd = plant.deriv(t, np.concatenate((q, v)), u)[3:]
        tau_f = plant.lumped_disturbance(t, q, v)
        assert np.allclose(robot.M(q) @ qdd + robot.nle(q, v) + tau_f, J_a.T @ u, atol=1e-6)
        tr = plant.truth(t, np.concatenate((q, v)), u)
        assert np.allclose(tr["tau_f"], tau_f)
        assert np.allclose(tr["x_e3"], -np.linalg.solve(robot.M(q), tau_f))
        assert np.allclose(tr["F"], u - np.array([500.0, 800.0, 1000.0]) * (J_a @ v))
    # the load of (5.4) is the opposite of the force the environment applies (f_ext = -F_d)
    qdd_ref = robot.forward_dynamics(q, v, J_a.T @ (u - np.array([500., 800., 1000.]) * (J_a @ v)),
                                     f_ext=-np.array(load.amplitude))
    assert np.allclose(plant.deriv(1.5, np.concatenate((q, v)), u)[3:], qdd_ref, atol=1e-9)
    assert not np.allclose(plant.deriv(0.5, np.concatenate((q, v)), u)[3:], qdd_ref)


def test_saturation_at_table_limits_is_counted(parts):
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, force_limits=presets.EXCAVATOR_FORCE_LIMITS)
    u, n = plant.saturate(np.array([60e3, -49e3, -45e3]))
    assert n == 2
    assert np.array_equal(u, [50e3, -49e3, -40e3])
    u, n = plant.saturate(np.array([1.0, 2.0, 3.0]))
    assert n == 0


def test_bad_parameters(parts):
    robot, linkage = parts
    with pytest.raises(ParameterError):
        ForceDrivenExcavator(robot, linkage, damping=(-1.0, 0.0, 0.0))
    with pytest.raises(ParameterError):
        ForceDrivenExcavator(robot, linkage, force_limits=(0.0, 1.0, 1.0))
    with pytest.raises(ParameterError, match="3 joints"):
        ForceDrivenExcavator(hydrobs.load_robot("hyq_leg"), linkage)


# ------------------------------------------------------------------ the float path and kernels
def test_deriv_floats_is_deriv_and_the_printed_law(parts):
    """deriv_floats (the simulator's float path) = deriv (arrays) to the bit, and both equal
    ABA on tau = J_a^T (u - D J_a v) - J^T F_d built from the linkage's array API."""
    import pinocchio as pin
    robot, linkage = parts
    load = Onset((-300.0, -100.0, -300.0), t_on=1.0)
    plant = ForceDrivenExcavator(robot, linkage, damping=(500.0, 800.0, 1000.0), load=load)
    rng = np.random.default_rng(7)
    data = robot.model.createData()
    for t in (0.5, 1.5):
        for _ in range(5):
            q, v = _state(rng)
            u = rng.normal(0, 1e4, 3)
            x = np.concatenate((q, v))
            xf = plant.deriv_floats(t, x.tolist(), tuple(u.tolist()))
            xa = plant.deriv(t, x, u)
            assert np.array_equal(np.array(xf), xa)
            J_a = linkage.jacobian(q)
            tau = J_a.T @ (u - plant.damping * (J_a @ v))
            if t >= load.t_on:
                tau = tau - robot.task_jacobian(q).T @ np.array(load.amplitude)
            np.testing.assert_allclose(xa[3:], pin.aba(robot.model, data, q, v, tau),
                                       rtol=1e-12, atol=1e-9)
            assert np.array_equal(xa[:3], v)


def test_float_and_array_paths_simulate_alike(parts):
    """simulate() on the float path (deriv_floats) and on the array path give the same run."""
    from hydrobs.sim import Controller, simulate
    robot, linkage = parts

    class Hold(Controller):
        dt = 1e-3

        def reset(self, t0, y0):
            pass

        def step(self, t, y):
            return np.array([2e4 * np.cos(5 * t), 4e3, -2e3]), {}

    plant = ForceDrivenExcavator(robot, linkage, load=Onset((-300.0, -100.0, -300.0), t_on=0.02))
    x0 = np.array([0.1, -1.5, 2.8, 0.0, 0.0, 0.0])
    a = simulate(plant, Hold(), t_end=0.05, x0=x0, use_floats=True)
    b = simulate(plant, Hold(), t_end=0.05, x0=x0, use_floats=False)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.x_final, b.x_final)
    assert not np.allclose(a.x_final, x0)
    for k in a.truth:
        assert np.array_equal(a.truth[k], b.truth[k]), k


def test_truth_is_consistent_with_the_plant(parts):
    """truth (and its flat row) against the array forms: tau_f of (5.9), x_e3 = -M^-1 tau_f,
    F of (5.8), r, c, and F_ext = -F_d."""
    robot, linkage = parts
    load = Onset((-150.0, -100.0, -300.0), t_on=1.0)
    plant = ForceDrivenExcavator(robot, linkage, damping=(500.0, 800.0, 1000.0), load=load)
    rng = np.random.default_rng(9)
    for t in (0.5, 1.5):
        q, v = _state(rng)
        u = rng.normal(0, 1e4, 3)
        x = np.concatenate((q, v))
        tr = plant.truth(t, x, u)
        row = plant.truth_flat(t, x.tolist(), tuple(u.tolist()))
        assert np.array_equal(np.concatenate([tr[k] for k, _ in plant.truth_layout]), row)
        tau_f = plant.lumped_disturbance(t, q, v)
        np.testing.assert_allclose(tr["tau_f"], tau_f, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(tr["x_e3"], -np.linalg.solve(robot.M(q), tau_f), rtol=1e-9,
                                   atol=1e-9)
        np.testing.assert_allclose(tr["F"], plant.cylinder_forces(q, v, u), rtol=1e-15)
        np.testing.assert_allclose(tr["r"], robot.task_pose(q), rtol=0, atol=1e-13)
        np.testing.assert_allclose(tr["c"], linkage.lengths(q), rtol=0, atol=1e-15)
        assert np.array_equal(tr["F_ext"], -tr["F_d"])
        assert np.array_equal(tr["F_d"], load(t))


def test_copies_rebuild_the_hot_path(parts):
    import copy
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, load=Onset((-300.0, -100.0, -300.0), t_on=0.0))
    twin = copy.deepcopy(plant)
    x = [0.1, -1.5, 2.8, 0.3, -0.2, 0.1]
    u = (1e4, -2e3, 3e3)
    assert twin.deriv_floats(1.0, x, u) == plant.deriv_floats(1.0, x, u)
    assert twin._data is not plant._data


def test_kernels_compiled_equal_python(parts):
    """The plant's kernels compiled and as their Python form (py_func) give the same bits."""
    from hydrobs import _jit
    from hydrobs.plants import excavator as ex
    if not _jit.jit_enabled():
        pytest.skip("numba not available or HYDROBS_JIT=0")
    robot, linkage = parts
    plant = ForceDrivenExcavator(robot, linkage, load=Onset((-300.0, -100.0, -300.0), t_on=0.0))
    rng = np.random.default_rng(3)
    import pinocchio as pin
    for _ in range(5):
        q, v = _state(rng)
        u = rng.normal(0, 1e4, 3)
        K1, K2 = np.zeros(9), np.zeros(9)
        ex._aba_inputs(plant._P, *q, *v, *u, K1)
        ex._aba_inputs.py_func(plant._P, *q, *v, *u, K2)
        J = pin.computeFrameJacobian(robot.model, robot.model.createData(), q, plant._fid,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        ex._subtract_tip_load(J, -300.0, -100.0, -300.0, K1)
        ex._subtract_tip_load.py_func(J, -300.0, -100.0, -300.0, K2)
        assert np.array_equal(K1, K2)
        Minv = np.linalg.inv(robot.M(q))
        p = np.array([1.0, 0.0, -0.5])
        o1, o2 = np.zeros(24), np.zeros(24)
        args = (plant._P, *q, *v, *u, -300.0, -100.0, -300.0, Minv, J, p, 0.0, 1.0, 1.0, 1.0)
        ex._truth_row(*args, o1)
        ex._truth_row.py_func(*args, o2)
        assert np.array_equal(o1, o2)
