"""Mounting kinematics: cylinder length c(q) and actuator Jacobian J_a(q) = dc/dq, closed form.

Two mountings are provided:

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

Excavator (chapter 5), eq. 5.7 with Table 5-2 (bucket through a four-bar):

    c_1 = sqrt(a1^2 + b1^2 - 2 a1 b1 cos(q1 + alpha1 + alpha2))
    c_2 = sqrt(a2^2 + b2^2 - 2 a2 b2 cos(pi - alpha3 - alpha4 - q2))
    k_3 = sqrt(d3^2 + e3^2 - 2 d3 e3 cos(pi - alpha5 - q3))
    beta_1 = arccos((d3^2 + k3^2 - e3^2) / (2 d3 k3))
    beta_2 = arccos((b3^2 + k3^2 - f3^2) / (2 b3 k3))
    c_3 = sqrt(a3^2 + b3^2 - 2 a3 b3 cos(alpha6 - beta1 - beta2))

    Derivatives (chain rule, written out in :meth:`ExcavatorLinkage.jacobian`):
    dk3/dq3 = -d3 e3 sin(pi - alpha5 - q3) / k3,
    dX1/dk3 = (k3^2 - d3^2 + e3^2) / (2 d3 k3^2),  dbeta1/dk3 = -dX1/dk3 / sqrt(1 - X1^2),
    dX2/dk3 = (k3^2 - b3^2 + f3^2) / (2 b3 k3^2),  dbeta2/dk3 = -dX2/dk3 / sqrt(1 - X2^2),
    dc3/dq3 = -a3 b3 sin(alpha6 - beta1 - beta2) (dbeta1/dk3 + dbeta2/dk3) dk3/dq3 / c3.
    c_i depends on q_i only, so J_a is diagonal (returned as a 3x3 matrix).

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
a1..f3         a1..f3      excavator linkage lengths (Table 5-2) [m]
alpha1..6      alpha       excavator linkage angles (Table 5-2) [rad]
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


@dataclass(frozen=True)
class ExcavatorLinkage:
    """Excavator boom/arm/bucket cylinder linkage, eq. 5.7 (Table 5-2 symbols), SI units.

    Parameters
    ----------
    a1, a2, a3, b1, b2, b3, d3, e3, f3 : float
        Linkage lengths [m] (Table 5-2 gives them in mm).
    alpha : tuple of 6 floats
        alpha_1 .. alpha_6 [rad].
    """

    a1: float
    a2: float
    a3: float
    b1: float
    b2: float
    b3: float
    d3: float
    e3: float
    f3: float
    alpha: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        for name in ("a1", "a2", "a3", "b1", "b2", "b3", "d3", "e3", "f3"):
            _check_length(name, getattr(self, name))
        alpha = tuple(self.alpha)
        if len(alpha) != 6:
            raise ParameterError(f"alpha must hold the 6 angles alpha_1..alpha_6, got {len(alpha)}")
        object.__setattr__(self, "alpha", tuple(_check_angle(f"alpha{i + 1}", v)
                                                for i, v in enumerate(alpha)))

    def _bucket(self, q3: float):
        """Four-bar of the bucket: (c3, dc3/dq3) at q3 [rad]."""
        d3, e3, f3, a3, b3 = self.d3, self.e3, self.f3, self.a3, self.b3
        al5, al6 = self.alpha[4], self.alpha[5]
        th3 = math.pi - al5 - q3
        k3 = math.sqrt(d3 * d3 + e3 * e3 - 2.0 * d3 * e3 * math.cos(th3))
        X1 = (d3 * d3 + k3 * k3 - e3 * e3) / (2.0 * d3 * k3)
        X2 = (b3 * b3 + k3 * k3 - f3 * f3) / (2.0 * b3 * k3)
        if not (-1.0 < X2 < 1.0) or not (-1.0 < X1 < 1.0):
            raise ParameterError(
                f"q3 = {q3:g} rad: the bucket four-bar of eq. 5.7 cannot close there (k3 = "
                f"{k3:g} m must lie strictly between |b3 - f3| = {abs(b3 - f3):g} m and "
                f"b3 + f3 = {b3 + f3:g} m); eq. 5.7 is smooth for q3 in "
                f"{[tuple(round(v, 3) for v in r) for r in self.q3_ranges()]} rad (mod 2 pi)")
        beta1 = math.acos(X1)
        beta2 = math.acos(X2)
        phi = al6 - beta1 - beta2
        c3 = math.sqrt(a3 * a3 + b3 * b3 - 2.0 * a3 * b3 * math.cos(phi))
        dk3 = -d3 * e3 * math.sin(th3) / k3
        dX1 = (k3 * k3 - d3 * d3 + e3 * e3) / (2.0 * d3 * k3 * k3)
        dX2 = (k3 * k3 - b3 * b3 + f3 * f3) / (2.0 * b3 * k3 * k3)
        dbeta1 = -dX1 / math.sqrt(1.0 - X1 * X1)
        dbeta2 = -dX2 / math.sqrt(1.0 - X2 * X2)
        dphi = -(dbeta1 + dbeta2) * dk3
        return c3, a3 * b3 * math.sin(phi) * dphi / c3

    def q3_ranges(self, n: int = 4001) -> tuple[tuple[float, float], tuple[float, float]]:
        """The two q3 intervals [rad] on which eq. 5.7 is smooth, over one period
        q3 in [-alpha5, 2 pi - alpha5].

        k3 depends on cos(theta3), theta3 = pi - alpha5 - q3, so eq. 5.7 (with the principal
        arccos) describes the d3-e3 triangle in either orientation: theta3 in (0, pi)
        (q3 in (-alpha5, pi - alpha5)) or theta3 in (-pi, 0) (q3 in (pi - alpha5,
        2 pi - alpha5)). At theta3 = 0, pi the printed formula has a kink (J_a,33 changes sign)
        and near theta3 = 0 the b3-k3-f3 triangle cannot close (|X2| >= 1). Each interval is
        found on a grid of ``n`` points over the period, edges rounded inwards to the grid.
        The chapter-5 bucket poses (q3 about 110-260 deg, robots/urdf/mini_excavator) lie in
        the second interval.
        """
        d3, e3, f3, b3 = self.d3, self.e3, self.f3, self.b3
        al5 = self.alpha[4]
        out = []
        for lo0, hi0 in ((-al5, math.pi - al5), (math.pi - al5, 2 * math.pi - al5)):
            q = np.linspace(lo0, hi0, n)[1:-1]
            k3 = np.sqrt(d3 ** 2 + e3 ** 2 - 2 * d3 * e3 * np.cos(math.pi - al5 - q))
            X2 = (b3 ** 2 + k3 ** 2 - f3 ** 2) / (2 * b3 * k3)
            ok = np.flatnonzero(np.abs(X2) < 1.0)
            # |X2| < 1 fails only near theta3 = 0, an end of each interval: one block
            out.append((float(q[ok[0]]), float(q[ok[-1]])) if ok.size else (math.nan, math.nan))
        return out[0], out[1]

    def q3_range(self, q3: float = 0.0) -> tuple[float, float]:
        """The smooth interval of :meth:`q3_ranges` that contains q3 [rad] (taken modulo 2 pi
        into [-alpha5, 2 pi - alpha5)); (nan, nan) if q3 lies at a kink or fold."""
        al5 = self.alpha[4]
        qq = (q3 + al5) % (2 * math.pi) - al5
        for lo, hi in self.q3_ranges():
            if lo <= qq <= hi:
                shift = q3 - qq
                return lo + shift, hi + shift
        return (math.nan, math.nan)

    def lengths(self, q) -> np.ndarray:
        """Cylinder lengths c (3,) [m] at joint angles q (3,) [rad] (eq. 5.7)."""
        q = as_vector("q", q, 3)
        al = self.alpha
        c1 = math.sqrt(self.a1 ** 2 + self.b1 ** 2
                       - 2 * self.a1 * self.b1 * math.cos(q[0] + al[0] + al[1]))
        c2 = math.sqrt(self.a2 ** 2 + self.b2 ** 2
                       - 2 * self.a2 * self.b2 * math.cos(math.pi - al[2] - al[3] - q[1]))
        c3, _ = self._bucket(float(q[2]))
        return np.array([c1, c2, c3])

    def jacobian(self, q) -> np.ndarray:
        """J_a = dc/dq (3, 3) [m/rad] (diagonal) at joint angles q (3,) [rad]."""
        q = as_vector("q", q, 3)
        al = self.alpha
        th1 = q[0] + al[0] + al[1]
        c1 = math.sqrt(self.a1 ** 2 + self.b1 ** 2 - 2 * self.a1 * self.b1 * math.cos(th1))
        th2 = math.pi - al[2] - al[3] - q[1]
        c2 = math.sqrt(self.a2 ** 2 + self.b2 ** 2 - 2 * self.a2 * self.b2 * math.cos(th2))
        _, j3 = self._bucket(float(q[2]))
        J = np.zeros((3, 3))
        J[0, 0] = self.a1 * self.b1 * math.sin(th1) / c1
        J[1, 1] = -self.a2 * self.b2 * math.sin(th2) / c2
        J[2, 2] = j3
        return J

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("a1", "a2", "a3", "b1", "b2", "b3", "d3", "e3",
                                              "f3")} | {"alpha": list(self.alpha)}
