"""Torque-driven rigid manipulator with a lumped disturbance, the "true" system of chapter 2.

Dynamics (thesis eq. 2.1 and 2.2)::

    M(q) q_ddot + C(q, q_dot) q_dot + G(q) = u + tau_d(t, q, q_dot)          (2.1)
    x_1 = q, x_2 = q_dot, x_2_dot = M^-1 u - M^-1 (C x_2 + G) + d,
    d = M(q)^-1 tau_d                                                          (2.2)

solved by one Pinocchio ABA call per derivative (``q_ddot = aba(q, q_dot, u + tau_d)``, never a
matrix inverse). The lumped disturbance is a sum of terms, each a function of (t, q, q_dot):

=================== ====================================================================
term                torque [N m] (per joint unless said)
=================== ====================================================================
JointFriction       -(F_c tanh(q_dot / v_s) + b q_dot)   (smooth Coulomb + viscous)
TaskForce           J(q)^T F(t)  (force at the task point in task coordinates, see
                    :meth:`hydrobs.robot.Manipulator.task_jacobian`)
JointTorqueSignal   tau(t) (any time signal)
FunctionDisturbance f(t, q, q_dot), any callable
=================== ====================================================================

Symbols: q (joint angles, state ``q1..qn``), q_dot (``v1..vn``), u (input torque ``tau1..``),
tau_d (lumped disturbance torque), d (its acceleration form M^-1 tau_d), F_c (Coulomb level),
b (viscous coefficient), v_s (tanh velocity scale).

A force or torque signal is a constant, or a callable of t: a step, ramp or exponential onset
over ``[t_on, t_off)`` is an :class:`~hydrobs.timesignals.Onset` (``JointTorqueSignal(Onset((0,
3), t_on=1.5))``: 3 N m on joint 2 from 1.5 s), a sum of sines a
:class:`~hydrobs.timesignals.SumOfSines`.

A user-supplied function (a callable force or torque signal, a FunctionDisturbance) that
returns NaN/inf at a finite state stops the run with a
:class:`~hydrobs.errors.NonFiniteError` naming the function and the time (the simulator reports it
as a :class:`~hydrobs.errors.SimulationError` from ``plant.deriv``); :meth:`check_initial_state`
refuses start angles outside the robot's joint limits.

Measurements: ``{"q"}`` only (the thesis's setting: unmeasured velocities), optionally
``"v"``. Truth: ``tau_d`` and ``d`` (what the observers of chapter 2 estimate).
The plant keeps its own ``pinocchio.Data``, so a controller may share the same
:class:`~hydrobs.robot.Manipulator` as its nominal model without interference.
"""

from __future__ import annotations

import math
from typing import Callable, Mapping

import numpy as np
import pinocchio as pin

from .._validation import (as_vector, check_flag, check_positive,
                           numeric_array, one_or_each)
from ..errors import ModelError, NonFiniteError, ParameterError, ShapeError
from ..contracts import Plant, Signal


def check_joint_range(plant: str, labels, q, q_min, q_max, *, offset: int = 0) -> None:
    """Refuse start angles outside the robot's joint limits (shared by the plants'
    ``check_initial_state``): :class:`ParameterError` naming ``x0[offset + i]``, its label,
    the value and the range. Entries whose limits are not finite (or absent) are not
    checked."""
    if q_min is None or q_max is None:
        return
    for i, (v, lo, hi) in enumerate(zip(q, q_min, q_max)):
        lo, hi, v = float(lo), float(hi), float(v)
        if not (math.isfinite(lo) and math.isfinite(hi) and abs(lo) < 1e300 and abs(hi) < 1e300):
            continue
        if not (lo <= v <= hi):
            j = offset + i
            raise ParameterError(
                f"{plant} start state x0[{j}] ({labels[j]}) = {v:.6g} rad is outside the joint "
                f"limits [{lo:.6g}, {hi:.6g}] rad of the robot (URDF <limit>); start inside "
                "them (e.g. at the reference's initial posture)")


class DisturbanceTerm:
    """One additive part of tau_d: ``torque(t, q, v, robot) -> (nv,)`` [N m]."""

    def torque(self, t: float, q: np.ndarray, v: np.ndarray, robot) -> np.ndarray:
        raise NotImplementedError

    def params(self) -> dict:
        return {"type": type(self).__name__}


class JointFriction(DisturbanceTerm):
    """Smooth Coulomb plus viscous joint friction, -(F_c tanh(v / v_s) + b v); dissipative
    (v . tau <= 0 for every v).

    Parameters
    ----------
    coulomb : float or array (nv,)
        Coulomb level F_c [N m] (>= 0).
    viscous : float or array (nv,)
        Viscous coefficient b [N m s/rad] (>= 0).
    v_s : float
        Velocity scale of the tanh [rad/s] (> 0).
    """

    def __init__(self, coulomb=0.0, viscous=0.0, v_s: float = 0.01) -> None:
        self.coulomb = np.atleast_1d(numeric_array("JointFriction coulomb", coulomb, "N m"))
        self.viscous = np.atleast_1d(numeric_array("JointFriction viscous", viscous, "N m s/rad"))
        for nm, a in (("coulomb", self.coulomb), ("viscous", self.viscous)):
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ParameterError(f"JointFriction {nm} = {a.tolist()} must be finite and >= 0")
        self.v_s = check_positive("v_s", v_s, "rad/s")

    def torque(self, t, q, v, robot):
        return -(self.coulomb * np.tanh(v / self.v_s) + self.viscous * v)

    def params(self):
        return {"type": "JointFriction", "coulomb": self.coulomb, "viscous": self.viscous,
                "v_s": self.v_s}


def _nonfinite_signal(what: str, fn, t: float, value) -> NonFiniteError:
    return NonFiniteError(
        f"the user-supplied disturbance {what} = {np.asarray(value).tolist()} is not finite "
        f"(at t = {t:.6g} s); the plant's state is not the cause: fix {fn!r}")


def _describe(signal):
    """A JSON-able record of a signal: its to_dict(), a constant's list, else its repr."""
    if hasattr(signal, "to_dict"):
        return signal.to_dict()
    if callable(signal):
        return repr(signal)
    return np.asarray(signal, dtype=float).tolist()


def _signal(name: str, value) -> Callable[[float], np.ndarray]:
    if callable(value):
        def checked(t, _f=value):
            a = np.asarray(_f(t), dtype=float)
            if not np.all(np.isfinite(a)):
                raise _nonfinite_signal(f"{name}({t:.6g})", _f, t, a)
            return a
        return checked
    const = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(const)):
        raise ParameterError(f"{name} = {const.tolist()} must be finite")
    return lambda t: const


class TaskForce(DisturbanceTerm):
    """External force at the task point, mapped to joint torques by J(q)^T F.

    Parameters
    ----------
    force : array (task_dim,) or callable t -> (task_dim,)
        Force in task coordinates [N] (and [N m] for an orientation row); for a step, ramp or
        exponential onset an :class:`~hydrobs.timesignals.Onset`.
    """

    def __init__(self, force) -> None:
        self._force = _signal("force", force)
        self.force_repr = _describe(force)

    def force(self, t: float) -> np.ndarray:
        return np.asarray(self._force(t), dtype=float)

    def torque(self, t, q, v, robot):
        return robot.task_jacobian(q).T @ self.force(t)

    def params(self):
        return {"type": "TaskForce", "force": self.force_repr}


class JointTorqueSignal(DisturbanceTerm):
    """A joint-torque time signal tau(t) [N m]: a constant, or a callable of t (for a step,
    ramp or exponential onset an :class:`~hydrobs.timesignals.Onset`)."""

    def __init__(self, signal) -> None:
        self._signal = _signal("signal", signal)
        self.signal_repr = _describe(signal)

    def torque(self, t, q, v, robot):
        return np.asarray(self._signal(t), dtype=float)

    def params(self):
        return {"type": "JointTorqueSignal", "signal": self.signal_repr}


class FunctionDisturbance(DisturbanceTerm):
    """Any callable ``f(t, q, v) -> (nv,)`` [N m] as a term."""

    def __init__(self, f: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
                 label: str = "") -> None:
        if not callable(f):
            raise ParameterError(f"FunctionDisturbance needs a callable f(t, q, v), got {f!r}")
        self.f = f
        self.label = label or repr(f)

    def torque(self, t, q, v, robot):
        a = np.asarray(self.f(t, q, v), dtype=float)
        if not np.all(np.isfinite(a)) and np.all(np.isfinite(q)) and np.all(np.isfinite(v)):
            raise _nonfinite_signal(f"{self.label}(t, q, v)", self.f, t, a)
        return a

    def params(self):
        return {"type": "FunctionDisturbance", "label": self.label}


def _as_terms(disturbance) -> tuple[DisturbanceTerm, ...]:
    if disturbance is None:
        return ()
    if isinstance(disturbance, DisturbanceTerm):
        return (disturbance,)
    if callable(disturbance):
        return (FunctionDisturbance(disturbance),)
    terms = []
    for d in disturbance:
        if isinstance(d, DisturbanceTerm):
            terms.append(d)
        elif callable(d):
            terms.append(FunctionDisturbance(d))
        else:
            raise ParameterError(f"disturbance term {d!r} is neither a DisturbanceTerm nor a "
                                 "callable f(t, q, v)")
    return tuple(terms)


class TorqueDrivenArm(Plant):
    """Any :class:`~hydrobs.robot.Manipulator` driven by joint torques, with a lumped
    disturbance (module docstring).

    Parameters
    ----------
    robot : Manipulator
        The true rigid body (nq must equal nv: revolute/prismatic joints).
    disturbance : DisturbanceTerm, callable, or iterable of them
        Terms of tau_d, summed. None or () for none.
    tau_limit : None, "urdf" or array (nv,)
        Input saturation |u_i| <= tau_limit_i [N m]; "urdf" uses ``robot.tau_max``; None: none.
    measure_velocity : bool
        Also measure ``"v"`` (default False: the thesis's observers estimate velocities).
    """

    def __init__(self, robot, disturbance=None, *, tau_limit=None,
                 measure_velocity: bool = False) -> None:
        for attr in ("model", "nq", "nv", "name"):
            if not hasattr(robot, attr):
                raise ParameterError(f"robot must be a hydrobs Manipulator (load_robot(...)); "
                                     f"{robot!r} has no {attr!r}")
        if robot.nq != robot.nv:
            raise ModelError(f"TorqueDrivenArm needs nq == nv, but {robot.name!r} has nq = "
                             f"{robot.nq}, nv = {robot.nv} (continuous or free joints); lock or "
                             "replace those joints")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        n = self.n = int(robot.nv)
        self.state_labels = tuple(f"q{i + 1}" for i in range(n)) + tuple(
            f"v{i + 1}" for i in range(n))
        self.input_labels = tuple(f"tau{i + 1}" for i in range(n))
        self.terms = _as_terms(disturbance)
        self.measure_velocity = check_flag("measure_velocity", measure_velocity)
        if tau_limit is None:
            self.tau_limit = None
        else:
            lim = robot.tau_max if (isinstance(tau_limit, str) and tau_limit == "urdf") \
                else tau_limit
            lim = one_or_each("tau_limit", lim, n, "N m", "joint", also="or 'urdf'")
            if not np.all(np.isfinite(lim)) or np.any(lim <= 0):
                raise ParameterError(f"tau_limit = {lim.tolist()} N m: every entry must be finite "
                                     "and > 0 (or pass tau_limit=None for no saturation)")
            self.tau_limit = lim
        # check every term once, before any integration
        q0 = np.zeros(n)
        for term in self.terms:
            tau = np.asarray(term.torque(0.0, q0, q0, robot), dtype=float)
            if tau.shape != (n,):
                raise ShapeError(f"disturbance term {term.params()} returns shape {tau.shape}; "
                                 f"it must return ({n},) joint torques")
            if not np.all(np.isfinite(tau)):
                raise ParameterError(f"disturbance term {term.params()} is not finite at t = 0")

    # ------------------------------------------------------------------ the true system
    def tau_d(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Lumped disturbance torque tau_d(t, q, v) (n,) [N m]; :class:`NonFiniteError` naming
        the term and the time when a term returns NaN/inf (the user-supplied signal, not the
        state, is then the cause: checked where a user's function is called, see
        :func:`_nonfinite_signal`)."""
        tau = np.zeros(self.n)
        for term in self.terms:
            tau = tau + term.torque(t, q, v, self.robot)
        return tau

    def check_initial_state(self, x0: np.ndarray) -> None:
        """Start angles inside the robot's joint limits (:func:`check_joint_range`)."""
        check_joint_range("TorqueDrivenArm", self.state_labels, x0[:self.n],
                          getattr(self.robot, "q_min", None), getattr(self.robot, "q_max", None))

    def deriv(self, t, x, u):
        n = self.n
        q = x[:n]
        v = x[n:]
        if self.terms:
            tau = u + self.tau_d(t, q, v)
        else:
            tau = u
        return np.concatenate((v, pin.aba(self.model, self.data, q, v, tau)))

    # ------------------------------------------------------------------ declarations
    @property
    def input_signals(self) -> tuple[Signal, ...]:
        return (Signal("u", (self.n,), "N m", "\\tau", "joint torques", "control_input"),)

    @property
    def measurement_signals(self) -> tuple[Signal, ...]:
        q = Signal("q", (self.n,), "rad", "q", "joint angles", "joint_angle")
        if not self.measure_velocity:
            return (q,)
        return (q, Signal("v", (self.n,), "rad/s", "\\dot{q}", "joint velocities"))

    @property
    def truth_signals(self) -> tuple[Signal, ...]:
        n = self.n
        return (Signal("tau_d", (n,), "N m", "\\tau_d", "lumped disturbance torque",
                       "disturbance"),
                Signal("d", (n,), "rad/s^2", "d", "disturbance as an acceleration M^-1 tau_d"))

    def measure(self, t, x):
        n = self.n
        y = {"q": x[:n].copy()}
        if self.measure_velocity:
            y["v"] = x[n:].copy()
        return y

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (symmetric, CRBA with the lower triangle filled)."""
        M = pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.triu(M) + np.triu(M, 1).T

    def truth(self, t, x, u):
        n = self.n
        q, v = x[:n], x[n:]
        tau_d = self.tau_d(t, q, v)
        return {"tau_d": tau_d, "d": np.linalg.solve(self.mass_matrix(q), tau_d)}

    def saturate(self, u):
        u = np.asarray(u, dtype=float)
        if self.tau_limit is None:
            return u, 0
        us = np.clip(u, -self.tau_limit, self.tau_limit)
        return us, int(np.count_nonzero(us != u))

    def energy(self, x) -> float:
        """Mechanical energy 1/2 v^T M v + potential (gravity) [J]."""
        x = as_vector("x", x, 2 * self.n)
        q, v = x[:self.n], x[self.n:]
        kin = pin.computeKineticEnergy(self.model, self.data, q, v)
        pot = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kin + pot)

    def params(self) -> Mapping[str, object]:
        return {"robot": self.robot.name, "nv": self.n,
                "joint_names": list(getattr(self.robot, "joint_names", [])),
                "disturbance": [t.params() for t in self.terms],
                "tau_limit": None if self.tau_limit is None else self.tau_limit.tolist(),
                "measure_velocity": self.measure_velocity}


__all__ = ["TorqueDrivenArm", "check_joint_range", "DisturbanceTerm", "JointFriction", "TaskForce",
           "JointTorqueSignal", "FunctionDisturbance"]
