"""Scenarios: each thesis case study as data plus a function that builds plant and controllers.

One module per chapter, ``hydrobs.scenarios.ch<N>``, each defining ``CHAPTER`` (a
:class:`~hydrobs.scenarios.registry.Chapter`); :mod:`hydrobs.scenarios.registry` finds them.
A chapter module holds its cases, builders, runs and jobs (everything a worker needs to turn a
case into numbers); its tables, figures and claims are in :mod:`hydrobs.report.chapters`,
named by the chapter as a ``"module:function"`` hook and never imported from here. The
robustness studies under real sensors are in :mod:`hydrobs.scenarios.robustness`.
"""

from .registry import Chapter, chapters, get

__all__ = ["Chapter", "chapters", "get"]
