"""Segmentation of the nominal mesh and of the scan (Su et al., Section 3.2)."""

from blade_cam.segmentation.nominal_regions import NominalSegmentation, segment_nominal
from blade_cam.segmentation.region_growing import region_grow
from blade_cam.segmentation.scan_segmentation import (
    ScanSegmentation,
    ScanSegmentationConfig,
    segment_scan,
    statistical_outliers,
)
from blade_cam.segmentation.smoothness import smoothness

__all__ = [
    "NominalSegmentation",
    "ScanSegmentation",
    "ScanSegmentationConfig",
    "region_grow",
    "segment_nominal",
    "segment_scan",
    "smoothness",
    "statistical_outliers",
]
