"""SPEC §3: the item buffer is exact, watertight, exclusive, two-sided and deterministic."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import reference
import shapes
from conftest import PLATFORMS
import vbao_mesh
from vbao_mesh.engine import raster
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.raster import coverage, item_buffers
from vbao_mesh.engine.sphere import viewpoint_directions


def around(vertices, faces, count=12, resolution=(61, 47), orthographic=False):
    centre, radius = bounding_sphere(vertices, faces)
    return Cameras.around(centre, radius, viewpoint_directions(count), 3.0, resolution,
                          orthographic)


def kernel_counts(vertices, faces, cameras: Cameras, subpixel=False, device=None) -> np.ndarray:
    """Dense counts on `device` (default the default's); pixel-centre counts alone unless
    `subpixel`."""
    return coverage(vertices, faces, cameras.eyes, cameras.target, cameras.fovy,
                    cameras.resolution, orthographic=cameras.orthographic,
                    subpixel=subpixel, device=device).toarray()


def facing_camera(resolution=(64, 64), pixels_per_unit=8.0, orthographic=True) -> Cameras:
    """One camera on +z looking at the origin; x right, y up, `pixels_per_unit` at z = 0."""
    height = resolution[1]
    eye = height / pixels_per_unit  # the image spans half the angle the eye could see
    if orthographic:  # half-height = |eye - target| sin(fovy / 2)
        fovy = 2 * np.arcsin(height / 2 / pixels_per_unit / eye)
    else:             # half-height at the target plane = eye tan(fovy / 2)
        fovy = 2 * np.arctan(height / 2 / pixels_per_unit / eye)
    return Cameras(np.array([[0.0, 0.0, eye]]), np.zeros(3), fovy, resolution, orthographic)


SHAPES = {"cube": shapes.cube(), "icosphere": shapes.icosphere(1),
          "soup": shapes.triangle_soup(), "grid": shapes.planar_grid()}


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("subpixel", [False, True], ids=["centres", "subpixel"])
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("name", SHAPES)
def test_counts_equal_the_slow_reference_pixel_for_pixel(name, orthographic, subpixel, device):
    vertices, faces = SHAPES[name]
    cameras = around(vertices, faces, 12, (61, 47), orthographic)
    expected = reference.counts(vertices, faces, cameras, subpixel)
    assert expected.sum() > 0
    np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras, subpixel, device),
                                  expected)


@pytest.mark.parametrize("device", PLATFORMS)
def test_subpixel_counts_equal_the_reference_on_a_mesh_of_mostly_subpixel_faces(device):
    vertices, faces = shapes.icosphere(3)    # 1,280 faces on about 600 pixels
    cameras = around(vertices, faces, 12, (32, 24))
    expected = reference.counts(vertices, faces, cameras, subpixel=True)
    assert (expected % 1 != 0).sum() > expected.shape[0] * 200   # mostly sub-pixel entries
    np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras, True, device), expected)


def projected_areas(vertices, faces, cameras: Cameras) -> np.ndarray:
    """(V, F) each face's projected area in pixels, from the reference's projection (not
    snapped to the grid)."""
    a, b, c = faces.T
    areas = []
    for view in range(len(cameras.eyes)):
        x, y, _ = reference.screen(vertices, cameras, view)
        areas.append(np.abs((x[b] - x[a]) * (y[c] - y[a]) - (y[b] - y[a]) * (x[c] - x[a])) / 2)
    return np.array(areas)


def test_subpixel_faces_keep_the_centres_of_faces_of_4_pixels_and_each_views_area():
    """A sphere of faces of about half a pixel to a few pixels. Faces of 4 pixels or more keep
    their exact pixel-centre counts (every watertightness property of those holds); a face
    under 4 pixels counts at most its area (up to the 1/256-pixel grid), and never 0 where it
    wins a centre. The counts then estimate area: each view's total is the exact projected
    area of the faces facing its eye (the outline's, from the winding, which the counts never
    look at) to within 1 % (0.1 % on average), where whole pixels for the small faces that win
    centres overshot the pixel count by 4 % on average, and faces of the far sheet counted
    near the outline before docs/conventions.md §3's cell test (+0.3 % against the pixel
    count, which itself lies 0.8 % above the outline's area here)."""
    vertices, faces = shapes.icosphere(3)
    cameras = around(vertices, faces, 42, (48, 36))
    centres, subpixel = (kernel_counts(vertices, faces, cameras, flag) for flag in (False, True))
    areas = projected_areas(vertices, faces, cameras)
    large, small = areas >= 4.05, areas < 3.95
    assert large.sum() > 1000 and small.sum() > 10000
    np.testing.assert_array_equal(subpixel[large], centres[large])
    assert (subpixel[small] <= areas[small] + 0.02).all()
    assert (subpixel[centres > 0] > 0).all()
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                       vertices[faces[:, 2]] - vertices[faces[:, 0]])
    centroids = vertices[faces].mean(axis=1)
    facing = np.array([((centroids - eye) * normals).sum(axis=1) < 0 for eye in cameras.eyes])
    share = subpixel.sum(axis=1) / np.where(facing, areas, 0.0).sum(axis=1) - 1
    assert np.abs(share).max() < 0.01 and abs(share.mean()) < 0.001, share
    assert subpixel.dtype == np.float32 and centres.dtype == np.uint32


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("name", ["cube", "soup"])
def test_the_apis_counts_equal_the_reference_with_cameras_built_from_the_rules(name, orthographic):
    """The whole camera chain of `compute` (bounding sphere, eyes, frames, field of view or
    half-height) against the reference's own reading of SPEC §2, sub-pixel faces included."""
    vertices, faces = SHAPES[name]
    for k in (1.5, 3.0):
        got = vbao_mesh.compute(vertices, faces, viewpoints=12, resolution=(61, 47), distance=k,
                                orthographic=orthographic).counts().toarray()
        views = reference.views_around(vertices, faces, viewpoint_directions(12), k, (61, 47),
                                       orthographic)
        np.testing.assert_array_equal(got, reference.counts(vertices, faces, views, True))


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("resolution", [(37, 70), (16, 16), (130, 1), (33, 17)])
def test_item_buffer_equals_the_reference_at_any_aspect_and_partial_tiles(resolution, device):
    """Partial tiles of every width: 37 and 130 leave 5 and 2 columns, 33 one (a column of one
    pixel, which a tile count rounded down would drop)."""
    vertices, faces = shapes.triangle_soup(25, seed=3)
    cameras = around(vertices, faces, 12, resolution)
    expected = np.stack([reference.item_buffer(vertices, faces, cameras, v) for v in range(12)])
    np.testing.assert_array_equal(item_buffers(vertices, faces, cameras, device=device), expected)


def test_a_closed_mesh_loses_and_doubles_no_pixel():
    """Front faces alone, back faces alone and the whole sphere cover the same silhouette."""
    vertices, faces = shapes.icosphere(2)
    cameras = around(vertices, faces, 12, (101, 77))
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    whole = kernel_counts(vertices, faces, cameras).sum(axis=1)
    for view, eye in enumerate(cameras.eyes):
        one = Cameras(eye[None], cameras.target, cameras.fovy, cameras.resolution)
        front = ((corners.mean(axis=1) - eye) * normals).sum(axis=1) < 0
        assert kernel_counts(vertices, faces[front], one).sum() == whole[view]
        assert kernel_counts(vertices, faces[~front], one).sum() == whole[view]


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("subpixel", [False, True], ids=["centres", "subpixel"])
@pytest.mark.parametrize("orthographic", [True, False], ids=["orthographic", "perspective"])
@pytest.mark.parametrize("cell, on", [(1, "corners"), (1, "centres"), (2, "corners"),
                                      (2, "centres"), (8, "centres")],
                         ids=["1px-one-sample", "1px-2x2", "2px-2x2", "2px-general",
                              "8px-general"])
def test_pixel_centres_on_shared_edges_belong_to_exactly_one_face(cell, on, orthographic,
                                                                   subpixel, device):
    """A grid of square cells of `cell` pixels, each cut along its diagonal, its vertices on
    pixel corners or centres, so that diagonals (and with centres, every edge) pass through
    pixel centres. Each face's box then holds 1 centre (1 px cells on corners), 2 x 2 (1 px on
    centres, 2 px on corners) or more: every path of the kernels. The upper halves alone and the
    lower halves alone share no edge; together they must cover the grid's centres exactly once:
    a centre on a shared edge lost or won twice changes their sum, and orthographic the grid
    holds (5 cell)^2 centres. With sub-pixel faces the halves of 1 and 2 px cells, under 4 px,
    count their areas instead, which tile the grid alike."""
    n, pixels_per_unit = 5, 8.0
    offset = 0.5 if on == "centres" else 0.0
    u = (np.arange(n + 1) * cell + offset - 32) / pixels_per_unit  # units, 8 px per unit
    x, y = np.meshgrid(u, -u)
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
    upper, lower = np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)
    camera = facing_camera(orthographic=orthographic)

    def counts(faces):
        return kernel_counts(vertices, faces, camera, subpixel, device)

    union = counts(np.concatenate([upper, lower]))
    assert counts(upper).sum() + counts(lower).sum() == union.sum()
    if orthographic:
        assert union.sum() == (n * cell) ** 2
        if subpixel and cell <= 2:
            assert (union == 0.5 * cell ** 2).all()


def test_jittered_grid_covers_as_many_pixels_as_its_outline():
    vertices, faces = shapes.planar_grid(8, jitter=0.4)
    outline_vertices = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]])
    camera = around(vertices, faces, 12, (90, 70))
    grid = kernel_counts(vertices, faces, camera).sum(axis=1)
    outline = kernel_counts(outline_vertices, np.array([[0, 1, 2], [0, 2, 3]]), camera).sum(axis=1)
    np.testing.assert_array_equal(grid, outline)


def test_faces_are_two_sided():
    vertices, faces = shapes.planar_grid(3)
    camera = facing_camera(orthographic=False)
    flipped = faces[:, ::-1]
    np.testing.assert_array_equal(kernel_counts(vertices, faces, camera),
                                  kernel_counts(vertices, flipped, camera))
    assert kernel_counts(vertices, faces, camera).sum() > 0


@pytest.mark.parametrize("walk", ["spatial", "reversed"])
def test_equal_depth_goes_to_the_lower_face_index(walk, monkeypatch):
    """Whatever order the kernels walk the faces in, even the higher index first."""
    if walk == "reversed":
        monkeypatch.setattr(raster, "spatial_order", lambda v, f: np.arange(len(f))[::-1].copy())
    vertices, faces = shapes.cube()
    doubled = np.concatenate([faces, faces])
    counts = kernel_counts(vertices, doubled, around(vertices, faces))
    assert counts[:, 12:].sum() == 0
    np.testing.assert_array_equal(counts[:, :12],
                                  kernel_counts(vertices, faces, around(vertices, faces)))


def test_counts_are_identical_across_runs_batches_and_thread_counts(monkeypatch, tmp_path):
    vertices, faces = shapes.triangle_soup(60, seed=11)
    cameras = around(vertices, faces, 42, (75, 50))
    first = kernel_counts(vertices, faces, cameras, subpixel=True)
    assert (first % 1 != 0).any()   # sub-pixel areas are part of what must repeat
    np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras, True), first)
    monkeypatch.setattr(raster, "MAX_BATCH", 5)
    np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras, True), first)
    np.savez(tmp_path / "scene.npz", vertices=vertices, faces=faces, eyes=cameras.eyes,
             target=cameras.target, fovy=cameras.fovy)
    script = (
        "import numpy as np, sys; from vbao_mesh.engine.raster import coverage; "
        f"s = np.load({str(tmp_path / 'scene.npz')!r}); "
        "c = coverage(s['vertices'], s['faces'], s['eyes'], s['target'], float(s['fovy']), (75, 50)); "
        f"np.save({str(tmp_path / 'one.npy')!r}, c.toarray())")
    env = dict(os.environ, POCL_MAX_PTHREAD_COUNT="1")
    subprocess.run([sys.executable, "-c", script], check=True, env=env)
    np.testing.assert_array_equal(np.load(tmp_path / "one.npy"), first)


def test_a_run_on_the_buffers_a_larger_run_left_counts_as_a_first_run():
    """The runtime keeps cleared scratch buffers between runs; other sizes must not leak in."""
    large, large_faces = shapes.triangle_soup(300, seed=5)
    kernel_counts(large, large_faces, around(large, large_faces, 12, (160, 120)))
    for name in ("cube", "soup"):
        vertices, faces = SHAPES[name]
        cameras = around(vertices, faces, 12, (61, 47))
        np.testing.assert_array_equal(kernel_counts(vertices, faces, cameras),
                                      reference.counts(vertices, faces, cameras))


def test_shuffling_the_faces_permutes_the_counts_and_changes_nothing_else():
    """The kernels walk faces in their own order; counts must not depend on the mesh's."""
    vertices, faces = shapes.triangle_soup(80, seed=13)
    cameras = around(vertices, faces, 42, (90, 70))
    permutation = np.random.default_rng(5).permutation(len(faces))
    np.testing.assert_array_equal(kernel_counts(vertices, faces[permutation], cameras),
                                  kernel_counts(vertices, faces, cameras)[:, permutation])


def test_degenerate_faces_cover_nothing_and_change_nothing():
    vertices, faces = shapes.cube()
    vertices = np.vstack([vertices, [[0.0, 0.0, 0.0], [0.2, 0.2, 0.2], [0.4, 0.4, 0.4]]])
    degenerate = np.array([[0, 0, 0], [1, 1, 2], [8, 9, 10], [3, 5, 5]])  # points, lines
    cameras = around(vertices, faces)
    plain = kernel_counts(vertices, faces, cameras)
    counts = kernel_counts(vertices, np.concatenate([faces, degenerate]), cameras)
    np.testing.assert_array_equal(counts[:, :12], plain)
    assert counts[:, 12:].sum() == 0


def test_face_indices_beyond_2_to_the_24_are_counted():
    """An 8-bit RGB colour-ID buffer would stop at 2^24 faces; ours must not."""
    vertices, faces = shapes.cube()
    padding = np.zeros((2**24 + 5, 3), dtype=np.uint32)  # degenerate faces first
    full = around(vertices, faces, 12, (48, 36))
    cameras = Cameras(full.eyes[:2], full.target, full.fovy, full.resolution)
    counts = coverage(vertices, np.concatenate([padding, faces.astype(np.uint32)]), cameras.eyes,
                      cameras.target, cameras.fovy, cameras.resolution)
    np.testing.assert_array_equal(counts[:, len(padding):].toarray(),
                                  kernel_counts(vertices, faces, cameras))


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("subpixel", [False, True], ids=["centres", "subpixel"])
def test_long_faces_whose_boxes_on_the_image_hold_few_centres_equal_the_reference(subpixel,
                                                                                   device):
    """Faces reaching thousands of pixels off the image, whose boxes clamped to it hold at most
    2 x 2 pixel centres: the kernels' small-face path must not take them (its 32-bit edge
    functions would overflow)."""
    rng = np.random.default_rng(3)
    size, pixels_per_unit = 16, 8.0
    camera = facing_camera((size, size), pixels_per_unit)
    triangles = []
    for corner in rng.integers(0, 2, size=(60, 2)):      # (0, 0): top left, (1, 1): bottom right
        outward = np.where(corner, 1.0, -1.0)            # towards the outside, in pixels
        near = np.where(corner, size, 0) - outward * rng.uniform(0.2, 2.4, 2)
        far = near + outward * rng.uniform(500, 3000, (2, 2)) * [[1, 0.01], [0.01, 1]]
        triangles.append(np.stack([near, far[0], far[1]]))
    pixels = np.array(triangles).reshape(-1, 2)
    depth = np.repeat(rng.permutation(len(triangles)) * 0.01, 3)
    vertices = np.column_stack([(pixels[:, 0] - size / 2) / pixels_per_unit,
                                (size / 2 - pixels[:, 1]) / pixels_per_unit, depth])
    faces = np.arange(len(vertices)).reshape(-1, 3)
    expected = reference.counts(vertices, faces, camera, subpixel)
    assert (expected >= 1).sum() >= 4                    # some win corner pixels
    np.testing.assert_array_equal(kernel_counts(vertices, faces, camera, subpixel, device),
                                  expected)


def test_a_4096_square_image_counts_an_exact_square():
    side = 4000  # pixels; corners on pixel centres, 1 unit = 1 pixel
    h = (side / 2)
    vertices = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]) + [0.5, 0.5, 0]
    camera = facing_camera((4096, 4096), pixels_per_unit=1.0)
    counts = kernel_counts(vertices, np.array([[0, 1, 2], [0, 2, 3]]), camera)
    assert counts.sum() == side * side


def test_progress_is_called_as_views_complete(monkeypatch):
    vertices, faces = shapes.cube()
    cameras = around(vertices, faces, 42, (32, 24))
    monkeypatch.setattr(raster, "MAX_BATCH", 10)
    calls = []
    coverage(vertices, faces, cameras.eyes, cameras.target, cameras.fovy, (32, 24),
             progress=lambda done, total: calls.append((done, total)))
    assert calls == [(10, 42), (20, 42), (30, 42), (40, 42), (42, 42)]


@pytest.mark.parametrize("axis", [0, 1], ids=["x", "y"])
@pytest.mark.parametrize("side", [1, -1], ids=["plus", "minus"])
def test_the_guard_band_ends_just_before_2_to_the_19_pixels(axis, side):
    """Screen coordinates within (-2^19, 2^19) pixels are rasterised (their fixed-point edge
    products fit 64 bits); a vertex at 2^19 pixels or more is refused, on each side of each
    axis. Orthographic at exactly 8 pixels per unit (half-height 4 units: a field of view so
    near 180 degrees that sin(fovy / 2) is 1.0), the image centre at pixel 32, so that a
    corner lands exactly on 2^19."""
    camera = Cameras(np.array([[0.0, 0.0, 4.0]]), np.zeros(3), np.pi - 1e-9, (64, 64), True)
    assert camera.scales()[0] == 8.0
    faces = np.array([[0, 1, 2]])

    def triangle_reaching(pixels: float) -> np.ndarray:
        far = np.zeros(3)
        far[axis] = (pixels - 32) / 8 * (1 if axis == 0 else -1)   # y grows down the image
        return np.array([[0.0, 0.0, 0.0], [0.5, 0.25, 0.0], far])

    inside = 2.0**19 - 1 / 256 if side > 0 else -(2.0**19 - 1 / 256)
    assert kernel_counts(triangle_reaching(inside), faces, camera).sum() > 0
    with pytest.raises(ValueError, match="2\\^19 pixels or more"):
        kernel_counts(triangle_reaching(side * 2.0**19), faces, camera)


def test_a_vertex_behind_the_camera_is_refused():
    vertices, faces = shapes.cube()
    camera = facing_camera()
    with pytest.raises(ValueError, match="behind a camera"):
        coverage(vertices + [0, 0, 10.0], faces, camera.eyes, camera.target, camera.fovy, (64, 64))


@pytest.mark.parametrize("resolution", [(0, 0), (10, -1), (20000, 10)])
def test_impossible_resolutions_are_refused(resolution):
    vertices, faces = shapes.cube()
    with pytest.raises(ValueError, match="resolution"):
        coverage(vertices, faces, [[0, 0, 5.0]], [0, 0, 0], 0.5, resolution)


@pytest.mark.parametrize("device", PLATFORMS)
def test_sub_pixel_faces_behind_a_surface_count_within_one_pixel_footprint_as_the_reference(
        device):
    """Sub-pixel faces under a big face facing a perspective camera, each in its own pixel and
    further behind it, from on it to three pixel footprints (z / scale) behind: those within
    a footprint are visible and count their area, the others not, exactly as the reference
    says (its depth constant b included), and both kinds occur."""
    camera = facing_camera(orthographic=False)           # 8 px per unit at z = 0, eye at z = 8
    square = np.array([[-3.0, -3.0, 0.0], [3.0, -3.0, 0.0], [3.0, 3.0, 0.0], [-3.0, 3.0, 0.0]])
    vertices, faces = [square], [np.array([[0, 1, 2], [0, 2, 3]])]
    footprint = 1 / 8.0                                   # units a pixel spans at distance 8
    for k in range(40):
        z = -3 * footprint * k / 40
        shrink = (8.0 - z) / 8.0                          # where the pixel's cone is at z
        x, y = (-2.5 + (k % 8) * 0.625) * shrink, (-2.5 + (k // 8) * 0.625) * shrink
        tiny = np.array([[x, y, z], [x + 0.03 * shrink, y, z], [x, y + 0.03 * shrink, z]])
        vertices.append(tiny)
        faces.append(np.array([[0, 1, 2]]) + 4 + 3 * k)
    vertices, faces = np.vstack(vertices), np.vstack(faces)
    expected = reference.counts(vertices, faces, camera, subpixel=True)
    tiny_counts = expected[0, 2:]
    assert (tiny_counts > 0).sum() >= 5 and (tiny_counts == 0).sum() >= 5
    np.testing.assert_array_equal(kernel_counts(vertices, faces, camera, True, device), expected)
