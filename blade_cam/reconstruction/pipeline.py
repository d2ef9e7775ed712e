"""The deformed-blade reconstruction pipeline (Su et al. 2020, Fig. 2), end to end.

``reconstruct((V, F), P)`` returns the nominal mesh deformed onto the scan of the deposited
blade, with exactly the nominal's faces, in the scan frame. Both methods:

1. validate the inputs (and repair the nominal's winding, ``trust``);
2. segment the nominal (SF, PF, LE, TE, tip, platform; Sec. 3.2);
3. coarse alignment and rigid ICP seeded at the root (Sec. 3.3.1).

``method="refined"`` (default) then runs only:

4. ``refinement``: the section field (each span section rigid in its plane plus a camber
   bow, zero at the root, a small rigid correction and one scanner offset) fitted from the
   aligned nominal to a subsample of all scan points; the weld deposit masked against it;
   the section field again on all other points; then the thin-plate residual field along
   the plate normal (dents, curl, higher modes; thickness kept, C1 into the rebuilt tip;
   :mod:`~blade_cam.reconstruction.residual_field`). Hundreds of points per unknown
   average the noise;
5. a final residual check, and the transform back to the scan frame.

``method="paper"`` runs Su et al. as published instead of step 4: scan segmentation
(Algorithm 1), matching with local rigidity (3.3.2-3), separation (Eq. 8-9) and stitching
(Eq. 10); then step 5.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.curved_facets import (
    corner_normals,
    curved_height,
    phong_height_coefficients,
)
from blade_cam.geometry.mesh_ops import face_areas
from blade_cam.geometry.rigid import apply_transform, invert_transform
from blade_cam.geometry.seams import weld_seams
from blade_cam.io.validation import as_mesh, as_points, as_seed
from blade_cam.reconstruction.config import METHODS, ReconstructionConfig, ReconstructionLabel
from blade_cam.reconstruction.deposit import deposit_mask, local_noise_mm
from blade_cam.reconstruction.residual_field import (
    fit_residual_field,
    plate_directions,
    thickness_pairs,
)
from blade_cam.reconstruction.root_pose import fit_root_pose
from blade_cam.reconstruction.section_field import fit_section_field
from blade_cam.reconstruction.separation import separate, triangulate_flanks
from blade_cam.reconstruction.stitching import stitch
from blade_cam.reconstruction.trust import orient_nominal, region_coverage, root_coverage
from blade_cam.regions import Region
from blade_cam.registration.arap import MatchConfig, match_with_rigidity
from blade_cam.registration.coarse import coarse_align, on_nominal
from blade_cam.registration.nonrigid_icp import knn_edges, subsample_points
from blade_cam.registration.rigid_icp import rigid_icp
from blade_cam.segmentation.nominal_regions import face_regions, segment_nominal
from blade_cam.segmentation.scan_segmentation import segment_scan
from blade_cam.tolerances import IO, RECONSTRUCTION, ROOT_POSE

Progress = Callable[[str, float], None]

#: Steps of ``method="paper"`` in order (names used in ``report`` and ``progress``).
PAPER_STEPS = (
    "validate",
    "segment_nominal",
    "rigid_alignment",
    "segment_scan",
    "matching",
    "separation",
    "stitching",
    "residual_check",
)
#: Steps of ``method="refined"`` (default).
REFINED_STEPS = ("validate", "segment_nominal", "rigid_alignment", "refinement", "residual_check")
#: Every step name.
STEPS = PAPER_STEPS[:-1] + ("refinement", "residual_check")


@dataclass(frozen=True)
class Reconstruction:
    """Result of :func:`reconstruct`.

    Attributes
    ----------
    vertices : (n, 3) float
        Reconstructed (deformed) blade vertices in the **scan** frame; vertex ``i`` is
        nominal vertex ``i``.
    faces : (m, 3) int
        Exactly the nominal's faces.
    labels : (n,) int8
        :class:`~blade_cam.reconstruction.config.ReconstructionLabel` per vertex.
    confidence : (n,) float
        In [0, 1]: 1 where scan points support the vertex, decaying with the distance to the
        nearest used scan point (rebuilt tip, edges).
    nominal_to_scan : (4, 4) float
        Rigid transform from the nominal frame to the scan frame.
    report : dict
        Per step: ``seconds`` and step details (iterations, energies, residuals).
    position_sd_mm : (n,) float or None
        Each vertex's position standard deviation (mm, RMS of its three components) that
        the scan noise leaves through the global (section) field, linearised; the local
        residual field's share, correlated noise and model error are not in it. Largest
        where the model extrapolates (the rebuilt tip). None for ``method="paper"``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    confidence: np.ndarray
    nominal_to_scan: np.ndarray
    report: dict
    position_sd_mm: np.ndarray | None = None


class _Steps:
    """Times each step, fills the report and calls ``progress``."""

    def __init__(self, progress: Progress | None, report: dict, steps: tuple[str, ...]):
        self.progress = progress
        self.report = report
        self.steps = steps
        self.t0 = time.perf_counter()

    def run(self, name: str, fn, *args, **kwargs):
        i = self.steps.index(name)
        if self.progress is not None:
            self.progress(name, i / len(self.steps))
        t = time.perf_counter()
        out, details = fn(*args, **kwargs)
        entry = {"seconds": round(time.perf_counter() - t, 4)}
        entry.update(details)
        self.report[name] = entry
        if self.progress is not None and i == len(self.steps) - 1:
            self.progress("done", 1.0)
        return out


def _check_config(cfg: ReconstructionConfig) -> None:
    if not isinstance(cfg, ReconstructionConfig):
        raise BladeCamInputError(
            f"config: expected a ReconstructionConfig, got {type(cfg).__name__}"
        )
    if cfg.method not in METHODS:
        raise BladeCamInputError(
            f"config.method: expected one of {', '.join(METHODS)}, got {cfg.method!r}"
        )
    if cfg.span_axis not in (None, "x", "y", "z"):
        raise BladeCamInputError(
            f"config.span_axis: expected 'x', 'y', 'z' or None, got {cfg.span_axis!r}"
        )
    for name in ("match_points",):
        if getattr(cfg, name) < 100:
            raise BladeCamInputError(f"config.{name}: expected >= 100, got {getattr(cfg, name)}")
    if cfg.stitch_iterations < 0:
        raise BladeCamInputError(
            f"config.stitch_iterations: expected >= 0, got {cfg.stitch_iterations}"
        )
    as_seed(cfg.seed, name="config.seed")
    if not 0.0 < cfg.root_fraction <= 1.0:
        raise BladeCamInputError(
            f"config.root_fraction: expected in (0, 1], got {cfg.root_fraction}"
        )


def _validate(nominal, scan) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], dict]:
    try:
        Vin, Fin = nominal
    except (TypeError, ValueError):
        raise BladeCamInputError("nominal: expected a (vertices, faces) pair") from None
    V, F = as_mesh(Vin, Fin, name="nominal")
    area = face_areas(V, F)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    if diag <= 0 or float(area.sum()) <= 1e-12 * diag**2:
        raise BladeCamInputError("nominal: degenerate mesh (zero surface area), not a surface")
    P = as_points(scan, name="scan", min_count=IO.min_scan_points)
    c = P - P.mean(axis=0)
    s = np.linalg.svd(c[:: max(1, len(c) // 20000)], compute_uv=False)
    if s[0] <= 0 or s[1] <= 1e-6 * s[0]:
        raise BladeCamInputError("scan: all points lie on a line (or one point); not a surface")
    return (V, F, P), {"vertices": len(V), "faces": len(F), "scan_points": len(P)}


def _segment_nominal(V, F, span_axis):
    frame = None
    if span_axis is not None:
        frame = _frame_with_span_axis(V, F, span_axis)
    seg = segment_nominal(V, F, frame=frame)
    labels = np.asarray(seg.labels, dtype=np.int8)
    counts = {r.name: int(np.sum(labels == int(r))) for r in Region}
    flank = np.isin(labels, [int(Region.SUCTION), int(Region.PRESSURE)])
    if flank.sum() < 10:
        raise BladeCamInputError("nominal: no suction/pressure face found by segmentation")
    return (labels, seg.frame), {"regions": counts}


def _frame_with_span_axis(V, F, span_axis: str):
    """Blade frame estimated from the mesh, checked against a given span axis."""
    from blade_cam.geometry.blade_frame import estimate_blade_frame

    frame = estimate_blade_frame(V, F)
    want = np.eye(3)["xyz".index(span_axis)]
    got = np.asarray(frame.span_axis, dtype=np.float64)
    if abs(float(got @ want)) < 0.9:
        raise BladeCamInputError(
            f"span_axis: the nominal's span axis is estimated along "
            f"({got[0]:.2f}, {got[1]:.2f}, {got[2]:.2f}), not {span_axis}; check the nominal"
        )
    return frame


def _span_coordinate(V, labels, frame) -> tuple[np.ndarray, float, float]:
    """Unit span axis pointing root → tip, root coordinate and span length."""
    axis = np.asarray(frame.span_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    s = V @ axis
    airfoil = np.isin(
        labels,
        [
            int(Region.SUCTION),
            int(Region.PRESSURE),
            int(Region.LEADING_EDGE),
            int(Region.TRAILING_EDGE),
        ],
    )
    plat = labels == int(Region.PLATFORM)
    tip = labels == int(Region.TIP)
    sa = s[airfoil] if airfoil.any() else s
    if plat.any():
        sign = 1.0 if np.median(sa) >= np.median(s[plat]) else -1.0
    elif tip.any():
        sign = 1.0 if np.median(s[tip]) >= np.median(sa) else -1.0
    else:
        sign = 1.0
    axis = sign * axis
    s = sign * s
    sa = s[airfoil] if airfoil.any() else s
    return axis, float(sa.min()), float(np.ptp(sa))


def _rigid(V, F, P, labels, frame, cfg: ReconstructionConfig, query: MeshQuery):
    coarse = coarse_align(P, V, F, query=query, seed=cfg.seed)
    init, part = coarse.transform, {}
    if coarse.partial:  # the scan holds more than the nominal (platform, fixture)
        init, keep = on_nominal(P, query, init)
        P, part = P[keep], {"coarse_partial": True, "scan_points_off_nominal": int((~keep).sum())}
    axis, s_root, span = _span_coordinate(V, labels, frame)
    limit = s_root + cfg.root_fraction * span

    def root_mask(points_nominal: np.ndarray) -> np.ndarray:
        return points_nominal @ axis <= limit

    rig = rigid_icp(P, query, init=init, root_mask=root_mask)
    T = rig.transform
    pose: dict = {}
    if not getattr(frame, "has_platform", True):  # nothing at the root faces the span
        fit = fit_root_pose(V, F, apply_transform(T, P), span_axis=axis, root_limit=limit)
        T, pose = fit.transform @ T, fit.to_dict()
    Pn = apply_transform(T, P)
    # a random subset (a statistic: no need of the voxel subsample's even spread)
    rng = np.random.default_rng(cfg.seed)
    sample = Pn[rng.choice(len(Pn), size=min(len(Pn), 20000), replace=False)]
    d = query.closest(sample).distance
    frac = float(np.mean(d <= RECONSTRUCTION.overlap_distance_mm))
    if frac < RECONSTRUCTION.min_overlap_fraction:
        raise RegistrationError(
            f"scan and nominal do not overlap: only {100 * frac:.1f}% of the scan points lie "
            f"within {RECONSTRUCTION.overlap_distance_mm} mm of the aligned nominal (expected "
            f">= {100 * RECONSTRUCTION.min_overlap_fraction:.0f}%); is it a scan of this blade?"
        )
    details = {
        "coarse_score_mm": coarse.score_mm,
        "coarse_scale_ratio": coarse.scale_ratio,
        "icp_rmse_mm": rig.rmse_mm,
        "icp_iterations": rig.iterations,
        "icp_converged": rig.converged,
        "overlap_fraction": frac,
        "median_distance_mm": float(np.median(d)),
        **pose,
        **part,
    }
    return (T, Pn), details


def _segment_scan(Pn, V, F, labels):
    seg = segment_scan(Pn, nominal=(V, F, labels))
    keep = np.asarray(seg.keep, dtype=bool)
    if keep.sum() < IO.min_scan_points:
        raise RegistrationError(
            f"scan segmentation kept only {int(keep.sum())} suction/pressure-face points "
            f"(expected >= {IO.min_scan_points})"
        )
    details = {
        "kept_points": int(keep.sum()),
        "kept_fraction": float(keep.mean()),
        "curvature_threshold_per_mm": float(seg.curvature_threshold_per_mm),
        "smoothness_threshold_per_mm2": float(seg.smoothness_threshold_per_mm2),
    }
    return (keep, seg.normals), details


def _match(Pn, keep, normals, query, cfg: ReconstructionConfig):
    kept = np.flatnonzero(keep)
    idx = kept[subsample_points(Pn[kept], cfg.match_points, seed=cfg.seed)]
    template = Pn[idx]
    edges = knn_edges(template, k=8)
    nrm = np.asarray(normals)[idx]
    nrm = None if not np.isfinite(nrm).all() else nrm
    mcfg = MatchConfig() if cfg.arap_matching else MatchConfig(max_iterations=1)
    if cfg.arap_matching:
        res = match_with_rigidity(template, edges, query, normals=nrm, config=mcfg)
        matched = res.points
        details = {
            "points": len(idx),
            "rounds": res.iterations,
            "converged": res.converged,
            "distance_history_mm": list(res.distance_history_mm),
            "rigidity_history": list(res.rigidity_history),
            "nonrigid_iterations": res.first_projection.iterations,
        }
    else:
        from blade_cam.registration.nonrigid_icp import nonrigid_icp

        res = nonrigid_icp(template, edges, query, normals=nrm)
        matched = res.points
        details = {
            "points": len(idx),
            "nonrigid_iterations": res.iterations,
            "residual_mm": res.residual_mm,
        }
    return (idx, matched), details


def _separate_and_stitch_inputs(V, F, labels, frame, matched, original, query, cfg):
    q = query.closest(matched)
    corner = np.argmax(q.barycentric, axis=1)
    flank = labels[F[q.face, corner]]
    axis = np.asarray(frame.span_axis, dtype=np.float64)
    tri = triangulate_flanks(
        matched,
        flank,
        origin=np.asarray(frame.origin, dtype=np.float64),
        span_axis=axis / np.linalg.norm(axis),
        chord_axis=np.asarray(frame.chord_axis, dtype=np.float64),
        thickness_axis=np.asarray(frame.thickness_axis, dtype=np.float64),
    )
    sep = separate(V, F, labels, matched, original, tri, config=cfg.separation)
    if sep.undamaged.sum() < 3:
        raise RegistrationError(
            "separation found no undamaged nominal vertex under the matched scan; the "
            "matching failed"
        )
    details = {
        "triangles": len(tri),
        "undamaged_vertices": int(sep.undamaged.sum()),
        "boundary_vertices": int(sep.boundary.sum()),
    }
    return sep, details


def _stitch(V, F, sep, cfg):
    idx = np.flatnonzero(sep.undamaged)
    res = stitch(V, F, idx, sep.targets[idx], iterations=cfg.stitch_iterations)
    details = {
        "iterations": len(res.energy_history) - 1,
        "energy_history": [float(e) for e in res.energy_history],
    }
    return res, details


def _supported(X, used_pts, tree: cKDTree):
    """Vertices within three point spacings of a used scan point (``tree`` on them)."""
    sample = used_pts[:: max(1, len(used_pts) // 5000)]
    spacing = float(np.median(tree.query(sample, k=2)[0][:, 1]))
    return tree.query(X, distance_upper_bound=3.0 * spacing)[0] < np.inf


def _fit_points(Pn: np.ndarray, sec) -> np.ndarray:
    """Indices of the scan points the refinement fits.

    A uniform random subset of larger scans, not a voxel one: voxels keep every isolated
    outlier (one per cell), so a 1M-point scan thinned to 200k would hold 5x the outlier
    fraction, enough to pass for deposit along the edges.
    """
    cand = np.arange(len(Pn))
    if len(Pn) > sec.points:
        rng = np.random.default_rng(sec.seed)
        cand = np.sort(rng.choice(len(Pn), size=sec.points, replace=False))
    return cand


def _max_thickness_mm(V, labels, frame) -> float:
    """Longest thickness ray: a third of the airfoil's chord extent."""
    ec = np.asarray(frame.chord_axis, dtype=np.float64)
    air = labels != int(Region.PLATFORM)
    c = V[air if air.any() else slice(None)] @ (ec / np.linalg.norm(ec))
    return max(float(np.ptp(c)) / 3.0, 1e-6)


def _curved_facets(V, F, sec) -> np.ndarray | None:
    """Phong height coefficients of the nominal's facets (None when not used)."""
    if not (sec.curved_facets or sec.sag_weight_mm > 0):
        return None
    return phong_height_coefficients(V, F, corner_normals(V, F, crease_deg=sec.crease_deg))


def _grown_by_facets(
    mask: np.ndarray, V: np.ndarray, F: np.ndarray, face: np.ndarray, margin_mm: float
) -> np.ndarray:
    """``mask`` grown to the points on facets longer than ``margin_mm`` touching it.

    The model's vertices cannot follow a deposit's blend into a facet they span: on a
    coarse nominal (Rotor 37, 1.3 mm edges) the blend's thin end, 0.01-0.4 mm proud, lay
    beyond the metric margin, and the local residual field fitted it and bent the intact
    vertices under it (clean chordwise case 0.044 mm intact, 0.0038 with this; see
    ``benchmarks/results_rotor37_diag.md``). Where the facets are shorter than the margin
    the margin already covers the blend, and growing there only widens the holes a mask
    has elsewhere: the outward face of a 0.08 mm plate dent under 0.02 mm noise has points
    above the deposit threshold, and their facets took the dent's data away (default-size
    dent case 0.019 -> 0.032 mm intact). ``face`` (k,) is each point's closest facet.
    """
    if not mask.any():
        return mask
    tri = V[F]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    touched = np.zeros(len(V), dtype=bool)
    touched[F[face[mask]].ravel()] = True
    return mask | (touched[F[face]].any(axis=1) & (longest[face] > margin_mm))


def _on_tip_cap(V, F, labels, frame, query: MeshQuery, points: np.ndarray) -> np.ndarray:
    """Scan points whose closest nominal face is on the tip cap (``face_regions``).

    Without a platform only the tip cap faces along the span, so the cap alone fixes where
    the blade sits along it; in a tip repair the weld stands on it and pulls the fit
    towards the deposit (tiny case cut to its airfoil: 1.08 mm along the span).
    """
    axis, _, _ = _span_coordinate(V, labels, frame)
    tip_faces = face_regions(V, F, labels, span_axis=axis) == int(Region.TIP)
    return tip_faces[query.closest(points).face]


def _refine(V, F, Pn, labels, frame, query, cfg):
    """Section field (global motion) + thin-plate residual field, the deposit excluded.

    1. the section field from the nominal on a subsample of all points (no deposit mask:
       the annealed trimming drops the deposit, which stands far off the nominal);
    2. the deposit (large connected excess outside that model, with a margin) is masked;
    3. the section field again on all the other points, from the first fit;
    4. the local residual field (:mod:`~blade_cam.reconstruction.residual_field`) on
       the same points: dents, curl, higher modes; C1 into the rebuilt tip.
    """
    sec = cfg.section_fit
    if not frame.has_platform:  # the slide along the span: the root pose's only
        span_axis = tuple(float(x) for x in _span_coordinate(V, labels, frame)[0])
        sec = dataclasses.replace(sec, frozen_translation=span_axis)
    cand = _fit_points(Pn, sec)
    fit_points = Pn[cand]
    # the noise at the density of the points fitted (all of a usual scan; a 1M-point scan
    # thinned to 200k: its k-d tree over all points took 1 s); floored: points sampled off
    # a CAD surface read ~1e-9 mm, and a residual field weighted by that noise put the
    # default case's tip cap 85 mm off (``benchmarks/results_rebuilt_diag.md``)
    noise = max(local_noise_mm(fit_points, seed=cfg.seed), RECONSTRUCTION.noise_floor_mm)
    search = fit_points
    if len(search) > sec.search_points:
        search = search[subsample_points(search, sec.search_points, seed=sec.seed)]
    if not getattr(frame, "has_platform", True):
        search = search[~_on_tip_cap(V, F, labels, frame, query, search)]
    heights = _curved_facets(V, F, sec)
    X0, first = fit_section_field(
        V,
        F,
        search,
        frame=frame,
        config=sec,
        tolerance_mm=sec.search_converged_mm,
        heights=heights,
    )
    on_first = MeshQuery(X0, F).closest(fit_points, signed=True)
    excess = on_first.distance
    if sec.curved_facets:  # outside the curved nominal, not its facets
        excess = excess - curved_height(heights, on_first.face, on_first.barycentric)
    dep = deposit_mask(fit_points, excess, noise_mm=noise, margin_mm=sec.deposit_margin_mm)
    pts = fit_points[~dep]
    final = dataclasses.replace(sec, iterations=sec.final_iterations)
    X, fit = fit_section_field(
        V,
        F,
        pts,
        frame=frame,
        config=final,
        start=X0,
        anneal_from=sec.iterations,
        start_faces=on_first.face[~dep],  # the deposit query's matches start the fit
        heights=heights,
        chords=first["chords"],
        start_turn=first["turn"],
        vertex_sd=True,
    )
    # the scan noise through the global fit: where it extrapolates (the rebuilt tip) a
    # scan whose data hold the top sections weakly (line-scanner stripes, fewer points)
    # leaves the tip several times the noise uncertain
    sd_mm = noise * fit["vertex_sd_per_noise"]
    offset, used, history = fit["offset_mm"], fit["used_points"], fit["residual_history_mm"]
    details: dict = {
        "model": "section+residual" if cfg.residual_field else "section",
        "section_iterations": [first["iterations"], fit["iterations"]],
    }
    if cfg.residual_field:
        pairs = thickness_pairs(
            V, F, max_thickness_mm=_max_thickness_mm(V, labels, frame), query=query
        )
        dirs = plate_directions(V, F, pairs, thickness_axis=np.asarray(frame.thickness_axis))
        # the local field on the points off the facets the deposit touches (the section
        # field, global, is not bent by a few blend points and needs the data up to them)
        grown = _grown_by_facets(dep, V, F, on_first.face, sec.deposit_margin_mm)
        pts = fit_points[~grown]
        X, res = fit_residual_field(
            V,
            F,
            X,
            pts,
            noise_mm=noise,
            directions=dirs,
            pairs=pairs,
            config=cfg.residual,
            # its points are the section fit's without the grown mask: their last faces
            # start its first matching (a full search of 188k points: 0.36 s CPU)
            start_faces=fit["faces"][~grown[~dep]],
        )
        dep = grown
        offset, used = res["offset_mm"], res["used_points"]
        history = history + res["residual_history_mm"]
        details["section_offset_mm"] = fit["offset_mm"]
        details["smoothing_length_mm"] = res["smoothing_length_mm"]
        details["thickness_pairs"] = res["thickness_pairs"]
    used_pts = pts[used]
    # built once (support here, confidence after the checks); a sliding-midpoint tree:
    # 2x faster to build and 4x faster for the far queries (unscanned tip, platform)
    tree = cKDTree(used_pts, balanced_tree=False, compact_nodes=False)
    supported = _supported(X, used_pts, tree)
    details.update(
        {
            "points": len(pts),
            "noise_mm": noise,
            "deposit_points_excluded": int(dep.sum()),
            "residual_history_mm": [float(r) for r in history],
            "used_points": int(used.sum()),
            "scanner_offset_mm": float(offset),
            "supported_vertices": int(supported.sum()),
            "max_position_sd_mm": float(sd_mm.max()),
            "unsupported_max_position_sd_mm": float(sd_mm[~supported].max(initial=0.0)),
        }
    )
    return (X, used_pts, supported, tree, sd_mm), details


def _residual_check(X, F, support, cfg):
    noise = local_noise_mm(support, seed=cfg.seed)
    # a random subset (the median distance is a statistic: no need of an even spread)
    rng = np.random.default_rng(cfg.seed)
    sample = support[rng.choice(len(support), size=min(len(support), 30000), replace=False)]
    d = MeshQuery(X, F).closest(sample).distance
    median = float(np.median(d))
    limit = cfg.residual_noise_factor * noise + RECONSTRUCTION.residual_floor_mm
    details = {
        "noise_estimate_mm": noise,
        "median_distance_mm": median,
        "p95_distance_mm": float(np.percentile(d, 95)),
        "limit_mm": limit,
    }
    if cfg.residual_check and median > limit:
        raise RegistrationError(
            f"the reconstruction does not fit the scan: median distance of the kept scan "
            f"points {median:.3f} mm exceeds {limit:.3f} mm ({cfg.residual_noise_factor}x the "
            f"estimated noise {noise:.3f} mm + {RECONSTRUCTION.residual_floor_mm} mm)"
        )
    return None, details


def _labels_and_confidence(X, labels, undamaged, support, *, edge_near_mm: float, tree=None):
    out = np.full(len(X), int(ReconstructionLabel.REBUILT), dtype=np.int8)
    edge = np.isin(labels, [int(Region.LEADING_EDGE), int(Region.TRAILING_EDGE)])
    flank = np.isin(labels, [int(Region.SUCTION), int(Region.PRESSURE)])
    # An edge vertex is EDGE (not REBUILT) when undamaged vertices are close (paper mode
    # separates the flanks only; the edges between them follow them by stitching).
    near = np.zeros(len(X), dtype=bool)
    if undamaged.any() and edge_near_mm > 0:
        near = cKDTree(X[undamaged]).query(X, distance_upper_bound=edge_near_mm)[0] < np.inf
    out[edge & (undamaged | near)] = int(ReconstructionLabel.EDGE)
    out[flank & undamaged] = int(ReconstructionLabel.UNDAMAGED)
    out[labels == int(Region.PLATFORM)] = int(ReconstructionLabel.PLATFORM)
    if tree is None:
        tree = cKDTree(support, balanced_tree=False, compact_nodes=False)
    d, _ = tree.query(X)
    spacing = float(np.median(tree.query(support[: min(len(support), 5000)], k=2)[0][:, 1]))
    scale = max(20.0 * spacing, 1e-6)
    conf = np.exp(-np.maximum(d - 2.0 * spacing, 0.0) / scale)
    conf[undamaged] = 1.0
    return out, np.clip(conf, 0.0, 1.0)


def _span_position_trust(report: dict, out_labels: np.ndarray, confidence: np.ndarray):
    """Warn and cap the rebuilt vertices' confidence when the span position is loose.

    A nominal without a platform has its position along the span fixed by the taper only
    (``root_pose``); the rebuilt tip's height carries that uncertainty one to one.
    """
    sd = report["rigid_alignment"].get("root_pose_span_sd_mm")
    if sd is None or sd <= ROOT_POSE.span_sd_warn_mm:
        return confidence
    report["trust"]["warnings"].append(
        f"the nominal has no platform: the blade's position along its span is fixed by the "
        f"airfoil's taper only (+-{sd:.3f} mm, 1 sd, traded against the scanner offset); "
        "the rebuilt tip's height is that uncertain; include the platform or hub in the "
        "nominal and the scan to pin it"
    )
    out = confidence.copy()
    rebuilt = out_labels == int(ReconstructionLabel.REBUILT)
    out[rebuilt] = np.minimum(out[rebuilt], ROOT_POSE.span_sd_warn_mm / sd)
    return out


def reconstruct(
    nominal: tuple[np.ndarray, np.ndarray],
    scan: np.ndarray,
    config: ReconstructionConfig | None = None,
    *,
    progress: Progress | None = None,
) -> Reconstruction:
    """Reconstruct the deformed blade from its nominal mesh and a scan (Su et al. 2020).

    Parameters
    ----------
    nominal : tuple of ((n, 3) float, (m, 3) int)
        Nominal (CAD) mesh in its own frame, mm.
    scan : (k, 3) float
        Scan points of the deposited blade (any rigid pose), mm.
    config : ReconstructionConfig, optional
        Options (``method="refined"`` by default; ``"paper"`` is Su et al. as published).
    progress : callable, optional
        ``progress(step_name, fraction)`` called before each step and with ``"done"``.

    Returns
    -------
    Reconstruction
        Vertices in the scan frame, the nominal's faces, labels, confidence and a report.

    Raises
    ------
    BladeCamInputError
        Bad nominal (no faces, degenerate) or scan (too few points, NaN, on a line), bad
        config.
    RegistrationError
        Scan in other units (e.g. inches), scan and nominal that do not overlap, failed
        matching, a result that does not fit the scan, or a scan that does not cover one
        flank (``trust.region_coverage``).
    """
    cfg = ReconstructionConfig() if config is None else config
    _check_config(cfg)
    report: dict = {"method": cfg.method}
    steps = REFINED_STEPS if cfg.method == "refined" else PAPER_STEPS
    run = _Steps(progress, report, steps)
    t_start = time.perf_counter()
    V, F, P = run.run("validate", _validate, nominal, scan)
    F_given = F  # the output keeps the nominal's faces as given (same rows, same winding)
    seams = weld_seams(V, F)  # seams / a triangle soup merged for the fit, mapped back below
    V, F = seams.vertices, seams.faces
    F, report["trust"] = orient_nominal(V, F)  # input trust (trust.py): winding repaired
    report["trust"]["merged_seam_vertices"] = seams.merged
    report["trust"]["warnings"] = []
    labels, frame = run.run("segment_nominal", _segment_nominal, V, F, cfg.span_axis)
    query = MeshQuery(V, F)
    T, Pn = run.run("rigid_alignment", _rigid, V, F, P, labels, frame, cfg, query)
    axis, s_root, span = _span_coordinate(V, labels, frame)
    coverage = root_coverage(V, F, Pn, axis, s_root, span, root_fraction=cfg.root_fraction)
    report["trust"].update(coverage.to_dict())
    # the scan (not the nominal) leaves the slide along the span free: checked_reconstruct
    # refuses to machine to it
    report["trust"]["span_position_loose"] = coverage.loose_along(axis)
    if cfg.method == "refined":
        # The refinement starts from the rigidly aligned nominal and finds the deposit
        # itself: the paper's segmentation, matching and stitching are not run.
        X, support, undamaged, tree, sd_mm = run.run(
            "refinement", _refine, V, F, Pn, labels, frame, query, cfg
        )
    else:
        keep, normals = run.run("segment_scan", _segment_scan, Pn, V, F, labels)
        idx, matched = run.run("matching", _match, Pn, keep, normals, query, cfg)
        sep = run.run(
            "separation",
            _separate_and_stitch_inputs,
            V,
            F,
            labels,
            frame,
            matched,
            Pn[idx],
            query,
            cfg,
        )
        st = run.run("stitching", _stitch, V, F, sep, cfg)
        X = st.vertices
        support = Pn[idx]
        undamaged = sep.undamaged
        tree = None
        sd_mm = None
    regions = region_coverage(X, F, labels, Pn)  # does the scan hold every flank (trust.py)
    report["trust"].update(regions.to_dict())
    if regions.refusal is not None:
        raise RegistrationError(regions.refusal)
    try:
        run.run("residual_check", _residual_check, X, F, support, cfg)
    except RegistrationError as exc:  # say what the scan is missing (trust.py)
        if coverage.warning is None:
            raise
        raise RegistrationError(f"{exc}; {coverage.warning}") from None
    out_labels, confidence = _labels_and_confidence(
        X,
        labels,
        undamaged,
        support,
        edge_near_mm=3.0 if cfg.method == "paper" else 0.0,
        tree=tree,
    )
    if sd_mm is not None:  # the noise's share of the rebuilt vertices' error (1 sd)
        rebuilt = out_labels == int(ReconstructionLabel.REBUILT)
        report["trust"]["rebuilt_position_sd_mm"] = float(sd_mm[rebuilt].max(initial=0.0))
    if coverage.warning is not None:  # the pose along the span is not fixed by the scan
        report["trust"]["warnings"].append(coverage.warning)
        confidence = np.minimum(confidence, coverage.fraction)
    if regions.warning is not None:  # parts of a flank/edge unscanned (trust.py)
        report["trust"]["warnings"].append(regions.warning)
        confidence = regions.cap(confidence, labels)
    confidence = _span_position_trust(report, out_labels, confidence)
    nominal_to_scan = invert_transform(T)
    report["total_seconds"] = round(time.perf_counter() - t_start, 4)
    back = seams.to_welded  # every given vertex, seam copies included
    return Reconstruction(
        vertices=apply_transform(nominal_to_scan, X)[back],
        faces=F_given.copy(),
        labels=out_labels[back],
        confidence=confidence[back],
        nominal_to_scan=nominal_to_scan,
        report=report,
        position_sd_mm=None if sd_mm is None else sd_mm[back],
    )
