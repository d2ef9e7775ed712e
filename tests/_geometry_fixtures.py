"""Synthetic blade meshes with a known frame for the geometry tests."""

from pathlib import Path

import numpy as np
import trimesh


def airfoil_loop(chord: float, thickness: float, camber: float, n: int = 80) -> np.ndarray:
    """Closed counter-clockwise NACA-like section, LE at x = 0, TE at x = chord, (n, 2)."""
    beta = np.linspace(0.0, np.pi, n // 2 + 1)
    x = 0.5 * (1 - np.cos(beta))
    t = (
        5
        * thickness
        * (0.2969 * np.sqrt(x) - 0.126 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1036 * x**4)
    )
    yc = 4 * camber * x * (1 - x)
    upper = np.c_[x, yc + t][::-1]  # TE → LE
    lower = np.c_[x, yc - t][1:-1]  # LE → TE, without the shared end points
    loop = np.vstack([lower, upper])  # LE → TE along the lower side, back on the upper
    return loop * chord


def blade(
    *,
    span=60.0,
    chord=(32.0, 26.0),
    twist_deg=(30.0, 50.0),
    platform=(50.0, 35.0, 8.0),
    rings=31,
    n=80,
):
    """Twisted, tapered extruded airfoil (z = span, LE towards -x) on a box platform.

    Returns V, F in the blade frame: span +z from z = 0 (platform top) to ``span``,
    chord along +x at mid-span before twist... the chord direction at mid-span is returned.
    """
    verts = []
    for k, z in enumerate(np.linspace(-0.5 if platform else 0.0, span, rings)):
        s = k / (rings - 1)
        c = chord[0] + s * (chord[1] - chord[0])
        loop = airfoil_loop(c, 0.10, 0.04, n) - [0.4 * c, 0.0]
        a = np.deg2rad(twist_deg[0] + s * (twist_deg[1] - twist_deg[0]))
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        verts.append(np.c_[loop @ R.T, np.full(len(loop), z)])
    m = len(verts[0])
    V = np.vstack(verts)
    F = []
    for k in range(rings - 1):
        for i in range(m):
            a, b = k * m + i, k * m + (i + 1) % m
            c, d = a + m, b + m
            F += [[a, b, d], [a, d, c]]
    # caps: fans from the section centroid
    top_c = len(V)
    bot_c = len(V) + 1
    V = np.vstack([V, verts[-1].mean(axis=0), verts[0].mean(axis=0)])
    base = (rings - 1) * m
    for i in range(m):
        F.append([base + i, base + (i + 1) % m, top_c])
        F.append([(i + 1) % m, i, bot_c])
    V = np.asarray(V)
    F = np.asarray(F, dtype=np.int64)
    if platform:
        box = trimesh.creation.box(extents=platform)
        box.apply_translation([0.0, 0.0, -platform[2] / 2])
        F = np.vstack([F, np.asarray(box.faces) + len(V)])
        V = np.vstack([V, np.asarray(box.vertices)])
    # chord direction at mid-span (LE -> TE)
    a = np.deg2rad(0.5 * (twist_deg[0] + twist_deg[1]))
    chord_dir = np.array([np.cos(a), np.sin(a), 0.0])
    return V, F, chord_dir


ROTOR37 = Path(__file__).resolve().parents[2] / "shared" / "data" / "rotor37"


def rotor37_blade(sub: int = 4):
    """Blade lofted linearly through the six NASA Rotor 37 sections (mm, x axial, z radial).

    Returns None when the section files are not available.
    """
    files = sorted(ROTOR37.glob("R37_profile0*.csv"))
    if len(files) != 6:
        return None
    loops = [np.loadtxt(f, delimiter=",", skiprows=1)[:-1] * 10.0 for f in files]
    rings = []
    for a, b in zip(loops[:-1], loops[1:], strict=True):
        for t in np.linspace(0.0, 1.0, sub, endpoint=False):
            rings.append((1 - t) * a + t * b)
    rings.append(loops[-1])
    m, r = len(rings[0]), len(rings)
    V = np.vstack(rings)
    i = np.arange(m)
    F = []
    for k in range(r - 1):
        a, b = k * m + i, k * m + (i + 1) % m
        F += [np.c_[a, b, b + m], np.c_[a, b + m, a + m]]
    top, bot = len(V), len(V) + 1
    V = np.vstack([V, rings[-1].mean(axis=0), rings[0].mean(axis=0)])
    base = (r - 1) * m
    F += [np.c_[base + i, base + (i + 1) % m, np.full(m, top)]]
    F += [np.c_[(i + 1) % m, i, np.full(m, bot)]]
    F = np.vstack(F).astype(np.int64)
    tri = V[F] - V.mean(axis=0)
    if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) < 0:
        F = F[:, ::-1]
    return V, F


def ring_cylinder(radius: float, height: float, sections: int, rings: int):
    """Closed cylinder about z: ``sections x rings`` ring vertices (vertex ``i * rings + j``
    at angle ``i``, ring ``j``), then the bottom and top fan centres; outward faces."""
    th = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    z = np.linspace(-height / 2, height / 2, rings)
    T, Z = np.meshgrid(th, z, indexing="ij")
    V = np.column_stack([radius * np.cos(T.ravel()), radius * np.sin(T.ravel()), Z.ravel()])
    idx = np.arange(sections * rings).reshape(sections, rings)
    nxt = np.roll(idx, -1, axis=0)
    a, b = idx[:, :-1].ravel(), nxt[:, :-1].ravel()
    c, d = nxt[:, 1:].ravel(), idx[:, 1:].ravel()
    n = len(V)
    V = np.vstack([V, [[0, 0, -height / 2], [0, 0, height / 2]]])
    F = [np.column_stack([a, b, c]), np.column_stack([a, c, d])]
    F.append(np.column_stack([np.full(sections, n), np.roll(idx[:, 0], -1), idx[:, 0]]))
    F.append(np.column_stack([np.full(sections, n + 1), idx[:, -1], np.roll(idx[:, -1], -1)]))
    return V, np.vstack(F).astype(np.int64)
