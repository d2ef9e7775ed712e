"""Run blade_cam, the engine, from FreeCAD.

Pure Python (no FreeCAD import). The workbench holds no geometry algorithm: every step is a
``blade-cam`` CLI call. Two ways to run it:

- ``subprocess`` (default): the ``blade-cam`` console script, or a Python interpreter of an
  environment where blade_cam is installed, run as a child process. FreeCAD's own Python
  (Debian 3.11, numpy 1.24) need not have scipy, trimesh or cadquery.
- ``inprocess``: ``blade_cam.cli.main.main(argv)`` in a worker thread of FreeCAD's
  interpreter, used only when blade_cam and scipy import there.

Either way the caller's thread keeps calling ``pump()`` (e.g. ``QApplication.processEvents``
and a progress bar) so the window never freezes, and a failed run raises :class:`EngineError`
carrying the CLI's own ``blade-cam: error: ...`` line.
"""

from __future__ import annotations

import contextlib
import io
import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "Engine",
    "EngineError",
    "EngineResult",
    "find_engine",
    "inprocess_available",
    "run_engine",
]

#: Prefix of the one-line message the CLI prints for every BladeCamError (exit code 2).
ERROR_PREFIX = "blade-cam: error:"
_MAIN_SNIPPET = "import sys; from blade_cam.cli.main import main; sys.exit(main(sys.argv[1:]))"
_PROGRESS = re.compile(r"(?:\[|\b)(\d+)\s*/\s*(\d+)(?:\]|\b)|(\d+(?:\.\d+)?)\s*%")


class EngineError(RuntimeError):
    """The engine is missing or a run failed; ``str()`` is the message to show the user.

    Parameters
    ----------
    message : str
        The CLI's ``blade-cam: error: ...`` line when there is one.
    returncode : int or None
        Exit status of the run (None when it could not start).
    output : str
        Everything the run printed.
    """

    def __init__(self, message: str, *, returncode: int | None = None, output: str = ""):
        super().__init__(message)
        self.returncode = returncode
        self.output = output


@dataclass(frozen=True)
class Engine:
    """How to start blade_cam.

    Parameters
    ----------
    mode : {"subprocess", "inprocess"}
        Child process or worker thread in FreeCAD's interpreter.
    argv : tuple of str
        Command prefix for ``subprocess`` (e.g. ``("/venv/bin/blade-cam",)``); empty for
        ``inprocess``.
    description : str
        Where the engine was found, for the Report view.
    """

    mode: str
    argv: tuple[str, ...] = ()
    description: str = ""


@dataclass(frozen=True)
class EngineResult:
    """A successful run: its exit code (0), output lines and wall time (s)."""

    returncode: int
    lines: list[str] = field(default_factory=list)
    seconds: float = 0.0


def inprocess_available() -> bool:
    """True when blade_cam's CLI and scipy import in this interpreter."""
    try:
        import scipy  # noqa: F401

        import blade_cam.cli.main  # noqa: F401
    except Exception:  # any import failure means: not usable here
        return False
    return True


def _argv_for(path: Path) -> tuple[str, ...] | None:
    """Command prefix for a user-given engine path (venv dir, interpreter or script)."""
    if path.is_dir():
        for script in (path / "bin" / "blade-cam", path / "Scripts" / "blade-cam.exe"):
            if script.is_file():
                return (str(script),)
        for python in (path / "bin" / "python", path / "Scripts" / "python.exe"):
            if python.is_file():
                return (str(python), "-c", _MAIN_SNIPPET)
        return None
    if path.is_file():
        if path.name.startswith("python"):
            return (str(path), "-c", _MAIN_SNIPPET)
        return (str(path),)
    return None


def _addon_project_root() -> Path:
    """The repository holding this addon when it is a checkout (or a symlink to one)."""
    return Path(__file__).resolve().parent.parent.parent


def find_engine(*, mode: str = "auto", path: str = "") -> Engine:
    """Locate the engine.

    Parameters
    ----------
    mode : {"auto", "subprocess", "inprocess"}
        ``auto`` prefers a subprocess engine and falls back to in-process.
    path : str
        User preference: a virtual environment folder, its Python interpreter or a
        ``blade-cam`` executable. Empty: the project's ``.venv`` next to this addon, then
        ``blade-cam`` on PATH.

    Returns
    -------
    Engine

    Raises
    ------
    EngineError
        Unknown mode, a preference path that is not an engine, or no engine found.
    """
    if mode not in ("auto", "subprocess", "inprocess"):
        raise EngineError(
            f"engine mode: expected 'auto', 'subprocess' or 'inprocess', got {mode!r}"
        )
    if mode == "inprocess":
        if not inprocess_available():
            raise EngineError(
                "engine mode 'inprocess': blade_cam or scipy does not import in FreeCAD's "
                f"Python ({sys.executable}); set the engine to a Python environment instead"
            )
        return Engine("inprocess", (), f"in-process ({sys.executable})")
    if path:
        argv = _argv_for(Path(path).expanduser())
        if argv is None:
            raise EngineError(
                f"engine path {path!r}: expected a virtual environment folder, its Python "
                "interpreter or a blade-cam executable"
            )
        return Engine("subprocess", argv, f"preference: {path}")
    root = _addon_project_root()
    for venv in (root / ".venv", root / "venv"):
        argv = _argv_for(venv)
        if argv is not None:
            return Engine("subprocess", argv, f"project environment {venv}")
    on_path = shutil.which("blade-cam")
    if on_path:
        return Engine("subprocess", (on_path,), f"PATH: {on_path}")
    if mode == "auto" and inprocess_available():
        return Engine("inprocess", (), f"in-process ({sys.executable})")
    raise EngineError(
        "blade_cam engine not found: set Preferences > BladeCAM > engine to a Python "
        "environment with blade_cam installed (a venv folder, its python, or blade-cam)"
    )


def _clean_env() -> dict[str, str]:
    env = dict(os.environ)
    # FreeCAD's interpreter settings must not leak into the engine's Python.
    for key in ("PYTHONHOME", "PYTHONPATH", "PYTHONSTARTUP", "PYTHONNOUSERSITE"):
        env.pop(key, None)
    env.setdefault("MPLBACKEND", "Agg")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def parse_progress(line: str) -> float | None:
    """Fraction in [0, 1] from a progress line ("[3/7] ...", "42 %"), else None."""
    match = _PROGRESS.search(line)
    if not match:
        return None
    if match.group(3) is not None:
        return max(0.0, min(1.0, float(match.group(3)) / 100.0))
    done, total = int(match.group(1)), int(match.group(2))
    if total <= 0 or done > total:
        return None
    return done / total


def _error_from(lines: list[str], returncode: int | None, args: list[str]) -> EngineError:
    output = "\n".join(lines)
    for line in reversed(lines):
        if ERROR_PREFIX in line:
            return EngineError(
                line[line.index(ERROR_PREFIX) :].strip(), returncode=returncode, output=output
            )
    tail = "; ".join(line for line in lines[-3:] if line.strip())
    command = args[0] if args else "blade-cam"
    return EngineError(
        f"{ERROR_PREFIX} '{command}' failed with exit code {returncode}"
        + (f": {tail}" if tail else ""),
        returncode=returncode,
        output=output,
    )


def _run_inprocess(args: list[str], sink) -> int:
    from blade_cam.cli.main import main

    class _Lines(io.TextIOBase):
        def __init__(self):
            self.buffer_text = ""

        def write(self, text):
            self.buffer_text += text
            while "\n" in self.buffer_text:
                line, self.buffer_text = self.buffer_text.split("\n", 1)
                sink(line)
            return len(text)

    stream = _Lines()
    with contextlib.redirect_stdout(stream), contextlib.redirect_stderr(stream):
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if stream.buffer_text:
        sink(stream.buffer_text)
    return int(code or 0)


def run_engine(
    engine: Engine,
    args: list[str],
    *,
    on_line=None,
    on_progress=None,
    pump=None,
    cancelled=None,
    timeout_s: float | None = None,
    poll_s: float = 0.05,
) -> EngineResult:
    """Run one blade-cam subcommand and wait, pumping the caller's event loop.

    Parameters
    ----------
    engine : Engine
        From :func:`find_engine`.
    args : list of str
        Subcommand and its arguments, e.g. ``["reconstruct", nominal, scan, "-o", out]``.
    on_line : callable(str), optional
        Called with each output line (in the caller's thread).
    on_progress : callable(float), optional
        Called with a fraction in [0, 1] when a line carries progress.
    pump : callable(), optional
        Called every ``poll_s`` while waiting (process GUI events, advance a busy bar).
    cancelled : callable() -> bool, optional
        When it returns True the run is stopped and :class:`EngineError` raised.
    timeout_s : float, optional
        Stop the run after this many seconds.
    poll_s : float
        Polling interval (s).

    Returns
    -------
    EngineResult

    Raises
    ------
    EngineError
        The engine could not start, returned non-zero (message: its ``blade-cam: error:``
        line), was cancelled or timed out.
    """
    args = [str(a) for a in args]
    lines: list[str] = []
    pending: queue.Queue = queue.Queue()
    start = time.monotonic()
    done = threading.Event()
    result: dict[str, object] = {}

    def drain() -> None:
        while True:
            try:
                line = pending.get_nowait()
            except queue.Empty:
                return
            lines.append(line)
            if on_line is not None:
                on_line(line)
            if on_progress is not None:
                fraction = parse_progress(line)
                if fraction is not None:
                    on_progress(fraction)

    process = None
    if engine.mode == "inprocess":

        def work() -> None:
            try:
                result["code"] = _run_inprocess(args, pending.put)
            except BaseException as exc:  # report any crash as a failed run
                pending.put(f"{ERROR_PREFIX} {type(exc).__name__}: {exc}")
                result["code"] = 1
            finally:
                done.set()

        threading.Thread(target=work, name="blade-cam", daemon=True).start()
    else:
        try:
            process = subprocess.Popen(
                [*engine.argv, *args],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=_clean_env(),
                text=True,
                encoding="utf-8",
                errors="replace",
                bufsize=1,
            )
        except OSError as exc:
            raise EngineError(
                f"{ERROR_PREFIX} cannot start the engine {engine.argv[0]!r}: {exc.strerror}"
            ) from None

        def read() -> None:
            with process.stdout:
                for line in process.stdout:
                    pending.put(line.rstrip("\n"))
            result["code"] = process.wait()
            done.set()

        threading.Thread(target=read, name="blade-cam-reader", daemon=True).start()

    stop_reason = ""
    while not done.wait(poll_s):
        drain()
        if pump is not None:
            pump()
        if cancelled is not None and cancelled():
            stop_reason = "cancelled by the user"
        elif timeout_s is not None and time.monotonic() - start > timeout_s:
            stop_reason = f"timed out after {timeout_s:g} s"
        if stop_reason:
            if process is not None:
                process.terminate()
                try:
                    process.wait(5)
                except subprocess.TimeoutExpired:
                    process.kill()
                done.wait(5)
                drain()
                raise EngineError(
                    f"{ERROR_PREFIX} {args[0] if args else 'run'} {stop_reason}",
                    returncode=process.returncode,
                    output="\n".join(lines),
                )
            # A worker thread cannot be killed: report and let it finish in the background.
            raise EngineError(
                f"{ERROR_PREFIX} {args[0] if args else 'run'} {stop_reason} "
                "(the in-process run continues in the background)",
                output="\n".join(lines),
            )
    drain()
    code = int(result.get("code", 1))
    if code != 0:
        raise _error_from(lines, code, args)
    return EngineResult(code, lines, time.monotonic() - start)
