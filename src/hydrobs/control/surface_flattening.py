"""Trajectory generation of the surface-flattening task (eqs. 5.1, 5.36-5.38).

The operator gives the bucket orientation ``phi`` and the arm speed ``qdot_2`` (joystick); the
generator returns the boom, arm and bucket references that keep the bucket tip on the target
line through ``A = (x_0, y_0)`` with slope ``theta``:

    x = L1 cos q1 + L2 cos(q1 + q2) + L3 cos(q1 + q2 + q3)
    y = L1 sin q1 + L2 sin(q1 + q2) + L3 sin(q1 + q2 + q3)            (5.1)
    phi = q1 + q2 + q3

    (x - x_0) sin(theta) - (y - y_0) cos(theta) = 0                    (5.36)

    q1 = +-gamma - gamma_1                                             (5.37)
    gamma_1 = atan2(L2 sin q2 sin th + (L1 + L2 cos q2) cos th,
                    (L1 + L2 cos q2) sin th - L2 sin q2 cos th)
    gamma   = arccos( ((L3 sin phi - y_0) cos th - (L3 cos phi - x_0) sin th)
                      / sqrt(L1^2 + L2^2 + 2 L1 L2 cos q2) )           (5.38)

and ``q3 = phi - q1 - q2``. (5.38) is used as printed; a test checks the tip lies on the line
to 1e-9 m. The ``+`` branch of (5.37) is the boom-up pose of an excavator (``branch=+1``).

Derivatives (not in the thesis, derived here): with ``psi = q1 - theta`` the constraint reads
``g(psi, q2) = L1 sin psi + L2 sin(psi + q2) = const`` for constant ``phi``, so

    g_psi qdot_1 + g_q2 qdot_2 = 0
    g_psi qddot_1 + g_psipsi qdot_1^2 + 2 g_psiq2 qdot_1 qdot_2 + g_q2q2 qdot_2^2 + g_q2 qddot_2 = 0

with ``g_psi = L1 cos psi + L2 cos(psi + q2)``, ``g_q2 = L2 cos(psi + q2)``,
``g_psipsi = -L1 sin psi - L2 sin(psi + q2)``, ``g_psiq2 = g_q2q2 = -L2 sin(psi + q2)``, and
``qdot_3 = -qdot_1 - qdot_2``. Task references follow from (5.2): ``rdot_d = J qdot_d``,
``rddot_d = J qddot_d + Jdot qdot_d``.

Arm-speed signal (Fig. 5-7 is not in the text): zero until ``t_start`` (1 s), then a constant
``speed`` [rad/s] (:class:`ArmSpeedProfile`). The step makes ``qddot_2`` an impulse at
``t_start``; the generator returns ``qddot_2 = 0`` on both sides (the reference velocity jumps,
as in the thesis, where the control forces "abruptly rise at 1 second").

Every formula above is written once as a jitable scalar law (:mod:`hydrobs._jit`):
:func:`excavator_pose`, :func:`excavator_jacobian`, :func:`excavator_jacobian_dot_v` (5.1-5.3),
:func:`arm_speed_sample`, :func:`boom_angle_law` (5.37-5.38, NaN where the line cannot be
reached) and :func:`surface_flattening_sample` (the whole reference at one time); the classes
below call them, and so do the compiled chapter-5 controller ticks.

Symbols
-------
=========  ===============  ==========================================
thesis     code             meaning [unit]
=========  ===============  ==========================================
L1..L3     ``L1``..``L3``   boom, arm, bucket lengths [m] (Table 5-1)
theta      ``theta``        surface slope [rad]
x0, y0     ``x0``, ``y0``   a point of the surface [m]
phi        ``phi``          bucket orientation [rad]
qdot_2     ``speed``        arm-speed signal [rad/s]
=========  ===============  ==========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import jitable
from .._validation import as_vector, check_finite_scalar, check_nonnegative, check_positive
from ..errors import ParameterError


# ------------------------------------------------------------------------------ laws
@jitable
def excavator_pose(L1, L2, L3, q1, q2, q3):
    """``(x, y, phi)`` of eq. 5.1 [m, m, rad]."""
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    return (L1 * math.cos(a1) + L2 * math.cos(a2) + L3 * math.cos(a3),
            L1 * math.sin(a1) + L2 * math.sin(a2) + L3 * math.sin(a3),
            a3)


@jitable
def excavator_jacobian(L1, L2, L3, q1, q2, q3, J):
    """``J = dr/dq`` (eq. 5.3) written into the (3, 3) array J."""
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    s0, s1, s2 = L1 * math.sin(a1), L2 * math.sin(a2), L3 * math.sin(a3)
    c0, c1, c2 = L1 * math.cos(a1), L2 * math.cos(a2), L3 * math.cos(a3)
    J[0, 0] = -(s0 + s1 + s2)
    J[0, 1] = -(s1 + s2)
    J[0, 2] = -s2
    J[1, 0] = c0 + c1 + c2
    J[1, 1] = c1 + c2
    J[1, 2] = c2
    J[2, 0] = 1.0
    J[2, 1] = 1.0
    J[2, 2] = 1.0


@jitable
def excavator_jacobian_dot_v(L1, L2, L3, q1, q2, q3, v1, v2, v3):
    """``Jdot(q, v) v`` of eq. 5.2: (x, y, phi) components."""
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    w1, w2, w3 = v1, v1 + v2, v1 + v2 + v3
    x = -(L1 * math.cos(a1) * w1 ** 2 + L2 * math.cos(a2) * w2 ** 2
          + L3 * math.cos(a3) * w3 ** 2)
    y = -(L1 * math.sin(a1) * w1 ** 2 + L2 * math.sin(a2) * w2 ** 2
          + L3 * math.sin(a3) * w3 ** 2)
    return x, y, 0.0


@jitable
def arm_speed_sample(t, q2_start, speed, t_start):
    """(q2, qdot_2, qddot_2) of the arm-speed signal at t (qddot_2 = 0 on both sides of the
    step)."""
    if t < t_start:
        return q2_start, 0.0, 0.0
    return q2_start + speed * (t - t_start), speed, 0.0


@jitable
def boom_angle_law(q2, phi, L1, L2, L3, theta, x0, y0, branch):
    """(q1 of eqs. 5.37-5.38 wrapped to (-pi, pi], cos gamma); q1 is NaN when the line cannot
    be reached (|cos gamma| > 1)."""
    s2, c2, st, ct = math.sin(q2), math.cos(q2), math.sin(theta), math.cos(theta)
    gamma_1 = math.atan2(L2 * s2 * st + (L1 + L2 * c2) * ct, (L1 + L2 * c2) * st - L2 * s2 * ct)
    arg = (((L3 * math.sin(phi) - y0) * ct - (L3 * math.cos(phi) - x0) * st)
           / math.sqrt(L1 ** 2 + L2 ** 2 + 2.0 * L1 * L2 * c2))
    if abs(arg) > 1.0:
        return math.nan, arg
    q1 = branch * math.acos(arg) - gamma_1
    return math.atan2(math.sin(q1), math.cos(q1)), arg


@jitable
def surface_flattening_sample(t, L1, L2, L3, theta, x0, y0, phi, q2_start, speed, t_start,
                              branch, out):
    """The reference at time t written into ``out`` (18,): q, qd, qdd (joints, eqs. 5.37-5.38
    and their derivatives), r, rd, rdd (task, eqs. 5.1-5.2), 3 entries each."""
    q2, qd2, qdd2 = arm_speed_sample(t, q2_start, speed, t_start)
    q1 = boom_angle_law(q2, phi, L1, L2, L3, theta, x0, y0, branch)[0]
    q3 = phi - q1 - q2
    psi = q1 - theta
    g_psi = L1 * math.cos(psi) + L2 * math.cos(psi + q2)
    g_q2 = L2 * math.cos(psi + q2)
    g_psipsi = -L1 * math.sin(psi) - L2 * math.sin(psi + q2)
    g_x = -L2 * math.sin(psi + q2)          # g_psiq2 = g_q2q2
    qd1 = -g_q2 * qd2 / g_psi
    qdd1 = -(g_psipsi * qd1 ** 2 + 2.0 * g_x * qd1 * qd2 + g_x * qd2 ** 2 + g_q2 * qdd2) / g_psi
    qd3 = -qd1 - qd2
    qdd3 = -qdd1 - qdd2
    J = np.empty((3, 3))
    excavator_jacobian(L1, L2, L3, q1, q2, q3, J)
    x, y, ph = excavator_pose(L1, L2, L3, q1, q2, q3)
    dx, dy, dph = excavator_jacobian_dot_v(L1, L2, L3, q1, q2, q3, qd1, qd2, qd3)
    out[0], out[1], out[2] = q1, q2, q3
    out[3], out[4], out[5] = qd1, qd2, qd3
    out[6], out[7], out[8] = qdd1, qdd2, qdd3
    out[9], out[10], out[11] = x, y, ph
    drift = (dx, dy, dph)
    for i in range(3):
        out[12 + i] = J[i, 0] * qd1 + J[i, 1] * qd2 + J[i, 2] * qd3
        out[15 + i] = J[i, 0] * qdd1 + J[i, 1] * qdd2 + J[i, 2] * qdd3 + drift[i]


@dataclass(frozen=True)
class ExcavatorKinematics:
    """Planar kinematics of eq. 5.1 (boom, arm, bucket).

    Attributes
    ----------
    L1, L2, L3 : float
        Boom, arm and bucket lengths [m] (Table 5-1: 1.692, 0.851, 0.580).
    """

    L1: float = 1.692
    L2: float = 0.851
    L3: float = 0.580

    def __post_init__(self) -> None:
        for name in ("L1", "L2", "L3"):
            check_positive(name, getattr(self, name), "m")

    def pose(self, q) -> np.ndarray:
        """``r = [x, y, phi]`` of eq. 5.1."""
        q1, q2, q3 = (float(v) for v in as_vector("q", q, 3))
        return np.array(excavator_pose(self.L1, self.L2, self.L3, q1, q2, q3))

    def jacobian(self, q) -> np.ndarray:
        """``J = dr/dq`` (eq. 5.3), (3, 3)."""
        q1, q2, q3 = (float(v) for v in as_vector("q", q, 3))
        J = np.empty((3, 3))
        excavator_jacobian(self.L1, self.L2, self.L3, q1, q2, q3, J)
        return J

    def jacobian_dot_v(self, q, v) -> np.ndarray:
        """``Jdot(q, v) v`` of eq. 5.2 (3,)."""
        q1, q2, q3 = (float(x) for x in as_vector("q", q, 3))
        v1, v2, v3 = (float(x) for x in as_vector("v", v, 3))
        return np.array(excavator_jacobian_dot_v(self.L1, self.L2, self.L3, q1, q2, q3,
                                                 v1, v2, v3))


@dataclass(frozen=True)
class TargetSurface:
    """The straight target line of eq. 5.36.

    Attributes
    ----------
    theta : float
        Slope angle [rad].
    x0, y0 : float
        A point A of the line [m].
    """

    theta: float
    x0: float
    y0: float

    def __post_init__(self) -> None:
        check_finite_scalar("theta", self.theta)
        check_finite_scalar("x0", self.x0)
        check_finite_scalar("y0", self.y0)

    def residual(self, x: float, y: float) -> float:
        """Left side of (5.36): the signed distance [m] of (x, y) from the line (sign:
        ``-n . (p - A)`` with ``n = (-sin theta, cos theta)``)."""
        return (x - self.x0) * math.sin(self.theta) - (y - self.y0) * math.cos(self.theta)

    def points(self, s) -> np.ndarray:
        """Points of the line at arc lengths ``s`` from A, shape (len(s), 2)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return np.column_stack([self.x0 + s * math.cos(self.theta),
                                self.y0 + s * math.sin(self.theta)])


@dataclass(frozen=True)
class ArmSpeedProfile:
    """The operator's arm-speed joystick signal: zero until ``t_start``, then ``speed``.

    Attributes
    ----------
    q2_start : float
        Arm angle at t = 0 [rad].
    speed : float
        Constant arm speed after ``t_start`` [rad/s].
    t_start : float
        Time of the step [s] (thesis: 1 s).
    """

    q2_start: float
    speed: float
    t_start: float = 1.0

    def __post_init__(self) -> None:
        check_finite_scalar("q2_start", self.q2_start)
        check_finite_scalar("speed", self.speed)
        check_nonnegative("t_start", self.t_start, "s")

    def __call__(self, t: float) -> tuple[float, float, float]:
        """(q2, qdot_2, qddot_2) at time t (qddot_2 = 0 on both sides of the step)."""
        return arm_speed_sample(float(t), self.q2_start, self.speed, self.t_start)

    def q2_range(self, t_end: float) -> tuple[float, float]:
        """Smallest and largest arm angle over [0, t_end] [rad]."""
        q2_end = self(t_end)[0]
        return min(self.q2_start, q2_end), max(self.q2_start, q2_end)


@dataclass(frozen=True)
class ReferenceSample:
    """References at one time: joints (5.37-5.38) and task (5.1-5.2)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    r: np.ndarray
    rd: np.ndarray
    rdd: np.ndarray


def boom_angle(q2: float, phi: float, surface: TargetSurface, kin: ExcavatorKinematics,
               branch: int = 1) -> float:
    """q1 of eqs. 5.37-5.38 for arm angle ``q2`` and bucket orientation ``phi`` [rad].

    Raises ParameterError when the line cannot be reached (|cos gamma| > 1)."""
    th, x0, y0 = surface.theta, surface.x0, surface.y0
    q1, arg = boom_angle_law(float(q2), float(phi), kin.L1, kin.L2, kin.L3, th, x0, y0,
                             float(branch))
    if abs(arg) > 1.0:
        raise ParameterError(
            f"the target line (theta = {math.degrees(th):g} deg through ({x0:g}, {y0:g}) m) "
            f"cannot be reached with arm angle q2 = {math.degrees(q2):.2f} deg and bucket "
            f"orientation phi = {math.degrees(phi):.2f} deg (cos gamma = {arg:.4f} outside "
            f"[-1, 1]); choose an arm-speed profile that keeps the tip within reach")
    return q1


@dataclass(frozen=True)
class SurfaceFlatteningReference:
    """Reference generator of the surface-flattening task (eqs. 5.36-5.38).

    Attributes
    ----------
    surface : TargetSurface
        The target line.
    phi : float
        Bucket orientation held by the operator [rad].
    arm : ArmSpeedProfile
        The arm-speed joystick signal.
    kinematics : ExcavatorKinematics
        Link lengths of eq. 5.1.
    branch : int
        +1 or -1, the sign in (5.37) (+1: boom-up pose).
    """

    surface: TargetSurface
    phi: float
    arm: ArmSpeedProfile
    kinematics: ExcavatorKinematics = ExcavatorKinematics()
    branch: int = 1

    def __post_init__(self) -> None:
        check_finite_scalar("phi", self.phi)
        if self.branch not in (1, -1):
            raise ParameterError(f"branch = {self.branch!r} must be +1 or -1 (the sign of gamma "
                                 f"in eq. 5.37; +1 is the boom-up pose)")
        boom_angle(self.arm.q2_start, self.phi, self.surface, self.kinematics, self.branch)

    def law_constants(self) -> tuple:
        """The arguments after ``t`` of :func:`surface_flattening_sample` (floats)."""
        kin, s, arm = self.kinematics, self.surface, self.arm
        return (kin.L1, kin.L2, kin.L3, s.theta, s.x0, s.y0, self.phi, arm.q2_start, arm.speed,
                arm.t_start, float(self.branch))

    def __call__(self, t: float) -> ReferenceSample:
        q2 = self.arm(t)[0]
        boom_angle(q2, self.phi, self.surface, self.kinematics, self.branch)   # reachable?
        out = np.empty(18)
        surface_flattening_sample(float(t), *self.law_constants(), out)
        return ReferenceSample(q=out[0:3], qd=out[3:6], qdd=out[6:9], r=out[9:12],
                               rd=out[12:15], rdd=out[15:18])

    def check_range(self, t_end: float, q_min=None, q_max=None) -> None:
        """Check the reference is defined (and within joint limits, if given) on [0, t_end]."""
        for t in np.linspace(0.0, t_end, 51):
            s = self(float(t))
            if q_min is not None and np.any(s.q < np.asarray(q_min) - 1e-12):
                raise ParameterError(f"reference joint angles {np.degrees(s.q).round(2)} deg at "
                                     f"t = {t:g} s fall below the joint limits "
                                     f"{np.degrees(q_min).round(2)} deg; shorten the arm motion")
            if q_max is not None and np.any(s.q > np.asarray(q_max) + 1e-12):
                raise ParameterError(f"reference joint angles {np.degrees(s.q).round(2)} deg at "
                                     f"t = {t:g} s exceed the joint limits "
                                     f"{np.degrees(q_max).round(2)} deg; shorten the arm motion")
