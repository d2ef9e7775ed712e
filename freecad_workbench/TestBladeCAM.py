"""FreeCAD unit tests of the BladeCAM workbench (no engine): ``freecadcmd -t TestBladeCAM``."""

import os
import tempfile
import unittest

import FreeCAD

CLDATA = """PARTNO/UNIT TEST
UNITS/MM
CUTTER/4,2
LOADTL/3
SPINDL/9000,CLW
RAPID
GOTO/0,0,20,0,0,1
FEDRAT/300,MMPM
GOTO/5,0,1,0,0,1
GOTO/5,5,1,0,0.6,0.8
RAPID
GOTO/5,5,20
FINI
"""


class TestCldataToPath(unittest.TestCase):
    """CLDATA becomes a Path object that FreeCAD's linuxcnc post exports."""

    def setUp(self):
        self.doc = FreeCAD.newDocument("BladeCAMUnitTest")
        handle, self.cl_file = tempfile.mkstemp(suffix=".cl")
        with os.fdopen(handle, "w") as out:
            out.write(CLDATA)

    def tearDown(self):
        FreeCAD.closeDocument(self.doc.Name)
        os.remove(self.cl_file)

    def test_path_and_post(self):
        from BladeCAM import cldata, flow

        program = cldata.read_cldata(self.cl_file)
        obj = self.doc.addObject("Path::Feature", "Repair")
        obj.Path = cldata.to_path(cldata.to_commands(program))
        names = [c.Name for c in obj.Path.Commands if not c.Name.startswith("(")]
        self.assertEqual(names, ["M6", "M3", "G0", "G1", "G1", "G0"])
        feed = [c for c in obj.Path.Commands if c.Name == "G1"][0].Parameters["F"]
        self.assertAlmostEqual(feed, 5.0)  # 300 mm/min in FreeCAD's mm/s
        text = flow.export_gcode([obj], "-", post="linuxcnc")
        self.assertIn("G1 X5.000 Y0.000 Z1.000", text)
        self.assertIn("F300.000", text)

    def test_bad_post_name(self):
        from BladeCAM import flow

        with self.assertRaisesRegex(ValueError, "post: expected one of"):
            flow.post_module("heidenhain-x")
