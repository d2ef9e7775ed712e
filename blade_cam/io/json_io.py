"""JSON reading and writing that understands numpy values."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.io.atomic import write_text_atomic


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def to_json_text(obj: Any) -> str:
    """Serialise ``obj`` (numpy arrays and scalars allowed) to indented JSON text."""
    return json.dumps(obj, indent=2, default=_default, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as JSON atomically.

    Parameters
    ----------
    path : path-like
        Destination.
    obj : any
        JSON-compatible data; numpy arrays and scalars are converted.

    Returns
    -------
    pathlib.Path
    """
    return write_text_atomic(path, to_json_text(obj))


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file, raising :class:`BladeCamInputError` naming the file on failure."""
    p = Path(path)
    if not p.is_file():
        raise BladeCamInputError(f"{p}: file not found")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BladeCamInputError(f"{p}: not valid JSON ({exc})") from None
