"""Compressor airfoil sections: NACA 4-digit thickness on a circular-arc or NACA camber line.

A section is a closed loop with a rounded leading edge (the NACA ``sqrt(x)`` nose) and a
small round trailing edge (a semicircle closing a finite trailing-edge thickness), so that a
solid lofted through such loops is valid. Every loop shares one index layout
(:class:`LoopLayout`), which lets a blade mesh be built as a structured grid.

Loop layout (counter-clockwise seen from +z, chord along +x from the LE at the origin)::

    index 0                      leading-edge point
    1 .. M                       pressure side (lower), LE -> TE, chord stations x_1..x_M
    M+1 .. M+K                   trailing-edge arc, lower -> upper, round the back
    M+K+1 .. 2M+K                suction side (upper), TE -> LE, stations x_M..x_1
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from blade_cam.errors import BladeCamInputError


@dataclass(frozen=True)
class LoopLayout:
    """Index layout of a section loop with ``n_side`` stations per side and ``n_te`` arc points.

    Attributes
    ----------
    n_side : int
        Stations per side, ``M`` (the LE point not counted, the TE arc ends counted).
    n_te : int
        Interior points of the trailing-edge arc, ``K`` (at least 1).
    """

    n_side: int
    n_te: int

    def __post_init__(self) -> None:
        if int(self.n_side) < 3:
            raise BladeCamInputError(f"n_side: expected at least 3 stations, got {self.n_side}")
        if int(self.n_te) < 1:
            raise BladeCamInputError(f"n_te: expected at least 1 arc point, got {self.n_te}")

    @property
    def n_points(self) -> int:
        """Number of loop points, ``1 + 2 M + K``."""
        return 1 + 2 * self.n_side + self.n_te

    @property
    def lower(self) -> np.ndarray:
        """(M,) loop indices of the pressure (lower) side at stations 1..M."""
        return np.arange(1, self.n_side + 1)

    @property
    def upper(self) -> np.ndarray:
        """(M,) loop indices of the suction (upper) side at stations 1..M."""
        return self.n_points - np.arange(1, self.n_side + 1)

    @property
    def te_arc(self) -> np.ndarray:
        """(K,) loop indices of the trailing-edge arc interior, lower to upper."""
        return np.arange(self.n_side + 1, self.n_side + 1 + self.n_te)


def chord_stations(n_side: int) -> np.ndarray:
    """Chord fractions of the mesh stations ``i = 1..M``: fine at the LE, moderately at the TE.

    The mean of full-cosine spacing ``(1 - cos(pi t)) / 2`` and LE-only cosine spacing
    ``1 - cos(pi t / 2)`` with ``t = i / M``: quadratic clustering at the LE (where the
    thickness grows as ``sqrt(x)``), and a spacing of about ``pi / (4 M)`` at the TE, close
    to that of the TE arc (no needle triangles along a thick trailing edge).

    Parameters
    ----------
    n_side : int
        ``M``.

    Returns
    -------
    (M,) float ndarray
        Increasing in (0, 1], the last one exactly 1.
    """
    t = np.arange(1, n_side + 1) / n_side
    x = 0.25 * (1.0 - np.cos(np.pi * t)) + 0.5 * (1.0 - np.cos(0.5 * np.pi * t))
    x[-1] = 1.0
    return x


def naca4_thickness(
    x: np.ndarray, thickness_ratio: float, *, te_half_thickness: float
) -> np.ndarray:
    """Half-thickness of a NACA 4-digit section with a set trailing-edge half-thickness.

    The classical polynomial ``p(x) = 0.2969 sqrt(x) - 0.1260 x - 0.3516 x^2 + 0.2843 x^3 -
    0.1015 x^4`` scaled by ``a``, plus a linear term bringing the value at ``x = 1`` to
    ``te_half_thickness``; ``a`` is chosen so that the maximum thickness stays ``t/c``.

    Parameters
    ----------
    x : (k,) float
        Chord fractions in [0, 1].
    thickness_ratio : float
        Maximum thickness over chord, ``t/c``.
    te_half_thickness : float
        Half-thickness at the trailing edge, as a fraction of the chord.

    Returns
    -------
    (k,) float ndarray
        Half-thickness over chord.
    """

    def poly(u):
        return 0.2969 * np.sqrt(u) - 0.1260 * u - 0.3516 * u**2 + 0.2843 * u**3 - 0.1015 * u**4

    x = np.asarray(x, dtype=np.float64)
    half, te = 0.5 * float(thickness_ratio), float(te_half_thickness)
    p1 = poly(1.0)
    grid = np.linspace(0.0, 1.0, 2001)
    a = 5.0 * float(thickness_ratio)
    for _ in range(4):  # the maximum sits near x = 0.3 and moves little with a
        k = int(np.argmax(a * poly(grid) + grid * (te - a * p1)))
        a = (half - grid[k] * te) / (poly(grid[k]) - grid[k] * p1)
    return a * poly(x) + x * (te - a * p1)


def circular_arc_camber(x: np.ndarray, camber_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Circular-arc camber line through (0, 0) and (1, 0) with total camber angle ``camber_deg``.

    Parameters
    ----------
    x : (k,) float
        Chord fractions.
    camber_deg : float
        Camber angle (difference of the inlet and exit metal angles), degrees.

    Returns
    -------
    y : (k,) float ndarray
        Camber-line height over chord.
    slope : (k,) float ndarray
        ``dy/dx``.
    """
    x = np.asarray(x, dtype=np.float64)
    theta = np.radians(float(camber_deg))
    if abs(theta) < 1e-9:
        return np.zeros_like(x), np.zeros_like(x)
    radius = 0.5 / np.sin(0.5 * theta)
    yc0 = -np.sqrt(radius**2 - 0.25) * np.sign(theta)
    dx = x - 0.5
    root = np.sqrt(radius**2 - dx**2)
    y = yc0 + np.sign(theta) * root
    slope = -np.sign(theta) * dx / root
    return y, slope


def naca4_camber(x: np.ndarray, max_camber: float, max_camber_position: float):
    """NACA 4-digit two-parabola camber line.

    Parameters
    ----------
    x : (k,) float
        Chord fractions.
    max_camber : float
        ``m``, maximum camber over chord.
    max_camber_position : float
        ``p``, its chord fraction, in (0, 1).

    Returns
    -------
    y, slope : (k,) float ndarray
    """
    x = np.asarray(x, dtype=np.float64)
    m, p = float(max_camber), float(max_camber_position)
    if not 0.0 < p < 1.0:
        raise BladeCamInputError(f"max_camber_position: expected a value in (0, 1), got {p}")
    front = x < p
    y = np.where(
        front, m / p**2 * (2 * p * x - x**2), m / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x**2)
    )
    slope = np.where(front, 2 * m / p**2 * (p - x), 2 * m / (1 - p) ** 2 * (p - x))
    return y, slope


@dataclass(frozen=True)
class Section2D:
    """A section loop in its chord frame (LE at the origin, chord along +x), in mm.

    Attributes
    ----------
    points : (N, 2) float ndarray
        Loop points in :class:`LoopLayout` order.
    chord_fraction : (N,) float ndarray
        Chord fraction of each point (0 at the LE, 1 on the trailing-edge arc).
    layout : LoopLayout
    chord_mm : float
    """

    points: np.ndarray
    chord_fraction: np.ndarray
    layout: LoopLayout
    chord_mm: float


def airfoil_section(
    chord_mm: float,
    thickness_ratio: float,
    camber_deg: float,
    *,
    layout: LoopLayout,
    te_radius_mm: float,
    camber_line: str = "circular_arc",
    stations: str = "mesh",
) -> Section2D:
    """One closed airfoil loop with a rounded LE and a semicircular TE.

    Parameters
    ----------
    chord_mm : float
        Chord length (LE point to the TE arc centre), mm.
    thickness_ratio : float
        Maximum thickness over chord.
    camber_deg : float
        Camber angle for ``camber_line="circular_arc"``; for ``"naca4"`` the camber is
        ``m = tan(camber/4) / 2`` at ``p = 0.4`` (an equivalent parabola).
    layout : LoopLayout
        Numbers of points.
    te_radius_mm : float
        Trailing-edge radius (= half-thickness at the TE), mm.
    camber_line : {"circular_arc", "naca4"}
        Camber-line family.
    stations : {"mesh", "le"}
        Chord stations of :func:`chord_stations` (for meshes) or clustered at the LE
        only (``1 - cos(pi i / 2M)``, for CAD splines that end at the TE arc).

    Returns
    -------
    Section2D
    """
    c = float(chord_mm)
    if not c > 0:
        raise BladeCamInputError(f"chord_mm: expected a positive chord, got {chord_mm}")
    if not 0.0 < thickness_ratio < 0.5:
        raise BladeCamInputError(
            f"thickness_ratio: expected a value in (0, 0.5), got {thickness_ratio}"
        )
    if not 0.0 < te_radius_mm < 0.25 * thickness_ratio * c:
        raise BladeCamInputError(
            f"te_radius_mm: expected a value in (0, t/4), got {te_radius_mm} for t = "
            f"{thickness_ratio * c:.3g} mm"
        )
    if stations == "mesh":
        x = chord_stations(layout.n_side)
    elif stations == "le":
        x = 1.0 - np.cos(0.5 * np.pi * np.arange(1, layout.n_side + 1) / layout.n_side)
        x[-1] = 1.0
    else:
        raise BladeCamInputError(f"stations: expected 'mesh' or 'le', got {stations!r}")
    if camber_line == "circular_arc":
        yc, slope = circular_arc_camber(x, camber_deg)
    elif camber_line == "naca4":
        yc, slope = naca4_camber(x, 0.5 * np.tan(np.radians(camber_deg) / 4.0), 0.4)
    else:
        raise BladeCamInputError(
            f"camber_line: expected 'circular_arc' or 'naca4', got {camber_line!r}"
        )
    yt = naca4_thickness(x, thickness_ratio, te_half_thickness=te_radius_mm / c)
    angle = np.arctan(slope)
    normal = np.column_stack([-np.sin(angle), np.cos(angle)])
    camber = np.column_stack([x, yc])
    upper = camber + yt[:, None] * normal
    lower = camber - yt[:, None] * normal
    # trailing-edge semicircle, centre at the camber-line end, from the lower end to the upper
    centre, n_te = camber[-1], normal[-1]
    d_te = np.array([n_te[1], -n_te[0]])  # camber tangent at the TE (pointing aft)
    h = yt[-1]
    phi = np.pi * np.arange(1, layout.n_te + 1) / (layout.n_te + 1)
    arc = centre + h * (-np.cos(phi)[:, None] * n_te + np.sin(phi)[:, None] * d_te)
    pts = np.vstack([[0.0, 0.0], lower, arc, upper[::-1]]) * c
    frac = np.concatenate([[0.0], x, np.ones(layout.n_te), x[::-1]])
    return Section2D(points=pts, chord_fraction=frac, layout=layout, chord_mm=c)


def polygon_centroid(points: np.ndarray) -> np.ndarray:
    """Area centroid of a closed 2-D polygon.

    Parameters
    ----------
    points : (N, 2) float
        Vertices in order (not repeated at the end).

    Returns
    -------
    (2,) float ndarray
    """
    p = np.asarray(points, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area = 0.5 * cross.sum()
    cx = ((p[:, 0] + q[:, 0]) * cross).sum() / (6.0 * area)
    cy = ((p[:, 1] + q[:, 1]) * cross).sum() / (6.0 * area)
    return np.array([cx, cy])


def polygon_area(points: np.ndarray) -> float:
    """Signed area of a closed 2-D polygon (positive when counter-clockwise).

    Parameters
    ----------
    points : (N, 2) float

    Returns
    -------
    float
    """
    p = np.asarray(points, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float((p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum())
