"""`vbao_mesh.bake` (SPEC §7, docs/conventions.md §8): UVs kept exactly or made by xatlas
within a time bound, the texel map against a brute-force reference, overlaps found, texels on
the faces' scale, gutters that never bleed black or a foreign chart, seams that agree."""
from __future__ import annotations

import os
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
import scipy.ndimage

import shapes
import vbao_mesh
import vbao_mesh.applications.bake as bake_module
from vbao_mesh.applications.bake import gutters, unwrap, uv
from vbao_mesh.engine.occlusion import fitted_tone
from vbao_mesh.meshlab.meshfile import default_mesh_path

FAST = dict(viewpoints=12, resolution=(64, 48))


def square_uvs(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Wedge UVs of a planar grid in z = 0 of side 1 centred at the origin: u = x + 1/2,
    v = y + 1/2."""
    return vertices[faces][..., :2] + 0.5


def ground_and_box() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ground of two triangles (faces 0, 1) in y = 0, side 2, with a box of edge 0.5 on it
    (faces 2..13) and a card sealed inside the box (face 14), and wedge UVs: the ground over the
    whole texture's lower half (u = (x + 1) / 2, v = (z + 1) / 4), each box side on a square of
    its own in the upper half, the card on a triangle above them."""
    ground = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float)
    box, box_faces = shapes.cube(0.5)
    card = np.array([[-0.15, 0.2, -0.15], [0.15, 0.2, -0.15], [0.0, 0.3, 0.15]])
    vertices = np.concatenate([ground, box + [0.0, 0.25, 0.0], card])
    faces = np.concatenate([[[0, 1, 2], [0, 2, 3]], box_faces + 4, [[12, 13, 14]]])
    uvs = np.zeros((len(faces), 3, 2))
    corners = vertices[faces[:2]]
    uvs[:2] = np.stack([(corners[..., 0] + 1) / 2, (corners[..., 2] + 1) / 4], axis=-1)
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * 0.14
    for side in range(6):
        origin = np.array([0.02 + 0.16 * side, 0.6])
        quad = square + origin
        uvs[2 + 2 * side] = quad[[0, 1, 2]]
        uvs[3 + 2 * side] = quad[[0, 2, 3]]
    uvs[14] = [[0.02, 0.8], [0.16, 0.8], [0.09, 0.94]]
    return vertices, faces, uvs


@pytest.mark.parametrize("options, words", [
    (dict(size=0), "size"), (dict(size=100000), "size"), (dict(size=(0, 8)), "size"),
    (dict(size=2.5), "size"), (dict(size=True), "size"), (dict(size="big"), "size"),
    (dict(padding=-1), "padding"), (dict(padding=1.5), "padding"), (dict(uv="old"), "uv"),
    (dict(strict="yes"), "strict"),
    (dict(uvs=np.full((2, 3, 2), np.nan)), "NaN"), (dict(uvs=np.full((2, 3, 2), 1.5)), "[0, 1]"),
    (dict(uvs=np.zeros((2, 3))), "shape"), (dict(uvs=np.full((2, 3, 2), "a")), "real"),
    (dict(viewpoints=13), "viewpoints"), (dict(viewpoints=13, uvs=None), "viewpoints"),
    (dict(tone="loud", uv="new"), "tone"), (dict(resolution=(0, 5), uv="new"), "resolution"),
    (dict(measure="vis", uv="new"), "measure"),
])
def test_bad_input_is_one_clear_value_error(options, words, monkeypatch):
    """Each bad option is one ValueError line naming it; the view and tone options are
    checked before xatlas would run (a stand-in that fails the test if it is called)."""
    monkeypatch.setattr(bake_module, "new_uvs", lambda *args: pytest.fail("unwrapped first"))
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    options = {"uvs": vertices[faces][..., :2], **options}
    with pytest.raises(ValueError) as error:
        vbao_mesh.bake(vertices, faces, **{**FAST, **options})
    assert words in str(error.value) and "\n" not in str(error.value)


def test_a_point_cloud_is_refused():
    with pytest.raises(ValueError, match="point cloud"):
        vbao_mesh.bake(np.zeros((5, 3)), np.zeros((0, 3), int), uvs=np.zeros((0, 3, 2)))


def test_the_input_uvs_are_kept_exactly_wedge_or_vertex():
    vertices, faces = shapes.planar_grid(4)
    vertex_uvs = vertices[:, :2] + 0.5
    wedge = square_uvs(vertices, faces)
    for given in (wedge, vertex_uvs):
        baked = vbao_mesh.bake(vertices, faces, uvs=given, size=32, **FAST)
        assert baked.uvs.dtype == np.float64
        np.testing.assert_array_equal(baked.uvs, wedge)
    assert baked.texture.shape == baked.covered.shape == baked.pmi.shape == (32, 32)
    assert baked.covered.all() and baked.overlap_share == 0.0


def brute_force_owner(uvs: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Owner (lowest face) and claim count of each texel centre, one texel at a time, by
    float64 barycentric signs; NaN owner where a centre lies within 1e-9 of a triangle's edge
    (the fixed-point rule decides those)."""
    width, height = size
    owner = np.full((height, width), -1.0)
    claims = np.zeros((height, width), int)
    for j in range(height):
        for i in range(width):
            point = np.array([(i + 0.5) / width, (j + 0.5) / height])
            a, b, c = uvs[:, 0], uvs[:, 1], uvs[:, 2]

            def cross(p, q, r):
                return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                        - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
            area = cross(a, b, c)
            signs = np.stack([cross(b, c, point), cross(c, a, point), cross(a, b, point)]) \
                * np.sign(area)
            if (np.abs(signs) < 1e-9).any(axis=0)[area != 0].any():
                owner[j, i] = np.nan
                continue
            inside = (signs > 0).all(axis=0) & (area != 0)
            claims[j, i] = inside.sum()
            owner[j, i] = np.flatnonzero(inside)[0] if inside.any() else -1
    return owner, claims


def test_the_texel_map_equals_a_brute_force_reference_and_finds_overlaps():
    """Random UV triangles, mirrored ones among them, overlapping each other: each texel's
    owner is the lowest face whose UV triangle holds its centre, its claims how many do, and
    the overlap share is the share of covered texels claimed twice or more."""
    rng = np.random.default_rng(8)
    uvs = rng.uniform(0.05, 0.95, (25, 3, 2))
    size = (37, 29)
    texels = uv.TexelMap.of(uvs, size)
    owner, claims = brute_force_owner(uvs, size)
    decided = np.isfinite(owner)
    assert decided.mean() > 0.99
    np.testing.assert_array_equal(texels.owner[decided], owner[decided])
    np.testing.assert_array_equal(texels.claims[decided], claims[decided])
    assert 0 < texels.overlap_share == pytest.approx((texels.claims > 1).sum()
                                                     / texels.covered.sum())


def test_uv_triangles_that_share_edges_claim_no_texel_twice():
    """A grid of 2 n^2 jittered triangles over the whole square, at sizes whose texel centres
    fall on its edges: every centre belongs to exactly one triangle."""
    vertices, faces = shapes.planar_grid(6, jitter=0.0)
    for size in ((12, 12), (24, 36), (7, 5)):
        texels = uv.TexelMap.of(square_uvs(vertices, faces), size)
        assert (texels.claims == 1).all(), size


def test_overlapping_uvs_warn_with_their_share_and_strict_refuses_them():
    """Two sides of a box mapped onto one square: the share warned is the share of covered
    texels held twice, the lowest face wins (the texels carry its surface's PMI), and
    strict=True refuses the UVs in one line."""
    vertices, faces, uvs = ground_and_box()
    uvs[4:6] = uvs[2:4]                       # side 1 onto side 0's square
    with pytest.warns(UserWarning, match=r"\d+ texels, [\d.]+ % of the covered ones"):
        baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, **FAST)
    texels = uv.TexelMap.of(uvs, (64, 64))
    assert baked.overlap_share == pytest.approx((texels.claims > 1).sum() / texels.covered.sum())
    assert set(np.unique(texels.owner[texels.claims > 1])) <= {2, 3}
    with pytest.raises(ValueError, match="strict") as error:
        vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, strict=True, **FAST)
    assert "\n" not in str(error.value)


def test_texels_share_the_faces_scale_and_the_face_result_is_computes():
    vertices, faces, uvs = ground_and_box()
    baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=48, **FAST)
    plain = vbao_mesh.compute(vertices, faces, **FAST)
    np.testing.assert_array_equal(baked.result.ao_face, plain.ao_face)
    np.testing.assert_array_equal(baked.result.pmi, plain.pmi)
    covered = baked.covered
    tone = fitted_tone(plain.pmi, plain.clip, plain.tone)
    np.testing.assert_array_equal(baked.texture[covered], tone.occlusion(baked.pmi[covered]))
    unseen = covered & np.isnan(baked.pmi)
    assert baked.unseen_texels == unseen.sum() > 0      # the card sealed in the box
    assert (baked.texture[unseen] == 0).all()


def test_the_default_views_are_computes_orthographic_ones():
    """The bake takes compute's default projection, orthographic (conventions §2): its texture
    and face result are those of orthographic=True; the paper's perspective is one option away
    and bakes another texture."""
    vertices, faces, uvs = ground_and_box()
    default, orthographic, perspective = (
        vbao_mesh.bake(vertices, faces, uvs=uvs, size=32, **FAST, **projection)
        for projection in ({}, dict(orthographic=True), dict(orthographic=False)))
    assert default.result.orthographic and not perspective.result.orthographic
    np.testing.assert_array_equal(default.texture, orthographic.texture)
    np.testing.assert_array_equal(default.result.ao_face, orthographic.result.ao_face)
    assert np.abs(default.texture - perspective.texture).max() > 0.05


def test_a_contact_shadow_falls_inside_a_large_face():
    """Detail vertex AO cannot hold: on a ground of two triangles the texels next to the box
    have more PMI and are darker than those far from it, where the ground's four corner
    vertices all get the same AO (so any interpolation of them is flat)."""
    vertices, faces, uvs = ground_and_box()
    baked = vbao_mesh.bake(vertices, faces, uvs=uvs, size=64, viewpoints=42,
                           resolution=(128, 96))
    image, pmi = baked.texture[::-1], baked.pmi[::-1]     # rows from the bottom: v up
    u = (np.arange(64) + 0.5) / 64
    x, z = np.meshgrid(2 * u - 1, 4 * u - 1)              # the ground: the lower half
    ring = np.maximum(np.abs(x), np.abs(z))                # the box spans ring < 0.25
    near = (ring > 0.3) & (ring < 0.35) & (z < 1)
    far = (ring > 0.8) & (ring < 0.95) & (z < 1)
    assert pmi[near].mean() > pmi[far].mean() + 0.08       # bits
    assert image[near].mean() < image[far].mean() - 0.02
    corners = baked.result.ao_vertex(smooth=0)[:4]
    assert np.ptp(corners) < 1e-6


def test_gutters_within_padding_take_their_nearest_covered_texel_and_the_rest_are_no_black():
    """Two charts of constant values: a gutter texel within the padding has its nearest
    covered texel's value (brute force over the covered texels), every other gutter texel a
    mean of the charts' values (pull-push), never 0; and a 2 x 2 mip of the filled texture
    holds no value below the charts' least."""
    covered = np.zeros((40, 48), bool)
    covered[5:15, 4:20] = True
    covered[22:36, 30:44] = True
    values = np.where(np.arange(48)[None, :] < 25, 0.3, 0.8) * covered
    result = gutters.filled(values, covered, 4)
    np.testing.assert_array_equal(result[covered], values[covered])
    ys, xs = np.nonzero(covered)
    for y, x in zip(*np.nonzero(~covered)):
        distance = np.hypot(ys - y, xs - x)
        if distance.min() <= 4:
            nearest = distance == distance.min()
            assert result[y, x] in set(values[ys[nearest], xs[nearest]])
        else:
            assert 0.3 - 1e-12 <= result[y, x] <= 0.8 + 1e-12
    mip = result.reshape(20, 2, 24, 2).mean(axis=(1, 3))
    assert mip.min() >= 0.3 - 1e-12


def test_pull_push_keeps_known_texels_and_fills_any_shape():
    rng = np.random.default_rng(2)
    for shape in ((1, 1), (7, 3), (33, 17)):
        known = rng.random(shape) < 0.2
        known.flat[0] = True
        values = rng.uniform(0.5, 1.0, shape)
        filled = gutters.pull_push(values, known)
        np.testing.assert_array_equal(filled[known], values[known])
        assert (filled >= 0.5).all() and (filled <= 1.0).all()


def test_new_uvs_cover_every_face_without_overlap_and_keep_charts_apart():
    """xatlas's UVs (uv="new") lie in [0, 1], give every face an area, hold no texel twice,
    and leave at least 2 texels of gutter between charts at the bake's size; the bake reports
    the unwrap's elapsed seconds and the views through its progress."""
    vertices, faces = shapes.icosphere(2)
    calls = []
    baked = vbao_mesh.bake(vertices, faces, size=96, padding=2, uv="new",
                           progress=lambda *step: calls.append(step), **FAST)
    assert baked.uvs.shape == (len(faces), 3, 2)
    assert (baked.uvs >= 0).all() and (baked.uvs <= 1).all()
    area = np.abs(uv._cross(baked.uvs[:, 1] - baked.uvs[:, 0], baked.uvs[:, 2] - baked.uvs[:, 0]))
    assert (area > 0).all() and baked.overlap_share == 0
    steps = [step for step, *_ in calls]
    assert steps[0] == "unwrapping" and steps[-1] == "views"
    assert calls[-1][1:] == (12, 12)
    assert all(0 <= done <= total for step, done, total in calls if step == "unwrapping")
    assert_charts_apart(faces, baked.uvs, (96, 96), 2)


def test_a_bilinear_sample_next_to_a_covered_texel_never_reads_black_or_a_foreign_chart():
    """On xatlas's UVs, every gutter texel beside a covered texel (8-neighbours, what
    bilinear filtering reads) holds a value of that texel's own chart."""
    vertices, faces = shapes.icosphere(2)
    baked = vbao_mesh.bake(vertices, faces, size=96, padding=4, uv="new", **FAST)
    texels = uv.TexelMap.of(baked.uvs, (96, 96))
    chart = np.where(texels.covered, uv.charts(faces, baked.uvs)[texels.owner], -1)[::-1]
    texture = baked.texture
    framed = np.pad(chart, 1, constant_values=-1)
    checked = 0
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            neighbour = framed[1 + dy:97 + dy, 1 + dx:97 + dx]
            for y, x in zip(*np.nonzero((chart < 0) & (neighbour >= 0))):  # gutter by chart
                own = texture[chart == neighbour[y, x]]
                assert texture[y, x] in set(own), (y, x)
                assert texture[y, x] > 0 or own.min() == 0
                checked += 1
    assert checked > 100


def seam_samples(texture: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear samples of an (H, W) texture (row 0 the top) at UV points (n, 2)."""
    height, width = texture.shape
    x = points[:, 0] * width - 0.5
    y = (1 - points[:, 1]) * height - 0.5
    return scipy.ndimage.map_coordinates(texture, [y, x], order=1, mode="nearest")


def test_both_sides_of_a_uv_seam_agree():
    """A ground of 2 n^2 triangles cut along x = 0.1 into two charts laid apart in the
    texture, a box standing 0.05 beside the cut so that its contact shadow runs along it:
    sampled bilinearly along the cut, each chart's side gives what the other's does (both
    evaluate the same surface points, to within a texel: 0.02 apart on average, and never
    further apart than the covered texels within two texels of the point on either side);
    without the gutter fill the same samples read the black gutter."""
    vertices, faces = shapes.planar_grid(10, jitter=0.0)
    vertices = vertices[:, [0, 2, 1]] * 2                       # a ground in y = 0, side 2
    box, box_faces = shapes.cube(0.5)
    mesh_vertices = np.concatenate([vertices, box + [0.4, 0.25, 0.0]])
    mesh_faces = np.concatenate([faces, box_faces + len(vertices)])
    left = vertices[faces][:, :, 0].mean(axis=1) < 0.1
    ground = np.stack([(vertices[faces][..., 0] + 1) / 2, (vertices[faces][..., 2] + 1) / 2], -1)

    def left_chart(points):
        return points * [0.5, 0.45]

    def right_chart(points):
        return (points - [0.55, 0]) * [0.5, 0.45] + [0.45, 0.5]
    uvs = np.full((len(mesh_faces), 3, 2), 0.99)                 # the box: no texel
    uvs[len(faces):, 1, 0] = uvs[len(faces):, 2, 1] = 0.995
    uvs[:len(faces)] = np.where(left[:, None, None], left_chart(ground), right_chart(ground))
    baked = vbao_mesh.bake(mesh_vertices, mesh_faces, uvs=uvs, size=128, viewpoints=42,
                           resolution=(128, 96))
    z = np.linspace(-0.9, 0.9, 60)
    on_cut = np.stack([np.full_like(z, (0.1 + 1) / 2), (z + 1) / 2], axis=1)
    a = seam_samples(baked.texture, left_chart(on_cut))
    b = seam_samples(baked.texture, right_chart(on_cut))
    assert np.ptp(a) > 0.1                          # the shadow runs along the cut
    low, high = covered_range(baked, left_chart(on_cut), right_chart(on_cut))
    assert (np.abs(a - b) <= high - low + 1e-12).all() and ((a >= low) & (b >= low)).all()
    assert np.abs(a - b).mean() < 0.02
    bare = np.where(baked.covered, baked.texture, 0.0)
    unfilled = np.stack([seam_samples(bare, left_chart(on_cut)),
                         seam_samples(bare, right_chart(on_cut))])
    assert (unfilled < low - 0.2).any(axis=0).mean() > 0.5


def covered_range(baked, *sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample point (n,): the least and greatest value of the covered texels within two
    texels of it, on any of the `sides` (UV points (n, 2) each): what bilinear samples of a
    well-filled texture there lie between."""
    height, width = baked.texture.shape
    low, high = np.full(len(sides[0]), np.inf), np.full(len(sides[0]), -np.inf)
    for points in sides:
        for k, (u, v) in enumerate(points):
            i, j = int(u * width), int((1 - v) * height)
            window = (slice(max(j - 2, 0), j + 3), slice(max(i - 2, 0), i + 3))
            values = baked.texture[window][baked.covered[window]]
            low[k], high[k] = min(low[k], values.min()), max(high[k], values.max())
    return low, high


def sleeping_child(tmp_path, seconds=60) -> str:
    """A stand-in for xatlas's process that writes its pid and sleeps."""
    script = tmp_path / "sleeper.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys, time
        open({str(tmp_path / 'pid')!r}, "w").write(str(os.getpid()))
        time.sleep({seconds})
    """))
    return str(script)


def gone(tmp_path) -> bool:
    """The stand-in's process is no more (killed and reaped)."""
    for _ in range(50):
        if (tmp_path / "pid").exists() and (tmp_path / "pid").read_text():
            break
        time.sleep(0.05)
    pid = int((tmp_path / "pid").read_text())
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_xatlas_past_its_time_bound_ends_in_one_line_and_its_process_is_killed(tmp_path,
                                                                              monkeypatch):
    monkeypatch.setattr(unwrap, "CHILD", sleeping_child(tmp_path))
    monkeypatch.setenv(unwrap.UNWRAP_VARIABLE, "0.5")
    vertices, faces = shapes.cube()
    start = time.monotonic()
    with pytest.raises(ValueError, match="VBAO_UNWRAP_SECONDS") as error:
        unwrap.new_uvs(vertices, faces, (64, 64), 2)
    assert time.monotonic() - start < 5 and "\n" not in str(error.value)
    assert gone(tmp_path)


def test_an_interrupt_while_xatlas_runs_kills_its_process_at_once(tmp_path, monkeypatch):
    monkeypatch.setattr(unwrap, "CHILD", sleeping_child(tmp_path))
    seen = []

    def interrupt(step, done, total):
        seen.append(done)
        if done > 0.3:
            raise KeyboardInterrupt
    vertices, faces = shapes.cube()
    with pytest.raises(KeyboardInterrupt):
        unwrap.new_uvs(vertices, faces, (64, 64), 2, interrupt)
    assert gone(tmp_path) and seen == sorted(seen)


@pytest.mark.parametrize("text", ["abc", "-1", "0", "nan"])
def test_a_bad_time_bound_names_its_variable(monkeypatch, text):
    monkeypatch.setenv(unwrap.UNWRAP_VARIABLE, text)
    vertices, faces = shapes.cube()
    with pytest.raises(ValueError, match="VBAO_UNWRAP_SECONDS"):
        unwrap.new_uvs(vertices, faces, (64, 64), 2)


def test_xatlas_process_ends_at_once_when_its_parent_is_killed(tmp_path):
    """The real child, mid-unwrap of a mesh that takes it seconds, ends within a second and a
    half of its parent's death by SIGKILL (a parent that cannot clean up): the kernel ends it
    (PR_SET_PDEATHSIG), as xatlas holds Python's lock and no thread of the child could."""
    import signal
    import subprocess
    vertices, faces = shapes.icosphere(5)
    np.save(tmp_path / "vertices.npy", vertices)
    np.save(tmp_path / "faces.npy", faces)
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import os, subprocess, sys, time
        import numpy as np
        vertices = np.load({str(tmp_path / 'vertices.npy')!r})
        faces = np.load({str(tmp_path / 'faces.npy')!r})
        child = subprocess.Popen([sys.executable, {str(unwrap.CHILD)!r}],
                                 stdin=subprocess.PIPE, stdout=subprocess.DEVNULL)
        header = np.array([len(vertices), len(faces), 2048, 2048, 2, os.getpid()], "<i8")
        child.stdin.write(header.tobytes() + vertices.astype("<f4").tobytes()
                          + faces.astype("<u4").tobytes() + bytes(len(faces)))
        child.stdin.flush()
        print(child.pid, flush=True)
        time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    pid = int(parent.stdout.readline())
    time.sleep(1.0)
    os.kill(pid, 0)                          # the child still unwraps
    killed = time.monotonic()
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    parent.stdout.close()
    while time.monotonic() - killed < 5:
        try:
            os.kill(pid, 0)                  # (an orphan is reaped by init, or lingers as a
        except ProcessLookupError:           # zombie of the subreaper: read its state)
            break
        if Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z":
            break
        time.sleep(0.05)
    assert time.monotonic() - killed < 1.5


def decimated_dragon(target: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    """The bundled dragon decimated by pymeshlab's quadric edge collapse to `target` faces."""
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(default_mesh_path()))
    meshset.meshing_decimation_quadric_edge_collapse(targetfacenum=target)
    mesh = meshset.current_mesh()
    return mesh.vertex_matrix(), mesh.face_matrix()


def assert_charts_apart(faces: np.ndarray, uvs: np.ndarray, size: tuple[int, int],
                        gap: int) -> None:
    """Every two charts of `uvs` lie more than `gap` texel steps apart at `size`: at least
    `gap` gutter texels between them (SPEC §7)."""
    texels = uv.TexelMap.of(uvs, size)
    chart = np.where(texels.covered, uv.charts(faces, uvs)[texels.owner], -1)
    for c in np.unique(chart[chart >= 0]):
        distance = scipy.ndimage.distance_transform_edt(chart != c)
        others = (chart >= 0) & (chart != c)
        assert distance[others].min() > gap, c


def test_new_uvs_of_the_decimated_dragon_hold_no_texel_twice_and_strict_takes_them():
    """xatlas folds one of its charts over itself on the bundled dragon decimated to 1,000
    faces at 256 x 256 (faces 118 and 996 both hold texel (77, 100)); uv="new" cuts the faces
    that share a texel into charts of their own and packs the charts again, so the bake holds no
    texel twice, warns of nothing and strict=True takes it. The UVs lie in [0, 1], every face
    keeps a UV area near its share of the surface (xatlas's one texel density, within its
    charts' stretch), and the charts stay more than 2 texels apart."""
    vertices, faces = decimated_dragon()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        baked = vbao_mesh.bake(vertices, faces, size=256, padding=2, uv="new", strict=True,
                               **FAST)
    assert baked.overlap_share == 0
    assert (baked.uvs >= 0).all() and (baked.uvs <= 1).all()
    corners = vertices[faces]
    surface = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                      corners[:, 2] - corners[:, 0]), axis=1)
    area = np.abs(uv._cross(baked.uvs[:, 1] - baked.uvs[:, 0], baked.uvs[:, 2] - baked.uvs[:, 0]))
    solid = surface > 0                                    # faces of some area
    share = (area / area[solid].sum()) / (surface / surface[solid].sum())
    assert solid.sum() > 990 and 0.2 < share[solid].min() and share[solid].max() < 5
    assert_charts_apart(faces, baked.uvs, (256, 256), bake_module.CHART_GAP)


def test_overlaps_left_after_the_last_unwrap_are_named_as_xatlass_not_the_meshs_uvs(
        monkeypatch):
    """With one xatlas run allowed (no repack), the fold of the dragon's chart stays: the
    bake warns with its share, and the warning says the UVs are xatlas's, where the user gave
    none."""
    monkeypatch.setattr(unwrap, "UNWRAP_ROUNDS", 1)
    vertices, faces = decimated_dragon()
    with pytest.warns(UserWarning, match=r"\d+ texels, [\d.]+ % of the covered ones, lie in "
                                         r"two or more of xatlas's UV triangles"):
        baked = vbao_mesh.bake(vertices, faces, size=256, padding=2, **FAST)
    assert baked.overlap_share > 0


def folding_child(tmp_path, later: str) -> str:
    """A stand-in for xatlas's process that puts every face on one UV triangle (all overlap)
    on its first run, and on a later run (some face cut) writes its pid and runs `later`
    (Python: sleep, or fail)."""
    script = tmp_path / "folder.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys, time
        import numpy as np
        data = sys.stdin.buffer.read()
        n_vertices, n_faces = (int(n) for n in np.frombuffer(data[:16], "<i8"))
        mask = 48 + 12 * n_vertices + 12 * n_faces
        if np.frombuffer(data[mask:mask + n_faces], "u1").any():
            open({str(tmp_path / 'pid')!r}, "w").write(str(os.getpid()))
            {later}
        uvs = np.tile([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]], (n_faces, 1, 1))
        sys.stdout.buffer.write(uvs.astype("<f8").tobytes() + np.zeros(4, "<i8").tobytes())
    """))
    return str(script)


@pytest.mark.parametrize("later", ["time.sleep(60)", "sys.exit('xatlas failed')"])
def test_a_repack_past_the_time_bound_or_failed_keeps_the_uvs_of_the_run_before(
        tmp_path, monkeypatch, later):
    """The bound covers every xatlas run together: a later run still going at the bound is
    killed, and the UVs of the run before stand, their overlaps for the bake to report; so
    they do where a later run fails. (The bound leaves the first run, a fresh Python that
    imports numpy, seconds to end on a loaded machine: the later run must start.)"""
    bound = 4.0 if "sleep" in later else 60.0
    monkeypatch.setattr(unwrap, "CHILD", folding_child(tmp_path, later))
    monkeypatch.setenv(unwrap.UNWRAP_VARIABLE, str(bound))
    vertices, faces = shapes.cube()
    start = time.monotonic()
    uvs, _ = unwrap.new_uvs(vertices, faces, (64, 64), 2)
    assert time.monotonic() - start < bound + 3.5
    np.testing.assert_array_equal(uvs, np.tile([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]],
                                               (len(faces), 1, 1)))
    assert gone(tmp_path)


def test_warnings_name_no_overlap_for_clean_uvs():
    vertices, faces = shapes.planar_grid(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vbao_mesh.bake(vertices, faces, uvs=square_uvs(vertices, faces), size=16, **FAST)


def test_the_bake_and_baked_tables_are_the_signature_and_the_fields():
    """docs/api.md lists bake's parameters with their defaults (compute's, for the view and
    tone options) and Baked's fields, each named in the docstrings."""
    import dataclasses
    import inspect

    from test_docs import table, words_of
    parameters = inspect.signature(vbao_mesh.bake).parameters
    assert [(row[0].strip("`"), row[1]) for row in table("api.md", "## bake")] == [
        (name, "" if p.default is inspect.Parameter.empty else f"`{p.default!r}`")
        for name, p in parameters.items()]
    assert set(parameters) <= words_of(vbao_mesh.bake.__doc__)
    compute = inspect.signature(vbao_mesh.compute).parameters
    for name in ("viewpoints", "resolution", "distance", "orthographic", "clip", "tone",
                 "subpixel"):
        assert parameters[name].default == compute[name].default
    fields = [field.name for field in dataclasses.fields(vbao_mesh.Baked)]
    assert [row[0].strip("`") for row in table("api.md", "## Baked")] == fields
    assert set(fields) <= words_of(vbao_mesh.Baked.__doc__)
