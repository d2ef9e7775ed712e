"""Coarse scan → nominal alignment from principal axes, without manual picking.

The scan may arrive in any rigid pose. The principal frames (mean, principal axes) of the
scan points and of the nominal surface are matched under each of the 24 proper signed axis
permutations (det = +1); every start is refined by a few trimmed point-to-point ICP
iterations against surface samples (k-d tree). The scan's centroid is biased by faces the
scanner never sees (platform underside) and by the deposit, which can leave the fit slid
along the span; so the best orientations are retried from starts shifted along the
nominal's principal axes. The plausible results are rescored on the triangles (median
closest-point distance), the best few refined by point-to-plane ICP, the lowest median
distance wins. A scale mismatch (e.g. a scan in inches) or a poor best score raises
:class:`RegistrationError`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from blade_cam.errors import BladeCamInputError, RegistrationError
from blade_cam.geometry.closest_point import MeshQuery
from blade_cam.geometry.mesh_ops import face_areas
from blade_cam.geometry.rigid import apply_transform
from blade_cam.io.validation import as_mesh, as_points
from blade_cam.registration.rigid_icp import (
    RigidIcpConfig,
    rigid_icp,
)
from blade_cam.tolerances import PARTIAL_OVERLAP, REGISTRATION

#: Unit factors recognised in scale-mismatch messages: name → scan-units-per-mm ratio.
_UNIT_RATIOS = {"inches": 1.0 / 25.4, "centimetres": 0.1, "metres": 1e-3}


@dataclass(frozen=True)
class CoarseAlignment:
    """Result of :func:`coarse_align`.

    Attributes
    ----------
    transform : (4, 4) float
        Scan frame → nominal frame.
    score_mm : float
        Median closest-point distance of the scan sample at ``transform`` (mm).
    inlier_fraction : float
        Fraction of the sample within the inlier distance.
    candidates_tried : int
        Principal-frame candidates refined.
    scale_ratio : float
        Scan extent / nominal extent along the main principal axis.
    runner_up_mm : float
        Score of the best refined pose that differs from ``transform`` (inf if none): close
        to ``score_mm`` means the alignment is ambiguous (a near-symmetric part).
    partial : bool
        Only part of the scan lies on the nominal (a scan with its platform, fixture or
        clamp against an airfoil-only nominal): the pose came from scan patches and
        ``score_mm`` is the ``PARTIAL_OVERLAP.quantile`` distance, not the median.
    """

    transform: np.ndarray
    score_mm: float
    inlier_fraction: float
    candidates_tried: int
    scale_ratio: float
    runner_up_mm: float = float("inf")
    partial: bool = False


def surface_moments(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted mean (3,) and covariance (3, 3) of a triangle surface (exact)."""
    tri = V[F]
    area = face_areas(V, F)
    total = float(area.sum())
    if total <= 0:
        raise BladeCamInputError("faces: the nominal surface has zero area")
    s = tri.sum(axis=1)
    mean = (area @ s) / (3.0 * total)
    second = np.einsum("f,fai,faj->ij", area, tri, tri) + np.einsum("f,fi,fj->ij", area, s, s)
    second /= 12.0 * total
    return mean, second - np.outer(mean, mean)


def principal_frame(cov: np.ndarray) -> np.ndarray:
    """Principal axes as columns (3, 3), largest variance first, det = +1."""
    w, U = np.linalg.eigh(cov)
    U = U[:, np.argsort(w)[::-1]]
    if np.linalg.det(U) < 0:
        U[:, 2] *= -1.0
    return U


def proper_signed_permutations() -> np.ndarray:
    """The 24 signed permutation matrices with determinant +1, identity first (24, 3, 3)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


def _tree_icp(
    S, Y, tree, Ts: np.ndarray, iterations: int, floor_mm: float, select=None, bound_mm=np.inf
) -> np.ndarray:
    """Trimmed point-to-point ICP against surface samples ``Y`` (k-d tree ``tree``).

    All starts ``Ts`` (c, 4, 4) at once (one tree query and one batched SVD per
    iteration: the 48 starts of a coarse alignment ran one by one in 0.7 s, mostly
    Python overhead). Per start the same robust selection as
    :func:`~blade_cam.registration.rigid_icp.select_correspondences` (median-based
    rejection, then the worst ``0.2`` of the rest trimmed), or ``select(d) -> keep`` (c, m)
    when given, of the pairs within ``bound_mm`` (the k-d tree's far queries are its slow
    ones); a start with fewer than 6 pairs stops where it is.
    """
    Ts = np.array(Ts, dtype=np.float64)
    c, m = len(Ts), len(S)
    active = np.ones(c, dtype=bool)
    for _ in range(iterations):
        X = np.einsum("cij,kj->cki", Ts[:, :3, :3], S) + Ts[:, None, :3, 3]
        d, idx = tree.query(X.reshape(-1, 3), distance_upper_bound=bound_mm)
        d, idx = d.reshape(c, m), np.minimum(idx.reshape(c, m), len(Y) - 1)
        if np.isfinite(bound_mm):  # not found: just beyond the bound (finite quantiles)
            d = np.minimum(d, 2.0 * bound_mm)
        keep = _batch_select(d, floor_mm) if select is None else select(d) & (d <= bound_mm)
        active &= keep.sum(axis=1) >= 6
        if not active.any():
            break
        w = keep / np.maximum(keep.sum(axis=1, keepdims=True), 1)
        dst = Y[idx]
        cs = np.einsum("ck,cki->ci", w, X)
        cd = np.einsum("ck,cki->ci", w, dst)
        H = np.einsum("cki,ckj->cij", (X - cs[:, None]) * w[:, :, None], dst - cd[:, None])
        U, _, Vt = np.linalg.svd(H)
        det = np.sign(np.linalg.det(np.transpose(Vt, (0, 2, 1)) @ np.transpose(U, (0, 2, 1))))
        D = np.tile(np.eye(3), (c, 1, 1))
        D[:, 2, 2] = np.where(det == 0, 1.0, det)
        R = np.transpose(Vt, (0, 2, 1)) @ D @ np.transpose(U, (0, 2, 1))
        dT = np.tile(np.eye(4), (c, 1, 1))
        dT[:, :3, :3] = R
        dT[:, :3, 3] = cd - np.einsum("cij,cj->ci", R, cs)
        Ts[active] = (dT @ Ts)[active]
    return Ts


def _surface_samples(V: np.ndarray, F: np.ndarray, n: int, rng) -> np.ndarray:
    """``n`` area-weighted random points on the triangles (n, 3)."""
    area = face_areas(V, F)
    face = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    sq = np.sqrt(r1)
    bary = np.column_stack([1.0 - sq, sq * (1.0 - r2), sq * r2])
    return np.einsum("kc,kcd->kd", bary, V[F[face]])


def _batch_select(d: np.ndarray, floor_mm: float) -> np.ndarray:
    """:func:`select_correspondences` (factor 3, trim 0.2) on every row of ``d`` (c, m)."""
    limit = np.maximum(floor_mm, 3.0 * np.median(d, axis=1))
    keep = d <= limit[:, None]
    n = keep.sum(axis=1)
    srt = np.sort(np.where(keep, d, float(d.max()) + 1.0), axis=1)
    q = np.maximum(n - 1, 0) * 0.8  # np.quantile's linear rule at 1 - 0.2
    lo = np.floor(q).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
    r = np.arange(len(d))
    cut = srt[r, lo] + (q - lo) * (srt[r, hi] - srt[r, lo])
    trim = n > 6
    return keep & (~trim[:, None] | (d <= cut[:, None]))


def _same_pose(T1: np.ndarray, T2: np.ndarray, points: np.ndarray, tol_mm: float = 0.2) -> bool:
    """True when two transforms move ``points`` to within ``tol_mm`` of each other."""
    d = apply_transform(T1, points) - apply_transform(T2, points)
    return bool(np.max(np.linalg.norm(d, axis=1)) <= tol_mm)


def _extents(X: np.ndarray, axes: np.ndarray, *, robust: bool) -> np.ndarray:
    proj = (X - X.mean(axis=0)) @ axes
    if robust:
        lo, hi = np.percentile(proj, [0.5, 99.5], axis=0)
    else:
        lo, hi = proj.min(axis=0), proj.max(axis=0)
    return hi - lo


def _scale_message(ratio: float, scan_ext: float, nom_ext: float) -> str:
    base = f"scan extent {scan_ext:.4g} vs nominal {nom_ext:.4g} (ratio {ratio:.4g})"
    for unit, r in _UNIT_RATIOS.items():
        if abs(ratio / r - 1.0) < 0.15:
            return (
                f"scan looks like {unit}: extent {scan_ext:.4g} vs nominal {nom_ext:.4g} mm; "
                "convert the scan to millimetres"
            )
        if abs(ratio * r - 1.0) < 0.15:
            return (
                f"nominal looks like {unit}: extent {nom_ext:.4g} vs scan {scan_ext:.4g} mm; "
                "convert the nominal to millimetres"
            )
    return f"scale mismatch: {base}; both must be in millimetres"


def _checked_root_hint(root_hint) -> tuple[np.ndarray, np.ndarray] | None:
    """``root_hint`` as two finite (3,) points, or None."""
    if root_hint is None:
        return None
    try:
        hs, hn = (np.asarray(h, dtype=np.float64) for h in root_hint)
    except (TypeError, ValueError):
        raise BladeCamInputError(
            "root_hint: expected (scan_point, nominal_point), two (3,) points"
        ) from None
    if (
        hs.shape != (3,)
        or hn.shape != (3,)
        or not (np.isfinite(hs).all() and np.isfinite(hn).all())
    ):
        raise BladeCamInputError(
            "root_hint: expected (scan_point, nominal_point), two finite (3,) points"
        )
    return hs, hn


@dataclass(frozen=True, eq=False)
class _Search:
    """What the candidate search of one alignment shares.

    Parameters
    ----------
    screen : (s, 3) float
        Scan points of the quick screening ICP.
    samples : (y, 3) float
        Surface samples of the nominal, in ``tree``.
    tree : cKDTree
    inlier_mm : float
        Distance below which a scan point counts as on the nominal.
    diag : float
        Nominal bounding-box diagonal (mm).
    hint : tuple of two (3,) float or None
    """

    screen: np.ndarray
    samples: np.ndarray
    tree: cKDTree
    inlier_mm: float
    diag: float
    hint: tuple[np.ndarray, np.ndarray] | None

    def allowed(self, T: np.ndarray) -> bool:
        """Whether ``T`` takes the hint's scan point near its nominal point."""
        if self.hint is None:
            return True
        moved = apply_transform(T, self.hint[0][None])[0]
        return bool(np.linalg.norm(moved - self.hint[1]) <= 0.25 * self.diag)

    def screened(self, starts: list[np.ndarray]) -> list[tuple[float, np.ndarray]]:
        """Quick trimmed ICP of every start on the samples; (median distance, pose) each."""
        if not starts:
            return []
        out = _tree_icp(
            self.screen,
            self.samples,
            self.tree,
            np.array(starts),
            REGISTRATION.coarse_refine_iterations,
            self.inlier_mm,
        )
        moved = np.einsum("cij,kj->cki", out[:, :3, :3], self.screen) + out[:, None, :3, 3]
        d = self.tree.query(moved)[0]
        return [(float(s), T) for s, T in zip(np.median(d, axis=1), out, strict=True)]


def _principal_starts(search: _Search, frames) -> list[np.ndarray]:
    """The 24 proper orientations mapping the scan's principal frame onto the nominal's."""
    mean_n, axes_n, mean_s, axes_s = frames
    starts = []
    for M in proper_signed_permutations():
        R = axes_n @ M @ axes_s.T
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = mean_n - R @ mean_s
        if search.allowed(T):
            starts.append(T)
    return starts


def _shifted_starts(search: _Search, best: list, axes_n: np.ndarray, ext_n: np.ndarray) -> list:
    """The best orientations again, shifted along the nominal's principal axes.

    The scan's centroid is biased by unscanned faces (platform underside, deposit), which
    can trap the fit in a slid position.
    """
    tol = REGISTRATION
    starts = []
    for _, T0 in best[: tol.coarse_shift_orientations]:
        for axis in range(3):
            for frac in tol.coarse_shift_fractions:
                for sign in (1.0, -1.0):
                    T = T0.copy()
                    T[:3, 3] += sign * frac * ext_n[axis] * axes_n[:, axis]
                    if search.allowed(T):
                        starts.append(T)
    return starts


def _distinct_candidates(search: _Search, pool: list, query: MeshQuery) -> list:
    """Plausible screened poses rescored on the triangles, duplicates of a pose dropped.

    The sparse samples' distances only rank coarsely (their spacing dominates).
    """
    pool = sorted(pool, key=lambda item: item[0])
    plausible = [T for score, T in pool if score <= 2.0 * pool[0][0] + search.inlier_mm]
    rescored = sorted(
        (
            (float(np.median(query.closest(apply_transform(T, search.screen)).distance)), T)
            for T in plausible
        ),
        key=lambda item: item[0],
    )
    candidates: list[tuple[float, np.ndarray]] = []
    for score, T in rescored:
        if all(not _same_pose(T, T2, search.screen) for _, T2 in candidates):
            candidates.append((score, T))
    return candidates


def _refine_candidates(search: _Search, candidates: list, S: np.ndarray, query: MeshQuery):
    """Point-to-plane ICP of the best few candidates on the triangles.

    Returns
    -------
    best : (score, inlier fraction, (4, 4) pose) or None
        The lowest median distance.
    refined : list of (score, (4, 4) pose)
        Every refined candidate.
    """
    tol = REGISTRATION
    config = RigidIcpConfig(
        max_iterations=2 * tol.coarse_refine_iterations,
        root_iterations=0,
        trim_fraction=0.2,
        reject_median_factor=3.0,
        reject_floor_mm=search.inlier_mm,
        update_tolerance_mm=1e-5 * search.diag,
        sample_points=None,
    )
    best = None
    refined: list[tuple[float, np.ndarray]] = []
    distinct = 0
    # Candidates that converge onto a pose already refined do not count: on a squat blade
    # (a 20 mm airfoil on a 50 x 35 mm platform) the two best screened starts both slid to
    # one pose and the third to the platform's underside (2.4 mm off along the span), while
    # the fourth and fifth lay 0.4 mm from the truth (median 0.015 mm once refined).
    for _, T0 in candidates[: tol.coarse_exact_tries]:
        if distinct >= tol.coarse_exact_candidates:
            break
        try:
            fit = rigid_icp(S, query, init=T0, config=config)
        except RegistrationError:
            continue
        d = query.closest(apply_transform(fit.transform, S)).distance
        score = float(np.median(d))
        distinct += all(not _same_pose(fit.transform, T2, S) for _, T2 in refined)
        refined.append((score, fit.transform))
        if best is None or score < best[0]:
            best = (score, float(np.mean(d <= search.inlier_mm)), fit.transform)
    return best, refined


def _farthest_points(X: np.ndarray, k: int, rng) -> np.ndarray:
    """Indices of ``k`` farthest-point samples of ``X`` (the first one random)."""
    idx = [int(rng.integers(len(X)))]
    d = np.linalg.norm(X - X[idx[0]], axis=1)
    for _ in range(min(k, len(X)) - 1):
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(X - X[idx[-1]], axis=1))
    return np.array(idx)


def _quantile_select(quantile: float):
    """Keep each start's pairs up to its ``quantile`` distance (an assumed least overlap)."""

    def select(d: np.ndarray) -> np.ndarray:
        return d <= np.quantile(d, quantile, axis=1)[:, None]

    return select


def _patch_starts(S: np.ndarray, mean_n, axes_n, radius: float, rng) -> list[np.ndarray]:
    """The nominal's principal frame on the principal frames of scan patches.

    A scan holding more than the nominal (platform, fixture, clamp) has principal axes and
    centroid of its own (tiny airfoil-only nominal vs the scan with its platform: 26 degrees
    off); a patch of the nominal's size centred on a farthest-point sample that lies on the
    blade is within a few degrees (2.3 measured).
    """
    tol = PARTIAL_OVERLAP
    starts = []
    for i in _farthest_points(S, tol.patch_seeds, rng):
        patch = S[np.linalg.norm(S - S[i], axis=1) < radius]
        if len(patch) < tol.min_patch_points:
            continue
        axes_p, centre = principal_frame(np.cov(patch.T)), patch.mean(axis=0)
        for M in proper_signed_permutations():
            R = axes_n @ M @ axes_p.T
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = mean_n - R @ centre
            starts.append(T)
    return starts


def _partial_overlap(search: _Search, S, query: MeshQuery, mean_n, cov_n, axes_n, rng):
    """Best pose when only part of the scan is on the nominal (quantile-trimmed scores).

    Returns
    -------
    (score, inlier fraction, (4, 4) pose) or None
        ``score`` the ``PARTIAL_OVERLAP.quantile`` distance of the scan sample.
    """
    tol = PARTIAL_OVERLAP
    radius = tol.patch_radius_factor * float(np.sqrt(np.trace(cov_n)))
    starts = [T for T in _patch_starts(S, mean_n, axes_n, radius, rng) if search.allowed(T)]
    if not starts:
        return None
    select = _quantile_select(tol.quantile)
    screen = search.screen[:: max(1, len(search.screen) // tol.screen_points)]
    bound = tol.bound_fraction * search.diag
    out = _tree_icp(
        screen, search.samples, search.tree, np.array(starts), tol.iterations, 0.0, select, bound
    )
    moved = np.einsum("cij,kj->cki", out[:, :3, :3], screen) + out[:, None, :3, 3]
    d = np.minimum(search.tree.query(moved, distance_upper_bound=bound)[0], 2.0 * bound)
    scores = np.quantile(d, tol.quantile, axis=1)
    order = np.argsort(scores)[: tol.refined_candidates]
    order = order[scores[order] <= 3.0 * search.inlier_mm]  # as the principal-frame screen
    fine = []
    for T in out[order]:
        try:
            fine.append(_annealed_icp(S, query, T, search.diag, quick=True))
        except RegistrationError:  # too few pairs within the first distance
            continue
    # the most points close to the surface wins: a low quantile alone cannot tell a pose
    # fitting 40 % of the scan from a flipped one fitting 30 % (a near-symmetric blade)
    best, most = None, -1.0  # None: no start brings a quarter of the scan near
    for T in fine:
        d = query.closest(apply_transform(T, S)).distance
        close = float(np.mean(d <= tol.close_fraction * search.diag))
        if close > most:
            best, most = (
                (float(np.quantile(d, tol.quantile)), float(np.mean(d <= search.inlier_mm)), T),
                close,
            )
    return best


def on_nominal(points, query: MeshQuery, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The part of a partially overlapping scan that lies on the nominal, and its pose.

    From a partial-overlap coarse pose (:attr:`CoarseAlignment.partial`), rigid ICP runs
    with an absolute rejection distance shrinking over ``PARTIAL_OVERLAP.anneal_fractions``
    of the nominal's diagonal (the scan's platform or fixture lies farther than the
    blade's own points once the pose is close); then the points within
    ``PARTIAL_OVERLAP.keep_fraction`` of the diagonal of the nominal (the deposit and the
    deformation stay inside it) are kept.

    Parameters
    ----------
    points : (k, 3) float
        Scan points, scan frame.
    query : MeshQuery
        On the nominal.
    transform : (4, 4) float
        Scan -> nominal pose to start from.

    Returns
    -------
    transform : (4, 4) float
        Refined scan -> nominal pose.
    keep : (k,) bool
        Points on (near) the nominal.
    """
    P = as_points(points, name="points", min_count=10)
    diag = float(np.linalg.norm(np.ptp(query.vertices, axis=0)))
    T = _annealed_icp(P, query, np.asarray(transform, dtype=np.float64), diag)
    d = query.closest(apply_transform(T, P)).distance
    return T, d <= PARTIAL_OVERLAP.keep_fraction * diag


def _annealed_icp(
    P: np.ndarray, query: MeshQuery, T: np.ndarray, diag: float, *, quick: bool = False
) -> np.ndarray:
    """Rigid ICP runs rejecting pairs beyond ``PARTIAL_OVERLAP.anneal_fractions`` x diag.

    ``quick``: a few iterations per run to a looser tolerance (ranking candidates).
    """
    tol = PARTIAL_OVERLAP
    for fraction in tol.anneal_fractions:
        config = RigidIcpConfig(max_distance_mm=fraction * diag)
        if quick:
            config = RigidIcpConfig(
                max_distance_mm=fraction * diag,
                max_iterations=tol.quick_iterations,
                update_tolerance_mm=tol.quick_tolerance_fraction * diag,
            )
        T = rigid_icp(P, query, init=T, config=config).transform
    return T


def coarse_align(
    points,
    vertices,
    faces,
    *,
    root_hint=None,
    query: MeshQuery | None = None,
    seed: int = 0,
) -> CoarseAlignment:
    """Coarse rigid alignment of scan points to the nominal mesh (no manual picking).

    The 24 orientations of the principal frames are screened by a quick trimmed ICP
    against surface samples (k-d tree), the best ones retried from shifted starts, the
    plausible poses rescored on the triangles and the best few refined by point-to-plane
    ICP; the lowest median distance wins.

    Parameters
    ----------
    points : (k, 3) float
        Scan points in the scan frame (any rigid pose).
    vertices : (n, 3) float
        Nominal vertices.
    faces : (m, 3) int
        Nominal triangles.
    root_hint : tuple of two (3,) float, optional
        ``(scan_point, nominal_point)``: a point near the blade root in each frame.
        Candidates that map the scan point farther than a quarter of the nominal's
        diagonal from the nominal point are skipped.
    query : MeshQuery, optional
        Prebuilt query on ``(vertices, faces)``.
    seed : int
        Seed of the scan subsample.

    Returns
    -------
    CoarseAlignment

    Raises
    ------
    BladeCamInputError
        Bad arrays or ``root_hint``.
    RegistrationError
        Scale mismatch between scan and nominal, or no candidate fits well.
    """
    P = as_points(points, name="points", min_count=10)
    V, F = as_mesh(vertices, faces, name="nominal")
    hint = _checked_root_hint(root_hint)
    query = query or MeshQuery(V, F)
    nominal = _NominalFrame.of(V, F)
    pieces = separate_pieces(P, seed=seed)
    if len(pieces) < 2:
        res = _coarse(P, V, F, nominal, query, hint, seed)
        if res.partial or _clean_fit(res):
            return res
        # many points off the nominal but touching the blade (a clamp, a plate): the
        # partial-overlap search too, the pose with the most points on the nominal wins
        try:
            alt = _coarse(P, V, F, nominal, query, hint, seed, partial_only=True)
        except RegistrationError:
            return res
        return max((res, alt), key=lambda r: _points_on(P, query, r.transform, seed))
    # A scan of separate pieces (the blade and a fixture apart from it): the whole scan
    # and each piece on its own; the pose bringing the most scan points onto the nominal
    # wins (the whole scan's principal frame and centroid are biased by the fixture: a
    # pose 8 mm off passed the median score with 17 % of the points on a far fixture).
    # The whole scan is tried too unless a piece fits cleanly (its search is the slow one).
    first_error, found = None, []
    for idx in [*pieces, None]:
        if idx is None and any(not r.partial and _clean_fit(r) for *_, r in found):
            break
        try:
            res = _coarse(P if idx is None else P[idx], V, F, nominal, query, hint, seed)
        except RegistrationError as exc:
            first_error = first_error or exc
            continue
        found.append((_points_on(P, query, res.transform, seed), idx is not None, res))
    if not found:
        raise first_error
    _, piece, best = max(found, key=lambda item: item[0])
    return replace(best, partial=best.partial or piece)


def _clean_fit(res: CoarseAlignment) -> bool:
    """Most of the points fit: no clutter to look for."""
    return res.inlier_fraction >= REGISTRATION.coarse_clutter_inlier_fraction


def separate_pieces(points, *, seed: int = 0) -> list[np.ndarray]:
    """Indices of the scan's pieces that lie apart from each other (largest first).

    Connected components of a subsample of ``REGISTRATION.pieces_sample_points`` points
    joined within ``pieces_gap_spacings`` times its median nearest-neighbour spacing;
    every point belongs to the piece of its nearest subsample point. Pieces holding less
    than ``pieces_min_fraction`` of the points are left out (stray outliers); an empty
    list or one piece: the scan is one piece.

    Parameters
    ----------
    points : (k, 3) float
    seed : int
        Seed of the subsample.

    Returns
    -------
    list of (j,) int64 ndarray
    """
    tol = REGISTRATION
    P = np.asarray(points, dtype=np.float64)
    rng = np.random.default_rng(seed)
    m = min(len(P), tol.pieces_sample_points)
    sub = P[rng.choice(len(P), size=m, replace=False)] if m < len(P) else P
    tree = cKDTree(sub)
    spacing = float(np.median(tree.query(sub, k=2)[0][:, 1]))
    pairs = tree.query_pairs(tol.pieces_gap_spacings * spacing, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    count, label = connected_components(graph, directed=False)
    if count < 2:
        return []
    label = label[tree.query(P)[1]] if m < len(P) else label
    sizes = np.bincount(label, minlength=count)
    big = [c for c in np.argsort(sizes)[::-1] if sizes[c] >= tol.pieces_min_fraction * len(P)]
    return [np.flatnonzero(label == c) for c in big]


def _points_on(P: np.ndarray, query: MeshQuery, T: np.ndarray, seed: int) -> int:
    """Scan points (of a subsample) within ``PARTIAL_OVERLAP.close_fraction`` of the diagonal."""
    rng = np.random.default_rng(seed)
    sub = P[rng.choice(len(P), size=min(len(P), 5000), replace=False)]
    diag = float(np.linalg.norm(np.ptp(query.vertices, axis=0)))
    d = query.closest(apply_transform(T, sub)).distance
    return int(np.count_nonzero(d <= PARTIAL_OVERLAP.close_fraction * diag))


@dataclass(frozen=True)
class _NominalFrame:
    """The nominal's surface moments, principal axes and extents along them.

    Computed once per :func:`coarse_align`, whatever the number of scan pieces tried.
    """

    mean: np.ndarray
    cov: np.ndarray
    axes: np.ndarray
    extents: np.ndarray

    @classmethod
    def of(cls, V: np.ndarray, F: np.ndarray) -> _NominalFrame:
        mean, cov = surface_moments(V, F)
        axes = principal_frame(cov)
        return cls(mean, cov, axes, _extents(V, axes, robust=False))


def _coarse(P, V, F, nominal, query, hint, seed, *, partial_only=False) -> CoarseAlignment:
    """:func:`coarse_align` of validated inputs (one piece or the whole scan).

    ``nominal``: the :class:`_NominalFrame` of ``V, F``. ``partial_only``: only the
    partial-overlap search (as for a scan larger than the part).
    """
    tol = REGISTRATION
    rng = np.random.default_rng(seed)
    n_sample = min(len(P), tol.coarse_sample_points)
    S = P[np.sort(rng.choice(len(P), size=n_sample, replace=False))]

    axes_s = principal_frame(np.cov(P.T))
    ext_n = nominal.extents
    ext_s = _extents(P, axes_s, robust=True)
    ratio = float(ext_s[0] / max(ext_n[0], 1e-300))
    scale_message = f"coarse alignment: {_scale_message(ratio, ext_s[0], ext_n[0])}"
    if _refused_scale(ratio):
        raise RegistrationError(scale_message)
    if partial_only or ratio > tol.coarse_scale_ratio_limit:  # more than the part: try
        try:
            return _align(P, V, F, S, (nominal, axes_s), query, hint, ratio, rng, clutter=True)
        except RegistrationError as exc:
            raise RegistrationError(
                f"{scale_message} (or the scan holds more than the part and no part of it "
                f"fits the nominal: {str(exc).removeprefix('coarse alignment: ')})"
            ) from None
    return _align(P, V, F, S, (nominal, axes_s), query, hint, ratio, rng)


def _refused_scale(ratio: float) -> bool:
    """True for a scan/nominal extent ratio no clutter explains: a unit factor, or too far.

    A scan smaller than the nominal beyond ``coarse_scale_ratio_limit``, a ratio within 15 %
    of a unit factor either way (inches, centimetres, metres), or a scan more than
    ``coarse_clutter_ratio_limit`` times the nominal. A scan up to that much larger may hold
    a fixture or clamp far from the blade: the alignment is tried (partial overlap).
    """
    tol = REGISTRATION
    if ratio < 1.0 / tol.coarse_scale_ratio_limit or ratio > tol.coarse_clutter_ratio_limit:
        return True
    return any(abs(ratio * r - 1.0) < 0.15 for r in _UNIT_RATIOS.values())


def _align(P, V, F, S, frames, query, hint, ratio, rng, *, clutter=False) -> CoarseAlignment:
    """:func:`coarse_align` once the scale is accepted.

    ``frames``: the nominal's :class:`_NominalFrame` and the scan's principal axes (3, 3).
    ``clutter``: the scan is larger than the nominal (a fixture far from the blade), so its
    principal frame and centroid are not the blade's: only the partial-overlap search runs
    (a median score over the whole scan accepted a pose 8 mm off with 17 % clutter).
    """
    tol = REGISTRATION
    nominal, axes_s = frames
    mean_n, cov_n, axes_n, ext_n = nominal.mean, nominal.cov, nominal.axes, nominal.extents
    mean_s = P.mean(axis=0)

    diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    max_score = tol.coarse_max_score_fraction * diag
    # A sparse sample keeps the k-d tree fast for far-off starts (a dense sheet of samples
    # at similar distances is the k-d tree's worst case); a sliding-midpoint tree is faster
    # for the far queries of poor starts.
    Y = _surface_samples(V, F, tol.coarse_tree_points, rng)
    search = _Search(
        screen=S[:: max(1, len(S) // tol.coarse_screen_points)],
        samples=Y,
        tree=cKDTree(Y, balanced_tree=False, compact_nodes=False),
        inlier_mm=tol.coarse_inlier_fraction_of_diag * diag,
        diag=diag,
        hint=hint,
    )

    starts = _principal_starts(search, (mean_n, axes_n, mean_s, axes_s))
    tried = len(starts)
    screened = sorted(search.screened(starts), key=lambda item: item[0])
    if not screened:
        raise RegistrationError(
            "coarse alignment: no candidate orientation could be refined (root_hint excluded "
            "all of them?)"
        )

    def partial_or(message: str) -> CoarseAlignment:
        """The partial-overlap pose, or ``RegistrationError(message)``."""
        found = _partial_overlap(search, S, query, mean_n, cov_n, axes_n, rng)
        pt = PARTIAL_OVERLAP
        if found is None or found[0] > max_score or found[1] < pt.min_inlier_fraction:
            seen = "" if found is None else f" (the {100 * pt.quantile:.0f}% quantile "
            raise RegistrationError(
                f"{message}; nor does {100 * pt.min_inlier_fraction:.0f}% of it"
                + ("" if found is None else f"{seen}distance {found[0]:.3g} mm)")
            )
        return CoarseAlignment(
            transform=found[2],
            score_mm=found[0],
            inlier_fraction=found[1],
            candidates_tried=tried,
            scale_ratio=ratio,
            partial=True,
        )

    if clutter:
        return partial_or(
            "coarse alignment failed: no patch of the scan fits the nominal (the scan is "
            f"{ratio:.3g} x the nominal's extent)"
        )
    if screened[0][0] > 3.0 * max_score:
        return partial_or(
            f"coarse alignment failed: best median distance {screened[0][0]:.3g} mm (limit "
            f"{max_score:.3g} mm) over {tried} candidate orientations; the scan does not "
            "overlap the nominal"
        )
    starts = _shifted_starts(search, screened, axes_n, ext_n)
    tried += len(starts)
    candidates = _distinct_candidates(search, screened + search.screened(starts), query)
    best, refined = _refine_candidates(search, candidates, S, query)
    if best is None:
        raise RegistrationError(
            "coarse alignment: no candidate orientation could be refined"
            + (" (root_hint excluded all of them?)" if hint is not None else "")
        )
    score, inliers, T = best
    if score > max_score or inliers < tol.coarse_min_inlier_fraction:
        return partial_or(
            f"coarse alignment failed: best median distance {score:.3g} mm (limit "
            f"{max_score:.3g} mm), {100 * inliers:.0f}% of the scan within "
            f"{search.inlier_mm:.3g} mm (need {100 * tol.coarse_min_inlier_fraction:.0f}%); "
            "the scan does not overlap the nominal"
        )
    others = [sc for sc, T2 in refined if not _same_pose(T, T2, S, tol_mm=0.5)]
    return CoarseAlignment(
        transform=T,
        score_mm=score,
        inlier_fraction=inliers,
        candidates_tried=tried,
        scale_ratio=ratio,
        runner_up_mm=min(others) if others else float("inf"),
    )
