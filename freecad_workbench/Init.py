# BladeCAM workbench, console-mode initialisation (runs in freecadcmd and in the GUI).
# The Python package lives next to this file; FreeCAD puts this folder on sys.path.
import FreeCAD

# FreeCAD registers importers by the "*.suffix" words of the filter (0.20 and 1.x both), and
# the file dialog shows the filter's patterns: "case.json" (what blade-cam make-case writes)
# lists only case files in the dialog, "*.bladecam.json" is the one suffix registered, so
# BladeCAM is not a JSON importer and FEM's JSON meshes open without a choice. The importer
# itself also refuses a JSON file that is not a blade_cam case (its "format").
FreeCAD.addImportType("BladeCAM repair case (case.json *.bladecam.json)", "BladeCAM.case_import")

# FreeCAD's test runner: freecadcmd -t TestBladeCAM
FreeCAD.__unit_test__ += ["TestBladeCAM"]
