"""The controller contract: a sampled part the simulator calls once per controller period.

``reset(t0, y0)`` once from the first measurement, then ``step(t, y) -> (u, logs)`` per period,
returning the input to hold until the next call and a dict of named internal signals
(estimates, flags, virtual controls) to record.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np


class Controller:
    """Base class of sampled controllers (and of observers run as the controller runs them).

    Attributes
    ----------
    dt : float
        The controller period [s]; the simulator checks it equals its ``dt_ctrl``.
    """

    dt: float

    def reset(self, t0: float, y0: Mapping[str, np.ndarray]) -> None:
        """Initialise the internal state from the first measurement."""
        raise NotImplementedError

    def step(self, t: float, y: Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """One controller period: return the input to hold and the signals to log."""
        raise NotImplementedError

    def params(self) -> Mapping[str, object]:
        """The gains and settings used, JSON-serialisable, recorded in the result."""
        return {}
