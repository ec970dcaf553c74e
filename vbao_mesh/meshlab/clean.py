"""Removing from a MeshSet's current mesh the faces no viewpoint sees (which faces: the
array logic of `vbao_mesh.applications.clean`)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pymeshlab

from ..applications.clean import checked_min_pixels, faces_to_remove
from ..engine.api import compute
from ..engine.levels import DEFAULT_VIEWPOINTS
from ..engine.raster import MAX_SIDE, Progress
from .filter import set_attribute
from .meshfile import mesh_arrays


def remove_hidden_faces(meshset: pymeshlab.MeshSet, *, viewpoints: int = DEFAULT_VIEWPOINTS,
                        resolution: Sequence[int] = (1280, 960), distance: float = 3.0,
                        orthographic: bool = True, min_pixels: int = 1,
                        keep_subpixel: bool = False, verify: bool = True,
                        device: str | None = None, progress: Progress | None = None) -> dict:
    """Remove from the current mesh the faces seen in fewer than `min_pixels` pixels over all
    views (a face seen at all counts as one at least; and, when `verify`, at twice the
    resolution too), then the vertices only they used;
    everything of the faces that stay is kept. The face attribute `hidden` marks what was
    selected. Returns the counts removed and kept. The views default to the map's
    (DEFAULT_VIEWPOINTS): fewer would take more faces that some direction sees for hidden
    (docs/applications.md)."""
    checked_min_pixels(min_pixels)
    mesh = meshset.current_mesh()
    vertices, faces = mesh_arrays(mesh)
    options = dict(viewpoints=viewpoints, distance=distance, orthographic=orthographic,
                   device=device, progress=progress, keep_counts=True)
    result = compute(vertices, faces, resolution=tuple(resolution), **options)
    finer = None
    if verify:
        doubled = tuple(min(2 * side, MAX_SIDE) for side in result.resolution)
        finer = compute(vertices, faces, resolution=doubled, **options)
    remove, subpixel = faces_to_remove(result, min_pixels, keep_subpixel, finer)
    vertex_count = mesh.vertex_number()
    if remove.any():
        set_attribute(meshset, "face", "hidden", remove.astype(np.float64))
        meshset.compute_selection_by_condition_per_face(condselect="hidden > 0")
        meshset.meshing_remove_selected_faces()
        meshset.meshing_remove_unreferenced_vertices()
    mesh = meshset.current_mesh()
    return {
        "faces_removed": int(remove.sum()),
        "vertices_removed": vertex_count - mesh.vertex_number(),
        "faces_kept": mesh.face_number(),
        "subpixel_removed": int((remove & subpixel).sum()),
        "subpixel_kept": int((~remove & subpixel).sum()),
        "viewpoints": len(result.viewpoints),
        "resolution": list(result.resolution),
        "verified_at": list(finer.resolution) if finer is not None else None,
        "seconds": result.seconds + (finer.seconds if finer is not None else 0.0),
    }
