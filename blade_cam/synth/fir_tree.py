"""Fir-tree (multi-lobe dovetail) blade root: profile, closed structured mesh, CAD solid.

The root hangs under the platform. Its profile lies in the tangential-radial (y, z) plane,
symmetric about y = 0, and is extruded along the axial (x) direction. The half-width is a
piecewise-linear function of the depth below the platform underside: a straight shank,
then lobes that narrow towards the bottom, then a flat bottom. The top of the root shell
lies slightly inside the platform, as a CAD assembly exported body by body does (the
root is its own closed shell, not fused with the platform).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError


@dataclass(frozen=True)
class FirTreeDesign:
    """Fir-tree root dimensions (mm).

    Attributes
    ----------
    lobes : int
        Number of lobes (2 or 3).
    length_mm : float
        Axial (x) length of the extrusion, centred on the platform.
    shank_half_width_mm : float
        Half-width of the straight shank under the platform.
    shank_depth_mm : float
        Depth of the shank below the platform underside.
    lobe_half_width_mm : float
        Half-width of the first (widest) lobe; each next lobe is ``lobe_step_mm`` narrower.
    neck_half_width_mm : float
        Half-width of the first neck between two lobes (narrowing by ``lobe_step_mm``).
    lobe_step_mm : float
        Narrowing from one lobe (and neck) to the next.
    lobe_pitch_mm : float
        Depth of one lobe (flank up, crest, flank down).
    bottom_half_width_mm : float
        Half-width of the flat bottom.
    overlap_mm : float
        How far the top of the root shell reaches up into the platform.
    """

    lobes: int = 3
    length_mm: float = 46.0
    shank_half_width_mm: float = 6.5
    shank_depth_mm: float = 2.0
    lobe_half_width_mm: float = 9.5
    neck_half_width_mm: float = 6.0
    lobe_step_mm: float = 1.0
    lobe_pitch_mm: float = 4.0
    bottom_half_width_mm: float = 4.0
    overlap_mm: float = 0.5

    def __post_init__(self) -> None:
        if self.lobes not in (2, 3):
            raise BladeCamInputError(f"lobes: expected 2 or 3, got {self.lobes}")
        for name in (
            "length_mm",
            "shank_half_width_mm",
            "shank_depth_mm",
            "lobe_pitch_mm",
            "bottom_half_width_mm",
            "overlap_mm",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise BladeCamInputError(f"{name}: expected a positive length in mm, got {value}")
        narrowest_neck = self.neck_half_width_mm - (self.lobes - 2) * self.lobe_step_mm
        if narrowest_neck <= 0.5 or self.bottom_half_width_mm >= narrowest_neck + 1.5:
            raise BladeCamInputError(
                "neck_half_width_mm, lobe_step_mm, bottom_half_width_mm: the necks must stay "
                "wider than 0.5 mm and the bottom narrower than the last lobe"
            )

    def to_dict(self) -> dict:
        """Plain-dict form (for case.json)."""
        return asdict(self)

    @property
    def depth_mm(self) -> float:
        """Depth of the root below the platform underside."""
        return self.shank_depth_mm + self.lobes * self.lobe_pitch_mm

    def max_half_width_mm(self) -> float:
        """Largest half-width of the profile."""
        return float(max(self.lobe_half_width_mm, self.shank_half_width_mm))

    def key_points(self) -> np.ndarray:
        """Corners of the half-profile: ``(depth, half_width)`` rows, depth increasing.

        Depth is measured down from the platform underside; the first row is at
        ``-overlap_mm`` (inside the platform), the last at ``depth_mm`` (the flat bottom).
        """
        rows = [(-self.overlap_mm, self.shank_half_width_mm)]
        rows.append((self.shank_depth_mm, self.shank_half_width_mm))
        p = self.lobe_pitch_mm
        for i in range(self.lobes):
            d0 = self.shank_depth_mm + i * p
            lobe = self.lobe_half_width_mm - i * self.lobe_step_mm
            neck = self.neck_half_width_mm - i * self.lobe_step_mm
            last = i == self.lobes - 1
            rows.append((d0 + 0.375 * p, lobe))
            rows.append((d0 + 0.625 * p, lobe))
            rows.append((d0 + p, self.bottom_half_width_mm if last else neck))
        return np.asarray(rows, dtype=np.float64)


def half_profile(design: FirTreeDesign, step_mm: float) -> np.ndarray:
    """Half-profile sampled about every ``step_mm`` of arc length, corners kept.

    Parameters
    ----------
    design : FirTreeDesign
    step_mm : float

    Returns
    -------
    (K, 2) float ndarray
        ``(depth, half_width)``, depth strictly increasing.
    """
    key = design.key_points()
    out = [key[:1]]
    for a, b in zip(key[:-1], key[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_mm)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.vstack(out)


def fir_tree_mesh(
    design: FirTreeDesign,
    *,
    underside_z_mm: float,
    centre_xy_mm: tuple[float, float] = (0.0, 0.0),
    step_mm: float = 1.5,
    columns: int = 7,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed, outward-oriented structured mesh of the fir-tree root.

    Parameters
    ----------
    design : FirTreeDesign
    underside_z_mm : float
        Height of the platform underside (the root hangs below it).
    centre_xy_mm : tuple of float
        Platform centre; the root is centred on it.
    step_mm : float
        Target edge length along the profile and the extrusion.
    columns : int
        Points across the profile at each depth (end faces and top/bottom faces).

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (m, 3) int64 ndarray
    """
    if not step_mm > 0 or columns < 2:
        raise BladeCamInputError(
            f"step_mm, columns: expected step_mm > 0 and columns >= 2, got {step_mm}, {columns}"
        )
    prof = half_profile(design, step_mm)
    k = len(prof)
    eta = np.linspace(-1.0, 1.0, columns)
    # end-face grid in (y, z): row i = depth i, column j across
    gy = prof[:, 1:2] * eta[None, :]
    gz = np.broadcast_to((underside_z_mm - prof[:, 0])[:, None], gy.shape)
    n_x = max(2, int(np.ceil(design.length_mm / step_mm)))
    xs = centre_xy_mm[0] + design.length_mm * (np.linspace(0.0, 1.0, n_x + 1) - 0.5)
    grid_idx = np.arange(k * columns).reshape(k, columns)
    # boundary loop of the grid: top row left->right, right column down, bottom row
    # right->left, left column up (counter-clockwise seen from +x in (y, z))
    loop = np.concatenate(
        [
            grid_idx[0, :],
            grid_idx[1:, -1],
            grid_idx[-1, -2::-1],
            grid_idx[-2:0:-1, 0],
        ]
    )
    m = len(loop)
    loop_yz = np.column_stack([gy.ravel()[loop], gz.ravel()[loop]])
    verts = []
    rings = []
    count = 0
    cap_faces = []
    for i, x in enumerate(xs):
        if i in (0, n_x):
            pts = np.column_stack(
                [np.full(k * columns, x), gy.ravel() + centre_xy_mm[1], gz.ravel()]
            )
            idx = count + grid_idx
            verts.append(pts)
            rings.append(idx.ravel()[loop])
            q00, q01 = idx[:-1, :-1], idx[:-1, 1:]
            q10, q11 = idx[1:, :-1], idx[1:, 1:]
            tri = np.vstack(
                [
                    np.stack([q00, q10, q11], axis=-1).reshape(-1, 3),
                    np.stack([q00, q11, q01], axis=-1).reshape(-1, 3),
                ]
            )
            cap_faces.append((tri, -1.0 if i == 0 else 1.0))
            count += k * columns
        else:
            pts = np.column_stack([np.full(m, x), loop_yz[:, 0] + centre_xy_mm[1], loop_yz[:, 1]])
            verts.append(pts)
            rings.append(count + np.arange(m))
            count += m
    V = np.vstack(verts)
    side = []
    for a, b in zip(rings[:-1], rings[1:], strict=True):
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        side.append(np.column_stack([a, a1, b1]))
        side.append(np.column_stack([a, b1, b]))
    side = np.vstack(side)
    # orient: lateral faces point away from the profile's centre line, caps along -+x
    centre_z = underside_z_mm - 0.5 * (prof[0, 0] + prof[-1, 0])
    n0 = _normal(V, side[:1])[0]
    c0 = V[side[0]].mean(axis=0)
    out_dir = np.array([0.0, c0[1] - centre_xy_mm[1], c0[2] - centre_z])
    if n0 @ out_dir < 0:
        side = side[:, ::-1]
    faces = [side]
    for tri, sign in cap_faces:
        if _normal(V, tri[:1])[0, 0] * sign < 0:
            tri = tri[:, ::-1]
        faces.append(tri)
    return V, np.vstack(faces).astype(np.int64)


def _normal(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    t = V[F]
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def fir_tree_solid(design: FirTreeDesign, *, underside_z_mm: float, centre_xy_mm=(0.0, 0.0)):
    """CadQuery solid of the root: the closed profile extruded along x.

    Parameters
    ----------
    design : FirTreeDesign
    underside_z_mm : float
    centre_xy_mm : tuple of float

    Returns
    -------
    cadquery.Solid
    """
    import cadquery as cq

    key = design.key_points()
    right = [(float(w), float(underside_z_mm - d)) for d, w in key]
    left = [(-y, z) for y, z in right[::-1]]
    pts = [(y + centre_xy_mm[1], z) for y, z in right + left]
    wire = cq.Wire.makePolygon(
        [cq.Vector(centre_xy_mm[0] - 0.5 * design.length_mm, y, z) for y, z in pts], close=True
    )
    face = cq.Face.makeFromWires(wire)
    return cq.Solid.extrudeLinear(face, cq.Vector(design.length_mm, 0.0, 0.0))
