"""Visible-surface selection: find, and remove, the faces that no viewpoint ever sees.

A face that covers no pixel in any view (p(o) = 0) is hidden from every direction of the sphere:
internal walls, inner shells, the insides of merged parts. The answer needs no threshold. A face
too small to win a pixel centre still counts its projected area wherever the sub-pixel test
sees it (docs/conventions.md §3), so small faces are not taken for hidden ones; a second run at
twice the resolution (on by default) only rules out the few whose test missed them, and the
removed faces whose projection is smaller than one pixel in every view are counted apart.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pymeshlab

from ..engine.api import Result, compute
from ..meshlab.meshfile import mesh_arrays
from ..meshlab.filter import set_attribute
from ..engine.raster import MAX_SIDE, Progress


def pixels_per_face(result: Result) -> np.ndarray:
    """Pixels each face covers over all views, sub-pixel areas included, (F,) float64."""
    return np.asarray(result.counts().sum(axis=0, dtype=np.float64)).ravel()


def seen_too_little(result: Result, min_pixels: int) -> np.ndarray:
    """Mask (F,) of the faces seen in fewer than `min_pixels` pixels over all views, where a
    face seen at all counts as at least one pixel (min_pixels = 1: the unseen faces)."""
    pixels = pixels_per_face(result)
    return np.where(pixels > 0, np.maximum(pixels, 1.0), 0.0) < min_pixels


def largest_projected_area(result: Result, which: np.ndarray) -> np.ndarray:
    """Largest area, over all views, of the projections of faces `which` (K,), in pixels^2."""
    cameras = result.cameras()
    corners = result.vertices[result.faces[which]]               # (K, 3, 3)
    largest = np.zeros(len(which))
    for eye, right, up, forward, scale in zip(cameras.eyes, *cameras.frames(), cameras.scales()):
        relative = corners - eye
        depth = relative @ forward if not cameras.orthographic else np.ones(corners.shape[:2])
        x, y = scale * (relative @ right) / depth, scale * (relative @ up) / depth
        area = 0.5 * np.abs((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0])
                            - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0]))
        np.maximum(largest, area, out=largest)
    return largest


def checked_min_pixels(min_pixels: int) -> None:
    """ValueError unless at least one pixel is asked for."""
    if min_pixels < 1:
        raise ValueError(f"min-pixels must be at least 1, got {min_pixels}")


def faces_to_remove(result: Result, min_pixels: int = 1, keep_subpixel: bool = False,
                    verification: Result | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Masks (F,) of the faces to remove and of the hidden faces smaller than one pixel in
    every view of `result`. Hidden: seen in fewer than `min_pixels` pixels over all views of
    `result` (`seen_too_little`), and of `verification` (the same views at a higher
    resolution) when given. Sub-pixel hidden faces are kept instead when `keep_subpixel`."""
    checked_min_pixels(min_pixels)
    hidden = seen_too_little(result, min_pixels)
    if verification is not None:
        hidden &= seen_too_little(verification, min_pixels)
    subpixel = np.zeros_like(hidden)
    subpixel[hidden] = largest_projected_area(result, np.flatnonzero(hidden)) < 1.0
    return (hidden & ~subpixel if keep_subpixel else hidden), subpixel


def remove_hidden_faces(meshset: pymeshlab.MeshSet, *, viewpoints: int = 162,
                        resolution: Sequence[int] = (1280, 960), distance: float = 3.0,
                        orthographic: bool = False, min_pixels: int = 1,
                        keep_subpixel: bool = False, verify: bool = True,
                        device: str | None = None, progress: Progress | None = None) -> dict:
    """Remove from the current mesh the faces seen in fewer than `min_pixels` pixels over all
    views (a face seen at all counts as one at least; and, when `verify`, at twice the
    resolution too), then the vertices only they used;
    everything of the faces that stay is kept. The face attribute `hidden` marks what was
    selected. Returns the counts removed and kept."""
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
