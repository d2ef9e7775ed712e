"""The ``blade-cam`` command line: one subcommand per module ``cmd_<name>.py``."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence

from blade_cam import __version__
from blade_cam.cli.capabilities import CapabilitiesAction
from blade_cam.errors import BladeCamError

#: Set to 1 to get the traceback of an unexpected error instead of the one-line message.
DEBUG_ENV = "BLADECAM_DEBUG"

#: Subcommand modules in the order they appear in ``--help``.
COMMAND_MODULES = (
    "make_case",
    "compare",
    "reconstruct",
    "toolpaths",
    "transfer",
    "repair",
    "batch",
    "demo",
    "convert",
)


class _OneLineErrorParser(argparse.ArgumentParser):
    """Argument parser whose usage errors are one line (and exit code 2)."""

    def error(self, message: str):  # noqa: D102 - argparse API
        # Every message begins "blade-cam: error:", also for a subcommand's options.
        self.exit(2, f"blade-cam: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand registered."""
    parser = _OneLineErrorParser(
        prog="blade-cam",
        description="Adaptive repair CAM for aero-engine blades: build the deformed blade "
        "from its nominal model and a scan, transfer and clip toolpaths, post G-code.",
    )
    parser.add_argument("--version", action="version", version=f"blade-cam {__version__}")
    parser.add_argument(
        "--capabilities",
        action=CapabilitiesAction,
        help="print the formats, machines, dialects, strategies and version as JSON and exit",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"blade_cam.cli.cmd_{name}")
        module.register(subparsers)
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``atomic_output`` block cleans up."""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise _Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _fail(message: str, code: int) -> int:
    text = message.splitlines()[0] if message.strip() else "unknown error"
    with contextlib.suppress(OSError, ValueError):
        print(f"blade-cam: error: {text}", file=sys.stderr, flush=True)
    return code


def _silence_stdout() -> None:
    """After a broken pipe (``blade-cam ... | head``): drop the rest of the output."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code.

    0 success; 2 bad input, an output that cannot be written, or a refused result (one line
    ``blade-cam: error: ...`` on stderr, nothing left behind); 1 an unexpected internal
    error (one line; the traceback with ``BLADECAM_DEBUG=1``); 130 interrupted (Ctrl-C),
    143 terminated (SIGTERM); 141 the reader of the output went away (broken pipe).
    """
    if argv is not None and any("\x00" in str(a) for a in argv):  # in-process callers only
        return _fail("an argument holds a NUL character (not a valid file name or value)", 2)
    parser = build_parser()
    try:  # --help and --version print here
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            sys.stdout.flush()
            return 2
    except BrokenPipeError:
        _silence_stdout()
        return 141
    run = getattr(args, "run", None)
    if run is None:
        run = importlib.import_module(f"blade_cam.cli.cmd_{args.command.replace('-', '_')}").run
    try:
        with _sigterm_as_interrupt(), warnings.catch_warnings():
            if os.environ.get(DEBUG_ENV) != "1":  # one line for the user, not numpy's noise
                warnings.simplefilter("ignore", RuntimeWarning)
            code = int(run(args) or 0)
            sys.stdout.flush()
        return code
    except BladeCamError as exc:
        return _fail(str(exc) or type(exc).__name__, 2)
    except _Terminated:
        with contextlib.suppress(OSError, ValueError):
            print("blade-cam: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        with contextlib.suppress(OSError, ValueError):
            print("blade-cam: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        _silence_stdout()
        return 141
    except MemoryError:
        return _fail("out of memory (try a smaller scan or mesh)", 2)
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return _fail(f"{where}{exc.strerror or exc}", 2)
    except Exception as exc:  # a bug: one line for the user, the traceback on request
        if os.environ.get(DEBUG_ENV) == "1":
            raise
        return _fail(
            f"internal error ({type(exc).__name__}: {exc}); please report it, with "
            f"{DEBUG_ENV}=1 for the traceback",
            1,
        )


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
