"""Colour-map picture of a per-vertex deviation on a blade (paper, Fig. 9).

Rendered off-screen with matplotlib's Agg canvas (no display, no pyplot state): two
orthographic views of the blade from ``+thickness`` and ``-thickness`` of its blade frame,
span vertical, triangles drawn back to front (painter's algorithm) and coloured by the mean
of their vertex values, with one colour bar.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import BladeFrame, estimate_blade_frame, face_normals
from blade_cam.io import as_mesh, atomic_output


def _view_basis(
    V: np.ndarray, F: np.ndarray, frame: BladeFrame | None
) -> tuple[np.ndarray, np.ndarray]:
    """Origin and columns (right, up, towards viewer) of the first view.

    With a blade frame the origin is on the stacking axis at the root level, so the
    picture's axes read chord position and height above the root.
    """
    if frame is None:
        try:
            frame = estimate_blade_frame(V, F)
        except ValueError:  # BladeCamInputError or a numerical failure: not blade-like
            frame = None
    if frame is not None:
        origin = frame.origin + frame.root_level * frame.span_axis
        return origin, np.column_stack([frame.chord_axis, frame.span_axis, -frame.thickness_axis])
    centre = V.mean(axis=0)
    X = V - centre
    _, vecs = np.linalg.eigh(X.T @ X)
    up, right = vecs[:, 2], vecs[:, 1]
    return centre, np.column_stack([right, up, np.cross(right, up)])


def render_deviation_png(
    path: str | os.PathLike,
    V: np.ndarray,
    F: np.ndarray,
    values: np.ndarray,
    *,
    title: str,
    unit: str = "mm",
    vmax: float | None = None,
    frame: BladeFrame | None = None,
    signed: bool | None = None,
    dpi: int = 120,
) -> Path:
    """Write a PNG of ``values`` as a colour map on the blade, seen from both sides.

    Parameters
    ----------
    path : path-like
        Destination ``.png`` (written atomically).
    V : (n, 3) float
        Vertices.
    F : (m, 3) int
        Triangles.
    values : (n,) float
        Per-vertex value (e.g. deviation in mm).
    title : str
        Figure title.
    unit : str, optional
        Unit shown on the colour bar.
    vmax : float, optional
        Upper end of the colour scale (``|values|`` maximum by default); the scale is
        ``[-vmax, vmax]`` for signed values, ``[0, vmax]`` otherwise.
    frame : BladeFrame, optional
        Blade frame giving the view directions; estimated from the mesh if omitted (a
        principal-axes view when the mesh is not blade-like).
    signed : bool, optional
        Use a diverging colour map centred on 0; by default when ``values`` has negatives.
    dpi : int, optional
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    out = Path(path)
    if out.suffix.lower() != ".png":
        raise BladeCamInputError(f"{out}: expected a .png file name")
    V, F = as_mesh(V, F, name="mesh")
    if len(F) == 0:
        raise BladeCamInputError("F: expected at least one triangle to draw, got 0")
    vals = np.asarray(values, dtype=np.float64)
    if vals.shape != (len(V),):
        raise BladeCamInputError(f"values: expected shape ({len(V)},), got {vals.shape}")
    if not np.all(np.isfinite(vals)):
        raise BladeCamInputError("values: contain NaN or inf")
    if signed is None:
        signed = bool(np.any(vals < 0))
    top = float(np.max(np.abs(vals))) if vmax is None else float(vmax)
    if not np.isfinite(top) or top < 0:
        raise BladeCamInputError(f"vmax: expected a non-negative finite value, got {vmax}")
    if top == 0:
        top = 1e-3
    norm = Normalize(vmin=-top if signed else 0.0, vmax=top)
    cmap = "RdBu_r" if signed else "turbo"

    origin, basis = _view_basis(V, F, frame)
    X = V - origin
    face_vals = vals[F].mean(axis=1)
    normals = face_normals(V, F)

    fig = Figure(figsize=(10, 6.5), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    collection = None
    for ax, side, label in zip(
        axes, (1.0, -1.0), ("view from -thickness", "view from +thickness"), strict=True
    ):
        right = basis[:, 0] * side
        up = basis[:, 1]
        towards = basis[:, 2] * side
        uv = np.c_[X @ right, X @ up]
        depth = X[F].mean(axis=1) @ towards
        visible = normals @ towards > -1e-9
        order = np.flatnonzero(visible)[np.argsort(depth[visible])]  # far to near
        collection = PolyCollection(
            uv[F[order]],
            array=face_vals[order],
            cmap=cmap,
            norm=norm,
            edgecolors="face",
            linewidths=0.2,
        )
        ax.add_collection(collection)
        ax.set_xlim(uv[:, 0].min(), uv[:, 0].max())
        ax.set_ylim(uv[:, 1].min(), uv[:, 1].max())
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("chord (mm)")
        ax.set_ylabel("span (mm)")
    fig.suptitle(title)
    cbar = fig.colorbar(collection, ax=list(axes), shrink=0.85)
    cbar.set_label(unit)
    with atomic_output(out) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    return out
