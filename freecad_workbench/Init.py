# BladeCAM workbench, console-mode initialisation (runs in freecadcmd and in the GUI).
# The Python package lives next to this file; FreeCAD puts this folder on sys.path.
import FreeCAD

# FreeCAD registers importers by suffix: the importer itself refuses a JSON file that is not
# a blade_cam case (its "format"), so FEM's JSON meshes are not taken for one.
FreeCAD.addImportType("BladeCAM repair case, case.json (*.json)", "BladeCAM.case_import")

# FreeCAD's test runner: freecadcmd -t TestBladeCAM
FreeCAD.__unit_test__ += ["TestBladeCAM"]
