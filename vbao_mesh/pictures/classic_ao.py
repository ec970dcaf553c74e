"""Classic ray-counted ambient occlusion, as MeshLab computes it with Embree (headless).

`compute_scalar_ambient_occlusion` shoots `rays` Fibonacci directions from each face's
barycentre into the hemisphere of its normal and sums n . d over the rays that escape; MeshLab
moves that face value to the vertices. Higher means more open.
"""
from __future__ import annotations

import numpy as np
import pymeshlab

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

