"""The whole BladeCAM flow in freecadcmd through the real engine, on a tiny case.

One freecadcmd run (module fixture) does: repair flow from files, reconstruct, nominal
toolpaths, transfer + clip, deviation colours, export through FreeCAD's linuxcnc post,
save / reopen / parametric recompute, and bad input; each test checks one part.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent / "freecad"))

import harness  # noqa: E402

pytestmark = [pytest.mark.freecad, pytest.mark.slow]
MACHINE = "generic-5axis-ac-trt"
# The flow runs with the engine's gouge check on; BLADECAM_GOUGE_CHECK=0 turns it off for
# debugging a case whose coarse mesh trips it.
GOUGE_CHECK = os.environ.get("BLADECAM_GOUGE_CHECK", "1") == "1"


@pytest.fixture(scope="module")
def tiny_case(tmp_path_factory):
    harness.require("freecadcmd")
    root = tmp_path_factory.mktemp("fc_flow")
    case = harness.tiny_case(
        root, ("make-case", "reconstruct", "repair", "toolpaths", "transfer", "compare")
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
    assert Path(flow["gcode"]).is_file() and Path(flow["simulation"]).is_file()
    # One program on a 5-axis machine: no set-up Paths (3-axis: test_freecad_setups.py).
    assert Path(flow["gcode"]).name == "repair.ngc" and flow["gcode_files"] == [flow["gcode"]]
    assert flow["setup_paths"] == flow["returned_setups"] == flow["setups_text"] == []


def test_step_commands_reconstruct_toolpaths_transfer_deviation(flow_run):
    results, _, _, _ = flow_run
    flow = harness.value(results, "flow")
    steps = harness.value(results, "steps")
    rec = steps["reconstruction"]
    assert rec["type"] == "Mesh::FeaturePython" and rec["proxy"] == "BladeCAM::Reconstruction"
    assert rec["points"] == flow["nominal_points"] and Path(rec["result"]).is_file()
    paths = steps["toolpaths"]
    assert paths["proxy"] == "BladeCAM::Toolpaths" and paths["moves"] > 10
    assert Path(paths["npz"]).is_file()
    moved = steps["transfer"]
    assert moved["proxy"] == "BladeCAM::Transfer"
    assert 0 < moved["moves"] <= paths["moves"] * 2  # clipped to the deposit (plus leads)
    assert Path(steps["deviation"]["png"]).is_file()
    if steps["deviation"]["coloured"]:
        assert steps["deviation"]["colours"] == rec["points"]


def test_linuxcnc_post_export_passes_rs274(flow_run):
    results, _, _, _ = flow_run
    exported = harness.value(results, "export")
    for name, entry in exported.items():
        text = Path(entry["file"]).read_text()
        assert "(Post Processor: PathScripts.post.linuxcnc_post)" in text or "linuxcnc" in text
        proc = harness.rs274(Path(entry["file"]))
        assert proc.returncode == 0, f"{name}: {proc.stdout[-1500:]}{proc.stderr[-1500:]}"
        assert len(re.findall(r"STRAIGHT_FEED", proc.stdout)) > 0


def test_document_saves_and_reopens_with_parameters(flow_run):
    results, _, _, _ = flow_run
    flow = harness.value(results, "flow")
    info = harness.value(results, "save_reopen")
    assert info["names_equal"]
    assert info["tool_diameter"] == pytest.approx(6.0)
    assert info["scallop"] == pytest.approx(0.02)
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
    # No hidden re-runs: one engine call per command, plus the explicit recompute.
    results, _, _, _ = flow_run
    runs = harness.value(results, "engine_runs")
    assert runs == ["repair", "reconstruct", "toolpaths", "transfer", "compare", "transfer"]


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
