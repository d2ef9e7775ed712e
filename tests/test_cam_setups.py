"""Automatic set-ups of a 3-axis machine on a double-sided plate."""

from dataclasses import replace

import numpy as np
import pytest

from blade_cam.cam.clipping import clip_to_region
from blade_cam.cam.gouge import check_gouge
from blade_cam.cam.machines import Setup, flipped_setup, get_machine, machine_setups
from blade_cam.cam.program import Motion
from blade_cam.cam.rs274 import check_rs274, find_rs274, run_rs274
from blade_cam.cam.setups import (
    assign_setups,
    clear_columns,
    spindle_direction,
    vertical_geometry,
)
from blade_cam.cam.strategies import isoparametric_finishing
from blade_cam.cam.tools import default_tool
from blade_cam.cam.transfer import transfer
from blade_cam.errors import MachineLimitError
from blade_cam.regions import Region

HALF_T = 2.0


@pytest.fixture(scope="module")
def plate():
    """Closed 40 x 30 x 4 mm plate, span along x; finishing loops around it."""
    import trimesh
    from trimesh.remesh import subdivide_to_size

    box = trimesh.creation.box(extents=(40.0, 30.0, 2 * HALF_T))
    V, F = subdivide_to_size(box.vertices, box.faces, max_edge=1.5)
    m = trimesh.Trimesh(np.asarray(V), np.asarray(F), process=True)
    V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
    tool = default_tool()
    labels = np.full(len(V), int(Region.SUCTION), np.int8)
    path = isoparametric_finishing(
        V, F, labels, tool, scallop_mm=0.05, span_axis=(1.0, 0.0, 0.0), span_range=(0.4, 0.6)
    )
    one = Setup(np.eye(4), label="as placed")
    two = flipped_setup(one, V, axis_machine=(1.0, 0.0, 0.0), label="turned over")
    return V, F, tool, path, transfer(path, V, F), (one, two)


def test_flipped_setup_turns_the_part_over_about_the_span_axis(plate):
    V, F, tool, path, g, (one, two) = plate
    T = two.workpiece_to_machine
    np.testing.assert_allclose(T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], 0.0, atol=1e-12)  # centred on the part
    np.testing.assert_allclose(spindle_direction(two), [0.0, 0.0, -1.0], atol=1e-12)
    assert two.label == "turned over"
    machine = get_machine("generic-3axis")
    assert len(machine_setups(machine, V, F)) == 2
    assert len(machine_setups(get_machine("generic-5axis-ac-trt"), V, F)) == 1
    assert len(machine_setups(get_machine("generic-4axis-a"), V, F)) == 1


def test_each_side_goes_to_the_setup_that_faces_it(plate):
    V, F, tool, path, g, setups = plate
    machine = get_machine("generic-3axis")
    clear = clear_columns(g.centre, setups, V, F, tool)
    which = assign_setups(
        g.axis, setups, machine, tool, pass_id=path.pass_id, contact=g.contact, clear=clear
    )
    top = g.normal[:, 2] > 0.5
    bottom = g.normal[:, 2] < -0.5
    assert np.all(which[top] == 0) and np.all(which[bottom] == 1)
    assert np.all(which >= 0)
    # A ball under the plate cannot be reached from above through it, and vice versa.
    assert not np.any(clear[bottom, 0]) and not np.any(clear[top, 1])
    # Side points (axis horizontal) stay with their neighbours: few set-up changes per loop.
    changes = np.sum((np.diff(which) != 0) & (np.diff(path.pass_id) == 0))
    assert changes <= 4 * path.n_passes


def test_a_point_no_setup_reaches_is_a_clear_error(plate):
    V, F, tool, path, g, setups = plate
    machine = replace(get_machine("generic-3axis"), vertical_reach_deg=60.0)
    side = int(np.argmin(np.abs(g.axis[:, 2])))  # the most horizontal tool axis
    assert abs(g.axis[side, 2]) < 0.5  # more than 60 deg from both spindles
    with pytest.raises(MachineLimitError, match=r"toolpath point \d+ \(pass \d+\) at contact"):
        assign_setups(g.axis, setups, machine, tool, pass_id=path.pass_id, contact=g.contact)
    with pytest.raises(MachineLimitError, match="reachable in no set-up"):
        assign_setups(g.axis[side : side + 1], setups, machine, tool)
    # Blocked columns count too: nothing reaches the top face if set-up 1 is blocked.
    blocked = np.zeros((len(g), 2), bool)
    blocked[:, 1] = True
    with pytest.raises(MachineLimitError, match="tool collides"):
        assign_setups(g.axis, setups, get_machine("generic-3axis"), tool, clear=blocked)
    # Or left out (-1), for the repair to name them and cut the rest.
    which = assign_setups(
        g.axis, setups, machine, tool, pass_id=path.pass_id, refuse_unreachable=False
    )
    assert which[side] == -1 and np.any(which >= 0)


def test_each_setup_program_is_vertical_gouge_free_and_posts_exactly(plate, tmp_path):
    V, F, tool, path, g, setups = plate
    machine = get_machine("generic-3axis")
    mask = np.abs(V[:, 0]) < 6.0
    inside = np.abs(g.contact[:, 0]) < 6.0
    which = assign_setups(
        g.axis,
        setups,
        machine,
        tool,
        pass_id=path.pass_id,
        candidates=inside,
        clear=clear_columns(g.centre, setups, V, F, tool, candidates=inside),
    )
    for j, setup in enumerate(setups):
        up = spindle_direction(setup)
        prog = clip_to_region(
            vertical_geometry(g, setup, tool),
            path,
            mask,
            V,
            F,
            tool,
            point_mask=which == j,
            retract_direction=up,
        )
        assert len(prog) > 0
        np.testing.assert_allclose(prog.axis, np.tile(up, (len(prog), 1)), atol=1e-12)
        check_gouge(prog, V, F, tool, protected_mask=~mask)
        # Its points face this set-up's spindle, up to the ball slack past the equator.
        assert np.all(g.normal[which == j] @ up > -np.sin(np.radians(3.4)))
        assert np.any(prog.motion == Motion.FEED)
        if find_rs274() is None:
            continue
        from blade_cam.cam.posts.gcode import write_gcode

        out = tmp_path / f"setup{j + 1}.ngc"
        posted = write_gcode(
            out, prog, machine, setup=setup, header_comments=(f"set-up {j + 1}", "R | t")
        )
        assert f"(set-up {j + 1})" in out.read_text()
        check = check_rs274(run_rs274(out), posted, prog)
        assert check.ok, check.message
        assert check.max_tip_error_mm < 1e-3
