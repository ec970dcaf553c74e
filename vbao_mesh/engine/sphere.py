"""The viewpoint sphere (SPEC §1): recursive subdivision of the icosahedron, nested by level."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

MAX_LEVEL = 5
COUNTS = tuple(10 * 4**level + 2 for level in range(MAX_LEVEL + 1))  # 12, 42, ..., 10242

_PHI = (1.0 + 5.0**0.5) / 2.0
_ICOSAHEDRON_VERTICES = np.array(
    [[-1, _PHI, 0], [1, _PHI, 0], [-1, -_PHI, 0], [1, -_PHI, 0],
     [0, -1, _PHI], [0, 1, _PHI], [0, -1, -_PHI], [0, 1, -_PHI],
     [_PHI, 0, -1], [_PHI, 0, 1], [-_PHI, 0, -1], [-_PHI, 0, 1]], dtype=np.float64)
_ICOSAHEDRON_FACES = np.array(
    [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
     [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
     [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
     [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)


def level_of(viewpoints: int) -> int:
    """Subdivision level for `viewpoints`, given as a level (0..5) or a count (12, 42, ...)."""
    is_integer = isinstance(viewpoints, (int, np.integer)) and not isinstance(viewpoints, bool)
    if is_integer and 0 <= viewpoints <= MAX_LEVEL:
        return int(viewpoints)
    if is_integer and viewpoints in COUNTS:
        return COUNTS.index(viewpoints)
    valid = ", ".join(str(c) for c in COUNTS)
    raise ValueError(f"viewpoints must be a level 0-{MAX_LEVEL} or one of the counts {valid}; "
                     f"got {viewpoints!r}")


@lru_cache(maxsize=None)
def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit points (10 4^L + 2, 3) and triangles (20 4^L, 3) of the level-L icosphere."""
    if level == 0:
        points = _ICOSAHEDRON_VERTICES / np.linalg.norm(_ICOSAHEDRON_VERTICES, axis=1)[:, None]
        return _read_only(points), _read_only(_ICOSAHEDRON_FACES.copy())
    points, faces = icosphere(level - 1)
    # Each edge gets one new midpoint; old points keep their indices, so levels nest.
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique_edges, edge_of = np.unique(edges, axis=0, return_inverse=True)
    midpoints = points[unique_edges[:, 0]] + points[unique_edges[:, 1]]
    midpoints /= np.linalg.norm(midpoints, axis=1)[:, None]
    m = (edge_of.reshape(-1, 3) + len(points)).T  # m[0]: edge 0-1, m[1]: 1-2, m[2]: 2-0
    a, b, c = faces.T
    finer = np.stack([np.stack(t, axis=1) for t in
                      ((a, m[0], m[2]), (b, m[1], m[0]), (c, m[2], m[1]), (m[0], m[1], m[2]))],
                     axis=1).reshape(-1, 3)
    return _read_only(np.vstack([points, midpoints])), _read_only(finer)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def viewpoint_directions(viewpoints: int) -> np.ndarray:
    """Unit directions u_v of the viewpoint sphere, shape (V, 3), for a level or a count."""
    return icosphere(level_of(viewpoints))[0]
