"""Simulation: the multi-rate sample-and-hold loop, results and metrics."""

from .interfaces import Controller, Plant

__all__ = ["Controller", "Plant"]
