"""hydrobs.estimation: state and disturbance observers (thesis chapter 2, 3.19, 3.22, 4.8-4.12).

Every law is a pure function over an explicit state, ``*_step(state, y, u, params)`` (``y`` the
measurement, ``u`` the known term held over the period, ``params`` the law's frozen parameter
record), plus a class of the one observer contract (:class:`hydrobs.contracts.Observer`:
``init`` / ``step`` / ``estimate``, and ``reset`` / ``update`` / ``current``) that binds it to a
model and validates its inputs; a test shows both give identical numbers. The pure steps read
only the fields of ``params`` (any record with them will do: a test drives a law past its stable
bandwidth that way); the Params classes are where the checks live. Discretization at the
controller period is explicit, see :mod:`hydrobs.estimation.discretization`.

============================  =========================================  ================
law                           class / pure core                          thesis
============================  =========================================  ================
extended state observer       :class:`ESO` / :func:`eso_step`            2.4, 3.19, 5.11
extended sliding mode obs.    :class:`ESMO` / :func:`esmo_step`          2.12-2.13, 4.8-4.9
sliding mode observer         :class:`SMO` / :func:`smo_step`            2.24-2.25
matched disturbance observer  :class:`MatchedDisturbanceObserver` /      3.22, 4.11
                              :func:`matched_disturbance_step`
Levant differentiator         :class:`LevantDifferentiator` /            ch. 3 Remark 1
                              :func:`levant_step`
generalized momentum obs.     :class:`MomentumObserver` /                baseline
                              :func:`momentum_observer_step`
contact force                 :func:`contact_force`                      4.12
============================  =========================================  ================
"""

from .base import Estimate, JointMeasurement, JointObserver, JointObserverState
from .contact_force import contact_force, contact_force_from_torque, estimate_contact_force
from .discretization import (METHODS, chain_observer_step, largest_stable_bandwidth,
                             spectral_radius, transition_matrix)
from .esmo import ESMO, ESMOParams, ESMOState, esmo_deriv, esmo_step, switching_term
from .eso import ESO, ESOParams, ESOState, eso_deriv, eso_max_stable_omega, eso_step
from .high_gain import (HighGainObserver, HighGainParams, HighGainState, high_gain_error_matrix,
                        high_gain_step)
from .kalman import (ExtendedKalmanObserver, KalmanObserver, KalmanParams, KalmanState,
                     kalman_step, random_walk_covariance, steady_state_gain, triple_integrator)
from .levant import (LEVANT_LAMBDAS, LevantDifferentiator, LevantEstimate, LevantParams,
                     levant_deriv, levant_step)
from .matched_disturbance import (MatchedDisturbanceObserver, MatchedDisturbanceParams,
                                  MatchedState, matched_disturbance_step)
from .momentum_observer import (MomentumObserver, MomentumObserverParams,
                                MomentumObserverState, MomentumState, momentum_observer_step)
from .smo import SMO, SMOParams, SMOState, smo_step

__all__ = ["Estimate", "JointObserver", "JointObserverState", "JointMeasurement", "contact_force",
           "contact_force_from_torque", "estimate_contact_force", "METHODS", "chain_observer_step",
           "largest_stable_bandwidth", "spectral_radius", "transition_matrix", "ESMO",
           "ESMOParams", "ESMOState", "esmo_deriv", "esmo_step", "switching_term", "ESO",
           "ESOParams", "ESOState", "eso_deriv", "eso_max_stable_omega", "eso_step",
           "LEVANT_LAMBDAS", "LevantDifferentiator", "LevantEstimate", "LevantParams",
           "levant_deriv", "levant_step", "MatchedDisturbanceObserver", "MatchedDisturbanceParams",
           "MatchedState", "matched_disturbance_step", "MomentumObserver",
           "MomentumObserverParams", "MomentumObserverState", "MomentumState",
           "momentum_observer_step", "SMO", "SMOParams", "SMOState", "smo_step",
           "HighGainObserver", "HighGainParams", "HighGainState", "high_gain_error_matrix",
           "high_gain_step", "KalmanObserver", "ExtendedKalmanObserver", "KalmanParams",
           "KalmanState", "kalman_step", "random_walk_covariance", "steady_state_gain",
           "triple_integrator"]
