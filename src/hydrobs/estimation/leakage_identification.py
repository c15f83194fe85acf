"""Online identification of the internal-leakage fault coefficients (thesis eqs. 3.23-3.25).

The load-force channel of the hydraulic manipulator (third line of eq. 3.10) is

    z     = f_1(x_1) u - f_2(x_1, x_2) - f_3(x_1) C_t + f                      (3.23)
    z_hat = f_1(x_1) u - f_2(x_1, x2_bar) - f_3(x_1) C_t_hat                   (3.24)
    d/dt C_t_hat = -Gamma f_3^T (z - z_hat)                                    (3.25)

with ``z = x3_bar`` the load-force derivative from a Levant differentiator (Remark 1). Because
``f_3`` is diagonal, the law decouples per actuator: ``dC_hat_i/dt = -Gamma_i f_3i (z_i - z_hat_i)``.
Substituting (3.23)-(3.24) gives the error dynamics (3.27)
``dC_tilde/dt = -Gamma f_3^2 C_tilde - Gamma f_3 (f_2_tilde - f)``: a first-order filter of time
constant ``1 / (Gamma f_3^2)`` towards ``C_t`` (``f_3^2`` is about 1e28 (N/s)^2 / (m^3/(s sqrt(Pa)))^2
on the HyQ leg, so ``Gamma = 1e-28`` gives about 1 s).

Sign check (it decides convergence): with ``z - z_hat = -f_3 C_tilde + f``,
``dC_hat/dt = Gamma f_3^2 C_tilde - Gamma f_3 f``, which drives ``C_hat`` towards ``C_t``.

Symbols
-------
=============  ==================  ==============================================================
thesis         code                meaning [unit]
=============  ==================  ==============================================================
C_t            ``C_t``             true leakage fault coefficient of eq. 3.7 [m^3/(s sqrt(Pa))]
hat C_t        ``C_hat``           identified coefficient, one per actuator [m^3/(s sqrt(Pa))]
Gamma          ``Gamma``           adaptation gain (diagonal) [(m^3/(s sqrt(Pa)))^2 / (N^2/s)]
f_1 u          ``f_1_u``           valve term of eq. 3.11 times the input [N/s]
f_2            ``f_2``             motion and nominal-leakage term of eq. 3.11 [N/s]
f_3            ``f_3``             leakage regressor of eq. 3.11 [N/s per m^3/(s sqrt(Pa))]
z = x3_bar     ``z``               differentiated load force A_1 P_1 - A_2 P_2 [N/s]
hat z          ``z_hat``           prediction (3.24) [N/s]
=============  ==================  ==============================================================

Discretization: explicit Euler at the controller period ``dt`` (documented choice; the thesis
runs it in continuous time inside Simulink). The identification is active only where the
switching term ``s_i`` of eq. 3.33 is 1 (Remark 3); elsewhere ``C_hat_i`` is held.

The laws are :func:`load_force_rate_prediction` and :func:`identification_rate`, jitable
(:mod:`hydrobs._jit`): the compiled chapter-3 tick calls them with floats, the functions below
with arrays.
"""

from __future__ import annotations

import numpy as np

from .._jit import jitable
from .._validation import as_vector, check_positive
from ..errors import ParameterError

__all__ = ["leakage_prediction", "leakage_identification_rate", "leakage_identification_step",
           "load_force_rate_prediction", "identification_rate"]


@jitable
def load_force_rate_prediction(f_1_u, f_2, f_3, C_hat):
    """The law (3.24): ``z_hat = f_1 u - f_2 - f_3 C_hat`` [N/s] (floats, or arrays elementwise)."""
    return f_1_u - f_2 - f_3 * C_hat


@jitable
def identification_rate(C_hat, z, f_1_u, f_2, f_3, Gamma):
    """The law (3.25): ``dC_hat/dt = -Gamma f_3 (z - z_hat)`` [m^3/(s sqrt(Pa)) per s]
    (floats, or arrays elementwise)."""
    return -Gamma * f_3 * (z - load_force_rate_prediction(f_1_u, f_2, f_3, C_hat))


def leakage_prediction(f_1_u, f_2, f_3, C_hat) -> np.ndarray:
    """Prediction model (3.24): ``z_hat = f_1 u - f_2 - f_3 C_hat`` [N/s] (elementwise, f_3
    diagonal)."""
    return load_force_rate_prediction(np.asarray(f_1_u, float), np.asarray(f_2, float),
                                      np.asarray(f_3, float), np.asarray(C_hat, float))


def leakage_identification_rate(C_hat, z, f_1_u, f_2, f_3, Gamma) -> np.ndarray:
    """Adaptation law (3.25): ``dC_hat/dt = -Gamma f_3 (z - z_hat)`` per actuator
    [m^3/(s sqrt(Pa)) per s]. ``Gamma`` is a scalar or one value per actuator."""
    return identification_rate(np.asarray(C_hat, float), np.asarray(z, float),
                               np.asarray(f_1_u, float), np.asarray(f_2, float),
                               np.asarray(f_3, float), np.asarray(Gamma, float))


def leakage_identification_step(C_hat, z, f_1_u, f_2, f_3, Gamma, dt, active=None) -> np.ndarray:
    """One explicit-Euler step of (3.25) of length ``dt`` [s]; entries with ``active[i]`` False
    (switching term ``s_i = 0``) are held. Returns the new ``C_hat``."""
    C_hat = np.asarray(C_hat, float)
    n = C_hat.shape[0]
    check_positive("dt", dt, "s")
    g = np.broadcast_to(np.asarray(Gamma, float), (n,))
    if np.any(g <= 0) or not np.all(np.isfinite(g)):
        raise ParameterError(f"Gamma = {g.tolist()} must be finite and > 0 (thesis: 1e-28)")
    rate = leakage_identification_rate(C_hat, as_vector("z", z, n), f_1_u, f_2, f_3, g)
    if active is not None:
        rate = np.where(np.asarray(active, bool), rate, 0.0)
    return C_hat + dt * rate
