"""The addon inside freecadcmd: loading, CLDATA (read by the engine) → Path, FreeCAD's posts."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent / "freecad"))

import harness  # noqa: E402

pytestmark = pytest.mark.freecad

CLDATA = """PARTNO/TIP REPAIR
UNITS/MM
CUTTER/6,3
LOADTL/2
SPINDL/10000,CLW
COOLNT/FLOOD
RAPID
GOTO/0,0,50,0,0,1
FEDRAT/600,MMPM
GOTO/1,2,3,0,0.6,0.8
GOTO/2,2,3,0.6,0,0.8
GOTO/3,2,3
RAPID
GOTO/3,2,50
SPINDL/OFF
FINI
"""


#: The ring's radii and height (mm), the weld's sector (deg) and build-up on the outer wall.
RING = {"r_min": 5.0, "r_max": 10.0, "height": 4.0}
WELD_SECTOR_DEG = (0.0, 60.0)
WELD_MM = 1.5


def _polar(radius: float, degrees: float) -> list[float]:
    angle = np.radians(degrees)
    return [radius * float(np.cos(angle)), radius * float(np.sin(angle)), 0.0]


#: Points and whether each lies in the as-welded ring: its hole (inside the convex hull),
#: the wall, the weld, and outside the wall opposite the weld.
RING_PROBES = [
    ([0.0, 0.0, 0.0], False),
    (_polar(7.5, 90.0), True),
    (_polar(7.5, 180.0), True),
    (_polar(7.5, 270.0), True),
    (_polar(10.75, 30.0), True),
    (_polar(10.75, 210.0), False),
]


def _ring_and_weld():
    """A ring (a shape with a hole: its hull is not it) and the same mesh with a weld built
    up on a sector of its outer wall (same faces), as the engine's deposited.ply would be."""
    ring = trimesh.creation.annulus(**RING)
    vertices = ring.vertices.copy()
    radius = np.hypot(vertices[:, 0], vertices[:, 1])
    angle = np.degrees(np.arctan2(vertices[:, 1], vertices[:, 0])) % 360.0
    lo, hi = WELD_SECTOR_DEG
    outer = np.isclose(radius, RING["r_max"]) & (angle >= lo - 1e-9) & (angle <= hi + 1e-9)
    vertices[outer, :2] *= ((radius[outer] + WELD_MM) / radius[outer])[:, None]
    return ring, trimesh.Trimesh(vertices, ring.faces, process=False)


@pytest.fixture(scope="module")
def addon_run(tmp_path_factory):
    harness.require("freecadcmd")
    if not harness.cli_has("convert"):
        pytest.skip("blade-cam convert not available (the workbench reads files through it)")
    root = tmp_path_factory.mktemp("fc_addon")
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    sphere.export(root / "mesh.ply")
    rng = np.random.default_rng(0)
    points = sphere.vertices + rng.normal(scale=0.01, size=sphere.vertices.shape)
    trimesh.PointCloud(points).export(root / "points.ply")
    (root / "repair.cl").write_text(CLDATA, encoding="utf-8")
    cq = pytest.importorskip("cadquery")
    cq.Workplane().box(20.0, 10.0, 5.0).val().exportStep(str(root / "box.step"))
    (root / "not_a_mesh.ply").write_text("ply\nformat nonsense\n", encoding="utf-8")
    (root / "not_points.xyz").write_text("x y z\n1 2 3\nfour five six\n", encoding="utf-8")
    case = root / "case"
    case.mkdir()
    sphere.export(case / "nominal.ply")
    trimesh.PointCloud(points).export(case / "scan.ply")
    (case / "case.json").write_text('{"format": "blade_cam repair case 1"}', encoding="utf-8")
    (root / "fem_mesh.json").write_text('{"Nodes": [], "Elements": []}', encoding="utf-8")
    ring, welded = _ring_and_weld()
    ring.export(root / "ring.ply")
    welded.export(root / "ring_deposited.ply")
    open_mesh = welded.copy()
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) != 0)  # one triangle gone
    open_mesh.export(root / "open_deposited.ply")
    fine = trimesh.creation.box(extents=(20.0, 10.0, 5.0))
    for _ in range(4):
        fine = fine.subdivide()  # 3,072 triangles on six flat faces
    fine.export(root / "fine_deposited.ply")
    env = {
        "BLADECAM_CASE_JSON": str(case / "case.json"),
        "BLADECAM_FOREIGN_JSON": str(root / "fem_mesh.json"),
        "BLADECAM_STEP": str(root / "box.step"),
        "BLADECAM_NOT_MESH": str(root / "not_a_mesh.ply"),
        "BLADECAM_NOT_POINTS": str(root / "not_points.xyz"),
        "BLADECAM_WORK": str(root),
        "BLADECAM_MESH": str(root / "mesh.ply"),
        "BLADECAM_POINTS": str(root / "points.ply"),
        "BLADECAM_CLDATA": str(root / "repair.cl"),
        "BLADECAM_ENGINE": str(harness.CLI),
        "BLADECAM_RING": str(root / "ring.ply"),
        "BLADECAM_RING_DEPOSITED": str(root / "ring_deposited.ply"),
        "BLADECAM_OPEN_MESH": str(root / "open_deposited.ply"),
        "BLADECAM_RING_PROBES": json.dumps([p for p, _ in RING_PROBES]),
        "BLADECAM_FINE_DEPOSITED": str(root / "fine_deposited.ply"),
    }
    results, proc = harness.run_script("headless_addon.py", root, env, timeout=180)
    return results, proc, root, sphere


def test_addon_loads_as_a_freecad_mod(addon_run):
    results, _, _, _ = addon_run
    loaded = harness.value(results, "loaded_as_mod")
    # FreeCAD ran our Init.py: the case importer is registered for BladeCAM's case files
    # (filter "case.json *.bladecam.json"), not as one more importer of every JSON file.
    assert loaded["case_importers"] == ["BladeCAM.case_import"]
    assert "BladeCAM.case_import" not in loaded["json_importers"]
    modules = harness.value(results, "modules")
    assert "/Mod/BladeCAM/" in modules["file"]
    meta = harness.value(results, "metadata")
    # One workbench entry; the CAM workbench under its 0.20 name (Path) and its 1.x name
    # (CAM), both optional.
    assert meta["name"] == "BladeCAM" and meta["workbench_classnames"] == ["BladeCAMWorkbench"]
    assert meta["workbench_depends"] == [["Path", "CAM", "Mesh", "Points"]]
    # 1.x reports the optional flag (0.20's Metadata does not: [[]]).
    assert meta["workbench_optional"] in ([["Path", "CAM"]], [[]])
    assert meta["freecadmin"].startswith("0.20")
    assert set(meta["depends"]) == {"Mesh", "Points"}


def test_cldata_becomes_a_path_with_tool_controller(addon_run):
    results, _, _, sphere = addon_run
    repair = harness.value(results, "repair_from_engine_files")
    assert repair["type"] == "Path::FeaturePython"
    assert repair["obj_moves"] == 5
    assert repair["feed_mm_per_s"] == pytest.approx([10.0, 10.0, 10.0])  # 600 mm/min
    assert repair["names"][:2] == ["(TIP REPAIR)", "(ball-end mill D6 mm)"]
    # Up to the safe height (highest point 50 + ClearanceOffset 10), over the start, then
    # the program.
    assert repair["first_g0"] == {"Z": pytest.approx(60.0)}
    names = [n for n in repair["names"] if n[0] != "("]
    assert names == ["G0", "G0", "G0", "G1", "G1", "G1", "G0"]
    tc = repair["tool_controller"]
    assert tc["number"] == 2 and tc["diameter"] == pytest.approx(6.0)
    assert tc["spindle"] > 0 and tc["path"][1:] == ["M6", "M3"]
    assert repair["deformed_points"] == repair["nominal_points"] == len(sphere.vertices)
    assert repair["scan_points"] == len(sphere.vertices)


def test_linuxcnc_post_output_passes_rs274(addon_run):
    results, _, _, _ = addon_run
    repair = harness.value(results, "repair_from_engine_files")
    text = repair["posts"]["linuxcnc_text"]
    assert "M6 T2" in text and re.search(r"M3 S\d+", text)
    # The first move after the tool change is up to the safe height.
    after = text[text.index("M6 T2") :].splitlines()
    first_move = next(line for line in after if line.startswith(("G0", "G1")))
    assert first_move.startswith("G0 Z60.000"), after[:6]
    assert re.search(r"G1 X1\.000 Y2\.000 Z3\.000 A-36\.870 B0\.000 F600\.000", text)
    proc = harness.rs274(Path(repair["posts"]["linuxcnc"]["file"]))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    feeds = re.findall(r"STRAIGHT_FEED\(([^)]*)\)", proc.stdout)
    assert len(feeds) == 3
    first = [float(v) for v in feeds[0].split(",")]
    assert first[:5] == pytest.approx([1.0, 2.0, 3.0, -36.87, 0.0])
    assert "SET_FEED_RATE(600.0000)" in proc.stdout


def test_multi_axis_program_previews_tips_and_draws_the_axis(addon_run):
    results, _, _, _ = addon_run
    info = harness.value(results, "multi_axis_auto")
    assert info["multi_axis"] and info["ab_words"] == 0  # no A/B swirl in the preview
    assert info["axes_edges"] == 3  # one segment per feed move (3 here)
    # 10 mm along each feed move's axis: (0, .6, .8), (.6, 0, .8), +Z
    expected = [[0.0, 6.0, 8.0], [6.0, 0.0, 8.0], [0.0, 0.0, 10.0]]
    assert np.allclose(info["axes"], expected, atol=1e-6)
    assert "multi-axis program; FreeCAD's posts cannot carry its tool axis" in info["refused"]


def test_repair_as_a_path_job_posts_through_freecad(addon_run):
    results, _, _, _ = addon_run
    job = harness.value(results, "job")
    assert job["count"] == 1 and job["operations"] == [job["repair"]]
    assert job["tools"] == [job["tc"]]
    proc = harness.rs274(Path(job["file"]))
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    text = Path(job["file"]).read_text()
    assert "M6 T2" in text and text.index("M6 T2") < text.index("G0 Z60.000")
    assert len(re.findall(r"STRAIGHT_FEED", proc.stdout)) == 3


def test_job_stock_is_the_deposit_when_the_engine_wrote_it(addon_run):
    results, _, root, _ = addon_run
    # Without deposited.ply (an older output folder) the stock is the scan's hull.
    assert harness.value(results, "job")["stock_source"] == "scan hull"
    stocks = harness.value(results, "job_deposit_stock")
    welded = stocks["Welded"]
    deposited = trimesh.load(root / "ring_deposited.ply", process=False)
    assert welded["deposited_file"] == str(root / "ring_deposited.ply")
    assert welded["source"] == "deposit" and welded["stock_type"] == "Unknown"
    assert welded["closed"] and welded["valid"] and welded["solids"] == 1
    # The solid is that mesh: its volume and box; the ring's hole (inside the hull) is not
    # in it, the weld is.
    assert welded["volume"] == pytest.approx(deposited.volume, rel=1e-9)
    assert welded["volume"] < 0.9 * deposited.convex_hull.volume
    np.testing.assert_allclose(welded["box"], deposited.bounds.ravel(), atol=1e-9)
    assert welded["inside"] == [inside for _, inside in RING_PROBES]
    # A deposited.ply with a hole is no solid: the scan's hull (with a warning).
    assert stocks["Open"]["source"] == "scan hull" and stocks["Open"]["valid"]


def test_a_recomputed_repair_gets_the_stock_of_its_new_deposit(addon_run):
    results, _, root, _ = addon_run
    refresh = harness.value(results, "job_stock_refresh")
    ring = trimesh.load(root / "ring.ply", process=False)
    welded = trimesh.load(root / "ring_deposited.ply", process=False)
    assert refresh["first"]["volume"] == pytest.approx(ring.volume, rel=1e-9)
    # The same Stock object (set in place), now the welded ring's solid.
    assert refresh["second"]["name"] == refresh["first"]["name"]
    assert refresh["second"]["volume"] == pytest.approx(welded.volume, rel=1e-9)
    assert refresh["source"] == "deposit"
    assert refresh["again"] == [] and refresh["touched"] == []


def test_a_fine_deposit_mesh_is_decimated_for_the_stock(addon_run):
    results, _, root, _ = addon_run
    fine = trimesh.load(root / "fine_deposited.ply", process=False)  # 3,072 triangles
    stock = harness.value(results, "deposit_decimated")
    assert stock["valid"] and stock["closed"]
    assert stock["faces"] <= stock["limit"] < len(fine.faces)
    # Decimation within STOCK_DECIMATE_TOLERANCE_MM: flat faces stay where they are.
    assert stock["volume"] == pytest.approx(fine.volume, rel=1e-6)


def test_cancel_stops_the_engine(addon_run):
    results, _, _, _ = addon_run
    info = harness.value(results, "cancel")
    assert "cancelled by the user" in info["message"] and not info["busy"]


def test_fanuc_and_grbl_posts_export(addon_run):
    results, _, _, _ = addon_run
    posts = harness.value(results, "repair_from_engine_files")["posts"]
    fanuc = Path(posts["fanuc"]["file"]).read_text()
    grbl = Path(posts["grbl"]["file"]).read_text()
    assert fanuc.startswith("%") and "G1 X1.000 Y2.000 Z3.000" in fanuc
    assert "G1 X1.000 Y2.000 Z3.000" in grbl and "F600.000" in grbl


def test_bad_cldata_message_and_document_unchanged(addon_run):
    results, _, _, _ = addon_run
    bad = harness.value(results, "bad_cldata_leaves_document_unchanged")
    assert bad["message"].startswith("blade-cam: error:") and "bad.cl" in bad["message"]
    assert bad["unchanged"]


def test_freecad_own_test_runner_passes(tmp_path):
    # Init.py registers TestBladeCAM with FreeCAD's unit-test runner.
    exe = harness.require("freecadcmd")
    env = dict(os.environ, HOME=str(harness.freecad_home(tmp_path)))
    proc = subprocess.run(
        [*shlex.split(exe), "-t", "TestBladeCAM"],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
        stdin=subprocess.DEVNULL,
    )
    output = proc.stdout + proc.stderr
    assert re.search(r"Ran 2 tests", output), output[-2000:]  # no engine needed
    assert re.search(r"^OK", output, re.MULTILINE), output[-2000:]


def test_step_nominal_is_tessellated_for_display(addon_run):
    results, _, root, _ = addon_run
    step = harness.value(results, "step_nominal")
    assert step["type"] == "Mesh::Feature" and step["facets"] >= 12
    assert step["volume"] == pytest.approx(1000.0, rel=1e-6)
    assert step["source"] == str((root / "box.step").resolve())


def test_bad_files_are_refused_with_their_name(addon_run):
    results, _, _, _ = addon_run
    bad = harness.value(results, "bad_files")
    # Read by blade_cam's reader (through the engine): its one-line message.
    assert re.search(r"EngineError: blade-cam: error: .*not_a_mesh\.ply", bad["nominal_not_mesh"])
    assert re.search(r"repair\.cl: expected a nominal model file", bad["nominal_suffix"])
    assert re.search(r"blade-cam: error: .*not_points\.xyz", bad["scan_not_points"])
    assert bad["objects"] == []


def test_case_json_opens_and_vertex_colours(addon_run):
    results, _, _, sphere = addon_run
    info = harness.value(results, "case_import_and_colours")
    assert info["module"] == "BladeCAM.case_import"
    assert info["objects"] == ["Nominal", "Scan"]
    assert info["colours"] == len(sphere.vertices)
    assert info["first"] == pytest.approx([0.0, 0.0, 1.0])  # 0 -> blue
    assert info["last"][0] > 0.95 and info["last"][2] == 0.0  # near the max -> red
    assert re.search(r"values: expected \d+ \(one per vertex\), got 1", info["wrong"])
    assert re.search(r"fem_mesh\.json: not a BladeCAM case file", info["foreign"])
