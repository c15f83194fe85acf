"""Scenarios: each thesis case study as data plus a function that builds plant and controllers.

One module per chapter, ``hydrobs.scenarios.ch<N>``, each defining ``CHAPTER`` (a
:class:`~hydrobs.scenarios.registry.Chapter`); :mod:`hydrobs.scenarios.registry` finds them.
"""

from .registry import Chapter, chapters, get

__all__ = ["Chapter", "chapters", "get"]
