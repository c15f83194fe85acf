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
(``f_ext = -F_d`` of :meth:`Manipulator.forward_dynamics`). It switches on as a step at
``onset``. Forward dynamics by Pinocchio's ABA on the robot's model.

``truth`` returns what the report compares the ESO with: ``tau_f`` (5.9), ``x_e3 = -M^-1 tau_f``
(the extended state of eq. 5.10), the cylinder forces ``F``, the applied ``F_d``, the force the
environment applies on the tip ``F_ext = -F_d``, and ``r`` (the tip pose).

Assumed value [A] (MODEL_DATA.md sec. 2, the thesis gives none): D = diag(1000, 1000, 1000)
N s/m (the upper end of the 1e2-1e3 N s/m common in public excavator models).

Symbols: q ``q``, v ``v``, u ``u``, J_a ``J_a``, D ``damping``, F_d ``F_d``, tau_f ``tau_f``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._validation import as_vector, check_nonnegative
from ..errors import ParameterError
from ..sim.interfaces import Plant

#: Assumed cylinder viscous damping [N s/m] (boom, arm, bucket) [A].
DEFAULT_DAMPING = (1000.0, 1000.0, 1000.0)


@dataclass(frozen=True)
class TipLoad:
    """A step load ``F_d`` at the bucket tip, in the sense of eq. 5.4.

    Attributes
    ----------
    F_d : tuple of 3 floats
        [F_x [N], F_y [N], M_z [N m]] (thesis case 1: [-300, -100, -300]).
    onset : float
        Switch-on time [s] (thesis: 2.5 s).
    """

    F_d: tuple[float, float, float]
    onset: float = 2.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "F_d", tuple(float(v) for v in as_vector("F_d", self.F_d, 3)))
        check_nonnegative("onset", self.onset, "s")

    def __call__(self, t: float) -> np.ndarray:
        return np.array(self.F_d) if t >= self.onset else np.zeros(3)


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
    load : TipLoad or None
        External load at the bucket tip.
    """

    state_labels = ("q1", "q2", "q3", "v1", "v2", "v3")
    input_labels = ("u_boom", "u_arm", "u_bucket")

    def __init__(self, robot, linkage, *, damping=DEFAULT_DAMPING, force_limits=(50e3, 50e3, 40e3),
                 load: TipLoad | None = None) -> None:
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
        self.load = load
        self._model = self.robot.model
        self._data = self.robot.data

    # ------------------------------------------------------------------ physics
    def cylinder_forces(self, q, v, u) -> np.ndarray:
        """F = u - D J_a v (5.8) [N]."""
        return np.asarray(u, float) - self.damping * (self.linkage.jacobian(q) @ v)

    def lumped_disturbance(self, t: float, q, v) -> np.ndarray:
        """tau_f = J^T F_d + J_a^T D J_a v of (5.9) [N m]."""
        J_a = self.linkage.jacobian(q)
        tau_f = J_a.T @ (self.damping * (J_a @ v))
        if self.load is not None:
            F_d = self.load(t)
            if np.any(F_d):
                tau_f = tau_f + self.robot.task_jacobian(q).T @ F_d
        return tau_f

    def deriv(self, t, x, u):
        q = x[:3]
        v = x[3:]
        J_a = self.linkage.jacobian(q)
        tau = J_a.T @ (u - self.damping * (J_a @ v))
        if self.load is not None and t >= self.load.onset:
            tau = tau - self.robot.task_jacobian(q).T @ np.asarray(self.load.F_d)
        a = pin.aba(self._model, self._data, q, v, tau)
        return np.concatenate((v, a))

    def measure(self, t, x):
        return {"q": np.array(x[:3])}

    def truth(self, t, x, u):
        q, v = np.array(x[:3]), np.array(x[3:])
        tau_f = self.lumped_disturbance(t, q, v)
        M = self.robot.M(q)
        F_d = self.load(t) if self.load is not None else np.zeros(3)
        return {"v": v, "tau_f": tau_f, "x_e3": -np.linalg.solve(M, tau_f),
                "F": self.cylinder_forces(q, v, u), "F_d": F_d, "F_ext": -F_d,
                "r": self.robot.task_pose(q),
                "c": self.linkage.lengths(q)}

    def saturate(self, u):
        u = np.asarray(u, dtype=float)
        lim = self.force_limits
        us = np.clip(u, -lim, lim)
        return us, int(np.count_nonzero(us != u))

    def params(self):
        return {"robot": self.robot.name, "damping": self.damping.tolist(),
                "force_limits": self.force_limits.tolist(),
                "load": None if self.load is None else {"F_d": list(self.load.F_d),
                                                         "onset": self.load.onset},
                "linkage": self.linkage.to_dict() if hasattr(self.linkage, "to_dict") else None}
