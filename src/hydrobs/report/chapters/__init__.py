"""The report side of every chapter: from the numbers the chapter's jobs return
(:mod:`hydrobs.scenarios`) to ``metrics.json``, ``tables.md`` and ``figures/*.png``.

One module per chapter (``ch2`` .. ``ch5``), each with ``report(out_dir, results, *, quick)``,
its Markdown table builders and keys (``KEYS``), its figures (``FIGURE_TITLES`` or
``figure_titles()``) and its thesis claims (``claims(...)``); :mod:`.robustness` holds the
reports of the robustness studies. A scenario names its report by reference
(``Chapter(report="hydrobs.report.chapters.ch3:report")``) and never imports this package:
the CLI layer resolves the hook at run time (:func:`hydrobs.runner.resolve_hook`). These
modules import the scenarios, never the reverse (``docs/ARCHITECTURE.md``, "Layers").
"""
