"""The hydraulic laws, each written once as a scalar function over named parameter records.

Every other form calls these functions: the plants' compiled right-hand sides (numba kernels,
:mod:`hydrobs._jit`), their uncompiled references (the same kernels' ``py_func``), the array API
of :mod:`hydrobs.actuators` (:class:`~hydrobs.actuators.hydraulics.HydraulicActuators`,
:class:`~hydrobs.actuators.valve.ServoValve`, ...) and the observers' and controllers' model
terms. One cylinder per call: a plant or controller with n cylinders loops over them.

Equations (one cylinder; thesis numbers)
----------------------------------------
    c = sqrt(a^2 + b^2 - 2 a b cos th),  th = th_0 + s q              triangle mount
    J_a = dc/dq = s a b sin th / c,  J_a' = (a b cos th - J_a^2) / c
    x_p = c - c_min,  V_1 = V_01 + A_1 (x_p - x_ref),  V_2 = V_02 - A_2 (x_p - x_ref)
    Q_1 = k u r(P_s - P_1) (u >= 0) or k u r(P_1 - P_r) (u < 0)         (3.8)
    Q_2 = k u r(P_2 - P_r) (u >= 0) or k u r(P_s - P_2) (u < 0)
    r(x) = sgn(x) sqrt|x|  (delta = 0),  x / (x^2 + delta^2)^(1/4)  (delta > 0)
    q_L = C_0 dP + C_t sgn(dP) sqrt|dP|,  dP = P_1 - P_2               (3.7)
    P1_dot = beta_e / V_1 (-A_1 c_dot - q_L + Q_1) + w_1                (3.6)
    P2_dot = beta_e / V_2 ( A_2 c_dot + q_L - Q_2) + w_2
    x_3 = A_1 P_1 - A_2 P_2                                             (3.5)
    f_1 = g_1 k R_1 + g_2 k R_2,  g_i = A_i beta_e / V_i               (3.11)
    f_2 = g_1 (A_1 c_dot + C_0 dP) + g_2 (A_2 c_dot + C_0 dP)
    f_3 = (g_1 + g_2) sgn(dP) sqrt|dP|
    R_1, R_2 as Q_1/(k u), Q_2/(k u) with the differences clamped at 0 (R >= 0)
    F_stop = max(-k_s x_p - d_s c_dot, 0) (x_p < 0),
             min(-k_s (x_p - L) - d_s c_dot, 0) (x_p > L), else 0       end stops
    F_a = d_v v + d_c tanh(v / v_s)                                     (3.3) friction
    F_a = sqrt(2e)(F_brk - F_c) exp(-(v/v_St)^2) v/v_St + F_c tanh(v/v_Coul) + f_v v
                                                                         Simscape friction
    delta = (p_w - p) . n,  F_c = max(k delta - d (p_dot . n), 0) n (delta > 0), else 0
                                                                         spring wall (4.1)

A plant that offers several friction laws at one place (the leg's cylinders and joints) uses
:class:`FrictionLawParams` and :func:`friction_law`: one record type for every built-in law,
the law selected by its ``kind``, so records of different laws fit one array of records.

The operation order of each line is the one the plant has always used, so results did not
move when the laws moved here. Units: SI (Pa, m, m^2, m^3, m^3/s, N, V, rad).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .._jit import jitable

__all__ = ["CylinderParams", "ValveParams", "TriangleMountParams", "TanhViscousParams",
           "SimscapeParams", "signed_root", "triangle_mount", "chamber_volumes", "valve_flows",
           "internal_leakage", "pressure_rates", "load_force", "control_terms", "end_stop_force",
           "tanh_viscous_friction", "simscape_friction", "no_friction", "saturate", "saturate_into",
           "CylinderRates", "cylinder_rates", "FrictionLawParams", "FRICTION_NONE",
           "FRICTION_TANH_VISCOUS", "FRICTION_SIMSCAPE", "friction_law", "SpringWallParams",
           "spring_wall"]


class CylinderParams(NamedTuple):
    """One cylinder: areas A1, A2 [m^2], dead volumes V01, V02 [m^3] at piston position
    x_ref [m], stroke L [m], end-stop stiffness k_stop [N/m] and damping d_stop [N s/m]."""

    A1: float
    A2: float
    V01: float
    V02: float
    x_ref: float
    stroke: float
    k_stop: float
    d_stop: float


class ValveParams(NamedTuple):
    """One servo valve: k = k_q k_u [m^3/(s V sqrt(Pa))], supply/return P_s, P_r [Pa], voltage
    limit u_max [V], regularisation pressure dp_smooth [Pa] (0 = exact signed root)."""

    k: float
    P_s: float
    P_r: float
    u_max: float
    dp_smooth: float


class TriangleMountParams(NamedTuple):
    """A cylinder on a triangle about the joint: sides a, b [m], opening angle theta0 [rad] at
    q = 0, sign (+1/-1, as a float) with theta = theta0 + sign q, retracted length c_min [m]."""

    a: float
    b: float
    theta0: float
    sign: float
    c_min: float


class TanhViscousParams(NamedTuple):
    """F = d_v v + d_c tanh(v / v_s): d_c [N or N m], d_v [N s/m or N m s/rad], v_s [m/s]."""

    d_c: float
    d_v: float
    v_s: float


class SimscapeParams(NamedTuple):
    """Simscape friction: F_brk, F_c [N], f_v [N s/m], v_brk [m/s]."""

    F_brk: float
    F_c: float
    f_v: float
    v_brk: float


class FrictionLawParams(NamedTuple):
    """One of the built-in friction laws as one record type: ``kind`` selects the law
    (:data:`FRICTION_NONE`, :data:`FRICTION_TANH_VISCOUS`, :data:`FRICTION_SIMSCAPE`) and the
    record of that law is the one read (the other holds any numbers, zeros by convention)."""

    kind: float
    tanh_viscous: TanhViscousParams
    simscape: SimscapeParams


class SpringWallParams(NamedTuple):
    """A unilateral spring(-damper) wall in the plane: a point (point_x, point_y) [m] of its
    surface, the unit normal (normal_x, normal_y) into free space, stiffness [N/m], damping
    [N s/m] while penetrating."""

    point_x: float
    point_y: float
    normal_x: float
    normal_y: float
    stiffness: float
    damping: float


#: :attr:`FrictionLawParams.kind` of no friction, of :func:`tanh_viscous_friction` and of
#: :func:`simscape_friction`.
FRICTION_NONE = 0.0
FRICTION_TANH_VISCOUS = 1.0
FRICTION_SIMSCAPE = 2.0

_SQRT_2E = math.sqrt(2.0 * math.e)
_SQRT_2 = math.sqrt(2.0)


@jitable
def saturate(u, u_max):
    """u clipped to [-u_max, u_max] (eq. 3.46); NaN passes through."""
    if u > u_max:
        return u_max
    if u < -u_max:
        return -u_max
    return u


@jitable
def saturate_into(u, out, u_max) -> int:
    """``out[i] = saturate(u[i], u_max[i])`` for every input (eq. 3.46; ``u``, ``out`` arrays,
    ``u_max`` a sequence); returns how many entries were clipped (``|u_i| > u_max_i``; a NaN
    passes through and is not counted)."""
    n = 0
    for i in range(len(u_max)):
        ui = u[i]
        if ui > u_max[i] or ui < -u_max[i]:
            n += 1
        out[i] = saturate(ui, u_max[i])
    return n


@jitable
def signed_root(d, delta):
    """r(d) = sgn(d) sqrt|d| (delta = 0) or d / (d^2 + delta^2)^(1/4) (delta > 0) [sqrt(Pa)]."""
    if delta > 0.0:
        return d / math.sqrt(math.sqrt(d * d + delta * delta))
    if d >= 0.0:
        return math.sqrt(d)
    return -math.sqrt(-d)


@jitable
def triangle_mount(m, q):
    """(c [m], J_a = dc/dq [m/rad], J_a' = d^2c/dq^2 [m/rad^2]) of a triangle mount at joint
    angle q [rad]."""
    ab = m.a * m.b
    th = m.theta0 + m.sign * q
    c = math.sqrt((m.a * m.a + m.b * m.b) - 2.0 * ab * math.cos(th))
    J = m.sign * ab * math.sin(th) / c
    Jp = (ab * math.cos(th) - J * J) / c
    return c, J, Jp


@jitable
def chamber_volumes(cyl, x_p):
    """(V_1, V_2) [m^3] at piston position x_p [m]."""
    y = x_p - cyl.x_ref
    return cyl.V01 + cyl.A1 * y, cyl.V02 - cyl.A2 * y


@jitable
def valve_flows(valve, u, P1, P2):
    """(Q_1 into chamber 1, Q_2 out of chamber 2) [m^3/s] of eq. 3.8 at voltage u [V] (used as
    given: saturate first) and pressures P1, P2 [Pa]."""
    if u >= 0.0:
        da = valve.P_s - P1
        db = P2 - valve.P_r
    else:
        da = P1 - valve.P_r
        db = valve.P_s - P2
    ku = valve.k * u
    return ku * signed_root(da, valve.dp_smooth), ku * signed_root(db, valve.dp_smooth)


@jitable
def internal_leakage(C0, C_t, P1, P2):
    """q_L [m^3/s] from chamber 1 to 2, eq. 3.7 (C0 [m^3/(s Pa)], C_t [m^3/(s sqrt(Pa))])."""
    dP = P1 - P2
    if dP >= 0.0:
        return C0 * dP + C_t * math.sqrt(dP)
    return C0 * dP + -C_t * math.sqrt(-dP)


@jitable
def pressure_rates(beta_e, V1, V2, A1, A2, c_dot, Q1, Q2, q_L, w1, w2):
    """(P1_dot, P2_dot) [Pa/s] of eq. 3.6."""
    return (beta_e / V1 * (-A1 * c_dot - q_L + Q1) + w1,
            beta_e / V2 * (A2 * c_dot + q_L - Q2) + w2)


@jitable
def load_force(A1, A2, P1, P2):
    """x_3 = A_1 P_1 - A_2 P_2 [N] (eq. 3.5)."""
    return A1 * P1 - A2 * P2


@jitable
def control_terms(sign_u, beta_e, V1, V2, A1, A2, c_dot, P1, P2, k, P_s, P_r, C0):
    """(f_1 [N/(s V)], f_2 [N/s], f_3 [N sqrt(Pa)/m^3]) of eq. 3.11 for the valve ports that
    ``sign_u`` selects (>= 0: u >= 0), so that x3_dot = f_1 u - f_2 - f_3 C_t + f."""
    if sign_u >= 0.0:
        R1 = math.sqrt(max(P_s - P1, 0.0))
        R2 = math.sqrt(max(P2 - P_r, 0.0))
    else:
        R1 = math.sqrt(max(P1 - P_r, 0.0))
        R2 = math.sqrt(max(P_s - P2, 0.0))
    g1 = A1 * beta_e / V1
    g2 = A2 * beta_e / V2
    dP = P1 - P2
    f1 = g1 * k * R1 + g2 * k * R2
    f2 = g1 * (A1 * c_dot + C0 * dP) + g2 * (A2 * c_dot + C0 * dP)
    if dP > 0.0:
        s = 1.0
    elif dP < 0.0:
        s = -1.0
    else:
        s = 0.0
    f3 = (g1 + g2) * math.sqrt(abs(dP)) * s
    return f1, f2, f3


@jitable
def end_stop_force(cyl, x_p, c_dot):
    """End-stop force [N] (positive extends): a spring-damper beyond [0, stroke] that only
    pushes back; 0 inside the stroke."""
    if x_p < 0.0:
        return max(-cyl.k_stop * x_p - cyl.d_stop * c_dot, 0.0)
    if x_p > cyl.stroke:
        return min(-cyl.k_stop * (x_p - cyl.stroke) - cyl.d_stop * c_dot, 0.0)
    return 0.0


@jitable
def tanh_viscous_friction(p, v):
    """F = d_v v + d_c tanh(v / v_s) (eq. 3.3; joint friction of eq. 3.2 likewise)."""
    return p.d_v * v + p.d_c * math.tanh(v / p.v_s)


@jitable
def simscape_friction(p, v):
    """Simscape translational friction (Stribeck + Coulomb + viscous), chapter 4."""
    x = v / (p.v_brk * _SQRT_2)
    return (_SQRT_2E * (p.F_brk - p.F_c) * math.exp(-x * x) * x
            + p.F_c * math.tanh(v / (p.v_brk / 10.0)) + p.f_v * v)


@jitable
def no_friction(p, v):
    """No friction: 0."""
    return 0.0


@jitable
def friction_law(f, v):
    """The built-in friction law that ``f`` (:class:`FrictionLawParams`) selects, at v."""
    if f.kind == FRICTION_TANH_VISCOUS:
        return tanh_viscous_friction(f.tanh_viscous, v)
    if f.kind == FRICTION_SIMSCAPE:
        return simscape_friction(f.simscape, v)
    return 0.0


@jitable
def spring_wall(w, p_x, p_y, v_x, v_y):
    """(F_x, F_y [N], delta [m]): the force of wall ``w`` (:class:`SpringWallParams`) on a
    point at (p_x, p_y) [m] moving at (v_x, v_y) [m/s], and its penetration delta (> 0 inside
    the wall). The damper acts only while penetrating and the wall never pulls."""
    nx = w.normal_x
    ny = w.normal_y
    delta = (w.point_x - p_x) * nx + (w.point_y - p_y) * ny
    if delta <= 0.0:
        return 0.0, 0.0, delta
    f = w.stiffness * delta - w.damping * (v_x * nx + v_y * ny)
    if f <= 0.0:
        return 0.0, 0.0, delta
    return f * nx, f * ny, delta


class CylinderRates(NamedTuple):
    """The hydraulic state of one cylinder at one instant (all SI)."""

    P1_dot: float
    P2_dot: float
    x_3: float
    c: float
    J_a: float
    c_dot: float
    x_p: float
    V1: float
    V2: float
    Q1: float
    Q2: float
    q_L: float


@jitable
def cylinder_rates(cyl, valve, mount, beta_e, C0, q, v, P1, P2, u, C_t, w1, w2):
    """One valve-controlled cylinder on a triangle mount: pressure rates (3.6) with the flows
    (3.8) at the *saturated* voltage, the leakage (3.7) and w1, w2 [Pa/s], plus the
    intermediate signals (:class:`CylinderRates`)."""
    u = saturate(u, valve.u_max)
    c, J, _ = triangle_mount(mount, q)
    cd = J * v
    x_p = c - mount.c_min
    V1, V2 = chamber_volumes(cyl, x_p)
    Q1, Q2 = valve_flows(valve, u, P1, P2)
    qL = internal_leakage(C0, C_t, P1, P2)
    P1d, P2d = pressure_rates(beta_e, V1, V2, cyl.A1, cyl.A2, cd, Q1, Q2, qL, w1, w2)
    return CylinderRates(P1d, P2d, load_force(cyl.A1, cyl.A2, P1, P2), c, J, cd, x_p, V1, V2,
                         Q1, Q2, qL)
