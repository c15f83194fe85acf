"""Force-driven mini excavator (chapter 5): the "true" plant of eqs. 5.4-5.9.

State ``x = [q1, q2, q3, v1, v2, v3]`` (boom, arm, bucket angles [rad] and rates [rad/s]); input
``u`` = the three hydraulic cylinder forces [N], saturated at the limits of eq. 5.39
(+-50 kN boom and arm, +-40 kN bucket) in :meth:`ForceDrivenExcavator.saturate` (counted by the
simulator). Dynamics:

    c_dot = J_a(q) v                                  (5.6, J_a from eq. 5.7)
    F     = u - D c_dot                               (5.8, D unknown to the controllers)
    tau   = J_a(q)^T F                                (5.5)
    M(q) qdd + C(q, v) v + G(q) + J(q)^T F_d(t) = tau (5.4, with G(q) for the printed G(q) q)

i.e. ``M qdd + C v + G + tau_f = J_a^T u`` with the lumped disturbance
``tau_f = J^T F_d + J_a^T D J_a v`` of (5.9). ``F_d = [F_x, F_y, M_z]`` [N, N, N m] is written as
in (5.4): a load on the left side, so the environment pushes on the bucket tip with ``-F_d``
(``f_ext = -F_d`` of :meth:`Manipulator.forward_dynamics`). It is a time signal
:class:`~hydrobs.timesignals.Onset` (the thesis: a step at 2.5 s). Forward dynamics by Pinocchio's ABA on the plant's own copy of the robot model.

Hot path (the simulator's float path, :mod:`hydrobs.sim.loop`): :meth:`deriv_floats` runs one
compiled kernel over the linkage laws of :mod:`hydrobs.actuators.excavator_laws` (J_a of
eq. 5.7) and eqs. 5.5, 5.8, which writes the ABA inputs ``(q, v, tau)`` into a buffer the plant
owns; with the tip load on, one ``computeFrameJacobian`` and a second small kernel subtract
``J^T F_d``; then one ``pin.aba``. :meth:`deriv` (arrays) is the same computation. The task
Jacobian rows of the bucket-tip pose (x, y, phi) are read from Pinocchio's frame Jacobian
(LOCAL_WORLD_ALIGNED rows x, z and minus the y rotation, the convention of
:mod:`hydrobs.robot`); the constructor checks them against ``robot.task_jacobian``.

``truth`` returns what the report compares the ESO with: ``tau_f`` (5.9), ``x_e3 = -M^-1 tau_f``
(the extended state of eq. 5.10), the cylinder forces ``F``, the applied ``F_d``, the force the
environment applies on the tip ``F_ext = -F_d``, ``r`` (the tip pose) and ``c`` (the cylinder
lengths); ``truth_flat`` is the same numbers as one row (``truth_layout``), computed by one
kernel plus ``computeMinverse``, ``computeFrameJacobian`` and ``updateFramePlacement``.

Start state: :meth:`~ForceDrivenExcavator.check_initial_state` (called by the simulator before
anything runs) refuses joint angles outside the robot's limits; a load that is not an
``Onset`` of three finite amplitudes is refused by the constructor.

Assumed value [A] (MODEL_DATA.md sec. 2, the thesis gives none): D = diag(1000, 1000, 1000)
N s/m (the upper end of the 1e2-1e3 N s/m common in public excavator models).

Symbols: q ``q``, v ``v``, u ``u``, J_a ``J_a``, D ``damping``, F_d ``F_d``, tau_f ``tau_f``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._jit import entry_point, jitable, kernel
from .._validation import as_vector
from ..actuators.excavator_laws import (ExcavatorLinkageParams, linkage_jacobian_diagonal,
                                           linkage_lengths)
from ..errors import ModelError, ParameterError
from ..contracts import Plant, Signal
from ..timesignals import Onset

#: Assumed cylinder viscous damping [N s/m] (boom, arm, bucket) [A].
DEFAULT_DAMPING = (1000.0, 1000.0, 1000.0)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# ------------------------------------------------------------------------------ laws
@jitable
def cylinder_force(u, d, J_a, v):
    """F = u - D c_dot with c_dot = J_a v (eqs. 5.6, 5.8), one cylinder: force command u [N],
    damping d [N s/m], J_a [m/rad], joint rate v [rad/s] -> F [N]."""
    return u - d * (J_a * v)


@jitable
def tip_load_torque(J, F_x, F_y, M_z, i):
    """Joint ``i`` of J^T F_d [N m] for the tip load F_d = (F_x, F_y, M_z) with J the frame
    Jacobian (6, n) of the tip, LOCAL_WORLD_ALIGNED: task rows x = J[0], y = J[2], phi = -J[4]."""
    return J[0, i] * F_x + J[2, i] * F_y + (-J[4, i]) * M_z


def _params_vector(linkage, damping) -> np.ndarray:
    """The kernels' constants: the 15 numbers of eq. 5.7, then D (3)."""
    return np.array(tuple(ExcavatorLinkageParams.from_linkage(linkage))
                    + tuple(float(d) for d in damping))


@jitable
def _linkage_record(P):
    return ExcavatorLinkageParams(P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8], P[9],
                                  P[10], P[11], P[12], P[13], P[14])


@kernel
def _aba_inputs(P, q1, q2, q3, v1, v2, v3, u1, u2, u3, K):
    """Write (q, v, tau = J_a^T (u - D J_a v)) into K[0:9] (eqs. 5.5-5.8)."""
    j1, j2, j3 = linkage_jacobian_diagonal(_linkage_record(P), q1, q2, q3)
    K[0] = q1
    K[1] = q2
    K[2] = q3
    K[3] = v1
    K[4] = v2
    K[5] = v3
    K[6] = j1 * cylinder_force(u1, P[15], j1, v1)
    K[7] = j2 * cylinder_force(u2, P[16], j2, v2)
    K[8] = j3 * cylinder_force(u3, P[17], j3, v3)


@kernel
def _subtract_tip_load(J, F_x, F_y, M_z, K):
    """tau -= J^T F_d in K[6:9] (the load on the left of eq. 5.4)."""
    for i in range(3):
        K[6 + i] = K[6 + i] - tip_load_torque(J, F_x, F_y, M_z, i)


@kernel
def _truth_row(P, q1, q2, q3, v1, v2, v3, u1, u2, u3, F_x, F_y, M_z, Minv, J, p, phi0, s1,
               s2, s3, out):
    """The truth row of :data:`ForceDrivenExcavator.truth_layout` (see ``truth``)."""
    lp = _linkage_record(P)
    j = linkage_jacobian_diagonal(lp, q1, q2, q3)
    c = linkage_lengths(lp, q1, q2, q3)
    v = (v1, v2, v3)
    u = (u1, u2, u3)
    tau_f = np.empty(3)
    for i in range(3):
        F = cylinder_force(u[i], P[15 + i], j[i], v[i])
        out[9 + i] = F                                   # F
        tau_f[i] = j[i] * (P[15 + i] * (j[i] * v[i])) + tip_load_torque(J, F_x, F_y, M_z, i)
    for i in range(3):
        out[i] = v[i]
        out[3 + i] = tau_f[i]
        out[6 + i] = -(Minv[i, 0] * tau_f[0] + Minv[i, 1] * tau_f[1] + Minv[i, 2] * tau_f[2])
        out[21 + i] = c[i]
    out[12] = F_x
    out[13] = F_y
    out[14] = M_z
    out[15] = -F_x
    out[16] = -F_y
    out[17] = -M_z
    out[18] = p[0]
    out[19] = p[2]
    out[20] = phi0 + (s1 * q1 + s2 * q2 + s3 * q3)


class ForceDrivenExcavator(Plant):
    """The mini excavator under cylinder forces (see module docstring).

    Parameters
    ----------
    robot : Manipulator
        ``hydrobs.load_robot("mini_excavator")`` (its own copy is used).
    linkage : ExcavatorLinkage
        Cylinder geometry of eq. 5.7 (``hydrobs.actuators.presets.excavator_linkage()``).
    damping : (3,) [N s/m]
        Diagonal of D in eq. 5.8.
    force_limits : (3,) [N]
        Saturation limits of eq. 5.39.
    load : Onset or None
        External load F_d = (F_x [N], F_y [N], M_z [N m]) at the bucket tip, in the sense of
        eq. 5.4, an :class:`~hydrobs.timesignals.Onset` of three amplitudes (thesis case 1: the
        step ``Onset((-300, -100, -300), t_on=2.5)``).
    """

    state_labels = ("q1", "q2", "q3", "v1", "v2", "v3")
    input_labels = ("u_boom", "u_arm", "u_bucket")
    truth_layout = (("v", 3), ("tau_f", 3), ("x_e3", 3), ("F", 3), ("F_d", 3), ("F_ext", 3),
                    ("r", 3), ("c", 3))
    #: declarations of the input, :meth:`measure` and :meth:`truth` (the keys of
    #: ``truth_layout``; a vector's unit in parentheses gives each component's)
    input_signals = (Signal("u", (3,), "N", "u", "cylinder force commands (boom, arm, bucket)",
                            "control_input"),)
    measurement_signals = (Signal("q", (3,), "rad", "q", "joint angles", "joint_angle"),)
    truth_signals = (
        Signal("v", (3,), "rad/s", "\\dot{q}", "joint velocities"),
        Signal("tau_f", (3,), "N m", "\\tau_f", "lumped disturbance torque (5.9)",
               "disturbance"),
        Signal("x_e3", (3,), "rad/s^2", "x_{e3}", "extended state -M^-1 tau_f (5.10)"),
        Signal("F", (3,), "N", "F", "cylinder forces applied (5.8)"),
        Signal("F_d", (3,), "(N, N, N m)", "F_d", "tip load applied (x, y, moment)"),
        Signal("F_ext", (3,), "(N, N, N m)", "F_{ext}", "force of the environment on the tip "
               "-F_d (x, y, moment)", "contact_force"),
        Signal("r", (3,), "(m, m, rad)", "r", "tip pose (x, y, phi)"),
        Signal("c", (3,), "m", "c", "cylinder lengths"),
    )

    def __init__(self, robot, linkage, *, damping=DEFAULT_DAMPING, force_limits=(50e3, 50e3, 40e3),
                 load: Onset | None = None) -> None:
        if getattr(robot, "nq", None) != 3 or getattr(robot, "task_dim", None) != 3:
            raise ParameterError(f"robot {getattr(robot, 'name', robot)!r} must have 3 joints and "
                                 "a (x, y, phi) task; use hydrobs.load_robot('mini_excavator')")
        self.robot = robot.copy()
        self.linkage = linkage
        self.damping = as_vector("damping", damping, 3)
        if np.any(self.damping < 0):
            raise ParameterError(f"damping = {self.damping.tolist()} N s/m must be >= 0")
        self.force_limits = as_vector("force_limits", force_limits, 3)
        if np.any(self.force_limits <= 0):
            raise ParameterError(f"force_limits = {self.force_limits.tolist()} N must be > 0")
        if load is not None and not (isinstance(load, Onset) and load.size == 3):
            raise ParameterError(f"load must be an Onset of three amplitudes (F_x [N], F_y [N], "
                                 f"M_z [N m]) or None, got {load!r}")
        self.load = load
        self._model = self.robot.model
        self._data = self.robot.data
        self._fid = self._model.getFrameId(self.robot.task_frame)
        self._P = _params_vector(linkage, self.damping)
        self._check_task_rows()
        # the ABA inputs q, v, tau, written by the kernel; fixed views handed to Pinocchio
        self._K = np.zeros(9)
        self._qb, self._vb, self._tb = self._K[0:3], self._K[3:6], self._K[6:9]
        self._truth_buf = np.zeros(24)
        self._install_hot_path()

    def _check_task_rows(self) -> None:
        """The rows x, y, phi of the task Jacobian are the frame Jacobian's rows 0, 2, -4 and
        phi = phi0 + s^T q (constant s): checked against the robot's own task map."""
        rng = np.random.default_rng(0)
        q0 = rng.uniform(-1.0, 1.0, 3)
        J6 = pin.computeFrameJacobian(self._model, self._data, q0, self._fid, _LWA)
        J = np.vstack((J6[0], J6[2], -J6[4]))
        ok = np.allclose(J, self.robot.task_jacobian(q0), rtol=0.0, atol=1e-12)
        s = J[2].copy()
        phi0 = float(self.robot.task_pose(q0)[2] - s @ q0)
        q1 = rng.uniform(-1.0, 1.0, 3)
        ok = ok and abs(self.robot.task_pose(q1)[2] - (phi0 + s @ q1)) < 1e-12
        if not ok:
            raise ModelError(f"robot {self.robot.name!r}: its task (x, y, phi) is not the planar "
                             f"pose of frame {self.robot.task_frame!r} (rows x, z, -wy of the "
                             f"frame Jacobian); ForceDrivenExcavator needs the planar excavator")
        self._phi = (phi0, float(s[0]), float(s[1]), float(s[2]))

    def _install_hot_path(self) -> None:
        z = 0.0
        self._k_aba = entry_point(_aba_inputs, self._P, z, z, z, z, z, z, z, z, z, self._K)
        J6 = pin.computeFrameJacobian(self._model, self._data, np.zeros(3), self._fid, _LWA)
        self._k_load = entry_point(_subtract_tip_load, J6, z, z, z, np.zeros(9))
        Minv = pin.computeMinverse(self._model, self._data, np.zeros(3))
        p = self._data.oMf[self._fid].translation
        self._k_truth = entry_point(_truth_row, self._P, z, z, z, z, z, z, z, z, z, z, z, z,
                                    Minv, J6, p, z, z, z, z, np.zeros(24))

    def __getstate__(self) -> dict:
        # compiled entry points and Pinocchio views are rebuilt on the copy
        d = dict(self.__dict__)
        for k in ("_k_aba", "_k_load", "_k_truth", "_qb", "_vb", "_tb"):
            d.pop(k, None)
        return d

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._model = self.robot.model
        self._data = self.robot.data
        self._qb, self._vb, self._tb = self._K[0:3], self._K[3:6], self._K[6:9]
        self._install_hot_path()

    # ------------------------------------------------------------------ physics
    def cylinder_forces(self, q, v, u) -> np.ndarray:
        """F = u - D J_a v (5.8) [N]."""
        ja = self.linkage.jacobian_diagonal(q) if hasattr(self.linkage, "jacobian_diagonal") \
            else np.diag(self.linkage.jacobian(q))
        v = as_vector("v", v, 3)
        u = as_vector("u", u, 3)
        return np.array([cylinder_force(float(u[i]), float(self.damping[i]), float(ja[i]),
                                        float(v[i])) for i in range(3)])

    def lumped_disturbance(self, t: float, q, v) -> np.ndarray:
        """tau_f = J^T F_d + J_a^T D J_a v of (5.9) [N m]."""
        J_a = self.linkage.jacobian(q)
        tau_f = J_a.T @ (self.damping * (J_a @ v))
        if self.load is not None:
            F_d = np.array(self.load(t))
            if np.any(F_d):
                tau_f = tau_f + self.robot.task_jacobian(q).T @ F_d
        return tau_f

    def deriv_floats(self, t, x, u):
        """x_dot = (v, ABA(q, v, tau)) for the state ``x`` (a list of 6 floats) and the held
        input ``u`` (a tuple of 3 floats); see the module docstring."""
        K = self._K
        self._k_aba(self._P, x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1], u[2], K)
        F = self.load(t) if self.load is not None else None
        if F is not None and (F[0] or F[1] or F[2]):     # the load acts (F_d != 0)
            J = pin.computeFrameJacobian(self._model, self._data, self._qb, self._fid, _LWA)
            self._k_load(J, F[0], F[1], F[2], K)
        a = pin.aba(self._model, self._data, self._qb, self._vb, self._tb)
        return [x[3], x[4], x[5], *a.tolist()]

    def deriv(self, t, x, u):
        """The same as :meth:`deriv_floats` on arrays: x (6,), u (3,) -> x_dot (6,)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        return np.array(self.deriv_floats(t, x.tolist(), tuple(u.tolist())))

    def measure(self, t, x):
        return {"q": np.array(x[:3])}

    def truth_flat(self, t, x, u):
        """The truth of :meth:`truth` as one row of :data:`truth_layout` (x a list of 6 floats,
        u a tuple of 3 floats)."""
        m, d = self._model, self._data
        qb = self._qb
        qb[0], qb[1], qb[2] = x[0], x[1], x[2]
        load = self.load
        F = load(t) if load is not None else (0.0, 0.0, 0.0)
        Minv = pin.computeMinverse(m, d, qb)
        J = pin.computeFrameJacobian(m, d, qb, self._fid, _LWA)
        p = pin.updateFramePlacement(m, d, self._fid).translation
        phi0, s1, s2, s3 = self._phi
        out = self._truth_buf
        self._k_truth(self._P, x[0], x[1], x[2], x[3], x[4], x[5], u[0], u[1], u[2],
                      F[0], F[1], F[2], Minv, J, p, phi0, s1, s2, s3, out)
        return out.tolist()

    def truth(self, t, x, u):
        row = self.truth_flat(t, np.asarray(x, dtype=float).tolist(),
                              tuple(np.asarray(u, dtype=float).tolist()))
        out, k = {}, 0
        for key, n in self.truth_layout:
            out[key] = np.array(row[k:k + n])
            k += n
        return out

    def check_initial_state(self, x0) -> None:
        """Start angles inside the robot's joint limits (ParameterError naming the entry)."""
        from .arm import check_joint_range
        check_joint_range("ForceDrivenExcavator", self.state_labels, list(x0)[:3],
                          self.robot.q_min, self.robot.q_max)

    def saturate(self, u):
        u = np.asarray(u, dtype=float)
        lim = self.force_limits
        us = np.clip(u, -lim, lim)
        return us, int(np.count_nonzero(us != u))

    def params(self):
        return {"robot": self.robot.name, "damping": self.damping.tolist(),
                "force_limits": self.force_limits.tolist(),
                "load": None if self.load is None else self.load.to_dict(),
                "linkage": self.linkage.to_dict() if hasattr(self.linkage, "to_dict") else None}
