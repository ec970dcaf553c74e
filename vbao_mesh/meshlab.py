"""The pymeshlab filter: viewpoint-based ambient occlusion written into a MeshSet's current mesh.

After `import vbao_mesh`, every MeshSet has `compute_scalar_by_viewpoint_ambient_occlusion`.
What lands in the mesh follows SPEC §6; everything else of the mesh and of the other meshes in
the MeshSet stays as it was. Values move through MeshLab's own filters (custom attributes, then
per-face quality function, face-to-vertex transfer, vertex quality smoothing, vertex colour
function), so this filter and a `.mlx` script of the same steps give the same mesh.
"""
from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence

import numpy as np
import pymeshlab

from .api import Result, compute
from .meshfile import mesh_arrays
from .raster import Progress

FILTER_METHOD = "compute_scalar_by_viewpoint_ambient_occlusion"
DEFAULT_SMOOTHING = 2  # vertex quality smoothing passes after the face-to-vertex transfer
_staging = itertools.count()


def set_face_attribute(mesh: pymeshlab.Mesh, meshset: pymeshlab.MeshSet, name: str,
                       values: np.ndarray) -> None:
    """Custom scalar face attribute `name` = values (F,), created or overwritten.

    pymeshlab cannot delete or rewrite an attribute's array, so an existing one is overwritten
    through MeshLab's attribute function from a staging attribute, which stays on the mesh.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    try:
        mesh.face_custom_scalar_attribute_array(name)
    except Exception:  # noqa: BLE001 - pymeshlab raises a bare exception for a missing attribute
        mesh.add_face_custom_scalar_attribute(values, name)
        return
    staging = f"vbao_staging_{name}_{next(_staging)}"
    mesh.add_face_custom_scalar_attribute(values, staging)
    meshset.compute_new_custom_scalar_attribute_per_face(name=name, expr=staging)


def store_result(meshset: pymeshlab.MeshSet, result: Result, *, smoothing: int,
                 colorize: bool) -> None:
    """Write SPEC §6 into the current mesh: face quality = PMI (0 where unseen), attributes
    `pmi`, `ao`, `unseen` (1 for faces no view sees), vertex quality = AO after the area-weighted
    transfer and `smoothing` passes, and grey vertex colour floor(AO x 255) when `colorize`."""
    mesh = meshset.current_mesh()
    set_face_attribute(mesh, meshset, "pmi", np.nan_to_num(result.pmi, nan=0.0))
    set_face_attribute(mesh, meshset, "ao", result.ao_face)
    set_face_attribute(mesh, meshset, "unseen", (~result.seen).astype(np.float64))
    meshset.compute_scalar_by_function_per_face(q="ao")
    meshset.compute_scalar_transfer_face_to_vertex(areaweight=True)
    for _ in range(smoothing):
        meshset.apply_scalar_smoothing_per_vertex()
    if colorize:
        meshset.compute_color_by_function_per_vertex(x="q*255", y="q*255", z="q*255", a="255")
    meshset.compute_scalar_by_function_per_face(q="pmi")


def summary(result: Result) -> dict:
    """What the filter reports, like pymeshlab's measuring filters: a dict of plain values."""
    return {
        "mutual_information": result.mi,
        "best_viewpoint": result.best_view,
        "best_viewpoint_direction": result.viewpoints[result.best_view].tolist(),
        "unseen_faces": result.unseen_faces,
        "blind_views": result.blind_views.tolist(),
        "faces": len(result.faces),
        "viewpoints": len(result.viewpoints),
        "resolution": list(result.resolution),
        "seconds": result.seconds,
    }


def apply(meshset: pymeshlab.MeshSet, viewpoints: int = 162,
          resolution: Sequence[int] = (1280, 960), distance: float = 3.0,
          orthographic: bool = False, smoothing: int = DEFAULT_SMOOTHING,
          importance: np.ndarray | None = None, colorize: bool = True,
          device: str | None = None, progress: Progress | None = None) -> dict:
    """Viewpoint-based ambient occlusion of the current mesh of `meshset`, in place.

    viewpoints: sphere level 0-5 or count 12..10242; resolution (W, H) pixels; distance in
    bounding-sphere radii (> 1); smoothing: vertex-quality passes; importance (V,) weights for
    p(V); colorize: grey vertex colour. Returns I(V, O), best viewpoint, unseen faces, seconds.
    """
    if meshset.mesh_number() == 0:
        raise ValueError("the MeshSet has no mesh")
    if smoothing < 0:
        raise ValueError(f"smoothing must be >= 0 passes, got {smoothing}")
    vertices, faces = mesh_arrays(meshset.current_mesh())
    result = compute(vertices, faces, viewpoints=viewpoints, resolution=tuple(resolution),
                     distance=distance, orthographic=orthographic, importance=importance,
                     device=device, progress=progress)
    store_result(meshset, result, smoothing=smoothing, colorize=colorize)
    return summary(result)


def register() -> None:
    """Make the filter a MeshSet method, named like pymeshlab's own `compute_scalar_...`."""
    @functools.wraps(apply)
    def method(self: pymeshlab.MeshSet, *args, **options) -> dict:
        return apply(self, *args, **options)
    method.__name__ = FILTER_METHOD
    setattr(pymeshlab.MeshSet, FILTER_METHOD, method)
