"""The ``blade-cam`` command line: one subcommand per module ``cmd_<name>.py``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from blade_cam import __version__
from blade_cam.cli.capabilities import CapabilitiesAction
from blade_cam.errors import BladeCamError

#: Subcommand modules in the order they appear in ``--help``.
COMMAND_MODULES = (
    "make_case",
    "compare",
    "reconstruct",
    "toolpaths",
    "transfer",
    "repair",
    "demo",
    "convert",
)


class _OneLineErrorParser(argparse.ArgumentParser):
    """Argument parser whose usage errors are one line (and exit code 2)."""

    def error(self, message: str):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code (0 ok, 2 bad input or failure)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    run = getattr(args, "run", None)
    if run is None:
        run = importlib.import_module(f"blade_cam.cli.cmd_{args.command.replace('-', '_')}").run
    try:
        return int(run(args) or 0)
    except BladeCamError as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"blade-cam: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blade-cam: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
