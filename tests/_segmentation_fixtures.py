"""Small analytic blade meshes and point clouds for the segmentation tests."""

from __future__ import annotations

import numpy as np

from blade_cam.regions import Region

#: Chord fraction below which (above 1 - which) a fixture vertex is LE (TE) in the truth.
EDGE_FRACTION = 0.03


def naca_profile(n_side: int, *, thickness=0.10, camber=0.05, te_half=0.004):
    """Closed cambered NACA-4 loop: LE point, lower LE->TE, TE arc, upper TE->LE.

    Returns (N, 2) points for a unit chord, their chord fraction and side (+1 upper,
    -1 lower, 0 LE point / TE arc).
    """
    x = 0.5 * (1 - np.cos(np.pi * np.arange(1, n_side + 1) / n_side))
    poly = (
        5
        * thickness
        * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1015 * x**4)
    )
    yt = poly + x * (te_half - poly[-1])
    p = 0.4
    yc = np.where(
        x < p,
        camber / p**2 * (2 * p * x - x**2),
        camber / (1 - p) ** 2 * (1 - 2 * p + 2 * p * x - x**2),
    )
    dy = np.where(x < p, 2 * camber / p**2 * (p - x), 2 * camber / (1 - p) ** 2 * (p - x))
    th = np.arctan(dy)
    nrm = np.column_stack([-np.sin(th), np.cos(th)])
    cam = np.column_stack([x, yc])
    upper = cam + yt[:, None] * nrm
    lower = cam - yt[:, None] * nrm
    n_te = 5
    phi = np.pi * np.arange(1, n_te + 1) / (n_te + 1)
    d_te = np.array([nrm[-1, 1], -nrm[-1, 0]])
    arc = cam[-1] + yt[-1] * (-np.cos(phi)[:, None] * nrm[-1] + np.sin(phi)[:, None] * d_te)
    pts = np.vstack([[0.0, 0.0], lower, arc, upper[::-1]])
    frac = np.concatenate([[0.0], x, np.ones(n_te), x[::-1]])
    side = np.concatenate([[0], -np.ones(n_side), np.zeros(n_te), np.ones(n_side)])
    return pts, frac, side


def blade_mesh(
    *,
    n_side=60,
    n_span=40,
    chord=30.0,
    span=60.0,
    twist_deg=30.0,
    taper=0.25,
    seed=None,
    rotation=None,
):
    """Twisted, tapered cambered blade: a tube of sections with fan caps at both ends.

    The chord shrinks by ``taper`` from root (z = 0, the larger section) to tip (z = span).

    Returns V, F, truth labels (chord-fraction rule, root cap = PLATFORM, tip cap = TIP) and
    the per-vertex chord fraction. With ``seed`` the ring positions are jittered along the
    loop and along the span and the quad diagonals are chosen at random (irregular mesh).
    ``rotation`` (3, 3) is applied to the result (blade not z-up).
    """
    rng = np.random.default_rng(seed)
    base, frac, side = naca_profile(n_side)
    m = len(base)
    z = np.linspace(0.0, span, n_span)
    rings = []
    for j, zj in enumerate(z):
        pts = base.copy()
        if seed is not None and 0 < j < n_span - 1:
            zj = zj + rng.uniform(-0.3, 0.3) * (span / n_span)
        if seed is not None:
            # slide points along the loop by up to 30 % of the local spacing
            t = rng.uniform(-0.3, 0.3, m)
            nxt = np.roll(pts, -1, axis=0)
            prv = np.roll(pts, 1, axis=0)
            move = np.where(t[:, None] > 0, nxt - pts, pts - prv) * np.abs(t)[:, None]
            move[0] = 0.0
            pts = pts + move
        ang = np.radians(twist_deg) * zj / span
        c, s = np.cos(ang), np.sin(ang)
        xy = (pts - [0.35, 0.0]) * chord * (1.0 - taper * zj / span)
        xy = xy @ np.array([[c, s], [-s, c]])
        rings.append(np.column_stack([xy, np.full(m, zj)]))
    V = np.vstack(rings)
    faces = []
    for j in range(n_span - 1):
        a = j * m + np.arange(m)
        b = j * m + (np.arange(m) + 1) % m
        c_ = a + m
        d = b + m
        flip = rng.random(m) < 0.5 if seed is not None else np.zeros(m, bool)
        f1 = np.where(flip[:, None], np.column_stack([a, b, d]), np.column_stack([a, b, c_]))
        f2 = np.where(flip[:, None], np.column_stack([a, d, c_]), np.column_stack([b, d, c_]))
        faces += [f1, f2]
    root_c = len(V)
    tip_c = len(V) + 1
    V = np.vstack([V, rings[0].mean(axis=0), rings[-1].mean(axis=0)])
    ring = np.arange(m)
    faces.append(np.column_stack([np.full(m, root_c), (ring + 1) % m, ring]))
    top = (n_span - 1) * m
    faces.append(np.column_stack([np.full(m, tip_c), top + ring, top + (ring + 1) % m]))
    F = np.vstack(faces).astype(np.int64)
    # orient outward: positive signed volume
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if np.einsum("ij,ij->i", v0, np.cross(v1, v2)).sum() < 0:
        F = F[:, ::-1].copy()
    labels = np.empty(len(V), dtype=np.int8)
    fr = np.tile(frac, n_span)
    sd = np.tile(side, n_span)
    labels[: len(fr)] = np.where(sd > 0, Region.SUCTION, Region.PRESSURE)
    labels[: len(fr)][fr < EDGE_FRACTION] = Region.LEADING_EDGE
    labels[: len(fr)][fr > 1 - EDGE_FRACTION] = Region.TRAILING_EDGE
    labels[:m] = Region.PLATFORM
    labels[top : top + m] = Region.TIP
    labels[root_c] = Region.PLATFORM
    labels[tip_c] = Region.TIP
    fr = np.concatenate([fr, [np.nan, np.nan]])
    if rotation is not None:
        V = V @ np.asarray(rotation).T
    return V, F, labels, fr
