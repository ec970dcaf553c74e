"""Validation of triangle meshes given as arrays; every problem is one clear ValueError."""
from __future__ import annotations

import numpy as np

MAX_FACES = 2**32 - 2  # face ids are 32-bit in the item buffer, one value marks the background


def checked_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices as float64 (N, 3) and faces as uint32 (F, 3), or ValueError saying what is wrong."""
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {vertices.shape}")
    if not np.issubdtype(vertices.dtype, np.number):
        raise ValueError(f"vertices must be numbers, got dtype {vertices.dtype}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be triangles with shape (F, 3), got {faces.shape}")
    if len(faces) == 0:
        raise ValueError("the mesh has no faces (a point cloud has nothing to occlude)")
    if len(faces) > MAX_FACES:
        raise ValueError(f"the mesh has {len(faces)} faces; at most {MAX_FACES} are supported")
    if not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"face indices must be integers, got dtype {faces.dtype}")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ValueError(f"face indices must lie in 0..{len(vertices) - 1}, "
                         f"found {faces.min()}..{faces.max()}")
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    used = used_vertices(faces, len(vertices))
    if not np.isfinite(vertices[used]).all():
        bad = int((~np.isfinite(vertices[used]).all(axis=1)).sum())
        raise ValueError(f"{bad} vertices used by faces have NaN or infinite coordinates")
    return vertices, np.ascontiguousarray(faces, dtype=np.uint32)


def used_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Mask (N,) of the vertices that at least one face uses."""
    used = np.zeros(n_vertices, dtype=bool)
    used[faces.ravel()] = True
    return used
