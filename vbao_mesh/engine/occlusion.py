"""The occlusion map (SPEC §5): PMI to AO per face through percentile clipping, then MeshLab's
face-to-vertex transfer and vertex-quality smoothing, computed with the same weights as vcglib so
the results agree."""
from __future__ import annotations

import numpy as np


DEFAULT_CLIP = (2.0, 98.0)  # percentiles of PMI over the seen faces, by face count (README)


def checked_clip(clip: object) -> tuple[float, float]:
    """(low, high) percentiles as floats with 0 <= low < high <= 100, or ValueError."""
    try:
        if isinstance(clip, (str, bytes)):
            raise TypeError
        low, high = (float(bound) for bound in clip)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"clip must be two percentiles (low, high), got {clip!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and 0.0 <= low < high <= 100.0):
        raise ValueError(f"clip must be percentiles with 0 <= low < high <= 100, got {clip!r}")
    return low, high


def occlusion_from_pmi(pmi: np.ndarray, clip: tuple[float, float] = DEFAULT_CLIP) -> np.ndarray:
    """AO in [0, 1] per face (F,): PMI clipped at its `clip` = (low, high) percentiles over the
    seen faces, normalised to [0, 1], inverted; unseen (NaN) faces get 0. Percentile p is the
    smallest seen PMI with at least p % of the seen faces at or below it (by face count, as
    MeshLab's histogram crop counts). clip=(0, 100) is the paper's literal min-max.

    When the two percentiles coincide there is nothing to normalise and every seen face gets 1.
    """
    low, high = checked_clip(clip)
    seen = np.isfinite(pmi)
    ao = np.zeros(len(pmi))
    if seen.any():
        values = pmi[seen]
        bottom, top = np.percentile(values, [low, high], method="inverted_cdf")
        spread = top - bottom
        ao[seen] = 1.0 - ((np.clip(values, bottom, top) - bottom) / spread if spread > 0 else 0.0)
    return ao


def face_to_vertex(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per-vertex average of the adjacent faces' values weighted by face area, shape (N,).

    vertices (N, 3), faces (F, 3), values (F,). Vertices with no face of positive area get 0.
    """
    corners = vertices[faces]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                          axis=1)
    flat = faces.ravel()
    weight = np.bincount(flat, np.repeat(area, 3), len(vertices))
    total = np.bincount(flat, np.repeat(area * values, 3), len(vertices))
    return np.divide(total, weight, out=np.zeros(len(vertices)), where=weight > 0)


def smooth_vertex_values(faces: np.ndarray, values: np.ndarray, iterations: int) -> np.ndarray:
    """`iterations` passes of vcglib's VertexQualityLaplacian, as MeshLab's vertex-quality
    smoothing runs it: an inner vertex takes the mean of its neighbours over face edges, a border
    vertex the mean of its neighbours along the border. values (N,), returns (N,)."""
    if iterations < 0:
        raise ValueError(f"smoothing iterations must be >= 0, got {iterations}")
    faces = np.asarray(faces, dtype=np.int64)
    n = len(values)
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, uses = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    border = undirected[uses == 1]
    on_border = np.zeros(n, dtype=bool)
    on_border[border.ravel()] = True
    # (target, source) pairs: face edges feed inner vertices, border edges feed border vertices
    a = np.concatenate([edges[:, 0], edges[:, 1], border[:, 0], border[:, 1]])
    b = np.concatenate([edges[:, 1], edges[:, 0], border[:, 1], border[:, 0]])
    from_border = np.repeat([False, True], [2 * len(edges), 2 * len(border)])
    keep = on_border[a] == from_border
    a, b = a[keep], b[keep]
    count = np.bincount(a, minlength=n)
    values = np.asarray(values, dtype=np.float64).copy()
    for _ in range(iterations):
        values = np.divide(np.bincount(a, values[b], n), count, out=values.copy(), where=count > 0)
    return values
