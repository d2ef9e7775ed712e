"""Tip damage and a weld-like deposit over it, on a mesh of fixed topology.

The damage is material lost above a damage line ``z_d(chord fraction) = span - depth``
(deepest at the leading-edge corner). The deposit rebuilds it with excess material: the
deposited blade is the deformed blade with its vertices pushed out along the wall normal
(flanks, edges) and up along the tip normal (tip cap) by an excess of 0.3-1.5 mm with bead
waviness, reaching ``overlap_mm`` below the damage line and blending smoothly to zero there.
The damage line is evaluated on the nominal (material) coordinates.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from blade_cam.errors import BladeCamInputError
from blade_cam.geometry.mesh_ops import vertex_normals


@dataclass(frozen=True)
class DamageParams:
    """Tip damage and weld deposit (mm).

    Attributes
    ----------
    depth_le_mm, depth_te_mm : float
        Depth of lost material below the tip at the LE and the TE corner.
    depth_exponent : float
        Shape of the damage line: ``depth = te + (le - te) * (1 - chord_fraction)^p``.
    overlap_mm : float
        How far below the damage line the deposit reaches (it blends to zero over this).
    excess_mean_mm : float
        Mean excess of the deposit over the final surface.
    excess_amplitude_mm : float
        Amplitude of the bead waviness.
    bead_pitch_mm : float
        Spanwise pitch of the weld beads (layer height).
    excess_min_mm, excess_max_mm : float
        Range of the excess inside the damaged region.
    tip_excess_mm : float
        Mean height the deposit stands above the tip cap.
    """

    depth_le_mm: float = 3.5
    depth_te_mm: float = 2.0
    depth_exponent: float = 2.0
    overlap_mm: float = 1.0
    excess_mean_mm: float = 0.8
    excess_amplitude_mm: float = 0.25
    bead_pitch_mm: float = 2.0
    excess_min_mm: float = 0.3
    excess_max_mm: float = 1.5
    tip_excess_mm: float = 1.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise BladeCamInputError(f"{name}: expected a finite value >= 0, got {value}")
        if not self.excess_min_mm <= self.excess_max_mm:
            raise BladeCamInputError(
                "excess_min_mm, excess_max_mm: expected min <= max, got "
                f"{self.excess_min_mm} and {self.excess_max_mm}"
            )
        if not self.bead_pitch_mm > 0:
            raise BladeCamInputError(f"bead_pitch_mm: expected > 0, got {self.bead_pitch_mm}")

    def deeper(self, factor: float) -> DamageParams:
        """The same damage with its depths multiplied by ``factor``."""
        return replace(
            self, depth_le_mm=self.depth_le_mm * factor, depth_te_mm=self.depth_te_mm * factor
        )

    def to_dict(self) -> dict:
        """Plain-dict form (for case.json)."""
        return asdict(self)


@dataclass(frozen=True)
class DepositResult:
    """The deposited blade and its truth.

    Attributes
    ----------
    vertices : (n, 3) float ndarray
        Deposited blade (same topology as the input mesh).
    damaged : (n,) bool ndarray
        Vertices whose material was lost (above the damage line).
    deposit_excess_mm : (n,) float ndarray
        Length of each vertex's displacement from the deformed surface (0 outside the
        deposit).
    """

    vertices: np.ndarray
    damaged: np.ndarray
    deposit_excess_mm: np.ndarray


def damage_line(chord_fraction: np.ndarray, *, span_mm: float, params: DamageParams) -> np.ndarray:
    """Height of the damage line over the chord.

    Parameters
    ----------
    chord_fraction : (k,) float
        0 at the LE, 1 at the TE.
    span_mm : float
    params : DamageParams

    Returns
    -------
    (k,) float ndarray
        ``span - depth``, mm.
    """
    u = np.clip(np.asarray(chord_fraction, dtype=np.float64), 0.0, 1.0)
    depth = (
        params.depth_te_mm
        + (params.depth_le_mm - params.depth_te_mm) * (1 - u) ** params.depth_exponent
    )
    return span_mm - depth


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * t * (10 - 15 * t + 6 * t * t)


def apply_damage_and_deposit(
    deformed: np.ndarray,
    faces: np.ndarray,
    *,
    nominal: np.ndarray,
    chord_fraction: np.ndarray,
    chord_mm: np.ndarray,
    face_part: np.ndarray,
    span_mm: float,
    params: DamageParams | None = None,
    phase: float = 0.0,
    tip_z: np.ndarray | None = None,
) -> DepositResult:
    """Mark the damaged tip and build the deposited blade over the deformed one.

    Parameters
    ----------
    deformed : (n, 3) float
        Deformed blade vertices (blade frame).
    faces : (m, 3) int
    nominal : (n, 3) float
        Nominal vertices (material coordinates for the damage line).
    chord_fraction : (n,) float
        Chord fraction per vertex (NaN on the platform).
    chord_mm : (n,) float
        Local chord per vertex (NaN on the platform).
    face_part : (m,) int
        Face parts of :mod:`blade_cam.synth.blade_cad` (``PART_WALL``, ``PART_CAP``...).
    span_mm : float
    params : DamageParams, optional
    phase : float
        Phase of the bead waviness (radians), e.g. drawn from the case's seed.
    tip_z : (n,) float, optional
        Height of the tip above each vertex (same frame as ``nominal``), for blades whose
        tip is not the plane z = span; the damage line is then ``tip_z - depth``.

    Returns
    -------
    DepositResult
    """
    from blade_cam.synth.blade_cad import PART_CAP, PART_WALL

    p = params or DamageParams()
    v = np.asarray(deformed, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    if np.shape(nominal) != v.shape:
        raise BladeCamInputError(f"nominal: expected shape {v.shape}, got {np.shape(nominal)}")
    on_blade = np.isfinite(chord_fraction)
    cap_vertex = np.zeros(n, dtype=bool)
    cap_vertex[f[face_part == PART_CAP].ravel()] = True
    wall_vertex = np.zeros(n, dtype=bool)
    wall_vertex[f[face_part == PART_WALL].ravel()] = True

    u = np.where(on_blade, chord_fraction, 0.0)
    zd = damage_line(u, span_mm=span_mm, params=p)
    if tip_z is not None:
        if np.shape(tip_z) != (n,):
            raise BladeCamInputError(f"tip_z: expected shape ({n},), got {np.shape(tip_z)}")
        zd = zd - span_mm + np.where(on_blade, tip_z, span_mm)
    z = np.asarray(nominal, dtype=np.float64)[:, 2]
    damaged = on_blade & (z > zd)
    weight = np.where(
        on_blade, _smoothstep((z - (zd - p.overlap_mm)) / max(p.overlap_mm, 1e-9)), 0.0
    )
    chord_pos = u * np.where(on_blade, chord_mm, 0.0)
    wave = np.sin(2 * np.pi * (z - zd) / p.bead_pitch_mm + phase) + 0.4 * np.sin(
        2 * np.pi * chord_pos / (3.7 * p.bead_pitch_mm) + 1.7 * phase
    )
    side_excess = np.clip(
        p.excess_mean_mm + p.excess_amplitude_mm * wave / 1.4, p.excess_min_mm, p.excess_max_mm
    )
    top_wave = np.sin(2 * np.pi * chord_pos / (2.3 * p.bead_pitch_mm) + phase)
    top_excess = np.clip(
        p.tip_excess_mm + 0.5 * p.excess_amplitude_mm * top_wave, p.excess_min_mm, p.excess_max_mm
    )

    wall_n = vertex_normals(v, f[face_part == PART_WALL])
    cap_faces = f[face_part == PART_CAP]
    up = _area_normal(v, cap_faces)
    offset = np.zeros_like(v)
    side = wall_vertex & (weight > 0)
    offset[side] += (weight[side] * side_excess[side])[:, None] * wall_n[side]
    top = cap_vertex & (weight > 0)
    offset[top] += (weight[top] * top_excess[top])[:, None] * up
    excess = np.linalg.norm(offset, axis=1)
    # rim vertices move out and up; keep their combined excess within the range too
    too_big = excess > p.excess_max_mm
    offset[too_big] *= (p.excess_max_mm / excess[too_big])[:, None]
    excess = np.minimum(excess, p.excess_max_mm)
    return DepositResult(vertices=v + offset, damaged=damaged, deposit_excess_mm=excess)


def _area_normal(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unit area-weighted mean normal of the faces ``f``."""
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]).sum(axis=0)
    return cross / np.linalg.norm(cross)
