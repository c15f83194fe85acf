"""The hydraulically actuated reduced HyQ leg (chapters 3 and 4): the "true" plant.

Model
-----
Mechanics (eqs. 3.1-3.4, 4.1), through Pinocchio's ABA on the robot model (one ``pin.aba``
per call):

    M(q) q_ddot + C(q, q_dot) q_dot + G(q) = tau
    tau = J_a^T (x_3 - F_a(c_dot) + F_stop) - tau_f(q_dot) + J^T(q) F_ext(t, q, q_dot)

with x_3 = A_1 P_1 - A_2 P_2 the hydraulic force of each cylinder (eq. 3.5), c_dot = J_a q_dot,
F_a the cylinder friction (eq. 3.3 tanh + viscous, or the Simscape law of chapter 4), F_stop
the optional end-stop force (cylinder.py), tau_f the joint friction (B_v q_dot + B_c tanh q_dot
of eq. 3.2), J the foot (task) Jacobian and F_ext = F_d(t) + F_c the force acting *on the foot*
(thesis plane, x forward, y up): the given foot load F_d(t) (eq. 3.2 enters it as -J^T F_d in
tau_d, i.e. +J^T F_d on the right) plus the contact force of the optional contact environment
(contact.py; eq. 4.1 +J^T F_c).

Hydraulics per cylinder (eqs. 3.6-3.8): chamber pressures P_1 (cap side) and P_2 (rod side),

    P1_dot = beta_e / V_1 (-A_1 c_dot - q_L + Q_1) + w_1
    P2_dot = beta_e / V_2 ( A_2 c_dot + q_L - Q_2) + w_2

valve flows Q_1, Q_2 of eq. 3.8 with the signed root (valve.py), internal leakage
q_L = C_0 dP + C_t(t) sgn(dP) sqrt|dP| (eq. 3.7; leakage faults C_t(t), e.g.
:class:`~hydrobs.timesignals.Onset`; chapter 4's eq. 4.21 is C_t = C_l constant), and
the matched pressure-rate disturbances w_1(t), w_2(t) [Pa/s] (x3_dot then carries
f = A_1 w_1 - A_2 w_2). The plant's actuator parameters are the *true* ones; controllers get
their own (nominal) :class:`~hydrobs.actuators.HydraulicActuators`.

State, input, measurements
--------------------------
- state x = [q1, q2, v1, v2, P1_hfe, P1_kfe, P2_hfe, P2_kfe] (rad, rad/s, Pa);
- input u = valve voltages [V] (2,), saturated at +-u_max (12 V, eq. 3.46) by
  :meth:`saturate` (which counts the clipped entries; ``deriv`` clips again, silently, so it
  never sees more than the valve can take; a NaN command passes through and makes the
  state non-finite, which the simulator reports);
- ``measure`` -> {"q" (2,) rad, "P1" (2,) Pa, "P2" (2,) Pa, "F" (2,) N}, where F is the
  load-cell force of chapter 4, eq. 4.2: F = x_3 - F_a (hydraulic force minus cylinder
  friction, "the term -F + x_3 is the actuator friction measured by the load cell"), plus the
  end-stop force when a stop is hit (the load cell sits in the rod and sees whatever the
  piston transmits).

One right-hand side, written once
---------------------------------
The whole law except the rigid body is one function, the kernel ``rhs`` made by
:func:`make_rhs`: a loop over the cylinders that calls the scalar laws of
:mod:`hydrobs.actuators.laws` on each cylinder's records (:func:`~.laws.cylinder_rates`,
the friction laws, :func:`~.laws.end_stop_force`), then the foot force through
:func:`~hydrobs.plants.planar.planar_foot` and the contact law. It returns the pressure
rates and writes the inputs of ``pin.aba`` (q, q_dot, tau), the pressure rates, the load
cells and, on request, every intermediate signal (:class:`LegOut`, :class:`LegTruth`) into
one output record. The plant's parameters travel as one tree of named records
(:class:`LegParams`).

:func:`hydrobs._jit.kernel` compiles ``rhs`` with numba (cached on disk); ``rhs.py_func`` is the
readable reference, the same code calling the same laws in Python. Its one record argument
``R`` holds the parameters (``R[0].params``) and the output (``R[0].out``): called compiled,
a structured array with the same field names as the records (an array is unboxed in constant
time), called uncompiled a 1-tuple of the NamedTuples (the outputs as numpy views into that
same array); the kernel reads ``R[0].params.cyl[i].A1`` from either. The plant's ``deriv_floats(t, x, u)`` (the simulator's float
path, see :mod:`hydrobs.sim.loop`; ``deriv`` wraps it) makes one kernel call through its
:func:`~hydrobs._jit.entry_point` and one ``pin.aba`` on the plant's own ``pin.Data``. Time
signals (foot load, matched disturbance, leakage faults) are evaluated in Python once per new
time and passed in (RK4 asks for each stage time twice). ``truth``, the load cell of
``measure`` and ``static_state`` call the same kernel; ``check_state`` calls the mounting law.

Pluggable laws
--------------
``cylinder_friction`` and ``joint_friction`` take, per joint (one law for both, or a pair):

* None (no friction) or a built-in law object (:class:`~hydrobs.actuators.TanhViscousFriction`,
  :class:`~hydrobs.actuators.SimscapeFriction`): the cached compiled kernel;
* a user's law: a function ``f(v) -> force``, a :class:`~hydrobs.actuators.FrictionLaw`
  ``(fn, params)`` with ``fn(params, v) -> force``, or any object with ``law`` and
  ``record()``; or an object with only ``force_scalar(v)``.

``contact`` takes None, a :class:`~hydrobs.plants.contact.SpringWall` (built in), a
:class:`~hydrobs.plants.contact.ContactLaw` ``(fn, params)`` with
``fn(params, p_x, p_y, v_x, v_y) -> (F_x, F_y, delta)``, a function
``f(p_x, p_y, v_x, v_y) -> (F_x, F_y, delta)``, or an object with ``force_scalar`` of that form.

A user's law is compiled into a kernel of its own (``kernel(..., cache=False)``, built once per
law and process) when numba can compile it; otherwise (a method, a callable object, a function
numba cannot type, numba absent, ``HYDROBS_JIT=0``, or ``compiled=False``) the plant runs the
same kernel's ``py_func`` with the Python law. ``plant.hot_path`` says which: ``"compiled"`` or
``"python: <reason>"``. Both give the same numbers bit for bit (IEEE arithmetic, no fastmath;
``math.sqrt`` is correctly rounded, ``sin``/``cos``/``tanh``/``exp`` call the same C library)
except on non-finite input, where the math module raises (``math.cos(inf)``) and the compiled
kernel returns NaN (the simulator reports either as a divergence).

Pressure clamps (``post_step``, optional, counted): after each step pressures are clipped to
[p_lo, p_hi], by default [P_r, P_s] of each valve: the anti-cavitation check valves to tank
and the supply relief valve a real circuit has [assumption; the thesis's flow law is only
defined inside this range]. ``check_state`` flags a pressure outside
[-margin P_s, (1 + margin) P_s] (margin 0.5), a joint that folds its cylinder mount (opening
angle outside (0, pi)) or a piston more than a quarter stroke beyond its stops as divergence.

Start states and user signals: :meth:`~HydraulicLeg.check_initial_state` (called by the
simulator before anything runs) refuses joint angles outside the robot's limits, a piston
outside [0, stroke] and a chamber pressure outside [p_lo, p_hi] (it would be clamped without a
word at the first step). A user-supplied time signal (foot force, matched disturbance, leakage
function) that returns NaN/inf raises :class:`~hydrobs.errors.NonFiniteError` naming the
function and the time (the simulator reports it as a SimulationError of
``plant.deriv_floats``) instead of a non-finite state blamed on a joint.

Symbols
-------
=========  ================  ==========================================
thesis     code              meaning [unit]
=========  ================  ==========================================
q, q_dot   q1, q2, v1, v2    joint angles [rad], velocities [rad/s]
P_1, P_2   P1_*, P2_*        chamber pressures [Pa]
x_3        x3                hydraulic force A_1 P_1 - A_2 P_2 [N]
F          F                 load-cell force x_3 - F_a + F_stop [N]
F_a        F_a               cylinder friction [N]
F_d, F_c   F_d, F_contact    foot load, contact force on the foot [N]
C_t        C_t               leakage fault coefficients [m^3/(s sqrt(Pa))]
w_1, w_2   w1, w2            matched pressure-rate disturbances [Pa/s]
d          d                 lumped mismatched disturbance (eq. 3.4) [N m]
=========  ================  ==========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
import pinocchio as pin

from .. import _native
from .._jit import entry_point, jit_enabled, jitable, kernel
from .._validation import as_vector, check_range
from ..actuators.hydraulics import HydraulicActuators
from ..actuators.laws import (control_terms, cylinder_rates, end_stop_force, friction_law,
                              load_force, saturate, saturate_into, spring_wall,
                              triangle_mount)
from ..actuators.leakage import check_leakage_coefficient
from ..actuators.mounting import HyQLegMounting
from ..actuators.presets import hyq_actuators
from ..errors import ModelError, NonFiniteError, ParameterError, ShapeError
from ..contracts import Plant, Signal, is_own_method
from . import _records
from ._records import fixed_tuple
from ._pluggable import contact_law, friction_laws
from ..timesignals import Onset, OnsetParams, SumOfSines, onset_scaled, sum_of_sines
from .planar import PlanarLegParams, identify_planar_leg, planar_foot

#: (name, length) of the entries of ``truth`` / ``truth_flat``, in order.
TRUTH_LAYOUT = (("F_d", 2), ("F_contact", 2), ("F_ext", 2), ("penetration", 1), ("C_t", 2),
                ("w1", 2), ("w2", 2), ("x3", 2), ("F_a", 2), ("F_stop", 2), ("tau_ext", 2),
                ("d", 2), ("x3_dot", 2), ("f", 2), ("f_w", 2))


def _leg(name, unit, symbol, doc, role=None, shape=(2,)):
    return Signal(name, shape, unit, symbol, doc, role)


#: the input of :class:`HydraulicLeg`: valve voltages (hip, knee)
LEG_INPUT_SIGNALS = (_leg("u", "V", "u", "servo-valve voltages (hip, knee)", "control_input"),)
#: what :meth:`HydraulicLeg.measure` returns
LEG_MEASUREMENT_SIGNALS = (
    _leg("q", "rad", "x_1", "joint angles (hip, knee)", "joint_angle"),
    _leg("P1", "Pa", "P_1", "chamber-1 pressures"),
    _leg("P2", "Pa", "P_2", "chamber-2 pressures"),
    _leg("F", "N", "F", "load-cell cylinder forces x_3 - F_a (4.2)"),
)
#: what :meth:`HydraulicLeg.truth` returns (the fields of :class:`LegTruth`, in order)
LEG_TRUTH_SIGNALS = (
    _leg("F_d", "N", "F_d", "given foot load (thesis plane)"),
    _leg("F_contact", "N", "F_{wall}", "wall contact force on the foot (thesis plane)"),
    _leg("F_ext", "N", "F_c", "total external force on the foot F_d + F_contact",
         "contact_force"),
    _leg("penetration", "m", "\\delta", "wall penetration", shape=(1,)),
    _leg("C_t", "m^3/(s Pa^0.5)", "C_t", "leakage fault coefficients (3.7)", "leakage"),
    _leg("w1", "Pa/s", "w_1", "matched pressure disturbance, chamber 1"),
    _leg("w2", "Pa/s", "w_2", "matched pressure disturbance, chamber 2"),
    _leg("x3", "N", "x_3", "hydraulic force A_1 P_1 - A_2 P_2"),
    _leg("F_a", "N", "F_a", "cylinder friction"),
    _leg("F_stop", "N", "F_{stop}", "end-stop force"),
    _leg("tau_ext", "N m", "J^T F_{ext}", "joint torques of the external force"),
    _leg("d", "N m", "d", "lumped mismatched disturbance of eq. 3.4", "disturbance"),
    _leg("x3_dot", "N/s", "\\dot{x}_3", "rate of the hydraulic force"),
    _leg("f", "N/s", "f", "lumped matched disturbance of eq. 3.10"),
    _leg("f_w", "N/s", "A_1 w_1 - A_2 w_2", "pressure-disturbance part of f"),
)


def _floats(a) -> list:
    """A state or input as a list of Python floats."""
    return a.tolist() if type(a) is np.ndarray else [float(v) for v in a]


def _two_floats(a) -> tuple[float, float]:
    return float(a[0]), float(a[1])


def _checked_signal(name: str, fn, convert):
    """A user's time signal ``fn(t)`` converted by ``convert`` to plain floats, refusing a
    non-finite value with :class:`NonFiniteError` naming the function and the time (so the run
    does not end in a non-finite state blamed on a joint)."""
    def signal(t):
        v = convert(fn(t))
        if type(v) is float:
            flat = (v,)
        else:
            flat = v if type(v[0]) is float else [x for row in v for x in row]
        if not math.isfinite(sum(flat)) and not all(map(math.isfinite, flat)):
            raise NonFiniteError(
                f"the user-supplied {name}({t:.6g}) = {v} is not finite (at t = {t:.6g} s); "
                f"the plant state is not the cause: fix the function {fn!r}")
        return v
    return signal


def _four_floats(w):
    (a, b), (c, d) = w
    return (float(a), float(b)), (float(c), float(d))


# ------------------------------------------------------------------------------ the records
class LegSignals(NamedTuple):
    """The plant's time signals as parameters, so that a compiled derivative evaluates them
    itself (:func:`leg_signals`): ``encoded`` is True when each time-varying signal is one
    of hydrobs's own forms (an :class:`~hydrobs.timesignals.Onset` leakage or foot force, a
    :class:`MatchedDisturbance`); a user's callable keeps them in Python. Per cylinder i:
    ``lk<i>_on`` (the leakage is an Onset: ``lk[i]`` its timing, ``lk_amp[i]`` its final
    coefficient) or the constant ``C[i]``; the matched disturbance ``w_on`` with its sine
    columns ``sine_a``, ``sine_w``, ``sine_p``, ``sine_offset`` and chamber gains ``g1``,
    ``g2``; the foot force ``fd_on`` (``fd``, ``fd_amp``) or the constant ``Fd``."""

    encoded: bool
    C: tuple
    lk0_on: bool
    lk1_on: bool
    lk: tuple
    lk_amp: tuple
    w_on: bool
    sine_a: tuple
    sine_w: tuple
    sine_p: tuple
    sine_offset: float
    g1: tuple
    g2: tuple
    fd_on: bool
    fd: OnsetParams
    fd_amp: tuple
    Fd: tuple


@jitable
def leg_signals(S, t):
    """The kernel's time signals ``(C_t, w1, w2, F_d)`` at ``t`` [s] from the record ``S``
    (:class:`LegSignals`): the same numbers as the plant's Python signals, by the same laws."""
    C0 = onset_scaled(S.lk[0], S.lk_amp[0], t) if S.lk0_on else S.C[0]
    C1 = onset_scaled(S.lk[1], S.lk_amp[1], t) if S.lk1_on else S.C[1]
    w1 = (0.0, 0.0)
    w2 = (0.0, 0.0)
    if S.w_on:
        m = sum_of_sines(S.sine_a, S.sine_w, S.sine_p, S.sine_offset, t)
        w1 = (S.g1[0] * m, S.g1[1] * m)
        w2 = (S.g2[0] * m, S.g2[1] * m)
    F_d = (S.Fd[0], S.Fd[1])
    if S.fd_on:
        F_d = (onset_scaled(S.fd, S.fd_amp[0], t), onset_scaled(S.fd, S.fd_amp[1], t))
    return (C0, C1), w1, w2, F_d


class LegParams(NamedTuple):
    """Every parameter of the right-hand side: per cylinder i the laws' records ``cyl[i]``
    (:class:`~hydrobs.actuators.laws.CylinderParams`), ``valve[i]``, ``mount[i]``
    (:class:`~hydrobs.actuators.laws.TriangleMountParams`), the laminar leakage ``C0[i]``
    [m^3/(s Pa)] and the friction records ``cyl_friction[i]``, ``joint_friction[i]`` (of the
    plant's friction laws); the bulk modulus ``beta_e`` [Pa]; whether the end stops act; the
    foot (``has_foot``: a foot load or a contact; ``leg``, the planar chain) and the contact
    (``has_contact``, ``contact``: its law's record); the time signals ``sig``
    (:class:`LegSignals`)."""

    cyl: tuple
    valve: tuple
    mount: tuple
    C0: tuple
    beta_e: float
    end_stops: bool
    cyl_friction: tuple
    joint_friction: tuple
    has_foot: bool
    leg: PlanarLegParams
    has_contact: bool
    contact: tuple
    sig: LegSignals


class LegTruth(NamedTuple):
    """The true signals of :meth:`HydraulicLeg.truth` (arrays; keys and lengths of
    :data:`TRUTH_LAYOUT`, in its order)."""

    F_d: object
    F_contact: object
    F_ext: object
    penetration: object
    C_t: object
    w1: object
    w2: object
    x3: object
    F_a: object
    F_stop: object
    tau_ext: object
    d: object
    x3_dot: object
    f: object
    f_w: object


class LegOut(NamedTuple):
    """What the kernel writes (arrays of n entries): the ``pin.aba`` inputs q, v, tau; the
    pressure rates P1_dot, P2_dot [Pa/s]; the load cells F [N]; with ``detail``, the
    intermediate signals c [m], J_a [m/rad], c_dot [m/s], x_p [m], V1, V2 [m^3], Q1, Q2, q_L
    [m^3/s], tau_f [N m], the saturated input u [V] and ``truth`` (:class:`LegTruth`);
    ``ddq`` [rad/s^2] is written by the fused derivative (:func:`make_deriv`) only."""

    q: object
    v: object
    tau: object
    P1_dot: object
    P2_dot: object
    F: object
    c: object
    J_a: object
    c_dot: object
    x_p: object
    V1: object
    V2: object
    Q1: object
    Q2: object
    q_L: object
    tau_f: object
    u: object
    ddq: object
    truth: LegTruth


class LegRecord(NamedTuple):
    """The kernel's record argument: the parameters (:class:`LegParams`, read) and the output
    (:class:`LegOut`, written)."""

    params: LegParams
    out: LegOut


def _out_dtype(n: int) -> np.dtype:
    """The structured dtype of :class:`LegOut` for n cylinders (``truth``: the fields of
    :data:`TRUTH_LAYOUT` in its order, so its memory reads as one flat truth row)."""
    truth = np.dtype([(name, np.float64, (size,)) for name, size in TRUTH_LAYOUT])
    return np.dtype([(name, np.float64, (n,)) for name in LegOut._fields[:-1]]
                    + [("truth", truth)])


# ------------------------------------------------------------------------------ the kernel
def make_rhs(cylinder_friction, joint_friction, contact):
    """The leg's right-hand side for these laws: ``cylinder_friction(record, c_dot)`` [N],
    ``joint_friction(record, q_dot)`` [N m], ``contact(record, p_x, p_y, v_x, v_y)`` ->
    (F_x, F_y, delta) (jitable functions; :func:`~hydrobs.actuators.laws.friction_law` and
    :func:`~hydrobs.actuators.laws.spring_wall` for the built-in ones)."""

    def rhs(R, x, u, s, detail):
        """One evaluation of the leg's law except the rigid body.

        ``R``: the record, ``R[0].params`` a :class:`LegParams` (read), ``R[0].out`` a
        :class:`LegOut` (written); ``x``: the state [q (n), q_dot (n), P1 (n), P2 (n)];
        ``u``: the valve voltages (n) [V], saturated here; ``s = (C_t, w1, w2, F_d)``: the time
        signals at this instant (n, n, n, 2); ``detail``: also write the intermediate signals
        and ``truth``. (``R`` is a one-element container: a structured array for the compiled
        kernel, a 1-tuple of a :class:`LegRecord` for the reference.) The foot force acts
        through the planar two-link chain of joints 0, 1. Returns the pressure rates
        (P1_dot, P2_dot) [Pa/s] as one tuple: x_dot[2n:4n].
        """
        p = R[0].params
        o = R[0].out
        n = len(p.cyl)
        C_t, w1, w2, F_d = s
        # the cylinders: eqs. 3.5-3.8 (cylinder_rates), friction (3.3), end stops, tau (3.1)
        for i in range(n):
            cyl = p.cyl[i]
            valve = p.valve[i]
            q = x[i]
            v = x[n + i]
            P1 = x[2 * n + i]
            P2 = x[3 * n + i]
            u_i = saturate(u[i], valve.u_max)
            r = cylinder_rates(cyl, valve, p.mount[i], p.beta_e, p.C0[i], q, v, P1, P2, u_i,
                               C_t[i], w1[i], w2[i])
            F_a = cylinder_friction(p.cyl_friction[i], r.c_dot)
            F_stop = 0.0
            if p.end_stops:
                F_stop = end_stop_force(cyl, r.x_p, r.c_dot)
            tau_f = joint_friction(p.joint_friction[i], v)
            F = r.x_3 - F_a + F_stop                      # what the load cell reads (4.2)
            o.q[i] = q
            o.v[i] = v
            o.tau[i] = r.J_a * F - tau_f
            o.P1_dot[i] = r.P1_dot
            o.P2_dot[i] = r.P2_dot
            o.F[i] = F
            if detail:
                o.c[i] = r.c
                o.J_a[i] = r.J_a
                o.c_dot[i] = r.c_dot
                o.x_p[i] = r.x_p
                o.V1[i] = r.V1
                o.V2[i] = r.V2
                o.Q1[i] = r.Q1
                o.Q2[i] = r.Q2
                o.q_L[i] = r.q_L
                o.tau_f[i] = tau_f
                o.u[i] = u_i
                tr = o.truth
                tr.C_t[i] = C_t[i]
                tr.w1[i] = w1[i]
                tr.w2[i] = w2[i]
                tr.x3[i] = r.x_3
                tr.F_a[i] = F_a
                tr.F_stop[i] = F_stop
                # f = x3_dot - (f_1 u - f_2), eqs. 3.10-3.11, for this plant's own actuators
                f1, f2, _ = control_terms(u_i, p.beta_e, r.V1, r.V2, cyl.A1, cyl.A2, r.c_dot,
                                          P1, P2, valve.k, valve.P_s, valve.P_r, p.C0[i])
                x3_dot = load_force(cyl.A1, cyl.A2, r.P1_dot, r.P2_dot)
                tr.x3_dot[i] = x3_dot
                tr.f[i] = x3_dot - f1 * u_i + f2
                tr.f_w[i] = load_force(cyl.A1, cyl.A2, w1[i], w2[i])
        # the force on the foot, tau += J^T (F_d + F_c) (eqs. 3.2, 4.1)
        F_cx = 0.0
        F_cy = 0.0
        pen = 0.0
        tau_e0 = 0.0
        tau_e1 = 0.0
        if p.has_foot:
            p_x, p_y, J11, J12, J21, J22 = planar_foot(p.leg, x[0], x[1])
            if p.has_contact:
                v0 = x[n]
                v1 = x[n + 1]
                F_cx, F_cy, pen = contact(p.contact, p_x, p_y, J11 * v0 + J12 * v1,
                                          J21 * v0 + J22 * v1)
            F_x = F_d[0] + F_cx
            F_y = F_d[1] + F_cy
            tau_e0 = J11 * F_x + J21 * F_y
            tau_e1 = J12 * F_x + J22 * F_y
            o.tau[0] += tau_e0
            o.tau[1] += tau_e1
        if detail:
            tr = o.truth
            tr.F_d[0] = F_d[0]
            tr.F_d[1] = F_d[1]
            tr.F_contact[0] = F_cx
            tr.F_contact[1] = F_cy
            tr.F_ext[0] = F_d[0] + F_cx
            tr.F_ext[1] = F_d[1] + F_cy
            tr.penetration[0] = pen
            tr.tau_ext[0] = tau_e0
            tr.tau_ext[1] = tau_e1
            # d of eq. 3.4: M q_ddot + C q_dot + G + d = J_a^T x_3
            for i in range(n):
                tr.d[i] = o.J_a[i] * (tr.F_a[i] - tr.F_stop[i]) + o.tau_f[i] - tr.tau_ext[i]
        return fixed_tuple(o.P1_dot) + fixed_tuple(o.P2_dot)

    return rhs


_KERNELS: dict = {}


def make_deriv(rhs):
    """The whole derivative in one compiled call: ``deriv(t, x, u, R, h, B)`` evaluates the
    time signals at ``t`` from the record (:func:`leg_signals`), runs the kernel ``rhs``
    (above) and ``aba(q, v, tau)`` on the bridge model ``h`` (:mod:`hydrobs._native`), through
    the C-contiguous scratch ``B`` (4, n), and returns x_dot = (q_dot, q_ddot, P1_dot, P2_dot)
    as one tuple (the same numbers as the Python signals, the kernel and ``pin.aba``, bit for
    bit). Used when the signals are encoded (``LegSignals.encoded``). The argument order is
    the RK4 stepper's ``f(t, x, u, *fa)`` (``hydrobs.sim.integrators._rk4_run``), so the
    same kernel serves ``deriv_floats`` and the compiled runs of steps."""

    def deriv(t, x, u, R, h, B):
        s = leg_signals(R[0].params.sig, t)
        r = rhs(R, x, u, s, False)
        o = R[0].out
        n = B.shape[1]
        for i in range(n):
            B[0, i] = o.q[i]
            B[1, i] = o.v[i]
            B[2, i] = o.tau[i]
        _native.rb_aba(h, B[0], B[1], B[2], B[3])
        for i in range(n):
            o.ddq[i] = B[3, i]
        return fixed_tuple(o.v) + fixed_tuple(o.ddq) + r

    return deriv


def make_truth(rhs):
    """``truth(t, x, u, tr, R, flat)``: the kernel ``rhs`` with ``detail`` at ``t``, its time
    signals evaluated from the record (:func:`leg_signals`), then the record's flat truth row
    ``flat`` (a view of ``R``'s truth fields, in :data:`TRUTH_LAYOUT` order) copied into the
    row ``tr``. The argument order is the compiled tick loop's
    (:mod:`hydrobs.sim.compiled_loop`)."""

    def truth(t, x, u, tr, R, flat):
        rhs(R, x, u, leg_signals(R[0].params.sig, t), True)
        for j in range(len(tr)):
            tr[j] = flat[j]

    return truth


def make_measure(rhs):
    """``measure(t, x, y, R, uz)``: the measurement row ``y`` = (q, P1, P2, F) of the state
    ``x`` (:meth:`HydraulicLeg.measure`), the load cells F (eq. 4.2) from the kernel ``rhs``
    at the input ``uz`` (zeros): F = x_3 - F_a + F_stop depends on neither the input nor the
    time signals (evaluated at ``t`` from the record all the same). The argument order is the
    compiled tick loop's (:mod:`hydrobs.sim.compiled_loop`)."""

    def measure(t, x, y, R, uz):
        n = len(uz)
        rhs(R, x, uz, leg_signals(R[0].params.sig, t), False)
        F = R[0].out.F
        for i in range(n):
            y[i] = x[i]
            y[n + i] = x[2 * n + i]
            y[2 * n + i] = x[3 * n + i]
            y[3 * n + i] = F[i]

    return measure


_DERIVS: dict = {}


def deriv_kernel(cylinder_friction=friction_law, joint_friction=friction_law,
                 contact=spring_wall):
    """The kernel of :func:`make_deriv` for these laws (cached like :func:`rhs_kernel`)."""
    return _derived(make_deriv, (cylinder_friction, joint_friction, contact))


def truth_kernel(cylinder_friction=friction_law, joint_friction=friction_law,
                 contact=spring_wall):
    """The kernel of :func:`make_truth` for these laws (cached like :func:`rhs_kernel`)."""
    return _derived(make_truth, (cylinder_friction, joint_friction, contact))


def measure_kernel(cylinder_friction=friction_law, joint_friction=friction_law,
                   contact=spring_wall):
    """The kernel of :func:`make_measure` for these laws (cached like :func:`rhs_kernel`)."""
    return _derived(make_measure, (cylinder_friction, joint_friction, contact))


#: the valve saturation of every input (:func:`~hydrobs.actuators.laws.saturate_into`) as a
#: kernel: what :meth:`HydraulicLeg.saturate` and the compiled tick loop call
saturate_kernel = kernel(saturate_into)


def _derived(make, key):
    """``make``'s kernel over the right-hand side of these laws. It closes over the law (a
    plain function numba compiles into it), not over the law's kernel: numba keys a disk cache
    on the pickled closure, and a dispatcher pickles differently in every process, so a
    closure over one would never be loaded from the cache."""
    k = _DERIVS.get((make, key))
    if k is None:
        k = _DERIVS[make, key] = kernel(make(_rhs_law(key)), cache=_builtin(key))
    return k


_RHS: dict = {}


def _builtin(key) -> bool:
    """Whether ``key`` names the built-in laws (their kernels are cached on disk)."""
    return key == (friction_law, friction_law, spring_wall)


def _rhs_law(key):
    """:func:`make_rhs` for the laws ``key`` as a law (``jitable``: numba compiles it into its
    callers), built once per process."""
    f = _RHS.get(key)
    if f is None:
        f = _RHS[key] = jitable(make_rhs(*key))
    return f


def rhs_kernel(cylinder_friction=friction_law, joint_friction=friction_law, contact=spring_wall):
    """The kernel of :func:`make_rhs` for these laws, built once per process (and, for the
    built-in laws, compiled once and cached on disk; a user's laws: ``cache=False``)."""
    key = (cylinder_friction, joint_friction, contact)
    k = _KERNELS.get(key)
    if k is None:
        k = _KERNELS[key] = kernel(_rhs_law(key), cache=_builtin(key))
    return k


_COMPILE_ERRORS: dict = {}


@dataclass(frozen=True)
class MatchedDisturbance:
    """Matched pressure-rate disturbances w_1(t), w_2(t) [Pa/s] of eq. 3.6 built from one sum
    of sines (:class:`~hydrobs.timesignals.SumOfSines`), a plain-float signal for the hot path:

        s(t) = sum_j a_j sin(omega_j t + phi_j)                    [Pa/s]
        w_1,i(t) = g1_i s(t),   w_2,i(t) = g2_i s(t)               (i = cylinder)

    so that x3_dot carries f_i = (A_1 g1_i - A_2 g2_i) s(t) [N/s]. Chapter 3 prints
    f_i = 3.75e7 sin(2 pi t / 3) + 1.25e7 sin(4 pi t / 3), i.e.
    ``terms=((3.75e7, 2 pi / 3, 0), (1.25e7, 4 pi / 3, 0))``; which chamber gains read it
    (MODEL_DATA.md sec. 1: per-chamber Pa/s) is the scenario's documented choice.

    Parameters
    ----------
    terms : tuple of (a [Pa/s], omega [rad/s], phi [rad])
        The sine terms.
    w1_gain, w2_gain : (float, float)
        Dimensionless gains per cylinder for chamber 1 and chamber 2.
    """

    terms: tuple
    w1_gain: tuple[float, float] = (1.0, 1.0)
    w2_gain: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        sines = SumOfSines(self.terms)
        if not sines.terms:
            raise ParameterError("terms must hold at least one (amplitude, omega, phase) term")
        object.__setattr__(self, "terms", sines.terms)
        object.__setattr__(self, "_sines", sines)
        g1 = as_vector("w1_gain", self.w1_gain, 2)
        g2 = as_vector("w2_gain", self.w2_gain, 2)
        object.__setattr__(self, "w1_gain", (float(g1[0]), float(g1[1])))
        object.__setattr__(self, "w2_gain", (float(g2[0]), float(g2[1])))

    def signal(self, t: float) -> float:
        """s(t) [Pa/s]."""
        return self._sines(t)

    def __call__(self, t: float):
        s = self._sines(t)
        g1, g2 = self.w1_gain, self.w2_gain
        return (g1[0] * s, g1[1] * s), (g2[0] * s, g2[1] * s)

    def to_dict(self) -> dict:
        return {"type": "MatchedDisturbance", "terms": [list(t) for t in self.terms],
                "w1_gain": list(self.w1_gain), "w2_gain": list(self.w2_gain)}


class HydraulicLeg(Plant):
    """Two-joint hydraulic leg (HyQ HFE/KFE), state [q, v, P1, P2], input valve voltages.

    Parameters
    ----------
    robot : Manipulator
        The rigid body, a planar two-joint chain with a 2-D task point (``load_robot("hyq_leg")``).
        The plant uses its model with its own ``pin.Data``.
    actuators : HydraulicActuators, optional
        The true actuator parameters (default :func:`~hydrobs.actuators.hyq_actuators`); the
        mounting must be a :class:`~hydrobs.actuators.HyQLegMounting`.
    cylinder_friction : friction law or (law, law), optional
        Cylinder friction F_a(c_dot) [N] (e.g. ``hyq_cylinder_friction(3)``, or a user's law,
        see the module docstring); None = none.
    joint_friction : friction law or (law, law), optional
        Joint friction tau_f(q_dot) [N m] (e.g. ``hyq_joint_friction()``); None = none.
    foot_force : Onset, callable t -> (2,) or array (2,), optional
        Force F_d acting on the foot [N], thesis plane (x, y). An
        :class:`~hydrobs.timesignals.Onset` of two amplitudes is the fastest (plain floats;
        chapter 3: ``Onset((10, -20), rate=1.0)``, chapter 4 case 1:
        ``Onset((10, -10), t_on=5.0, t_off=15.0)``); other callables are converted each call.
    matched_disturbance : MatchedDisturbance or callable t -> (w1 (2,), w2 (2,)), optional
        Pressure-rate disturbances of the two chambers [Pa/s] per cylinder.
    leakage : (C_t1, C_t2), optional
        Leakage fault coefficient per cylinder [m^3/(s sqrt(Pa))]: None, a float, or a callable
        t -> float (e.g. the exponential onset of chapter 3,
        ``Onset(1.5e-9, t_on=40.0, rate=0.5)``, :class:`~hydrobs.timesignals.Onset`).
    contact : SpringWall or a contact law, optional
        Contact environment at the foot (see the module docstring).
    end_stops : bool
        Model the cylinder end stops (spring-damper beyond [0, stroke]).
    clamp_pressures : bool
        Clamp pressures to ``pressure_limits`` in :meth:`post_step` (counted).
    pressure_limits : (p_lo, p_hi), optional
        Clamp range [Pa]; default (max P_r, min P_s) of the two valves.
    pressure_margin : float
        Divergence margin of :meth:`check_state` (pressures outside
        [-margin P_s, (1 + margin) P_s]).
    compiled : bool
        Run the compiled kernel when it can be compiled (default); False runs its
        ``py_func`` (the reference). ``hot_path`` says which runs.
    native : bool
        True (default): with the compiled kernel, the derivative is one compiled call that
        also runs ``aba`` through the Pinocchio bridge (:mod:`hydrobs._native`) when it is
        available for this model; False: the kernel and then ``pin.aba`` through the Python
        bindings. The numbers are the same bit for bit; ``rigid_body_path`` says which runs.

    Time signals (foot_force, matched_disturbance, leakage) must be functions of t alone: the
    plant caches their values for the last t it saw (RK4 asks for each stage time twice).
    """

    state_labels = ("q1", "q2", "v1", "v2", "P1_hfe", "P1_kfe", "P2_hfe", "P2_kfe")
    input_labels = ("u_hfe", "u_kfe")
    #: keys and shapes of :meth:`truth` in order (the simulator's flat truth recording)
    truth_layout = TRUTH_LAYOUT
    #: the entries of :meth:`measure` as one row (the compiled ``measure`` kernel's), in order
    measure_layout = (("q", 2), ("P1", 2), ("P2", 2), ("F", 2))
    input_signals = LEG_INPUT_SIGNALS
    measurement_signals = LEG_MEASUREMENT_SIGNALS
    truth_signals = LEG_TRUTH_SIGNALS

    def __init__(self, robot, actuators: HydraulicActuators | None = None, *,
                 cylinder_friction=None, joint_friction=None,
                 foot_force: Callable[[float], np.ndarray] | np.ndarray | None = None,
                 matched_disturbance: Callable[[float], tuple] | None = None,
                 leakage=None, contact=None, end_stops: bool = True,
                 clamp_pressures: bool = True, pressure_limits=None,
                 pressure_margin: float = 0.5, compiled: bool = True,
                 native: bool = True) -> None:
        self.robot = robot
        if getattr(robot, "nq", None) != 2 or getattr(robot, "nv", None) != 2:
            raise ModelError(f"HydraulicLeg needs a two-joint robot (nq = nv = 2), got "
                             f"nq = {getattr(robot, 'nq', None)}, "
                             f"nv = {getattr(robot, 'nv', None)}")
        if getattr(robot, "task_dim", None) != 2:
            raise ModelError(f"HydraulicLeg needs a robot with a 2-D task point (the foot), got "
                             f"task_dim = {getattr(robot, 'task_dim', None)}")
        self.actuators = hyq_actuators() if actuators is None else actuators
        act = self.actuators
        if not isinstance(act, HydraulicActuators) or act.n != 2:
            raise ParameterError("actuators must be a HydraulicActuators with n = 2")
        if not isinstance(act.mounting, HyQLegMounting):
            raise ParameterError(f"actuators.mounting must be a HyQLegMounting, got "
                                 f"{type(act.mounting).__name__}")
        q_lo = getattr(robot, "q_min", None)
        q_hi = getattr(robot, "q_max", None)
        if q_lo is not None and q_hi is not None:
            for i, mount in enumerate(act.mounting.mounts):
                th = sorted(mount.theta0 + mount.sign * float(v) for v in (q_lo[i], q_hi[i]))
                if not (0.0 < th[0] and th[1] < math.pi):
                    raise ParameterError(
                        f"joint {i + 1} range [{float(q_lo[i]):.4g}, {float(q_hi[i]):.4g}] rad of "
                        f"the robot folds its cylinder mount (opening angle {th[0]:.4g} to "
                        f"{th[1]:.4g} rad must stay inside (0, pi)); the mounting does not fit "
                        f"this robot's angle convention (HyQ hind leg: q = 0 straight down)")
        self._model = robot.model
        n = self._n = 2
        v1, v2 = act.valves
        self._umax = (v1.u_max, v2.u_max)

        # the laws: friction and contact (built-in or the user's), time signals
        cf = friction_laws("cylinder_friction", cylinder_friction, n)
        jf = friction_laws("joint_friction", joint_friction, n)
        self._Fd_fn, self._Fd_const = None, (0.0, 0.0)
        if foot_force is not None:
            if callable(foot_force):
                as_vector("foot_force(0)", foot_force(0.0), 2)
                if isinstance(foot_force, Onset):     # plain floats already
                    self._Fd_fn = foot_force
                else:   # user callables may return arrays: hand the kernel two floats
                    self._Fd_fn = _checked_signal("foot_force", foot_force, _two_floats)
            else:
                f = as_vector("foot_force", foot_force, 2)
                self._Fd_const = (float(f[0]), float(f[1]))
        self._w_fn = None
        if matched_disturbance is not None:
            if not callable(matched_disturbance):
                raise ParameterError("matched_disturbance must be a callable t -> (w1, w2), each "
                                     "of shape (2,) in Pa/s")
            w = np.asarray(matched_disturbance(0.0), dtype=float)
            if w.shape != (2, 2):
                raise ShapeError(f"matched_disturbance(t) must return (w1, w2), each of shape (2,)"
                                 f" [Pa/s], got an array of shape {w.shape}")
            if not np.all(np.isfinite(w)):
                raise NonFiniteError("matched_disturbance(0) is not finite")
            self._w_fn = (matched_disturbance if type(matched_disturbance) is MatchedDisturbance
                          else _checked_signal("matched_disturbance", matched_disturbance,
                                               _four_floats))
        self._lk = self._leakage(leakage)
        if contact is not None and isinstance(contact, (int, float, np.ndarray)):
            raise ParameterError(f"contact must be a contact environment such as SpringWall, got "
                                 f"{type(contact).__name__}")
        ct, has_contact = contact_law(contact)
        self.contact = contact

        # the parameters of the kernel, as one tree of records
        self._leg = identify_planar_leg(robot)
        self._params = LegParams(
            cyl=tuple(c.record() for c in act.cylinders),
            valve=tuple(v.record() for v in act.valves),
            mount=tuple(m.record() for m in act.mounting.mounts),
            C0=tuple(float(c) for c in act.C0), beta_e=float(act.beta_e),
            end_stops=bool(end_stops), cyl_friction=cf.records, joint_friction=jf.records,
            has_foot=(foot_force is not None) or has_contact, leg=self._leg,
            has_contact=has_contact, contact=ct.records, sig=self._signal_record())
        self._laws = (cf.law, jf.law, ct.law)
        self.compiled = bool(compiled)
        self._native = bool(native)
        self._why_python = (None if self.compiled else "compiled=False") or \
            cf.why_python or jf.why_python or ct.why_python

        # pressure limits
        self.clamp_pressures = bool(clamp_pressures)
        if pressure_limits is None:
            lo, hi = max(v1.P_r, v2.P_r), min(v1.P_s, v2.P_s)
        else:
            lo, hi = (float(p) for p in pressure_limits)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ParameterError(f"pressure_limits = ({lo}, {hi}) Pa must be finite with "
                                     f"p_lo < p_hi")
        self._plim = (lo, hi)
        margin = check_range("pressure_margin", pressure_margin, 0.0, 10.0)
        ps = max(v1.P_s, v2.P_s)
        self._pbad = (-margin * ps, (1.0 + margin) * ps)
        self._desc = {"cylinder_friction": cf.desc, "joint_friction": jf.desc,
                      "foot_force": None if foot_force is None else
                      (foot_force.to_dict() if hasattr(foot_force, "to_dict") else
                       repr(foot_force) if callable(foot_force) else list(self._Fd_const)),
                      "matched_disturbance": None if matched_disturbance is None else
                      (matched_disturbance.to_dict() if hasattr(matched_disturbance, "to_dict")
                       else repr(matched_disturbance)),
                      "leakage": self._leak_desc, "contact": ct.desc,
                      "end_stops": bool(end_stops), "clamp_pressures": self.clamp_pressures,
                      "pressure_limits": [lo, hi]}
        self._q_safe = self._safe_joint_box()
        self._install_hot_path()

    # ------------------------------------------------------------------------- the hot path
    #: what :meth:`_install_hot_path` builds (not copied by deepcopy / pickle: rebuilt)
    _HOT = ("_data", "_record", "_o", "_kernel", "hot_path", "deriv_floats", "truth_flat",
            "_eval", "_signals_at", "_measure", "_signals_const", "_body",
            "rigid_body_path", "compiled_rhs", "_compiled", "_saturate")

    def _install_hot_path(self) -> None:
        """Build this instance's calls of the kernel: ``_eval(t, x, u, detail)`` (one kernel
        call, the output in ``self._o``), ``deriv_floats`` (the kernel plus one ``pin.aba``;
        unless a subclass overrides it) and ``truth_flat`` (unless a subclass overrides
        ``truth``); ``hot_path`` says whether the compiled kernel runs."""
        n = self._n
        self._data = self._model.createData()
        params = self._params
        rec = self._record = np.zeros(1, [("params", _records.record_dtype(params)),
                                          ("out", _out_dtype(n))])
        _records.fill(rec["params"], params)
        o = self._o = _records.views(rec["out"], LegOut, {"truth": LegTruth})
        k = self._kernel = rhs_kernel(*self._laws)
        why = self._why_python or (None if jit_enabled() else
                                   "numba is not installed or HYDROBS_JIT=0")
        x0 = (0.0,) * (4 * n)
        signals = self._signals_fn()
        const = self._signals_const
        sig = signals(0.0)
        call = None
        if why is None:
            R = rec
            key = (k, R.dtype)
            if key not in _COMPILE_ERRORS:
                try:
                    call = entry_point(k, R, x0, (0.0,) * n, sig, False)
                except Exception as exc:      # a user's law numba cannot compile
                    if _builtin(self._laws):
                        raise
                    msg = str(exc).strip().splitlines()
                    _COMPILE_ERRORS[key] = f"{type(exc).__name__}: {msg[0] if msg else ''}"
            if call is None:
                why = f"numba cannot compile the laws ({_COMPILE_ERRORS[key]})"
        if call is None:
            R, call = (LegRecord(params, o),), k.py_func
        uz = (0.0,) * n
        tflat = np.ndarray((sum(size for _, size in TRUTH_LAYOUT),), np.float64, buffer=rec,
                           offset=rec.dtype.fields["out"][1] + _out_dtype(n).fields["truth"][1])
        # the measurement row (compiled when the kernel is) and the valve saturation
        y_row = np.zeros(4 * n)
        measure = (entry_point(measure_kernel(*self._laws), 0.0, x0, y_row, R, uz)
                   if why is None else make_measure(k.py_func))

        def measure_row(t, x):
            measure(t, x, y_row, R, uz)
            return y_row
        self._measure = measure_row
        # for arrays of any layout ("A": a controller's output may be a strided view)
        u_any = np.zeros(2 * n)[::2]
        self._saturate = entry_point(saturate_kernel, u_any, u_any, self._umax)
        # the whole derivative in one compiled call when the bridge copies this model
        body = fused = None
        self.__dict__.pop("compiled_rhs", None)
        self._compiled = {}
        if why is None and self._native and params.sig.encoded:
            body = _native.rigid_body(self._model)
        truth_at = None
        if body is not None:
            B = np.zeros((4, n))
            fused = entry_point(deriv_kernel(*self._laws), 0.0, x0, uz, R, body.handle, B)
            tr_row = tflat.copy()
            truth_at = entry_point(truth_kernel(*self._laws), 0.0, x0, uz, tr_row, R, tflat)
        self._body = body
        self.hot_path = "compiled" if why is None else f"python: {why}"
        self.rigid_body_path = (
            "bridge (kernel and aba in one compiled call)" if fused is not None else
            "bindings (" + ("native=False" if not self._native else
                            "the kernel runs as Python" if why is not None else
                            "a time signal is a user's callable" if not params.sig.encoded
                            else _native.refusal(self._model)) + ")")

        model, data, aba = self._model, self._data, pin.aba
        qv, vv, tv = o.q, o.v, o.tau
        sig_t = -math.inf if const else math.nan    # the time of ``sig`` (NaN: none yet)

        def signals_at(t):
            nonlocal sig_t, sig
            if t != sig_t and not const:
                sig = signals(t)
                sig_t = t
            return sig

        def evaluate(t, x, u, detail):
            return call(R, tuple(x), tuple(u), signals_at(t), detail)

        # x_dot = (q_dot, aba(q, q_dot, tau), P1_dot, P2_dot); the state is a tuple on the
        # simulator's float path (a list converts)
        if fused is not None:
            h = body.handle

            def deriv_floats(t, x, u):
                return fused(t, x if type(x) is tuple else tuple(x), u, R, h, B)

            cls = type(self)
            if (cls.deriv_floats is HydraulicLeg.deriv_floats
                    and cls.post_step is HydraulicLeg.post_step
                    and cls.check_state is HydraulicLeg.check_state):
                # whole runs of RK4 steps in one compiled call, inside the box where
                # post_step and check_state provably change and refuse nothing
                self.compiled_rhs = (deriv_kernel(*self._laws), (R, h, B), self._hook_box())
                # and whole runs of ticks (hydrobs.sim.compiled_loop): the other parts of a
                # tick (offered while the methods are the class's own: _compiled_part)
                self._compiled = {"measure": (measure_kernel(*self._laws), (R, uz)),
                                  "truth": (truth_kernel(*self._laws), (R, tflat)),
                                  "saturate": (saturate_kernel, (self._umax,))}
        elif const:
            def deriv_floats(t, x, u):
                r = call(R, x if type(x) is tuple else tuple(x), u, sig, False)
                a0, a1 = aba(model, data, qv, vv, tv).tolist()
                return (x[2], x[3], a0, a1, *r)
        else:
            def deriv_floats(t, x, u):
                nonlocal sig_t, sig
                if t != sig_t:
                    sig = signals(t)
                    sig_t = t
                r = call(R, x if type(x) is tuple else tuple(x), u, sig, False)
                a0, a1 = aba(model, data, qv, vv, tv).tolist()
                return (x[2], x[3], a0, a1, *r)

        if truth_at is not None:
            def truth_flat(t, x, u):
                truth_at(t, tuple(x), tuple(u), tr_row, R, tflat)
                return tr_row.tolist()
        else:
            def truth_flat(t, x, u):
                call(R, tuple(x), tuple(u), signals_at(t), True)
                return tflat.tolist()

        self._eval = evaluate
        self._signals_at = signals_at
        if type(self).deriv_floats is HydraulicLeg.deriv_floats:
            self.deriv_floats = deriv_floats
        if type(self).truth is HydraulicLeg.truth:
            # the simulator's flat truth recording (hydrobs.sim.loop): one row per tick
            self.truth_flat = truth_flat

    def _compiled_part(self, name: str):
        """The compiled form of method ``name`` for the compiled tick loop, or None when the
        method is not this class's own (a subclass's, or replaced on the class or the
        instance)."""
        if not is_own_method(self, name, _OWN[name]):
            return None
        return self._compiled.get(name)

    compiled_measure = property(lambda self: self._compiled_part("measure"), doc="""
        ``(fn, args)``: :meth:`measure` as the kernel of :func:`make_measure` (the row of
        :attr:`measure_layout`), for :mod:`hydrobs.sim.compiled_loop`; None if not offered.""")
    compiled_truth = property(lambda self: self._compiled_part("truth"), doc="""
        ``(fn, args)``: :meth:`truth_flat` as the kernel of :func:`make_truth`, for
        :mod:`hydrobs.sim.compiled_loop`; None if not offered.""")
    compiled_saturate = property(lambda self: self._compiled_part("saturate"), doc="""
        ``(fn, args)``: :meth:`saturate` as :data:`saturate_kernel`, for
        :mod:`hydrobs.sim.compiled_loop`; None if not offered.""")

    def __getstate__(self) -> dict:
        # copies (copy.deepcopy, pickle) build their own hot path, pin.Data and buffers
        return {k: v for k, v in self.__dict__.items() if k not in self._HOT}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._install_hot_path()

    def _hook_box(self) -> np.ndarray:
        """(8, 2) closed bounds per state entry inside which :meth:`post_step` clips nothing
        and :meth:`check_state` takes its fast path to None: pressures inside both the clamp
        range (when clamping) and the check's limits, angles inside the safe joint box (open
        intervals, as closed ones one ulp inwards), velocities free."""
        lo, hi, a1, b1, a2, b2 = self._q_safe
        if self.clamp_pressures:
            lo, hi = max(lo, self._plim[0]), min(hi, self._plim[1])
        up, down = math.inf, -math.inf
        box = np.array([[math.nextafter(a1, up), math.nextafter(b1, down)],
                        [math.nextafter(a2, up), math.nextafter(b2, down)],
                        [down, up], [down, up]] + [[lo, hi]] * 4)
        return box

    def _signal_record(self) -> LegSignals:
        """The time signals as a :class:`LegSignals` record (``encoded`` False when one of
        them is a user's callable)."""
        lk1, c1, lk2, c2 = self._lk
        w_fn, Fd_fn = self._w_fn, self._Fd_fn
        off = OnsetParams(0.0, math.inf, math.inf, 0.0, True)
        lks = (lk1, lk2)
        encoded = all(lk is None or type(lk) is Onset for lk in lks) and \
            (w_fn is None or type(w_fn) is MatchedDisturbance) and \
            (Fd_fn is None or type(Fd_fn) is Onset)
        if not encoded:
            lks, w_fn, Fd_fn = (None, None), None, None
        cols = w_fn._sines.columns if w_fn is not None else ((0.0,), (0.0,), (0.0,))
        return LegSignals(
            encoded=encoded, C=(c1, c2), lk0_on=lks[0] is not None, lk1_on=lks[1] is not None,
            lk=tuple(off if lk is None else lk.params() for lk in lks),
            lk_amp=tuple(0.0 if lk is None else lk.amplitude for lk in lks),
            w_on=w_fn is not None, sine_a=cols[0], sine_w=cols[1], sine_p=cols[2],
            sine_offset=w_fn._sines.offset if w_fn is not None else 0.0,
            g1=w_fn.w1_gain if w_fn is not None else (0.0, 0.0),
            g2=w_fn.w2_gain if w_fn is not None else (0.0, 0.0),
            fd_on=Fd_fn is not None, fd=off if Fd_fn is None else Fd_fn.params(),
            fd_amp=Fd_fn.amplitude if Fd_fn is not None else (0.0, 0.0), Fd=self._Fd_const)

    def _signals_fn(self):
        """signals(t) -> (C_t, w1, w2, F_d) at t, plain floats (the kernel's ``s``); sets
        ``_signals_const`` (True: no time signal, the same value at every t)."""
        lk1, c1, lk2, c2 = self._lk
        w_fn, Fd_fn, Fd = self._w_fn, self._Fd_fn, self._Fd_const
        zero = (0.0, 0.0)
        self._signals_const = lk1 is None and lk2 is None and w_fn is None and Fd_fn is None
        if self._signals_const:
            s = ((c1, c2), zero, zero, Fd)
            return lambda t: s

        def signals(t):
            C_t = (c1 if lk1 is None else float(lk1(t)), c2 if lk2 is None else float(lk2(t)))
            w1, w2 = (zero, zero) if w_fn is None else w_fn(t)
            return (C_t, w1, w2, Fd if Fd_fn is None else Fd_fn(t))
        return signals

    # ------------------------------------------------------------------ construction helpers
    def _leakage(self, leakage):
        if leakage is None:
            self._leak_desc = None
            return (None, 0.0, None, 0.0)
        items = tuple(leakage)
        if len(items) != 2:
            raise ParameterError(f"leakage must give one entry per cylinder (2), got {len(items)}")
        out, desc = [], []
        for i, item in enumerate(items):
            name = f"leakage[{i}]"
            if item is None:
                out += [None, 0.0]
                desc.append(None)
            elif isinstance(item, Onset):
                # finite by construction; its final value must be a plausible coefficient
                if item.size is not None:
                    raise ShapeError(f"{name} = {item!r} needs one scalar amplitude "
                                     "[m^3/(s sqrt(Pa))]")
                check_leakage_coefficient(f"{name}.amplitude", item.amplitude)
                out += [item, 0.0]
                desc.append(item.to_dict())
            elif callable(item):
                check_leakage_coefficient(f"{name}(0)", item(0.0))
                out += [_checked_signal(name, item, float), 0.0]
                desc.append(item.to_dict() if hasattr(item, "to_dict") else repr(item))
            else:
                out += [None, check_leakage_coefficient(name, item)]
                desc.append(float(item))
        self._leak_desc = desc
        return tuple(out)

    # ----------------------------------------------------------------------------- interface
    def deriv(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot (8,) at time t [s], state x (8,), valve voltages u (2,) [V] (clipped to
        +-u_max)."""
        return np.array(self.deriv_floats(t, _floats(x), tuple(_floats(u))))

    def deriv_floats(self, t: float, x, u) -> tuple:
        """:meth:`deriv` on plain floats: x a sequence of 8 floats, u a tuple of 2 floats;
        returns a tuple of 8 floats (the simulator's float path; same values as ``deriv``):
        one call of the kernel (compiled, or its ``py_func``: ``hot_path``) and one
        ``pin.aba``. Each instance installs this as a closure over its own buffers at
        construction; the class-level method (for subclasses calling ``super()``) does the
        same through :meth:`_eval`."""
        r = self._eval(t, x, u, False)
        a = pin.aba(self._model, self._data, self._o.q, self._o.v, self._o.tau).tolist()
        return (x[2], x[3], *a, *r)

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """{"q" (2,) rad, "P1" (2,) Pa, "P2" (2,) Pa, "F" (2,) N (load cells, eq. 4.2)}: views
        of one new array (never of x)."""
        a = self._measure(t, tuple(_floats(x))).copy()
        return {"q": a[0:2], "P1": a[2:4], "P2": a[4:6], "F": a[6:8]}

    def truth(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """True internal signals (arrays):

        - "F_d" (2,) [N]: the given foot load; "F_contact" (2,) [N]: contact force;
          "F_ext" (2,) [N]: their sum, the total force on the foot; "penetration" (1,) [m];
        - "C_t" (2,) [m^3/(s sqrt(Pa))]: leakage fault coefficients; "w1", "w2" (2,) [Pa/s];
        - "x3" (2,) [N] hydraulic force; "F_a" (2,) [N] cylinder friction; "F_stop" (2,) [N];
        - "tau_ext" (2,) [N m] = J^T F_ext; "d" (2,) [N m]: the lumped mismatched disturbance
          of eq. 3.4 for this plant's own rigid-body model, d = J_a^T (F_a - F_stop) + tau_f
          - J^T F_ext, so that M q_ddot + C q_dot + G + d = J_a^T x3 holds;
        - "x3_dot" (2,) [N/s] and "f" (2,) [N/s]: the lumped matched disturbance of eq. 3.10
          for this plant's own actuator parameters, f = x3_dot - (f_1 u - f_2) (leakage
          fault, w and orifice effects together); "f_w" (2,) = A_1 w_1 - A_2 w_2 [N/s].
        """
        self._eval(t, _floats(x), _floats(u), True)
        return {name: np.array(getattr(self._o.truth, name)) for name in LegTruth._fields}

    def internal_signals(self, t: float, x, u) -> dict[str, np.ndarray]:
        """Every signal the kernel computes at (t, x, u): the :class:`LegOut` entries (pin.aba
        inputs, pressure rates, load cells, c, J_a, c_dot, x_p, V1, V2, Q1, Q2, q_L, tau_f, the
        saturated u) and the truth (arrays, copies), for tests and inspection."""
        self._eval(t, _floats(x), _floats(u), True)
        out = {name: np.array(getattr(self._o, name)) for name in LegOut._fields[:-2]}
        out.update((name, np.array(getattr(self._o.truth, name))) for name in LegTruth._fields)
        return out

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, int]:
        """Clip valve voltages to +-u_max [V] (eq. 3.46); return them and the clipped count."""
        a = np.asarray(u, dtype=float)
        if a.shape != (2,):
            raise ShapeError(f"u must have shape (2,) (one valve voltage per joint), got "
                             f"{a.shape}")
        out = np.empty(2)
        return out, self._saturate(a, out, self._umax)

    def check_initial_state(self, x0: np.ndarray) -> None:
        """Refuse a start state outside the physical range, before anything runs
        (:class:`ParameterError` naming ``x0[i]``, its label, value, range and fix): joint angles
        outside the robot's limits, a cylinder mount folded or a piston outside [0, stroke],
        a chamber pressure outside the clamp range ``pressure_limits`` (default [P_r, P_s]:
        tank to supply; e.g. a negative pressure)."""
        from .arm import check_joint_range
        x0 = [float(v) for v in x0]
        labels = self.state_labels
        check_joint_range("HydraulicLeg", labels, x0[:2], getattr(self.robot, "q_min", None),
                          getattr(self.robot, "q_max", None))
        for i in range(self._n):
            m, L = self._params.mount[i], self._params.cyl[i].stroke
            th = m.theta0 + m.sign * x0[i]
            x_p = triangle_mount(m, x0[i])[0] - m.c_min if 0.0 < th < math.pi else math.nan
            if not (0.0 <= x_p <= L):
                raise ParameterError(
                    f"HydraulicLeg start state x0[{i}] ({labels[i]}) = {x0[i]:.6g} rad puts "
                    f"piston {i + 1} at x_p = {x_p:.6g} m, outside its stroke [0, {L:g}] m "
                    f"(mount opening angle {th:.4g} rad); start at an angle inside the stroke")
        lo, hi = self._plim
        for i in range(4, 8):
            p = x0[i]
            if not (lo <= p <= hi):
                raise ParameterError(
                    f"HydraulicLeg start state x0[{i}] ({labels[i]}) = {p:.6g} Pa "
                    f"({p / 1e5:.6g} bar) is outside the chamber pressure range [{lo:.6g}, "
                    f"{hi:.6g}] Pa ([{lo / 1e5:.4g}, {hi / 1e5:.4g}] bar: tank P_r to supply "
                    f"P_s, or pressure_limits); start from a physical state, e.g. "
                    f"plant.static_state(q) (the pressures that hold the leg at rest at q)")

    def check_state(self, t: float, x: np.ndarray) -> tuple[int, str] | None:
        """First pressure outside [-margin P_s, (1 + margin) P_s], folded mount or piston more
        than a quarter stroke beyond its end stops, as (index, reason); None if fine.

        Fast path (called after every plant step): a state whose pressures are inside the
        limits and whose joints are inside a box of angles proven safe at construction
        (:meth:`_safe_joint_box`) is fine without trigonometry; any other state gets the full
        check, so the answer is always the full check's."""
        q1, q2, _, _, p11, p12, p21, p22 = x
        lo, hi, a1, b1, a2, b2 = self._q_safe
        if (lo <= p11 <= hi and lo <= p12 <= hi and lo <= p21 <= hi and lo <= p22 <= hi
                and a1 < q1 < b1 and a2 < q2 < b2):
            return None
        return self._check_state_full(t, x)

    def _mount_check(self, i: int, q: float) -> str | None:
        """Why joint angle q [rad] of joint i fails the divergence check (the mounting law
        gives the piston position), or None."""
        m, L = self._params.mount[i], self._params.cyl[i].stroke
        th = m.theta0 + m.sign * q
        if not (0.0 < th < math.pi):
            return (f"joint {self.state_labels[i]} = {q:.4g} rad has folded its cylinder mount "
                    f"(opening angle {th:.4g} rad outside (0, pi)); the leg left its workspace")
        x_p = triangle_mount(m, q)[0] - m.c_min
        if not (-0.25 * L <= x_p <= 1.25 * L):
            return (f"piston {i + 1} at x_p = {x_p:.4g} m is far beyond its end stops "
                    f"[0, {L:g}] m (joint {self.state_labels[i]} = {q:.4g} rad)")
        return None

    def _safe_joint_box(self, margin: float = 1e-6) -> tuple:
        """(p_lo, p_hi, q1_lo, q1_hi, q2_lo, q2_hi): pressure limits of :meth:`check_state`
        and, per joint, an open interval of angles inside which neither the folding nor the
        piston check can fail. The valid set of one joint is an interval (c(theta) grows
        monotonically on (0, pi)); its ends follow from c^2 = a^2 + b^2 - 2ab cos theta, are
        moved ``margin`` rad inwards and then verified with the full check itself (an
        interval whose ends pass contains only passing angles)."""
        box = list(self._pbad)
        for i in range(self._n):
            m, L = self._params.mount[i], self._params.cyl[i].stroke
            sa, ab = m.a * m.a + m.b * m.b, m.a * m.b
            th_lo, th_hi = 0.0, math.pi
            c_lo, c_hi = m.c_min - 0.25 * L, m.c_min + 1.25 * L
            if c_lo > 0.0:
                arg = (sa - c_lo * c_lo) / (2.0 * ab)
                th_lo = max(th_lo, math.acos(arg) if -1.0 <= arg <= 1.0 else
                            (math.pi if arg < -1.0 else 0.0))
            arg = (sa - c_hi * c_hi) / (2.0 * ab)
            th_hi = min(th_hi, math.acos(arg) if -1.0 <= arg <= 1.0 else
                        (0.0 if arg > 1.0 else math.pi))
            th_lo, th_hi = th_lo + margin, th_hi - margin
            q_a, q_b = sorted(((th_lo - m.theta0) / m.sign, (th_hi - m.theta0) / m.sign))
            q_a, q_b = q_a + margin, q_b - margin
            if not (q_a < q_b and self._mount_check(i, q_a) is None
                    and self._mount_check(i, q_b) is None):
                q_a, q_b = math.inf, -math.inf      # no fast path for this joint
            box += [q_a, q_b]
        return tuple(box)

    def _check_state_full(self, t: float, x) -> tuple[int, str] | None:
        """The divergence check of :meth:`check_state`, entry by entry."""
        lo, hi = self._pbad
        for i in range(4, 8):
            p = x[i]
            if not (lo <= p <= hi):
                return i, (f"pressure {self.state_labels[i]} = {p:.4g} Pa is far outside "
                           f"[0, P_s] (limit [{lo:.3g}, {hi:.3g}] Pa)")
        for i in range(self._n):       # folding first (both joints), then the pistons
            m = self._params.mount[i]
            if not (0.0 < m.theta0 + m.sign * x[i] < math.pi):
                return i, self._mount_check(i, x[i])
        for i in range(self._n):
            why = self._mount_check(i, x[i])
            if why is not None:
                return i, why
        return None

    def projection_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The box :meth:`post_step` clips to: the four chamber pressures in the clamp range
        ``pressure_limits`` [Pa], the other entries free; None when not clamping."""
        if not self.clamp_pressures:
            return None
        lo = np.full(len(self.state_labels), -math.inf)
        hi = np.full(len(self.state_labels), math.inf)
        lo[4:], hi[4:] = self._plim
        return lo, hi

    def post_step(self, x: np.ndarray) -> int:
        """Clip the pressures to the clamp range in place (if enabled); return how many."""
        if not self.clamp_pressures:
            return 0
        lo, hi = self._plim
        _, _, _, _, a, b, c, d = x
        if lo <= a <= hi and lo <= b <= hi and lo <= c <= hi and lo <= d <= hi:
            return 0
        return self._post_step_full(x)

    def _post_step_full(self, x) -> int:
        """:meth:`post_step` entry by entry."""
        if not self.clamp_pressures:
            return 0
        lo, hi = self._plim
        n = 0
        for i in (4, 5, 6, 7):
            p = x[i]
            if p < lo:
                x[i] = lo
                n += 1
            elif p > hi:
                x[i] = hi
                n += 1
        return n

    def params(self) -> dict:
        return {"plant": "HydraulicLeg", "robot": getattr(self.robot, "name", None),
                "actuators": self.actuators.to_dict(), **self._desc}

    # ---------------------------------------------------------------------------- helpers
    def static_state(self, q, t: float = 0.0, P2=None, *, null_flow: bool = False) -> np.ndarray:
        """A state at rest at joint angles q [rad] whose hydraulic forces hold gravity and the
        foot load at time t (u = 0, no friction at rest): J_a x3 = G(q) - J^T F_ext(t), with
        x3 = A_1 P1 - A_2 P2 the load force [N].

        The chamber pressures split x3 in one of two ways: ``null_flow=True`` puts them where a
        centred valve passes no net flow, P1 + P2 = P_s + P_r (chapter 4's start state);
        otherwise P2 [Pa] is given, or defaults to the mid pressure (P_s + P_r) / 2, and P1
        follows from x3."""
        q = as_vector("q", q, 2)
        act = self.actuators
        G = pin.computeGeneralizedGravity(self._model, self._data, q).copy()
        self._eval(t, [q[0], q[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (0.0, 0.0), True)
        x3 = (G - np.array(self._o.truth.tau_ext)) / np.array(self._o.J_a)
        if null_flow:
            if P2 is not None:
                raise ParameterError("static_state: give P2 or null_flow=True, not both")
            P1v = (x3 + act.A2 * (act.P_s + act.P_r)) / (act.A1 + act.A2)
            P2v = act.P_s + act.P_r - P1v
            return np.concatenate([q, np.zeros(2), P1v, P2v])
        P2v = (0.5 * (act.P_s + act.P_r) if P2 is None
               else np.broadcast_to(np.asarray(P2, dtype=float), (2,)))
        P1v = (x3 + act.A2 * P2v) / act.A1
        return np.concatenate([q, np.zeros(2), P1v, P2v])


__all__ = ["HydraulicLeg", "MatchedDisturbance", "LegParams", "LegOut",
           "LegTruth", "LegRecord", "TRUTH_LAYOUT", "make_rhs", "rhs_kernel"]


#: the leg's own methods that the compiled tick loop's parts stand for
_OWN = {name: getattr(HydraulicLeg, name) for name in ("measure", "truth", "saturate")}
