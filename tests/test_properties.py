"""Properties that must hold for any input (hypothesis): invariance of PMI under similarity
motions, counts that follow a permutation of the faces, closed meshes that lose and double no
pixel, and a converter that never crashes on junk. Small meshes, few views, low resolutions and
few examples keep this file within seconds."""
from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.spatial
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import reference
import shapes
import vbao_mesh
from conftest import PLATFORMS
from vbao_mesh import cli
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.raster import coverage
from vbao_mesh.engine.sphere import viewpoint_directions

FEW = settings(max_examples=30, deadline=None,
               suppress_health_check=[HealthCheck.function_scoped_fixture])
SMALL = dict(viewpoints=42, resolution=(160, 120))
seeds = st.integers(0, 2**32 - 1)


def icosahedral_rotations() -> np.ndarray:
    """The 60 rotations (60, 3, 3) that map the viewpoint sphere onto itself (at every level):
    each takes a vertex of the icosahedron and one of its neighbours to another such pair."""
    points = viewpoint_directions(12)
    dots = points @ points.T
    neighbour = np.isclose(dots, dots[0, 1:].max())

    def frame(a, b):
        b = b - (a @ b) * a
        b /= np.linalg.norm(b)
        return np.stack([a, b, np.cross(a, b)], axis=1)

    start = frame(points[0], points[np.flatnonzero(neighbour[0])[0]])
    return np.array([frame(points[i], points[j]) @ start.T
                     for i, j in zip(*np.nonzero(neighbour))])


ROTATIONS = icosahedral_rotations()


def test_the_icosahedral_rotations_map_the_viewpoints_onto_themselves():
    points = viewpoint_directions(42)
    assert len(ROTATIONS) == 60
    for rotation in ROTATIONS:
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
        moved = points @ rotation.T
        assert np.abs(moved @ points.T).max(axis=1).min() > 1 - 1e-9


@pytest.fixture(scope="module")
def soup():
    vertices, faces = shapes.triangle_soup(24, seed=21)
    return vertices, faces, vbao_mesh.compute(vertices, faces, **SMALL)


@FEW
@given(rotation=st.integers(0, 59), scale=st.floats(1e-3, 1e3),
       shift=st.tuples(*[st.floats(-1e3, 1e3)] * 3))
def test_rigid_motions_and_uniform_scales_leave_pmi_unchanged(soup, rotation, scale, shift):
    """Rotations of the viewpoint sphere's symmetry group (any other rotation samples other
    directions), any uniform scale and any translation. Only the pixel grid moves: the image
    turns in its plane where the up-hint rule picks another up, and the rasterisation of the
    edges changes by a pixel here and there. Measured over all 60 rotations at 160 x 120 with
    42 views: at most 0.028 bits on the mean PMI and 0.127 bits on one face (this soup's PMI
    spans 0.56 bits); allowed: 0.04 and 0.18."""
    vertices, faces, base = soup
    moved = scale * vertices @ ROTATIONS[rotation].T + np.array(shift)
    result = vbao_mesh.compute(moved, faces, **SMALL)
    assert (result.seen == base.seen).all()
    difference = np.abs(result.pmi - base.pmi)[base.seen]
    assert difference.mean() < 0.04 and difference.max() < 0.18, (difference.mean(),
                                                                   difference.max())


@FEW
@given(seed=seeds, data=st.data())
def test_a_permutation_of_the_faces_permutes_the_counts(seed, data):
    """The tie rule (equal depth: the lower face index wins) aside, which no two faces of these
    meshes meet (random triangles in general position; a closed sphere, whose shared edges are
    decided by the top-left rule, not by index)."""
    vertices, faces = (shapes.triangle_soup(30, seed=seed % 1000) if seed % 2
                       else shapes.icosphere(1))
    permutation = np.array(data.draw(st.permutations(range(len(faces)))))
    centre, radius = bounding_sphere(vertices, faces)
    cameras = Cameras.around(centre, radius, viewpoint_directions(12), 3.0, (64, 48))
    args = (cameras.eyes, cameras.target, cameras.fovy, cameras.resolution)
    counts = coverage(vertices, faces, *args).toarray()
    np.testing.assert_array_equal(coverage(vertices, faces[permutation], *args).toarray(),
                                  counts[:, permutation])


def outward_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Normals (F, 3) of a convex hull's faces, turned outwards."""
    corners = points[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inside = points[np.unique(faces)].mean(axis=0)
    return normals * np.sign(((corners.mean(axis=1) - inside) * normals).sum(axis=1))[:, None]


def random_hull(rng: np.random.Generator, on_pixel_centres: bool):
    """The convex hull (points, faces) of random points and a camera (Cameras) seeing it:
    in general position from a random direction, or with every vertex on a pixel centre of an
    orthographic view along -z (1 unit = 1 pixel), where edges run through pixel centres."""
    count = int(rng.integers(6, 40))
    if on_pixel_centres:
        size = 64
        points = np.column_stack([rng.integers(4, size - 4, (count, 2)) + 0.5 - size / 2,
                                  rng.uniform(-20, 20, count)]).astype(np.float64)
        points[:, 1] *= -1
        eye = 100.0
        cameras = Cameras(np.array([[0.0, 0.0, eye]]), np.zeros(3),
                          2 * np.arcsin(size / 2 / eye), (size, size), True)
    else:
        points = rng.normal(size=(count, 3)) * rng.uniform(0.2, 5.0, 3)
        direction = rng.normal(size=3)
        cameras = None
    try:
        faces = scipy.spatial.ConvexHull(points).simplices
    except scipy.spatial.QhullError:  # all points in a plane
        assume(False)
    if cameras is None:
        centre, radius = bounding_sphere(points, faces)
        cameras = Cameras.around(centre, radius, (direction / np.linalg.norm(direction))[None],
                                 float(rng.uniform(1.2, 6.0)), (80, 60),
                                 bool(rng.integers(2)))
    return points, faces, cameras


@FEW
@given(seed=seeds, on_pixel_centres=st.booleans(), data=st.data())
def test_random_closed_meshes_lose_and_double_no_pixel(seed, on_pixel_centres, data):
    """The convex hull of random points: its front faces alone, its back faces alone and the
    whole hull cover the same pixels (a crack between two faces would lose a pixel in one of
    them), and any split of the front faces into two sets covers as many pixels apart as
    together (a pixel centre on an edge or a vertex claimed by two faces would count twice)."""
    points, faces, cameras = random_hull(np.random.default_rng(seed), on_pixel_centres)
    normals = outward_normals(points, faces)
    eye = cameras.eyes[0]
    if cameras.orthographic:
        facing = normals @ (cameras.target - eye)
    else:
        facing = ((points[faces].mean(axis=1) - eye) * normals).sum(axis=1)
    front, back = facing < 0, facing > 0  # faces seen edge-on cover nothing
    assume(front.any() and back.any())

    def covered(which: np.ndarray) -> int:
        if not which.any():
            return 0
        return int(coverage(points, faces[which], cameras.eyes, cameras.target, cameras.fovy,
                            cameras.resolution, orthographic=cameras.orthographic,
                            subpixel=False).sum())  # pixel centres: the watertight rule

    whole = covered(np.ones(len(faces), bool))
    assert whole > 0
    assert covered(front) == whole and covered(back) == whole
    split = np.array(data.draw(st.lists(st.booleans(), min_size=len(faces),
                                        max_size=len(faces))))
    assert covered(front & split) + covered(front & ~split) == whole
    assert covered(back & split) + covered(back & ~split) == whole


JUNK_SUFFIXES = [".ply", ".obj", ".off", ".stl"]
PLY_HEADER = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n" \
             b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
junk = st.one_of(
    st.binary(max_size=600),
    st.binary(max_size=300).map(lambda body: PLY_HEADER + body),
    st.binary(max_size=300).map(lambda body: b"ply\nformat binary_little_endian 1.0\n" + body),
    st.lists(st.sampled_from([b"v 0 0 0", b"v 1 nan 0", b"v 1e999 0 0", b"f 1 2 3", b"f 1 2",
                              b"f -1 -2 -3", b"f 1 1 1", b"vt 0 0", b"usemtl x", b"mtllib ../x",
                              b"v 1 0", b"\xff\xfe", b"f 9 8 7"]), max_size=12)
    .map(b"\n".join))


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=junk, suffix=st.sampled_from(JUNK_SUFFIXES))
def test_junk_files_never_crash_the_converter(tmp_path_factory, capfd, content, suffix):
    """Any bytes under a mesh's name: exit 2 with one line on stderr and nothing written, or,
    where the bytes happen to make a mesh, exit 0 and the output."""
    folder = tmp_path_factory.mktemp("junk")
    source = folder / f"junk{suffix}"
    source.write_bytes(content)
    code = cli.main(["ao", str(source), str(folder / "out.ply"), "--viewpoints", "12",
                     "--resolution", "32x24", "--quiet"])
    error = capfd.readouterr().err
    assert code in (0, 2), error
    if code == 2:
        assert error.count("\n") == 1 and error.startswith("vbao: error: "), error
        assert sorted(p.name for p in folder.iterdir()) == [source.name]
    else:
        assert (folder / "out.ply").is_file()
    assert "Traceback" not in error


EXAMPLES = int(os.environ.get("VBAO_HYPOTHESIS_EXAMPLES", "20"))  # more for mutation runs


def random_small_mesh(kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A small mesh of one `kind`, in about [-1, 1]^3: random triangles, a fan around a shared
    vertex, slivers (nearly collinear corners), a strip of faces that share edges, or faces
    that come twice (coincident: the lower index wins their ties)."""
    if kind == "triangles":
        vertices = rng.uniform(-1, 1, (3 * int(rng.integers(1, 12)), 3))
        return vertices, np.arange(len(vertices)).reshape(-1, 3)
    if kind == "fan":
        count = int(rng.integers(3, 12))
        angles = np.sort(rng.uniform(0, 2 * np.pi, count))
        rim = np.column_stack([np.cos(angles), np.sin(angles), rng.uniform(-0.3, 0.3, count)])
        vertices = np.vstack([rng.uniform(-0.2, 0.2, (1, 3)), rim])
        return vertices, np.array([[0, 1 + i, 1 + (i + 1) % count] for i in range(count)])
    if kind == "slivers":
        count = int(rng.integers(1, 10))
        start, end = rng.uniform(-1, 1, (2, count, 3))
        off_line = (start + end) / 2 + rng.normal(scale=1e-3, size=(count, 3))
        vertices = np.stack([start, end, off_line], axis=1).reshape(-1, 3)
        return vertices, np.arange(len(vertices)).reshape(-1, 3)
    if kind == "strip":
        count = int(rng.integers(2, 12))
        vertices = np.column_stack([np.repeat(np.linspace(-1, 1, count), 2) +
                                    rng.normal(scale=0.05, size=2 * count),
                                    np.tile([-0.5, 0.5], count), rng.uniform(-0.2, 0.2, 2 * count)])
        return vertices, np.array([[i, i + 1, i + 2] for i in range(2 * count - 2)])
    vertices, faces = random_small_mesh("triangles", rng)      # coincident
    twice = rng.integers(0, len(faces), int(rng.integers(1, len(faces) + 1)))
    return vertices, rng.permutation(np.vstack([faces, faces[twice]]))


@pytest.mark.parametrize("device", PLATFORMS)
@settings(max_examples=EXAMPLES, deadline=None)
@given(kind=st.sampled_from(["triangles", "fan", "slivers", "strip", "coincident"]),
       seed=seeds, orthographic=st.booleans(), subpixel=st.booleans(), on_grid=st.booleans())
def test_kernel_counts_equal_the_slow_reference_on_random_small_meshes(device, kind, seed,
                                                                       orthographic, subpixel,
                                                                       on_grid):
    """Kernel counts a(v, o) equal the reference rasteriser's pixel for pixel, sub-pixel areas
    included. On the grid, corners snap to half pixels of a view along -z at 8 pixels per unit,
    so that edges run through pixel centres and the top-left rule decides them."""
    rng = np.random.default_rng(seed)
    vertices, faces = random_small_mesh(kind, rng)
    if on_grid:
        vertices = np.round(vertices * 16) / 16
        cameras = Cameras(np.array([[0.0, 0.0, 4.0]]), np.zeros(3), 2 * np.arctan(2 / 4.0),
                          (32, 32), orthographic)
        if orthographic:
            cameras = Cameras(cameras.eyes, cameras.target, 2 * np.arcsin(2 / 4.0), (32, 32), True)
    else:
        direction = rng.normal(size=(1, 3))
        centre, radius = bounding_sphere(vertices, faces)
        assume(radius > 0)
        cameras = Cameras.around(centre, radius, direction / np.linalg.norm(direction),
                                 float(rng.uniform(1.5, 4.0)), (40, 30), orthographic)
    try:
        got = coverage(vertices, faces, cameras.eyes, cameras.target, cameras.fovy,
                       cameras.resolution, orthographic=orthographic, subpixel=subpixel,
                       device=device).toarray()
    except ValueError as error:                # a mesh of no area at all, say
        assert "area" in str(error) or "extent" in str(error) or "vertex lies" in str(error)
        return
    np.testing.assert_array_equal(got, reference.counts(vertices, faces, cameras, subpixel))
