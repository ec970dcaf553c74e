"""SPEC §3, faces smaller than a pixel: a visible face that wins no pixel centre counts its
projected area; a hidden one stays unseen (docs/conventions.md states the visibility test)."""
import numpy as np
import pytest

import shapes
import vbao_mesh
from vbao_mesh.engine.mesh import subdivided

SMALL = dict(viewpoints=42, resolution=(64, 48))


def plane_with_fine_patch(levels: int):
    """An 8 x 8 grid in z = 0 (faces of about 3 pixels at SMALL's resolution) whose first face
    is cut into 4^levels coplanar children, the last faces."""
    vertices, faces = shapes.planar_grid(8, jitter=0.2)
    vertices, children = subdivided(vertices, faces[:1], levels)
    return vertices, np.concatenate([faces[1:], children]), len(faces) - 1


@pytest.mark.parametrize("subpixel", [False, True], ids=["centres", "subpixel"])
def test_subpixel_faces_on_an_open_plane_get_a_pmi_near_their_neighbours(subpixel):
    """Every face of an open plane sees the same views, so all should have about the same PMI.
    Faces of half a pixel win a centre in few views; counted by centres alone they read as
    seen from a handful of directions (PMI over a bit above their neighbours'), with their
    areas added they stay within 0.3 bits. Under the paper's perspective views, where each child
    wins a centre in some view (orthographic ones leave 2 of the 16 unseen by centres alone)."""
    vertices, faces, first_child = plane_with_fine_patch(levels=2)
    result = vbao_mesh.compute(vertices, faces, subpixel=subpixel, orthographic=False, **SMALL)
    neighbours = np.median(result.pmi[:first_child])
    children = np.median(result.pmi[first_child:])
    assert result.seen.all()
    if subpixel:
        assert abs(children - neighbours) < 0.3, (children, neighbours)
    else:
        assert children - neighbours > 1.0, (children, neighbours)


def test_subpixel_faces_count_where_they_lie_on_the_surface_and_not_behind_a_wall():
    """Two triangles of 0.004 units (far below a pixel): one inside a closed cube stays unseen,
    one just outside its +z side is seen, and the cube's own counts do not move."""
    cube, cube_faces = shapes.cube()
    tiny = np.array([[0, 0, 0], [0.004, 0, 0], [0, 0.004, 0]])
    vertices = np.vstack([cube, tiny, tiny + [0.1, 0.1, 0.5]])
    faces = np.vstack([cube_faces, [[8, 9, 10], [11, 12, 13]]])
    result = vbao_mesh.compute(vertices, faces, **SMALL)
    plain = vbao_mesh.compute(cube, cube_faces, **SMALL)
    assert not result.seen[12] and result.seen[13]
    counts = result.counts().toarray()
    assert 0 < counts[:, 13].max() < 0.01            # pixels: its projected area
    np.testing.assert_array_equal(counts[:, :12], plain.counts().toarray())


def test_subpixel_false_gives_uint32_pixel_centre_counts():
    vertices, faces, _ = plane_with_fine_patch(levels=3)
    centres = vbao_mesh.compute(vertices, faces, subpixel=False, **SMALL).counts()
    with_areas = vbao_mesh.compute(vertices, faces, **SMALL).counts()
    assert centres.dtype == np.uint32 and with_areas.dtype == np.float32
    assert with_areas.nnz > centres.nnz
