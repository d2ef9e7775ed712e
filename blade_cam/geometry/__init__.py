"""Geometry layer: normals, Laplacians, curvature, closest points, rigid transforms, frames."""

from blade_cam.geometry.blade_frame import BladeFrame, estimate_blade_frame, section_segments
from blade_cam.geometry.closest_point import (
    ClosestPoints,
    MeshQuery,
    RayHits,
    barycentric_coordinates,
    closest_point_on_triangles,
    interpolate,
)
from blade_cam.geometry.curvature import (
    mesh_mean_curvature,
    point_mean_curvature,
    point_normals,
)
from blade_cam.geometry.laplacian import cotangent_laplacian, cotangent_weights, mass_matrix
from blade_cam.geometry.mesh_ops import (
    boundary_edges,
    consistent_winding,
    edges,
    face_areas,
    face_normals,
    is_closed,
    is_consistently_oriented,
    mesh_components,
    sample_surface,
    signed_volume,
    vertex_adjacency,
    vertex_normals,
)
from blade_cam.geometry.rigid import (
    apply_transform,
    compose,
    invert_transform,
    kabsch,
    random_rigid_transform,
    rotation_about_axis,
)

__all__ = [
    "BladeFrame",
    "ClosestPoints",
    "MeshQuery",
    "RayHits",
    "apply_transform",
    "barycentric_coordinates",
    "boundary_edges",
    "closest_point_on_triangles",
    "compose",
    "consistent_winding",
    "cotangent_laplacian",
    "cotangent_weights",
    "edges",
    "estimate_blade_frame",
    "face_areas",
    "face_normals",
    "interpolate",
    "invert_transform",
    "is_closed",
    "is_consistently_oriented",
    "kabsch",
    "mass_matrix",
    "mesh_mean_curvature",
    "point_mean_curvature",
    "point_normals",
    "mesh_components",
    "random_rigid_transform",
    "rotation_about_axis",
    "sample_surface",
    "section_segments",
    "signed_volume",
    "vertex_adjacency",
    "vertex_normals",
]
