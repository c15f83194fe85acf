"""Proportional-derivative control with cross-coupled contouring compensation, PD-CCC (eq. 5.40).

    tau = K_p (q_ref - q) + K_D d(q_ref - q)/dt + K_p^CC eps_q               (5.40)
    u   = J_a(q)^-T tau

Choices where the thesis is silent (it cites [130] for eps_q):

* ``eps_q`` -- the joint-space image of the contouring error. With ``e = r_d - r`` and
  ``eps = T e`` (5.13), the normal part of the Cartesian error is ``T^-1 [eps_n, 0, 0]^T``
  (= ``eps_n n``); mapped to joint angles by the task Jacobian of eq. 5.1:
  ``eps_q = J(q)^-1 T^-1 [eps_n, 0, 0]^T`` [rad]. A positive gain drives the tip toward the line.
* Units: (5.40) is read as a joint-torque law [N m] (K_p [N m/rad], K_D [N m s/rad], K_p^CC
  [N m/rad]) mapped into cylinder forces by ``J_a^-T`` (5.5). Read as a cylinder-force law the
  sign of ``J_a22 = dc2/dq2 < 0`` (the arm cylinder shortens as the arm opens) would make the
  arm loop unstable, and the gains give joint damping ratios near 0.5-1.2 only as torques.
* PD-CCC uses no plant model (no gravity compensation), as the thesis says ("it does not get
  benefits from the plant information"); hence its steady error under gravity.
* ``d(q_ref - q)/dt`` = ``qdot_ref - v_f`` with ``qdot_ref`` from the generator and ``v_f`` the
  filtered backward difference of q (first order, 500 rad/s [A], as for DCC).

Gains (Table 5-3): K_p = diag(250000, 100000, 25000), K_D = diag(15000, 1500, 150),
K_p^CC = diag(50000, 0, 50000).

Laws: :func:`contouring_joint_error` and :func:`pd_ccc_torque` (jitable). One controller
period is two Pinocchio calls (``computeFrameJacobian`` and the tip's placement: J and r) and
one compiled kernel, :func:`pd_ccc_tick` (filtered difference, reference generator, errors,
(5.40), ``J_a^-T``); ``pd_ccc_tick.py_func`` is its uncompiled reference.

Symbols: K_p ``K_p``, K_D ``K_D``, K_p^CC ``K_cc``, eps_q ``eps_q``, q_ref ``q_d``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin

from .._jit import entry_point, jitable, kernel
from .._validation import as_vector, check_positive
from ..actuators.excavator_laws import ExcavatorLinkageParams, linkage_jacobian_diagonal
from ..errors import ParameterError
from ..estimation.filtered_difference import filtered_difference, filtered_difference_gain
from ..contracts import Controller, LogRows, Signal
from ..contracts.controller import RowState, assign_state
from ._kernels import TaskTerms, matvec, solve_square, task_coordinates
from .contouring_blf import THESIS_FORCE_LIMITS, PrescribedBound, prescribed_bound
from .surface_flattening import SurfaceFlatteningReference, surface_flattening_sample
from .task_frame import TaskFrame

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_cfj, _ufp = pin.computeFrameJacobian, pin.updateFramePlacement


@dataclass(frozen=True)
class PDCCCGains:
    """Gains of (5.40) (Table 5-3), diagonals.

    Attributes
    ----------
    K_p : tuple [N m/rad]
    K_D : tuple [N m s/rad]
    K_cc : tuple [N m/rad]
    """

    K_p: tuple = (250000.0, 100000.0, 25000.0)
    K_D: tuple = (15000.0, 1500.0, 150.0)
    K_cc: tuple = (50000.0, 0.0, 50000.0)

    def __post_init__(self) -> None:
        for name in ("K_p", "K_D", "K_cc"):
            a = as_vector(name, getattr(self, name), 3)
            if np.any(a < 0):
                raise ParameterError(f"{name} = {a.tolist()} must be >= 0")
            object.__setattr__(self, name, tuple(float(v) for v in a))


@jitable
def contouring_joint_error_law(eps_n, J, T):
    """``eps_q = J^-1 T^-1 [eps_n, 0, 0]^T`` [rad] on float arrays (T^-1 = T^T)."""
    n = J.shape[0]
    e = np.zeros(n)
    e[0] = eps_n
    return solve_square(J, matvec(T.T, e))


def contouring_joint_error(eps_n: float, J: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``eps_q = J^-1 T^-1 [eps_n, 0, 0]^T`` [rad] (the definition documented above)."""
    return contouring_joint_error_law(float(eps_n), np.ascontiguousarray(J, dtype=float),
                                      np.ascontiguousarray(T, dtype=float))


@jitable
def pd_ccc_torque_law(q_d, q, e_dot, eps_q, K_p, K_D, K_cc):
    """tau of (5.40) [N m] on float arrays (diagonal gains as vectors)."""
    n = q.shape[0]
    tau = np.empty(n)
    for i in range(n):
        tau[i] = K_p[i] * (q_d[i] - q[i]) + K_D[i] * e_dot[i] + K_cc[i] * eps_q[i]
    return tau


def pd_ccc_torque(q_d, q, e_dot, eps_q, gains: PDCCCGains) -> np.ndarray:
    """tau of (5.40) [N m]."""
    f = np.ascontiguousarray
    return pd_ccc_torque_law(f(q_d, dtype=float), f(q, dtype=float), f(e_dot, dtype=float),
                             f(eps_q, dtype=float), np.array(gains.K_p), np.array(gains.K_D),
                             np.array(gains.K_cc))


@jitable
def _linkage(P):
    return ExcavatorLinkageParams(P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8], P[9],
                                  P[10], P[11], P[12], P[13], P[14])


#: output rows of :func:`pd_ccc_tick`: the vectors of _VEC_KEYS, u, then (k_n, margin, 0)
_VEC_KEYS = ("eps", "eps_dot", "eps_q", "tau", "v_hat", "r_d", "q_d")
_OUT_ROWS = 9
#: the logs as the parts of the tick's output rows (LogRows): the vectors, p_d (the first two
#: entries of r_d's row), k_n and the margin (row 8)
_LOG_KEYS = _VEC_KEYS + ("p_d", "k_n", "margin")
_LOG_INDEX = tuple((j, slice(None)) for j in range(len(_VEC_KEYS))) + (
    (5, slice(0, 2)), (8, 0), (8, 1))

#: the declarations of the logs of :class:`PDCCCController`
PDCCC_LOG_SIGNALS = (
    Signal("eps", (3,), "(m, m, rad)", "\\varepsilon", "task-frame errors (eps_n, eps_t, "
           "eps_phi) (5.13)", "contour_error"),
    Signal("eps_dot", (3,), "(m/s, m/s, rad/s)", "\\dot{\\varepsilon}",
           "rates of the task-frame errors"),
    Signal("eps_q", (3,), "rad", "\\varepsilon_q", "joint-space image of the contouring "
           "error J^-1 T^-1 [eps_n, 0, 0]"),
    Signal("tau", (3,), "N m", "\\tau", "joint torques of (5.40)"),
    Signal("v_hat", (3,), "rad/s", "v_f", "filtered-difference joint velocities",
           "joint_velocity_estimate"),
    Signal("r_d", (3,), "(m, m, rad)", "r_d", "task reference (x, y, phi)"),
    Signal("q_d", (3,), "rad", "q_{ref}", "joint reference of the generator",
           "joint_reference"),
    Signal("p_d", (2,), "m", "p_d", "tip position reference (x, y), thesis plane",
           "task_reference"),
    Signal("k_n", (), "m", "k_n", "prescribed contouring bound (5.18), for comparison",
           "contour_bound"),
    Signal("margin", (), "m", "k_n - |eps_n|", "distance to the bound"),
)


class PDCCCState(RowState):
    """State of :class:`PDCCCController`: ``data`` (6,), fields q_prev [rad] (last angle) and
    v_f [rad/s] (filtered difference), 3 entries each."""

    FIELDS = (("q_prev", slice(0, 3)), ("v_f", slice(3, 6)))


@kernel
def pd_ccc_tick(t, q, J6, p, acc6, X, R, G, T, LP, R_law, task_map, phi0, S, out):
    """One period of PD-CCC (5.40): X = (q_prev, v_f) updated in place; R the reference
    sample (written here when ``G[10] != 0``); G = (K_p, K_D, K_cc, dt, ref_law, a, k_0,
    k_inf, rate) with a the filtered difference's pole; the tip's frame Jacobian J6 and position p at q (acc6 unused)."""
    n = 3
    dt, ref_law, a = G[9], G[10], G[11]
    for i in range(n):
        X[3 + i] = filtered_difference(X[3 + i], q[i], X[i], dt, a)
        X[i] = q[i]
    if ref_law != 0.0:
        surface_flattening_sample(t, R_law[0], R_law[1], R_law[2], R_law[3], R_law[4],
                                  R_law[5], R_law[6], R_law[7], R_law[8], R_law[9], R_law[10], R)
    J, r, _ = task_coordinates(J6, p, acc6, q, task_map, phi0, S)
    v_f = X[3:6]
    e = np.empty(n)
    for i in range(n):
        e[i] = R[9 + i] - r[i]
    eps = matvec(T, e)
    Jv = matvec(J, v_f)
    e_dot = np.empty(n)
    for i in range(n):
        e[i] = R[12 + i] - Jv[i]
        e_dot[i] = R[3 + i] - v_f[i]
    eps_dot = matvec(T, e)
    eps_q = contouring_joint_error_law(eps[0], J, T)
    tau = pd_ccc_torque_law(R[0:3], q, e_dot, eps_q, G[0:3], G[3:6], G[6:9])
    ja = linkage_jacobian_diagonal(_linkage(LP), q[0], q[1], q[2])
    k_n = prescribed_bound(t, G[12], G[13], G[14])[0]
    for i in range(n):
        out[0, i] = eps[i]
        out[1, i] = eps_dot[i]
        out[2, i] = eps_q[i]
        out[3, i] = tau[i]
        out[4, i] = v_f[i]
        out[5, i] = R[9 + i]
        out[6, i] = R[i]
        out[7, i] = tau[i] / ja[i]          # u = J_a^-T tau, J_a diagonal
    out[8, 0] = k_n
    out[8, 1] = k_n - abs(eps[0])
    out[8, 2] = 0.0


#: the readings of (5.40)'s output u: joint torques mapped into cylinder forces (the default,
#: module docstring) or the cylinder forces themselves
PDCCC_FORMS = {"torque": "tau (5.40), u = J_a^-T tau", "force": "u = tau (5.40) as cylinder "
               "forces [N]"}


class PDCCCController(Controller):
    """PD-CCC of (5.40) (see module docstring)."""

    name = "PD-CCC"

    def __init__(self, robot, linkage, reference, theta: float, gains: PDCCCGains | None = None,
                 *, dt: float = 1e-3, velocity_filter: float = 500.0,
                 force_limits=THESIS_FORCE_LIMITS, bound: PrescribedBound | None = None,
                 form: str = "torque") -> None:
        if form not in PDCCC_FORMS:
            raise ParameterError(f"form = {form!r}; choose one of {list(PDCCC_FORMS)} (how "
                                 "the output of (5.40) reaches the cylinders)")
        self.form = form
        self.robot = robot
        self.linkage = linkage
        self.reference = reference
        self.frame = TaskFrame(theta)
        self.gains = gains if gains is not None else PDCCCGains()
        self.dt = check_positive("dt", dt, "s")
        self.velocity_filter = check_positive("velocity_filter", velocity_filter, "rad/s")
        self.force_limits = as_vector("force_limits", force_limits, 3)
        self.bound = bound if bound is not None else PrescribedBound()
        if getattr(robot, "nv", None) != 3 or getattr(robot, "task_dim", None) != 3:
            raise ParameterError(f"robot {getattr(robot, 'name', robot)!r} must have 3 joints and "
                                 "a (x, y, phi) task; use hydrobs.load_robot('mini_excavator')")
        self._terms = TaskTerms(robot)
        self._X = np.zeros(6)                    # q_prev, v_f
        self._R = np.zeros(18)
        self._ref_law = isinstance(reference, SurfaceFlatteningReference)
        self._R_law = np.array(reference.law_constants() if self._ref_law else (0.0,) * 11)
        self._LP = np.array(tuple(ExcavatorLinkageParams.from_linkage(linkage)))
        g, b = self.gains, self.bound
        self._G = np.array(g.K_p + g.K_D + g.K_cc + (
            self.dt, float(self._ref_law),
            filtered_difference_gain(self.velocity_filter, self.dt), b.k_0, b.k_inf, b.rate))
        self._T = np.ascontiguousarray(self.frame.T)
        self._acc0 = np.zeros(6)
        self._tick = None
        self._bind()

    def _bind(self) -> None:
        """The kernel's fixed arguments after (t, q, J6) (arrays updated in place), the
        Pinocchio handles and (once compiled) the entry point."""
        tm = self._terms
        self._tail = (tm.p, self._acc0, self._X, self._R, self._G, self._T, self._LP,
                      self._R_law, tm.task_map, tm.phi0, tm.S)
        self._pin = (tm.model, tm.data, tm.frame_id)

    def _compile(self, q0) -> None:
        X0 = self._X.copy()
        J6, _ = self._terms.jacobian_only(q0)
        self._tick = entry_point(pd_ccc_tick, *self._tick_args(
            0.0, q0, J6, None, np.empty((_OUT_ROWS, 3))))
        self._X[:] = X0

    def __getstate__(self) -> dict:
        # the entry point and the Pinocchio handles are rebuilt on the copy (_bind)
        d = dict(self.__dict__)
        for k in ("_tail", "_pin"):
            d.pop(k, None)
        d["_tick"] = None
        d["_compiled"] = self._tick is not None
        return d

    def __setstate__(self, state: dict) -> None:
        compiled = state.pop("_compiled", False)
        self.__dict__.update(state)
        self._bind()
        if compiled:
            self._compile(np.array(self._X[0:3]))

    def _tick_args(self, t, q, J6, p, out):
        return (float(t), q, J6) + self._tail + (out,)

    log_signals = PDCCC_LOG_SIGNALS

    @property
    def state(self) -> PDCCCState:
        """The live state (:class:`PDCCCState`, views of the array the kernel advances; zeros
        before :meth:`reset`); ``copy.deepcopy`` it to keep a checkpoint, assign one to
        restore it (copied in)."""
        return PDCCCState(self._X)

    @state.setter
    def state(self, value: PDCCCState) -> None:
        assign_state(self, self._X, value, PDCCCState)

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        q0 = as_vector("y0['q']", y0["q"], 3)
        if self._tick is None:
            self._compile(q0)
        self._X[0:3] = q0
        self._X[3:6] = 0.0

    def step(self, t, y):
        q = y["q"]
        if not (type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (3,)
                and q.flags.c_contiguous):
            q = np.ascontiguousarray(as_vector("y['q']", q, 3))
        if not self._ref_law:
            ref = self.reference(t)
            self._R[:] = np.concatenate([np.asarray(a, dtype=float) for a in (
                ref.q, ref.qd, ref.qdd, ref.r, ref.rd, ref.rdd)])
        # TaskTerms.jacobian_only written out: computeFrameJacobian, updateFramePlacement
        model, data, fid = self._pin
        J6 = _cfj(model, data, q, fid, _LWA)
        _ufp(model, data, fid)
        out = np.empty((_OUT_ROWS, 3))
        self._tick(t, q, J6, *self._tail, out)
        return (out[7] if self.form == "torque" else out[3]), LogRows(_LOG_KEYS, out, _LOG_INDEX)

    def params(self):
        return {"name": self.name, "theta": self.frame.theta,
                "gains": {"K_p": list(self.gains.K_p), "K_D": list(self.gains.K_D),
                          "K_cc": list(self.gains.K_cc)},
                "dt": self.dt, "velocity_filter": self.velocity_filter,
                "eps_q": "J^-1 T^-1 [eps_n, 0, 0]", "form": self.form,
                "law": PDCCC_FORMS[self.form]}
