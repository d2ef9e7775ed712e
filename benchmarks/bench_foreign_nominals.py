"""Benchmark: repair programs on nominal meshes blade_cam's mesher did not make.

The rows of ``bench_cam.py --foreign`` (running this file runs that, same options)::

    .venv/bin/python benchmarks/bench_foreign_nominals.py [--size tiny] [--json out.json]
        [--nominal gmsh --nominal remesh ...] [--machine generic-3axis ...] [--keep DIR]

For each foreign nominal (:mod:`blade_cam.synth.foreign`: gmsh of the STEP, pymeshlab
remeshing and decimation, the capless two-shell mesh and its remeshing, the CAD
tessellation, a rotated copy, Rotor 37 remeshed, the blade scaled to 24 mm and 180 mm)
of one case (deformed, damaged and scanned by the generator), and blade_cam's own mesh
(``own``) as the peer:

1. writes the case folder (``nominal.ply`` the foreign mesh, the truth rebound to it);
2. runs :func:`blade_cam.cam.repair.run_repair` with its defaults on each machine (the
   reconstruction once, on the first machine; the others reuse its ``deformed.ply``
   and the prepared nominal — the machine does not change either);
3. sweeps the posted program independently (:func:`blade_cam.cam.sweep.sweep_verify`)
   against the TRUE deformed blade (the case's structured reference mesh, the physical
   truth): gouge, material left on the repaired (damaged) region, rapid links inside the
   part (the true blade and the scanned stock still there when the rapid runs); then
   against the true deformed positions on the nominal's own topology (with the nominal's
   representation error as the floor) and against blade_cam's deformed model (the CAM
   alone);
4. gives one row per nominal and machine: labels found (tip faces, platform and LE/TE
   vertices), moves, the three sweeps, links inside, wall and CPU seconds (the machine is
   shared: wall time misleads, CPU time is the process's); :data:`TABLE_NOTES` says what
   each column means and which one issue 10's target applies to.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

MACHINES = ("generic-5axis-ac-trt", "generic-4axis-a", "generic-3axis")
ROTOR37 = Path("/work/shared/data/rotor37")

#: name -> (base case options, scale, foreign kind, foreign options)
NOMINALS: dict[str, tuple[dict, float, str | None, dict]] = {
    "own": ({}, 1.0, None, {}),  # the peer: blade_cam's own mesher
    "gmsh": ({}, 1.0, "gmsh", {"size_mm": 1.0}),
    "remesh": ({}, 1.0, "remesh", {"size_mm": 0.6}),
    "remesh_capless": ({}, 1.0, "remesh", {"size_mm": 0.6, "of": "capless"}),
    "decimate": ({}, 1.0, "decimate", {"fraction": 0.3}),
    "capless": ({}, 1.0, "capless", {}),
    "cad": ({}, 1.0, "cad", {}),
    "rotated": ({}, 1.0, "rotated", {}),
    "rotor37_remesh": ({"rotor37": str(ROTOR37)}, 1.0, "remesh", {"size_mm": 0.8}),
    "scaled_24mm_remesh": ({}, 0.4, "remesh", {"size_mm": 0.3}),
    "scaled_180mm_decimate": ({}, 3.0, "decimate", {"fraction": 0.3}),
}


def _clock():
    return time.perf_counter(), time.process_time()


def _since(t0) -> tuple[float, float]:
    return time.perf_counter() - t0[0], time.process_time() - t0[1]


def _labels(V, F) -> dict:
    from blade_cam.regions import Region
    from blade_cam.segmentation.nominal_regions import segment_nominal

    seg = segment_nominal(V, F)
    return {
        "tip_faces": int(np.sum(seg.face_labels == Region.TIP)),
        "platform_v": int(np.sum(seg.labels == Region.PLATFORM)),
        "le_v": int(np.sum(seg.labels == Region.LEADING_EDGE)),
        "te_v": int(np.sum(seg.labels == Region.TRAILING_EDGE)),
    }


def _independent_check(result, truth_V, truth_F, region, scan, tool) -> dict:
    """Gouge / material left / links of the program against the true deformed blade."""
    from blade_cam.cam.sweep import sweep_verify

    rep = sweep_verify(
        list(result.programs) or result.program,  # set-ups: no travel between them
        truth_V,
        truth_F,
        tool=tool,
        region_mask=region,
        deposit_points=scan,
        surface_spacing_mm=0.15,
    )
    return {
        "check": "sweep",
        "gouge_mm": float(rep.gouge_mm),
        "gouge_move": int(rep.gouge_move),
        "left_mm": None if rep.material_left_mm is None else float(rep.material_left_mm),
        "uncut_fraction": float(rep.uncut_fraction),
        "links_inside": len(rep.links_inside),
        "min_link_clearance_mm": float(rep.min_link_clearance_mm),
        "body_hits": len(rep.body_hits),
    }


def _surface_check(result, V, F, region, tool, prefix: str) -> dict:
    """Ball gouge and material left of the program against another target.

    ``prefix`` names the target: ``own`` the true deformed blade on the nominal's own
    topology (the truth as this nominal can represent it), ``model`` blade_cam's deformed
    model (the CAM alone: what the program was asked to cut). The poses are
    :func:`~blade_cam.cam.sweep.sweep_poses` of every set-up at the physical sweep's step;
    the ball centres' signed distance is the one spatial query's (pseudo-normal sign), the
    material left is the physical sweep's own measure. Links and the tool body are the
    physical sweep's business (the same program).
    """
    from blade_cam.cam.sweep import _material_left, sweep_poses
    from blade_cam.geometry.closest_point import MeshQuery

    r = tool.radius_mm
    centres = []
    for prog in list(result.programs) or [result.program]:
        poses = sweep_poses(prog, step_mm=0.05 * r, reach_mm=r)
        feed = ~poses.rapid
        centres.append(poses.tip[feed] + r * poses.axis[feed])
    C = np.vstack(centres)
    q = MeshQuery(V, F)
    sd = q.signed_distance(C, upper_bound=r + 1.0)
    # libigl's pruned walk gives a point beyond the bound a wrong sign now and then
    # (measured: 3 of 5000 points 4-40 mm off the decimated blade read -4 mm, "inside",
    # and a centre 3.6 mm off a model read inside it): those and every reading that
    # would be a gouge come from the exact closest point.
    far = (np.abs(sd) >= r + 1.0 - 1e-9) | (sd < r)
    if np.any(far):
        sd[far] = np.clip(q.closest(C[far], signed=True).distance, -r - 1.0, r + 1.0)
    left, *_ = _material_left(
        V, F, region, C, r, spacing=0.15, edge_exclusion_mm=0.0, threshold=0.02, cap=1.0
    )
    out = {
        f"gouge_{prefix}_mm": float(max(0.0, np.max(r - sd))),
        f"left_{prefix}_mm": float(left),
    }
    if prefix == "model":
        out["reach_model_mm"] = _ball_reach_left(V, F, region, r)
    return out


def _ball_reach_left(V, F, region, r: float, *, spacing: float = 0.15) -> float:
    """Material any ball of radius ``r`` leaves on the region: where the surface is too
    tight for it (dips of a coarse faceted leading edge), whatever the toolpath.

    Each surface sample (the sweep's own sampling) gets a ball tangent to it along its
    normal, pushed out of the surface where it cuts in; the largest distance from a
    sample to the union of those non-gouging balls is the estimate (an upper bound of the
    ball's morphological opening, from the tangent directions only).
    """
    from blade_cam.cam.sweep import _surface_samples
    from blade_cam.geometry.closest_point import MeshQuery
    from blade_cam.geometry.mesh_ops import face_normals, vertex_normals

    face_mask = np.all(np.asarray(region, dtype=bool)[F], axis=1)
    S, fid = _surface_samples(V, F, face_mask, spacing)
    # _surface_samples gives the region's vertices first (face -1), then the face grids
    n = np.empty_like(S)
    n[fid >= 0] = face_normals(V, F)[fid[fid >= 0]]
    n[fid < 0] = vertex_normals(V, F)[np.unique(F[face_mask])]
    q = MeshQuery(V, F)
    c = S + r * n
    for _ in range(6):
        cp = q.closest(c, signed=True)
        bad = cp.distance < r - 1e-6
        if not np.any(bad):
            break
        v = c[bad] - cp.points[bad]
        lv = np.maximum(np.linalg.norm(v, axis=1), 1e-300)[:, None]
        out = np.where((cp.distance[bad] >= 0)[:, None], v / lv, -v / lv)
        c[bad] = cp.points[bad] + r * out
    d, _ = cKDTree(c).query(S)
    return float(max(0.0, (d - r).max()))


def _floor(fc) -> float:
    """The nominal's representation error on the damaged region (0 for blade_cam's own)."""
    info = fc.parameters.get("nominal_mesh", {})
    return float(info.get("representation_error_mm", {}).get("damaged", 0.0))


def _run_nominal(name: str, size: str, machines, seed: int, work: Path) -> list[dict]:
    """Every machine's row of one nominal (the case built once, reconstructed once)."""
    state = build_nominal(name, size, seed, work)
    rows = [run_machine(state, machine, work) for machine in machines]
    return rows


def build_nominal(name: str, size: str, seed: int, work: Path) -> dict:
    """The case folder of one nominal and what its machines' rows share.

    Returns a dict: ``name``, ``case`` (the structured case: physical truth), ``fc`` (the
    case on the foreign nominal), ``folder``, ``labels``, ``build_wall_s``, ``kind``, and
    ``prepared`` / ``deformed`` (filled by the first :func:`run_machine`: the machine does
    not change either); or ``name`` and ``error`` when the case could not be built.
    """
    from blade_cam.synth.case import make_case, write_case
    from blade_cam.synth.foreign import foreign_case, scale_case

    base_kw, scale, kind, opts = NOMINALS[name]
    if "rotor37" in base_kw and not ROTOR37.is_dir():
        return {"name": name, "error": f"{ROTOR37} not found"}
    t0 = _clock()
    try:
        case = make_case("paper", seed=seed, size=size, **base_kw)
        if scale != 1.0:
            case = scale_case(case, scale)
        fc = case if kind is None else foreign_case(case, kind, **opts)
        folder = write_case(fc, work / name)
        labels = _labels(fc.nominal_vertices, fc.nominal_faces)
    except Exception as exc:  # a benchmark reports every failure and goes on
        traceback.print_exc(file=sys.stderr)
        return {"name": name, "error": f"build: {type(exc).__name__}: {str(exc)[:160]}"}
    return {
        "name": name,
        "case": case,
        "fc": fc,
        "kind": kind,
        "folder": folder,
        "labels": labels,
        "build_wall_s": round(_since(t0)[0], 1),
        "prepared": None,
        "deformed": None,
    }


def run_machine(state: dict, machine: str, work: Path) -> dict:
    """One row: the repair of ``state``'s nominal on ``machine`` and its three sweeps."""
    from blade_cam.cam.repair import prepare_nominal, run_repair
    from blade_cam.cam.tools import default_tool
    from blade_cam.io.mesh_io import read_mesh

    name = state["name"]
    if "error" in state:
        row = {"nominal": name, "error": state["error"]}
        print(json.dumps(row), flush=True)
        return row
    case, fc, folder, kind = state["case"], state["fc"], state["folder"], state["kind"]
    tool = default_tool()
    row = {
        "nominal": name,
        "machine": machine,
        "vertices": len(fc.nominal_vertices),
        "build_wall_s": state["build_wall_s"],
        "floor_mm": _floor(fc),
        **state["labels"],
    }
    t1 = _clock()
    try:
        if state["prepared"] is None:
            state["prepared"] = prepare_nominal(folder / "nominal.ply", tool=tool)
        result = run_repair(
            folder / "nominal.ply",
            folder / "scan.ply",
            work / f"{name}-{machine}",
            machine=machine,
            deformed=state["deformed"],
            prepared=state["prepared"],
        )
        wall, cpu = _since(t1)
        seconds = result.report["seconds"]
        row.update(
            moves=len(result.program),
            wall_s=round(wall, 1),
            cpu_s=round(cpu, 1),
            correct_s=round(seconds.get("correct_s", 0.0), 1),
            reconstruction="yes" if state["deformed"] is None else "reused",
        )
        if state["deformed"] is None:
            state["deformed"] = result.files["deformed"]
        row.update(
            _independent_check(
                result,
                case.reference_vertices,
                case.nominal_faces,
                case.damaged,
                case.scan_points,
                tool,
            )
        )
        if kind is not None:  # own mesh: its own topology is the physical truth
            row.update(
                _surface_check(
                    result, fc.reference_vertices, fc.nominal_faces, fc.damaged, tool, "own"
                )
            )
        else:
            row.update(gouge_own_mm=row["gouge_mm"], left_own_mm=row["left_mm"])
        Vd, Fd = read_mesh(result.files["deformed"])
        row.update(_surface_check(result, Vd, Fd, fc.damaged, tool, "model"))
    except Exception as exc:  # a benchmark reports every failure and goes on
        wall, cpu = _since(t1)
        row.update(
            error=f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}",
            wall_s=round(wall, 1),
            cpu_s=round(cpu, 1),
        )
        traceback.print_exc(file=sys.stderr)
    print(json.dumps(row), flush=True)
    return row


def _mm(r: dict, key: str) -> str:
    v = r.get(key)
    return f"{float('nan') if v is None else v:6.3f}"


def _table(rows: list[dict]) -> str:
    """One line per nominal and machine (see :data:`TABLE_NOTES` for the columns)."""
    head = (
        f"{'nominal':22s} {'machine':21s} {'verts':>6s} {'tipF':>5s} {'platV':>6s} "
        f"{'LE/TE v':>9s} {'moves':>6s} | {'gouge':>6s} {'left':>6s} | {'gouge':>6s} "
        f"{'left':>6s} {'floor':>6s} | {'gouge':>6s} {'left':>6s} {'reach':>6s} | "
        f"{'links':>5s} "
        f"{'wall s':>7s} {'cpu s':>6s} {'corr s':>6s}  note"
    )
    over = (
        f"{'':74s}| {'physical truth':13s} | {'own topology, floor':20s} | "
        f"{'vs model, reach':20s} |"
    )
    lines = [over, head, "-" * len(head)]
    for r in rows:
        if "machine" not in r:
            lines.append(f"{r['nominal']:22s} skipped: {r.get('error')}")
            continue
        lines.append(
            f"{r['nominal']:22s} {r['machine']:21s} {r.get('vertices', 0):6d} "
            f"{r.get('tip_faces', 0):5d} {r.get('platform_v', 0):6d} "
            f"{r.get('le_v', 0):4d}/{r.get('te_v', 0):<4d} {r.get('moves', 0):6d} | "
            f"{_mm(r, 'gouge_mm')} {_mm(r, 'left_mm')} | {_mm(r, 'gouge_own_mm')} "
            f"{_mm(r, 'left_own_mm')} {_mm(r, 'floor_mm')} | {_mm(r, 'gouge_model_mm')} "
            f"{_mm(r, 'left_model_mm')} {_mm(r, 'reach_model_mm')} | "
            f"{r.get('links_inside', -1):5d} {r.get('wall_s', 0):7.1f} {r.get('cpu_s', 0):6.1f} "
            f"{r.get('correct_s', 0):6.1f}"
            f"  {r.get('error', r.get('reconstruction', ''))}"
        )
    return "\n".join(lines)


#: What the columns of :func:`_table` mean, and which figure issue 10's target applies to.
TABLE_NOTES = """\
Columns: nominal mesh, machine, nominal vertices, tip faces / platform / LE / TE labels
found, program moves; then three independent sweeps (`cam.sweep.sweep_verify`) of the
posted program (all set-ups in sequence), gouge and material left (mm) on the repaired
(damaged) region:
- **physical truth**: the case's true deformed blade on blade_cam's structured mesh;
- **own-topology truth**: the same true deformed positions at the foreign nominal's own
  vertices, on its own triangles (`rebind_case`'s `reference_vertices`): the truth as this
  nominal can represent it; `floor` is the nominal's representation error on the damaged
  region (`representation_error_mm["damaged"]`: how far the physical blade lies from the
  nominal's facets there, which no deformation of this nominal reaches);
- **vs model**: against blade_cam's own deformed model (the CAM alone: what the program
  was asked to cut; the rest of the truth figures is reconstruction error).
  `reach`: what any ball of the tool's radius must leave on the model's repaired region
  (dips of a coarse faceted leading edge too tight for it: tangent balls pushed out of
  the surface, an upper bound), the floor of the `left` columns for that tool.
The physical sweep checks ball, flutes, shank and links; the other two the ball (gouge)
and the ball envelope (material left) at the same pose step.
Then rapid links inside the part (true blade + scanned stock still there when the rapid
runs), repair wall / CPU seconds, correction step wall seconds (`yes`: this row
reconstructed, `reused`: the first machine's reconstruction).

Which figure the target (gouge <= 0.01, left <= 0.02 mm) applies to: the **own-topology
truth**. Under the deposit only the nominal says where the blade is; where a coarse
nominal's facets cut the 0.1 mm leading-edge nose by `floor` mm, the physical-truth gouge
cannot fall below that floor whatever the CAM and the reconstruction do, so judging a
nominal by it judges the mesh, not blade_cam. The physical column stays for the shop's
view (for blade_cam's own mesh, `own`, both are the same). The `vs model` column says how
much of the gap is the CAM's (scallop, correction) and how much the reconstruction's.
"""


#: Issue 10's target on the repaired region (mm), judged on the own-topology truth.
TARGET_GOUGE_MM = 0.01
TARGET_LEFT_MM = 0.02


def _meets(r: dict, gouge_key: str, left_key: str) -> bool:
    g, left = r.get(gouge_key), r.get(left_key)
    return (
        g is not None
        and left is not None
        and g <= TARGET_GOUGE_MM
        and left <= TARGET_LEFT_MM
        and r.get("links_inside", 1) == 0
    )


def target_summary(rows: list[dict]) -> str:
    """Which rows meet the target, on the own-topology and on the physical truth."""
    done = [r for r in rows if "gouge_mm" in r]
    lines = []
    for label, g, left in (
        ("own-topology truth", "gouge_own_mm", "left_own_mm"),
        ("physical truth", "gouge_mm", "left_mm"),
        ("vs model (CAM alone)", "gouge_model_mm", "left_model_mm"),
    ):
        ok = [r for r in done if _meets(r, g, left)]
        full = sorted(
            {
                r["nominal"]
                for r in done
                if r["nominal"] != "own"
                and all(_meets(q, g, left) for q in done if q["nominal"] == r["nominal"])
            }
        )
        lines.append(
            f"target (gouge <= {TARGET_GOUGE_MM}, left <= {TARGET_LEFT_MM} mm, 0 links) on "
            f"{label}: {len(ok)} of {len(done)} rows; foreign nominals on every machine: "
            f"{len(full)} ({', '.join(full) or '-'})"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    """The same table as ``bench_cam.py --foreign`` (one table, one implementation)."""
    import bench_cam

    return bench_cam.main(["--foreign", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    raise SystemExit(main())
