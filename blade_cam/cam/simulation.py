"""Machining simulation of a ball-end program on a triangulated part, without a CAM kernel.

Su et al. (Section 4.3) verified their paths in a commercial simulator (CutRight). Here the
surface is represented by samples (the target's vertices, optionally after midpoint
subdivision). At a sample ``x`` with outward unit normal ``n`` the material before cutting
spans the ray ``x + s n`` up to ``s = h_top`` (the deposited surface along the normal, or a
uniform stock). Every feed move is swept by ball centres ``c_j`` dense along it; ball ``j``
occupies the interval ``s ∈ [s_lo, s_hi]`` of the ray where ``|x + s n − c_j| < r``. The
machined surface along the ray is the lowest ``s_lo`` of the balls whose interval meets
``[0, h_top]`` (a ball reaching the ray below the target only counts when it also crosses
the target level, so balls on the far side of a thin blade are ignored). The remaining
material height is ``min(h_top, s*)``: positive is stock left (scallop, uncut deposit),
negative a gouge. Candidate balls are found with a KD-tree over the centres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.cam.gouge import sample_segments
from blade_cam.cam.program import ClProgram, Motion
from blade_cam.cam.tools import BallEndMill
from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import edges, vertex_normals
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.tolerances import TOOLPATH

__all__ = ["AirCutReport", "SimulationReport", "air_cut", "ball_centres", "simulate"]

#: A ball within this fraction of r above a sample has passed over it (scallop exclusion).
_PASS_OVER = 0.25
#: Largest number of (sample, ball) pairs evaluated at once.
_PAIR_CHUNK = 4_000_000


@dataclass(frozen=True, eq=False)
class SimulationReport:
    """Result of :func:`simulate` (lengths in mm).

    Attributes
    ----------
    sample_vertices : (q, 3) float
        Sample points on the target (its vertices, or those of its subdivision).
    sample_faces : (p, 3) int
        Triangles over the samples (for plotting).
    remaining : (q,) float
        Material left above the target along the normal after machining (negative: gouge).
    initial : (q,) float
        Material before machining (deposit or stock height).
    cut : (q,) bool
        Samples the ball reached.
    region : (q,) bool
        Samples of the intended machining region (``region_mask``, else ``cut``).
    scallop_mm : float or None
        Largest material left on cut region samples at least ``edge_exclusion_mm`` from any
        sample the tool never passed over (no ball within ``r / 4`` above the sample or its
        deposit); ``None`` if there is no such sample.
    max_remaining_mm : float
        Largest material left anywhere in the region.
    uncut_deposit_mm : float
        Largest initial deposit on samples the tool never reached (0 if none).
    gouge_mm : float
        Largest depth cut below the target (>= 0).
    gouge_truth_mm : float or None
        Largest depth cut below the true surface, when ``truth_V`` was given.
    truth_rms_mm : float or None
        RMS of (machined surface − true surface) over the cut samples of the region, when
        ``truth_V`` was given.
    interface_step_mm : float
        Largest jump of the machined surface across a mesh edge joining a cut sample to an
        uncut one (the step between the machined patch and the untouched surface).
    n_centres : int
        Ball positions swept.
    """

    sample_vertices: np.ndarray
    sample_faces: np.ndarray
    remaining: np.ndarray
    initial: np.ndarray
    cut: np.ndarray
    region: np.ndarray
    scallop_mm: float | None
    max_remaining_mm: float
    uncut_deposit_mm: float
    gouge_mm: float
    gouge_truth_mm: float | None
    truth_rms_mm: float | None
    interface_step_mm: float
    n_centres: int

    def to_dict(self) -> dict:
        """Scalar results as a plain dict."""
        return {
            "scallop_mm": self.scallop_mm,
            "max_remaining_mm": self.max_remaining_mm,
            "uncut_deposit_mm": self.uncut_deposit_mm,
            "gouge_mm": self.gouge_mm,
            "gouge_truth_mm": self.gouge_truth_mm,
            "truth_rms_mm": self.truth_rms_mm,
            "interface_step_mm": self.interface_step_mm,
            "n_centres": self.n_centres,
            "n_samples": int(len(self.remaining)),
            "n_cut": int(self.cut.sum()),
        }


def ball_centres(program: ClProgram, *, step_mm: float) -> np.ndarray:
    """Ball centres swept by the feed moves, at most ``step_mm`` apart.

    Parameters
    ----------
    program : ClProgram
    step_mm : float

    Returns
    -------
    (c, 3) float
    """
    r = program.tool.radius_mm
    tip, axis, motion = program.tip, program.axis, program.motion
    if len(tip) == 0:
        return np.zeros((0, 3))
    centre = tip + r * axis
    feed = np.flatnonzero(motion[1:] == Motion.FEED) + 1
    pts = [centre[motion == Motion.FEED]]
    if feed.size:
        c0, c1 = centre[feed - 1], centre[feed]
        n = np.maximum(1, np.ceil(np.linalg.norm(c1 - c0, axis=1) / step_mm).astype(np.int64))
        seg = np.repeat(np.arange(feed.size), n)
        first = np.r_[0, np.cumsum(n)[:-1]]
        u = (np.arange(int(n.sum())) - np.repeat(first, n)) / np.repeat(n, n)
        # Blend the axis too, so that a move turning the tool sweeps the right centres.
        a = (1 - u)[:, None] * axis[feed - 1][seg] + u[:, None] * axis[feed][seg]
        a /= np.maximum(np.linalg.norm(a, axis=1), 1e-12)[:, None]
        t = tip[feed - 1][seg] + u[:, None] * (tip[feed][seg] - tip[feed - 1][seg])
        pts.append(t + r * a)
    return np.concatenate(pts)


def _subdivided(V, F, attrs: dict[str, np.ndarray], levels: int):
    if levels == 0:
        return V, F, attrs
    from trimesh.remesh import subdivide

    names = list(attrs)
    for _ in range(levels):
        V, F, out = subdivide(V, F, vertex_attributes={k: attrs[k] for k in names})
        attrs = {k: np.asarray(out[k], dtype=np.float64) for k in names}
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64), attrs


def _cut_heights(x, n, top, centres, r, tree) -> tuple[np.ndarray, np.ndarray]:
    """Lowest ball entry s* along each ray x + s n meeting [0, top] (inf if none)."""
    q = len(x)
    best = np.full(q, np.inf)
    if len(centres) == 0 or q == 0:
        return best, np.zeros(q, dtype=bool)
    mid_all = x + 0.5 * top[:, None] * n
    rad_all = r + 0.5 * top + 1e-9
    counts_all = tree.query_ball_point(mid_all, rad_all, return_length=True)
    bounds = np.searchsorted(
        np.cumsum(counts_all), np.arange(1, 1 + counts_all.sum() // _PAIR_CHUNK) * _PAIR_CHUNK
    )
    cuts = np.unique(np.r_[0, bounds, q])
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        xs, ns, ts = x[a:b], n[a:b], top[a:b]
        lists = tree.query_ball_point(mid_all[a:b], rad_all[a:b])
        counts = counts_all[a:b]
        if counts.sum() == 0:
            continue
        si = np.repeat(np.arange(b - a), counts)
        ci = np.fromiter((i for v in lists for i in v), dtype=np.int64, count=int(counts.sum()))
        d = centres[ci] - xs[si]
        cn = np.einsum("ij,ij->i", d, ns[si])
        w2 = np.einsum("ij,ij->i", d, d) - cn * cn
        ok = w2 < r * r
        half = np.sqrt(np.maximum(r * r - w2, 0.0))
        lo = cn - half
        hi = cn + half
        ok &= (hi >= 0.0) & (lo <= ts[si])
        if not np.any(ok):
            continue
        vals = np.full(b - a, np.inf)
        np.minimum.at(vals, si[ok], lo[ok])
        best[a:b] = vals
    return best, np.isfinite(best)


def simulate(
    program: ClProgram,
    target_V: np.ndarray,
    F: np.ndarray,
    tool: BallEndMill | None = None,
    *,
    deposited_V: np.ndarray | None = None,
    truth_V: np.ndarray | None = None,
    region_mask: np.ndarray | None = None,
    stock_mm: float | None = None,
    step_fraction: float = TOOLPATH.simulation_step_fraction,
    subdivide: int = 0,
    edge_exclusion_mm: float | None = None,
    png_path: str | os.PathLike | None = None,
) -> SimulationReport:
    """Simulate a ball-end program on a part and measure what it leaves.

    Parameters
    ----------
    program : ClProgram
        Moves in the frame of ``target_V``.
    target_V : (n, 3) float
        The surface to machine to (the reconstructed deformed blade).
    F : (m, 3) int
        Faces (shared by ``deposited_V`` and ``truth_V``).
    tool : BallEndMill, optional
        Default the program's tool.
    deposited_V : (n, 3) float, optional
        The part before machining (deposit), same topology: the initial material height of
        a sample is its displacement along the normal. Default a uniform ``stock_mm``.
    truth_V : (n, 3) float, optional
        The true deformed blade, same topology: gouge and error against the truth.
    region_mask : (n,) bool, optional
        Intended machining region (vertices); measures are taken there.
    stock_mm : float, optional
        Uniform initial stock when ``deposited_V`` is not given; default the tool radius.
    step_fraction : float
        Ball centres along the moves are this fraction of the radius apart.
    subdivide : int
        Midpoint subdivisions of the target for denser samples (each ×4 the faces).
    edge_exclusion_mm : float, optional
        Scallop is measured at least this far from uncut samples; default the tool radius.
    png_path : path-like, optional
        Also render the remaining-material map with
        :func:`blade_cam.inspection.colormap.render_deviation_png`.

    Returns
    -------
    SimulationReport
    """
    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected a ClProgram, got {type(program).__name__}")
    tool = program.tool if tool is None else tool
    if not isinstance(tool, BallEndMill):
        raise BladeCamInputError(f"tool: expected a BallEndMill, got {type(tool).__name__}")
    V, F = as_mesh(target_V, F, name="target")
    r = tool.radius_mm
    if not (np.isfinite(step_fraction) and 0 < step_fraction <= 1):
        raise BladeCamInputError(f"step_fraction: expected a value in (0, 1], got {step_fraction}")
    if not (isinstance(subdivide, int | np.integer) and 0 <= subdivide <= 4):
        raise BladeCamInputError(f"subdivide: expected an integer in [0, 4], got {subdivide!r}")
    attrs: dict[str, np.ndarray] = {"normal": vertex_normals(V, F)}
    for key, arr in (("deposited_V", deposited_V), ("truth_V", truth_V)):
        if arr is not None:
            a = as_points(arr, name=key)
            if a.shape != V.shape:
                raise BladeCamInputError(
                    f"{key}: expected {V.shape} (target topology), got {a.shape}"
                )
            attrs[key] = a
    if region_mask is not None:
        m = np.asarray(region_mask)
        if m.shape != (len(V),):
            raise BladeCamInputError(
                f"region_mask: expected ({len(V)},) one value per vertex, got {m.shape}"
            )
        attrs["region"] = m.astype(np.float64)
    if stock_mm is None:
        stock_mm = r
    if not (np.isfinite(stock_mm) and stock_mm >= 0):
        raise BladeCamInputError(f"stock_mm: expected a length >= 0, got {stock_mm}")
    Vs, Fs, attrs = _subdivided(V, F, attrs, int(subdivide))
    n = attrs["normal"]
    n = n / np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
    if "deposited_V" in attrs:
        top = np.einsum("ij,ij->i", attrs["deposited_V"] - Vs, n)
    else:
        top = np.full(len(Vs), float(stock_mm))
    top = np.maximum(top, 0.0)

    centres = ball_centres(program, step_mm=step_fraction * r)
    tree = cKDTree(centres) if len(centres) else None
    # Rays up to at least a fraction of r: a ball meeting only that extra length cuts
    # nothing (its entry lies above ``top``) but tells that the tool passed over the sample.
    s_star, passed = _cut_heights(Vs, n, np.maximum(top, _PASS_OVER * r), centres, r, tree)
    reached = s_star <= top
    remaining = np.minimum(top, s_star)
    cut = reached & (s_star < top)
    region = attrs["region"] >= 0.5 if "region" in attrs else cut.copy()

    excl = r if edge_exclusion_mm is None else float(edge_exclusion_mm)
    interior = cut & region
    # The scallop is measured away from where the tool stops: samples it never passed
    # over. (Not from the samples with nothing to cut: on a patchy deposit every cut sample
    # lies near a sample of zero deposit, and the scallop was NaN on the tiny case.)
    if np.any(~passed) and np.any(interior):
        d, _ = cKDTree(Vs[~passed]).query(Vs[interior])
        keep = np.flatnonzero(interior)[d >= excl]
        interior = np.zeros_like(cut)
        interior[keep] = True
    scallop = float(remaining[interior].max()) if np.any(interior) else None
    max_rem = float(remaining[region].max()) if np.any(region) else 0.0
    uncut = float(top[~cut].max()) if np.any(~cut) else 0.0
    gouge = float(max(0.0, -remaining.min())) if len(remaining) else 0.0
    gouge_truth = truth_rms = None
    if "truth_V" in attrs:
        h_truth = np.einsum("ij,ij->i", attrs["truth_V"] - Vs, n)
        sel = cut & region
        if np.any(sel):
            gouge_truth = float(max(0.0, (h_truth[cut] - remaining[cut]).max()))
            truth_rms = float(np.sqrt(np.mean((remaining[sel] - h_truth[sel]) ** 2)))
        else:
            gouge_truth, truth_rms = 0.0, 0.0
    E = edges(Fs)
    across = cut[E[:, 0]] != cut[E[:, 1]]
    step = (
        float(np.abs(remaining[E[across, 0]] - remaining[E[across, 1]]).max())
        if np.any(across)
        else 0.0
    )
    report = SimulationReport(
        sample_vertices=Vs,
        sample_faces=Fs,
        remaining=remaining,
        initial=top,
        cut=cut,
        region=region,
        scallop_mm=scallop,
        max_remaining_mm=max_rem,
        uncut_deposit_mm=uncut,
        gouge_mm=gouge,
        gouge_truth_mm=gouge_truth,
        truth_rms_mm=truth_rms,
        interface_step_mm=step,
        n_centres=int(len(centres)),
    )
    if png_path is not None:
        from blade_cam.inspection.colormap import render_deviation_png

        render_deviation_png(
            png_path, Vs, Fs, remaining, title="material left after machining", unit="mm"
        )
    return report


@dataclass(frozen=True)
class AirCutReport:
    """Feed travel of a program and the part of it that removes no material (mm).

    Attributes
    ----------
    feed_length_mm : float
        Tip travel of the feed moves.
    air_length_mm : float
        Feed travel along which the ball stays out of the stock (cuts less than
        ``chip_mm`` deep into the surface before machining).
    air_fraction : float
        ``air_length_mm / feed_length_mm`` (0 without feed moves).
    """

    feed_length_mm: float
    air_length_mm: float
    air_fraction: float

    def to_dict(self) -> dict:
        """Plain-dict form."""
        return dict(self.__dict__)


def air_cut(
    program: ClProgram,
    stock_V: np.ndarray,
    F: np.ndarray,
    *,
    chip_mm: float = 0.01,
    step_fraction: float = TOOLPATH.gouge_sample_fraction,
) -> AirCutReport:
    """Measure how much of a program's feed travel cuts air.

    Every feed move is sampled (:func:`blade_cam.cam.gouge.sample_segments`); a sample
    cuts air when its ball centre is at least ``r − chip_mm`` from the stock surface
    (signed, outside). The stock is the part before any machining, so a layer running
    where an earlier layer has already cut is not counted as air.

    Parameters
    ----------
    program : ClProgram
        Moves in the frame of ``stock_V``.
    stock_V : (n, 3) float
        Surface before machining (e.g. the deformed model plus the scanned deposit).
    F : (m, 3) int
    chip_mm : float
        Thinnest cut that counts as cutting (mm), > 0.
    step_fraction : float
        Sample spacing along the moves as a fraction of the tool radius, in (0, 1].

    Returns
    -------
    AirCutReport
    """
    if not isinstance(program, ClProgram):
        raise BladeCamInputError(f"program: expected a ClProgram, got {type(program).__name__}")
    V, F = as_mesh(stock_V, F, name="stock")
    if not (np.isfinite(chip_mm) and chip_mm > 0):
        raise BladeCamInputError(f"chip_mm: expected a positive length, got {chip_mm}")
    if not (np.isfinite(step_fraction) and 0 < step_fraction <= 1):
        raise BladeCamInputError(f"step_fraction: expected a value in (0, 1], got {step_fraction}")
    r = program.tool.radius_mm
    feed = np.flatnonzero(program.motion[1:] == Motion.FEED) + 1
    if feed.size == 0:
        return AirCutReport(0.0, 0.0, 0.0)
    tip, axis = program.tip, program.axis
    length = np.linalg.norm(tip[feed] - tip[feed - 1], axis=1)
    seg, st, sa = sample_segments(
        tip[feed - 1], tip[feed], axis[feed - 1], axis[feed], step_fraction * r
    )
    d = MeshQuery(V, F).signed_distance(st + r * sa, upper_bound=r)
    cutting = np.zeros(feed.size)
    np.add.at(cutting, seg, (d < r - chip_mm).astype(np.float64))
    share = cutting / np.bincount(seg, minlength=feed.size)
    total = float(length.sum())
    air = float(np.sum(length * (1.0 - share)))
    return AirCutReport(total, air, air / total if total > 0 else 0.0)
