"""Declared run parameters: what a run builder lets a spec set, with units and valid ranges.

A :class:`Param` is one named knob of a run builder (a true-plant value, a gain, a horizon):
its default, its kind, its unit, its valid range or its choices, and one line of text. The
builder's table of them is what makes a sweep spec checkable before any run: an unknown name
or a value outside the range is a :class:`SpecError` naming it and listing the valid names.

Kinds
-----
========  =========================================================================
kind      values
========  =========================================================================
float     a finite real number in [low, high] (either end may be open: None)
int       an integer in [low, high]
str       one of ``choices`` (no choices: any string)
bool      true / false
window    a pair [t0, t1] of times [s] with low <= t0 < t1 <= high
========  =========================================================================

A default of None means "derived" (from another parameter or a calibration); the builder's
docstring of the parameter says from what. Only float and int parameters can be drawn from a
distribution (:mod:`hydrobs.sweep.space`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..errors import ParameterError

__all__ = ["Param", "SpecError", "KINDS", "check_value", "check_names", "describe"]

KINDS = ("float", "int", "str", "bool", "window")


class SpecError(ParameterError):
    """A sweep spec is invalid (unknown name, bad range, bad type); raised before any run.
    The message is one line naming the offending entry and, for a name, the valid names."""


@dataclass(frozen=True)
class Param:
    """One parameter of a run builder.

    Attributes
    ----------
    default : Any
        Value used when the spec does not set it (None: derived, see ``doc``).
    kind : str
        One of :data:`KINDS`.
    unit : str
        SI unit of the value ("" for a dimensionless factor or a name).
    doc : str
        One line: what the parameter is and, for a derived default, from what.
    low, high : float or None
        Valid range (closed) for float, int and window kinds; None = open.
    choices : tuple
        Valid values of a str parameter.
    """

    default: Any = None
    kind: str = "float"
    unit: str = ""
    doc: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"Param kind = {self.kind!r}: use one of {list(KINDS)}")

    @property
    def numeric(self) -> bool:
        """True for the kinds a distribution can draw (float, int)."""
        return self.kind in ("float", "int")

    def range_text(self) -> str:
        if self.kind == "str":
            if not self.choices:
                return "any string"
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        u = f" {self.unit}" if self.unit else ""
        if self.kind == "window":
            return f"a pair [t0, t1] with {lo} <= t0 < t1 <= {hi}{u}"
        return f"[{lo}, {hi}]{u}"


def _in_range(p: Param, v: float) -> bool:
    return (p.low is None or v >= p.low) and (p.high is None or v <= p.high)


def check_value(name: str, p: Param, value: Any, where: str = "") -> Any:
    """``value`` converted to the parameter's kind, or :class:`SpecError` naming ``name``,
    the value, the valid range and ``where`` it was given."""
    at = f" (in {where})" if where else ""
    if value is None:
        if p.default is None:
            return None
        raise SpecError(f"{name} = None{at}: only a derived parameter (default None) may be "
                        f"left unset; give {p.range_text()}")
    if p.kind == "bool":
        if isinstance(value, bool):
            return value
        raise SpecError(f"{name} = {value!r}{at} must be true or false")
    if p.kind == "str":
        if isinstance(value, str) and (value in p.choices or not p.choices):
            return value
        raise SpecError(f"{name} = {value!r}{at} is not valid: choose {p.range_text()}")
    if p.kind == "window":
        ok = (isinstance(value, (list, tuple)) and len(value) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
        if ok:
            t0, t1 = float(value[0]), float(value[1])
            if math.isfinite(t0) and math.isfinite(t1) and t0 < t1 and _in_range(p, t0) \
                    and _in_range(p, t1):
                return (t0, t1)
        raise SpecError(f"{name} = {value!r}{at} is not valid: give {p.range_text()}")
    # float / int
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{name} = {value!r}{at} must be a number in {p.range_text()}")
    if p.kind == "int":
        if float(value) != int(value):
            raise SpecError(f"{name} = {value!r}{at} must be an integer in {p.range_text()}")
        v: Any = int(value)
    else:
        v = float(value)
        if not math.isfinite(v):
            raise SpecError(f"{name} = {value!r}{at} must be finite, in {p.range_text()}")
    if not _in_range(p, float(v)):
        raise SpecError(f"{name} = {value!r}{at} is outside the valid range {p.range_text()}")
    return v


def check_names(names, table: Mapping[str, Param], where: str) -> None:
    """Raise :class:`SpecError` for the first name not in ``table``, listing the valid ones."""
    for n in names:
        if n not in table:
            import difflib
            close = difflib.get_close_matches(str(n), list(table), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SpecError(f"unknown parameter {n!r} in {where}{hint}; valid names: "
                            f"{', '.join(sorted(table))}")


def describe(table: Mapping[str, Param]) -> str:
    """A plain-text table of the parameters (name, default, unit, range, doc)."""
    rows = []
    for n in sorted(table):
        p = table[n]
        d = "derived" if p.default is None else repr(p.default)
        rows.append(f"{n:18s} {d:>14s}  {p.range_text():34s} {p.doc}")
    return "\n".join(rows)
