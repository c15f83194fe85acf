"""hydrobs.estimation: state and disturbance observers (thesis chapter 2, 3.19, 3.22, 4.8-4.12).

Every law is a pure function over an explicit state (``*_step``) plus a class that binds it to a
model and validates its inputs. Discretization at the controller period is explicit, see
:mod:`hydrobs.estimation.discretization`.
"""

from .base import Estimate, JointObserver
from .discretization import (METHODS, largest_stable_bandwidth, spectral_radius,
                             transition_matrix)
from .eso import ESO, ESOParams, ESOState, eso_deriv, eso_max_stable_omega, eso_step
from .levant import (LEVANT_LAMBDAS, LevantDifferentiator, LevantParams, levant_deriv,
                     levant_step)

__all__ = ["Estimate", "JointObserver", "METHODS", "largest_stable_bandwidth", "spectral_radius",
           "transition_matrix", "ESO", "ESOParams", "ESOState", "eso_deriv",
           "eso_max_stable_omega", "eso_step", "LEVANT_LAMBDAS", "LevantDifferentiator",
           "LevantParams", "levant_deriv", "levant_step"]
