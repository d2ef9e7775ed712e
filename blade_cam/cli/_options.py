"""Checks the subcommands share: option value types with ranges and output locations.

Everything here runs before any work starts, so that a bad option or an output that cannot
be written costs the user nothing and leaves nothing behind.
"""

from __future__ import annotations

import argparse

from blade_cam.errors import BladeCamInputError
from blade_cam.io.validation import as_number_in_range, as_seed

#: Mesh formats ``write_mesh`` writes.
MESH_SUFFIXES = (".ply", ".obj", ".stl")
#: G-code suffixes posted by ``transfer`` (CLDATA otherwise).
GCODE_SUFFIXES = (".ngc", ".nc", ".gcode", ".tap")
#: CLDATA suffixes.
CLDATA_SUFFIXES = (".cl", ".cls", ".apt")


def _argparse_type(check, label: str):
    def parse(text: str):
        try:
            return check(text)
        except BladeCamInputError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1]) from None

    parse.__name__ = label  # argparse names the type in "invalid <name> value"
    return parse


def number_in(low: float, high: float, *, unit: str = "", name: str = "value"):
    """An argparse ``type`` accepting a finite float in ``[low, high]``."""

    def check(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = text
        return as_number_in_range(value, name=name, low=low, high=high, unit=unit)

    return _argparse_type(check, "number")


def integer_in(low: int, high: int, *, name: str = "value"):
    """An argparse ``type`` accepting an integer in ``[low, high]``."""

    def check(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            value = text
        return as_number_in_range(value, name=name, low=low, high=high, integer=True)

    return _argparse_type(check, "integer")


def seed_type(text: str) -> int:
    """An argparse ``type`` for ``--seed``: a non-negative integer."""
    try:
        value = int(text, 10)
    except ValueError:
        value = text
    try:
        return as_seed(value, name="--seed")
    except BladeCamInputError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1]) from None


seed_type.__name__ = "seed"


def add_seed_argument(p: argparse.ArgumentParser, *, help: str) -> None:
    """Add ``--seed`` (non-negative integer, default 0)."""
    p.add_argument("--seed", type=seed_type, default=0, metavar="N", help=help)


def check_scallop(scallop_mm: float | None, tool) -> None:
    """Refuse a ``--scallop`` that is not below the tool radius (naming both options)."""
    if scallop_mm is not None and not scallop_mm < tool.radius_mm:
        raise BladeCamInputError(
            f"--scallop: expected a height below the tool radius {tool.radius_mm:g} mm "
            f"(--tool-diameter {tool.diameter_mm:g}), got {scallop_mm:g}"
        )


def check_tool_fits_blade(tool, vertices, *, nominal: str) -> None:
    """Refuse a ball larger than the blade allows (``CLI.tool_to_blade_fraction``).

    Parameters
    ----------
    tool : BallEndMill
    vertices : (n, 3) float
        Nominal vertices.
    nominal : str
        Nominal file named in the message.
    """
    import numpy as np

    from blade_cam.tolerances import CLI

    extents = np.sort(np.ptp(np.asarray(vertices), axis=0))
    extent = float(extents[1])
    limit = CLI.tool_to_blade_fraction * extent
    if tool.diameter_mm > limit:
        units = (
            f"; {nominal} is only {extents[2]:.3g} mm long: is it in metres or inches? "
            "blade_cam reads millimetres"
            if extents[2] < CLI.smallest_blade_mm
            else ""
        )
        raise BladeCamInputError(
            f"--tool-diameter: {tool.diameter_mm:g} mm is too large for {nominal} (expected "
            f"at most {limit:.3g} mm, {CLI.tool_to_blade_fraction:g} x its chord-wise extent "
            f"{extent:.3g} mm){units}"
        )


def check_outputs_apart(outputs: dict, inputs: dict) -> None:
    """Refuse an output that is one of the inputs or another output (same file).

    Parameters
    ----------
    outputs, inputs : dict of str to path or None
        Option or argument name -> path (``None`` entries are ignored).
    """
    from pathlib import Path

    def key(p):
        return Path(p).resolve()

    seen: dict = {}
    for name, p in inputs.items():
        if p is not None:
            seen.setdefault(key(p), name)
    for name, p in outputs.items():
        if p is None:
            continue
        other = seen.get(key(p))
        if other is not None:
            raise BladeCamInputError(f"{name} {p}: is also {other}; choose another file")
        seen[key(p)] = name
