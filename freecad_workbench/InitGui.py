# BladeCAM workbench, GUI initialisation. FreeCAD executes this file with `Workbench` and
# `Gui` (FreeCADGui) in its namespace; module-level code must not rely on __file__.
import FreeCADGui


class BladeCAMWorkbench(FreeCADGui.Workbench):
    """Adaptive repair CAM for aero-engine blades (blade_cam engine)."""

    MenuText = "BladeCAM"
    ToolTip = (
        "Adaptive blade repair: reconstruct the deformed blade, transfer and clip toolpaths, "
        "post G-code"
    )

    def __init__(self):
        import os

        import BladeCAM

        self.__class__.Icon = os.path.join(
            os.path.dirname(os.path.dirname(BladeCAM.__file__)),
            "Resources",
            "icons",
            "BladeCAM.svg",
        )

    def Initialize(self):
        import os

        from BladeCAM import commands

        commands.register()
        resources = os.path.normpath(os.path.join(os.path.dirname(self.Icon), os.pardir))
        FreeCADGui.addIconPath(os.path.join(resources, "icons"))
        FreeCADGui.addPreferencePage(os.path.join(resources, "ui", "preferences.ui"), "BladeCAM")
        self.appendToolbar("BladeCAM", commands.TOOLBAR)
        self.appendMenu("BladeCAM", commands.MENU)

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def ContextMenu(self, recipient):
        from BladeCAM import commands

        self.appendContextMenu("BladeCAM", commands.MENU)

    def GetClassName(self):
        return "Gui::PythonWorkbench"


FreeCADGui.addWorkbench(BladeCAMWorkbench())
