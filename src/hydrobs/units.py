"""Named unit constants: multiply a datasheet value by one to get SI, divide to leave SI.

Inside hydrobs every quantity is SI (m, kg, s, N, Pa, m^3/s, rad). Convert at the edge::

    P_s = 160 * BAR          # 1.6e7 Pa
    bore = 16 * MM           # 0.016 m
    error_deg = e / DEG
"""

from __future__ import annotations

import math

MM = 1e-3            #: millimetre [m]
CM = 1e-2            #: centimetre [m]
CM2 = 1e-4           #: square centimetre [m^2]
CM3 = 1e-6           #: cubic centimetre [m^3]
KG_MM2 = 1e-6        #: kg mm^2 [kg m^2]
BAR = 1e5            #: bar [Pa]
MPA = 1e6            #: megapascal [Pa]
GPA = 1e9            #: gigapascal [Pa]
LPM = 1e-3 / 60.0    #: litre per minute [m^3/s]
DEG = math.pi / 180  #: degree [rad]
KN = 1e3             #: kilonewton [N]

__all__ = ["MM", "CM", "CM2", "CM3", "KG_MM2", "BAR", "MPA", "GPA", "LPM", "DEG", "KN"]
