"""UVs for a bake (SPEC §7): checks of the texture's size and of the input's UVs, the texel
map (which face's UV triangle holds each texel centre, the lowest face index where several
do), the surface point of each covered texel, and the charts (faces joined by UV seams-free
edges)."""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

MAX_SIZE = 16384          # texels a side
SUBTEXEL = 256            # the texel map's fixed-point grid: 1/256 texel, like the pixels'
CANDIDATES = 1 << 22      # (texel, face) pairs tested at a time
NO_FACE = -1


def checked_size(size: object) -> tuple[int, int]:
    """(W, H) in texels from an int (W = H) or a pair of whole numbers, each 1..MAX_SIZE, or
    ValueError (bools, fractions and strings too)."""
    sides = (size, size) if not isinstance(size, (tuple, list, np.ndarray)) else tuple(size)
    if len(sides) != 2 or not all(_whole(side) for side in sides):
        raise ValueError(f"size must be a whole number of texels or (width, height), "
                         f"got {size!r}")
    width, height = (int(side) for side in sides)
    if not (1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise ValueError(f"size must be between 1 and {MAX_SIZE} texels a side, "
                         f"got {width}x{height}")
    return width, height


def checked_padding(padding: object, size: tuple[int, int]) -> int:
    """The gutter's width in texels, a whole number 0..max(W, H), or ValueError."""
    if not _whole(padding) or not 0 <= int(padding) <= max(size):
        raise ValueError(f"padding must be a whole number of texels from 0 to {max(size)}, "
                         f"got {padding!r}")
    return int(padding)


def _whole(value: object) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return isinstance(value, numbers.Real) and float(value).is_integer()


def checked_uvs(uvs: object, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Wedge UVs (F, 3, 2) float64 (u right, v up, in [0, 1]) from wedge UVs (F, 3, 2) or
    vertex UVs (N, 2), their values kept exactly; ValueError for another shape, values that
    are not real numbers, NaN or infinite values, or values outside [0, 1] (tiling)."""
    array = np.asarray(uvs)
    if array.dtype.kind not in "iuf":
        raise ValueError(f"UVs must be real numbers, got dtype {array.dtype}")
    if array.shape == (n_vertices, 2) and array.shape != (len(faces), 3, 2):
        array = array[faces]
    if array.shape != (len(faces), 3, 2):
        raise ValueError(f"UVs must be wedge UVs ({len(faces)}, 3, 2) or vertex UVs "
                         f"({n_vertices}, 2), got shape {array.shape}")
    array = np.array(array, dtype=np.float64)
    if not np.isfinite(array).all():
        bad = int((~np.isfinite(array)).any(axis=(1, 2)).sum())
        raise ValueError(f"the UVs of {bad} faces are NaN or infinite")
    outside = ((array < 0) | (array > 1)).any(axis=(1, 2))
    if outside.any():
        raise ValueError(f"the UVs of {int(outside.sum())} faces lie outside [0, 1] (tiling "
                         f"UVs cannot be baked into one texture), from {array.min():g} to "
                         f"{array.max():g}")
    return array


@dataclass(frozen=True)
class TexelMap:
    """Which face holds each texel of a W x H texture over wedge UVs, indexed [j, i] with j
    counted from the bottom (v up), texel (i, j) centred at ((i + 1/2) / W, (j + 1/2) / H).

    owner (H, W) int64: the lowest index of the faces whose UV triangle holds the centre, or
    NO_FACE (gutter); claims (H, W) int64: how many hold it (two or more: overlapping UVs).
    A centre on an edge two UV triangles share belongs to one of them (fixed-point edge
    functions on a 1/256-texel grid with a top-left rule); triangles of no area on that grid
    hold nothing.
    """

    owner: np.ndarray
    claims: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """(H, W) bool: texels whose centre is in some UV triangle."""
        return self.owner != NO_FACE

    @property
    def overlap_share(self) -> float:
        """The share of covered texels that two or more UV triangles hold, a float."""
        covered = int(self.covered.sum())
        return float((self.claims > 1).sum()) / covered if covered else 0.0

    @classmethod
    def of(cls, uvs: np.ndarray, size: tuple[int, int]) -> "TexelMap":
        """The map of wedge UVs (F, 3, 2) float64 at size (W, H)."""
        width, height = size
        fixed = np.rint(uvs * np.array([width, height]) * SUBTEXEL).astype(np.int64)
        a, b, c = fixed[:, 0], fixed[:, 1], fixed[:, 2]
        area2 = _cross(b - a, c - a)
        flip = area2 < 0                       # mirrored triangles: the same corners, turned
        b, c = np.where(flip[:, None], c, b), np.where(flip[:, None], b, c)
        low = np.minimum(np.minimum(a, b), c)
        high = np.maximum(np.maximum(a, b), c)
        first = np.maximum(-(-(low - SUBTEXEL // 2) // SUBTEXEL), 0)
        last = np.minimum((high - SUBTEXEL // 2) // SUBTEXEL, [width - 1, height - 1])
        extent = np.where((area2 != 0)[:, None], np.maximum(last - first + 1, 0), 0)
        owner = np.full(width * height, np.iinfo(np.int64).max)
        claims = np.zeros(width * height, np.int64)
        for face, i, j in _box_texels(first, extent):
            point = np.stack([i, j], axis=1) * SUBTEXEL + SUBTEXEL // 2
            inside = np.ones(len(face), bool)
            for p, q in ((b, c), (c, a), (a, b)):
                edge = q[face] - p[face]
                bias = np.where((edge[:, 1] < 0) | ((edge[:, 1] == 0) & (edge[:, 0] > 0)), 0, 1)
                inside &= _cross(edge, point - p[face]) >= bias
            texel = j[inside] * width + i[inside]
            np.minimum.at(owner, texel, face[inside])
            np.add.at(claims, texel, 1)
        owner[owner == np.iinfo(np.int64).max] = NO_FACE
        return cls(owner.reshape(height, width), claims.reshape(height, width))

    def surface_points(self, vertices: np.ndarray, faces: np.ndarray,
                       uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The covered texels' surface points (T, 3) float64 in mesh units, in the order of
        `np.flatnonzero(covered)`, and their faces (T,): each centre's barycentric coordinates
        in its owner's UV triangle (clipped to the triangle: a centre the fixed-point grid puts
        inside lies within 1/256 texel of it) applied to the face's corners."""
        height, width = self.owner.shape
        texel = np.flatnonzero(self.covered)
        face = self.owner.ravel()[texel]
        centre = np.stack([(texel % width + 0.5) / width, (texel // width + 0.5) / height], 1)
        a, b, c = (uvs[face, k] for k in range(3))
        area = _cross(b - a, c - a)
        weights = np.stack([_cross(b - centre, c - centre), _cross(c - centre, a - centre),
                            _cross(a - centre, b - centre)], axis=1) / area[:, None]
        weights = np.clip(weights, 0.0, None)
        weights /= weights.sum(axis=1, keepdims=True)
        corners = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)[face]]
        return np.einsum("tk,tkc->tc", weights, corners), face


def _box_texels(first: np.ndarray, extent: np.ndarray):
    """(face, i, j) arrays of every texel of every face's box (first (F, 2), extent (F, 2)
    texels), at most about CANDIDATES at a time: the boxes' rows are cut into runs."""
    row_face = np.repeat(np.arange(len(first)), extent[:, 1])
    row_start = np.cumsum(extent[:, 1]) - extent[:, 1]
    row_j = first[row_face, 1] + np.arange(len(row_face)) - row_start[row_face]
    widths = extent[row_face, 0]
    ends = np.cumsum(widths)
    cuts = np.searchsorted(ends, np.arange(CANDIDATES, ends[-1] if len(ends) else 0,
                                           CANDIDATES), side="right")
    for rows in np.split(np.arange(len(row_face)), cuts):
        if not len(rows):
            continue
        count = widths[rows]
        face = np.repeat(row_face[rows], count)
        k = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
        yield face, first[face, 0] + k, np.repeat(row_j[rows], count)


def _cross(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The z of 2D cross products p x q, (n,) of (n, 2)."""
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def charts(faces: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """Chart id (F,) int64 of each face: faces that share a mesh edge whose two corners have
    the same UVs on both sides are in one chart (a UV seam parts them)."""
    faces = np.asarray(faces, dtype=np.int64)
    start, end = faces, np.roll(faces, -1, axis=1)
    uv_start, uv_end = uvs, np.roll(uvs, -1, axis=1)
    swap = start > end
    ends = np.stack([np.where(swap, end, start), np.where(swap, start, end)], axis=2)
    uv_ends = np.where(swap[..., None, None], np.stack([uv_end, uv_start], axis=2),
                       np.stack([uv_start, uv_end], axis=2))
    rows = np.concatenate([ends.reshape(-1, 2).astype(np.float64),
                           uv_ends.reshape(-1, 4)], axis=1)
    _, group = np.unique(rows, axis=0, return_inverse=True)
    face = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(group.ravel(), kind="stable")
    same = group.ravel()[order][1:] == group.ravel()[order][:-1]
    links = scipy.sparse.coo_array((np.ones(int(same.sum())),
                                    (face[order][1:][same], face[order][:-1][same])),
                                   shape=(len(faces), len(faces)))
    return scipy.sparse.csgraph.connected_components(links, directed=False)[1].astype(np.int64)
