"""Declared signals: what a plant reads in and measures, what it knows as truth, what a
controller or an observer records, each with its name, per-sample shape, unit and thesis symbol.

The simulator copies the declarations of a run's plant and controller into its
:class:`~hydrobs.sim.SimResult`; the report and the viewer find a signal by its declaration
(its ``role``), never by guessing a key.

Naming convention (checked by :func:`check_signal_name`, and over every class by a test):
a name is segments joined by ``_``; each segment is letters optionally followed by digits, so an
index attaches to its letter (``z1``, ``P2``, ``x4_hat``, ``alpha2_dot``), and decorations are
suffix segments (``_hat`` an estimate, ``_dot`` a time derivative, ``_d`` a desired value).
A segment of digits alone (``z_1``) is refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import ParameterError

__all__ = ["Signal", "check_signal_name", "SIGNAL_NAME_RULE"]

#: one segment: letters, then optional digits; segments joined by single underscores
SIGNAL_NAME_RULE = re.compile(r"^[A-Za-z]+[0-9]*(_[A-Za-z]+[0-9]*)*$")


def check_signal_name(name: str) -> str:
    """Return ``name`` if it follows the naming convention (module docstring), else raise
    :class:`~hydrobs.errors.ParameterError` naming it and the fix."""
    if not isinstance(name, str) or not SIGNAL_NAME_RULE.match(name):
        raise ParameterError(
            f"signal name {name!r} does not follow the convention: segments of letters with "
            "optional trailing digits, joined by '_' (an index attaches to its letter: 'z1', "
            "'x4_hat', not 'z_1')")
    return name


@dataclass(frozen=True)
class Signal:
    """Declaration of one recorded or exchanged signal.

    Attributes
    ----------
    name : str
        key in the measurement, truth or log dict (naming convention in the module docstring)
    shape : tuple
        shape of one sample (``()`` a scalar); an entry is an int or the name of a dimension
        (``"n"`` joints, ``"m"`` actuators, ...) fixed by the instance
    unit : str
        SI unit of the stored values (``"rad"``, ``"N"``, ``"Pa"``, ``"m^3/(s Pa)"``, ``"1"``
        dimensionless)
    symbol : str
        the thesis's symbol, as plain text or LaTeX (``"\\hat{F}_c"``)
    doc : str
        one line of meaning
    role : str or None
        what the report and the viewer look the signal up by (for example
        ``"contact_force"``); None if it plays no such part
    """

    name: str
    shape: tuple = ()
    unit: str = "1"
    symbol: str = ""
    doc: str = ""
    role: str | None = None

    def __post_init__(self) -> None:
        check_signal_name(self.name)
        if not isinstance(self.shape, tuple) or not all(
                isinstance(d, str) or (isinstance(d, int) and not isinstance(d, bool) and d >= 0)
                for d in self.shape):
            raise ParameterError(f"signal {self.name!r}: shape must be a tuple of non-negative "
                                 f"ints or dimension names, got {self.shape!r}")
        if not isinstance(self.unit, str) or not self.unit:
            raise ParameterError(f"signal {self.name!r}: unit must be a non-empty string "
                                 f"(SI, '1' for dimensionless), got {self.unit!r}")
