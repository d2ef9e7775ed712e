"""The whole BladeCAM flow in freecadcmd through the real engine, on a tiny case.

One freecadcmd run (module fixture) does: repair flow from files, reconstruct, nominal
toolpaths, transfer + clip, deviation colours, export through FreeCAD's linuxcnc post,
save / reopen / parametric recompute, and bad input; each test checks one part.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent / "freecad"))

import harness  # noqa: E402

from blade_cam.tolerances import TOOLPATH  # noqa: E402

pytestmark = [pytest.mark.freecad, pytest.mark.slow]
MACHINE = "generic-5axis-ac-trt"
# The flow runs with the engine's gouge check on; BLADECAM_GOUGE_CHECK=0 turns it off for
# debugging a case whose coarse mesh trips it.
GOUGE_CHECK = os.environ.get("BLADECAM_GOUGE_CHECK", "1") == "1"


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory, tiny_case_dir):
    harness.require("freecadcmd")
    root = tmp_path_factory.mktemp("fc_flow")
    case = harness.tiny_case(
        root, tiny_case_dir, ("reconstruct", "repair", "toolpaths", "transfer", "compare")
    )
    return root, case


@pytest.fixture(scope="module")
def flow_run(tiny_case):
    root, case = tiny_case
    work = root / "work"
    work.mkdir()
    # A scan that does not fit the nominal: a noisy sphere far bigger than the blade.
    rng = np.random.default_rng(0)
    sphere = rng.normal(size=(3000, 3))
    sphere = 200.0 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True)
    trimesh.PointCloud(sphere).export(root / "bad_scan.ply")
    (root / "not_a_mesh.ply").write_text("this is not a PLY file\n", encoding="utf-8")
    env = {
        "BLADECAM_ENGINE": str(harness.CLI),
        "BLADECAM_CASE": str(case),
        "BLADECAM_WORK": str(work),
        "BLADECAM_MACHINE": MACHINE,
        "BLADECAM_BAD_SCAN": str(root / "bad_scan.ply"),
        "BLADECAM_BAD_NOMINAL": str(root / "not_a_mesh.ply"),
    }
    results, proc = harness.run_script("headless_flow.py", root, env, timeout=1500)
    return results, proc, case, work


def test_flow_creates_the_expected_objects(flow_run):
    results, _, case, _ = flow_run
    flow = harness.value(results, "flow")
    types = flow["objects"]
    assert types["Nominal"] == "Mesh::Feature" and types["Scan"] == "Points::Feature"
    assert types["Deformed"] == "Mesh::Feature"
    assert types["RepairToolpath"] == "Path::FeaturePython"
    assert types["TC_BallEnd"] == "Path::FeaturePython"
    # The deformed model keeps the nominal topology.
    assert flow["deformed_points"] == flow["nominal_points"]
    assert flow["deformed_facets"] == flow["nominal_facets"]
    nominal = trimesh.load(case / "nominal.ply", process=False)
    assert flow["nominal_points"] == len(nominal.vertices)
    repair = flow["repair"]
    assert repair["proxy"] == "BladeCAM::Repair" and repair["moves"] > 10
    assert repair["g1"] > 0 and repair["tc"]["diameter"] == pytest.approx(6.0)
    # The ToolController's bit is FreeCAD's ball-end tool bit (its shape file) sized as the
    # engine's tool (the report's program.tool: diameter, flute, shank and overall length).
    report = json.loads(Path(flow["simulation"]).read_text())
    engine_tool = report["program"]["tool"]
    # The Repair's Strategies went to the engine (repair --strategy finishing).
    assert flow["strategies"] == ["finishing"]
    assert report["toolpaths"]["source"] == "strategies: finishing"
    assert repair["tc"]["shape"] == "ballend.fcstd"
    assert repair["tc"]["number"] == engine_tool["tool_number"]
    for key in ("diameter_mm", "flute_length_mm", "shank_diameter_mm", "overall_length_mm"):
        assert repair["tc"]["bit"][key] == pytest.approx(engine_tool[key]), key
    # The Report summary says what the program does to the part, not mesh counts.
    assert re.search(r"gouge \d+\.\d{4} mm", flow["summary"])
    assert re.search(r"material left \(max\) \d+\.\d{4} mm", flow["summary"])
    assert Path(flow["gcode"]).is_file() and Path(flow["simulation"]).is_file()
    # One program on a 5-axis machine: no set-up Paths (3-axis: test_freecad_setups.py).
    assert Path(flow["gcode"]).name == "repair.ngc" and flow["gcode_files"] == [flow["gcode"]]
    assert flow["setup_paths"] == flow["returned_setups"] == flow["setups_text"] == []


def test_repair_is_a_path_job_and_multi_axis_is_shown_and_posted_right(flow_run):
    results, _, _, _ = flow_run
    info = harness.value(results, "job")
    (job,) = info["jobs"]  # 5-axis: one program, one Job
    assert job["models"] == 1 and job["operations"] == [info["repair"]]
    assert job["tools"] == [info["tc"]]  # our tool controller, FreeCAD's default removed
    assert job["clearance"] == pytest.approx(10.0) and job["safe"] == pytest.approx(5.0)
    # The stock is the part as welded: the solid of the engine's deposited.ply (the
    # deformed model, its deposit raised to the scanned weld; FreeCAD's "existing solid"
    # stock type) where the engine writes one, so the finished blade is inside it.
    stock = job["stock_info"]
    deposited = harness.value(results, "flow")["deposited"]
    if harness.engine_writes_deposit():
        assert Path(deposited).name == "deposited.ply"
        harness.check_deposit_stock(stock, deposited)
    else:  # one valid solid bounded by the scan's convex hull: every scan point in it
        assert deposited == "" and stock["source"] == "scan hull"
        assert stock["type"] == "Part::FeaturePython" and stock["stock_type"] == "Unknown"
        assert stock["valid"] and stock["solids"] == 1
        np.testing.assert_allclose(stock["box"], info["scan"], atol=1e-6)
        assert stock["inside"] == stock["sampled"] > 100
        box_volume = float(np.prod(np.subtract(info["scan"][3:], info["scan"][:3])))
        assert 0.0 < stock["volume"] < 0.6 * box_volume
    # Multi-axis: the preview is the cutter locations on the blade (no A/B swirl), the axis
    # drawn beside; posting the Job writes the engine's G-code for the machine.
    assert info["multi_axis"] and info["ab_words"] == 0 and info["axes_edges"] > 10
    lo, hi = np.array(info["deformed"][:3]), np.array(info["deformed"][3:])
    assert (np.array(info["feeds_min"]) >= lo - 3.5).all()  # ball radius 3 mm
    assert (np.array(info["feeds_max"]) <= hi + 3.5).all()
    assert info["post_is_engine_gcode"]
    proc = harness.rs274(Path(info["post_file"]))
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]


def test_step_commands_reconstruct_toolpaths_transfer_deviation(flow_run):
    results, _, _, _ = flow_run
    flow = harness.value(results, "flow")
    steps = harness.value(results, "steps")
    rec = steps["reconstruction"]
    assert rec["type"] == "Mesh::FeaturePython" and rec["proxy"] == "BladeCAM::Reconstruction"
    assert rec["points"] == flow["nominal_points"] and Path(rec["result"]).is_file()
    paths = steps["toolpaths"]
    assert paths["proxy"] == "BladeCAM::Toolpaths" and paths["moves"] > 10
    assert paths["npz_exists"] and Path(paths["npz"]).parent.name == "NominalToolpaths"
    moved = steps["transfer"]
    assert moved["proxy"] == "BladeCAM::Transfer"
    assert 0 < moved["moves"] <= paths["moves"] * 2  # clipped to the deposit (plus leads)
    assert Path(steps["deviation"]["png"]).is_file()
    # The engine's per-vertex errors colour the model, one colour per vertex.
    assert steps["deviation"]["coloured"] and steps["deviation"]["colours"] == rec["points"]


def test_linuxcnc_post_export_passes_rs274(flow_run):
    results, _, _, _ = flow_run
    exported = harness.value(results, "export")
    for name, entry in exported.items():
        text = Path(entry["file"]).read_text()
        if name == "transfer":  # Rotary 'ab': FreeCAD's own post, A/B tilt words
            assert "linuxcnc_post" in text and re.search(r"^G1 .* A-?\d", text, re.MULTILINE)
        proc = harness.rs274(Path(entry["file"]))
        assert proc.returncode == 0, f"{name}: {proc.stdout[-1500:]}{proc.stderr[-1500:]}"
        assert len(re.findall(r"STRAIGHT_FEED", proc.stdout)) > 0


def test_document_saves_and_reopens_with_parameters(flow_run):
    results, _, _, _ = flow_run
    flow = harness.value(results, "flow")
    info = harness.value(results, "save_reopen")
    assert info["names_equal"]
    assert info["tool_diameter"] == pytest.approx(6.0)
    assert info["scallop"] == pytest.approx(0.1)
    # No allowance given: the engine's repair default, and the property says so.
    assert info["finish_allowance"] == pytest.approx(TOOLPATH.finish_allowance_mm)
    assert info["simulation_allowance"] == pytest.approx(TOOLPATH.finish_allowance_mm)
    assert info["machine"] == MACHINE and info["dialect"] == "linuxcnc"
    assert info["gouge_check"] is GOUGE_CHECK
    assert info["nominal"] == "Nominal" and info["scan"] == "Scan"
    assert info["repair"]["proxy"] == "BladeCAM::Repair"
    assert info["repair"]["commands"] == flow["repair"]["commands"]
    assert info["deformed_points"] == flow["deformed_points"]
    assert "scallop" in info["tooltip"].lower()
    assert info["reconstruction"]["proxy"] == "BladeCAM::Reconstruction"
    # The reopened Path exports the same G-code (but for the time stamp).
    exported = harness.value(results, "export")["repair"]["file"]

    def body(path):
        return [line for line in Path(path).read_text().splitlines() if "Output Time" not in line]

    # FreeCAD stores Path values in the document with finite precision, so a reloaded
    # tilt angle may differ in the post's last printed digit: compare word by word.
    again, first = body(info["reexport"]), body(exported)
    assert len(again) == len(first)
    for a, b in zip(again, first, strict=True):
        wa, wb = a.split(), b.split()
        assert [w[0] for w in wa] == [w[0] for w in wb], (a, b)
        for x, y in zip(wa, wb, strict=True):
            if x != y:
                assert x[0] in "XYZABCF" and abs(float(x[1:]) - float(y[1:])) <= 0.0011, (a, b)
    recompute = info["recompute"]
    assert recompute["moves_after"] == recompute["moves_before"]
    assert "Invalid" not in recompute["state"]


def test_engine_runs_once_per_step(flow_run):
    # No hidden re-runs: one engine call per command; a recompute with unchanged inputs
    # runs none; the forced transfer after the move runs once.
    results, _, _, _ = flow_run
    runs = harness.value(results, "engine_runs")
    expected = ["repair", "reconstruct", "toolpaths", "transfer", "compare", "toolpaths"]
    assert runs == [*expected, "transfer"]


def test_two_toolpaths_objects_keep_their_own_files_and_tools(flow_run):
    results, _, _, _ = flow_run
    two = harness.value(results, "second_toolpaths")
    first, second = two["first"], two["second"]
    assert first["name"] == "NominalToolpaths" and second["name"] == "NominalToolpaths001"
    assert Path(first["npz"]).parent.name == "NominalToolpaths"
    assert Path(second["npz"]).parent.name == "NominalToolpaths001"
    assert two["first_unchanged"]  # the second run did not overwrite the first's files
    assert first["tc"] != second["tc"]
    assert first["tc_diameter"] == pytest.approx(6.0) and "D6 mm" in first["comment"]
    for item in (first, second):  # each bit sized as the engine's tool in its own NPZ
        engine_tool = item["engine_tool"]
        for key in ("diameter_mm", "flute_length_mm", "shank_diameter_mm", "overall_length_mm"):
            assert item["bit"][key] == pytest.approx(engine_tool[key]), (item["name"], key)
    assert second["engine_tool"]["overall_length_mm"] != first["engine_tool"]["overall_length_mm"]
    assert second["tc_diameter"] == pytest.approx(4.0) and "D4 mm" in second["comment"]


def test_recompute_with_unchanged_inputs_runs_no_engine(flow_run):
    results, _, _, _ = flow_run
    info = harness.value(results, "no_rerun")
    assert info["runs_after_touch"] == 0 and info["runs_after_rotary"] == 0
    # The transferred 5-axis program is tilted: 'none' is refused with one error line and
    # the Path stays the same, valid.
    assert info["rotary"] == "auto" and info["g1"][0] == info["g1"][1] > 0
    assert info["invalid"] == [] and "Invalid" not in info["state"]


def test_moved_document_finds_its_files(flow_run):
    results, _, _, _ = flow_run
    info = harness.value(results, "moved_document")
    # The old folder is gone; the copy the FCStd carries (FreeCAD's transient folder) is used.
    assert not info["old_file_exists"] and info["toolpath_file_exists"]
    assert info["toolpath_file"].endswith("nominal_paths.npz")
    assert info["runs"] == ["transfer"] and info["moves"] > 0 and info["invalid"] == []
    assert "moved_elsewhere" in info["cldata"]  # results next to the moved document


def test_bad_input_message_and_document_unchanged(flow_run):
    results, _, _, _ = flow_run
    bad = harness.value(results, "bad_input")
    not_mesh, missing, unfit = bad["errors"]
    assert not_mesh["message"], "a file that is not a mesh was accepted"
    assert "not_a_mesh.ply" in not_mesh["message"]
    assert missing["type"] == "WorkbenchInputError"
    assert re.search(r"missing_scan\.ply: scan file not found", missing["message"])
    assert unfit["type"] == "EngineError"
    assert unfit["message"].startswith("blade-cam: error:")
    assert bad["unchanged"]
