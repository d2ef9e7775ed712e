"""Inspection: deviation of a blade model from a reference, tables and colour maps."""

from blade_cam.inspection.colormap import render_deviation_png
from blade_cam.inspection.deviation import (
    DeviationReport,
    ErrorStats,
    comparison_table,
    deviation_report,
    labels_from_case,
)

__all__ = [
    "DeviationReport",
    "ErrorStats",
    "comparison_table",
    "deviation_report",
    "labels_from_case",
    "render_deviation_png",
]
