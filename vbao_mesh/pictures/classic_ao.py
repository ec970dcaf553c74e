"""Classic ray-counted ambient occlusion, as MeshLab computes it with Embree (headless).

`compute_scalar_ambient_occlusion` shoots `rays` Fibonacci directions from each face's
barycentre into the hemisphere of its normal and sums n . d over the rays that escape; MeshLab
moves that face value to the vertices. Higher means more open.

Embree's rays are float32, offset from their face by a tolerance that does not grow with the
coordinates: far from the origin they hit their own face. The shared dragon sits some 750 units
from it, and there MeshLab paints 3,166 of its 22,866 faces black (14 %), open ones; moved to
its bounding sphere's centre, 3. Nor does it grow with the mesh's size: centred, lucy (a
bounding radius of 920 units) still comes out 6.4 % black, and its face values rank-correlate
with ray-traced AO at 0.71; scaled to a unit radius, 0.01 % and 0.99 (nefertiti, radius 268:
0.64 and 0.92; benchmarks/fidelity.py). So the filter runs on the mesh moved there and scaled to
a unit bounding radius (a similarity, which changes no occlusion).
"""
from __future__ import annotations

import numpy as np
import pymeshlab

from ..engine.cameras import bounding_sphere
from ..engine.mesh import used_vertices
from ..engine.occlusion import occlusion_from_pmi

DEFAULT_RAYS = 64


def meshlab_ambient_occlusion(vertices: np.ndarray, faces: np.ndarray,
                              rays: int = DEFAULT_RAYS) -> np.ndarray:
    """MeshLab's vertex quality (N,) after its Embree ambient occlusion filter, run on the mesh
    vertices (N, 3) and faces (F, 3) moved to its bounding sphere's centre and scaled to a unit
    bounding radius, where float32 rays and the filter's fixed offset keep their precision;
    `rays` per face."""
    if rays < 1:
        raise ValueError(f"rays must be at least 1, got {rays}")
    centre, radius = bounding_sphere(vertices, faces)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh((vertices - centre) / (radius if radius > 0 else 1.0),
                                    faces))
    meshset.compute_scalar_ambient_occlusion(rays=int(rays))
    return meshset.current_mesh().vertex_scalar_array().copy()


def clipped_like_ours(classic: np.ndarray, faces: np.ndarray,
                      clip: tuple[float, float]) -> np.ndarray:
    """MeshLab's vertex AO (N,), high where open, through the percentile clip of our map: its
    negation plays PMI's part over the vertices that faces use (the others get 0)."""
    used = used_vertices(faces, len(classic))
    return occlusion_from_pmi(np.where(used, -classic, np.nan), clip, tone="linear")
