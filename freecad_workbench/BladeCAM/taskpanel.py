"""Task panel of the whole repair flow: files, tool, machine, output folder.

After a run the panel lists what the engine wrote: one program, or on a 3-axis machine one
line per set-up (its words, G-code and CLDATA files, move count).
"""

from __future__ import annotations

import FreeCADGui
from PySide import QtGui as QtWidgets  # FreeCAD's shim: widgets are in QtGui

from . import flow, jobs, preferences, runners
from .importers import mesh_suffixes, point_suffixes

__all__ = ["FlowTaskPanel", "MACHINES", "machine_hint", "result_text"]

_FILE_FIELD_WIDTH_PX = 320
MACHINES = ["generic-5axis-ac-trt", "generic-4axis-a", "generic-3axis"]
_HINTS = {
    "generic-3axis": "3-axis: two set-ups, one G-code each (set-up 2: the part turned "
    "180 deg about the span axis)",
    "generic-4axis-a": "4-axis: one set-up, one G-code (repair.ngc)",
    "generic-5axis-ac-trt": "5-axis: one set-up, one G-code (repair.ngc)",
}


def _machines() -> list[str]:
    """The engine's machines (``--capabilities``), the workbench's three first."""
    try:
        from .importers import capabilities

        known = list(capabilities().get("machines") or [])
    except (jobs.EngineError, OSError):
        known = []
    return MACHINES + [m for m in known if m not in MACHINES]


def machine_hint(machine: str) -> str:
    """What the engine writes for a machine name ("" for a machine file: not known here)."""
    return _HINTS.get(machine.strip(), "")


def result_text(repair_obj) -> str:
    """The panel's summary of a finished run: moves and the set-ups or the one G-code."""
    import os

    lines = list(getattr(repair_obj, "Setups", []) or [])
    if not lines:
        gcode = os.path.basename(repair_obj.GcodeFile) if repair_obj.GcodeFile else "(none)"
        return f"done: {repair_obj.Moves} moves, G-code {gcode}"
    return "\n".join([f"done: {repair_obj.Moves} moves in {len(lines)} set-ups", *lines])


class FlowTaskPanel:
    """Parameters of :func:`flow.run_flow`; OK runs it, errors keep the panel open."""

    def __init__(self, doc):
        self.doc = doc
        prefs = preferences.load()
        self.form = QtWidgets.QWidget()
        self.form.setWindowTitle("BladeCAM repair flow")
        layout = QtWidgets.QFormLayout(self.form)
        self.nominal = self._file_row(layout, "Nominal model", mesh_suffixes())
        self.scan = self._file_row(layout, "Scan points", point_suffixes())
        self.tool = QtWidgets.QDoubleSpinBox()
        self.tool.setRange(0.1, 50.0)
        self.tool.setDecimals(3)
        self.tool.setSuffix(" mm")
        self.tool.setValue(float(prefs["ToolDiameter"]))
        self.tool.setToolTip("Ball-end mill diameter")
        layout.addRow("Tool diameter", self.tool)
        defaults = runners.repair_defaults()
        self.scallop = self._length_box(
            float(defaults.get("scallop_mm", prefs["Scallop"])),
            (0.0001, 1.0),
            "Scallop height of the finishing and tip passes (the engine's repair default)",
        )
        layout.addRow("Scallop", self.scallop)
        self.allowance = self._length_box(
            float(defaults.get("finish_allowance_mm", 0.0)),
            (0.0, 1.0),
            "Stock the finishing and tip passes leave on the deformed model (the engine's "
            "repair default): trades the model's uncertainty between gouge and material left",
        )
        layout.addRow("Finishing allowance", self.allowance)
        self.machine = QtWidgets.QComboBox()
        self.machine.setEditable(True)
        self.machine.addItems(_machines())
        self.machine.setEditText(str(prefs["Machine"]) or MACHINES[0])
        self.machine.setToolTip("Machine name or machine JSON file for blade-cam --machine")
        layout.addRow("Machine", self.machine)
        self.hint = QtWidgets.QLabel(machine_hint(self.machine.currentText()))
        self.hint.setWordWrap(True)
        self.machine.editTextChanged.connect(lambda text: self.hint.setText(machine_hint(text)))
        layout.addRow("", self.hint)
        self.dialect = QtWidgets.QComboBox()
        self.dialect.addItems(["linuxcnc", "fanuc"])
        self.dialect.setCurrentText(str(prefs["Dialect"]))
        layout.addRow("Dialect", self.dialect)
        self.gouge = QtWidgets.QCheckBox("Gouge check")
        self.gouge.setChecked(True)
        self.gouge.setToolTip("Refuse a program whose ball would cut below the target surface")
        layout.addRow("", self.gouge)
        self.output = QtWidgets.QLineEdit(str(prefs["OutputFolder"]))
        self.output.setPlaceholderText("next to the document")
        layout.addRow("Output folder", self.output)
        self.status = QtWidgets.QLabel("")
        self.status.setWordWrap(True)
        layout.addRow(self.status)

    def _file_row(self, layout, label, suffixes):
        row = QtWidgets.QWidget()
        box = QtWidgets.QHBoxLayout(row)
        box.setContentsMargins(0, 0, 0, 0)
        edit = QtWidgets.QLineEdit()
        edit.setMinimumWidth(_FILE_FIELD_WIDTH_PX)  # a path, not six characters
        edit.setSizePolicy(QtWidgets.QSizePolicy.Expanding, QtWidgets.QSizePolicy.Fixed)
        button = QtWidgets.QPushButton("...")
        pattern = " ".join(f"*{s}" for s in suffixes)

        def browse():
            name, _ = QtWidgets.QFileDialog.getOpenFileName(
                self.form, label, "", f"{label} ({pattern});;All files (*)"
            )
            if name:
                edit.setText(name)

        button.clicked.connect(browse)
        box.addWidget(edit)
        box.addWidget(button)
        layout.addRow(label, row)
        return edit

    @staticmethod
    def _length_box(value: float, limits: tuple[float, float], tip: str):
        """A spin box of millimetres with four decimals."""
        box = QtWidgets.QDoubleSpinBox()
        box.setRange(*limits)
        box.setDecimals(4)
        box.setSuffix(" mm")
        box.setValue(value)
        box.setToolTip(tip)
        return box

    def parameters(self) -> dict:
        """The values in the panel, as :func:`flow.run_flow` keywords."""
        return {
            "tool_diameter_mm": self.tool.value(),
            "scallop_mm": self.scallop.value(),
            "finish_allowance_mm": self.allowance.value(),
            "machine": self.machine.currentText().strip(),
            "dialect": self.dialect.currentText(),
            "output_folder": self.output.text().strip(),
            "gouge_check": self.gouge.isChecked(),
        }

    def run(self) -> dict | None:
        """Run the flow with the panel's values; None (and a Report line) on failure."""
        self.status.setText("running the engine...")
        try:
            objs = flow.run_flow(
                self.doc,
                self.nominal.text().strip(),
                self.scan.text().strip(),
                **self.parameters(),
            )
        except (jobs.EngineError, flow.WorkbenchInputError, ValueError, OSError) as exc:
            jobs.report_failure(exc)
            self.status.setText(str(exc))
            return None
        self.status.setText(result_text(objs["repair"]))
        return objs

    def accept(self):
        if jobs.busy():
            return False
        if self.run() is None:
            return False  # keep the panel open to fix the input
        FreeCADGui.Control.closeDialog()
        return True

    def reject(self):
        if jobs.busy():  # Cancel while the engine runs stops it; the panel stays open
            jobs.request_cancel()
            self.status.setText("cancelling the engine run...")
            return False
        FreeCADGui.Control.closeDialog()
        return True

    def getStandardButtons(self):
        buttons = QtWidgets.QDialogButtonBox.Ok | QtWidgets.QDialogButtonBox.Cancel
        try:
            return int(buttons)  # FreeCAD 0.20 (PySide2) takes the flags as an int
        except TypeError:  # PySide6 (FreeCAD 1.1): an enum.Flag, no int(); taken as it is
            return buttons
