"""Deviation of a blade model from a reference blade (paper, Table 1 and Fig. 9).

Two measures per model vertex:

- *vertex error* ``|model_i - reference_i|``: defined because the model keeps the reference's
  mesh topology (the point of the method: the reconstructed blade is the nominal mesh moved);
- *surface deviation*: distance from the model vertex to the closest point of the reference
  surface (exact point-triangle distance), optionally signed (positive outside).

Both are summarised (max, mean, RMS) over the whole blade and per region
(:data:`blade_cam.regions.REGION_NAMES` and ``"damaged"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry import MeshQuery
from blade_cam.io import as_mesh, as_points
from blade_cam.regions import REGION_NAMES, region_masks
from blade_cam.tolerances import INSPECTION

#: Name of the whole-blade entry in the per-region statistics.
ALL = "all"
#: Name of the damaged-region entry.
DAMAGED = "damaged"


@dataclass(frozen=True)
class ErrorStats:
    """Summary of non-negative errors over a set of vertices (mm).

    Attributes
    ----------
    max_mm, mean_mm, rms_mm : float
        Of the absolute values; NaN when ``count`` is 0.
    count : int
        Number of vertices summarised.
    """

    max_mm: float
    mean_mm: float
    rms_mm: float
    count: int

    @staticmethod
    def of(values: np.ndarray) -> ErrorStats:
        """Statistics of ``|values|``.

        Parameters
        ----------
        values : (k,) float

        Returns
        -------
        ErrorStats
        """
        a = np.abs(np.asarray(values, dtype=np.float64))
        if a.size == 0:
            return ErrorStats(float("nan"), float("nan"), float("nan"), 0)
        return ErrorStats(
            max_mm=float(a.max()),
            mean_mm=float(a.mean()),
            rms_mm=float(np.sqrt(np.mean(a**2))),
            count=int(a.size),
        )

    def to_dict(self) -> dict:
        """Plain-dict form (NaN as None, for JSON)."""
        return {
            "max_mm": _json_float(self.max_mm),
            "mean_mm": _json_float(self.mean_mm),
            "rms_mm": _json_float(self.rms_mm),
            "count": self.count,
        }


def _json_float(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


@dataclass(frozen=True)
class DeviationReport:
    """Deviation of a model from a reference blade.

    Attributes
    ----------
    vertex_error : (n,) float
        ``|model_i - reference_i|`` in mm.
    surface_deviation : (n,) float
        Distance (mm) from each model vertex to the reference surface; signed (negative
        inside the reference) when ``signed`` is True.
    signed : bool
        Whether ``surface_deviation`` is signed.
    vertex_stats : dict of str to ErrorStats
        Statistics of ``vertex_error`` for ``"all"``, each region present and ``"damaged"``.
    surface_stats : dict of str to ErrorStats
        Same for ``|surface_deviation|``.
    """

    vertex_error: np.ndarray
    surface_deviation: np.ndarray
    signed: bool
    vertex_stats: dict[str, ErrorStats] = field(default_factory=dict)
    surface_stats: dict[str, ErrorStats] = field(default_factory=dict)

    @property
    def max_error_mm(self) -> float:
        """Largest vertex error over the blade (paper, Table 1)."""
        return self.vertex_stats[ALL].max_mm

    @property
    def mean_error_mm(self) -> float:
        """Average vertex error over the blade (paper, Table 1)."""
        return self.vertex_stats[ALL].mean_mm

    def as_table(self, name: str = "Model", *, regions: bool = True) -> str:
        """Text table in the style of the paper's Table 1, one column for this model.

        Parameters
        ----------
        name : str, optional
            Column title.
        regions : bool, optional
            Append the per-region block.

        Returns
        -------
        str
        """
        return comparison_table({name: self}, regions=regions)

    def to_dict(self) -> dict:
        """Summary as plain data (no per-vertex arrays), for JSON reports."""
        return {
            "signed_surface_deviation": self.signed,
            "n_vertices": int(len(self.vertex_error)),
            "max_error_mm": _json_float(self.max_error_mm),
            "mean_error_mm": _json_float(self.mean_error_mm),
            "vertex_error": {k: v.to_dict() for k, v in self.vertex_stats.items()},
            "surface_deviation": {k: v.to_dict() for k, v in self.surface_stats.items()},
        }


def _region_sets(
    n: int, labels: np.ndarray | None, damaged: np.ndarray | None
) -> dict[str, np.ndarray]:
    sets: dict[str, np.ndarray] = {ALL: np.ones(n, dtype=bool)}
    if labels is not None:
        lab = np.asarray(labels)
        if lab.shape != (n,):
            raise BladeCamInputError(f"labels: expected shape ({n},), got {lab.shape}")
        if not np.issubdtype(lab.dtype, np.integer):
            raise BladeCamInputError(f"labels: expected integer Region values, got {lab.dtype}")
        valid = [int(r) for r in REGION_NAMES]
        unknown = np.setdiff1d(np.unique(lab), [-1, *valid])
        if unknown.size:
            raise BladeCamInputError(
                f"labels: unknown region values {unknown.tolist()}, expected {valid} "
                "(or -1 for unlabelled)"
            )
        for name, mask in region_masks(lab).items():
            if mask.any():
                sets[name] = mask
    if damaged is not None:
        dmg = np.asarray(damaged)
        if dmg.shape != (n,):
            raise BladeCamInputError(f"damaged: expected shape ({n},), got {dmg.shape}")
        if dmg.dtype != bool:
            raise BladeCamInputError(f"damaged: expected a boolean mask, got {dmg.dtype}")
        if dmg.any():
            sets[DAMAGED] = dmg
    return sets


def deviation_report(
    model_V: np.ndarray,
    reference_V: np.ndarray,
    reference_F: np.ndarray,
    *,
    labels: np.ndarray | None = None,
    damaged: np.ndarray | None = None,
    signed: bool = False,
    query: MeshQuery | None = None,
) -> DeviationReport:
    """Compare a model blade with a reference blade of the same mesh topology.

    Parameters
    ----------
    model_V : (n, 3) float
        Model vertices (e.g. the reconstructed or the nominal blade), in the reference's
        frame.
    reference_V : (n, 3) float
        Reference vertices (e.g. the true deformed blade), same vertex order.
    reference_F : (m, 3) int
        Faces of the reference (and of the model).
    labels : (n,) int, optional
        :class:`blade_cam.regions.Region` per vertex (``-1``: unlabelled), for per-region
        statistics.
    damaged : (n,) bool, optional
        Damaged-region mask, for a ``"damaged"`` entry.
    signed : bool, optional
        Sign the surface deviation (negative inside the reference).
    query : MeshQuery, optional
        A prebuilt query on ``(reference_V, reference_F)`` to reuse.

    Returns
    -------
    DeviationReport

    Raises
    ------
    BladeCamInputError
        If the vertex counts differ (the model must keep the reference topology), or on
        malformed arrays or masks.
    """
    model = as_points(model_V, name="model_V")
    ref_V, ref_F = as_mesh(reference_V, reference_F, name="reference")
    if len(model) != len(ref_V):
        raise BladeCamInputError(
            f"model_V: expected the reference's topology ({len(ref_V)} vertices), "
            f"got {len(model)} vertices"
        )
    if len(ref_F) == 0:
        raise BladeCamInputError("reference_F: expected at least one triangle, got 0")
    sets = _region_sets(len(model), labels, damaged)
    vertex_error = np.linalg.norm(model - ref_V, axis=1)
    if query is None:
        query = MeshQuery(ref_V, ref_F)
    surface = query.closest(model, signed=signed).distance
    # Round-off of exact zeros (a vertex on the surface) to a clean zero.
    surface = np.where(np.abs(surface) < INSPECTION.zero_deviation_mm, 0.0, surface)
    return DeviationReport(
        vertex_error=vertex_error,
        surface_deviation=surface,
        signed=signed,
        vertex_stats={k: ErrorStats.of(vertex_error[m]) for k, m in sets.items()},
        surface_stats={k: ErrorStats.of(surface[m]) for k, m in sets.items()},
    )


def _format(x: float, digits: int) -> str:
    return "-" if not np.isfinite(x) else f"{x:.{digits}f}"


def comparison_table(
    reports: Mapping[str, DeviationReport], *, regions: bool = True, digits: int = 3
) -> str:
    """Text table comparing models, as in the paper's Table 1.

    Rows "Max error (mm)" and "Average error (mm)" are the vertex errors of the paper; the
    surface deviation (max, mean, RMS) follows, then, if ``regions``, max / mean vertex
    error per region.

    Parameters
    ----------
    reports : mapping of str to DeviationReport
        Column title → report, e.g. ``{"Nominal model": r0, "Constructed deformed model":
        r1}``.
    regions : bool, optional
        Append per-region rows.
    digits : int, optional
        Decimals.

    Returns
    -------
    str
    """
    if not reports:
        raise BladeCamInputError("reports: expected at least one report")
    names = list(reports)
    rows: list[tuple[str, list[str]]] = []

    def add(title: str, pick) -> None:
        rows.append((title, [pick(reports[n]) for n in names]))

    add("Max error (mm)", lambda r: _format(r.vertex_stats[ALL].max_mm, digits))
    add("Average error (mm)", lambda r: _format(r.vertex_stats[ALL].mean_mm, digits))
    add("RMS error (mm)", lambda r: _format(r.vertex_stats[ALL].rms_mm, digits))
    add("Max surface deviation (mm)", lambda r: _format(r.surface_stats[ALL].max_mm, digits))
    add(
        "Average surface deviation (mm)",
        lambda r: _format(r.surface_stats[ALL].mean_mm, digits),
    )
    if regions:
        region_names = [REGION_NAMES[r] for r in REGION_NAMES] + [DAMAGED]
        for region in region_names:
            if not any(region in r.vertex_stats for r in reports.values()):
                continue
            for label, attr in (("max", "max_mm"), ("average", "mean_mm")):

                def pick(r, region=region, attr=attr):
                    stats = r.vertex_stats.get(region)
                    return "-" if stats is None else _format(getattr(stats, attr), digits)

                add(f"{region} {label} error (mm)", pick)
    width0 = max(len(t) for t, _ in rows)
    widths = [max(len(n), *(len(v[i]) for _, v in rows)) for i, n in enumerate(names)]
    header = " " * width0 + "  " + "  ".join(n.rjust(w) for n, w in zip(names, widths, strict=True))
    lines = [header]
    for title, vals in rows:
        cells = "  ".join(v.rjust(w) for v, w in zip(vals, widths, strict=True))
        lines.append(title.ljust(width0) + "  " + cells)
    return "\n".join(lines)


def labels_from_case(doc: Mapping, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex labels and damaged mask from a case.json document.

    The document has ``"labels": {"damaged": [...], "LE": [...], "TE": [...], "SF": [...],
    "PF": [...], "platform": [...], "tip": [...]}`` (vertex index lists, as written by
    :func:`blade_cam.synth.case.write_case`).

    Parameters
    ----------
    doc : mapping
        Parsed case.json.
    n : int
        Number of vertices of the mesh the labels belong to.

    Returns
    -------
    labels : (n,) int8
        Region per vertex, ``-1`` where no region lists the vertex.
    damaged : (n,) bool
    """
    block = doc.get("labels") if isinstance(doc, Mapping) else None
    if not isinstance(block, Mapping):
        raise BladeCamInputError("case.json: expected a 'labels' object with index lists")
    labels = np.full(n, -1, dtype=np.int8)
    damaged = np.zeros(n, dtype=bool)
    for key, values in block.items():
        idx = np.asarray(values, dtype=np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise BladeCamInputError(
                f"case.json: labels[{key!r}] refers to vertex {int(idx.max())}, "
                f"but the mesh has {n} vertices"
            )
        if key == DAMAGED:
            damaged[idx] = True
            continue
        region = next((r for r, name in REGION_NAMES.items() if name == key), None)
        if region is None:
            raise BladeCamInputError(
                f"case.json: unknown label {key!r}, expected one of "
                f"{[*REGION_NAMES.values(), DAMAGED]}"
            )
        labels[idx] = int(region)
    return labels, damaged
