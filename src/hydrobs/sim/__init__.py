"""Simulation: the multi-rate sample-and-hold loop, its integrators, results and metrics.

``simulate(plant, controller, t_end=..., x0=...)`` runs a :class:`Plant` under a sampled
:class:`Controller` (zero-order hold, see :mod:`hydrobs.sim.loop`) with a chosen integrator
(:class:`RK4`, the default, or the error-controlled :class:`DormandPrince54`, see
:mod:`hydrobs.sim.integrators`) and returns a :class:`SimResult` (:mod:`hydrobs.sim.result`);
:mod:`hydrobs.sim.metrics` computes the thesis-table statistics and :func:`run_health` (clamps,
saturations and status of a run, flagged beyond documented limits).
"""

from . import metrics
from .integrators import RK4, DormandPrince54, Integrator, ProjectedRK4
from ..contracts import Controller, Plant
from .loop import SimulationInterrupted, simulate
from .metrics import (error_metrics, first_crossing, metrics_table, overshoot, peak, run_health,
                      time_to_band)
from .result import SimResult
from .sensors import Sensor, SensorFault, SensorSet

__all__ = ["Controller", "Plant", "SimResult", "SimulationInterrupted", "simulate", "metrics",
           "Integrator", "RK4", "ProjectedRK4", "DormandPrince54",
           "error_metrics", "time_to_band", "peak", "overshoot", "first_crossing",
           "metrics_table", "run_health", "Sensor", "SensorFault", "SensorSet"]
