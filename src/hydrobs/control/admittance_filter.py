"""Outer admittance loop of chapter 4: the desired-admittance filter, thesis eqs. 4.13-4.14.

Law
---
The estimated contact force drives a mass-spring-damper in task space (eq. 4.13)::

    M_d e_d'' + C_d e_d' + K_d e_d = F_c_hat                 (4.13)
    p_c = p_d + e_d                                            (4.14)

(the thesis writes the damping as ``B_d`` in eq. 4.13 and ``C_d`` in section 4.4; they are the
same matrix). ``e_d`` is the commanded deflection from the reference ``p_d``; the inner loop
(:mod:`hydrobs.control.admittance`) makes the foot follow ``p_c``. The sign follows eq. 4.1:
``F_c`` is the force the environment applies to the end effector (it enters the dynamics as
``+J^T F_c``), so the commanded position yields in the direction of the force; in a steady
contact ``e_d = K_d^-1 F_c``.

As a first-order system in ``s = [e_d, e_d']`` (2n)::

    s' = A s + B F,   A = [[0, I], [-M_d^-1 K_d, -M_d^-1 C_d]],   B = [[0], [M_d^-1]]

Discretization (THESIS_NOTES: "integrate it at the controller rate")
--------------------------------------------------------------------
The estimate ``F_c_hat`` is available once per controller period and is held over it
(zero-order hold). Two named methods:

``"zoh"`` (default)
    exact discretization for the held input, ``s_{k+1} = Phi s_k + Gamma F_k`` with
    ``Phi = expm(A dt)``, ``Gamma = int_0^dt expm(A r) dr B`` (one matrix exponential of the
    augmented matrix at construction). The samples equal the continuous response to the
    staircase input exactly, so a held step gives the analytic step response at every sample.
``"euler"``
    explicit Euler ``s_{k+1} = s_k + dt (A s_k + B F_k)``: first-order accurate; stable when
    every eigenvalue ``lambda`` of ``A`` has ``|1 + lambda dt| < 1``.

With the thesis's gains M_d = diag(2, 2), C_d = diag(40, 40), K_d = diag(100, 100) each axis is
``s^2 + 20 s + 50`` (poles -2.93 and -17.07 rad/s, damping ratio 1.41, overdamped), so both
methods are stable at 1 kHz; "zoh" has no discretization error at all for the held input.

Laws (jitable, :mod:`hydrobs._jit`): :func:`admittance_accel_law` is eq. 4.13 solved for
``e_d''`` -- the one function behind :meth:`AdmittanceFilter.accel`, :func:`admittance_accel`
and the chapter-4 inner loop (:mod:`hydrobs.control.admittance`, also its compiled tick);
:func:`admittance_filter_update` is one period ``s_{k+1} = Phi s_k + Gamma F_k``, and
:func:`admittance_filter_run` the same period over a whole force sequence in one compiled call
(:meth:`AdmittanceFilter.run`).

Analytic step response (used by the tests): for one axis with mass m, damping c, stiffness k and
distinct real poles ``s_1, s_2`` of ``m s^2 + c s + k``, a force step F applied at t = 0 from rest::

    e(t) = F/k * (1 - (s_2 exp(s_1 t) - s_1 exp(s_2 t)) / (s_2 - s_1))

Symbols
-------
==========  =============  ==================================================
thesis      code           meaning [unit]
==========  =============  ==================================================
M_d         ``M_d``        desired (virtual) mass matrix [kg]
C_d, B_d    ``C_d``        desired damping matrix [N s/m]
K_d         ``K_d``        desired stiffness matrix [N/m]
e_d         ``e_d``        commanded deflection p_c - p_d [m]
e_d'        ``e_d_dot``    its rate [m/s]
F_c_hat     ``F_c_hat``    estimated contact force on the end effector [N]
p_d         ``p_d``        reference end-effector position [m]
p_c         ``p_c``        commanded end-effector position [m]
==========  =============  ==================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from .._jit import jitable, kernel
from .._validation import as_vector, check_positive
from ..errors import ParameterError, ShapeError
from ._kernels import solve_square_into

__all__ = ["AdmittanceParams", "AdmittanceState", "AdmittanceFilter", "admittance_accel",
           "admittance_accel_law", "admittance_filter_update", "admittance_filter_run",
           "admittance_system_matrices",
           "admittance_step_response", "ADMITTANCE_METHODS"]

#: discretization methods of the admittance filter
ADMITTANCE_METHODS = ("zoh", "euler")


def _as_spd_matrix(name: str, value, n: int | None, unit: str) -> np.ndarray:
    """Accept a matrix, a vector of diagonal entries or a scalar; return a symmetric positive
    definite (n, n) matrix."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        if n is None:
            raise ShapeError(f"{name} is a scalar; give a vector of diagonal entries or a matrix "
                             f"so the task dimension is known")
        a = np.eye(n) * float(a)
    elif a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        raise ShapeError(f"{name} must be a square ({n if n else 'n'}, "
                         f"{n if n else 'n'}) matrix or a vector of its diagonal, got shape "
                         f"{np.shape(value)}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} contains NaN or infinity; give finite values in {unit}")
    if not np.allclose(a, a.T, rtol=1e-12, atol=0.0):
        raise ParameterError(f"{name} must be symmetric, got {a.tolist()}")
    ev = np.linalg.eigvalsh(a)
    if ev.min() <= 0.0:
        raise ParameterError(f"{name} = {a.tolist()} {unit} is not positive definite (smallest "
                             f"eigenvalue {ev.min():g}); every desired mass, damping and "
                             f"stiffness must be > 0, e.g. {name} = diag(...) with positive "
                             f"entries")
    return a


@dataclass(frozen=True)
class AdmittanceParams:
    """Desired admittance of eq. 4.13.

    Attributes
    ----------
    M_d : array (n, n) or (n,)
        desired mass matrix [kg] (a vector gives its diagonal), symmetric positive definite.
    C_d : array (n, n) or (n,)
        desired damping matrix [N s/m] (the thesis's B_d / C_d), symmetric positive definite.
    K_d : array (n, n) or (n,)
        desired stiffness matrix [N/m], symmetric positive definite.
    """

    M_d: np.ndarray
    C_d: np.ndarray
    K_d: np.ndarray

    def __post_init__(self) -> None:
        M = _as_spd_matrix("M_d", self.M_d, None, "kg")
        n = M.shape[0]
        C = _as_spd_matrix("C_d", self.C_d, n, "N s/m")
        K = _as_spd_matrix("K_d", self.K_d, n, "N/m")
        for name, v in (("M_d", M), ("C_d", C), ("K_d", K)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    @property
    def n(self) -> int:
        """Task dimension."""
        return int(self.M_d.shape[0])

    @classmethod
    def thesis(cls) -> "AdmittanceParams":
        """Section 4.4: M_d = diag(2, 2) kg, C_d = diag(40, 40) N s/m, K_d = diag(100, 100) N/m."""
        return cls(M_d=np.diag([2.0, 2.0]), C_d=np.diag([40.0, 40.0]),
                   K_d=np.diag([100.0, 100.0]))

    def as_dict(self) -> dict:
        return {"M_d": self.M_d.tolist(), "C_d": self.C_d.tolist(), "K_d": self.K_d.tolist()}


class AdmittanceState(NamedTuple):
    """Explicit state of the filter: commanded deflection and its rate (each (n,))."""

    e_d: np.ndarray
    e_d_dot: np.ndarray


@jitable
def admittance_accel_law(M_d, C_d, K_d, F_c_hat, e_d, e_d_dot):
    """e_d'' = M_d^-1 (F_c_hat - C_d e_d' - K_d e_d), eq. 4.13 solved for the acceleration
    (float arrays: M_d, C_d, K_d (n, n); F_c_hat, e_d, e_d_dot (n,))."""
    n = F_c_hat.shape[0]
    rhs = np.empty(n)
    for i in range(n):
        ce = 0.0
        ke = 0.0
        for j in range(n):
            ce = ce + C_d[i, j] * e_d_dot[j]
            ke = ke + K_d[i, j] * e_d[j]
        rhs[i] = F_c_hat[i] - ce - ke
    solve_square_into(M_d, rhs, rhs)
    return rhs


@jitable
def admittance_filter_update(Phi, Gamma, e_d, e_d_dot, F_c_hat):
    """One period of the discretized filter, s_{k+1} = Phi s_k + Gamma F_k with
    s = [e_d, e_d']: returns the rows (e_d, e_d') at k + 1 of one (2, n) array."""
    n = e_d.shape[0]
    out = np.empty((2, n))
    for i in range(2 * n):
        acc = 0.0
        for j in range(n):
            acc = acc + Phi[i, j] * e_d[j]
        for j in range(n):
            acc = acc + Phi[i, n + j] * e_d_dot[j]
        g = 0.0
        for j in range(n):
            g = g + Gamma[i, j] * F_c_hat[j]
        out[i // n, i % n] = acc + g
    return out


def admittance_filter_run(Phi, Gamma, e_d0, e_d_dot0, F, out):
    """The filter over a held-force sequence: ``out[k]`` (rows e_d, e_d') is the state at the
    start of period k, whose force is ``F[k]``; each period is
    :func:`admittance_filter_update` (float arrays: Phi (2n, 2n), Gamma (2n, n); the initial
    state e_d0, e_d_dot0 (n,); F (N, n); out (N, 2, n), written)."""
    e = e_d0
    ed = e_d_dot0
    for k in range(F.shape[0]):
        for i in range(e.shape[0]):
            out[k, 0, i] = e[i]
            out[k, 1, i] = ed[i]
        s = admittance_filter_update(Phi, Gamma, e, ed, F[k])
        e = s[0]
        ed = s[1]


_filter_run = kernel(admittance_filter_run)


def admittance_accel(state: AdmittanceState, F_c_hat, params: AdmittanceParams) -> np.ndarray:
    """e_d'' = M_d^-1 (F_c_hat - C_d e_d' - K_d e_d), eq. 4.13 solved for the acceleration
    (:func:`admittance_accel_law`)."""
    n = params.n
    return admittance_accel_law(params.M_d, params.C_d, params.K_d,
                                as_vector("F_c_hat", F_c_hat, n),
                                as_vector("e_d", state.e_d, n),
                                as_vector("e_d_dot", state.e_d_dot, n))


def admittance_system_matrices(params: AdmittanceParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of s' = A s + B F with s = [e_d, e_d'] (see module docstring)."""
    n = params.n
    Minv = np.linalg.inv(params.M_d)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ params.K_d
    A[n:, n:] = -Minv @ params.C_d
    B = np.zeros((2 * n, n))
    B[n:, :] = Minv
    return A, B


def admittance_step_response(t, F, m: float, c: float, k: float) -> np.ndarray:
    """Analytic response e(t) of ``m e'' + c e' + k e = F`` (F a step at t = 0, rest initial
    state), distinct real poles (overdamped) or a complex pair (underdamped)."""
    t = np.asarray(t, dtype=float)
    disc = c * c - 4.0 * m * k
    if disc > 0.0:
        s1 = (-c + np.sqrt(disc)) / (2.0 * m)
        s2 = (-c - np.sqrt(disc)) / (2.0 * m)
        return F / k * (1.0 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1))
    if disc < 0.0:
        sig = c / (2.0 * m)
        wd = np.sqrt(-disc) / (2.0 * m)
        return F / k * (1.0 - np.exp(-sig * t) * (np.cos(wd * t) + sig / wd * np.sin(wd * t)))
    s = -c / (2.0 * m)
    return F / k * (1.0 - np.exp(s * t) * (1.0 - s * t))


class AdmittanceFilter:
    """The admittance filter of eqs. 4.13-4.14 discretized at a fixed period.

    ``AdmittanceFilter(params, dt, method="zoh")``; the state is an :class:`AdmittanceState`
    kept by the caller (this object only holds the constant discrete matrices):

    * :meth:`initial_state` -> zeros;
    * :meth:`step` ``(state, F_c_hat) -> state`` one period with ``F_c_hat`` held;
    * :meth:`run` ``(F) -> (e_d, e_d_dot)`` the states over a whole force sequence;
    * :meth:`accel` ``(state, F_c_hat)`` -> e_d'' at the sample (eq. 4.13);
    * :meth:`commanded` ``(state, F_c_hat, p_d, p_d_dot, p_d_ddot)`` -> (p_c, p_c', p_c'').
    """

    def __init__(self, params: AdmittanceParams, dt: float, method: str = "zoh") -> None:
        if not isinstance(params, AdmittanceParams):
            raise ParameterError(f"params must be an AdmittanceParams, got "
                                 f"{type(params).__name__}")
        self.params = params
        self.dt = check_positive("dt", dt, "s", "give the controller period, e.g. 1e-3")
        if method not in ADMITTANCE_METHODS:
            raise ParameterError(f"method = {method!r} is not valid for the admittance filter: "
                                 f"choose one of {list(ADMITTANCE_METHODS)}")
        self.method = method
        n = params.n
        A, B = admittance_system_matrices(params)
        if method == "zoh":
            aug = np.zeros((3 * n, 3 * n))
            aug[:2 * n, :2 * n] = A
            aug[:2 * n, 2 * n:] = B
            E = expm(self.dt * aug)
            Phi, Gam = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
        else:
            Phi, Gam = np.eye(2 * n) + self.dt * A, self.dt * B
            rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
            if rho >= 1.0:
                raise ParameterError(f"the admittance filter with method='euler' is unstable at "
                                     f"dt = {self.dt:g} s (spectral radius {rho:.4g} >= 1); "
                                     f"use method='zoh' or a shorter dt")
        self.Phi = Phi
        self.Gamma = Gam
        self.Phi.setflags(write=False)
        self.Gamma.setflags(write=False)

    @property
    def n(self) -> int:
        return self.params.n

    def initial_state(self, e_d0=None, e_d_dot0=None) -> AdmittanceState:
        n = self.n
        e = np.zeros(n) if e_d0 is None else as_vector("e_d0", e_d0, n)
        ed = np.zeros(n) if e_d_dot0 is None else as_vector("e_d_dot0", e_d_dot0, n)
        return AdmittanceState(e.copy(), ed.copy())

    def accel(self, state: AdmittanceState, F_c_hat) -> np.ndarray:
        """e_d'' at the sample, eq. 4.13 (:func:`admittance_accel_law`)."""
        return admittance_accel(state, F_c_hat, self.params)

    def step(self, state: AdmittanceState, F_c_hat) -> AdmittanceState:
        """One period with the force held: s_{k+1} = Phi s_k + Gamma F_k
        (:func:`admittance_filter_update`)."""
        n = self.n
        e1, ed1 = admittance_filter_update(
            self.Phi, self.Gamma, np.asarray(state.e_d, dtype=float),
            np.asarray(state.e_d_dot, dtype=float), np.asarray(F_c_hat, dtype=float).reshape(n))
        return AdmittanceState(e1, ed1)

    def run(self, F, state: AdmittanceState | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The filter driven by the force sequence ``F`` (N, n) [N], one row per period, from
        ``state`` (default: rest): ``(e_d, e_d_dot)``, each (N, n) [m, m/s], row k the state
        at the start of period k (before ``F[k]`` acts). The same numbers as :meth:`step`
        applied N times, in one compiled call (:func:`admittance_filter_run`)."""
        n = self.n
        F = np.asarray(F, dtype=float)
        if F.ndim != 2 or F.shape[1] != n:
            raise ShapeError(f"F must be an (N, {n}) array of forces, one row per period, got "
                             f"shape {F.shape}")
        if not np.all(np.isfinite(F)):
            k = int(np.flatnonzero(~np.all(np.isfinite(F), axis=1))[0])
            raise ParameterError(f"F[{k}] = {F[k]} is not finite; the admittance filter needs "
                                 f"finite forces [N]")
        s = self.initial_state() if state is None else state
        out = np.empty((F.shape[0], 2, n))
        _filter_run(self.Phi, self.Gamma, as_vector("state.e_d", s.e_d, n),
                    as_vector("state.e_d_dot", s.e_d_dot, n), np.ascontiguousarray(F), out)
        return out[:, 0, :], out[:, 1, :]

    def commanded(self, state: AdmittanceState, F_c_hat, p_d, p_d_dot, p_d_ddot):
        """p_c = p_d + e_d (eq. 4.14) with its first two derivatives at the sample."""
        e_dd = self.accel(state, F_c_hat)
        return (np.asarray(p_d) + state.e_d, np.asarray(p_d_dot) + state.e_d_dot,
                np.asarray(p_d_ddot) + e_dd)
