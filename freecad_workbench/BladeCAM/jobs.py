"""Run an engine step from FreeCAD with feedback: Report view, progress bar, live window.

The GUI stays responsive because :func:`blade_cam` pumps Qt events while the engine runs in
a child process (or worker thread); ``FreeCAD.Base.ProgressIndicator`` shows a busy bar and
Esc on it cancels the run.
"""

from __future__ import annotations

import FreeCAD

from . import engine as _engine
from . import preferences

__all__ = [
    "HISTORY",
    "EngineError",
    "blade_cam",
    "busy",
    "current_engine",
    "log_error",
    "report_failure",
    "request_cancel",
]

EngineError = _engine.EngineError
_BUSY = {"running": False, "cancel": False}
#: Subcommand of every engine run of this session, in order (diagnostics, tests).
HISTORY: list[str] = []


def request_cancel() -> None:
    """Ask the engine run in progress to stop (a task panel's Cancel); no-op when idle."""
    if _BUSY["running"]:
        _BUSY["cancel"] = True


def busy() -> bool:
    """True while an engine run is in progress (commands grey out)."""
    return _BUSY["running"]


def current_engine() -> _engine.Engine:
    """The engine chosen by the preferences (see :func:`engine.find_engine`)."""
    prefs = preferences.load()
    return _engine.find_engine(mode=str(prefs["EngineMode"]), path=str(prefs["EnginePath"]))


def log_error(message: str) -> None:
    """Print an error in the Report view (one line, as the CLI prints it)."""
    text = str(message).strip()
    FreeCAD.Console.PrintError(text + "\n")


def report_failure(exc: BaseException) -> None:
    """Show an error in the Report view the way the CLI prints it."""
    text = str(exc).strip() or type(exc).__name__
    if not text.startswith(("blade-cam: error:", "BladeCAM: error:")):
        text = f"BladeCAM: error: {text}"
    log_error(text)


def _gui_pump():
    if not FreeCAD.GuiUp:
        return None
    from PySide import QtGui as QtWidgets  # FreeCAD's shim: widgets are in QtGui

    app = QtWidgets.QApplication.instance()
    if app is None:
        return None
    return app.processEvents


def _status_bar():
    if not FreeCAD.GuiUp:
        return None
    import FreeCADGui

    window = FreeCADGui.getMainWindow()
    return window.statusBar() if window is not None else None


def blade_cam(args: list[str], *, label: str) -> _engine.EngineResult:
    """Run ``blade-cam ARGS`` with a progress bar; raise :class:`EngineError` on failure.

    Parameters
    ----------
    args : list of str
        Subcommand and arguments.
    label : str
        Text shown in the progress bar and the Report view.

    Returns
    -------
    EngineResult
    """
    if _BUSY["running"]:
        raise EngineError("blade-cam: error: another BladeCAM run is still in progress")
    engine = current_engine()
    prefs = preferences.load()
    FreeCAD.Console.PrintMessage(f"BladeCAM: {label} ({engine.description})\n")
    FreeCAD.Console.PrintLog("BladeCAM: blade-cam " + " ".join(str(a) for a in args) + "\n")
    process_events = _gui_pump()
    bar = FreeCAD.Base.ProgressIndicator() if FreeCAD.GuiUp else None
    state = {"cancel": False}

    def pump() -> None:
        if bar is not None:
            try:
                bar.next(True)
            except Exception:  # Esc on the progress bar raises FreeCADAbort
                state["cancel"] = True
        if process_events is not None:
            process_events()

    status = _status_bar()

    def on_line(line: str) -> None:
        FreeCAD.Console.PrintLog(f"blade-cam: {line}\n")
        if status is not None and line.strip():
            status.showMessage(f"BladeCAM {label}: {line.strip()}")

    _BUSY["running"] = True
    _BUSY["cancel"] = False
    HISTORY.append(str(args[0]) if args else "")
    if bar is not None:
        bar.start(f"BladeCAM: {label}...", 0)
    try:
        result = _engine.run_engine(
            engine,
            args,
            on_line=on_line,
            pump=pump,
            cancelled=lambda: state["cancel"] or _BUSY["cancel"],
            timeout_s=float(prefs["TimeoutSeconds"]) or None,
        )
    finally:
        _BUSY["running"] = False
        if bar is not None:
            bar.stop()
    FreeCAD.Console.PrintMessage(f"BladeCAM: {label} done in {result.seconds:.1f} s\n")
    return result
