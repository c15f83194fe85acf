"""Parameter presets: the HyQ leg actuators (Tables 3-2, 4-2) and the excavator linkage and
force limits (Table 5-2, sec. 5.5). Each number is tagged [T] thesis, [S] public source or
[A] assumption (see MODEL_DATA.md sec. 1-2).

HyQ leg cylinder [T, Table 3-2]: bore 16 mm, rod 10 mm, stroke 80 mm, A_1 = 2.01 cm^2,
A_2 = 1.23 cm^2, V_01 = 9.65 cm^3, V_02 = 5.88 cm^3, C_0 = 1e-15 m^3/(s Pa); x_ref = 40 mm
(mid-stroke) [A, the only origin that keeps both volumes positive, see cylinder.py].
Valve [T, Table 3-2]: k_u = 3e-6 m/V, k_q = 4.65e-4, P_s = 160 bar, P_r = 3 bar, |u| <= 12 V.
Chapter 4 prints the valve coefficient as 1.395e-4; k_q k_u = 1.395e-9 is used [A], so the
chapter-3 and chapter-4 valves are the same valve.
Fluid [T]: beta_e = 1.25 GPa.
Mounting [S: HyQ robot code, MODEL_DATA.md]: HFE a = 0.3219 m, b = 0.045 m, eps11 = 0.1089 rad;
KFE a = 0.3218 m, b = 0.045 m, eps21 + eps22 = 0.1403 + 0.1047 rad; c_min = 0.281 m.
Friction: chapter 3 cylinders d_c = 5 N, d_v = 50 N s/m [T], joints b_c = 1 N m,
b_v = 10 N m s/rad [T, Table 3-1], tanh scale 1 (m/s, rad/s) [T literal, eqs. 3.2-3.3];
chapter 4 Simscape law F_C = 5 N, F_brk = 10 N, f_v = 50 N s/m, v_brk = 0.01 m/s [A];
rough HyL variant F_C = F_brk = 100 N, f_v = 700 N s/m, v_brk = 0.014 m/s [S: public HyL
Simscape replica; F_brk = F_C because the cited fit gives only a +-100 N static level].
Excavator [T, Table 5-2]: a1 = 220, a2 = 840, a3 = 681, b1 = 825, b2 = 240, b3 = 185, d3 = 141,
e3 = 128, f3 = 200 mm; alpha = 1.05, 0.27, 0.6, 2.67, 1.66, 2.86 rad; force limits +-50 kN
(boom, arm), +-40 kN (bucket) [T, sec. 5.5].
"""

from __future__ import annotations

import math

from ..errors import ParameterError
from ..units import BAR, CM2, CM3, GPA, KN, MM
from .cylinder import Cylinder
from .friction import SimscapeFriction, TanhViscousFriction
from .hydraulics import Fluid, HydraulicActuators
from .excavator_laws import ExcavatorLinkage
from .mounting import HyQLegMounting, TriangleMount
from .valve import ServoValve

#: Nominal laminar leakage coefficient C_0 [m^3/(s Pa)] (Table 3-2).
HYQ_C0 = 1e-15

#: Excavator cylinder force limits [N]: boom, arm, bucket (sec. 5.5, Remark 4).
EXCAVATOR_FORCE_LIMITS = (50 * KN, 50 * KN, 40 * KN)


def hyq_cylinder() -> Cylinder:
    """HyQ leg cylinder (Table 3-2), identical for HFE and KFE."""
    return Cylinder(A1=2.01 * CM2, A2=1.23 * CM2, V01=9.65 * CM3, V02=5.88 * CM3,
                    stroke=80 * MM, x_ref=40 * MM)


def _check_chapter(chapter) -> int:
    if chapter not in (3, 4):
        raise ParameterError(f"chapter = {chapter!r}: the HyQ leg presets exist for chapter 3 "
                             f"or 4")
    return chapter


def hyq_valve(chapter: int = 3) -> ServoValve:
    """HyQ servo valve (Table 3-2; Table 4-2 with the corrected k = k_q k_u = 1.395e-9)."""
    _check_chapter(chapter)
    return ServoValve(k_q=4.65e-4, k_u=3e-6, P_s=160 * BAR, P_r=3 * BAR, u_max=12.0)


def hyq_fluid() -> Fluid:
    """Hydraulic oil, beta_e = 1.25 GPa (Table 3-2)."""
    return Fluid(beta_e=1.25 * GPA)


def hyq_mounting() -> HyQLegMounting:
    """HyQ hind-leg triangle mounts (MODEL_DATA.md sec. 1)."""
    return HyQLegMounting(
        hfe=TriangleMount(a=0.3219, b=0.045, theta0=math.pi / 2 + 0.1089, sign=1, c_min=0.281),
        kfe=TriangleMount(a=0.3218, b=0.045, theta0=math.pi - 0.1403 - 0.1047, sign=-1,
                          c_min=0.281))


def hyq_actuators(chapter: int = 3) -> HydraulicActuators:
    """The two HyQ leg actuators (cylinders, valves, fluid, mounting, C_0) as one model."""
    return HydraulicActuators(cylinders=hyq_cylinder(), valves=hyq_valve(chapter),
                              fluid=hyq_fluid(), mounting=hyq_mounting(), C0=HYQ_C0, n=2)


def hyq_cylinder_friction(chapter: int = 3):
    """Cylinder friction: chapter 3 tanh + viscous (Table 3-2), chapter 4 Simscape [A]."""
    if _check_chapter(chapter) == 3:
        return TanhViscousFriction(d_c=5.0, d_v=50.0, v_s=1.0)
    return SimscapeFriction(F_brk=10.0, F_c=5.0, f_v=50.0, v_brk=0.01)


def hyl_rough_friction() -> SimscapeFriction:
    """Stress variant: a measured HyL/HyQ cylinder, much rougher than the thesis case [S]."""
    return SimscapeFriction(F_brk=100.0, F_c=100.0, f_v=700.0, v_brk=0.014)


def hyq_joint_friction() -> TanhViscousFriction:
    """Joint friction of chapter 3 (Table 3-1): 1 N m Coulomb (tanh, 1 rad/s), 10 N m s/rad."""
    return TanhViscousFriction(d_c=1.0, d_v=10.0, v_s=1.0)


def excavator_linkage() -> ExcavatorLinkage:
    """Excavator cylinder linkage of eq. 5.7 with Table 5-2, in metres and radians."""
    return ExcavatorLinkage(a1=220 * MM, a2=840 * MM, a3=681 * MM, b1=825 * MM, b2=240 * MM,
                            b3=185 * MM, d3=141 * MM, e3=128 * MM, f3=200 * MM,
                            alpha=(1.05, 0.27, 0.6, 2.67, 1.66, 2.86))


__all__ = ["HYQ_C0", "EXCAVATOR_FORCE_LIMITS", "hyq_cylinder", "hyq_valve", "hyq_fluid",
           "hyq_mounting", "hyq_actuators", "hyq_cylinder_friction", "hyl_rough_friction",
           "hyq_joint_friction", "excavator_linkage"]
