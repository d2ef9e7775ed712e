"""Validation of arrays at the public boundary."""

from __future__ import annotations

import numpy as np

from blade_cam.errors import BladeCamInputError


def as_points(points, *, name: str = "points", min_count: int = 1) -> np.ndarray:
    """Return ``points`` as a finite ``(k, 3)`` float64 array or raise.

    Parameters
    ----------
    points : array_like, (k, 3)
        Coordinates.
    name : str
        Name used in error messages (a file name or parameter name).
    min_count : int
        Fewest points accepted.

    Returns
    -------
    (k, 3) float64 ndarray

    Raises
    ------
    BladeCamInputError
        Wrong shape, non-finite values or too few points.
    """
    kind = getattr(points, "dtype", np.dtype(np.float64)).kind
    if kind in "cbmMVUS":  # complex, bool, dates, bytes, strings: not coordinates
        raise BladeCamInputError(
            f"{name}: expected (n, 3) real coordinates, got {points.dtype.name} values"
        )
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BladeCamInputError(f"{name}: expected (n, 3) numeric points ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (n, 3) points, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise BladeCamInputError(f"{name}: non-finite coordinate (NaN or inf) at point {bad}")
    if arr.shape[0] < min_count:
        raise BladeCamInputError(
            f"{name}: expected at least {min_count} points, got {arr.shape[0]}"
        )
    return np.ascontiguousarray(arr)


def as_mesh(vertices, faces, *, name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices, faces)`` as validated float64 / int64 arrays or raise.

    Parameters
    ----------
    vertices : array_like, (n, 3)
        Vertex coordinates.
    faces : array_like, (m, 3)
        Triangle vertex indices.
    name : str
        Name used in error messages.

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray

    Raises
    ------
    BladeCamInputError
        Wrong shapes, non-finite vertices, no faces, or indices out of range.
    """
    v = as_points(vertices, name=f"{name} vertices", min_count=3)
    try:
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise BladeCamInputError(f"{name}: expected (m, 3) integer faces ({exc})") from None
    if f.dtype.kind not in "iuf":
        raise BladeCamInputError(
            f"{name}: face indices must be integers, got {f.dtype.name} values"
        )
    if f.size == 0:
        raise BladeCamInputError(f"{name}: the mesh has no faces (expected a triangle surface)")
    if f.ndim != 2 or f.shape[1] != 3:
        raise BladeCamInputError(f"{name}: expected (m, 3) triangle faces, got shape {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if not (np.isfinite(f).all() and np.all(np.equal(np.mod(f, 1), 0))):
            raise BladeCamInputError(f"{name}: face indices must be integers")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise BladeCamInputError(
            f"{name}: face index out of range [0, {len(v) - 1}] (found {f.min()}..{f.max()})"
        )
    return v, np.ascontiguousarray(f)


def as_seed(seed, *, name: str = "seed") -> int:
    """Return ``seed`` as a non-negative ``int`` or raise.

    Parameters
    ----------
    seed : int
        Random seed; ``bool``, floats (even ``1.0``), strings and negatives are refused.
    name : str
        Parameter or option named in the message.

    Returns
    -------
    int

    Raises
    ------
    BladeCamInputError
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise BladeCamInputError(
            f"{name}: expected a non-negative integer, got {seed!r} ({type(seed).__name__})"
        )
    if not 0 <= int(seed) < 2**32:
        raise BladeCamInputError(f"{name}: expected a non-negative integer below 2**32, got {seed}")
    return int(seed)


def as_number_in_range(
    value, *, name: str, low: float, high: float, integer: bool = False, unit: str = ""
):
    """Return ``value`` if it is a finite number in ``[low, high]``, else raise.

    Parameters
    ----------
    value : float or int
        The number.
    name : str
        Parameter or option named in the message (``"--step-tolerance"``).
    low, high : float
        Accepted closed range.
    integer : bool
        Require an integer (``bool`` and floats refused).
    unit : str
        Unit printed after the range (``"mm"``).

    Returns
    -------
    float or int

    Raises
    ------
    BladeCamInputError
        Not a number, not finite, not an integer when one is required, or out of range.
    """
    kind = "an integer" if integer else "a number"
    rng = f"[{low:g}, {high:g}]{' ' + unit if unit else ''}"
    if isinstance(value, (bool, np.bool_)):
        raise BladeCamInputError(f"{name}: expected {kind} in {rng}, got {value!r}")
    if integer:
        if not isinstance(value, (int, np.integer)):
            raise BladeCamInputError(f"{name}: expected {kind} in {rng}, got {value!r}")
        value = int(value)
    else:
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise BladeCamInputError(f"{name}: expected {kind} in {rng}, got {value!r}") from None
    if not (np.isfinite(value) and low <= value <= high):
        raise BladeCamInputError(f"{name}: expected {kind} in {rng}, got {value:g}")
    return value
