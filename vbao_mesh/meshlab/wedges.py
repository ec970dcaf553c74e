"""Wedge UVs made per-vertex, as glTF and pymeshlab's vertex texture coordinates need them: a
vertex whose corners carry different UVs (a seam) is split into one vertex per UV."""
from __future__ import annotations

import numpy as np


def split_by_uv(faces: np.ndarray, uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source (M,), faces (F, 3), vertex UVs (M, 2)) for faces (F, 3) with wedge UVs
    (F, 3, 2): new vertex m is old vertex source[m] at UV uvs_m. Corners of one vertex whose UVs
    are equal (bit for bit, -0 taken as 0) share a new vertex. New vertices follow their old
    vertices' order, so a mesh without seams keeps its own; vertices no face uses go."""
    faces = np.asarray(faces, dtype=np.int64)
    uvs = np.asarray(uvs, dtype=np.float64)
    if uvs.shape != faces.shape + (2,):
        raise ValueError(f"wedge UVs must have shape {faces.shape + (2,)}, got {uvs.shape}")
    corners = np.column_stack([faces.reshape(-1), (uvs.reshape(-1, 2) + 0.0).view(np.int64)])
    keys, first, inverse = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    return keys[:, 0], inverse.reshape(faces.shape), uvs.reshape(-1, 2)[first]
