"""The viewpoint sphere (SPEC §1): recursive subdivision of the icosahedron, nested by level."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .mesh import subdivided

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
    # Each edge gets one new point; old points keep their indices, so levels nest.
    points, faces = subdivided(*icosphere(level - 1), 1, midpoint=_on_sphere)
    return _read_only(points), _read_only(faces)


def _on_sphere(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The unit vectors (M, 3) halfway between unit vectors a (M, 3) and b (M, 3)."""
    middle = a + b
    return middle / np.linalg.norm(middle, axis=1)[:, None]


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def viewpoint_directions(viewpoints: int) -> np.ndarray:
    """Unit directions u_v of the viewpoint sphere, shape (V, 3), for a level or a count."""
    return icosphere(level_of(viewpoints))[0]
