"""Foreign nominal meshes of one tiny case, built once per test session."""

from __future__ import annotations

from functools import cache, lru_cache

from blade_cam.synth.case import make_case
from blade_cam.synth.foreign import ForeignKind, foreign_case

#: Element sizes of the test meshes (coarse: these are tests, not benchmarks).
TEST_SIZES_MM = {ForeignKind.GMSH: 3.0, ForeignKind.REMESH: 1.5, ForeignKind.CAPLESS: 1.2}


@lru_cache(maxsize=1)
def tiny_case():
    """The tiny ``paper`` case (structured nominal)."""
    return make_case("paper", seed=3, size="tiny")


@cache
def tiny_foreign_case(kind: str):
    """The tiny case bound to a foreign nominal of ``kind``."""
    k = ForeignKind(kind)
    return foreign_case(tiny_case(), k, size_mm=TEST_SIZES_MM.get(k))
