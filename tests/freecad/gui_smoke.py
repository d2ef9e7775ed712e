"""FreeCAD GUI script (run as ``freecad gui_smoke.py`` under Xvfb): the workbench end to end.

Steps run from QTimer callbacks once the main window is up (a timer kept referenced at
module level does fire in FreeCAD 0.20.2): activate the workbench, list its menu, run the
repair flow through its task panel while counting event-loop ticks (the window must stay
live), take a screenshot with ImageMagick, then feed a bad scan and read the Report view.

Environment: BLADECAM_RESULT, BLADECAM_ENGINE (engine preference), BLADECAM_CASE (case
folder), BLADECAM_BAD_SCAN, BLADECAM_WORK, BLADECAM_SCREENSHOT (PNG paths, ``;``-separated).
"""

import os
import shutil
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402
import FreeCAD  # noqa: E402
import FreeCADGui  # noqa: E402
from _common import check  # noqa: E402
from PySide import QtCore  # noqa: E402
from PySide import QtGui as QtWidgets  # noqa: E402

_common.ensure_addon_on_path()
CASE = os.environ.get("BLADECAM_CASE", "")
WORK = os.environ.get("BLADECAM_WORK", "/tmp")
TICKS = {"n": 0}
_KEEP = []


def _tick():
    TICKS["n"] += 1


def _later(ms, func):
    timer = QtCore.QTimer()
    timer.setSingleShot(True)
    timer.timeout.connect(func)
    timer.start(ms)
    _KEEP.append(timer)


def _report_text() -> str:
    mw = FreeCADGui.getMainWindow()
    return "\n".join(w.toPlainText() for w in mw.findChildren(QtWidgets.QTextEdit))


def _grab_screen(path: str) -> None:
    """The whole virtual screen as a PNG: ImageMagick's ``import`` where installed, else Qt
    (inside the FreeCAD 1.0 chroot, which has no ImageMagick)."""
    if shutil.which("import"):
        subprocess.run(["import", "-window", "root", path], check=True, timeout=60)
        return
    screen = QtWidgets.QApplication.primaryScreen()
    if not screen.grabWindow(0).save(path, "PNG"):
        raise OSError(f"{path}: screenshot not written")


def _wait(ms):
    loop = QtCore.QEventLoop()
    QtCore.QTimer.singleShot(ms, loop.quit)
    loop.exec_()


def step_workbench():
    from BladeCAM import preferences

    mw = FreeCADGui.getMainWindow()
    mw.showMaximized()
    # Scallop 0.1 mm (default 0.01): the toolbar's nominal toolpaths on the tiny case are
    # ~100k moves at the default, ~10x fewer at this one (engine, convert and Path time).
    preferences.save(
        {"EnginePath": os.environ.get("BLADECAM_ENGINE", ""), "OutputFolder": WORK, "Scallop": 0.1}
    )
    # The Path/CAM workbench warns (a modal box) about a unit schema without minutes.
    for group in ("Mod/Path", "Mod/CAM"):
        FreeCAD.ParamGet(f"User parameter:BaseApp/Preferences/{group}").SetBool(
            "WarningSuppressVelocity", True
        )
    for dock in mw.findChildren(QtWidgets.QDockWidget):
        if dock.objectName() in ("Report view", "Combo View"):
            dock.show()

    @check("version")
    def _version():
        return [str(v) for v in FreeCAD.Version()[:3]]

    @check("workbench")
    def _workbench():
        FreeCADGui.activateWorkbench("BladeCAMWorkbench")
        active = FreeCADGui.activeWorkbench().name()
        menus = {}
        for action in mw.menuBar().actions():
            if action.menu() is not None:
                menus[action.text().replace("&", "")] = [
                    a.text().replace("&", "") for a in action.menu().actions() if a.text()
                ]
        toolbars = [t.windowTitle() for t in mw.findChildren(QtWidgets.QToolBar) if t.isVisible()]
        commands = sorted(c for c in FreeCADGui.listCommands() if c.startswith("BladeCAM_"))
        return {
            "active": active,
            "menu": menus.get("BladeCAM", []),
            "toolbars": toolbars,
            "commands": commands,
            "workbenches": sorted(FreeCADGui.listWorkbenches()),
        }

    _later(200, step_flow)


def step_flow():
    from BladeCAM import taskpanel

    for widget in FreeCADGui.getMainWindow().findChildren(QtWidgets.QTextEdit):
        if "Report" in widget.objectName() or "Report" in type(widget).__name__:
            widget.clear()  # start-up noise (Addon Manager warnings) off the picture

    @check("flow")
    def _flow():
        doc = FreeCAD.newDocument("BladeRepair")
        panel = taskpanel.FlowTaskPanel(doc)
        FreeCADGui.Control.showDialog(panel)
        panel.nominal.setText(os.path.join(CASE, "nominal.ply"))
        panel.scan.setText(os.path.join(CASE, "scan.ply"))
        # the panel starts at the engine's repair scallop (fine); coarse here for speed
        panel.scallop.setValue(0.1)
        panel.machine.setEditText(os.environ.get("BLADECAM_MACHINE", "generic-5axis-ac-trt"))
        panel.gouge.setChecked(os.environ.get("BLADECAM_GOUGE_CHECK", "1") == "1")
        ticker = QtCore.QTimer()
        ticker.timeout.connect(_tick)
        ticker.start(100)
        TICKS["n"] = 0
        texts = {}
        run = panel.run

        def run_and_read():  # the panel's widgets are gone once accept() closes it
            objs = run()
            texts.update(status=panel.status.text(), hint=panel.hint.text())
            return objs

        panel.run = run_and_read
        accepted = panel.accept()
        ticker.stop()
        objs = {o.Name: o.TypeId for o in doc.Objects}
        repair = doc.getObject("RepairToolpath")
        return {
            "accepted": accepted,
            "ticks_during_run": TICKS["n"],
            "objects": objs,
            "moves": repair.Moves if repair else 0,
            "dialog_closed": FreeCADGui.Control.activeDialog() is False,
            "status": texts.get("status", ""),
            "hint": texts.get("hint", ""),
        }

    _later(300, step_screenshot)


def step_screenshot():
    @check("screenshot")
    def _screenshot():
        view = FreeCADGui.ActiveDocument.ActiveView
        view.viewIsometric()
        FreeCADGui.SendMsgToActiveView("ViewFit")
        FreeCADGui.Selection.clearSelection()
        mw = FreeCADGui.getMainWindow()
        report = [
            d for d in mw.findChildren(QtWidgets.QDockWidget) if d.objectName() == "Report view"
        ]
        if report:
            mw.resizeDocks(report, [170], QtCore.Qt.Vertical)
        _wait(300)
        FreeCADGui.SendMsgToActiveView("ViewFit")
        view.zoomIn()
        _wait(1500)
        written = []
        for path in filter(None, os.environ.get("BLADECAM_SCREENSHOT", "").split(";")):
            _grab_screen(path)
            written.append(path)
        return {"written": written}

    _later(100, step_command)


def step_command():
    @check("command")
    def _command():
        # A toolbar command end to end: nominal toolpaths on the selected nominal mesh.
        doc = FreeCAD.ActiveDocument
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Selection.addSelection(doc.getObject("Nominal"))
        active = FreeCADGui.Command.get("BladeCAM_Toolpaths").isActive()
        FreeCADGui.runCommand("BladeCAM_Toolpaths")
        made = doc.getObject("NominalToolpaths")
        # Deviation-style vertex colours switch the mesh view to per-vertex colouring.
        from BladeCAM import colours

        deformed = doc.getObject("Deformed")
        n = deformed.Mesh.CountPoints
        colours.apply_vertex_colours(deformed, [i / n for i in range(n)])
        return {
            "coloring": bool(getattr(deformed.ViewObject, "Coloring", False)),
            "was_active": bool(active),
            "made": made is not None,
            "moves": made.Moves if made is not None else 0,
            "undo": list(doc.UndoNames),
        }

    _later(100, step_cam)


def _cam_command(base: str) -> str:
    """FreeCAD's CAM command name: ``CAM_<base>`` (1.x) or ``Path_<base>`` (0.20)."""
    known = FreeCADGui.listCommands()
    return next((f"{p}_{base}" for p in ("CAM", "Path") if f"{p}_{base}" in known), "")


def step_cam():
    @check("cam")
    def _cam():
        # The repair is a Path Job: FreeCAD's Post, Simulator and Sanity are active on it,
        # and the Simulator opens.
        doc = FreeCAD.ActiveDocument
        job = next(o for o in doc.Objects if o.Name.startswith("Job"))
        names = FreeCADGui.listWorkbenches()
        cam_wb = "CAMWorkbench" if "CAMWorkbench" in names else "PathWorkbench"
        FreeCADGui.activateWorkbench(cam_wb)
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Selection.addSelection(job)
        active = {}
        for base in ("Post", "Simulator", "Sanity"):
            name = _cam_command(base)
            active[base] = bool(name) and bool(FreeCADGui.Command.get(name).isActive())
        FreeCADGui.runCommand(_cam_command("Simulator"))
        _wait(1500)
        dialog = FreeCADGui.Control.activeDialog()
        written = []
        for path in filter(None, os.environ.get("BLADECAM_SIM_SCREENSHOT", "").split(";")):
            _grab_screen(path)
            written.append(path)
        if dialog:
            FreeCADGui.Control.closeDialog()
        FreeCADGui.activateWorkbench("BladeCAMWorkbench")
        return {
            "job": job.Label,
            "children": [o.Name for o in job.ViewObject.claimChildren()],
            "tracebacks": _report_text().count("Traceback"),
            "parts": [job.Operations.Name, job.Model.Name, job.Stock.Name, job.Tools.Name],
            "active": active,
            "simulator_dialog": bool(dialog),
            "written": written,
        }

    _later(100, step_bad_input)


def step_bad_input():
    from BladeCAM import commands, flow

    @check("bad_input")
    def _bad_input():
        doc = FreeCAD.ActiveDocument
        before = sorted(o.Name for o in doc.Objects)
        undo_before = list(doc.UndoNames)
        messages = []
        for nominal, scan in (
            (os.path.join(CASE, "nominal.ply"), os.path.join(WORK, "no_such_scan.ply")),
            (os.path.join(CASE, "nominal.ply"), os.environ["BLADECAM_BAD_SCAN"]),
        ):
            try:
                flow.run_flow(doc, nominal, scan, machine="generic-5axis-ac-trt")
            except Exception as exc:  # what the GUI command does with it
                commands.report_failure(exc)
                messages.append(str(exc))
            else:
                messages.append("")
        # A malformed scan (a truncated PLY) is refused by blade_cam's reader: no crash.
        try:
            flow.import_scan(doc, os.environ["BLADECAM_MALFORMED_SCAN"])
            messages.append("")
        except Exception as exc:
            commands.report_failure(exc)
            messages.append(str(exc))
        # A GUI command used wrongly (nothing selected): its message goes to the Report view.
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.runCommand("BladeCAM_Deviation")
        messages.append("deviation: select the model and then the reference mesh")
        QtWidgets.QApplication.processEvents()
        TICKS["n"] = 0
        ticker = QtCore.QTimer()
        ticker.timeout.connect(_tick)
        ticker.start(20)
        _wait(500)
        ticker.stop()
        report = _report_text()
        return {
            "messages": messages,
            "in_report_view": [bool(m) and m in report for m in messages],
            "unchanged": before == sorted(o.Name for o in doc.Objects),
            "undo_unchanged": undo_before == list(doc.UndoNames),
            "ticks_after": TICKS["n"],
        }

    _later(100, step_quit)


def step_quit():
    for name in list(FreeCAD.listDocuments()):
        FreeCAD.closeDocument(name)
    _common.RESULTS["done"] = {"ok": True, "value": True}
    _common.write()
    FreeCADGui.getMainWindow().close()
    QtWidgets.QApplication.quit()


def _watchdog():
    _common.RESULTS["watchdog"] = {"ok": False, "error": "timed out", "traceback": "timed out"}
    _common.write()
    os._exit(3)


_later(1000, step_workbench)
_watchdog_timer = QtCore.QTimer()
_watchdog_timer.setSingleShot(True)
_watchdog_timer.timeout.connect(_watchdog)
_watchdog_timer.start(int(float(os.environ.get("BLADECAM_GUI_TIMEOUT_S", "900")) * 1000))
