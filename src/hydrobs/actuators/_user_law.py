"""A user's own law in the form of the built-in ones (private).

The plants call every pluggable law (friction, contact, ...) as ``law(record, *floats)``: a
built-in law object exposes its function of :mod:`hydrobs.actuators.laws` as ``law`` and its
parameters as ``record()``. :class:`UserLaw` gives a user's function ``fn(params, ...)`` with
its parameters (a ``typing.NamedTuple`` of floats) that same form, checked when built;
:class:`hydrobs.actuators.FrictionLaw` and :class:`hydrobs.plants.contact.ContactLaw` are its
two kinds, which differ only in the function's arguments (``SIGNATURE``) and in how their
``force`` reads array arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from ..errors import ParameterError

__all__ = ["UserLaw"]


@dataclass(frozen=True)
class UserLaw:
    """A user's law ``fn(params, ...)`` with its parameters ``params`` (a NamedTuple of floats).

    Subclasses set ``SIGNATURE``, the call the function must accept (named in the error
    message)."""

    fn: Callable
    params: tuple

    #: the call ``fn`` must accept, for the error message
    SIGNATURE: ClassVar[str] = "fn(params, ...)"

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise ParameterError(f"fn must be a function {self.SIGNATURE}, got "
                                 f"{type(self.fn).__name__}")
        if not isinstance(self.params, tuple) or not getattr(self.params, "_fields", None):
            raise ParameterError(f"params must be a typing.NamedTuple of floats (at least one "
                                 f"field), got {type(self.params).__name__}")
        for name, v in zip(self.params._fields, self.params):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
                raise ParameterError(f"params.{name} = {v!r} must be a number (the law is "
                                     f"compiled over float records)")

    @property
    def law(self) -> Callable:
        """``law(record, ...)``: the user's function."""
        return self.fn

    def record(self) -> tuple:
        """The parameters (the user's NamedTuple)."""
        return self.params

    def force_scalar(self, *args):
        """The law at one point, plain floats: ``fn(params, *args)`` (defined beside ``law``,
        so the plants compile ``law`` rather than call this method)."""
        return self.fn(self.params, *args)

    def to_dict(self) -> dict:
        return {"type": type(self).__name__,
                "fn": getattr(self.fn, "__qualname__", repr(self.fn)),
                "params": {k: float(getattr(self.params, k)) for k in self.params._fields}}
