"""Pieces shared by the compiled controller ticks of chapters 4 and 5 (private).

* :class:`TaskTerms`: the rigid-body terms a task-space law needs at one ``(q, v)`` -- M(q),
  nle(q, v) = C v + G, the task Jacobian J(q), the task pose r(q) and the drift
  J_dot(q, v) v -- from four Pinocchio calls on a ``pin.Data`` of its own
  (``computeAllTerms``, ``updateFramePlacement``, ``getFrameJacobian``,
  ``getFrameClassicalAcceleration``), with no argument checks (the caller passes float64
  vectors of the right size). ``M`` and ``nle`` are views into the data, valid until the next
  evaluation on the same object; the frame Jacobian and acceleration are returned in
  Pinocchio's 6-D form and mapped to task coordinates by :func:`task_coordinates` inside the
  kernels (the map is read from the robot's own ``task_pose`` / ``task_jacobian`` at
  construction and checked there).
* :func:`solve_square`: ``A^-1 b`` for a small square system (closed form for 2x2, Gaussian
  elimination with partial pivoting otherwise), jitable; :func:`solve_square_into` writes
  the solution into a given array; :func:`gauss_solve_into` is the elimination alone, for
  every size (the chapter-3 tick's ``M^-1 z_2``, :mod:`hydrobs.control.backstepping_ftc`).
* :func:`matvec`: ``A b``, jitable; :func:`matvec_into` likewise.
* :class:`Rebound`: pickling (and so ``copy.deepcopy``, the worker processes) for a
  controller that keeps views, Pinocchio data and compiled entry points: the attributes it
  names in ``_UNBOUND`` are left out and ``_bind()`` rebuilds them on the copy.

Task map: task row i is the frame-Jacobian row ``map[i, 0]`` (0-2 linear, 3-5 angular,
LOCAL_WORLD_ALIGNED) times ``map[i, 1]`` (+-1); a linear row's coordinate is the frame
position's entry, an angular row's coordinate is ``phi0_i + s_i^T q`` (the planar angle of
:mod:`hydrobs.robot`, whose rate row ``s_i`` is constant).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._jit import jitable
from ..errors import ModelError

__all__ = ["TaskTerms", "Rebound", "solve_square", "solve_square_into", "gauss_solve_into",
           "matvec", "matvec_into", "task_coordinates"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Rebound:
    """Mixin: a pickled copy leaves out the attributes named in ``_UNBOUND`` (views of the
    state, Pinocchio data, the kernels' fixed arguments, compiled entry points) and rebuilds
    them with the class's ``_bind()``."""

    _UNBOUND: tuple = ()

    def _bind(self) -> None:  # pragma: no cover - provided by the class
        raise NotImplementedError

    def __getstate__(self) -> dict:
        d = dict(self.__dict__)
        for k in self._UNBOUND:
            d.pop(k, None)
        return d

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()


@jitable
def solve_square(A, b):
    """x with A x = b for a square (n, n) A: closed form for n = 2, Gaussian elimination with
    partial pivoting for n > 2 (no rank check: a singular A gives inf/nan)."""
    x = np.empty(b.shape[0])
    solve_square_into(A, b, x)
    return x


@jitable
def solve_square_into(A, b, x):
    """:func:`solve_square` written into x (x may be b itself)."""
    n = b.shape[0]
    if n == 2:
        a, c, d, e = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        det = a * e - c * d
        b0, b1 = b[0], b[1]
        x[0] = (e * b0 - c * b1) / det
        x[1] = (a * b1 - d * b0) / det
        return
    gauss_solve_into(A, b, x)


@jitable
def gauss_solve_into(A, b, x):
    """x with A x = b for a square (n, n) A by Gaussian elimination with partial pivoting
    (every n, 2 included; A and b are not modified, x may be b itself; no rank check: a
    singular A gives inf/nan, or ZeroDivisionError when compiled)."""
    n = b.shape[0]
    W = np.empty((n, n))
    for i in range(n):
        x[i] = b[i]
        for j in range(n):
            W[i, j] = A[i, j]
    for k in range(n):
        piv = k
        for r in range(k + 1, n):
            if abs(W[r, k]) > abs(W[piv, k]):
                piv = r
        if piv != k:
            for j in range(n):
                tmp = W[k, j]
                W[k, j] = W[piv, j]
                W[piv, j] = tmp
            tmp = x[k]
            x[k] = x[piv]
            x[piv] = tmp
        for r in range(k + 1, n):
            f = W[r, k] / W[k, k]
            if f != 0.0:
                for j in range(k, n):
                    W[r, j] = W[r, j] - f * W[k, j]
                x[r] = x[r] - f * x[k]
    for k in range(n - 1, -1, -1):
        acc = x[k]
        for j in range(k + 1, n):
            acc = acc - W[k, j] * x[j]
        x[k] = acc / W[k, k]


@jitable
def matvec(A, b):
    """A b for an (m, n) A and an (n,) b (sums in index order)."""
    y = np.empty(A.shape[0])
    matvec_into(A, b, y)
    return y


@jitable
def matvec_into(A, b, y):
    """:func:`matvec` written into y (y must not alias b)."""
    m, n = A.shape
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc = acc + A[i, j] * b[j]
        y[i] = acc


@jitable
def task_coordinates(J6, p, acc6, q, task_map, phi0, S):
    """(J, r, J_dot v) in task coordinates from the frame Jacobian J6 (6, n), the frame
    position p (3,), the frame classical acceleration at zero joint acceleration acc6 (6,:
    linear, angular) and q (n,), with the task map of :class:`TaskTerms`."""
    m = task_map.shape[0]
    n = J6.shape[1]
    out = np.empty((m, n + 2))          # one allocation: J | r | J_dot v
    J = out[:, :n]
    r = out[:, n]
    jdv = out[:, n + 1]
    for i in range(m):
        row = int(task_map[i, 0])
        sg = task_map[i, 1]
        for j in range(n):
            J[i, j] = sg * J6[row, j]
        jdv[i] = sg * acc6[row]
        if row < 3:
            r[i] = p[row]
        else:
            acc = 0.0
            for j in range(n):
                acc = acc + S[i, j] * q[j]
            r[i] = phi0[i] + acc
    return J, r, jdv


class TaskTerms:
    """The rigid-body terms of a task-space law at one (q, v), through Pinocchio on a
    ``pin.Data`` of its own (see the module docstring).

    ``TaskTerms(robot)``; ``evaluate(q, v) -> (M, nle, J6, p, acc6)`` (after it, ``M`` and
    ``nle`` are views into the data); the task map ``task_map``, ``phi0``, ``S`` for
    :func:`task_coordinates`. ``jacobian_only(q) -> (J6, p)``: two calls
    (``computeFrameJacobian``, ``updateFramePlacement``) for laws that need no dynamics.
    """

    def __init__(self, robot) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.frame_id = int(robot.model.getFrameId(robot.task_frame))
        self.nv = int(robot.nv)
        self.task_dim = int(robot.task_dim)
        self._bind()
        self._build_map(robot)

    def _bind(self) -> None:
        """Views of the data's storage (M, nle, the frame position), which the Pinocchio calls
        overwrite in place."""
        pin.computeAllTerms(self.model, self.data, pin.neutral(self.model), np.zeros(self.nv))
        self.M = self.data.M
        self.nle = self.data.nle
        self.p = self.data.oMf[self.frame_id].translation

    def __getstate__(self) -> dict:
        # copies get their own Data (and views of it)
        d = dict(self.__dict__)
        for k in ("data", "M", "nle", "p"):
            d.pop(k, None)
        return d

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.data = self.model.createData()
        self._bind()

    def _build_map(self, robot) -> None:
        rng = np.random.default_rng(12345)
        nv, m = self.nv, self.task_dim
        qs = [rng.uniform(-1.0, 1.0, nv) for _ in range(2)]
        J6 = robot.frame_jacobian(qs[0], robot.task_frame)
        Jt = robot.task_jacobian(qs[0])
        task_map = np.zeros((m, 2))
        phi0 = np.zeros(m)
        S = np.zeros((m, nv))
        for i in range(m):
            found = False
            for row in range(6):
                for sg in (1.0, -1.0):
                    if not found and np.allclose(sg * J6[row], Jt[i], rtol=0.0, atol=1e-12) \
                            and np.any(J6[row] != 0.0):
                        task_map[i] = (row, sg)
                        found = True
            if not found:
                raise ModelError(f"robot {robot.name!r}: task row {i} is not a row of the frame "
                                 f"Jacobian of {robot.task_frame!r}; the compiled controllers "
                                 f"need a task made of frame position and planar angle rows")
            if task_map[i, 0] >= 3:
                S[i] = Jt[i]
                phi0[i] = robot.task_pose(qs[0])[i] - S[i] @ qs[0]
        self.task_map, self.phi0, self.S = task_map, phi0, S
        # check the map on a second configuration: Jacobian, pose and drift
        v = rng.uniform(-1.0, 1.0, nv)
        M, nle, J6, p, acc6 = self.evaluate(qs[1], v)
        J, r, jdv = task_coordinates(J6, p, acc6, qs[1], task_map, phi0, S)
        ok = (np.allclose(J, robot.task_jacobian(qs[1]), rtol=0.0, atol=1e-10)
              and np.allclose(r, robot.task_pose(qs[1]), rtol=0.0, atol=1e-10)
              and np.allclose(jdv, robot.task_jacobian_dot_v(qs[1], v), rtol=0.0, atol=1e-10)
              and np.allclose(M, robot.M(qs[1]), rtol=1e-12, atol=1e-12)
              and np.allclose(nle, robot.nle(qs[1], v), rtol=1e-12, atol=1e-12))
        if not ok:
            raise ModelError(f"robot {robot.name!r}: the task map read from the frame "
                             f"{robot.task_frame!r} does not reproduce task_pose / task_jacobian "
                             f"/ task_jacobian_dot_v; the compiled controllers cannot use it")

    def evaluate(self, q, v):
        """(M, nle, J6, p, acc6) at (q, v): four Pinocchio calls."""
        m, d, f = self.model, self.data, self.frame_id
        pin.computeAllTerms(m, d, q, v)
        pin.updateFramePlacement(m, d, f)
        J6 = pin.getFrameJacobian(m, d, f, _LWA)
        acc6 = pin.getFrameClassicalAcceleration(m, d, f, _LWA).vector
        return self.M, self.nle, J6, self.p, acc6

    def jacobian_only(self, q):
        """(J6, p) at q: ``computeFrameJacobian`` and ``updateFramePlacement``."""
        m, d, f = self.model, self.data, self.frame_id
        J6 = pin.computeFrameJacobian(m, d, q, f, _LWA)
        pin.updateFramePlacement(m, d, f)
        return J6, self.p
