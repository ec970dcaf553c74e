"""Validation of triangle meshes given as arrays; every problem is one clear ValueError."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

MAX_FACES = 2**32 - 2  # face ids are 32-bit in the item buffer, one value marks the background


def checked_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices as float64 (N, 3) and faces as uint32 (F, 3), or ValueError saying what is wrong."""
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {vertices.shape}")
    real = np.issubdtype(vertices.dtype, np.integer) or np.issubdtype(vertices.dtype, np.floating)
    if not real:
        raise ValueError(f"vertices must be real numbers, got dtype {vertices.dtype}")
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
    if not np.isfinite(vertices).all():   # only the vertices faces use must be finite
        bad = int((~np.isfinite(vertices[used_vertices(faces, len(vertices))]).all(axis=1)).sum())
        if bad:
            raise ValueError(f"{bad} vertices used by faces have NaN or infinite coordinates")
    return vertices, np.ascontiguousarray(faces, dtype=np.uint32)


def used_vertices(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Mask (N,) of the vertices that at least one face uses."""
    used = np.zeros(n_vertices, dtype=bool)
    used[faces.ravel()] = True
    return used


def used_points(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The vertices (M, 3) that at least one face uses: `vertices` itself when all are."""
    used = used_vertices(faces, len(vertices))
    return vertices if used.all() else vertices[used]


def box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest coordinate per axis, (3,) each, of points (M, 3): a column at a time,
    which numpy reduces several times faster than the rows of three."""
    columns = points.T
    return (np.array([column.min() for column in columns]),
            np.array([column.max() for column in columns]))


def largest_distance(points: np.ndarray, centre: np.ndarray | float = 0.0) -> float:
    """max |p - centre| over points (M, 3); the squares add as numpy's row sum adds them,
    (x² + y²) + z², a column at a time."""
    columns = (points - centre).T
    return float(np.sqrt(sum(column * column for column in columns).max()))


MORTON_BITS = 5      # per axis: a 15-bit code, which numpy sorts by radix in linear time
ORDER_CHUNK = 1 << 16  # faces coded at a time: temporaries stay in cache (fresh memory is slow)


def spatial_order(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Face indices (F,) sorted by the Morton (Z-order) code of the cell of a 32^3 grid over the
    mesh that holds each face's first corner, mesh order kept within a cell: faces near in space
    come near in order, so a rasteriser walking them reuses cached pixels."""
    low, high = box(used_points(vertices, faces))
    extent = float((high - low).max())
    scale = (2**MORTON_BITS - 1) / extent if extent > 0 else 0.0
    code = np.zeros(len(faces), dtype=np.uint16)
    for start in range(0, len(faces), ORDER_CHUNK):
        corners = vertices[faces[start:start + ORDER_CHUNK, 0]]
        cells = np.minimum((corners - low) * scale, 2**MORTON_BITS - 1).astype(np.intp)
        for axis in range(3):
            code[start:start + ORDER_CHUNK] |= _SPREAD_BITS[cells[:, axis]] << axis
    return np.argsort(code, kind="stable")


# the bits of 0..31 spread apart by two zeros each: abcde -> a00b00c00d00e
_SPREAD_BITS = np.array([sum(((i >> bit) & 1) << (3 * bit) for bit in range(MORTON_BITS))
                         for i in range(2**MORTON_BITS)], dtype=np.uint16)


def undirected_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edges of faces (F, 3), whose indices lie below 2^32, as np.unique(axis=0) gives
    them from the sides sorted lower index first, but through one 64-bit key per side (numpy
    sorts rows as records, 10 to 20 times slower): the edges (E, 2) int64 in lexicographic
    order, the edge (3F,) of each side (sides 0-1, 1-2, 2-0 of each face in turn), and the
    sides (E,) that use each edge."""
    keys, edge_of, uses = np.unique(_side_keys(*sides(faces)), return_inverse=True,
                                    return_counts=True)
    return _edges(keys), edge_of, uses


def border_edges(faces: np.ndarray) -> np.ndarray:
    """The edges (E, 2) int64 that one side alone of faces (F, 3) uses, lexicographic: those of
    `undirected_edges` used once, from the sides' keys sorted alone (no inverse to find)."""
    keys, uses = np.unique(_side_keys(*sides(faces)), return_counts=True)
    return _edges(keys[uses == 1])


def sides(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The first and second vertex (3F,) int64 of each side of faces (F, 3): sides 0-1, 1-2 and
    2-0 of each face in turn."""
    faces = np.asarray(faces, dtype=np.int64)
    return faces.ravel(), faces[:, [1, 2, 0]].ravel()


def _side_keys(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """One uint64 per side: its lower vertex index in the high 32 bits, the higher below."""
    return (np.minimum(first, second).astype(np.uint64) << np.uint64(32)
            | np.maximum(first, second).astype(np.uint64))


def _edges(keys: np.ndarray) -> np.ndarray:
    """The edges (E, 2) int64 of side keys (E,)."""
    return np.stack([keys >> np.uint64(32), keys & np.uint64(0xFFFFFFFF)], axis=1).astype(np.int64)


def halfway(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The midpoints (M, 3) of the segments from a (M, 3) to b (M, 3)."""
    return (a + b) / 2.0


def subdivided(vertices: np.ndarray, faces: np.ndarray, levels: int,
               midpoint: Callable[[np.ndarray, np.ndarray], np.ndarray] = halfway
               ) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint subdivision, `levels` times: each triangle becomes four, each edge gets one new
    vertex, `midpoint(a, b)` of its ends (M, 3) each, shared by both sides. Vertices (N, 3)
    float64 keep their indices first; faces (4^levels F, 3) int64."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    for _ in range(levels):
        edges, edge_of, _ = undirected_edges(faces)
        midpoints = midpoint(vertices[edges[:, 0]], vertices[edges[:, 1]])
        m = (edge_of.reshape(-1, 3) + len(vertices)).T  # m[0]: edge 0-1, m[1]: 1-2, m[2]: 2-0
        a, b, c = faces.T
        faces = np.stack([np.stack(t, axis=1) for t in
                          ((a, m[0], m[2]), (b, m[1], m[0]), (c, m[2], m[1]), (m[0], m[1], m[2]))],
                         axis=1).reshape(-1, 3)
        vertices = np.vstack([vertices, midpoints])
    return vertices, faces
