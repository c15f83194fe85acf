"""Discretization of the observers at the controller period, and the stability check.

Every observer of :mod:`hydrobs.estimation` is a continuous law (the thesis writes them as ODEs)
run by a sampled controller with period ``dt``. This module owns the one place where that choice
is made, so that it is explicit, named and tested:

``"euler"`` (default)
    explicit (forward) Euler, ``x_{k+1} = x_k + dt * f(x_k, y_k, a_k)``. This is what a controller
    running at 1 kHz does, and what the discrete sliding-mode and Levant-differentiator analyses
    assume. Allowed for every law.
``"rk4"``
    classical Runge-Kutta 4 over the period with the inputs held (zero-order hold): the measurement
    ``y_k`` and the known acceleration ``a_k`` are sampled at ``t_k`` and held over
    ``[t_k, t_k + dt)``. For the linear extended-state observers it equals the 4th-order Taylor
    polynomial of ``expm(A dt)``. Linear laws only (ESO, matched-disturbance observer).
``"zoh"``
    exact discretization of the linear observer ODE with the inputs held over the period,
    ``x_{k+1} = expm(A dt) x_k + (int_0^dt expm(A s) ds) (b a_k + l y_k)``: stable for every
    bandwidth. Linear laws only.

The laws themselves are written once, as jitable functions (:mod:`hydrobs._jit`) over one
channel's floats or over arrays: :func:`chain_observer_rates` (the continuous observer) and
:func:`chain_observer_update` (one period with the matrices of :func:`chain_matrices`); the
pure :func:`chain_observer_step` and the observers' classes call them with arrays, compiled
controller ticks with floats.

The known acceleration ``a_k`` (``f1 u + f2``, evaluated by the caller at the start of the period)
is held over the period for every method: the cores take it as a number, not as a function.

Stability: the discretized error dynamics of a linear(ized) observer are
``e_{k+1} = Phi e_k + (truncation and disturbance terms)`` with ``Phi`` the transition matrix of
the method (``I + dt A`` for Euler). :func:`check_stable_bandwidth` computes the spectral radius
of ``Phi`` and raises :class:`~hydrobs.errors.ParameterError` naming the largest stable bandwidth
for that period when it is >= 1. For the ESO, ``A`` has the triple eigenvalue ``-omega``, so with
Euler the condition is ``omega * dt < 2``; with RK4 ``omega * dt < 2.785``; ZOH is always stable.

Symbols
-------
============  ==========================================================
symbol        name in code
============  ==========================================================
omega         ``omega``, observer bandwidth [rad/s]
dt            ``dt``, controller (sample) period [s]
A             ``A``, continuous error-dynamics matrix of one channel
Phi           ``Phi``, transition matrix of one period
rho(Phi)      :func:`spectral_radius`
l_i           binomial gains ``C(r, i) omega^i`` (:func:`binomial_gains`)
============  ==========================================================
"""

from __future__ import annotations

from functools import lru_cache
from math import comb
from typing import Callable

import numpy as np
from scipy.linalg import expm

from .._jit import jitable
from .._validation import check_positive
from ..errors import ParameterError

#: discretization methods, in the order of the documentation
METHODS = ("euler", "rk4", "zoh")
#: methods allowed for the switching (sliding-mode) laws and Levant's differentiator
SWITCHING_METHODS = ("euler",)


def check_method(method: str, allowed: tuple[str, ...] = METHODS, law: str = "observer") -> str:
    """Validate a discretization name; raise :class:`ParameterError` listing the valid ones."""
    if method not in allowed:
        extra = ""
        if method in METHODS and allowed == SWITCHING_METHODS:
            extra = (f" ({law} switches discontinuously; Runge-Kutta stages and a matrix "
                     "exponential do not apply to it, so only explicit Euler is offered)")
        raise ParameterError(f"method = {method!r} is not valid for the {law}: choose one of "
                             f"{list(allowed)}{extra}")
    return method


def check_dt(dt) -> float:
    """The sample period must be a finite number > 0 [s]."""
    return check_positive("dt", dt, "s", "give the controller period in seconds, e.g. 1e-3")


def binomial_gains(r: int, omega: float) -> np.ndarray:
    """Gains ``l_i = C(r, i) omega^i`` (i = 1..r) that place all r observer poles at ``-omega``.

    r = 3 gives the ESO gains (3 omega, 3 omega^2, omega^3) of eq. 2.4 / 3.19 / 5.12;
    r = 2 gives (2 omega, omega^2) of eq. 3.22 / 4.11.
    """
    return np.array([comb(r, i) * omega ** i for i in range(1, r + 1)], dtype=float)


def chain_error_matrix(gains) -> np.ndarray:
    """Error-dynamics matrix ``A = A_0 - l c^T`` of a chain of r integrators observed through its
    first state with output-injection gains ``l`` (companion form).

    ``A_0`` is the shift matrix (x_i' = x_{i+1}), ``c = e_1``. Eigenvalues: the roots of
    ``s^r + l_1 s^{r-1} + ... + l_r``.
    """
    gains = np.asarray(gains, dtype=float)
    r = gains.shape[0]
    A = np.diag(np.ones(r - 1), 1)
    A[:, 0] -= gains
    return A


def transition_matrix(A: np.ndarray, dt: float, method: str) -> np.ndarray:
    """One-period transition matrix ``Phi`` of ``x' = A x`` for the given method."""
    n = A.shape[0]
    if method == "euler":
        return np.eye(n) + dt * A
    if method == "rk4":
        Ad = dt * A
        Phi = np.eye(n)
        term = np.eye(n)
        for k in range(1, 5):
            term = term @ Ad / k
            Phi = Phi + term
        return Phi
    if method == "zoh":
        return expm(dt * A)
    raise ParameterError(f"method = {method!r} is not valid: choose one of {list(METHODS)}")


def spectral_radius(Phi: np.ndarray) -> float:
    """Largest eigenvalue magnitude of ``Phi`` (< 1: the discrete dynamics are stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))


def largest_stable_bandwidth(build_A: Callable[[float], np.ndarray], dt: float, method: str,
                             omega_hi: float = 1e9) -> float:
    """Largest ``omega`` such that every bandwidth in ``(0, omega]`` gives ``rho(Phi) < 1``.

    ``build_A(omega)`` returns the continuous error-dynamics matrix. Scans a logarithmic grid
    upwards from a small bandwidth to the first unstable value, then bisects. Returns ``inf``
    when no unstable value is found below ``omega_hi`` (for example with ``"zoh"``), and ``0.0``
    when even the smallest bandwidth tried is unstable.
    """
    grid = np.geomspace(1e-3 / dt, omega_hi, 200)
    lo = 0.0
    hi = None
    for w in grid:
        if spectral_radius(transition_matrix(build_A(w), dt, method)) < 1.0:
            lo = w
        else:
            hi = w
            break
    if hi is None:
        return float("inf")
    if lo == 0.0:
        return 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if spectral_radius(transition_matrix(build_A(mid), dt, method)) < 1.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-10 * hi:
            break
    return float(lo)


def check_stable_bandwidth(omega: float, dt: float, method: str,
                           build_A: Callable[[float], np.ndarray], law: str,
                           detail: str = "") -> float:
    """Raise :class:`ParameterError` if the discretized error dynamics of ``law`` are unstable.

    Returns the spectral radius of the transition matrix at ``omega``.
    """
    rho = spectral_radius(transition_matrix(build_A(omega), dt, method))
    if not rho < 1.0:
        w_max = largest_stable_bandwidth(build_A, dt, method)
        if w_max > 0.0:
            fix = (f"the largest stable bandwidth for dt = {dt:g} s with {method!r} is "
                   f"omega = {w_max:.4g} rad/s: lower omega below it, shorten dt")
        else:
            fix = ("no bandwidth is stable with the other parameters as given: change them "
                   "or shorten dt")
        if method != "zoh":
            fix += " or choose method='zoh'" if law in ("ESO", "matched-disturbance observer") \
                else ""
        A = build_A(omega)
        if np.max(np.linalg.eigvals(A).real) >= 0.0:
            detail += "; the continuous-time error dynamics are unstable already"
        raise ParameterError(
            f"omega = {omega:g} rad/s is too high for the {law} at dt = {dt:g} s with "
            f"{method!r} discretization: the discrete error dynamics are unstable (spectral "
            f"radius {rho:.4g} >= 1){detail}; {fix}")
    return rho


@lru_cache(maxsize=256)
def _chain_matrices(r: int, omega: float, dt: float, method: str):
    """Discrete matrices (Phi, g_a, g_y) of the r-th order linear extended-state observer
    (all poles at -omega) with the known input entering state index r-2 and the measurement
    injected through the binomial gains; inputs held over the period."""
    gains = binomial_gains(r, omega)
    A = chain_error_matrix(gains)
    B = np.zeros((r, 2))
    B[r - 2, 0] = 1.0      # known acceleration / rate enters the derivative of state r-2
    B[:, 1] = gains        # measurement injection
    if method == "zoh":
        aug = np.zeros((r + 2, r + 2))
        aug[:r, :r] = A
        aug[:r, r:] = B
        E = expm(dt * aug)
        Phi, Gam = E[:r, :r], E[:r, r:]
    elif method == "euler":
        Phi, Gam = np.eye(r) + dt * A, dt * B
    elif method == "rk4":
        Ad = dt * A
        Phi = np.eye(r)
        S = np.eye(r)          # sum_{k=1..4} (dt A)^{k-1} / k!
        term = np.eye(r)
        for k in range(1, 5):
            term = term @ Ad / k      # (dt A)^k / k!
            Phi = Phi + term
            if k < 4:
                S = S + term / (k + 1)
        Gam = dt * S @ B
    else:  # pragma: no cover - callers validate first
        raise ParameterError(f"method = {method!r} is not valid: choose one of {list(METHODS)}")
    for m in (Phi, Gam):
        m.setflags(write=False)
    return Phi, np.ascontiguousarray(Gam[:, 0]), np.ascontiguousarray(Gam[:, 1])


@jitable
def chain_observer_rates(x, y, a_known, gains, out) -> None:
    """The continuous law of the r-th order linear extended-state observer, written into
    ``out[0..r-1]`` (``r = len(gains)``, ``gains[i] = C(r, i + 1) omega^(i + 1)``,
    ``e = y - x[0]``)::

        out[i]     = x[i+1] + gains[i] e                  (i < r - 2)
        out[r-2]   = a_known + x[r-1] + gains[r-2] e
        out[r-1]   = gains[r-1] e

    Entries are floats (a compiled kernel passes one channel) or arrays of one common shape."""
    r = len(gains)
    e = y - x[0]
    for i in range(r - 1):
        if i == r - 2:
            out[i] = a_known + x[i + 1] + gains[i] * e
        else:
            out[i] = x[i + 1] + gains[i] * e
    out[r - 1] = gains[r - 1] * e


@jitable
def chain_observer_update(x, y, a_known, Phi, g_a, g_y, out) -> None:
    """The discrete law: one period ``out = Phi x + g_a a_known + g_y y`` of the r-th order
    observer with the matrices of :func:`chain_matrices` (``out`` must not alias ``x``).
    Entries are floats (a compiled kernel passes one channel) or arrays of one common shape."""
    r = len(g_a)
    for i in range(r):
        acc = g_a[i] * a_known + g_y[i] * y
        for j in range(r):
            if Phi[i, j] != 0.0:
                acc = acc + Phi[i, j] * x[j]
        out[i] = acc


def chain_matrices(r: int, omega: float, dt: float, method: str = "euler"):
    """The discrete matrices ``(Phi, g_a, g_y)`` of :func:`chain_observer_update` for an r-th
    order observer (all poles at ``-omega``) at period ``dt`` with ``method`` (read-only arrays,
    cached)."""
    return _chain_matrices(int(r), float(omega), float(dt), method)


def chain_observer_step(states: tuple, y, a_known, omega: float, dt: float,
                        method: str = "euler") -> tuple:
    """One period of the r-th order linear extended-state observer (pure function).

    ``states = (xi_1, ..., xi_r)`` with xi_1 the estimate of the measured quantity and xi_r the
    extended (disturbance) state; continuous law (:func:`chain_observer_rates`), with
    e = y - xi_1 and l_i = C(r, i) omega^i::

        xi_i'     = xi_{i+1} + l_i e                 (i < r - 1)
        xi_{r-1}' = xi_r + a_known + l_{r-1} e
        xi_r'     = l_r e

    discretized with ``method`` (inputs held; :func:`chain_observer_update`). Arrays of any
    common shape; returns a new tuple.
    """
    r = len(states)
    Phi, g_a, g_y = _chain_matrices(r, float(omega), float(dt), method)
    out = [None] * r
    chain_observer_update(tuple(states), np.asarray(y, dtype=float),
                          np.asarray(a_known, dtype=float), Phi, g_a, g_y, out)
    return tuple(out)
