"""Report layer: metrics.json, Markdown/CSV tables (:mod:`hydrobs.report.tables`) and
matplotlib figure helpers (:mod:`hydrobs.report.figures`, matplotlib imported lazily)."""

from .tables import (load_metrics_json, markdown_table, metrics_document, tables_markdown,
                     validate_metrics, write_metrics_csv, write_metrics_json, write_tables_md)

__all__ = ["load_metrics_json", "markdown_table", "metrics_document", "tables_markdown",
           "validate_metrics", "write_metrics_csv", "write_metrics_json", "write_tables_md"]
