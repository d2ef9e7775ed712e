"""``blade-cam --capabilities``: what this installation reads, writes and programs, as JSON.

The FreeCAD workbench and other front ends read this instead of keeping their own lists.
"""

from __future__ import annotations

import argparse
import json
import sys
from enum import Enum

from blade_cam import __version__

__all__ = ["CapabilitiesAction", "capabilities"]


def _names(values) -> list[str]:
    """Values of a tuple of strings or of an Enum class, as strings."""
    if isinstance(values, type) and issubclass(values, Enum):
        values = list(values)
    return [v.value if isinstance(v, Enum) else str(v) for v in values]


def capabilities() -> dict:
    """Formats in and out, machines, G-code dialects, strategies and the version.

    Returns
    -------
    dict
        JSON-ready: ``version``, ``formats`` (see :func:`blade_cam.io.formats.formats_table`),
        ``read`` / ``write`` (suffixes by kind), ``machines``, ``machine_kinds``,
        ``dialects``, ``strategies``, ``default_strategies``, ``repair_defaults``
        (``scallop_mm`` and ``finish_allowance_mm`` of ``blade-cam repair``).
    """
    from blade_cam.cam import machines
    from blade_cam.cam.repair import DEFAULT_STRATEGIES, STRATEGIES
    from blade_cam.io.formats import Kind, formats_table, read_suffixes, write_suffixes
    from blade_cam.tolerances import TOOLPATH

    kinds = getattr(machines, "MachineKind", None) or machines.KINDS
    dialects = getattr(machines, "Dialect", None) or machines.DIALECTS
    return {
        "version": __version__,
        "formats": formats_table(),
        "read": {k.value: list(read_suffixes(k)) for k in (Kind.MESH, Kind.POINTS)},
        "write": {k.value: list(write_suffixes(k)) for k in Kind},
        "machines": list(machines.builtin_machine_names()),
        "machine_kinds": _names(kinds),
        "dialects": _names(dialects),
        "strategies": _names(STRATEGIES),
        "default_strategies": _names(DEFAULT_STRATEGIES),
        "repair_defaults": {
            "scallop_mm": TOOLPATH.repair_scallop_mm,
            "finish_allowance_mm": TOOLPATH.finish_allowance_mm,
        },
    }


class CapabilitiesAction(argparse.Action):
    """``--capabilities``: print :func:`capabilities` as JSON and exit 0."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, **kw):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, **kw)

    def __call__(self, parser, namespace, values, option_string=None):  # noqa: D102
        sys.stdout.write(json.dumps(capabilities(), indent=2) + "\n")
        parser.exit(0)
