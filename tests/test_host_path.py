"""The host side of a run, made cheaper, gives the same bits: each test holds a computation of
compute's set-up or its work after the rasteriser to the formula it replaced, copied here as
it was, on a real mesh with unseen faces, borders and degenerate faces."""
import numpy as np
import pytest

from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.occlusion import (PMI_TOLERANCE, TONES, face_to_vertex, fitted_tone,
                                        occlusion_from_pmi, smooth_vertex_values,
                                        tied_within_tolerance)
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays


@pytest.fixture(scope="module")
def mesh():
    """The bundled dragon subdivided once (40,000 faces), with a few degenerate faces (a corner
    repeated, three corners on a line) and a vertex no face uses, as scans have them."""
    vertices, faces = subdivided(*read_arrays(default_mesh_path()), 1)
    line = len(vertices) + np.arange(3)
    start, end = vertices[0], vertices[1]
    vertices = np.vstack([vertices, start, (start + end) / 2, end, [[9.0, 9.0, 9.0]]])
    faces = np.vstack([faces, [[0, 0, 1], [5, 6, 5]], line[None, :]]).astype(np.uint32)
    return vertices, faces


def seen_masks(faces: np.ndarray) -> list[np.ndarray | None]:
    """None (every face), and masks that leave a tenth, or a patch, of the faces unseen."""
    rng = np.random.default_rng(3)
    patch = np.zeros(len(faces), dtype=bool)
    patch[1000:6000] = True
    return [None, rng.random(len(faces)) > 0.1, ~patch]


def old_face_to_vertex(vertices, faces, values, seen=None):
    if seen is not None:
        faces, values = faces[seen], values[seen]
    corners = vertices[faces]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                          axis=1)
    flat = faces.ravel()
    weight = np.bincount(flat, np.repeat(area, 3), len(vertices))
    total = np.bincount(flat, np.repeat(area * values, 3), len(vertices))
    return np.divide(total, weight, out=np.zeros(len(vertices)), where=weight > 0)


def old_smooth_vertex_values(faces, values, iterations, seen=None):
    faces = np.asarray(faces, dtype=np.int64)
    if seen is not None:
        faces = faces[seen]
    n = len(values)
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    undirected, uses = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    border = undirected[uses == 1]
    on_border = np.zeros(n, dtype=bool)
    on_border[border.ravel()] = True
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


def test_the_face_to_vertex_transfer_is_the_old_formula_bit_for_bit(mesh):
    vertices, faces = mesh
    values = np.random.default_rng(5).random(len(faces))
    for seen in seen_masks(faces):
        assert np.array_equal(face_to_vertex(vertices, faces, values, seen),
                              old_face_to_vertex(vertices, faces, values, seen))
    # in other units and far from the origin too (the areas' rounding is their own)
    moved = vertices * 1e-3 + 1e4
    assert np.array_equal(face_to_vertex(moved, faces, values), old_face_to_vertex(moved, faces,
                                                                                    values))


@pytest.mark.parametrize("passes", [0, 1, 2, 5])
def test_the_smoothing_is_the_old_formula_bit_for_bit(mesh, passes):
    vertices, faces = mesh
    values = np.random.default_rng(7).random(len(vertices))
    for seen in seen_masks(faces):
        ours = smooth_vertex_values(faces, values, passes, seen)
        assert np.array_equal(ours, old_smooth_vertex_values(faces, values, passes, seen))
        assert ours is not values   # a new array, the caller's untouched


def pmi_samples() -> dict[str, np.ndarray]:
    """PMI-like values in bits: spread with unseen faces (NaN), ties within the tolerance, all
    unseen, one seen face."""
    rng = np.random.default_rng(13)
    spread = 1.0 + rng.gamma(2.0, 0.3, 20000)
    spread[::7] = np.nan
    ties = np.repeat([1.0, 1.0 + 2.0 ** -33, 1.5, 2.0], 500)
    return {"spread": spread, "ties": ties, "unseen": np.full(10, np.nan),
            "one": np.array([np.nan, 1.25, np.nan])}


@pytest.mark.parametrize("tone", TONES)
@pytest.mark.parametrize("clip", [(0.0, 100.0), (2.0, 98.0), (10.0, 60.0)])
def test_the_map_is_the_fitted_tone_applied_to_the_faces_bit_for_bit(tone, clip):
    for name, pmi in pmi_samples().items():
        assert np.array_equal(occlusion_from_pmi(pmi, clip, tone),
                              fitted_tone(pmi, clip, tone).occlusion(pmi)), name


def old_tied_within_tolerance(values):
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    starts = np.concatenate([[True], np.diff(ordered) > PMI_TOLERANCE])
    tied = np.empty_like(ordered)
    tied[order] = ordered[starts][np.cumsum(starts) - 1]
    return tied


def test_ties_within_the_tolerance_are_the_old_stable_sort_s_bit_for_bit():
    """Equal values are one group whatever order a sort leaves them in, so each gets its
    group's smallest value as the stable sort gave it; a signed zero, the one value whose bits
    an order could change, gives the same map."""
    rng = np.random.default_rng(17)
    samples = [rng.normal(2.0, 0.5, 50000), np.repeat(rng.normal(2.0, 0.5, 300), 40),
               np.round(rng.normal(0.0, 1.0, 20000), 3), np.array([1.0])]
    for values in samples:
        assert np.array_equal(tied_within_tolerance(values), old_tied_within_tolerance(values))
    zeros = np.tile([0.0, -0.0, 0.5, 1.0, -0.0, 2.0], 500)
    for tone in TONES:
        assert np.array_equal(occlusion_from_pmi(zeros, (0.0, 100.0), tone),
                              occlusion_from_pmi(np.abs(zeros), (0.0, 100.0), tone))
