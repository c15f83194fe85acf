"""A run's signals looked up by their declared role (:data:`hydrobs.contracts.signals.ROLES`),
for the chapters' tables and figures: the report reads what a run declares, not a key it
guesses.

``signal(res, "tracking_error")`` is the recorded array of the one signal of ``res`` declared
with that role (``res.signals``, :class:`~hydrobs.contracts.signals.SignalSet`; in the order
truth, logs, measurements, inputs, or in ``group`` alone), ``signal_unit`` its declared unit
for an axis label. A run that declares no such signal, or more than one in the group asked,
raises :class:`~hydrobs.errors.ParameterError` naming the role and what the run declares.
"""

from __future__ import annotations

import numpy as np

from ..contracts.signals import ROLES
from ..errors import ParameterError

__all__ = ["signal", "signal_key", "signal_unit"]

#: where each declaration group of a SignalSet is recorded on a SimResult
_RECORDS = {"truth": "truth", "logs": "logs", "measurements": "y", "inputs": "u"}


def signal_key(res, role: str, group: str | None = None) -> tuple[str, str]:
    """``(group, name)`` of the signal of ``res`` declared with ``role`` (only in ``group``,
    one of ``"truth"``, ``"logs"``, ``"measurements"``, ``"inputs"``, when given; else the
    first in the order truth, logs, measurements, inputs). ParameterError when the run carries
    no declarations, declares no signal with the role, or declares several in ``group``."""
    if role not in ROLES:
        raise ParameterError(f"unknown signal role {role!r}; roles are {sorted(ROLES)} "
                             "(hydrobs.contracts.signals.ROLES)")
    if group is not None and group not in _RECORDS:
        raise ParameterError(f"signal group {group!r} is not one of {list(_RECORDS)}")
    decl = getattr(res, "signals", None)
    if decl is None:
        raise ParameterError(f"the run carries no signal declarations (SimResult.signals is "
                             f"None), so no signal with role {role!r} can be found; rerun it "
                             "with the current hydrobs (results saved before format 3 have "
                             "none)")
    found = [(g, s) for g, s in decl.by_role(role) if group is None or g == group]
    if not found:
        have = sorted({s.role for g in _RECORDS for s in decl.signals(g) if s.role})
        where = f" in {group!r}" if group is not None else ""
        raise ParameterError(f"the run declares no signal with role {role!r}{where}; its "
                             f"declared roles are {have}: declare the signal (Signal(..., "
                             f"role={role!r})) in the plant or controller that records it")
    if group is not None and len(found) > 1:
        raise ParameterError(f"the run declares {len(found)} signals with role {role!r} in "
                             f"{group!r} ({[s.name for _, s in found]}): look one up by name")
    g, s = found[0]
    return g, s.name


def signal(res, role: str, group: str | None = None) -> np.ndarray:
    """The recorded samples of the signal of ``res`` declared with ``role``
    (:func:`signal_key`), an array of shape ``(N, *shape)`` in its declared unit."""
    g, name = signal_key(res, role, group)
    if g == "inputs":
        return np.asarray(res.u)
    rec = getattr(res, _RECORDS[g])
    if name not in rec:
        raise ParameterError(f"the run declares {name!r} ({g}, role {role!r}) but did not "
                             f"record it; recorded: {sorted(rec)}")
    return rec[name]


def signal_unit(res, role: str, group: str | None = None) -> str:
    """The declared unit of the signal of ``res`` with ``role`` (:func:`signal_key`), e.g.
    ``"rad"`` for an axis label."""
    g, name = signal_key(res, role, group)
    return res.signals.get(g, name).unit
