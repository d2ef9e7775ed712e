"""GUI commands of the BladeCAM workbench (registered by :func:`register`)."""

from __future__ import annotations

import os

import FreeCAD
import FreeCADGui

from . import features, flow, jobs, preferences

try:  # FreeCAD 0.20+: marks the texts for lupdate; FreeCAD translates them by command name
    from FreeCAD.Qt import QT_TRANSLATE_NOOP
except ImportError:  # pragma: no cover - older FreeCAD

    def QT_TRANSLATE_NOOP(context, text):  # noqa: N802 - Qt's name
        return text


from .importers import WorkbenchInputError, mesh_suffixes, point_suffixes

__all__ = ["COMMANDS", "MENU", "TOOLBAR", "register", "report_failure"]


report_failure = jobs.report_failure


def _guarded(action):
    """Run ``action()``; report engine/input errors instead of raising into Qt."""
    try:
        return action()
    except (jobs.EngineError, WorkbenchInputError, ValueError, OSError) as exc:
        report_failure(exc)
    return None


def _selection(type_id: str):
    return [o for o in FreeCADGui.Selection.getSelection() if o.isDerivedFrom(type_id)]


def _first(doc, type_id: str, *, exclude=()):
    picked = [o for o in _selection(type_id) if o not in exclude]
    if picked:
        return picked[0]
    for obj in doc.Objects:
        if obj.isDerivedFrom(type_id) and obj not in exclude:
            return obj
    return None


def _nominal(doc):
    for obj in doc.Objects:
        if obj.Label.startswith("Nominal") and obj.isDerivedFrom("Mesh::Feature"):
            return obj
    return _first(doc, "Mesh::Feature")


def _open_file(title: str, suffixes) -> str:
    from PySide import QtGui as QtWidgets  # FreeCAD's shim: widgets are in QtGui

    pattern = " ".join(f"*{s}" for s in suffixes)
    name, _ = QtWidgets.QFileDialog.getOpenFileName(
        FreeCADGui.getMainWindow(), title, "", f"{title} ({pattern});;All files (*)"
    )
    return name


def _doc():
    return FreeCAD.ActiveDocument or FreeCAD.newDocument("BladeCAM")


class _Command:
    NAME = ""
    ICON = "BladeCAM"
    MENU_TEXT = ""
    TOOLTIP = ""
    NEEDS_DOC = True

    def GetResources(self):
        return {
            "Pixmap": features.icon(self.ICON),
            "MenuText": self.MENU_TEXT,
            "ToolTip": self.TOOLTIP,
        }

    def IsActive(self):
        if jobs.busy():
            return False
        return FreeCAD.ActiveDocument is not None or not self.NEEDS_DOC

    def Activated(self):
        _guarded(self.run)

    def run(self):  # pragma: no cover - overridden
        raise NotImplementedError


class ImportNominal(_Command):
    NAME = "BladeCAM_ImportNominal"
    ICON = "ImportNominal"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_ImportNominal", "Import nominal")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_ImportNominal", "Import the nominal blade model (STEP, PLY, STL, OBJ) as a mesh"
    )
    NEEDS_DOC = False

    def run(self):
        path = _open_file("Nominal model", mesh_suffixes())
        if path:
            flow.import_nominal(_doc(), path)


class ImportScan(_Command):
    NAME = "BladeCAM_ImportScan"
    ICON = "ImportScan"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_ImportScan", "Import scan")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_ImportScan",
        "Import the scan of the deposited blade (PLY, XYZ, CSV, ASC, NPY) as points",
    )
    NEEDS_DOC = False

    def run(self):
        path = _open_file("Scan points", point_suffixes())
        if path:
            flow.import_scan(_doc(), path)


class Reconstruct(_Command):
    NAME = "BladeCAM_Reconstruct"
    ICON = "Reconstruct"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_Reconstruct", "Reconstruct deformed model")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_Reconstruct",
        "Rebuild the deformed blade from the nominal mesh and the scan, keeping the "
        "nominal topology (select a mesh and points, or use the first of each)",
    )

    def run(self):
        doc = FreeCAD.ActiveDocument
        nominal, scan = _nominal(doc), _first(doc, "Points::Feature")
        if nominal is None or scan is None:
            raise WorkbenchInputError("reconstruct: import a nominal model and a scan first")
        flow.reconstruct(doc, nominal, scan)


class Deviation(_Command):
    NAME = "BladeCAM_Deviation"
    ICON = "Deviation"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_Deviation", "Show deviation colour map")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_Deviation",
        "Colour a model by its deviation from a reference mesh (select the model, then the "
        "reference) and show the engine's deviation picture",
    )

    def run(self):
        doc = FreeCAD.ActiveDocument
        meshes = _selection("Mesh::Feature")
        if len(meshes) < 2:
            raise WorkbenchInputError("deviation: select the model and then the reference mesh")
        flow.show_deviation(doc, meshes[0], meshes[1])


def _of_type(doc, type_name: str):
    """Selected, else first, BladeCAM object of proxy type ``type_name``."""
    for obj in FreeCADGui.Selection.getSelection() + list(doc.Objects):
        if getattr(getattr(obj, "Proxy", None), "Type", "") == type_name:
            return obj
    return None


def _deformed(doc):
    """The deformed model: a Reconstruction, else a Repair's Deformed mesh."""
    found = _of_type(doc, features.Reconstruction.TYPE)
    if found is None:
        repair = _of_type(doc, features.Repair.TYPE)
        found = repair.Deformed if repair is not None else None
    return found


def _tool_params() -> dict:
    prefs = preferences.load()
    return {"tool_diameter_mm": prefs["ToolDiameter"], "scallop_mm": prefs["Scallop"]}


class Toolpaths(_Command):
    NAME = "BladeCAM_Toolpaths"
    ICON = "Toolpaths"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_Toolpaths", "Make nominal toolpaths")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_Toolpaths",
        "Program the roughing, finishing and tip toolpaths on the nominal model (tool diameter and "
        "scallop from the preferences; edit them in the object's properties)",
    )

    def run(self):
        doc = FreeCAD.ActiveDocument
        nominal = _nominal(doc)
        if nominal is None:
            raise WorkbenchInputError("toolpaths: import a nominal model first")
        flow.toolpaths(doc, nominal, **_tool_params())


class Transfer(_Command):
    NAME = "BladeCAM_Transfer"
    ICON = "Transfer"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_Transfer", "Transfer and clip to the deposit")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_Transfer",
        "Transfer the nominal toolpaths onto the reconstructed (deformed) model and keep "
        "only the moves over the weld deposit; the result is a Path object FreeCAD's posts "
        "can export",
    )

    def run(self):
        doc = FreeCAD.ActiveDocument
        paths = _of_type(doc, features.Toolpaths.TYPE)
        deformed = _deformed(doc)
        scan = _first(doc, "Points::Feature")
        if paths is None:
            raise WorkbenchInputError("transfer: run 'Make nominal toolpaths' first")
        if deformed is None:
            raise WorkbenchInputError("transfer: run 'Reconstruct deformed model' first")
        if scan is None:
            raise WorkbenchInputError("transfer: import the scan first (it shows the deposit)")
        flow.transfer(doc, paths, deformed, scan, clip=True)


class Simulate(_Command):
    NAME = "BladeCAM_Simulate"
    ICON = "Simulate"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_Simulate", "Simulate")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_Simulate",
        "Run the engine's repair check: gouge check, material-removal simulation and "
        "machine post (uses the nominal toolpaths when there are some) and show the result",
    )

    def run(self):
        doc = FreeCAD.ActiveDocument
        obj = _of_type(doc, features.Repair.TYPE)
        if obj is None:
            nominal, scan = _nominal(doc), _first(doc, "Points::Feature")
            if nominal is None or scan is None:
                raise WorkbenchInputError("simulate: import a nominal model and a scan first")
            prefs = preferences.load()
            obj = flow.repair(
                doc,
                nominal,
                scan,
                toolpaths=_of_type(doc, features.Toolpaths.TYPE),
                reconstruction=_of_type(doc, features.Reconstruction.TYPE),
                machine=prefs["Machine"],
                dialect=prefs["Dialect"],
                # the tool from the preferences; the scallop and finishing allowance are the
                # engine's repair defaults (the Scallop preference is the nominal toolpaths')
                tool_diameter_mm=prefs["ToolDiameter"],
            )
        FreeCAD.Console.PrintMessage(f"BladeCAM: simulation: {obj.Summary or '(no report)'}\n")
        if obj.SimulationImage and os.path.isfile(obj.SimulationImage):
            import ImageGui

            ImageGui.open(obj.SimulationImage)


class ExportGcode(_Command):
    NAME = "BladeCAM_ExportGcode"
    ICON = "ExportGcode"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_ExportGcode", "Export G-code")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_ExportGcode",
        "Post the selected Path objects with FreeCAD's post-processor (preference Post); "
        "a 3-axis repair gives one file per set-up",
    )

    def run(self):
        from PySide import QtGui as QtWidgets  # FreeCAD's shim: widgets are in QtGui

        doc = FreeCAD.ActiveDocument
        paths = [
            o
            for o in _selection("Path::Feature")
            if getattr(getattr(o, "Proxy", None), "Type", "").startswith("BladeCAM::")
            or not hasattr(o, "Proxy")
        ]
        if not paths:
            last = _of_type(doc, features.Repair.TYPE) or _of_type(doc, features.Transfer.TYPE)
            if last is None:
                raise WorkbenchInputError("export G-code: select a Path object first")
            paths = [last]
        name, _ = QtWidgets.QFileDialog.getSaveFileName(
            FreeCADGui.getMainWindow(), "Export G-code", "repair.ngc", "G-code (*.ngc *.nc *.tap)"
        )
        if not name:
            return
        post = str(preferences.load()["Post"])
        if len(paths) == 1 and list(getattr(paths[0], "SetupPaths", []) or []):
            # 3-axis repair: one file per set-up (the part is turned in between).
            for written in flow.export_setups(paths[0], name, post=post):
                FreeCAD.Console.PrintMessage(f"BladeCAM: wrote {written}\n")
        else:
            flow.export_gcode(paths, name, post=post)


class RunFlow(_Command):
    NAME = "BladeCAM_RunFlow"
    ICON = "RunFlow"
    MENU_TEXT = QT_TRANSLATE_NOOP("BladeCAM_RunFlow", "Repair flow...")
    TOOLTIP = QT_TRANSLATE_NOOP(
        "BladeCAM_RunFlow", "Whole repair flow from a nominal model and a scan, with its parameters"
    )
    NEEDS_DOC = False

    def run(self):
        from .taskpanel import FlowTaskPanel

        FreeCADGui.Control.showDialog(FlowTaskPanel(_doc()))


COMMANDS = [
    ImportNominal,
    ImportScan,
    Reconstruct,
    Deviation,
    Toolpaths,
    Transfer,
    Simulate,
    ExportGcode,
    RunFlow,
]
MENU = [c.NAME for c in COMMANDS]
TOOLBAR = [c.NAME for c in COMMANDS]


def register() -> list[str]:
    """Register every command with FreeCADGui (idempotent); return their names."""
    for cls in COMMANDS:
        FreeCADGui.addCommand(cls.NAME, cls())
    return [c.NAME for c in COMMANDS]
