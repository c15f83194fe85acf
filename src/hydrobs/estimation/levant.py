"""Levant's robust exact differentiator of arbitrary order n (the differentiator the thesis uses
for x2_bar and x3_bar, Remark 1 of chapter 3, eq. 3.19 / 3.22 inputs).

Reference: A. Levant, "Higher-order sliding modes, differentiation and output-feedback control",
Int. J. Control 76(9/10), 924-941, 2003 (recursive form, eq. 6 there); first order: A. Levant,
"Robust exact differentiation via sliding mode technique", Automatica 34(3), 379-384, 1998.

Given samples of f(t) with ``|f^(n+1)(t)| <= L`` (the Lipschitz constant of f^(n)), the states
z_i estimate f^(i), i = 0..n::

    z_0' = v_0,  v_0 = -lambda_n L^(1/(n+1)) |z_0 - f|^(n/(n+1)) sign(z_0 - f) + z_1
    z_i' = v_i,  v_i = -lambda_{n-i} L^(1/(n-i+1)) |z_i - v_{i-1}|^((n-i)/(n-i+1))
                        sign(z_i - v_{i-1}) + z_{i+1}                    (1 <= i <= n-1)
    z_n' = -lambda_0 L sign(z_n - v_{n-1})

First order (n = 1): ``z_0' = -1.5 sqrt(L) |z_0 - f|^(1/2) sign(z_0 - f) + z_1``,
``z_1' = -1.1 L sign(z_0 - f)``.

Standard gains (Levant 2003, sufficient for n <= 5; the recursion makes them independent of n):
``lambda_0 = 1.1, lambda_1 = 1.5, lambda_2 = 2, lambda_3 = 3, lambda_4 = 5, lambda_5 = 8``
(:data:`LEVANT_LAMBDAS`). For n > 5 pass your own ``lambdas``.

Discretization at the sample period tau = dt, f sampled (``method``):

``"taylor"`` (default)
    the "proper" discretization of M. Livne and A. Levant, "Proper discretization of homogeneous
    differentiators", Automatica 50(8), 2007-2014, 2014: explicit Euler plus the Taylor terms of
    the higher states, ``z_i+ = z_i + tau v_i + sum_{j=2}^{n-i} tau^j / j! z_{i+j}``. It keeps the
    accuracy asymptotics below. For n = 1 it is identical to Euler.
``"euler"``
    plain explicit Euler. For n >= 2 it loses one order: the measured first-derivative error of
    the second-order differentiator is O(L dt), not O(L dt^2) (tests/test_levant.py shows both).

The law is written once, in :func:`levant_rates` (the recursion) and :func:`levant_update`
(one period, in place); both are jitable (:mod:`hydrobs._jit`): a compiled kernel calls them
with one channel's states (floats), :func:`levant_deriv`, :func:`levant_step` and
:class:`LevantDifferentiator` with arrays (one channel per entry).

Accuracy after the finite-time transient (Levant 2003, Theorem 7 and its discrete-sampling
corollary; with ``"taylor"`` for n >= 2):

* no noise: ``|z_i - f^(i)| <= mu_i L tau^(n-i+1)``; for the first-order differentiator the
  derivative error is O(L dt) (halves with dt) and the value error O(L dt^2);
* noise bounded by eps: ``|z_i - f^(i)| <= mu_i L^(i/(n+1)) eps^((n-i+1)/(n+1))``; first order:
  derivative error O(sqrt(eps L)).

Symbols
-------
==========  ===============  ===============================================
symbol      code             meaning
==========  ===============  ===============================================
f           ``f``            sampled input signal (e.g. joint angle [rad])
z_i         ``z[i]``         estimate of the i-th derivative f^(i)
n           ``order``        differentiator order (number of derivatives)
L           ``L``            bound of |f^(n+1)| [unit of f / s^(n+1)]
lambda_i    ``lambdas[i]``   gains, :data:`LEVANT_LAMBDAS`
tau         ``dt``           sample period [s]
==========  ===============  ===============================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._jit import jitable
from .._validation import as_vector, check_positive, numeric_array
from ..contracts.observer import Observer
from ..contracts.signals import Signal
from ..errors import ObserverStateError, ParameterError, ShapeError
from .discretization import check_dt, check_method

__all__ = ["LEVANT_LAMBDAS", "LevantParams", "LevantEstimate", "LevantDifferentiator",
           "levant_deriv", "levant_step", "levant_rates", "levant_update"]

#: Levant (2003) gains lambda_0..lambda_5
LEVANT_LAMBDAS = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)
#: discretizations of the differentiator
LEVANT_METHODS = ("taylor", "euler")


@jitable
def levant_rates(z, f, L, lambdas, out) -> None:
    """The law: right-hand side (z_0', ..., z_n') of the recursive differentiator written into
    ``out[0..n]``; ``n = len(z) - 1``, ``lambdas[k]`` = lambda_k.

    Entries are floats (a compiled kernel passes one channel: ``z`` a 1-D array) or arrays of
    one common shape (the array API passes one channel per entry); ``f`` and ``L`` likewise.
    """
    n = len(z) - 1
    prev = f              # the signal the i-th stage differentiates: f, then v_0, v_1, ...
    for i in range(n):
        k = n - i         # lambda_k, L^(1/(k+1)), power k/(k+1)
        s = z[i] - prev
        v = -lambdas[k] * L ** (1.0 / (k + 1)) * abs(s) ** (k / (k + 1.0)) * np.sign(s) \
            + z[i + 1]
        out[i] = v
        prev = v
    out[n] = -lambdas[0] * L * np.sign(z[n] - prev)


@jitable
def levant_update(z, f, L, dt, lambdas, taylor, dz) -> None:
    """The law: one sample period of the differentiator, ``z`` updated in place; ``taylor``
    True for the Livne-Levant discretization, False for plain Euler; ``dz`` is scratch of
    ``len(z)`` entries (receives the rates). Entries as :func:`levant_rates`.

    Ascending order in place is exact: ``z_i+`` reads ``z_i`` and the higher ``z_(i+j)``, none
    of which has been written yet."""
    levant_rates(z, f, L, lambdas, dz)
    n = len(z) - 1
    for i in range(n + 1):
        zi = z[i] + dt * dz[i]
        if taylor:
            c = dt
            for j in range(2, n - i + 1):
                c = c * dt / j
                zi = zi + c * z[i + j]
        z[i] = zi


def levant_deriv(z: tuple, f, L, lambdas=LEVANT_LAMBDAS) -> tuple:
    """Right-hand side (z_0', ..., z_n') of the recursive differentiator; ``n = len(z) - 1``.

    ``z`` entries, ``f`` and ``L`` broadcast elementwise (one channel per entry).
    """
    out = [None] * len(z)
    levant_rates(tuple(z), np.asarray(f, dtype=float), _as_gain(L), lambdas, out)
    return tuple(out)


def levant_step(state: tuple, y, u, params: "LevantParams") -> tuple:
    """One sample period of the differentiator (pure function): ``state`` the tuple
    (z_0, ..., z_n), ``y`` the sample of f, ``u`` None (the differentiator has no known input;
    a value is ignored), ``params`` a :class:`LevantParams` (``L``, ``dt``, ``lambdas``,
    ``method``: "taylor", Livne and Levant 2014, or "euler")."""
    zl = list(state)
    levant_update(zl, np.asarray(y, dtype=float), _as_gain(params.L), params.dt,
                  params.lambdas, params.method == "taylor", [None] * len(zl))
    return tuple(zl)


def _as_gain(L) -> np.ndarray:
    # an array, also for a scalar L: L ** p is then numpy's power, as for the other entries
    return np.asarray(L, dtype=float)


@dataclass(frozen=True)
class LevantParams:
    """Parameters of Levant's differentiator.

    Attributes
    ----------
    L : float | tuple
        bound of |f^(n+1)| per channel [unit of f / s^(n+1)], > 0 (scalar: all channels).
    dt : float
        sample period [s], > 0.
    order : int
        number n of derivatives estimated, >= 1.
    lambdas : tuple
        gains lambda_0..lambda_n (default Levant 2003, :data:`LEVANT_LAMBDAS`), each > 0.
    method : str
        discretization: "taylor" (Livne and Levant 2014, default) or "euler".
    """

    L: object
    dt: float
    order: int = 1
    lambdas: tuple | None = None
    method: str = "taylor"

    def __post_init__(self) -> None:
        check_method(self.method, LEVANT_METHODS, "Levant differentiator")
        L = numeric_array("L", self.L, "unit of f / s^(n+1)")
        if L.ndim > 1 or not np.all(np.isfinite(L)) or np.any(L <= 0):
            raise ParameterError(f"L = {self.L!r} is not valid: it must be a number > 0 (or one "
                                 "per channel), the bound of |f^(n+1)| of the signal")
        object.__setattr__(self, "L", float(L) if L.ndim == 0 else tuple(L.tolist()))
        object.__setattr__(self, "dt", check_dt(self.dt))
        if not isinstance(self.order, (int, np.integer)) or isinstance(self.order, bool) \
                or self.order < 1:
            raise ParameterError(f"order = {self.order!r} is not valid: it must be an integer "
                                 ">= 1 (1 estimates the first derivative)")
        if self.lambdas is None:
            if self.order > len(LEVANT_LAMBDAS) - 1:
                raise ParameterError(
                    f"order = {self.order}: Levant's standard gains are tabulated for orders "
                    f"<= {len(LEVANT_LAMBDAS) - 1}; pass lambdas (order + 1 values) yourself")
            lam = LEVANT_LAMBDAS[: self.order + 1]
        else:
            lam = tuple(float(x) for x in self.lambdas)
            if len(lam) != self.order + 1:
                raise ParameterError(f"lambdas = {self.lambdas!r} has {len(lam)} values; "
                                     f"order = {self.order} "
                                     f"needs {self.order + 1} (lambda_0..lambda_n)")
            for i, x in enumerate(lam):
                check_positive(f"lambdas[{i}]", x)
        object.__setattr__(self, "lambdas", lam)


class LevantEstimate(NamedTuple):
    """The estimate of :class:`LevantDifferentiator`: ``z`` (order + 1, n), row i the estimate
    of f^(i) [unit of f / s^i]."""

    z: np.ndarray


class LevantDifferentiator(Observer):
    """Levant's arbitrary-order differentiator on a vector signal.

    ``LevantDifferentiator(*, L, dt, order=1, lambdas=None, n=None, method="taylor")``; the
    observer contract (:class:`hydrobs.contracts.Observer`) with ``y = f`` (n,) and no known
    input (``u = None``): ``init(f0, derivatives=None)``, ``step(state, f)``,
    ``estimate(state) -> LevantEstimate(z)`` with ``z`` (order + 1, n): row i estimates f^(i)
    at the next sample time (timing as the observers, see :mod:`hydrobs.estimation.base`);
    class form ``reset(f0)``, ``update(f)``, ``current``. The state is the tuple
    (z_0, ..., z_n) of :func:`levant_step`. ``n`` fixes the number of channels (otherwise
    ``f0`` does).
    """

    law = "Levant differentiator"
    estimates = (Signal("z", ("r", "n"), "f/s^i", "z_i",
                        "row i: estimate of the i-th derivative of f (unit of f per s^i)"),)

    def __init__(self, *, L, dt: float, order: int = 1, lambdas=None, n: int | None = None,
                 method: str = "taylor") -> None:
        self.params = LevantParams(L=L, dt=dt, order=order, lambdas=lambdas, method=method)
        self.method = self.params.method
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer))
                              or n < 1):
            raise ParameterError(f"n = {n!r} is not valid: the number of channels must be an "
                                 "integer >= 1 (or None: set by the first sample)")
        self.n = None if n is None else int(n)
        L_arr = np.asarray(self.params.L, dtype=float)
        if L_arr.ndim == 1:
            if n is not None and L_arr.shape[0] != n:
                raise ShapeError(f"L has {L_arr.shape[0]} entries but n = {n} channels; give "
                                 "one L per channel or a single L for all")
            self.n = L_arr.shape[0]
        self._L = L_arr
        self.dt = self.params.dt
        self.state = None

    @property
    def dims(self) -> dict[str, int]:
        """``{"r": order + 1, "n": channels}`` (n once known)."""
        n = self.n if self.n is not None else (
            None if self.state is None else len(self.state[0]))
        out = {"r": self.params.order + 1}
        if n is not None:
            out["n"] = int(n)
        return out

    def init(self, y0, *, derivatives=None) -> tuple:
        """z_0 = f0 (``y0``), z_i = derivatives[i-1] (default 0)."""
        f0 = as_vector("f0", y0, self.n).copy()
        n = f0.shape[0]
        z = [f0]
        order = self.params.order
        if derivatives is None:
            z += [np.zeros(n) for _ in range(order)]
        else:
            d = numeric_array("derivatives", derivatives)
            if d.shape != (order, n):
                raise ShapeError(f"derivatives must have shape ({order}, {n}), got {d.shape}; "
                                 "give one row per derivative order, one column per channel")
            z += [as_vector(f"derivatives[{i}]", d[i], n).copy() for i in range(order)]
        return tuple(z)

    def step(self, state: tuple, y, u=None) -> tuple:
        """One sample period with the sample ``y = f`` (``u`` must be None: no known input)."""
        self._check_z(state)
        if u is not None:
            raise ParameterError(f"{self.law}: the differentiator has no known input; call "
                                 "step(state, f) / update(f) without u")
        f = as_vector("f", y, len(state[0]))
        return levant_step(state, f, None, self.params)

    def estimate(self, state: tuple) -> LevantEstimate:
        """``LevantEstimate(z)``, z = the state as an array (order + 1, n)."""
        self._check_z(state)
        return LevantEstimate(np.array(state))

    def _check_z(self, state) -> None:
        """The state must be the tuple (z_0, ..., z_n) of arrays that :meth:`init` returns."""
        self._check_state(state, tuple)
        r = self.params.order + 1
        if len(state) != r or not all(isinstance(z, np.ndarray) for z in state):
            raise ObserverStateError(f"{self.law}: the state must be a tuple of {r} arrays "
                                     f"(z_0..z_{r - 1}); start with state = obs.init(f0)")

    def reset(self, y0, *, derivatives=None) -> LevantEstimate:
        """Start the class form at ``f0 = y0``; returns :attr:`current`."""
        return super().reset(y0, derivatives=derivatives)

    def update(self, y, u=None) -> LevantEstimate:
        """Advance one sample period with the sample ``f = y``; returns :attr:`current`."""
        return super().update(y, u)
