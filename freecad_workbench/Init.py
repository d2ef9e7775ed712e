# BladeCAM workbench, console-mode initialisation (runs in freecadcmd and in the GUI).
# The Python package lives next to this file; FreeCAD puts this folder on sys.path.
import FreeCAD

FreeCAD.addImportType("BladeCAM repair case, case.json (*.json)", "BladeCAM.case_import")

# FreeCAD's test runner: freecadcmd -t TestBladeCAM
FreeCAD.__unit_test__ += ["TestBladeCAM"]
