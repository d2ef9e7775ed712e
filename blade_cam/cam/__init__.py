"""CAM for adaptive blade repair: toolpaths, transfer, clipping, correction, posts.

The public API, loaded lazily (``import blade_cam.cam`` stays cheap; each name imports its
module on first use):

- the repair flow as named steps: :func:`run_repair` (:class:`RepairOptions`),
  :func:`prepare_nominal` (:class:`PreparedNominal`, compute once per nominal),
  :func:`nominal_toolpaths`, :func:`find_deposit`, :func:`transfer_paths`, :func:`plan_setups`,
  :func:`correct_programs`, :func:`post_programs`, :func:`deformed_step`; the nominal as
  every step reads it: :func:`read_nominal` (outward oriented, :func:`oriented_nominal`);
- programs and tools: :class:`ClProgram`, :class:`Motion`, :class:`BallEndMill`,
  :func:`default_tool`, :func:`tool_for_diameter`, :class:`BoundToolpath`;
- checks and corrections: :func:`check_gouge`, :func:`correct_program`,
  :func:`safe_links`, :func:`stock_clearance`, :func:`body_clearance`,
  :func:`swept_body_clearance`, :func:`simulate`,
  :func:`sweep_verify` (the independent verifier);
- the deposit: :func:`deposit_mask`, :func:`deposit_excess`, :func:`deposited_surface`
  (the as-welded surface), :func:`deposit_estimate`; clipping:
  :func:`clip_to_region`; transfer: :func:`transfer`.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "BallEndMill": "tools",
    "default_tool": "tools",
    "tool_for_diameter": "tools",
    "ClProgram": "program",
    "Motion": "program",
    "BoundToolpath": "toolpath",
    "check_gouge": "gouge",
    "GougeReport": "gouge",
    "correct_program": "correction",
    "CorrectionReport": "correction",
    "safe_links": "links",
    "stock_clearance": "links",
    "body_clearance": "gouge",
    "swept_body_clearance": "gouge",
    "simulate": "simulation",
    "SimulationReport": "simulation",
    "sweep_verify": "sweep",
    "SweepReport": "sweep",
    "deposit_mask": "deposit",
    "deposit_excess": "deposit",
    "deposited_surface": "deposit",
    "DepositedSurface": "deposit",
    "deposit_estimate": "deposit",
    "DepositEstimate": "deposit",
    "clip_to_region": "clipping",
    "transfer": "transfer",
    "run_repair": "repair",
    "RepairResult": "repair",
    "RepairOptions": "repair",
    "prepare_nominal": "repair",
    "PreparedNominal": "repair",
    "nominal_toolpaths": "repair",
    "find_deposit": "repair",
    "transfer_paths": "repair",
    "plan_setups": "repair",
    "correct_programs": "repair",
    "post_programs": "repair",
    "deformed_step": "repair",
    "read_nominal": "repair",
    "oriented_nominal": "repair",
    "STRATEGIES": "repair",
    "DEFAULT_STRATEGIES": "repair",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"blade_cam.cam.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'blade_cam.cam' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
