"""Per-vertex deviation values to mesh vertex colours (display only, pure Python ramp)."""

from __future__ import annotations

import math

__all__ = ["apply_vertex_colours", "colour_ramp", "find_vertex_values"]

#: Report keys searched (depth first) for one value per vertex.
VERTEX_KEYS = (
    "vertex_error_mm",
    "vertex_deviation_mm",
    "surface_deviation_mm",
    "per_vertex_mm",
    "per_vertex",
    "deviation_mm",
)


def colour_ramp(values, *, vmax: float | None = None) -> list[tuple[float, float, float]]:
    """Map ``|value|`` to blue (0) → green → red (``vmax``), a list of RGB in [0, 1].

    Parameters
    ----------
    values : sequence of float
        One value per vertex (mm).
    vmax : float, optional
        Value shown red; default the largest finite ``|value|``.

    Raises
    ------
    ValueError
        ``vmax`` not positive.
    """
    mags = [abs(float(v)) if math.isfinite(float(v)) else 0.0 for v in values]
    if vmax is None:
        vmax = max(mags, default=0.0) or 1.0
    if not vmax > 0.0:
        raise ValueError(f"vmax: expected a positive value, got {vmax!r}")
    out = []
    for m in mags:
        t = min(1.0, m / vmax)
        if t < 0.5:
            s = t / 0.5
            out.append((0.0, s, 1.0 - s))
        else:
            s = (t - 0.5) / 0.5
            out.append((s, 1.0 - s, 0.0))
    return out


def find_vertex_values(report, count: int):
    """First list of ``count`` numbers under a :data:`VERTEX_KEYS` key, else None."""
    if isinstance(report, dict):
        for key in VERTEX_KEYS:
            value = report.get(key)
            if isinstance(value, list) and len(value) == count and count > 0:
                if all(isinstance(v, (int, float)) for v in value):
                    return [float(v) for v in value]
        for value in report.values():
            found = find_vertex_values(value, count)
            if found is not None:
                return found
    return None


def apply_vertex_colours(mesh_obj, values, *, vmax: float | None = None) -> None:
    """Store colours in a ``VertexColors`` property and switch the view to per-vertex."""
    if len(values) != mesh_obj.Mesh.CountPoints:
        raise ValueError(
            f"values: expected {mesh_obj.Mesh.CountPoints} (one per vertex), got {len(values)}"
        )
    if "VertexColors" not in mesh_obj.PropertiesList:
        mesh_obj.addProperty(
            "App::PropertyColorList", "VertexColors", "BladeCAM", "deviation colour per vertex"
        )
    mesh_obj.VertexColors = colour_ramp(values, vmax=vmax)
    view = getattr(mesh_obj, "ViewObject", None)
    if view is not None and hasattr(view, "Coloring"):
        view.Coloring = True
