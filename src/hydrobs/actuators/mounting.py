"""Mounting kinematics: cylinder length c(q) and actuator Jacobian J_a(q) = dc/dq, closed form.

The HyQ leg's triangle mounts are here; the excavator linkage of chapter 5 (eq. 5.7) is in
:mod:`hydrobs.actuators.excavator_laws` (its ``ExcavatorLinkage`` is re-exported by
:mod:`hydrobs.actuators`).

HyQ leg (chapters 3-4), triangle mounts [MODEL_DATA.md sec. 1, from the HyQ robot code]
    Each cylinder spans a triangle with sides a_i, b_i about the joint axis, opening angle
    theta_i(q_i) = theta0_i + s_i q_i:

    - HFE (joint 1): theta_1 = pi/2 + q_1 + eps_11,                s_1 = +1
    - KFE (joint 2): theta_2 = pi - q_2 - eps_21 - eps_22,         s_2 = -1

    c_i = sqrt(a_i^2 + b_i^2 - 2 a_i b_i cos theta_i)                 (law of cosines)
    J_a,ii = dc_i/dq_i = s_i a_i b_i sin theta_i / c_i                (J_a diagonal)
    J_a,ii' = d^2c_i/dq_i^2 = (a_i b_i cos theta_i - J_a,ii^2) / c_i
    x_p,i = c_i - c_min,i  (c_min = 0.281 m, rod fully retracted), x_p in [0, stroke].

    The law is :func:`hydrobs.actuators.laws.triangle_mount` over the mount's record
    (:meth:`TriangleMount.record`, a :class:`~hydrobs.actuators.laws.TriangleMountParams`);
    the array methods apply it entry by entry.

Sign of the joint torque (tau = J_a^T F)
----------------------------------------
F = A_1 P_1 - A_2 P_2 > 0 (cap-side pressure) pushes the cylinder to extend, i.e. to increase
c. By virtual work, a virtual joint displacement dq changes the length by dc = J_a dq, and
the cylinder does the work F dc = F J_a dq = (J_a^T F)^T dq, so tau = J_a^T F with
J_a = dc/dq exactly (no extra sign), and the power identity tau^T q_dot = F^T c_dot holds
(tested). For the HyQ hind leg over the joint ranges theta_1 lies in (0.46, 2.55) rad and
theta_2 in (0.45, 2.55) rad, so sin theta > 0: J_a,11 > 0 (extending the hip cylinder raises
q1) and J_a,22 < 0 (extending the knee cylinder reduces q2, straightens the knee).

Symbols
-------
=============  ==========  ================================================
thesis         code        meaning [unit]
=============  ==========  ================================================
c              c           pin-to-pin cylinder length [m]
J_a            Ja          dc/dq [m/rad]
a_i, b_i       a, b        triangle sides (HyQ) [m]
eps_11 ...     eps         mounting angle offsets (HyQ) [rad]
=============  ==========  ================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validation import as_vector, check_finite_scalar, check_positive
from ..errors import ParameterError
from . import laws
from ._arrays import elementwise


def _check_length(name: str, value, hi: float = 20.0) -> float:
    v = check_positive(name, value, "m")
    if v > hi:
        raise ParameterError(f"{name} = {v:g} m is outside the plausible range (0, {hi:g}] m for "
                             f"a mounting length; it looks like millimetres passed as metres: "
                             f"multiply by hydrobs.units.MM (1e-3).")
    return v


def _check_angle(name: str, value) -> float:
    v = check_finite_scalar(name, value)
    if abs(v) > 2.0 * math.pi:
        raise ParameterError(f"{name} = {v:g} rad is outside [-2 pi, 2 pi]; it looks like degrees "
                             f"passed as radians: multiply by hydrobs.units.DEG.")
    return v


@dataclass(frozen=True)
class TriangleMount:
    """One cylinder spanning a triangle with sides ``a``, ``b`` about a joint axis.

    Parameters
    ----------
    a, b : float
        Triangle sides from the joint axis to the two cylinder pins [m].
    theta0 : float
        Opening angle between a and b at q = 0 [rad].
    sign : int
        +1 if the opening angle grows with q, -1 if it shrinks: theta = theta0 + sign q.
    c_min : float
        Pin-to-pin length with the rod fully retracted [m] (x_p = c - c_min).
    """

    a: float
    b: float
    theta0: float
    sign: int
    c_min: float

    def __post_init__(self) -> None:
        a = _check_length("a", self.a)
        b = _check_length("b", self.b)
        if a == b:
            raise ParameterError(f"a = b = {a:g} m: the cylinder length would vanish at theta = 0; "
                                 f"the triangle sides must differ")
        theta0 = _check_angle("theta0", self.theta0)
        if self.sign not in (1, -1):
            raise ParameterError(f"sign = {self.sign!r} must be +1 or -1")
        c_min = _check_length("c_min", self.c_min)
        object.__setattr__(self, "_record", laws.TriangleMountParams(
            a=a, b=b, theta0=theta0, sign=float(self.sign), c_min=c_min))

    def record(self) -> laws.TriangleMountParams:
        """The mount as the laws' record (sign as a float)."""
        return self._record

    def length(self, q):
        """Cylinder length c [m] at joint angle q [rad] (scalar or array)."""
        rec = self._record
        return elementwise(lambda x: laws.triangle_mount(rec, x)[0], q)

    def jacobian(self, q):
        """dc/dq [m/rad] at joint angle q [rad]."""
        rec = self._record
        return elementwise(lambda x: laws.triangle_mount(rec, x)[1], q)

    def jacobian_derivative(self, q):
        """d^2c/dq^2 [m/rad^2] at joint angle q [rad]."""
        rec = self._record
        return elementwise(lambda x: laws.triangle_mount(rec, x)[2], q)


@dataclass(frozen=True)
class HyQLegMounting:
    """The two HyQ leg cylinder mounts (HFE, KFE), hind-leg angle convention.

    Parameters
    ----------
    hfe, kfe : TriangleMount
        The hip and knee mounts; see :func:`hydrobs.actuators.presets.hyq_mounting` for the
        HyQ numbers.
    """

    hfe: TriangleMount
    kfe: TriangleMount

    def __post_init__(self) -> None:
        for name in ("hfe", "kfe"):
            if not isinstance(getattr(self, name), TriangleMount):
                raise ParameterError(f"{name} must be a TriangleMount, got "
                                     f"{type(getattr(self, name)).__name__}")

    @property
    def mounts(self) -> tuple[TriangleMount, TriangleMount]:
        """(hfe, kfe): the mount of each joint, in joint order."""
        return (self.hfe, self.kfe)

    @property
    def c_min(self) -> np.ndarray:
        """Retracted pin-to-pin lengths [m], shape (2,)."""
        return np.array([self.hfe.c_min, self.kfe.c_min])

    def lengths(self, q) -> np.ndarray:
        """Cylinder lengths c (2,) [m] at joint angles q (2,) [rad]."""
        q = as_vector("q", q, 2)
        return np.array([laws.triangle_mount(m.record(), float(qi))[0]
                         for m, qi in zip(self.mounts, q)])

    def jacobian(self, q) -> np.ndarray:
        """Diagonal entries (2,) of J_a = dc/dq [m/rad]."""
        q = as_vector("q", q, 2)
        return np.array([laws.triangle_mount(m.record(), float(qi))[1]
                         for m, qi in zip(self.mounts, q)])

    def jacobian_derivative(self, q) -> np.ndarray:
        """Diagonal entries (2,) of dJ_a/dq = d^2c/dq^2 [m/rad^2]."""
        q = as_vector("q", q, 2)
        return np.array([laws.triangle_mount(m.record(), float(qi))[2]
                         for m, qi in zip(self.mounts, q)])

    def jacobian_matrix(self, q) -> np.ndarray:
        """J_a (2, 2) [m/rad] (diagonal)."""
        return np.diag(self.jacobian(q))

    def piston_positions(self, q) -> np.ndarray:
        """Piston positions x_p = c - c_min (2,) [m], 0 = fully retracted."""
        return self.lengths(q) - self.c_min

    def to_dict(self) -> dict:
        return {k: {"a": m.a, "b": m.b, "theta0": m.theta0, "sign": m.sign, "c_min": m.c_min}
                for k, m in (("hfe", self.hfe), ("kfe", self.kfe))}
