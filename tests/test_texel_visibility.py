"""SPEC §5's last bullet: the bake under measure="visibility", formula (8) at every texel,
AO_vis(t) = sum_v w vis_v(t) / sum_v w, w = max(0, n_t . e_v) with n_t turned to its face's
open side; no clip, no tone (docs/conventions.md §8)."""
from __future__ import annotations

import numpy as np
import pytest

import shapes
import vbao_mesh
from vbao_mesh.applications.bake.uv import TexelMap

VIEWS = dict(viewpoints=42, resolution=(128, 96))
SLAB_TOP = (6, 7)  # the slab's +y side (shapes.cube's side 3)


def slab_and_box() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed slab 2 x 0.1 x 2 whose top, two triangles (faces SLAB_TOP), is the ground
    y = 0, with a closed box of edge 0.5 standing on its middle (faces 12..23), and wedge UVs:
    the ground over the texture's lower half (u = (x + 1) / 2, v = (z + 1) / 4), every other
    face on a sliver in the upper-left corner that holds no texel centre. The slab is closed
    so that the ground's open side is its top: a bare sheet would be open from below, where
    nothing occludes it."""
    slab, slab_faces = shapes.cube(1.0)
    box, box_faces = shapes.cube(0.5)
    vertices = np.concatenate([slab * [2.0, 0.1, 2.0] - [0.0, 0.05, 0.0], box + [0.0, 0.25, 0.0]])
    faces = np.concatenate([slab_faces, box_faces + len(slab)])
    uvs = np.tile(np.array([[0.0, 1.0], [0.001, 1.0], [0.0, 0.999]]), (len(faces), 1, 1))
    top = vertices[faces[list(SLAB_TOP)]]
    uvs[list(SLAB_TOP)] = np.stack([(top[..., 0] + 1) / 2, (top[..., 2] + 1) / 4], axis=-1)
    return vertices, faces, uvs


def ground_rings(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Masks (size, size) over a texture's rows from the bottom (v up) of the ground texels
    next to the box (0.05 to 0.1 from its sides) and far from it (0.55 to 0.7 from them)."""
    u = (np.arange(size) + 0.5) / size
    x, z = np.meshgrid(2 * u - 1, 4 * u - 1)
    ring = np.maximum(np.abs(x), np.abs(z))                 # the box spans ring < 0.25
    return (ring > 0.3) & (ring < 0.35) & (z < 1), (ring > 0.8) & (ring < 0.95) & (z < 1)


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_ground_texels_next_to_a_box_read_darker_than_far_ones(orthographic):
    """The contact shadow under formula (8): the box hides more of the sky from the ground
    beside it. The texture is the texels' visibility itself (no clip, no tone), gutters
    filled; the face result of the same run is the visibility map, and Baked.pmi stays the
    texels' PMI, the same bits as the PMI bake's."""
    vertices, faces, uvs = slab_and_box()
    baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, **VIEWS,
                           orthographic=orthographic, measure="visibility")
    image = baked.texture[::-1]
    near, far = ground_rings(64)
    assert image[near].mean() < image[far].mean() - 0.1
    assert image[far].min() > image[near].max()
    assert image[far].mean() > 0.85 and image.max() <= 1.0
    assert baked.result.measure == "visibility"
    np.testing.assert_array_equal(baked.result.ao_face, baked.result.visibility)
    pmi_bake = vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, **VIEWS,
                              orthographic=orthographic)
    assert baked.pmi.tobytes() == pmi_bake.pmi.tobytes()
    assert not np.array_equal(baked.texture, pmi_bake.texture)


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_an_open_planes_texels_read_one(orthographic):
    """Nothing occludes a plane: every texel is visible in every view that faces it, so its
    visibility is 1 exactly (the faces' own, from pixel counts, read 0.98 to 1)."""
    vertices, faces = shapes.planar_grid(4)
    baked = vbao_mesh.bake(vertices, faces, uvs=vertices[faces][..., :2] + 0.5, size=32,
                           viewpoints=42, resolution=(160, 120), orthographic=orthographic,
                           measure="visibility")
    assert baked.covered.all() and baked.unseen_texels == 0
    np.testing.assert_array_equal(baked.texture, 1.0)
    assert baked.result.visibility.min() > 0.95


def test_the_texels_of_a_face_agree_with_the_faces_own_visibility():
    """Orthographic views weigh every point of a plane face alike (w = n . u_v), and a face's
    visible fraction in a view is the share of its points that view sees, so the mean of a
    face's texels is its visibility, up to the pixels the two are sampled on: on each ground
    triangle, partly shadowed by the box, within 0.02."""
    vertices, faces, uvs = slab_and_box()
    baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=128, **VIEWS, orthographic=True,
                           measure="visibility")
    owner = TexelMap.of(uvs, (128, 128)).owner[::-1]
    for face in SLAB_TOP:
        texels = baked.texture[baked.covered & (owner == face)]
        assert len(texels) > 3000
        assert abs(texels.mean() - baked.result.visibility[face]) < 0.02
        assert texels.min() < baked.result.visibility[face] - 0.1   # a shadow within it


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_an_unoccluded_convex_cube_reads_one_away_from_its_creases(orthographic):
    """Nothing occludes a convex cube: its faces read at least 0.98 (pixel sampling) and its
    texels more than 0.1 (5 footprints at 128 x 96) from a crease read 1 exactly. Nearer a
    90 degree crease a texel loses the views in which its face is oblique and its pixel's
    centre falls on the neighbouring side: it lies behind that side's plane by more than a
    footprint (test (b), which holds for creases up to about 45 degrees,
    docs/conventions.md §8); it never reads below 0.75 here (0.93 at 1280 x 960, 162 views)."""
    cube, faces = shapes.cube(1.0)
    square = np.array([[0.05, 0.05], [0.95, 0.05], [0.95, 0.95], [0.05, 0.95]])
    cells = [(square + [s % 3, s // 3]) / [3, 2] for s in range(6)]   # a side to a cell
    uvs = np.concatenate([np.stack([cell[[0, 1, 2]], cell[[0, 2, 3]]]) for cell in cells])
    baked = vbao_mesh.bake(cube, faces, uvs=uvs, size=96, **VIEWS, orthographic=orthographic,
                           measure="visibility")
    texels = TexelMap.of(uvs, (96, 96))
    points, _ = texels.surface_points(cube, faces, uvs)
    from_crease = 0.5 - np.sort(np.abs(points), axis=1)[:, 1]
    values = baked.texture[::-1][texels.covered]
    inner = from_crease > 0.1
    assert inner.mean() > 0.6
    np.testing.assert_array_equal(values[inner], 1.0)
    assert values.min() > 0.75
    assert baked.result.visibility.min() > 0.98


def test_the_map_is_the_same_with_half_the_windings_flipped():
    """Faces are two-sided: a flipped face's normal and its open side both turn, so n_t
    turned to the open side is the same vector, and its texels (their UV triangles flipped
    with it) the same points."""
    vertices, faces, uvs = slab_and_box()
    baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, **VIEWS, measure="visibility")
    flipped, flipped_uvs = faces.copy(), uvs.copy()
    flipped[::2] = flipped[::2, ::-1]
    flipped_uvs[::2] = flipped_uvs[::2, ::-1]
    other = vbao_mesh.bake(vertices, flipped, uvs=flipped_uvs, size=64, **VIEWS,
                           measure="visibility")
    np.testing.assert_array_equal(other.covered, baked.covered)
    np.testing.assert_allclose(other.texture, baked.texture, rtol=0, atol=1e-12)
    assert np.ptp(baked.texture[baked.covered]) > 0.2
