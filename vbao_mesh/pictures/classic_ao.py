"""Classic ray-counted ambient occlusion, as MeshLab computes it with Embree (headless).

`compute_scalar_ambient_occlusion` shoots `rays` Fibonacci directions from each face's
barycentre into the hemisphere of its normal and sums n . d over the rays that escape; MeshLab
moves that face value to the vertices. Higher means more open.
"""
from __future__ import annotations

import numpy as np
import pymeshlab

from ..engine.mesh import used_vertices
from ..engine.occlusion import occlusion_from_pmi

DEFAULT_RAYS = 64


def meshlab_ambient_occlusion(vertices: np.ndarray, faces: np.ndarray,
                              rays: int = DEFAULT_RAYS) -> np.ndarray:
    """MeshLab's vertex quality (N,) after its Embree ambient occlusion filter."""
    if rays < 1:
        raise ValueError(f"rays must be at least 1, got {rays}")
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    meshset.compute_scalar_ambient_occlusion(rays=int(rays))
    return meshset.current_mesh().vertex_scalar_array().copy()


def clipped_like_ours(classic: np.ndarray, faces: np.ndarray,
                      clip: tuple[float, float]) -> np.ndarray:
    """MeshLab's vertex AO (N,), high where open, through the percentile clip of our map: its
    negation plays PMI's part over the vertices that faces use (the others get 0)."""
    used = used_vertices(faces, len(classic))
    return occlusion_from_pmi(np.where(used, -classic, np.nan), clip, tone="linear")
