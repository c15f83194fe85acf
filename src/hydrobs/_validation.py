"""Argument checks shared by every layer: clear messages naming value, valid range and fix."""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from .errors import NonFiniteError, ParameterError, ShapeError


def numeric_array(name: str, x, unit: str = "") -> np.ndarray:
    """``x`` (a number or a nested sequence of numbers) as a float array.

    Strings, bytes and bools (Python's or a bool array) are refused with a
    :class:`ParameterError` naming the value, never converted: ``"50"`` hides a parsing step
    the caller should make, and ``True`` would silently be 1. So is anything numpy cannot read as
    numbers (a ragged list, ``None``)."""
    if type(x) is np.ndarray and x.dtype.kind in "fi":      # the common case, no checks
        return x.astype(float, copy=False)
    u = f" [{unit}]" if unit else ""
    if isinstance(x, (str, bytes, bool, np.bool_)):
        raise ParameterError(f"{name} must be numbers{u}, got {type(x).__name__} {x!r}; pass "
                             f"a float or an array of floats")
    try:
        raw = np.asarray(x)
        if raw.dtype.kind in "USbO":       # strings, bools, None, ragged lists, objects
            raise TypeError
        return np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {x!r} is not a number or an array of numbers{u}; pass "
                             f"floats") from None


def one_or_each(name: str, x, n: int, unit: str = "", each: str = "entry",
                also: str = "") -> np.ndarray:
    """``x`` (one number for all, or one per ``each``) as a new (n,) float array; a
    :class:`ShapeError` names the shape and what to give (``also``: a further accepted form
    for the message, e.g. "or 'urdf'")."""
    a = np.atleast_1d(numeric_array(name, x, unit))
    if a.shape not in ((1,), (n,)):
        u = f" [{unit}]" if unit else ""
        raise ShapeError(f"{name} has shape {a.shape}: give one value{u} per {each} ({n},), "
                         f"one for all{', ' + also if also else ''}")
    return np.broadcast_to(a, (n,)).copy()


def check_flag(name: str, value) -> bool:
    """``value`` must be a bool (a string like ``"yes"`` or a number is refused, not read as
    true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{name} must be True or False, got {type(value).__name__} "
                             f"{value!r}")
    return bool(value)


def as_vector(name: str, x, n: int | None = None) -> np.ndarray:
    """Return ``x`` as a finite 1-D float array of length ``n`` (any length if ``n`` is None).

    Raises :class:`ParameterError` for a string, a bool or a non-number (see
    :func:`numeric_array`), :class:`ShapeError` for a wrong shape and :class:`NonFiniteError`
    for NaN/inf, naming the argument.
    """
    a = numeric_array(name, x)
    if a.ndim == 0 and n == 1:
        a = a.reshape(1)
    if a.ndim != 1 or (n is not None and a.shape[0] != n):
        want = f"({n},)" if n is not None else "(k,)"
        raise ShapeError(f"{name} must have shape {want}, got shape {a.shape}; "
                         f"pass one value per {'coordinate' if n is None else 'degree of freedom'}")
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise NonFiniteError(f"{name}[{bad}] = {a[bad]} is not finite; "
                             f"all entries of {name} must be finite numbers")
    return a


def as_matrix(name: str, x, shape: tuple[int, int]) -> np.ndarray:
    """Return ``x`` as a finite float matrix of the given shape."""
    a = numeric_array(name, x)
    if a.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} contains NaN or infinity; all entries must be finite")
    return a


def check_finite_scalar(name: str, value) -> float:
    """``value`` as a finite float. A bool or a string is refused, not converted: ``True``
    would silently be 1 and ``"0.1"`` hides a parsing step the caller should make."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(f"{name} must be a real number, got {type(value).__name__} "
                             f"{value!r}; pass a float (e.g. {name}=1.0)")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {v} is not finite; give a finite number")
    return v


def check_positive(name: str, value, unit: str = "", hint: str = "") -> float:
    """``value`` must be a finite number > 0."""
    v = check_finite_scalar(name, value)
    if v <= 0.0:
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} = {v}{u} is not valid: it must be > 0{u}."
                             + (f" {hint}" if hint else ""))
    return v


def check_nonnegative(name: str, value, unit: str = "", hint: str = "") -> float:
    """``value`` must be a finite number >= 0."""
    v = check_finite_scalar(name, value)
    if v < 0.0:
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} = {v}{u} is not valid: it must be >= 0{u}."
                             + (f" {hint}" if hint else ""))
    return v


def check_range(name: str, value, lo: float, hi: float, unit: str = "", hint: str = "") -> float:
    """``value`` must lie in the closed interval [lo, hi]."""
    v = check_finite_scalar(name, value)
    if not (lo <= v <= hi):
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} = {v:g}{u} is outside the valid range [{lo:g}, {hi:g}]{u}."
                             + (f" {hint}" if hint else ""))
    return v


def check_positive_array(name: str, values: Iterable[float], unit: str = "") -> np.ndarray:
    a = np.atleast_1d(numeric_array(name, values, unit))
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} = {a.tolist()}{u}: every entry must be a finite number > 0{u}")
    return a
