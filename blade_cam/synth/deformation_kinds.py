"""Service deformations beyond the untwist/bend/camber family, as displacement fields.

Each kind is a frozen parameter dataclass; :meth:`DeformationSpec.build` anchors the kinds to a
nominal blade (any mesh or point set of the blade frame: z = span, platform top at z = 0) and
returns a :class:`LocalDeformation` whose :meth:`~LocalDeformation.displacement` can be
evaluated at arbitrary points (mesh vertices of any nominal, scan points, tet nodes). Every
field is exactly zero at and below the platform (z <= 0) and at least C1 everywhere; the
displacements are added to the positions of the nominal (small-displacement superposition).

Kinds (default magnitudes are those of the reference case of issue 9, :data:`COMBINATIONS`
``"mixed"`` = dent + curl + mode2):

- ``dent`` :class:`PlateDent`: a foreign-object dent of a thin plate. Both faces move
  together along the flank normal by ``amplitude * (1 - (r / radius)^2)^3`` (C2, compact), r
  the distance from the dent axis (0.08 mm deep, 3 mm radius, mid-span, mid-chord,
  pressure flank). The peak displacement equals the amplitude at the centre.
- ``curl`` :class:`CornerCurl`: a tip corner curling off the section, ``amplitude *
  (z / span)^3 * (x / extent)^2`` along the section normal, x the chordwise distance into the
  last ``extent`` (40 %) of chord from the TE (or LE) (0.15 mm at the TE tip corner).
- ``mode2`` / ``torsion2`` :class:`SpanMode`: the second clamped-free Euler-Bernoulli mode
  shape (node at 78 % span) as a flapwise (normal to the tip chord) translation of the
  sections, or as a rotation of the sections about the stacking line (0.06 mm at the tip;
  for torsion the tip LE/TE move by the amplitude). The torsion shape uses the clamped
  (zero-slope) mode shape too: a free shaft's ``sin(3 pi z / 2 span)`` kinks at the root.
- ``chordwise`` :class:`ChordwiseBending`: plate bending across the chord in each section's
  own frame, ``amplitude * (z / span)^2 * (2 s - 1)^2`` along the section normal (s the chord
  fraction; the edges move by the amplitude relative to mid-chord at the tip; 0.05 mm).
- ``fem`` (:mod:`blade_cam.synth.fem`): a linear-elastic solve of the blade solid (built by
  :func:`blade_cam.synth.case.make_case`, which has the solid).

Span-wise creep stretch (growth of the blade along z under the weld) is not a kind: no scan of
the deposited blade can see it (the damaged tip is rebuilt to the nominal height), so it is
left out of the kinds and of every accuracy figure.

The section frames (leading and trailing edge of each section, smooth in z) are taken from
the nominal points alone (:func:`section_frames`), so foreign nominals (other meshers,
Rotor 37, separate shells) anchor the same way.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.tolerances import SYNTH

SIDES = ("pressure", "suction")
EDGES = ("LE", "TE")
MODE_KINDS = ("bending", "torsion")

#: Euler-Bernoulli clamped-free beam: beta_n L of the first three modes.
_BETA = (1.875104068711961, 4.694091132974175, 7.854757438237613)


def _finite(obj) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, float | int) and not isinstance(v, bool) and not np.isfinite(v):
            raise BladeCamInputError(f"{f.name}: expected a finite number, got {v}")


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise BladeCamInputError(f"{name}: expected a positive value, got {value}")


def _fraction(name: str, value: float, lo: float = 0.0, hi: float = 1.0) -> None:
    if not lo <= value <= hi:
        raise BladeCamInputError(f"{name}: expected a value in [{lo}, {hi}], got {value}")


def _choice(name: str, value, choices) -> None:
    if value not in choices:
        raise BladeCamInputError(
            f"{name}: unknown value {value!r} (expected one of {', '.join(choices)})"
        )


@dataclass(frozen=True)
class PlateDent:
    """A local dent of the blade plate (both faces move together).

    Attributes
    ----------
    amplitude_mm : float
        Displacement at the dent centre, mm; positive pushes the flank ``side`` inwards (and
        the opposite face outwards with it).
    radius_mm : float
        Radius of the dent's support (the field is zero beyond it), mm.
    span_fraction, chord_fraction : float
        Centre position: height over the span and fraction of the chord from the LE.
    side : {"pressure", "suction"}
        Flank hit (the concave / convex side of the section).
    depth_mm : float
        Half length of the dent's support along its axis (flat within, C1 taper to twice):
        must cover the blade's thickness so both faces move, mm.
    """

    amplitude_mm: float = 0.08
    radius_mm: float = 3.0
    span_fraction: float = 0.5
    chord_fraction: float = 0.5
    side: str = "pressure"
    depth_mm: float = 6.0
    kind: str = field(default="dent", init=False)

    def __post_init__(self) -> None:
        _finite(self)
        _positive("radius_mm", self.radius_mm)
        _positive("depth_mm", self.depth_mm)
        _fraction("span_fraction", self.span_fraction)
        _fraction("chord_fraction", self.chord_fraction)
        _choice("side", self.side, SIDES)


@dataclass(frozen=True)
class CornerCurl:
    """Curl of a tip corner: ``amplitude * (z/span)^span_exponent * (x/extent)^chord_exponent``.

    Attributes
    ----------
    amplitude_mm : float
        Displacement of the tip corner (z = span, at the edge) along the section normal
        (towards the suction side for a positive value), mm.
    edge : {"LE", "TE"}
    chord_extent : float
        Fraction of the chord, from the edge, that curls (0.4: the last 40 %).
    span_exponent, chord_exponent : float
        Growth exponents (>= 2 keeps the field C1 at the platform and at the curl line).
    """

    amplitude_mm: float = 0.15
    edge: str = "TE"
    chord_extent: float = 0.4
    span_exponent: float = 3.0
    chord_exponent: float = 2.0
    kind: str = field(default="curl", init=False)

    def __post_init__(self) -> None:
        _finite(self)
        _choice("edge", self.edge, EDGES)
        _fraction("chord_extent", self.chord_extent, 1e-3, 1.0)
        for name in ("span_exponent", "chord_exponent"):
            if getattr(self, name) < 2.0:
                raise BladeCamInputError(f"{name}: expected >= 2 (C1), got {getattr(self, name)}")


@dataclass(frozen=True)
class SpanMode:
    """A higher span mode: clamped-free beam mode shape ``phi_n(z/span) / phi_n(1)``.

    Attributes
    ----------
    amplitude_mm : float
        Tip displacement (bending) or displacement of the tip LE/TE by the rotation
        (torsion: tip angle = amplitude / half tip chord), mm.
    mode : {"bending", "torsion"}
        Flapwise translation normal to the tip chord, or rotation about the stacking line.
    order : {1, 2, 3}
        Mode number (2: one node, at 78 % span).
    """

    amplitude_mm: float = 0.06
    mode: str = "bending"
    order: int = 2
    kind: str = field(default="mode", init=False)

    def __post_init__(self) -> None:
        _finite(self)
        _choice("mode", self.mode, MODE_KINDS)
        if self.order not in (1, 2, 3):
            raise BladeCamInputError(f"order: expected 1, 2 or 3, got {self.order!r}")


@dataclass(frozen=True)
class ChordwiseBending:
    """Plate bending across the chord: ``amplitude * (z/span)^p * (2 s - 1)^2`` (s chord fraction).

    Attributes
    ----------
    amplitude_mm : float
        Displacement of the tip LE and TE relative to mid-chord, along the section normal, mm.
    span_exponent : float
        Spanwise growth exponent ``p`` (>= 2).
    """

    amplitude_mm: float = 0.05
    span_exponent: float = 2.0
    kind: str = field(default="chordwise", init=False)

    def __post_init__(self) -> None:
        _finite(self)
        if self.span_exponent < 2.0:
            raise BladeCamInputError(f"span_exponent: expected >= 2 (C1), got {self.span_exponent}")


@dataclass(frozen=True)
class FemLoad:
    """Linear-elastic (FEM) deformation of the blade solid; solved in :mod:`blade_cam.synth.fem`.

    Attributes
    ----------
    tip_displacement_mm : float
        The solution is scaled so the largest tip displacement is this (0.3-0.6 mm), mm.
    pressure_share : float
        Share of the pressure-side load in the tip displacement of the unscaled sum
        (the rest: centrifugal body load), in [0, 1].
    mesh_size_mm : float
        Target tetrahedron size of the gmsh mesh, mm.
    seed : int
        Seed of the load jitter (pressure distribution over span and chord).
    """

    tip_displacement_mm: float = 0.45
    pressure_share: float = 0.7
    mesh_size_mm: float = 2.5
    seed: int = 0
    kind: str = field(default="fem", init=False)

    def __post_init__(self) -> None:
        _finite(self)
        _positive("tip_displacement_mm", self.tip_displacement_mm)
        _positive("mesh_size_mm", self.mesh_size_mm)
        _fraction("pressure_share", self.pressure_share)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise BladeCamInputError(f"seed: expected a non-negative integer, got {self.seed!r}")


Kind = PlateDent | CornerCurl | SpanMode | ChordwiseBending | FemLoad

#: Named kinds with their default parameters (``make-case --deformation NAME``).
KINDS: dict[str, Kind] = {
    "dent": PlateDent(),
    "curl": CornerCurl(),
    "le_curl": CornerCurl(edge="LE", amplitude_mm=0.1),
    "mode2": SpanMode(),
    "torsion2": SpanMode(mode="torsion", amplitude_mm=0.06),
    "chordwise": ChordwiseBending(),
    "fem": FemLoad(),
}

#: Named combinations. ``mixed``: the reference case of issue 9 (0.08 mm dent of 3 mm radius
#: mid-span on the pressure flank, 0.15 mm TE tip-corner curl, 0.06 mm second bending mode),
#: added to the preset's untwist/bending.
COMBINATIONS: dict[str, tuple[str, ...]] = {
    "mixed": ("dent", "curl", "mode2"),
    "modes": ("mode2", "torsion2", "chordwise"),
}

#: Named kinds that replace the untwist/bend/camber field instead of adding to it.
#: ``paper_fem``: the FEM deformation alone, as in the paper's ANSYS case.
ALONE: dict[str, tuple[str, ...]] = {"paper_fem": ("fem",)}

#: Every name :meth:`DeformationSpec.parse` (and ``make-case --deformation``) accepts.
NAMES = (*KINDS, *COMBINATIONS, *ALONE)

_CLASSES = {
    "dent": PlateDent,
    "curl": CornerCurl,
    "mode": SpanMode,
    "chordwise": ChordwiseBending,
    "fem": FemLoad,
}


def kind_to_dict(k: Kind) -> dict:
    """Plain-dict form of a kind (``kind`` names its class)."""
    return asdict(k)


def kind_from_dict(d: dict) -> Kind:
    """Inverse of :func:`kind_to_dict`."""
    d = dict(d)
    name = d.pop("kind", None)
    if name not in _CLASSES:
        raise BladeCamInputError(f"deformation kind: unknown kind {name!r}")
    try:
        return _CLASSES[name](**d)
    except TypeError as exc:
        raise BladeCamInputError(f"deformation kind {name}: {exc}") from None


@dataclass(frozen=True)
class DeformationSpec:
    """The extra deformation kinds of a case (added to the untwist/bend/camber field).

    Attributes
    ----------
    kinds : tuple of kind dataclasses
    family : bool
        Keep the preset's untwist/bend/camber field (False: the kinds alone).
    """

    kinds: tuple = ()
    family: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "kinds", tuple(self.kinds))
        for k in self.kinds:
            if not isinstance(k, tuple(_CLASSES.values())):
                raise BladeCamInputError(f"deformation: not a deformation kind: {k!r}")

    @classmethod
    def parse(cls, value) -> DeformationSpec:
        """A spec from names (:data:`KINDS`, :data:`COMBINATIONS`), kinds, or a spec.

        Parameters
        ----------
        value : None, str, DeformationSpec, kind, or sequence of str / kinds
        """
        if value is None:
            return cls()
        if isinstance(value, DeformationSpec):
            return value
        if isinstance(value, (str, *_CLASSES.values())):
            value = (value,)
        kinds: list = []
        family = True
        for item in value:
            if isinstance(item, str):
                if item in ALONE:
                    family = False
                    kinds.extend(KINDS[n] for n in ALONE[item])
                elif item in COMBINATIONS:
                    kinds.extend(KINDS[n] for n in COMBINATIONS[item])
                elif item in KINDS:
                    kinds.append(KINDS[item])
                else:
                    raise BladeCamInputError(
                        f"deformation: unknown kind {item!r} (expected one of {', '.join(NAMES)})"
                    )
            else:
                kinds.append(item)
        return cls(tuple(kinds), family=family)

    @property
    def fem(self) -> FemLoad | None:
        """The FEM kind, if any (at most one)."""
        found = [k for k in self.kinds if isinstance(k, FemLoad)]
        if len(found) > 1:
            raise BladeCamInputError("deformation: at most one fem kind per case")
        return found[0] if found else None

    @property
    def analytic(self) -> tuple:
        """The kinds that are closed-form fields (all but fem)."""
        return tuple(k for k in self.kinds if not isinstance(k, FemLoad))

    def to_dict(self) -> dict:
        """Plain-dict form (for case.json)."""
        return {"kinds": [kind_to_dict(k) for k in self.kinds], "family": self.family}

    @classmethod
    def from_dict(cls, d: dict) -> DeformationSpec:
        """Inverse of :meth:`to_dict`."""
        return cls(
            tuple(kind_from_dict(k) for k in d.get("kinds", [])),
            family=bool(d.get("family", True)),
        )

    def build(
        self, nominal_vertices: np.ndarray, *, span_mm: float, faces: np.ndarray | None = None
    ) -> LocalDeformation:
        """Anchor the analytic kinds to a nominal blade.

        Parameters
        ----------
        nominal_vertices : (n, 3) float
            Points of the nominal surface in the blade frame (platform top at z = 0).
        span_mm : float
        faces : (m, 3) int, optional
            Triangles of the nominal: the sections are then cut exactly (see
            :func:`section_frames`).

        Returns
        -------
        LocalDeformation
        """
        frames = section_frames(nominal_vertices, span_mm=span_mm, faces=faces)
        fields_ = tuple(_anchor(k, frames, nominal_vertices) for k in self.analytic)
        return LocalDeformation(frames=frames, fields=fields_)


# ---------------------------------------------------------------------------------------------
# section frames


@dataclass(frozen=True)
class SectionFrames:
    """Leading and trailing edge of the blade's sections as smooth (cubic) functions of z.

    Attributes
    ----------
    span_mm : float
    le_coeffs, te_coeffs : (4, 2) float ndarray
        ``numpy.polynomial.polynomial`` coefficients in ``z / span`` of the LE / TE x and y.
    suction_sign : float
        +1 or -1: the section normal ``suction_sign * rot90(TE - LE)`` points to the suction
        (convex) side.
    """

    span_mm: float
    le_coeffs: np.ndarray
    te_coeffs: np.ndarray
    suction_sign: float

    def at(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """LE point, unit chord direction, unit suction-side normal and chord length at heights z.

        Returns
        -------
        le : (n, 2), chord_dir : (n, 2), normal : (n, 2), chord : (n,)
        """
        zeta = np.asarray(z, dtype=np.float64) / self.span_mm
        le = np.polynomial.polynomial.polyval(zeta, self.le_coeffs).T.reshape(-1, 2)
        te = np.polynomial.polynomial.polyval(zeta, self.te_coeffs).T.reshape(-1, 2)
        d = te - le
        chord = np.linalg.norm(d, axis=1)
        u = d / chord[:, None]
        n = self.suction_sign * np.column_stack([-u[:, 1], u[:, 0]])
        return le, u, n, chord

    def chord_coordinates(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chord fraction s (0 at the LE, 1 at the TE) and suction-side offset t (mm).

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        s : (n,) float, t : (n,) float
        """
        p = np.asarray(points, dtype=np.float64)
        le, u, n, chord = self.at(p[:, 2])
        rel = p[:, :2] - le
        return np.sum(rel * u, axis=1) / chord, np.sum(rel * n, axis=1)

    def to_dict(self) -> dict:
        """Plain-dict form."""
        return {
            "span_mm": self.span_mm,
            "le_coeffs": self.le_coeffs.tolist(),
            "te_coeffs": self.te_coeffs.tolist(),
            "suction_sign": self.suction_sign,
        }


def _farthest_pair(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.spatial import ConvexHull

    hull = xy[ConvexHull(xy).vertices] if len(xy) > 3 else xy
    d = np.linalg.norm(hull[:, None, :] - hull[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    return hull[i], hull[j]


def _slab(v: np.ndarray, z: float, span: float) -> np.ndarray:
    """Points within a thin slab around height z (widened until it holds a section)."""
    band = SYNTH.section_band_fraction * span
    for _ in range(5):
        sel = v[np.abs(v[:, 2] - z) <= band]
        if len(sel) >= 12:
            return sel
        band *= 1.6
    raise BladeCamInputError(
        f"nominal_vertices: too few points near z = {z:.2f} mm to find the blade section"
    )


def _plane_cut(v: np.ndarray, edges: np.ndarray, z: float) -> np.ndarray:
    """Points where the mesh edges cross the plane at height z (the section polygon)."""
    z0, z1 = v[edges[:, 0], 2], v[edges[:, 1], 2]
    cross = (z0 - z) * (z1 - z) < 0
    a, b = v[edges[cross, 0]], v[edges[cross, 1]]
    t = (z - a[:, 2]) / (b[:, 2] - a[:, 2])
    return a + t[:, None] * (b - a)


def section_frames(
    nominal_vertices: np.ndarray,
    *,
    span_mm: float,
    n_stations: int = 16,
    faces: np.ndarray | None = None,
) -> SectionFrames:
    """Section frames of a nominal blade from its surface points (or triangles).

    At ``n_stations`` heights between 8 % and 95 % of the span the section's LE and TE are the
    farthest pair (in xy) of the section's points: the plane cut of the triangles when
    ``faces`` are given (exact on any mesh, also one whose vertex rings are not at constant
    height), else the vertices in a thin slab. The LE is the blunter end (thicker at 5 % of
    chord from the end); a cubic in z is fitted to each. The suction side is the side of the
    chord line the sections bulge to (mean offset of the points).

    Parameters
    ----------
    nominal_vertices : (n, 3) float
        Nominal surface points, blade frame (platform top at z = 0).
    span_mm : float
    n_stations : int
    faces : (m, 3) int, optional

    Returns
    -------
    SectionFrames
    """
    from blade_cam.io.validation import as_points

    v = as_points(nominal_vertices, name="nominal_vertices")
    if not (np.isfinite(span_mm) and span_mm > 0):
        raise BladeCamInputError(f"span_mm: expected a positive span in mm, got {span_mm}")
    zs = np.linspace(0.08, 0.95, n_stations) * span_mm
    edges = None
    if faces is not None:
        from blade_cam.geometry.mesh_ops import edges as mesh_edges
        from blade_cam.io.validation import as_mesh

        edges = mesh_edges(as_mesh(v, faces, name="nominal")[1])
    above = v[v[:, 2] > 0.04 * span_mm]  # never the platform, fillet or root
    a_pts, b_pts, votes, bulge = [], [], 0.0, 0.0
    for z in zs:
        cut = _plane_cut(v, edges, z) if edges is not None else np.empty((0, 3))
        sel = (cut if len(cut) >= 12 else _slab(above, z, span_mm))[:, :2]
        a, b = _farthest_pair(sel)
        if a_pts and np.linalg.norm(a - a_pts[-1]) > np.linalg.norm(b - a_pts[-1]):
            a, b = b, a  # the same end as the station below
        d = b - a
        c = np.linalg.norm(d)
        u = d / c
        n = np.array([-u[1], u[0]])
        s = (sel - a) @ u / c
        t = (sel - a) @ n
        thick_a = np.ptp(t[s < 0.05]) if np.any(s < 0.05) else 0.0
        thick_b = np.ptp(t[s > 0.95]) if np.any(s > 0.95) else 0.0
        votes += np.sign(thick_a - thick_b)
        a_pts.append(a)
        b_pts.append(b)
        bulge += np.mean(t) / c
    a_pts, b_pts = np.array(a_pts), np.array(b_pts)
    if votes < 0:  # the 'b' ends are the blunter: they are the leading edges
        a_pts, b_pts, bulge = b_pts, a_pts, -bulge
    zeta = zs / span_mm
    le_c = np.polynomial.polynomial.polyfit(zeta, a_pts, 3)
    te_c = np.polynomial.polynomial.polyfit(zeta, b_pts, 3)
    return SectionFrames(
        span_mm=float(span_mm),
        le_coeffs=np.asarray(le_c),
        te_coeffs=np.asarray(te_c),
        suction_sign=1.0 if bulge >= 0 else -1.0,
    )


# ---------------------------------------------------------------------------------------------
# fields


def _smoothstep_off(x: np.ndarray) -> np.ndarray:
    """1 for x <= 0, 0 for x >= 1, C1 cubic in between."""
    x = np.clip(x, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def beam_mode(zeta: np.ndarray, order: int) -> np.ndarray:
    """Clamped-free Euler-Bernoulli mode shape, normalised to 1 at the tip; 0 for zeta <= 0.

    Parameters
    ----------
    zeta : (n,) float
        Height over span.
    order : {1, 2, 3}

    Returns
    -------
    (n,) float ndarray
    """
    b = _BETA[order - 1]
    sigma = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))

    def phi(x):
        return np.cosh(b * x) - np.cos(b * x) - sigma * (np.sinh(b * x) - np.sin(b * x))

    z = np.clip(np.asarray(zeta, dtype=np.float64), 0.0, None)
    return phi(z) / phi(1.0)


@dataclass(frozen=True)
class DentField:
    """An anchored :class:`PlateDent`: centre on the flank, unit axis = inward flank normal."""

    params: PlateDent
    centre: np.ndarray
    axis: np.ndarray

    def displacement(self, points: np.ndarray, frames: SectionFrames) -> np.ndarray:
        """(n, 3) displacement at points (n, 3)."""
        p = self.params
        rel = np.asarray(points, dtype=np.float64) - self.centre
        along = rel @ self.axis
        radial = np.linalg.norm(rel - along[:, None] * self.axis, axis=1)
        r2 = np.clip(1.0 - (radial / p.radius_mm) ** 2, 0.0, None)
        w = r2**3 * _smoothstep_off(np.abs(along) / p.depth_mm - 1.0)
        w = np.where(points[:, 2] > 0.0, w, 0.0)
        return (p.amplitude_mm * w)[:, None] * self.axis

    def to_dict(self) -> dict:
        """Plain-dict form with the anchored geometry."""
        return {
            **kind_to_dict(self.params),
            "centre_mm": self.centre.tolist(),
            "axis": self.axis.tolist(),
        }


@dataclass(frozen=True)
class FrameField:
    """A kind whose field follows the section frames (curl, span mode, chordwise bending)."""

    params: Kind
    tip: dict

    def displacement(self, points: np.ndarray, frames: SectionFrames) -> np.ndarray:
        """(n, 3) displacement at points (n, 3)."""
        pts = np.asarray(points, dtype=np.float64)
        zeta = np.clip(pts[:, 2] / frames.span_mm, 0.0, None)
        out = np.zeros_like(pts)
        up = pts[:, 2] > 0.0
        p = self.params
        if isinstance(p, SpanMode):
            shape = beam_mode(zeta[up], p.order)
            if p.mode == "bending":
                n_tip = np.asarray(self.tip["normal"])
                out[up, :2] = (p.amplitude_mm * shape)[:, None] * n_tip
            else:
                theta = p.amplitude_mm / (0.5 * self.tip["chord_mm"]) * shape
                c = np.asarray(self.tip["axis_xy"])
                rel = pts[up, :2] - c
                cs, sn = np.cos(theta), np.sin(theta)
                out[up, 0] = (cs - 1.0) * rel[:, 0] - sn * rel[:, 1]
                out[up, 1] = sn * rel[:, 0] + (cs - 1.0) * rel[:, 1]
            return out
        s, _ = frames.chord_coordinates(pts[up])
        _, _, n, _ = frames.at(pts[up, 2])
        if isinstance(p, CornerCurl):
            x = (s - (1.0 - p.chord_extent)) if p.edge == "TE" else (p.chord_extent - s)
            x = np.clip(x / p.chord_extent, 0.0, None)
            mag = p.amplitude_mm * zeta[up] ** p.span_exponent * x**p.chord_exponent
        else:  # ChordwiseBending
            mag = p.amplitude_mm * zeta[up] ** p.span_exponent * (2.0 * s - 1.0) ** 2
        out[up, :2] = mag[:, None] * n
        return out

    def to_dict(self) -> dict:
        """Plain-dict form with the anchored geometry."""
        return {**kind_to_dict(self.params), **self.tip}


def _anchor(k: Kind, frames: SectionFrames, nominal: np.ndarray):
    if isinstance(k, PlateDent):
        return _anchor_dent(k, frames, np.asarray(nominal, dtype=np.float64))
    le, u, n, chord = frames.at(np.array([frames.span_mm]))
    tip = {"normal": n[0].tolist(), "chord_mm": float(chord[0])}
    if isinstance(k, SpanMode) and k.mode == "torsion":
        zs = np.linspace(0.1, 1.0, 10) * frames.span_mm
        le_s, u_s, _, c_s = frames.at(zs)
        tip["axis_xy"] = np.mean(le_s + 0.5 * c_s[:, None] * u_s, axis=0).tolist()
    return FrameField(params=k, tip=tip)


def _anchor_dent(k: PlateDent, frames: SectionFrames, v: np.ndarray) -> DentField:
    z0 = k.span_fraction * frames.span_mm
    near = v[(np.abs(v[:, 2] - z0) <= 2.0 * k.radius_mm) & (v[:, 2] > 0.0)]
    if len(near) < 12:
        raise BladeCamInputError("dent: too few nominal points around the dent centre")
    s, t = frames.chord_coordinates(near)
    side = 1.0 if k.side == "suction" else -1.0
    # the flank's points near the requested chord station, on the requested side of the chord
    le, u, n, chord = frames.at(np.array([z0]))
    target = np.append(le[0] + k.chord_fraction * chord[0] * u[0], z0)
    on_side = side * (t - _camber_offset(s, t)) > 0
    cand = near[on_side]
    if len(cand) < 6:
        raise BladeCamInputError(f"dent: no {k.side} flank found at the dent centre")
    d_xy = np.linalg.norm(cand[:, :2] - target[:2], axis=1) + np.abs(cand[:, 2] - z0)
    # closest flank point to the chord station (within the slab: the flank is a graph over it)
    ds = np.abs(frames.chord_coordinates(cand)[0] - k.chord_fraction) * chord[0]
    score = ds + np.abs(cand[:, 2] - z0) + 1e-3 * d_xy
    c0 = cand[np.argmin(score)]
    patch = cand[np.linalg.norm(cand - c0, axis=1) <= max(k.radius_mm, 1.0)]
    if len(patch) < 3:
        patch = cand[np.argsort(np.linalg.norm(cand - c0, axis=1))[:8]]
    centred = patch - patch.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    outward = np.append(side * n[0], 0.0)
    if normal @ outward < 0:
        normal = -normal
    axis = -normal  # a positive dent pushes the flank inwards
    # the centre: on the flank's fitted plane at the requested station
    centre = target + ((c0 - target) @ normal) * normal
    low = (
        centre[2]
        - k.radius_mm * np.sqrt(max(0.0, 1.0 - axis[2] ** 2))
        - 2 * k.depth_mm * abs(axis[2])
    )
    if low <= 0.0:
        raise BladeCamInputError(
            "dent: its support reaches the platform (move it up or make it smaller)"
        )
    return DentField(params=k, centre=centre, axis=axis)


def _camber_offset(s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Mid-surface offset at each point's chord fraction (mean of the two faces' offsets)."""
    bins = np.clip((s * 20).astype(int), 0, 19)
    hi = np.full(20, -np.inf)
    lo = np.full(20, np.inf)
    np.maximum.at(hi, bins, t)
    np.minimum.at(lo, bins, t)
    mid = np.where(np.isfinite(hi) & np.isfinite(lo), 0.5 * (hi + lo), 0.0)
    return mid[bins]


@dataclass(frozen=True)
class LocalDeformation:
    """Anchored deformation kinds: a displacement field over the blade frame.

    Attributes
    ----------
    frames : SectionFrames
    fields : tuple of DentField / FrameField
    """

    frames: SectionFrames
    fields: tuple

    def displacement(self, points: np.ndarray) -> np.ndarray:
        """Sum of the kinds' displacements at points of the blade frame.

        Parameters
        ----------
        points : (n, 3) float
            Blade frame, platform top at z = 0 (undeformed positions).

        Returns
        -------
        (n, 3) float64 ndarray
            Exactly zero for z <= 0.
        """
        from blade_cam.io.validation import as_points

        p = as_points(points, name="points")
        out = np.zeros_like(p)
        for f in self.fields:
            out += f.displacement(p, self.frames)
        out[p[:, 2] <= 0.0] = 0.0
        return out

    def to_dict(self) -> dict:
        """Plain-dict form: the frames and every anchored kind."""
        return {"frames": self.frames.to_dict(), "fields": [f.to_dict() for f in self.fields]}
