"""Batches of blades against one nominal on a Dask cluster (``blade-cam batch``)."""

from blade_cam.batch.runner import (
    SUMMARY_COLUMNS,
    BatchResult,
    BladeOutcome,
    progress_bar,
    run_batch,
    validate_batch_inputs,
)

__all__ = [
    "SUMMARY_COLUMNS",
    "BatchResult",
    "BladeOutcome",
    "progress_bar",
    "run_batch",
    "validate_batch_inputs",
]
