"""JSON reading and writing that understands numpy values."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from blade_cam.errors import BladeCamInputError, BladeCamInternalError
from blade_cam.io.atomic import write_text_atomic


def _plain(obj: Any, where: str) -> Any:
    """``obj`` with numpy values converted; raises on a non-finite number at ``where``."""
    if isinstance(obj, dict):
        return {k: _plain(v, f"{where}.{k}" if where else str(k)) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            i = int(np.flatnonzero(~np.isfinite(obj.ravel()))[0])
            _refuse(where, f"element {i} of an array", obj.ravel()[i])
        return obj.tolist()
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        if not np.isfinite(obj):
            _refuse(where, "value", obj)
        return float(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON (at {where or 'top level'})")


def _refuse(where: str, what: str, value) -> None:
    raise BladeCamInternalError(
        f"internal error: refusing to write a non-finite number ({value}) as the {what} "
        f"'{where or 'top level'}' of a JSON document"
    )


def to_json_text(obj: Any) -> str:
    """Serialise ``obj`` (numpy arrays and scalars allowed) to indented JSON text.

    Raises
    ------
    BladeCamInternalError
        A NaN or infinity anywhere in ``obj``, naming its field (``"simulation.gouge_mm"``).
    """
    return json.dumps(_plain(obj, ""), indent=2, allow_nan=False) + "\n"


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

    Raises
    ------
    BladeCamInternalError
        A NaN or infinity in ``obj`` (nothing is written).
    """
    try:
        text = to_json_text(obj)
    except BladeCamInternalError as exc:
        raise BladeCamInternalError(f"{path}: {exc}") from None
    return write_text_atomic(path, text)


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file, raising :class:`BladeCamInputError` naming the file on failure."""
    p = Path(path)
    if not p.is_file():
        raise BladeCamInputError(f"{p}: file not found")
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BladeCamInputError(f"{p}: not valid JSON ({exc})") from None
