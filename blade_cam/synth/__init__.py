"""Synthetic blade-repair cases with full truth: blade CAD, deformation, damage, scan."""

from blade_cam.synth.airfoil import LoopLayout, airfoil_section, chord_stations
from blade_cam.synth.blade_cad import (
    BladeDesign,
    BladeMesh,
    MeshResolution,
    blade_mesh,
    blade_solid,
    export_step,
    tessellate,
)
from blade_cam.synth.case import (
    PRESETS,
    SIZES,
    RepairCase,
    ScanTruth,
    make_case,
    preset_parameters,
    read_case,
    scan_truth,
    write_case,
)
from blade_cam.synth.damage import DamageParams, DepositResult, apply_damage_and_deposit
from blade_cam.synth.deformation import DeformationParams, deform
from blade_cam.synth.deformation_kinds import (
    COMBINATIONS,
    KINDS,
    ChordwiseBending,
    CornerCurl,
    DeformationSpec,
    FemLoad,
    LocalDeformation,
    PlateDent,
    SectionFrames,
    SpanMode,
    section_frames,
)
from blade_cam.synth.fir_tree import FirTreeDesign, fir_tree_mesh
from blade_cam.synth.rotor37 import load_rotor37_sections, rotor37_mesh, rotor37_solid
from blade_cam.synth.scanner import NOISE_PROFILES, ScanParams, ScanResult, simulate_scan

__all__ = [
    "COMBINATIONS",
    "KINDS",
    "ChordwiseBending",
    "CornerCurl",
    "DeformationSpec",
    "FemLoad",
    "LocalDeformation",
    "PlateDent",
    "SectionFrames",
    "SpanMode",
    "section_frames",
    "NOISE_PROFILES",
    "PRESETS",
    "SIZES",
    "BladeDesign",
    "BladeMesh",
    "DamageParams",
    "DeformationParams",
    "DepositResult",
    "FirTreeDesign",
    "LoopLayout",
    "MeshResolution",
    "RepairCase",
    "ScanParams",
    "ScanResult",
    "ScanTruth",
    "airfoil_section",
    "apply_damage_and_deposit",
    "blade_mesh",
    "blade_solid",
    "chord_stations",
    "deform",
    "export_step",
    "fir_tree_mesh",
    "load_rotor37_sections",
    "make_case",
    "preset_parameters",
    "read_case",
    "rotor37_mesh",
    "rotor37_solid",
    "scan_truth",
    "simulate_scan",
    "tessellate",
    "write_case",
]
