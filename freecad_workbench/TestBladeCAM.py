"""FreeCAD unit tests of the BladeCAM workbench (no engine): ``freecadcmd -t TestBladeCAM``."""

import unittest

import FreeCAD
import numpy as np


def _program():
    from BladeCAM import program

    return program.ProgramArrays(
        tip=np.array([[0, 0, 20], [5, 0, 1], [5, 5, 1], [5, 5, 20]], dtype=float),
        axis=np.array([[0, 0, 1], [0, 0, 1], [0, 0.6, 0.8], [0, 0, 1]], dtype=float),
        motion=np.array([0, 1, 1, 0]),
        feed_mm_per_min=np.array([0, 300, 300, 0], dtype=float),
        diameter_mm=4.0,
        spindle_rpm=9000.0,
        tool_number=3,
        name="UNIT TEST",
    )


class TestProgramToPath(unittest.TestCase):
    """Program arrays become a Path object that FreeCAD's linuxcnc post exports."""

    def setUp(self):
        self.doc = FreeCAD.newDocument("BladeCAMUnitTest")

    def tearDown(self):
        FreeCAD.closeDocument(self.doc.Name)

    def test_path_and_post(self):
        from BladeCAM import flow, program

        obj = self.doc.addObject("Path::Feature", "Repair")
        obj.Path = program.to_path(program.to_commands(_program(), safe_z=30.0))
        names = [c.Name for c in obj.Path.Commands if not c.Name.startswith("(")]
        self.assertEqual(names, ["M6", "M3", "G0", "G0", "G0", "G1", "G1", "G0"])
        feed = [c for c in obj.Path.Commands if c.Name == "G1"][0].Parameters["F"]
        self.assertAlmostEqual(feed, 5.0)  # 300 mm/min in FreeCAD's mm/s
        text = flow.export_gcode([obj], "-", post="linuxcnc")
        self.assertIn("G1 X5.000 Y0.000 Z1.000", text)
        self.assertIn("F300.000", text)

    def test_bad_post_name(self):
        from BladeCAM import flow

        with self.assertRaisesRegex(ValueError, "post: expected one of"):
            flow.post_module("heidenhain-x")
