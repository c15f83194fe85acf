"""Chapter 5: contouring control of the mini excavator during surface flattening [T 5.5].

Cases [T 5.5.3] (5 s, plant RK4 1e-4 s, controllers and ESO 1e-3 s):

* ``case1`` horizontal surface y = -0.6 m (theta = 0), bucket orientation phi = 60 deg,
  F_d = [-300 N, -100 N, -300 N m] at the bucket tip from 2.5 s;
* ``case2`` 45 deg slope through (2, 0.5) m, F_d = [-150 N, -100 N, -300 N m] from 2.5 s.

Controllers (Table 5-3 gains): the proposed ESO + BLF contouring controller (5.19, 5.33),
PD-CCC (5.40), DCC and ESO-DCC (5.41); prescribed bound k_n(t) = 0.195 e^{-5t} + 0.005 m.

Choices where the thesis is silent [A] (reported in ``meta`` and the tables):

* arm-speed joystick signal (Fig. 5-7 missing): qdot_2 = 0 for t < 1 s, then +0.2 rad/s
  (11.5 deg/s) from q2(0) = -110 deg to q2(5 s) = -64.2 deg. That keeps the bucket linkage
  workable: J_a3 = dc3/dq3 stays above 0.08 m (case 1) / 0.10 m (case 2); opening the arm
  further toward q2 = -30 deg drives J_a3 to 0 (the four-bar's singular pose, where (5.15)'s
  J_a^-T blows up). Workable arm range used: q2 in [-110, -64] deg.
* case-2 bucket orientation ("calculated to make the bottom tangential to the targeted
  surface"): phi = 60 deg + theta = 105 deg, i.e. the bucket keeps the attitude it has relative
  to the surface in case 1.
* start: at rest with the bucket tip 20 mm above the target line (eps_n(0) = -0.02 m, 10 % of
  k_n(0)), on the reference's tangential position and orientation.
* cylinder damping D = 1000 N s/m per cylinder (plant only; unknown to the controllers).
* F_d enters (5.4) as a load on the left side: the environment pushes on the tip with -F_d.
* DCC velocities: first-order filtered backward difference, 500 rad/s.
* PD-CCC: joint-torque PD mapped to cylinder forces through J_a^-T, eps_q = J^-1 T^-1
  [eps_n, 0, 0] (see :mod:`hydrobs.control.pd_ccc`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError

DEG = math.pi / 180.0

#: Arm-speed joystick signal [A]: step time [s], speed [rad/s], initial arm angle [rad].
ARM_T_START = 1.0
ARM_SPEED = 0.2
ARM_Q2_START = -110.0 * DEG
#: Initial normal offset of the tip [m] (negative: above the line) [A].
EPS_N0 = -0.02
#: Plant damping [N s/m] [A].
DAMPING = (1000.0, 1000.0, 1000.0)


@dataclass(frozen=True)
class Ch5Case:
    """One surface-flattening scenario [T 5.5.3]."""

    name: str
    title: str
    theta: float          # surface slope [rad]
    x0: float             # a point of the surface [m]
    y0: float
    phi: float            # bucket orientation [rad]
    F_d: tuple            # tip load of (5.4) [N, N, N m]
    onset: float = 2.5    # [s]
    t_end: float = 5.0    # [s]


CASES = {
    "case1": Ch5Case("case1", "Case 1: horizontal motion (slope 0 deg, y = -0.6 m, phi = 60 deg)",
                     0.0, 0.0, -0.6, 60.0 * DEG, (-300.0, -100.0, -300.0)),
    "case2": Ch5Case("case2", "Case 2: slope motion (45 deg through (2, 0.5) m, phi = 105 deg)",
                     45.0 * DEG, 2.0, 0.5, 105.0 * DEG, (-150.0, -100.0, -300.0)),
}

CONTROLLERS = ("Proposed controller", "PD-CCC", "DCC", "ESO-DCC")


@dataclass
class Ch5Setup:
    """Everything one case needs: robot, linkage, reference, plant, start state."""

    case: Ch5Case
    robot: object
    linkage: object
    reference: object
    plant: object
    x0: np.ndarray
    bound: object
    meta: dict = field(default_factory=dict)


def _initial_state(reference, robot, theta: float, eps_n0: float) -> np.ndarray:
    """Joint angles putting the tip at r_d(0) - eps_n0 n (same tangential position and
    orientation), by Newton iterations on eq. 5.1; zero velocity."""
    from ..control.task_frame import TaskFrame
    ref = reference(0.0)
    frame = TaskFrame(theta)
    r_target = ref.r - frame.to_cartesian(np.array([eps_n0, 0.0, 0.0]))
    q = ref.q.copy()
    for _ in range(50):
        dr = r_target - robot.task_pose(q)
        if np.max(np.abs(dr)) < 1e-13:
            break
        q = q + np.linalg.solve(robot.task_jacobian(q), dr)
    return np.concatenate((q, np.zeros(3)))


def build_case(name: str, *, eps_n0: float = EPS_N0, arm_speed: float = ARM_SPEED,
               t_end: float | None = None, load: bool = True) -> Ch5Setup:
    """Build robot, linkage, reference generator, plant and start state of a case."""
    import hydrobs
    from ..actuators import presets
    from ..control.contouring_blf import PrescribedBound
    from ..control.surface_flattening import (ArmSpeedProfile, ExcavatorKinematics,
                                              SurfaceFlatteningReference, TargetSurface)
    from ..plants.excavator import ForceDrivenExcavator, TipLoad
    if name not in CASES:
        raise ParameterError(f"unknown chapter-5 case {name!r}; choose one of {sorted(CASES)}")
    case = CASES[name]
    t_end = case.t_end if t_end is None else float(t_end)
    robot = hydrobs.load_robot("mini_excavator")
    linkage = presets.excavator_linkage()
    surface = TargetSurface(case.theta, case.x0, case.y0)
    arm = ArmSpeedProfile(ARM_Q2_START, arm_speed, ARM_T_START)
    reference = SurfaceFlatteningReference(surface, case.phi, arm, ExcavatorKinematics())
    reference.check_range(t_end, robot.q_min, robot.q_max)
    plant = ForceDrivenExcavator(robot, linkage, damping=DAMPING,
                                 force_limits=presets.EXCAVATOR_FORCE_LIMITS,
                                 load=TipLoad(case.F_d, case.onset) if load else None)
    x0 = _initial_state(reference, robot, case.theta, eps_n0)
    bound = PrescribedBound()
    q2_lo, q2_hi = arm.q2_range(t_end)
    meta = {"chapter": "ch5", "case": name, "title": case.title,
            "target_surface": {"theta": case.theta, "x0": case.x0, "y0": case.y0,
                               "points": surface.points([-2.0, 2.0]).tolist()},
            "k_n": {"k_0": bound.k_0, "k_inf": bound.k_inf, "rate": bound.rate,
                    "formula": "k_n(t) = (k_0 - k_inf) exp(-rate t) + k_inf [m]"},
            "phi": case.phi, "F_d": list(case.F_d), "onset": case.onset,
            "arm_speed": {"t_start": arm.t_start, "speed": arm.speed, "q2_start": arm.q2_start,
                          "q2_range": [q2_lo, q2_hi]},
            "eps_n0": eps_n0, "damping": list(DAMPING)}
    return Ch5Setup(case, robot, linkage, reference, plant, x0, bound, meta)


def make_controller(setup: Ch5Setup, name: str, *, dt: float = 1e-3, omega_e: float = 200.0,
                    barrier=None):
    """One of the four controllers of the comparison, with the Table 5-3 gains."""
    from ..control.contouring_blf import BLFContouringController
    from ..control.dcc import DCCController, ESODCCController
    from ..control.pd_ccc import PDCCCController
    args = (setup.robot.copy(), setup.linkage, setup.reference, setup.case.theta)
    if name == "Proposed controller":
        return BLFContouringController(*args, bound=setup.bound, dt=dt, omega_e=omega_e,
                                       barrier=barrier)
    if name == "ESO-DCC":
        return ESODCCController(*args, dt=dt, omega_e=omega_e, bound=setup.bound)
    if name == "DCC":
        return DCCController(*args, dt=dt, bound=setup.bound)
    if name == "PD-CCC":
        return PDCCCController(*args, dt=dt, bound=setup.bound)
    raise ParameterError(f"unknown controller {name!r}; choose one of {CONTROLLERS}")
