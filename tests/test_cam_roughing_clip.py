"""Roughing layers clipped to the scanned deposit height (a flat plate with a known bump)."""

import numpy as np
import pytest

from blade_cam.cam.clipping import clip_to_region, deposit_engagement
from blade_cam.cam.program import Motion
from blade_cam.cam.simulation import air_cut, simulate
from blade_cam.cam.strategies import roughing_layers
from blade_cam.cam.tools import default_tool
from blade_cam.cam.transfer import transfer
from blade_cam.errors import BladeCamInputError
from blade_cam.regions import Region

#: Plate 40 x 30 x 4 mm (top face at z = 2), bump of height H and radius R at the origin.
HALF_T, H, R = 2.0, 1.2, 6.0
ALLOWANCE, DOC, STOCK, SCALLOP = 0.1, 0.5, 1.5, 0.05


def bump(x, y):
    """Deposit height above the top face: ``H cos²(π ρ / 2R)`` inside ``ρ < R``."""
    rho = np.hypot(x, y)
    return np.where(rho < R, H * np.cos(0.5 * np.pi * np.minimum(rho, R) / R) ** 2, 0.0)


@pytest.fixture(scope="module")
def plate_case():
    import trimesh
    from trimesh.remesh import subdivide_to_size

    box = trimesh.creation.box(extents=(40.0, 30.0, 2 * HALF_T))
    V, F = subdivide_to_size(box.vertices, box.faces, max_edge=0.9)
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    m = trimesh.Trimesh(V, F, process=True)  # merge the split edges: one closed surface
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    top = V[:, 2] > HALF_T - 1e-9
    h = np.where(top, bump(V[:, 0], V[:, 1]), 0.0)
    deposited = V.copy()
    deposited[:, 2] += h  # top-face normals are +z
    mask = top & (np.hypot(V[:, 0], V[:, 1]) < R + 2.0)
    tool = default_tool()
    labels = np.full(len(V), int(Region.SUCTION), np.int8)
    path = roughing_layers(
        V,
        F,
        labels,
        tool,
        depth_of_cut_mm=DOC,
        allowance_mm=ALLOWANCE,
        stock_mm=STOCK,
        scallop_mm=SCALLOP,
        span_axis=(1.0, 0.0, 0.0),
        span_range=(0.25, 0.75),
    )
    g = transfer(path, V, F)
    return V, F, deposited, mask, tool, path, g


def test_layers_keep_exactly_the_balls_that_reach_the_bump(plate_case):
    V, F, dep, mask, tool, path, g = plate_case
    offsets = np.round(path.offset_mm, 6)
    np.testing.assert_allclose(
        np.unique(offsets[np.abs(g.normal[:, 2] - 1) < 1e-9]), [0.1, 0.6, 1.1, 1.6]
    )
    keep = deposit_engagement(g, path, dep, F, tool)
    on_top = np.abs(g.normal[:, 2] - 1.0) < 1e-9
    x, y = g.contact[:, 0], g.contact[:, 1]
    h = bump(x, y)
    # The layer at 1.6 mm stands above the 1.2 mm bump (+ margin): nothing left to cut.
    assert not np.any(keep & on_top & (path.offset_mm > 1.5))
    # Every ball with deposit above its layer under its contact is kept ...
    assert np.all(keep[on_top & (h > path.offset_mm + 1e-6)])
    # ... and no lifted ball is kept beyond the ball's reach from the bump.
    rho = np.hypot(x, y)
    assert np.all(rho[keep & on_top] < R + tool.radius_mm + 0.5)
    # Points within the margin of the surface (finishing) are never dropped.
    fin = path.offset_mm <= 0.05
    assert np.all(keep[fin])
    with pytest.raises(BladeCamInputError, match="margin_mm: expected a length >= 0"):
        deposit_engagement(g, path, dep, F, tool, margin_mm=-1.0)


def test_clipped_roughing_removes_the_deposit_to_the_allowance_with_less_air(plate_case):
    V, F, dep, mask, tool, path, g = plate_case
    full = clip_to_region(g, path, mask, V, F, tool, deposited_V=dep, roughing_margin_mm=None)
    clipped = clip_to_region(g, path, mask, V, F, tool, deposited_V=dep)
    a_full, a_clip = air_cut(full, dep, F), air_cut(clipped, dep, F)
    assert a_clip.feed_length_mm < 0.6 * a_full.feed_length_mm
    assert a_clip.air_fraction < 0.5 * a_full.air_fraction
    assert a_clip.feed_length_mm - a_clip.air_length_mm == pytest.approx(
        a_full.feed_length_mm - a_full.air_length_mm, rel=0.1
    )
    s_full = simulate(full, V, F, tool, deposited_V=dep, region_mask=mask, subdivide=1)
    s_clip = simulate(clipped, V, F, tool, deposited_V=dep, region_mask=mask, subdivide=1)
    x, y, z = s_clip.sample_vertices.T
    bump_top = (z > HALF_T - 1e-9) & (np.hypot(x, y) < R)
    # All the deposit above the allowance is gone (up to the roughing scallop) ...
    assert s_clip.remaining[bump_top].max() <= ALLOWANCE + SCALLOP + 0.01
    # ... the allowance itself is never cut ...
    floor = np.minimum(s_clip.initial, ALLOWANCE)
    assert np.all(s_clip.remaining >= floor - 0.005)
    # ... and clipping leaves nothing the full layers would have removed.
    assert np.max(s_clip.remaining - s_full.remaining) <= 0.005
    # Horizontal cutting moves run only at the layers 0.1, 0.6 and 1.1 (1.6 is dropped).
    r = tool.radius_mm
    centre_z = clipped.tip[:, 2] + r * clipped.axis[:, 2]
    flat = np.r_[False, np.abs(np.diff(centre_z)) < 1e-9] & (clipped.motion == Motion.FEED)
    layers = np.unique(np.round(centre_z[flat] - HALF_T - r, 3))
    np.testing.assert_allclose(layers, [0.1, 0.6, 1.1])


def test_air_cut_of_a_pass_above_the_stock_is_all_air(plate_case):
    V, F, dep, mask, tool, path, g = plate_case
    from blade_cam.cam.program import ClProgram

    x = np.linspace(-18, 18, 37)
    tip = np.column_stack([x, np.full_like(x, 12.0), np.full_like(x, HALF_T + 0.5)])
    axis = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    motion = np.ones(len(x), np.int8)
    motion[0] = Motion.RAPID
    prog = ClProgram(tip, axis, motion, np.full(len(x), 500.0), tool)
    rep = air_cut(prog, dep, F)
    assert rep.feed_length_mm == pytest.approx(36.0)
    assert rep.air_fraction == pytest.approx(1.0)
    low = ClProgram(tip - [0, 0, 0.7], axis, motion, np.full(len(x), 500.0), tool)
    assert air_cut(low, dep, F).air_fraction == pytest.approx(0.0)
    with pytest.raises(BladeCamInputError, match="chip_mm"):
        air_cut(prog, dep, F, chip_mm=0.0)
