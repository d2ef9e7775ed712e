"""File input and output: meshes, point clouds, JSON; atomic writes; input validation.

The supported formats are listed once, in :mod:`blade_cam.io.formats`.
"""

from blade_cam.io.atomic import atomic_output, write_text_atomic
from blade_cam.io.formats import FORMATS, FileFormat, Kind, format_for
from blade_cam.io.json_io import read_json, to_json_text, write_json
from blade_cam.io.mesh_io import read_mesh, tessellate_shape, weld_vertices, write_mesh
from blade_cam.io.points_io import ScanFile, read_points, read_scan, write_points
from blade_cam.io.validation import as_mesh, as_points

__all__ = [
    "FORMATS",
    "FileFormat",
    "Kind",
    "ScanFile",
    "as_mesh",
    "as_points",
    "atomic_output",
    "format_for",
    "read_json",
    "read_mesh",
    "read_points",
    "read_scan",
    "tessellate_shape",
    "to_json_text",
    "weld_vertices",
    "write_json",
    "write_mesh",
    "write_points",
    "write_text_atomic",
]
