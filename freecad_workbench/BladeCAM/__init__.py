"""BladeCAM: FreeCAD workbench for blade_cam, adaptive repair CAM for aero-engine blades.

The workbench holds no geometry algorithm; it runs the blade_cam engine (``blade-cam`` CLI
in a Python environment set in the preferences, or in-process when it imports) and turns
its results into FreeCAD objects: Mesh (nominal, deformed), Points (scan) and Path (repair
toolpath, exportable by FreeCAD's post-processors).

Pure-Python modules usable without FreeCAD: :mod:`BladeCAM.cldata`, :mod:`BladeCAM.engine`,
:mod:`BladeCAM.preferences`, :mod:`BladeCAM.colours`, :mod:`BladeCAM.setups` (3-axis
set-ups). FreeCAD-side: :mod:`BladeCAM.flow` (console/macro API), :mod:`BladeCAM.features`,
:mod:`BladeCAM.importers`, :mod:`BladeCAM.commands` (GUI).
"""

__version__ = "0.1.0"
