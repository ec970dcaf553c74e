"""SPEC §3, small faces: a face under 4 pixels counts its visible projected area, whether or not
it wins a pixel centre (area x centres won / centres held; holding none, its area where the
visibility test at its centroid's pixel passes, docs/conventions.md §3); faces of 4 pixels or
more count their pixel centres; hidden ones stay unseen."""
import numpy as np
import pytest
import scipy.sparse

import reference
import shapes
import vbao_mesh
from conftest import PLATFORMS
from test_coverage import around, facing_camera, kernel_counts, projected_areas
from vbao_mesh.engine import selftest
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.visibility import VisibilitySums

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


def area(corners) -> float:
    """Area in pixels of a triangle given by its corners (x, y) in pixels (the shoelace)."""
    (ax, ay), (bx, by), (cx, cy) = corners
    return abs((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)) / 2


def square(x0: float, y0: float, x1: float, y1: float) -> tuple:
    """The two halves of the rectangle [x0, x1] x [y0, y1], its corners in pixels."""
    return ((x0, y0), (x1, y0), (x1, y1)), ((x0, y0), (x1, y1), (x0, y1))


# Faces on the 1/32-pixel grid (exact on the 1/256 one), in cells of a 64 x 32 image, centres
# at (i + 1/2, j + 1/2). Relative to their cell:
# - 3.9 and 4.1 px faces whose boxes hold 2 x 2 centres (the kernels' small faces), of which
#   the triangle holds 3: (3.5, 3.5), (4.5, 3.5), (3.5, 4.5);
SMALL_39 = ((2.53125, 2.53125), (5.46875, 3.40625), (3.40625, 5.46875))   # 3.93 px
SMALL_41 = ((2.53125, 2.53125), (5.46875, 3.21875), (3.21875, 5.46875))   # 4.08 px
# - 3.9 and 4.1 px right triangles whose boxes hold 3 x 3 (fine rasterisation), holding 4:
#   (2.5, 2.5), (3.5, 2.5), (2.5, 3.5), (2.5, 4.5);
LARGE_39 = ((2.125, 2.0), (4.625, 2.0), (2.125, 5.125))                  # 3.91 px
LARGE_41 = ((2.125, 2.0), (4.625, 2.0), (2.125, 5.28125))                # 4.10 px
# - 3.9 and 4.1 px slivers between the centre rows y = 2.5 and 3.5, holding none, their
#   centroids in pixel (3, 2);
SLIVER_39 = ((1.0, 2.53125), (9.34375, 2.53125), (1.0, 3.46875))         # 3.91 px
SLIVER_41 = ((1.0, 2.53125), (9.75, 2.53125), (1.0, 3.46875))            # 4.10 px
# - squares in front (4.5 px halves, 4 pixel footprints nearer the camera) over the centre
#   (4.5, 3.5), over (2.5, 4.5), over the slivers' centroid pixel centre (3.5, 2.5), and over
#   the slivers' far end only.
OVER_SMALL, OVER_LARGE = square(4, 1, 7, 4), square(1, 4, 4, 7)
OVER_CENTROID, OVER_END = square(2, 1, 5, 4), square(7, 1, 10, 4)
FRONT = 4.0

# what, its cell of 16 x 8 pixels ((column, row) of the 64 x 32 image's 4 x 4), its corners, a
# square in front or None, centres won (the counts with subpixel=False), and the count with
# sub-pixel faces: under 4 px area x won / held or, holding no centre, the area where the
# centroid's pixel shows the face's surface; from 4 px up the centres won
SMALL_FACES = [
    ("3.9 px, wins its 3 centres", (0, 0), SMALL_39, None, 3, area(SMALL_39)),
    ("3.9 px, loses 1 of 3 to a face in front", (1, 0), SMALL_39, OVER_SMALL, 2,
     area(SMALL_39) * 2 / 3),
    ("4.1 px, wins its 3 centres", (2, 0), SMALL_41, None, 3, 3),
    ("4.1 px, loses 1 of 3", (3, 0), SMALL_41, OVER_SMALL, 2, 2),
    ("3.9 px, a box of 3 x 3 centres, wins its 4", (0, 1), LARGE_39, None, 4, area(LARGE_39)),
    ("3.9 px, a box of 3 x 3 centres, loses 1 of 4", (1, 1), LARGE_39, OVER_LARGE, 3,
     area(LARGE_39) * 3 / 4),
    ("4.1 px, wins its 4", (2, 1), LARGE_41, None, 4, 4),
    ("4.1 px, loses 1 of 4", (3, 1), LARGE_41, OVER_LARGE, 3, 3),
    ("3.9 px, no centre, alone", (0, 2), SLIVER_39, None, 0, area(SLIVER_39)),
    ("3.9 px, no centre, its far end hidden", (1, 2), SLIVER_39, OVER_END, 0, area(SLIVER_39)),
    ("3.9 px, no centre, hidden at its centroid", (2, 2), SLIVER_39, OVER_CENTROID, 0, 0),
    ("4.1 px, no centre, alone", (3, 2), SLIVER_41, None, 0, 0),
    ("4.1 px, no centre, its far end hidden", (0, 3), SLIVER_41, OVER_END, 0, 0),
    ("3.9 px, a copy of the first, losing its depth ties", (0, 0), SMALL_39, None, 0, 0),
]


def small_faces_scene(orthographic: bool):
    """SMALL_FACES and their squares in front (after them) on a 64 x 32 image at one pixel
    per unit: (vertices, faces, camera). In perspective a corner at height z is moved towards
    the axis by (eye - z) / eye, so that it projects where it is drawn."""
    camera = facing_camera((64, 32), 1.0, orthographic)
    eye = camera.eyes[0, 2]
    triangles = [(cell, corners, 0.0) for _, cell, corners, *_ in SMALL_FACES]
    triangles += [(cell, half, FRONT) for _, cell, _, front, *_ in SMALL_FACES
                  if front is not None for half in front]
    points = np.array([[x + 16 * cell[0], y + 8 * cell[1], z]
                       for cell, corners, z in triangles for x, y in corners])
    shrink = 1.0 if orthographic else (eye - points[:, 2]) / eye
    vertices = np.column_stack([(points[:, 0] - 32) * shrink, (16 - points[:, 1]) * shrink,
                                points[:, 2]])
    return vertices, np.arange(len(vertices)).reshape(-1, 3), camera


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_faces_under_4_pixels_count_their_visible_area_and_larger_ones_their_centres(
        orthographic, device):
    """Each face of SMALL_FACES counts as the table says, on the kernels and on the slow
    reference alike, and the squares in front count their centres: 3.9 px faces their area,
    shared by the centres they win, 4.1 px faces their centres, none if they hold none."""
    vertices, faces, camera = small_faces_scene(orthographic)
    squares = len(faces) - len(SMALL_FACES)
    expected = np.array([count for *_, count in SMALL_FACES] + [6, 3] * (squares // 2))
    got = kernel_counts(vertices, faces, camera, True, device)[0]
    wrong = {row[0]: (count, want) for row, count, want in zip(SMALL_FACES, got, expected)
             if count != want}
    assert wrong == {}, wrong
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(reference.counts(vertices, faces, camera, True)[0], expected)


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_without_subpixel_faces_the_small_faces_count_the_centres_they_win(orthographic,
                                                                           device):
    """subpixel=False: every face of SMALL_FACES counts the pixel centres it wins, whatever its
    area, on the kernels and on the reference."""
    vertices, faces, camera = small_faces_scene(orthographic)
    squares = len(faces) - len(SMALL_FACES)
    expected = np.array([won for *_, won, _ in SMALL_FACES] + [6, 3] * (squares // 2))
    got = kernel_counts(vertices, faces, camera, False, device)[0]
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(reference.counts(vertices, faces, camera, False)[0], expected)


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_the_visibility_measure_reads_the_share_of_a_small_faces_area_that_it_counts(
        orthographic, device):
    """measure="visibility" takes these counts (SPEC §5: f = min(1, a / P), P the face's exact
    projected area): in one view each face of SMALL_FACES reads its count over its area, so the
    3.9 px face that loses 1 of its 3 centres reads 2/3 (not 2 pixels over 3.93 px), a 3.9 px
    face that wins every centre, or holds none and is visible, 1, and a 4.1 px face its
    centres over its area (0 where it holds none)."""
    vertices, faces, camera = small_faces_scene(orthographic)
    counts = scipy.sparse.csr_array(kernel_counts(vertices, faces, camera, True, device))
    sums = VisibilitySums(vertices, faces, camera)
    sums.add(counts)
    got = sums.ao()[:len(SMALL_FACES)]
    projected = np.array([area(corners) for _, _, corners, *_ in SMALL_FACES])
    want = np.minimum(1.0, np.array([count for *_, count in SMALL_FACES]) / projected)
    np.testing.assert_allclose(got, want, rtol=1e-6)   # shares rounded up to 2^-17 pixel
    assert got[[1, 8, 11]] == pytest.approx([2 / 3, 1.0, 0.0], rel=1e-6)


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_the_self_test_scene_expects_what_the_reference_counts(orthographic):
    """The self-test's expected counts (selftest.SCENE, written from the rules) are the slow
    reference's counts of its scene, with sub-pixel faces and without, in either projection;
    and its small faces do count their areas, shared by the centres they win."""
    vertices, faces, cameras = selftest.scene_mesh(orthographic)
    for subpixel in (False, True):
        np.testing.assert_array_equal(reference.counts(vertices, faces, cameras, subpixel)[0],
                                      selftest.expected_counts(subpixel))
    by_what = dict(zip((face.what for face in selftest.SCENE), selftest.expected_counts(True)))
    assert by_what["2 x 2 samples"] == 0.5 * 1.625 ** 2
    assert by_what["small face, partly hidden"] == area(
        ((2.53125, 27.53125), (5.46875, 28.40625), (3.40625, 30.46875))) * 2 / 3
    assert by_what["small depth tie, higher index"] == 0


def facing_away(vertices, faces, cameras) -> np.ndarray:
    """(V, F) True where a face of a closed, outward-wound mesh faces away from an orthographic
    view (its normal along the view direction): no eye sees it from there. A diagnostic of
    the tests only: the counts never look at a face's winding."""
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                       vertices[faces[:, 2]] - vertices[faces[:, 0]])
    return cameras.frames()[2] @ normals.T > 0


def sphere_in_few_pixels(flipped: bool = False):
    """icosphere(4) (5,120 outward-wound faces) in 12 orthographic views of 32 x 24 pixels:
    faces of about a tenth of a pixel, most holding no centre; with `flipped`, every other
    face's winding reversed."""
    vertices, faces = shapes.icosphere(4)
    if flipped:
        faces = faces.copy()
        faces[::2] = faces[::2, ::-1]
    return vertices, faces, around(vertices, faces, 12, (32, 24), orthographic=True)


def test_the_far_sheet_of_a_closed_surface_counts_nothing_near_its_outline():
    """Near the outline of a finely tessellated sphere, faces of the far sheet hold no centre,
    and the centre of their centroid's pixel often lies past the outline (background): the
    test at that pixel alone passed them (2.4 % of every view's counted area came from faces
    facing away from the eye, none of which any eye sees). The cell test hides every one of
    them, and the near sheet keeps its exact projected area (to the 1/256-pixel grid)."""
    vertices, faces, cameras = sphere_in_few_pixels()
    counts = kernel_counts(vertices, faces, cameras, True)
    away = facing_away(vertices, faces, cameras)
    areas = projected_areas(vertices, faces, cameras)
    assert away.sum() > 30000
    assert counts[away].max() == 0, counts[away].sum() / counts.sum()
    assert counts[~away].sum() == pytest.approx(areas[~away].sum(), rel=1e-3)


@pytest.mark.parametrize("device", PLATFORMS)
def test_the_cell_test_equals_the_reference_and_ignores_winding(device):
    """The sphere's counts with the cell test equal the slow reference's, bit for bit, and
    reversing every other face's winding changes none of them."""
    vertices, faces, cameras = sphere_in_few_pixels()
    expected = reference.counts(vertices, faces, cameras, subpixel=True)
    np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras, True, device), expected)
    vertices, flipped, cameras = sphere_in_few_pixels(flipped=True)
    np.testing.assert_array_equal(kernel_counts(vertices, flipped, cameras, True, device),
                                  expected)


def test_the_cell_test_does_not_depend_on_units_or_position():
    """The sphere scaled by 2^-90 counts the same, bit for bit; moved by 1e6 along each axis,
    all but 1e-4 of its counted area (the rounding of moving it, as tests/test_precision.py
    allows), and its far sheet still counts nothing."""
    vertices, faces, cameras = sphere_in_few_pixels()
    expected = kernel_counts(vertices, faces, cameras, True)
    for points in (np.ldexp(vertices, -90), vertices + 1e6):
        moved_cameras = around(points, faces, 12, (32, 24), orthographic=True)
        counts = kernel_counts(points, faces, moved_cameras, True)
        if points[0, 0] < 1:
            np.testing.assert_array_equal(counts, expected)
        assert np.abs(counts - expected).sum() <= 1e-4 * expected.sum()
        assert counts[facing_away(points, faces, moved_cameras)].max() == 0


def test_coincident_copies_of_a_small_face_holding_no_centre_both_count():
    """Every face of the sphere duplicated (the copies after the originals): the originals
    count what the clean sphere counts, bit for bit (they win the depth ties, so the cell test
    sees the same planes), and each copy counts what its original does where that holds no
    centre (coincident sheets are one surface), or 0 where it loses its centres' ties."""
    vertices, faces, cameras = sphere_in_few_pixels()
    clean = kernel_counts(vertices, faces, cameras, True)
    doubled = kernel_counts(vertices, np.vstack([faces, faces]), cameras, True)
    originals, copies = doubled[:, :len(faces)], doubled[:, len(faces):]
    np.testing.assert_array_equal(originals, clean)
    assert ((copies == originals) | (copies == 0)).all()
    assert ((copies == originals) & (copies > 0)).sum() > 10000


def roof(degrees: float, n: int = 64):
    """A sheet facing +z folded into a ridge along x = 0 that turns by `degrees`: each half
    tilted away from the eye by half of it, x in [-4, 0] one pair of big faces, x in [0, 4] cut
    into n x n cells of two faces (faces of 1/256 pixel at one pixel per unit): (vertices,
    faces, index of the first face of the fine half)."""
    slope = np.tan(np.radians(degrees / 2))
    run = 4 / np.sqrt(1 + slope ** 2)      # each half's width on screen, 4 units of surface
    coarse = np.array([[-run, -4.0, -run * slope], [0.0, -4.0, 0.0], [0.0, 4.0, 0.0],
                       [-run, 4.0, -run * slope]])
    u, v = np.meshgrid(np.linspace(0, run, n + 1), np.linspace(-4, 4, n + 1))
    grid = np.column_stack([u.ravel(), v.ravel(), -u.ravel() * slope])
    i = np.arange(n)
    corner = (i[:, None] * (n + 1) + i[None, :]).ravel() + 4
    fine = np.concatenate([np.column_stack([corner, corner + 1, corner + n + 2]),
                           np.column_stack([corner, corner + n + 2, corner + n + 1])])
    return np.vstack([coarse, grid]), np.vstack([[[0, 1, 2], [0, 2, 3]], fine]), 2


@pytest.mark.parametrize("degrees", [20.0, 34.0])
def test_small_faces_just_past_a_ridge_of_up_to_34_degrees_count_their_area(degrees):
    """Past a ridge that turns by up to 34 degrees, every small face of the fine half is seen
    and counts its area, though its depth runs against the coarse half's, whose faces own the
    pixel centres around it and whose plane lies in front of it by up to 1.41 px x 2 tan(17
    degrees) = 0.86 pixel footprints: the cell test allows a footprint. The fine half's counts
    sum to its projected area."""
    vertices, faces, first = roof(degrees)
    camera = facing_camera((16, 12), 1.0)
    counts = kernel_counts(vertices, faces, camera, True)[0]
    areas = projected_areas(vertices, faces, camera)[0]
    assert (counts[first:] > 0).all(), np.flatnonzero(counts[first:] == 0)
    assert counts[first:].sum() == pytest.approx(areas[first:].sum(), rel=1e-3)


def test_past_a_sharper_ridge_the_faces_nearest_it_may_be_hidden():
    """At 90 degrees (each half at 45), with the crease 0.1 px right of a column of pixel
    centres that the coarse half owns, the coarse plane lies 2 footprints a pixel in front of
    the fine half past the crease: faces of the fine half more than half a pixel past it whose
    cell still has coarse corners (and that hold no centre) read 0, so the bound above is the
    cell test's; those more than a pixel past it (their cells on the fine half) count."""
    vertices, faces, first = roof(90.0)
    vertices = vertices - [0.4, 0.0, 0.0]           # the crease at x = 7.6 px, centres at 7.5
    camera = facing_camera((16, 12), 1.0)
    counts = kernel_counts(vertices, faces, camera, True)[0][first:]
    past = vertices[faces[first:]].mean(axis=1)[:, 0] + 0.4   # the centroid's run past it
    assert ((counts == 0) & (past > 0.5) & (past < 0.9)).sum() > 100
    assert (counts[past > 1.0] > 0).all()
    assert (counts[past < 0.5] > 0).all()
