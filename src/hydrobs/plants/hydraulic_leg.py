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
tau_d, i.e. +J^T F_d on the right) plus the contact force of the optional spring wall
(contact.py; eq. 4.1 +J^T F_c).

Hydraulics per cylinder (eqs. 3.6-3.8): chamber pressures P_1 (cap side) and P_2 (rod side),

    P1_dot = beta_e / V_1 (-A_1 c_dot - q_L + Q_1) + w_1
    P2_dot = beta_e / V_2 ( A_2 c_dot + q_L - Q_2) + w_2

valve flows Q_1, Q_2 of eq. 3.8 with the signed root (valve.py), internal leakage
q_L = C_0 dP + C_t(t) sgn(dP) sqrt|dP| (eq. 3.7; leakage faults C_t(t), e.g.
:class:`~hydrobs.actuators.LeakageFault`; chapter 4's eq. 4.21 is C_t = C_l constant), and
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

Hot path: ``deriv`` is called 40 000 times per simulated second (RK4 at 1e-4 s). The law is
written once, readably, on plain floats with the math module (two joints written out) in
``_deriv_floats_reference``: one ``pin.aba`` on the plant's own ``pin.Data`` and closed-form
planar foot kinematics identified from the robot at construction (and checked against
``robot.task_pose`` / ``robot.task_jacobian`` there; a robot that is not a planar two-link
chain raises ModelError). The array forms in :mod:`hydrobs.actuators` are the reference of
that law: tests prove it equal to them. The plant's ``deriv_floats(t, x_list, u_tuple)`` (the
simulator's float path, see :mod:`hydrobs.sim.loop`; ``deriv`` wraps it) computes the same law
faster in one of two ways, both performing the reference's operations in the reference's
order, so every value is the reference's:

* the numba kernel ``_hydraulic_leg_numba.hydraulics`` (``hot_path == "numba"``): everything
  but the rigid body compiled once for all plants (on-disk cache), the plant's parameters in
  one float64 vector, time signals evaluated in Python once per stage time and passed in
  through it, and the one ``pin.aba`` per call in Python on the plant's own ``pin.Data``;
  bit-identical to the reference. It covers every option except friction laws other than
  TanhViscousFriction / SimscapeFriction and contact environments other than SpringWall;
* otherwise the law compiled to Python specialised to the plant's options and parameters
  (``_hydraulic_leg_codegen.py``: constants as literals, absent options generate no code,
  ``pin.aba`` inputs written through memoryviews; ``hot_path == "python: <reason>"``; also
  kept as ``_deriv_floats_python``).

``tests/test_hydraulic_leg_fast.py`` checks both at random and wild states for every option
combination, and whole simulations bit-identical to one integrating the reference on the
array path. ``truth``, the load cell of ``measure``, ``check_state`` and ``post_step`` have
generated or hand-written fast paths of the same kind; the simulator records ``truth``
through ``truth_flat``. Time signals are cached for the last t. Measured (CPU time, 2 shared
cores, chapter-3 options): one ``deriv_floats`` call about 1.8 us with the kernel, 2.8 us
generated Python, 4.4 us the readable reference law, against 0.78 us for one bare
``pin.aba``. Importing numba and loading the cached kernel costs about 0.3-0.5 s once per
process at the first plant (about 1.4 s more to compile when the cache is cold);
``import hydrobs`` itself does not import numba.

Pressure clamps (``post_step``, optional, counted): after each step pressures are clipped to
[p_lo, p_hi], by default [P_r, P_s] of each valve: the anti-cavitation check valves to tank
and the supply relief valve a real circuit has [assumption; the thesis's flow law is only
defined inside this range]. ``check_state`` flags a pressure outside
[-margin P_s, (1 + margin) P_s] (margin 0.5), a joint that folds its cylinder mount (opening
angle outside (0, pi)) or a piston more than a quarter stroke beyond its stops as divergence.

Symbols
-------
=========  ================  ==========================================
thesis     code              meaning [unit]
=========  ================  ==========================================
q, q_dot   q1, q2, v1, v2    joint angles [rad], velocities [rad/s]
P_1, P_2   P1_*, P2_*        chamber pressures [Pa]
x_3        x3                hydraulic force A_1 P_1 - A_2 P_2 [N]
F          F                 load-cell force x_3 - F_a [N]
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
from typing import Callable

import numpy as np
import pinocchio as pin

from .._validation import as_vector, check_range
from ..actuators.hydraulics import HydraulicActuators
from ..actuators.leakage import check_leakage_coefficient
from ..actuators.mounting import HyQLegMounting
from ..actuators.presets import hyq_actuators
from ..errors import ModelError, NonFiniteError, ParameterError, ShapeError
from ..sim.interfaces import Plant
from ._hydraulic_leg_codegen import TRUTH_LAYOUT, build_fast_paths

_sqrt = math.sqrt
_sin = math.sin
_cos = math.cos


def _root(d: float, dl2: float) -> float:
    """Signed (optionally regularised) square root of valve.py, on one float."""
    if dl2 > 0.0:
        return d / _sqrt(_sqrt(d * d + dl2))
    return _sqrt(d) if d >= 0.0 else -_sqrt(-d)


def _floats(a) -> list:
    """A state or input as a list of Python floats."""
    return a.tolist() if type(a) is np.ndarray else [float(v) for v in a]


def _two_floats(a) -> tuple[float, float]:
    return float(a[0]), float(a[1])


def _four_floats(w) -> tuple[float, float, float, float]:
    (a, b), (c, d) = w
    return float(a), float(b), float(c), float(d)


def _friction_pair(name: str, value):
    """None, one friction law (used for both joints) or two of them -> two scalar callables."""
    if value is None:
        return (None, None), None, (None, None)
    laws = tuple(value) if isinstance(value, (tuple, list)) else (value, value)
    if len(laws) != 2:
        raise ParameterError(f"{name} must be one friction law or two (one per joint), got "
                             f"{len(laws)}")
    fns = []
    for law in laws:
        if law is None:
            fns.append(None)
            continue
        if not hasattr(law, "force_scalar"):
            raise ParameterError(f"{name}: {type(law).__name__} has no force_scalar(v); use "
                                 f"TanhViscousFriction or SimscapeFriction")
        fns.append(law.force_scalar)
    desc = [law.to_dict() if hasattr(law, "to_dict") else repr(law) for law in laws]
    return tuple(fns), desc, laws


@dataclass(frozen=True)
class FootLoad:
    """Force on the foot F(t) [N] (thesis plane x, y), a plain-float signal for the hot path:

        F(t) = amplitude (1 - exp(-rate (t - t_on)))   for t_on <= t < t_off, else 0;
        rate = inf gives a step.

    Chapter 3 (sec. 3.5.1): ``FootLoad((10, -20), rate=1.0)``, F_d = [10, -20](1 - e^-t) N.
    Chapter 4 case 1: ``FootLoad((10, -10), t_on=5.0, t_off=15.0)``, a 10 s step.

    Parameters
    ----------
    amplitude : (float, float)
        Final force (F_x, F_y) [N].
    rate : float
        Rise rate [1/s] (> 0; math.inf for a step).
    t_on, t_off : float
        Start and end times [s], 0 <= t_on < t_off (t_off may be inf).
    """

    amplitude: tuple[float, float]
    rate: float = math.inf
    t_on: float = 0.0
    t_off: float = math.inf

    def __post_init__(self) -> None:
        a = as_vector("amplitude", self.amplitude, 2)
        object.__setattr__(self, "amplitude", (float(a[0]), float(a[1])))
        if not (float(self.rate) > 0.0):
            raise ParameterError(f"rate = {self.rate} 1/s must be > 0 (math.inf for a step)")
        t_on = check_range("t_on", self.t_on, 0.0, 1e9, "s")
        if not (float(self.t_off) > t_on):
            raise ParameterError(f"t_off = {self.t_off} s must be later than t_on = {t_on} s")

    def __call__(self, t: float) -> tuple[float, float]:
        if t < self.t_on or t >= self.t_off:
            return 0.0, 0.0
        if self.rate == math.inf:
            return self.amplitude
        g = 1.0 - math.exp(-self.rate * (t - self.t_on))
        return self.amplitude[0] * g, self.amplitude[1] * g

    def to_dict(self) -> dict:
        return {"type": "FootLoad", "amplitude": list(self.amplitude), "rate": self.rate,
                "t_on": self.t_on, "t_off": self.t_off}


@dataclass(frozen=True)
class MatchedDisturbance:
    """Matched pressure-rate disturbances w_1(t), w_2(t) [Pa/s] of eq. 3.6 built from one sum
    of sines, a plain-float signal for the hot path:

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
        terms = []
        for i, term in enumerate(self.terms):
            a = as_vector(f"terms[{i}]", term, 3)
            terms.append((float(a[0]), float(a[1]), float(a[2])))
        if not terms:
            raise ParameterError("terms must hold at least one (amplitude, omega, phase) term")
        object.__setattr__(self, "terms", tuple(terms))
        g1 = as_vector("w1_gain", self.w1_gain, 2)
        g2 = as_vector("w2_gain", self.w2_gain, 2)
        object.__setattr__(self, "w1_gain", (float(g1[0]), float(g1[1])))
        object.__setattr__(self, "w2_gain", (float(g2[0]), float(g2[1])))

    def signal(self, t: float) -> float:
        """s(t) [Pa/s]."""
        s = 0.0
        for a, w, ph in self.terms:
            s += a * math.sin(w * t + ph)
        return s

    def __call__(self, t: float):
        s = self.signal(t)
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
        Cylinder friction F_a(c_dot) [N] (e.g. ``hyq_cylinder_friction(3)``); None = none.
    joint_friction : friction law or (law, law), optional
        Joint friction tau_f(q_dot) [N m] (e.g. ``hyq_joint_friction()``); None = none.
    foot_force : FootLoad, callable t -> (2,) or array (2,), optional
        Force F_d acting on the foot [N], thesis plane (x, y). A :class:`FootLoad` is the
        fastest (plain floats); other callables are converted each call.
    matched_disturbance : MatchedDisturbance or callable t -> (w1 (2,), w2 (2,)), optional
        Pressure-rate disturbances of the two chambers [Pa/s] per cylinder.

    Time signals (foot_force, matched_disturbance, leakage) must be functions of t alone: the
    plant caches their values for the last t it saw (RK4 asks for each stage time twice).
    leakage : (C_t1, C_t2), optional
        Leakage fault coefficient per cylinder [m^3/(s sqrt(Pa))]: None, a float, or a callable
        t -> float (e.g. :class:`~hydrobs.actuators.LeakageFault`).
    contact : SpringWall, optional
        Contact environment at the foot.
    end_stops : bool
        Model the cylinder end stops (spring-damper beyond [0, stroke]).
    clamp_pressures : bool
        Clamp pressures to ``pressure_limits`` in :meth:`post_step` (counted).
    pressure_limits : (p_lo, p_hi), optional
        Clamp range [Pa]; default (max P_r, min P_s) of the two valves.
    """

    state_labels = ("q1", "q2", "v1", "v2", "P1_hfe", "P1_kfe", "P2_hfe", "P2_kfe")
    input_labels = ("u_hfe", "u_kfe")
    #: keys and shapes of :meth:`truth` in order (the simulator's flat truth recording)
    truth_layout = TRUTH_LAYOUT

    def __init__(self, robot, actuators: HydraulicActuators | None = None, *,
                 cylinder_friction=None, joint_friction=None,
                 foot_force: Callable[[float], np.ndarray] | np.ndarray | None = None,
                 matched_disturbance: Callable[[float], tuple] | None = None,
                 leakage=None, contact=None, end_stops: bool = True,
                 clamp_pressures: bool = True, pressure_limits=None,
                 pressure_margin: float = 0.5) -> None:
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
            for i, mount in enumerate((act.mounting.hfe, act.mounting.kfe)):
                th = sorted(mount.theta0 + mount.sign * float(v) for v in (q_lo[i], q_hi[i]))
                if not (0.0 < th[0] and th[1] < math.pi):
                    raise ParameterError(
                        f"joint {i + 1} range [{float(q_lo[i]):.4g}, {float(q_hi[i]):.4g}] rad of "
                        f"the robot folds its cylinder mount (opening angle {th[0]:.4g} to "
                        f"{th[1]:.4g} rad must stay inside (0, pi)); the mounting does not fit "
                        f"this robot's angle convention (HyQ hind leg: q = 0 straight down)")
        self._model = robot.model
        self._data = robot.model.createData()
        self._qb = np.zeros(2)
        self._vb = np.zeros(2)
        self._tb = np.zeros(2)

        # --- constants for the hot path ---------------------------------------------------
        m = act.mounting
        self._mc = (m.hfe.a ** 2 + m.hfe.b ** 2, m.hfe.a * m.hfe.b, m.hfe.theta0,
                    float(m.hfe.sign), m.hfe.c_min,
                    m.kfe.a ** 2 + m.kfe.b ** 2, m.kfe.a * m.kfe.b, m.kfe.theta0,
                    float(m.kfe.sign), m.kfe.c_min)
        c1, c2 = act.cylinders
        v1, v2 = act.valves
        self._cyl = (c1.A1, c1.A2, c1.V01, c1.V02, c1.x_ref, c1.stroke,
                     c2.A1, c2.A2, c2.V01, c2.V02, c2.x_ref, c2.stroke)
        self._stops = ((c1.k_stop, c1.d_stop, c2.k_stop, c2.d_stop) if end_stops else None)
        self._val = (v1.k, v1.P_s, v1.P_r, v1.dp_smooth ** 2,
                     v2.k, v2.P_s, v2.P_r, v2.dp_smooth ** 2)
        self._umax = (v1.u_max, v2.u_max)
        self._beta = act.beta_e
        self._C0 = tuple(act.C0)

        self._cf, cf_desc, self._cf_laws = _friction_pair("cylinder_friction", cylinder_friction)
        self._jf, jf_desc, self._jf_laws = _friction_pair("joint_friction", joint_friction)

        # foot force
        self._Fd_fn, self._Fd_const = None, (0.0, 0.0)
        self._Fd_raw, self._Fd_native = None, False
        if foot_force is not None:
            if callable(foot_force):
                self._check_vec2("foot_force(0)", foot_force(0.0))
                self._Fd_raw = foot_force
                if isinstance(foot_force, FootLoad):
                    self._Fd_fn = foot_force
                    self._Fd_native = True
                else:   # user callables may return arrays: hand the hot path two floats
                    self._Fd_fn = lambda t, _f=foot_force: _two_floats(_f(t))
            else:
                f = as_vector("foot_force", foot_force, 2)
                self._Fd_const = (float(f[0]), float(f[1]))
        # matched disturbance
        self._w_fn = self._w_raw = None
        self._w_native = type(matched_disturbance) is MatchedDisturbance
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
            self._w_fn = lambda t, _f=matched_disturbance: _four_floats(_f(t))
            self._w_raw = matched_disturbance
        # leakage
        self._lk = self._leakage(leakage)
        # contact
        if contact is not None and not hasattr(contact, "force_scalar"):
            raise ParameterError(f"contact must be a contact environment such as SpringWall, got "
                                 f"{type(contact).__name__}")
        self.contact = contact
        self._has_foot = (foot_force is not None) or (contact is not None)

        self._sig_t = math.nan     # time-signal cache (NaN never equals a time)
        self._sig = ()

        # planar foot kinematics, identified from the robot and checked
        self._leg = self._identify_leg(robot)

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
        self._desc = {"cylinder_friction": cf_desc, "joint_friction": jf_desc,
                      "foot_force": None if foot_force is None else
                      (foot_force.to_dict() if hasattr(foot_force, "to_dict") else
                       repr(foot_force) if callable(foot_force) else list(self._Fd_const)),
                      "matched_disturbance": None if matched_disturbance is None else
                      (matched_disturbance.to_dict() if hasattr(matched_disturbance, "to_dict")
                       else repr(matched_disturbance)),
                      "leakage": self._leak_desc,
                      "contact": contact.to_dict() if hasattr(contact, "to_dict") else
                      (None if contact is None else repr(contact)),
                      "end_stops": bool(end_stops), "clamp_pressures": self.clamp_pressures,
                      "pressure_limits": [lo, hi]}
        self._q_safe = self._safe_joint_box()

        self._install_fast_paths()

    _GENERATED = ("deriv_floats", "truth_flat", "_truth_floats", "_load_cell_floats",
                  "_fast_src", "_deriv_floats_python", "_kernel_params", "hot_path")

    def _install_fast_paths(self) -> None:
        """Install the hot paths for this instance. ``deriv_floats`` (unless a subclass
        overrides it): the numba kernel of the hydraulics plus one ``pin.aba``
        (``_hydraulic_leg_numba.py``) when the kernel covers the plant's options, else the
        generated pure-Python law (``_hydraulic_leg_codegen.py``, kept as
        ``_deriv_floats_python``); ``hot_path`` says which ("numba" or "python: <reason>").
        ``truth_flat`` (unless a subclass overrides ``truth``) and the load cell are generated
        Python (called once per controller tick)."""
        P = self._fast_params()
        fast_d, fast_t, self._load_cell_floats, self._fast_src = build_fast_paths(P)
        self._deriv_floats_python = fast_d
        self._truth_floats = fast_t
        from . import _hydraulic_leg_numba as nb      # lazily: `import hydrobs` stays light
        why = nb.unsupported(P)
        self._kernel_params = None
        if why is None:
            fast_d, self._kernel_params = nb.build_deriv_floats(P)
            self.hot_path = "numba"
        else:
            self.hot_path = f"python: {why}"
        if type(self).deriv_floats is HydraulicLeg.deriv_floats:
            self.deriv_floats = fast_d
        if type(self).truth is HydraulicLeg.truth:
            # the simulator's flat truth recording (hydrobs.sim.loop): one row per tick
            self.truth_flat = fast_t

    def __getstate__(self) -> dict:
        # copies (copy.deepcopy, pickle) recompile the hot path on their own pin.Data and
        # buffers instead of sharing this instance's
        return {k: v for k, v in self.__dict__.items() if k not in self._GENERATED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._install_fast_paths()

    def _fast_params(self) -> dict:
        """The plant's parameters for the code generator (one dict of plain values)."""
        return {"umax": self._umax, "mc": self._mc, "cyl": self._cyl, "stops": self._stops,
                "val": self._val, "beta": self._beta, "C0": self._C0,
                "leak": ((self._lk[0], self._lk[1]), (self._lk[2], self._lk[3])),
                "w_fn": self._w_raw, "w_native": self._w_native, "Fd_fn": self._Fd_raw,
                "Fd_native": self._Fd_native, "Fd_const": self._Fd_const,
                "cf": self._cf_laws, "jf": self._jf_laws, "contact": self.contact,
                "has_foot": self._has_foot, "leg": self._leg, "model": self._model,
                "data": self._data, "qb": self._qb, "vb": self._vb, "tb": self._tb}

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _check_vec2(name, value) -> np.ndarray:
        return as_vector(name, value, 2)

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
            elif callable(item):
                check_leakage_coefficient(f"{name}(0)", item(0.0))
                out += [item, 0.0]
                desc.append(item.to_dict() if hasattr(item, "to_dict") else repr(item))
            else:
                out += [None, check_leakage_coefficient(name, item)]
                desc.append(float(item))
        self._leak_desc = desc
        return tuple(out)

    @staticmethod
    def _identify_leg(robot):
        """Planar 2R foot kinematics p = p_h + R(s q1) (u1 + R(s q2) u2) from task_pose."""
        tp = robot.task_pose
        p00 = np.asarray(tp(np.array([0.0, 0.0])), dtype=float)
        p0pi = np.asarray(tp(np.array([0.0, math.pi])), dtype=float)
        ppi0 = np.asarray(tp(np.array([math.pi, 0.0])), dtype=float)
        ph = 0.5 * (p00 + ppi0)
        u1 = 0.5 * (p00 + p0pi) - ph
        u2 = 0.5 * (p00 - p0pi)
        p0h = np.asarray(tp(np.array([0.0, 0.5 * math.pi])), dtype=float) - ph - u1
        cross = u2[0] * p0h[1] - u2[1] * p0h[0]
        s = 1.0 if cross > 0 else -1.0
        leg = (float(u1[0]), float(u1[1]), float(u2[0]), float(u2[1]), s,
               float(ph[0]), float(ph[1]))
        rng = np.random.default_rng(0)
        for _ in range(5):
            q = rng.uniform(-math.pi, math.pi, 2)
            p, J = HydraulicLeg._leg_kinematics(leg, q[0], q[1])
            p_ref = np.asarray(tp(q), dtype=float)
            J_ref = np.asarray(robot.task_jacobian(q), dtype=float)
            if (np.max(np.abs(np.asarray(p) - p_ref)) > 1e-9
                    or np.max(np.abs(np.asarray(J) - J_ref)) > 1e-9):
                raise ModelError("HydraulicLeg needs a planar two-link leg (both joint axes "
                                 "normal to the thesis plane); the robot's task_pose does not "
                                 "match a planar 2R chain")
        return leg

    @staticmethod
    def _leg_kinematics(leg, q1, q2):
        """Foot position (2,) and task Jacobian (2, 2) from the identified planar chain."""
        u1x, u1y, u2x, u2y, s, phx, phy = leg
        c, sn = math.cos(s * q1), math.sin(s * q1)
        r1x, r1y = c * u1x - sn * u1y, sn * u1x + c * u1y
        c, sn = math.cos(s * (q1 + q2)), math.sin(s * (q1 + q2))
        r2x, r2y = c * u2x - sn * u2y, sn * u2x + c * u2y
        p = (phx + r1x + r2x, phy + r1y + r2y)
        J = ((-s * (r1y + r2y), -s * r2y), (s * (r1x + r2x), s * r2x))
        return p, J

    # ------------------------------------------------------------------------- the hot path
    def deriv(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x_dot (8,) at time t [s], state x (8,), valve voltages u (2,) [V] (clipped to
        +-u_max)."""
        return np.array(self.deriv_floats(
            t, x.tolist() if type(x) is np.ndarray else [float(a) for a in x],
            u.tolist() if type(u) is np.ndarray else (float(u[0]), float(u[1]))))

    def deriv_floats(self, t: float, x, u) -> tuple:
        """:meth:`deriv` on plain floats: x a sequence of 8 floats, u of 2 floats; returns a
        tuple of 8 floats (the simulator's float path; same values as ``deriv``).

        Each instance replaces this method at construction by the numba kernel of its
        hydraulics plus one ``pin.aba`` (``_hydraulic_leg_numba.py``) or, for options the
        kernel does not cover, by Python code generated for its own options and parameters
        (``_hydraulic_leg_codegen.py``; the source is in ``self._fast_src``); both compute
        :meth:`_deriv_floats_reference` with the same operations in the same order
        (``self.hot_path`` says which). This class-level version is the reference itself."""
        return self._deriv_floats_reference(t, x, u)

    def _deriv_floats_reference(self, t: float, x, u, _detail: dict | None = None) -> tuple:
        """The right-hand side on plain floats, written out readably: the reference the
        generated hot path is tested against (bit for bit with ``full=True``). With
        ``_detail`` (a dict) it also stores the intermediate signals there."""
        q1, q2, v1, v2, p11, p12, p21, p22 = x
        u1, u2 = u
        um1, um2 = self._umax
        if u1 > um1:
            u1 = um1
        elif u1 < -um1:
            u1 = -um1
        if u2 > um2:
            u2 = um2
        elif u2 < -um2:
            u2 = -um2

        # mounting kinematics: c = sqrt(a^2 + b^2 - 2ab cos th), J_a = sign ab sin th / c
        sa1, ab1, th01, sg1, cm1, sa2, ab2, th02, sg2, cm2 = self._mc
        th = th01 + sg1 * q1
        c1 = _sqrt(sa1 - 2.0 * ab1 * _cos(th))
        J1 = sg1 * ab1 * _sin(th) / c1
        th = th02 + sg2 * q2
        c2 = _sqrt(sa2 - 2.0 * ab2 * _cos(th))
        J2 = sg2 * ab2 * _sin(th) / c2
        cd1 = J1 * v1
        cd2 = J2 * v2

        # chamber volumes (cylinder.py)
        A11, A21, V011, V021, xr1, L1, A12, A22, V012, V022, xr2, L2 = self._cyl
        xp1 = c1 - cm1
        xp2 = c2 - cm2
        V11 = V011 + A11 * (xp1 - xr1)
        V21 = V021 - A21 * (xp1 - xr1)
        V12 = V012 + A12 * (xp2 - xr2)
        V22 = V022 - A22 * (xp2 - xr2)

        # valve flows, eq. 3.8 (signed root; u = 0 gives no flow)
        k1, Ps1, Pr1, dl1, k2, Ps2, Pr2, dl2 = self._val
        if u1 >= 0.0:
            da, db = Ps1 - p11, p21 - Pr1
        else:
            da, db = p11 - Pr1, Ps1 - p21
        if dl1 > 0.0:
            Q11 = k1 * u1 * _root(da, dl1)
            Q21 = k1 * u1 * _root(db, dl1)
        else:
            Q11 = k1 * u1 * (_sqrt(da) if da >= 0.0 else -_sqrt(-da))
            Q21 = k1 * u1 * (_sqrt(db) if db >= 0.0 else -_sqrt(-db))
        if u2 >= 0.0:
            da, db = Ps2 - p12, p22 - Pr2
        else:
            da, db = p12 - Pr2, Ps2 - p22
        if dl2 > 0.0:
            Q12 = k2 * u2 * _root(da, dl2)
            Q22 = k2 * u2 * _root(db, dl2)
        else:
            Q12 = k2 * u2 * (_sqrt(da) if da >= 0.0 else -_sqrt(-da))
            Q22 = k2 * u2 * (_sqrt(db) if db >= 0.0 else -_sqrt(-db))

        # time signals (functions of t only), cached for the last t: RK4 evaluates each
        # stage time twice (k2/k3 at t + h/2; k4 of one step and k1 of the next at t_k+1)
        if t == self._sig_t:
            Ct1, Ct2, w11, w12, w21, w22, Fdx, Fdy = self._sig
        else:
            f_c1, Ct1, f_c2, Ct2 = self._lk
            if f_c1 is not None:
                Ct1 = f_c1(t)
            if f_c2 is not None:
                Ct2 = f_c2(t)
            if self._w_fn is not None:
                w11, w12, w21, w22 = self._w_fn(t)
            else:
                w11 = w12 = w21 = w22 = 0.0
            if self._Fd_fn is not None:
                Fdx, Fdy = self._Fd_fn(t)
            else:
                Fdx, Fdy = self._Fd_const
            self._sig_t = t
            self._sig = (Ct1, Ct2, w11, w12, w21, w22, Fdx, Fdy)

        # internal leakage, eq. 3.7
        C01, C02 = self._C0
        dP1 = p11 - p21
        dP2 = p12 - p22
        qL1 = C01 * dP1 + (Ct1 * _sqrt(dP1) if dP1 >= 0.0 else -Ct1 * _sqrt(-dP1))
        qL2 = C02 * dP2 + (Ct2 * _sqrt(dP2) if dP2 >= 0.0 else -Ct2 * _sqrt(-dP2))

        # pressure dynamics, eq. 3.6
        beta = self._beta
        P11d = beta / V11 * (-A11 * cd1 - qL1 + Q11) + w11
        P21d = beta / V21 * (A21 * cd1 + qL1 - Q21) + w21
        P12d = beta / V12 * (-A12 * cd2 - qL2 + Q12) + w12
        P22d = beta / V22 * (A22 * cd2 + qL2 - Q22) + w22

        # cylinder forces: hydraulic - friction + end stop
        x31 = A11 * p11 - A21 * p21
        x32 = A12 * p12 - A22 * p22
        fc1, fc2 = self._cf
        Fa1 = fc1(cd1) if fc1 is not None else 0.0
        Fa2 = fc2(cd2) if fc2 is not None else 0.0
        Fs1 = Fs2 = 0.0
        st = self._stops
        if st is not None:
            if xp1 < 0.0:
                Fs1 = max(-st[0] * xp1 - st[1] * cd1, 0.0)
            elif xp1 > L1:
                Fs1 = min(-st[0] * (xp1 - L1) - st[1] * cd1, 0.0)
            if xp2 < 0.0:
                Fs2 = max(-st[2] * xp2 - st[3] * cd2, 0.0)
            elif xp2 > L2:
                Fs2 = min(-st[2] * (xp2 - L2) - st[3] * cd2, 0.0)
        jf1, jf2 = self._jf
        tf1 = jf1(v1) if jf1 is not None else 0.0
        tf2 = jf2(v2) if jf2 is not None else 0.0
        tau1 = J1 * (x31 - Fa1 + Fs1) - tf1
        tau2 = J2 * (x32 - Fa2 + Fs2) - tf2

        # force on the foot through the task Jacobian (closed-form planar chain)
        Fcx = Fcy = 0.0
        pen = 0.0
        if self._has_foot:
            u1x, u1y, u2x, u2y, s, phx, phy = self._leg
            a = s * q1
            cs, sn = _cos(a), _sin(a)
            r1x = cs * u1x - sn * u1y
            r1y = sn * u1x + cs * u1y
            a = s * (q1 + q2)
            cs, sn = _cos(a), _sin(a)
            r2x = cs * u2x - sn * u2y
            r2y = sn * u2x + cs * u2y
            j11 = -s * (r1y + r2y)
            j12 = -s * r2y
            j21 = s * (r1x + r2x)
            j22 = s * r2x
            if self.contact is not None:
                Fcx, Fcy, pen = self.contact.force_scalar(
                    phx + r1x + r2x, phy + r1y + r2y, j11 * v1 + j12 * v2, j21 * v1 + j22 * v2)
            Fx = Fdx + Fcx
            Fy = Fdy + Fcy
            tau1 += j11 * Fx + j21 * Fy
            tau2 += j12 * Fx + j22 * Fy

        qb, vb, tb = self._qb, self._vb, self._tb
        qb[0] = q1
        qb[1] = q2
        vb[0] = v1
        vb[1] = v2
        tb[0] = tau1
        tb[1] = tau2
        a0, a1 = pin.aba(self._model, self._data, qb, vb, tb).tolist()
        if _detail is not None:
            # f = x3_dot - (f_1 u - f_2) with f_1, f_2 of eq. 3.11 (clamped roots, hydraulics.py)
            fl = []
            for (g1, g2, k, uu, Ps, Pr, pa, pb, A1, A2, cd, C0, dP, xd) in (
                    (A11 * beta / V11, A21 * beta / V21, k1, u1, Ps1, Pr1, p11, p21, A11, A21,
                     cd1, C01, dP1, A11 * P11d - A21 * P21d),
                    (A12 * beta / V12, A22 * beta / V22, k2, u2, Ps2, Pr2, p12, p22, A12, A22,
                     cd2, C02, dP2, A12 * P12d - A22 * P22d)):
                if uu >= 0.0:
                    R1, R2 = _sqrt(max(Ps - pa, 0.0)), _sqrt(max(pb - Pr, 0.0))
                else:
                    R1, R2 = _sqrt(max(pa - Pr, 0.0)), _sqrt(max(Ps - pb, 0.0))
                f1u = (g1 * R1 + g2 * R2) * k * uu
                f2 = g1 * (A1 * cd + C0 * dP) + g2 * (A2 * cd + C0 * dP)
                fl.append((xd, xd - f1u + f2))
            _detail.update(x3_dot=(fl[0][0], fl[1][0]), f=(fl[0][1], fl[1][1]),
                           f_w=(A11 * w11 - A21 * w21, A12 * w12 - A22 * w22),
                           tau_ext=(tau1 - J1 * (x31 - Fa1 + Fs1) + tf1,
                                    tau2 - J2 * (x32 - Fa2 + Fs2) + tf2))
            _detail.update(
                c=(c1, c2), J_a=(J1, J2), c_dot=(cd1, cd2), V1=(V11, V12), V2=(V21, V22),
                Q1=(Q11, Q12), Q2=(Q21, Q22), q_L=(qL1, qL2), C_t=(Ct1, Ct2),
                w1=(w11, w12), w2=(w21, w22), x3=(x31, x32), F_a=(Fa1, Fa2),
                F_stop=(Fs1, Fs2), tau_f=(tf1, tf2), tau=(tau1, tau2), F_d=(Fdx, Fdy),
                F_contact=(Fcx, Fcy), penetration=pen, u=(u1, u2))
        return (v1, v2, a0, a1, P11d, P12d, P21d, P22d)

    # --------------------------------------------------------------------------- interface
    def _load_cell(self, x) -> tuple[float, float]:
        """Load-cell forces x3 - F_a + F_stop [N] (eq. 4.2) at state x (plain floats)."""
        q1, q2, v1, v2, p11, p12, p21, p22 = _floats(x)
        sa1, ab1, th01, sg1, cm1, sa2, ab2, th02, sg2, cm2 = self._mc
        A11, A21, _, _, _, L1, A12, A22, _, _, _, L2 = self._cyl
        out = []
        for (sa, ab, th0, sg, cm, q, v, A1, A2, pa, pb, L, fc, i) in (
                (sa1, ab1, th01, sg1, cm1, q1, v1, A11, A21, p11, p21, L1, self._cf[0], 0),
                (sa2, ab2, th02, sg2, cm2, q2, v2, A12, A22, p12, p22, L2, self._cf[1], 2)):
            th = th0 + sg * q
            c = _sqrt(sa - 2.0 * ab * _cos(th))
            cd = sg * ab * _sin(th) / c * v
            F = A1 * pa - A2 * pb - (fc(cd) if fc is not None else 0.0)
            st = self._stops
            if st is not None:
                xp = c - cm
                if xp < 0.0:
                    F += max(-st[i] * xp - st[i + 1] * cd, 0.0)
                elif xp > L:
                    F += min(-st[i] * (xp - L) - st[i + 1] * cd, 0.0)
            out.append(F)
        return out[0], out[1]

    def measure(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """{"q" (2,) rad, "P1" (2,) Pa, "P2" (2,) Pa, "F" (2,) N (load cells, eq. 4.2)}: views
        of one new array (never of x)."""
        xl = _floats(x)
        F1, F2 = self._load_cell_floats(xl)
        a = np.array((xl[0], xl[1], xl[4], xl[5], xl[6], xl[7], F1, F2))
        return {"q": a[0:2], "P1": a[2:4], "P2": a[4:6], "F": a[6:8]}

    def truth(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        """True internal signals (arrays):

        - "F_d" (2,) [N]: the given foot load; "F_contact" (2,) [N]: spring-wall force;
          "F_ext" (2,) [N]: their sum, the total force on the foot; "penetration" (1,) [m];
        - "C_t" (2,) [m^3/(s sqrt(Pa))]: leakage fault coefficients; "w1", "w2" (2,) [Pa/s];
        - "x3" (2,) [N] hydraulic force; "F_a" (2,) [N] cylinder friction; "F_stop" (2,) [N];
        - "tau_ext" (2,) [N m] = J^T F_ext; "d" (2,) [N m]: the lumped mismatched disturbance
          of eq. 3.4 for this plant's own rigid-body model, d = J_a^T (F_a - F_stop) + tau_f
          - J^T F_ext, so that M q_ddot + C q_dot + G + d = J_a^T x3 holds exactly;
        - "x3_dot" (2,) [N/s] and "f" (2,) [N/s]: the lumped matched disturbance of eq. 3.10
          for this plant's own actuator parameters, f = x3_dot - (f_1 u - f_2) (leakage
          fault, w and orifice effects together); "f_w" (2,) = A_1 w_1 - A_2 w_2 [N/s].
        """
        a = np.array(self._truth_floats(t, _floats(x), _floats(u)))
        return {"F_d": a[0:2], "F_contact": a[2:4], "F_ext": a[4:6], "penetration": a[6:7],
                "C_t": a[7:9], "w1": a[9:11], "w2": a[11:13], "x3": a[13:15], "F_a": a[15:17],
                "F_stop": a[17:19], "tau_ext": a[19:21], "d": a[21:23], "x3_dot": a[23:25],
                "f": a[25:27], "f_w": a[27:29]}

    def _truth_reference(self, t: float, x, u) -> dict[str, np.ndarray]:
        """:meth:`truth` from the reference right-hand side (tests)."""
        det: dict = {}
        self._deriv_floats_reference(t, _floats(x), _floats(u), det)
        J1, J2 = det["J_a"]
        Fa1, Fa2 = det["F_a"]
        Fs1, Fs2 = det["F_stop"]
        tf1, tf2 = det["tau_f"]
        te1, te2 = det["tau_ext"]
        Fd, Fc = det["F_d"], det["F_contact"]
        arr = np.array
        return {"F_d": arr(Fd), "F_contact": arr(Fc),
                "F_ext": arr((Fd[0] + Fc[0], Fd[1] + Fc[1])),
                "penetration": arr((det["penetration"],)), "C_t": arr(det["C_t"]),
                "w1": arr(det["w1"]), "w2": arr(det["w2"]), "x3": arr(det["x3"]),
                "F_a": arr(det["F_a"]), "F_stop": arr(det["F_stop"]),
                "tau_ext": arr((te1, te2)),
                "d": arr((J1 * (Fa1 - Fs1) + tf1 - te1, J2 * (Fa2 - Fs2) + tf2 - te2)),
                "x3_dot": arr(det["x3_dot"]), "f": arr(det["f"]), "f_w": arr(det["f_w"])}

    def saturate(self, u: np.ndarray) -> tuple[np.ndarray, int]:
        """Clip valve voltages to +-u_max [V] (eq. 3.46); return them and the clipped count."""
        a = np.asarray(u, dtype=float)
        if a.shape != (2,):
            raise ShapeError(f"u must have shape (2,) (one valve voltage per joint), got "
                             f"{a.shape}")
        u1, u2 = a.tolist()
        um1, um2 = self._umax
        n = 0
        if u1 > um1 or u1 < -um1:
            u1 = um1 if u1 > 0 else -um1
            n += 1
        if u2 > um2 or u2 < -um2:
            u2 = um2 if u2 > 0 else -um2
            n += 1
        return np.array((u1, u2)), n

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

    def _safe_joint_box(self, margin: float = 1e-6) -> tuple:
        """(p_lo, p_hi, q1_lo, q1_hi, q2_lo, q2_hi): pressure limits of :meth:`check_state`
        and, per joint, an open interval of angles inside which neither the folding nor the
        piston check can fail. The valid set of one joint is an interval (c(theta) grows
        monotonically on (0, pi)); its ends follow from c^2 = a^2 + b^2 - 2ab cos theta, are
        moved ``margin`` rad inwards and then verified with the full check's own formulas
        (an interval whose ends pass contains only passing angles)."""
        box = list(self._pbad)
        for i in range(2):
            sa, ab, th0, sg, cm = self._mc[5 * i: 5 * i + 5]
            L = self._cyl[5 + 6 * i]
            th_lo, th_hi = 0.0, math.pi
            c_lo, c_hi = cm - 0.25 * L, cm + 1.25 * L
            if c_lo > 0.0:
                arg = (sa - c_lo * c_lo) / (2.0 * ab)
                th_lo = max(th_lo, math.acos(arg) if -1.0 <= arg <= 1.0 else
                            (math.pi if arg < -1.0 else 0.0))
            arg = (sa - c_hi * c_hi) / (2.0 * ab)
            th_hi = min(th_hi, math.acos(arg) if -1.0 <= arg <= 1.0 else
                        (0.0 if arg > 1.0 else math.pi))
            th_lo, th_hi = th_lo + margin, th_hi - margin
            q_a, q_b = sorted(((th_lo - th0) / sg, (th_hi - th0) / sg))
            q_a, q_b = q_a + margin, q_b - margin

            def ok(q):
                th = th0 + sg * q
                if not (0.0 < th < math.pi):
                    return False
                xp = _sqrt(sa - 2.0 * ab * _cos(th)) - cm
                return -0.25 * L <= xp <= 1.25 * L

            if not (q_a < q_b and ok(q_a) and ok(q_b)):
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
        sa1, ab1, th01, sg1, cm1, sa2, ab2, th02, sg2, cm2 = self._mc
        th = (th01 + sg1 * x[0], th02 + sg2 * x[1])
        for i in range(2):
            if not (0.0 < th[i] < math.pi):
                return i, (f"joint {self.state_labels[i]} = {x[i]:.4g} rad has folded its "
                           f"cylinder mount (opening angle {th[i]:.4g} rad outside (0, pi)); "
                           f"the leg left its workspace")
        xp = (_sqrt(sa1 - 2.0 * ab1 * _cos(th[0])) - cm1,
              _sqrt(sa2 - 2.0 * ab2 * _cos(th[1])) - cm2)
        for i in range(2):
            L = self._cyl[5 + 6 * i]
            if not (-0.25 * L <= xp[i] <= 1.25 * L):
                return i, (f"piston {i + 1} at x_p = {xp[i]:.4g} m is far beyond its end stops "
                           f"[0, {L:g}] m (joint {self.state_labels[i]} = {x[i]:.4g} rad)")
        return None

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
    def static_state(self, q, t: float = 0.0, P2=None) -> np.ndarray:
        """A state at rest at joint angles q [rad] whose hydraulic forces hold gravity and the
        foot load at time t (u = 0, no friction at rest): J_a x3 = G(q) - J^T F_ext(t).
        P2 [Pa] defaults to the mid pressure (P_s + P_r) / 2; P1 follows from x3."""
        q = as_vector("q", q, 2)
        act = self.actuators
        G = pin.computeGeneralizedGravity(self._model, self._data, q).copy()
        x0 = np.concatenate([q, np.zeros(2), np.zeros(4)])
        det: dict = {}
        self._deriv_floats_reference(t, x0.tolist(), (0.0, 0.0), det)
        _, J = self._leg_kinematics(self._leg, q[0], q[1])
        Fx = det["F_d"][0] + det["F_contact"][0]
        Fy = det["F_d"][1] + det["F_contact"][1]
        tau_ext = np.array([J[0][0] * Fx + J[1][0] * Fy, J[0][1] * Fx + J[1][1] * Fy])
        x3 = (G - tau_ext) / act.jacobian(q)
        P2v = (0.5 * (act.P_s + act.P_r) if P2 is None
               else np.broadcast_to(np.asarray(P2, dtype=float), (2,)))
        P1v = (x3 + act.A2 * P2v) / act.A1
        return np.concatenate([q, np.zeros(2), P1v, P2v])


__all__ = ["HydraulicLeg", "FootLoad", "MatchedDisturbance"]
