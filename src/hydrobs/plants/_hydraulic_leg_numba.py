"""Compiled hydraulics of :class:`~hydrobs.plants.hydraulic_leg.HydraulicLeg` (private, numba).

One numba kernel, ``hydraulics``, computes everything of the plant's right-hand side except
the rigid body: input clipping, mounting kinematics, chamber volumes, valve flows (eq. 3.8),
internal leakage (eq. 3.7), pressure rates (eq. 3.6), cylinder and joint friction, end stops,
the foot force through the closed-form task Jacobian (foot load F_d and spring wall), and the
joint torque tau of eq. 3.1. It writes the inputs of ``pin.aba`` (q, q_dot, tau) into the
first six slots of the plant's parameter vector and returns the four pressure rates; the
Python side then calls ``pin.aba`` once on views of those slots (the rigid body stays
Pinocchio's) and assembles x_dot.

The kernel is one module-level function compiled once for all plants (``cache=True``: the
machine code is stored in ``__pycache__`` and reused by later processes). A plant is
described by one float64 vector ``K`` built once per plant (:func:`param_vector`, layout in
the ``_*`` index constants below): the ``pin.aba`` buffers, the time-signal slots, option
codes (small integers stored as floats) and the constants. Time signals (Python callables
of t: leakage faults C_t(t), matched disturbance w(t), foot load F_d(t)) are evaluated in
Python, once per new stage time, and written into their slots; absent signals keep their
constant values (0, or the constant leakage coefficient / foot force).

The kernel performs the operations of ``HydraulicLeg._deriv_floats_reference`` in the same
order, every term kept (zero-valued ones included), with numba's IEEE semantics (fastmath
off; ``math.sqrt`` is correctly rounded, ``sin``/``cos``/``tanh``/``exp`` call the same C
library as the math module), so its results are bit-identical to the reference's
(``tests/test_hydraulic_leg_fast.py`` checks it for the option combinations at random and
wild states, and on whole simulations). One difference on non-finite input: where the math
module raises (``math.cos(inf)``), the kernel returns NaN, which the simulator reports as a
divergence. Division by zero raises ZeroDivisionError as in Python (numba's default error
model).

Options the kernel does not know (a friction law other than TanhViscousFriction or
SimscapeFriction, a contact environment other than SpringWall) are reported by
:func:`unsupported`; the plant then keeps the generated pure-Python hot path.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pinocchio as pin
from numba import njit

from ..actuators.friction import _SQRT_2E, SimscapeFriction, TanhViscousFriction
from .contact import SpringWall

# ---- layout of the parameter vector K -------------------------------------------------------
# pin.aba buffers, written by the kernel: q1, q2, v1, v2, tau1, tau2
_ABA = 0
# time signals (written by the Python side per stage time): Ct1, Ct2, w11, w12, w21, w22, Fdx, Fdy
_CT1, _CT2, _W11, _W12, _W21, _W22, _FDX, _FDY = range(6, 14)
_UM1, _UM2 = 14, 15                       # u_max per valve [V]
_MC = 16                                  # 2 x (a^2 + b^2, ab, theta0, sign, c_min)
_CYL = 26                                 # 2 x (A1, A2, V01, V02, x_ref, stroke)
_VAL = 38                                 # 2 x (k, P_s, P_r, dp_smooth^2)
_BETA = 46
_C01, _C02 = 47, 48
_STOPS = 49                               # 1.0: end stops on; then k1, d1, k2, d2 at 50..53
_FRIC = 54                                # 4 laws (cyl 1, cyl 2, joint 1, joint 2), 6 slots each:
_FRIC_N = 6                               # code (0 none, 1 tanh-viscous, 2 Simscape), params
_FOOT = 78                                # 1.0: force on the foot (F_d or contact)
_LEG = 79                                 # u1x, u1y, u2x, u2y, s, phx, phy
_WALL = 86                                # 1.0: spring wall; then px, py, nx, ny, k, d at 87..92
_N = 93

_SIGNATURE = ("UniTuple(float64, 4)(float64, float64, float64, float64, float64, float64, "
              "float64, float64, float64, float64, float64[::1])")


@njit(inline="always")
def _friction(K, i, v):
    """Friction law ``i`` of K at velocity v (the laws' force_scalar, same operations)."""
    b = _FRIC + _FRIC_N * i
    code = K[b]
    if code == 1.0:         # TanhViscousFriction: d_v v + d_c tanh(v / v_s)
        return K[b + 1] * v + K[b + 2] * math.tanh(v / K[b + 3])
    if code == 2.0:         # SimscapeFriction (K[b+1] = sqrt(2e) (F_brk - F_c))
        x = v / K[b + 4]
        return (K[b + 1] * math.exp(-x * x) * x + K[b + 2] * math.tanh(v / K[b + 3])
                + K[b + 5] * v)
    return 0.0


@njit(_SIGNATURE, cache=True)
def hydraulics(q1, q2, v1, v2, p11, p12, p21, p22, u1, u2, K):
    """Pressure rates (P11d, P12d, P21d, P22d) [Pa/s]; writes q, q_dot, tau into K[0:6]."""
    um1 = K[_UM1]
    um2 = K[_UM2]
    if u1 > um1:
        u1 = um1
    elif u1 < -um1:
        u1 = -um1
    if u2 > um2:
        u2 = um2
    elif u2 < -um2:
        u2 = -um2

    # mounting kinematics: c = sqrt(a^2 + b^2 - 2ab cos th), J_a = sign ab sin th / c
    th = K[_MC + 2] + K[_MC + 3] * q1
    c1 = math.sqrt(K[_MC] - 2.0 * K[_MC + 1] * math.cos(th))
    J1 = K[_MC + 3] * K[_MC + 1] * math.sin(th) / c1
    th = K[_MC + 7] + K[_MC + 8] * q2
    c2 = math.sqrt(K[_MC + 5] - 2.0 * K[_MC + 6] * math.cos(th))
    J2 = K[_MC + 8] * K[_MC + 6] * math.sin(th) / c2
    cd1 = J1 * v1
    cd2 = J2 * v2

    # chamber volumes (cylinder.py)
    A11 = K[_CYL]
    A21 = K[_CYL + 1]
    A12 = K[_CYL + 6]
    A22 = K[_CYL + 7]
    xp1 = c1 - K[_MC + 4]
    xp2 = c2 - K[_MC + 9]
    V11 = K[_CYL + 2] + A11 * (xp1 - K[_CYL + 4])
    V21 = K[_CYL + 3] - A21 * (xp1 - K[_CYL + 4])
    V12 = K[_CYL + 8] + A12 * (xp2 - K[_CYL + 10])
    V22 = K[_CYL + 9] - A22 * (xp2 - K[_CYL + 10])

    # valve flows, eq. 3.8 (signed root; u = 0 gives no flow)
    k1 = K[_VAL]
    Ps1 = K[_VAL + 1]
    Pr1 = K[_VAL + 2]
    dl1 = K[_VAL + 3]
    k2 = K[_VAL + 4]
    Ps2 = K[_VAL + 5]
    Pr2 = K[_VAL + 6]
    dl2 = K[_VAL + 7]
    if u1 >= 0.0:
        da = Ps1 - p11
        db = p21 - Pr1
    else:
        da = p11 - Pr1
        db = Ps1 - p21
    if dl1 > 0.0:
        Q11 = k1 * u1 * (da / math.sqrt(math.sqrt(da * da + dl1)))
        Q21 = k1 * u1 * (db / math.sqrt(math.sqrt(db * db + dl1)))
    else:
        Q11 = k1 * u1 * (math.sqrt(da) if da >= 0.0 else -math.sqrt(-da))
        Q21 = k1 * u1 * (math.sqrt(db) if db >= 0.0 else -math.sqrt(-db))
    if u2 >= 0.0:
        da = Ps2 - p12
        db = p22 - Pr2
    else:
        da = p12 - Pr2
        db = Ps2 - p22
    if dl2 > 0.0:
        Q12 = k2 * u2 * (da / math.sqrt(math.sqrt(da * da + dl2)))
        Q22 = k2 * u2 * (db / math.sqrt(math.sqrt(db * db + dl2)))
    else:
        Q12 = k2 * u2 * (math.sqrt(da) if da >= 0.0 else -math.sqrt(-da))
        Q22 = k2 * u2 * (math.sqrt(db) if db >= 0.0 else -math.sqrt(-db))

    # internal leakage, eq. 3.7
    Ct1 = K[_CT1]
    Ct2 = K[_CT2]
    dP1 = p11 - p21
    dP2 = p12 - p22
    qL1 = K[_C01] * dP1 + (Ct1 * math.sqrt(dP1) if dP1 >= 0.0 else -Ct1 * math.sqrt(-dP1))
    qL2 = K[_C02] * dP2 + (Ct2 * math.sqrt(dP2) if dP2 >= 0.0 else -Ct2 * math.sqrt(-dP2))

    # pressure dynamics, eq. 3.6
    beta = K[_BETA]
    P11d = beta / V11 * (-A11 * cd1 - qL1 + Q11) + K[_W11]
    P21d = beta / V21 * (A21 * cd1 + qL1 - Q21) + K[_W21]
    P12d = beta / V12 * (-A12 * cd2 - qL2 + Q12) + K[_W12]
    P22d = beta / V22 * (A22 * cd2 + qL2 - Q22) + K[_W22]

    # cylinder forces: hydraulic - friction + end stop; joint friction
    x31 = A11 * p11 - A21 * p21
    x32 = A12 * p12 - A22 * p22
    Fa1 = _friction(K, 0, cd1)
    Fa2 = _friction(K, 1, cd2)
    Fs1 = 0.0
    Fs2 = 0.0
    if K[_STOPS] == 1.0:
        # max(f, 0.0) / min(f, 0.0) of the reference written out (same result, NaN included)
        L1 = K[_CYL + 5]
        L2 = K[_CYL + 11]
        if xp1 < 0.0:
            Fs1 = -K[_STOPS + 1] * xp1 - K[_STOPS + 2] * cd1
            if 0.0 > Fs1:
                Fs1 = 0.0
        elif xp1 > L1:
            Fs1 = -K[_STOPS + 1] * (xp1 - L1) - K[_STOPS + 2] * cd1
            if 0.0 < Fs1:
                Fs1 = 0.0
        if xp2 < 0.0:
            Fs2 = -K[_STOPS + 3] * xp2 - K[_STOPS + 4] * cd2
            if 0.0 > Fs2:
                Fs2 = 0.0
        elif xp2 > L2:
            Fs2 = -K[_STOPS + 3] * (xp2 - L2) - K[_STOPS + 4] * cd2
            if 0.0 < Fs2:
                Fs2 = 0.0
    tf1 = _friction(K, 2, v1)
    tf2 = _friction(K, 3, v2)
    tau1 = J1 * (x31 - Fa1 + Fs1) - tf1
    tau2 = J2 * (x32 - Fa2 + Fs2) - tf2

    # force on the foot through the task Jacobian (closed-form planar chain)
    if K[_FOOT] == 1.0:
        u1x = K[_LEG]
        u1y = K[_LEG + 1]
        u2x = K[_LEG + 2]
        u2y = K[_LEG + 3]
        s = K[_LEG + 4]
        a = s * q1
        cs = math.cos(a)
        sn = math.sin(a)
        r1x = cs * u1x - sn * u1y
        r1y = sn * u1x + cs * u1y
        a = s * (q1 + q2)
        cs = math.cos(a)
        sn = math.sin(a)
        r2x = cs * u2x - sn * u2y
        r2y = sn * u2x + cs * u2y
        j11 = -s * (r1y + r2y)
        j12 = -s * r2y
        j21 = s * (r1x + r2x)
        j22 = s * r2x
        Fcx = 0.0
        Fcy = 0.0
        if K[_WALL] == 1.0:
            # SpringWall.force_scalar(p_x, p_y, p_dot_x, p_dot_y)
            px = K[_LEG + 5] + r1x + r2x
            py = K[_LEG + 6] + r1y + r2y
            vx = j11 * v1 + j12 * v2
            vy = j21 * v1 + j22 * v2
            nx = K[_WALL + 3]
            ny = K[_WALL + 4]
            delta = (K[_WALL + 1] - px) * nx + (K[_WALL + 2] - py) * ny
            if not delta <= 0.0:        # the reference's tests (same result for NaN)
                f = K[_WALL + 5] * delta - K[_WALL + 6] * (vx * nx + vy * ny)
                if not f <= 0.0:
                    Fcx = f * nx
                    Fcy = f * ny
        Fx = K[_FDX] + Fcx
        Fy = K[_FDY] + Fcy
        tau1 += j11 * Fx + j21 * Fy
        tau2 += j12 * Fx + j22 * Fy

    K[_ABA] = q1
    K[_ABA + 1] = q2
    K[_ABA + 2] = v1
    K[_ABA + 3] = v2
    K[_ABA + 4] = tau1
    K[_ABA + 5] = tau2
    return (P11d, P12d, P21d, P22d)


def _friction_slots(law) -> list:
    if law is None:
        return [0.0] * _FRIC_N
    if type(law) is TanhViscousFriction:
        return [1.0, law.d_v, law.d_c, law.v_s, 0.0, 0.0]
    # SimscapeFriction (unsupported() has checked the type)
    return [2.0, _SQRT_2E * (law.F_brk - law.F_c), law.F_c, law.v_Coul, law.v_St, law.f_v]


def unsupported(P: dict) -> str | None:
    """Why the kernel cannot compute this plant (P: HydraulicLeg._fast_params()), or None."""
    for name in ("cf", "jf"):
        for law in P[name]:
            if law is not None and type(law) not in (TanhViscousFriction, SimscapeFriction):
                return f"friction law {type(law).__name__} is not compiled"
    c = P["contact"]
    if c is not None and type(c) is not SpringWall:
        return f"contact environment {type(c).__name__} is not compiled"
    return None


def param_vector(P: dict) -> np.ndarray:
    """The kernel's parameter vector K of one plant (P: HydraulicLeg._fast_params())."""
    (f1, c1), (f2, c2) = P["leak"]
    K = [0.0] * 6
    K += [c1, c2, 0.0, 0.0, 0.0, 0.0, P["Fd_const"][0], P["Fd_const"][1]]
    K += list(P["umax"]) + list(P["mc"]) + list(P["cyl"]) + list(P["val"])
    K += [P["beta"], P["C0"][0], P["C0"][1]]
    st = P["stops"]
    K += [0.0, 0.0, 0.0, 0.0, 0.0] if st is None else [1.0, *st]
    for law in (*P["cf"], *P["jf"]):
        K += _friction_slots(law)
    K += [1.0 if P["has_foot"] else 0.0, *P["leg"]]
    w = P["contact"]
    K += ([0.0] * 7 if w is None else
          [1.0, w.point[0], w.point[1], w.normal[0], w.normal[1], w.stiffness, w.damping])
    assert len(K) == _N
    return np.array([float(v) for v in K])


# The two forms of a plant's deriv_floats. Each plant gets its own copy of one of them whose
# globals are the plant's own namespace (see build_deriv_floats): _kern (the kernel), _K (its
# parameter vector), _aba, _model, _data (the plant's pin.Data), _qv, _vv, _tv (views of the
# pin.aba slots of _K) and, with time signals, _signals(t) (writes them into _K) and _sig_t
# (the last t they were evaluated at; RK4 asks for each stage time twice).

def _deriv_plain(t, x, u):
    q1, q2, v1, v2, p11, p12, p21, p22 = x
    u1, u2 = u
    r11, r12, r21, r22 = _kern(q1, q2, v1, v2, p11, p12, p21, p22, u1, u2, _K)  # noqa: F821
    a0, a1 = _aba(_model, _data, _qv, _vv, _tv).tolist()                        # noqa: F821
    return (v1, v2, a0, a1, r11, r12, r21, r22)


def _deriv_signals(t, x, u):
    global _sig_t
    if t != _sig_t:                                                             # noqa: F821
        _signals(t)                                                             # noqa: F821
        _sig_t = t
    q1, q2, v1, v2, p11, p12, p21, p22 = x
    u1, u2 = u
    r11, r12, r21, r22 = _kern(q1, q2, v1, v2, p11, p12, p21, p22, u1, u2, _K)  # noqa: F821
    a0, a1 = _aba(_model, _data, _qv, _vv, _tv).tolist()                        # noqa: F821
    return (v1, v2, a0, a1, r11, r12, r21, r22)


def _signal_writer(P: dict, K: np.ndarray):
    """signals(t): evaluate the plant's time signals at t and write them into K (None if the
    plant has none), with the reference's conversions to float."""
    (lk1, _), (lk2, _) = P["leak"]
    w_fn, w_native = P["w_fn"], P["w_native"]
    Fd_fn, Fd_native = P["Fd_fn"], P["Fd_native"]
    if lk1 is None and lk2 is None and w_fn is None and Fd_fn is None:
        return None
    m = memoryview(K)

    def signals(t):
        if lk1 is not None:
            m[_CT1] = float(lk1(t))
        if lk2 is not None:
            m[_CT2] = float(lk2(t))
        if w_fn is not None:
            (w11, w12), (w21, w22) = w_fn(t)
            if not w_native:        # MatchedDisturbance gives plain floats already
                w11, w12, w21, w22 = float(w11), float(w12), float(w21), float(w22)
            m[_W11] = w11
            m[_W12] = w12
            m[_W21] = w21
            m[_W22] = w22
        if Fd_fn is not None:
            r = Fd_fn(t)
            m[_FDX] = r[0] if Fd_native else float(r[0])    # FootLoad gives plain floats
            m[_FDY] = r[1] if Fd_native else float(r[1])

    return signals


def build_deriv_floats(P: dict):
    """``(deriv_floats, K)`` for one plant (P: HydraulicLeg._fast_params(), supported by the
    kernel): ``deriv_floats(t, x, u)`` -> tuple of 8 floats, the kernel plus one ``pin.aba``
    on the plant's own ``pin.Data``, with the time signals cached for the last t."""
    K = param_vector(P)
    ns = {"__builtins__": __builtins__, "_kern": hydraulics, "_K": K, "_aba": pin.aba,
          "_model": P["model"], "_data": P["data"], "_qv": K[_ABA:_ABA + 2],
          "_vv": K[_ABA + 2:_ABA + 4], "_tv": K[_ABA + 4:_ABA + 6]}
    signals = _signal_writer(P, K)
    if signals is None:
        template = _deriv_plain
    else:
        template = _deriv_signals
        ns.update(_signals=signals, _sig_t=math.nan)    # NaN never equals a time
    fn = types.FunctionType(template.__code__, ns, "deriv_floats")
    fn.__doc__ = "HydraulicLeg.deriv_floats: numba hydraulics + one pin.aba (private)."
    return fn, K


__all__ = ["hydraulics", "build_deriv_floats", "param_vector", "unsupported"]
