"""Post processors: G-code for LinuxCNC / Fanuc machines and APT CLDATA."""

from blade_cam.cam.posts.cldata import write_cldata, write_cldata_file
from blade_cam.cam.posts.dialects import Dialect, get_dialect
from blade_cam.cam.posts.gcode import PostedProgram, post_gcode, post_gcode_detailed, write_gcode

__all__ = [
    "Dialect",
    "PostedProgram",
    "get_dialect",
    "post_gcode",
    "post_gcode_detailed",
    "write_cldata",
    "write_cldata_file",
    "write_gcode",
]
