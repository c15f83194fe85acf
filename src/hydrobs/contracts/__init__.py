"""The contracts every layer shares: the :class:`Plant` the simulator integrates, the sampled
:class:`Controller` it calls, and the :class:`Signal` declarations with which each of them names
what it reads, records and returns.

This is the base layer (see ``docs/ARCHITECTURE.md``): it imports only numpy and
:mod:`hydrobs.errors`; plants, estimation, control and the simulator import it.
"""

from .controller import CompiledStep, Controller, LogRows, is_own_method
from .observer import Observer
from .plant import Plant
from .signals import (ROLES, Signal, SignalSet, UndeclaredSignalWarning, check_signal_name)

__all__ = ["Plant", "Controller", "LogRows", "CompiledStep", "Observer", "Signal", "SignalSet",
           "ROLES", "UndeclaredSignalWarning", "check_signal_name", "is_own_method"]
