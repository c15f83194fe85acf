"""Simulation: the multi-rate sample-and-hold loop, results and metrics.

``simulate(plant, controller, t_end=..., x0=...)`` runs a :class:`Plant` under a sampled
:class:`Controller` (RK4 plant steps, zero-order hold, see :mod:`hydrobs.sim.loop`) and returns
a :class:`SimResult` (:mod:`hydrobs.sim.result`); :mod:`hydrobs.sim.metrics` computes the
thesis-table statistics.
"""

from . import metrics
from .interfaces import Controller, Plant
from .loop import SimulationInterrupted, simulate
from .metrics import error_metrics, first_crossing, metrics_table, overshoot, peak, time_to_band
from .result import SimResult

__all__ = ["Controller", "Plant", "SimResult", "SimulationInterrupted", "simulate", "metrics",
           "error_metrics", "time_to_band", "peak", "overshoot", "first_crossing",
           "metrics_table"]
