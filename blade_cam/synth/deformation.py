"""In-service deformation of a blade: a smooth displacement field, zero at the platform.

The field grows from nothing at the platform top (z = 0; every point with z <= 0 stays
exactly where it is) to its full value at the tip with the weight ``w = (z / span)^p``:

- untwist: a rotation about the stacking (z) axis by ``-untwist_tip_deg * w``;
- bending: a translation ``(bend_x_tip_mm, bend_y_tip_mm) * w``;
- camber change: a displacement normal to a reference chord direction, parabolic along the
  chord (``camber_change_tip_mm * w * (1 - (s / camber_half_chord_mm)^2)``), i.e. the
  sections bow a little more.

This family is the one the reconstruction's section field represents exactly. Kinds beyond it
(plate dents, tip-corner curl, higher span modes, chordwise bending, an FEM solve of the
solid) are in :mod:`blade_cam.synth.deformation_kinds` and :mod:`blade_cam.synth.fem`
(``make_case(deformation=...)``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from blade_cam.errors import BladeCamInputError


@dataclass(frozen=True)
class DeformationParams:
    """Magnitudes of the deformation at the tip (mm, degrees).

    The defaults give, on the default synthetic blade, a nominal-to-deformed vertex
    distance of 0.55 mm at most and 0.12 mm on average (Su et al., Table 1; measured:
    max 0.54 mm; mean 0.114 / 0.122 / 0.132 mm for the default / small / tiny meshes).

    Attributes
    ----------
    untwist_tip_deg : float
        Untwist (reduction of stagger) at the tip, degrees.
    bend_x_tip_mm, bend_y_tip_mm : float
        Axial and tangential deflection of the tip, mm.
    camber_change_tip_mm : float
        Extra camber height of the tip section, mm.
    camber_axis_deg : float
        Direction (from +x) of the reference chord line for the camber change, degrees.
    camber_half_chord_mm : float
        Half length over which the camber bow is parabolic, mm.
    exponent : float
        Spanwise growth exponent ``p`` (>= 2 keeps the field smooth at the platform).
    """

    untwist_tip_deg: float = 1.84
    bend_x_tip_mm: float = 0.09
    bend_y_tip_mm: float = 0.28
    camber_change_tip_mm: float = 0.09
    camber_axis_deg: float = 50.0
    camber_half_chord_mm: float = 14.0
    exponent: float = 3.5

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not np.isfinite(value):
                raise BladeCamInputError(f"{name}: expected a finite number, got {value}")
        if self.exponent < 2.0:
            raise BladeCamInputError(
                f"exponent: expected >= 2 (smooth at the root), got {self.exponent}"
            )
        if not self.camber_half_chord_mm > 0:
            raise BladeCamInputError(
                f"camber_half_chord_mm: expected a positive length, got {self.camber_half_chord_mm}"
            )

    def scaled(self, factor: float) -> DeformationParams:
        """The same field with every magnitude multiplied by ``factor``."""
        return replace(
            self,
            untwist_tip_deg=self.untwist_tip_deg * factor,
            bend_x_tip_mm=self.bend_x_tip_mm * factor,
            bend_y_tip_mm=self.bend_y_tip_mm * factor,
            camber_change_tip_mm=self.camber_change_tip_mm * factor,
        )

    def to_dict(self) -> dict:
        """Plain-dict form (for case.json)."""
        return asdict(self)


def deformation_weight(z: np.ndarray, *, span_mm: float, exponent: float) -> np.ndarray:
    """Spanwise weight ``(z / span)^p`` for z > 0 and exactly 0 for z <= 0.

    Parameters
    ----------
    z : (n,) float
        Heights above the platform top, mm.
    span_mm : float
    exponent : float

    Returns
    -------
    (n,) float ndarray
    """
    s = np.clip(np.asarray(z, dtype=np.float64) / span_mm, 0.0, None)
    return np.where(s > 0.0, s**exponent, 0.0)


def deform(
    vertices: np.ndarray, params: DeformationParams | None = None, *, span_mm: float
) -> np.ndarray:
    """Apply the in-service deformation field to points of the blade frame.

    Parameters
    ----------
    vertices : (n, 3) float
        Points in the blade frame (z = span, platform top at z = 0), mm.
    params : DeformationParams, optional
        Defaults to ``DeformationParams()``.
    span_mm : float
        Blade span (height of the tip above the platform), mm.

    Returns
    -------
    (n, 3) float64 ndarray
        Deformed points, same order; points with z <= 0 are returned unchanged (bit for bit).
    """
    from blade_cam.io.validation import as_points

    v = as_points(vertices, name="vertices")
    if not (np.isfinite(span_mm) and span_mm > 0):
        raise BladeCamInputError(f"span_mm: expected a positive span in mm, got {span_mm}")
    p = params or DeformationParams()
    w = deformation_weight(v[:, 2], span_mm=span_mm, exponent=p.exponent)
    moved = w > 0
    x, y = v[moved, 0], v[moved, 1]
    wm = w[moved]
    # camber change first (in the undeformed section), then untwist and bend
    a = np.radians(p.camber_axis_deg)
    chord_dir = np.array([np.cos(a), np.sin(a)])
    normal_dir = np.array([-np.sin(a), np.cos(a)])
    s = x * chord_dir[0] + y * chord_dir[1]
    bow = p.camber_change_tip_mm * wm * (1.0 - (s / p.camber_half_chord_mm) ** 2)
    x = x + bow * normal_dir[0]
    y = y + bow * normal_dir[1]
    theta = -np.radians(p.untwist_tip_deg) * wm
    c, sn = np.cos(theta), np.sin(theta)
    xr = c * x - sn * y + p.bend_x_tip_mm * wm
    yr = sn * x + c * y + p.bend_y_tip_mm * wm
    out = v.copy()
    out[moved, 0] = xr
    out[moved, 1] = yr
    return out
