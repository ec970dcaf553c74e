"""SPEC §7, the texel channel: surface points tested against the face channel's own views, in
the pass that counts them, with the face channel's p(V) (docs/conventions.md §8)."""
from __future__ import annotations

import numpy as np
import pytest

import reference
import shapes
import texel_reference
from conftest import PLATFORMS
from vbao_mesh.engine import api, raster
from vbao_mesh.engine.api import compute, compute_with_texels
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.sphere import viewpoint_directions
from vbao_mesh.engine.texels import TexelPass, unit_normals


INSIDE = 16  # the face sealed inside the box


def box_on_ground() -> tuple[np.ndarray, np.ndarray]:
    """A ground square of side 2 in y = 0 (faces 0 and 1) with a closed box of edge 0.6 standing
    on it off centre (faces 2..13, its +y side 8 and 9), a card leaning over the ground (faces
    14, 15) and a small card sealed inside the box (face 16, INSIDE)."""
    ground = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float)
    box, box_faces = shapes.cube(0.6)
    box = box + [0.25, 0.3, -0.1]
    card = np.array([[-0.9, 0.05, 0.3], [-0.2, 0.05, 0.5], [-0.2, 0.6, 0.8], [-0.9, 0.6, 0.6]])
    inside = np.array([[0.1, 0.3, -0.3], [0.45, 0.3, -0.3], [0.3, 0.35, 0.1]])
    vertices = np.concatenate([ground, box, card, inside])
    faces = np.concatenate([[[0, 2, 1], [0, 3, 2]], box_faces + 4, [[12, 13, 14], [12, 14, 15]],
                            [[16, 17, 18]]])
    return vertices, faces


def random_texels(faces, n, seed=4, on=None):
    """n texels on random faces (of `on`, default all) at random barycentrics: faces (n,) and
    barycentrics (n, 3)."""
    rng = np.random.default_rng(seed)
    chosen = rng.choice(np.arange(len(faces)) if on is None else np.asarray(on), n)
    weights = rng.dirichlet([1.0, 1.0, 1.0], n)
    return chosen, weights


def points_of(vertices, faces, texel_faces, barycentrics):
    return np.einsum("tk,tkc->tc", barycentrics, vertices[faces[texel_faces]])


def texel_run(vertices, faces, texel_faces, barycentrics, **options):
    texels = TexelPass(vertices, faces, points_of(vertices, faces, texel_faces, barycentrics),
                       texel_faces)
    result, channel = compute_with_texels(vertices, faces, texels, **options)
    return result, channel, texels


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("resolution", [(48, 40), (32, 48)], ids=["landscape", "portrait"])
def test_texel_sums_equal_the_slow_reference_texel_by_texel(device, orthographic, resolution):
    """Every texel's two sums (sum_v t(v) g and sum_v t(v) g (log2 g - log2 a_v) over the views
    that see it) and, under measure="visibility", its four formula (8) sums (sum_v |d| vis_v(t)
    and sum_v |d| on either side of its normal, d = n_t . e_v, e_v towards the eye from x_t)
    equal the reference's, which casts its own ray through each texel's pixel centre against
    the plane of the texel's face and reads the exact depth the reference rasteriser resolved
    there; only texels with a decision within 1e-9 of the tolerance's edge (none expected) are
    left out. The texels' visibility takes the side its face's open side is on. In a portrait
    image the bounding sphere overflows the sides, so some texels fall outside some views."""
    vertices, faces = box_on_ground()
    texel_faces, barycentrics = random_texels(faces, 240)
    result, channel, texels = texel_run(vertices, faces, texel_faces, barycentrics,
                                        viewpoints=12, resolution=resolution,
                                        orthographic=orthographic, device=device,
                                        measure="visibility")
    a_v = result.a_v
    terms = np.stack([(a_v > 0) * 1.0, np.log2(np.where(a_v > 0, a_v, 1.0))], axis=1)
    u, w, margin, sides = texel_reference.texel_terms(vertices, faces, texel_faces, barycentrics,
                                                      result.cameras(), terms)
    decided = margin > 1e-9
    assert decided.mean() > 0.99
    seen = u > 0
    assert seen[texel_faces != INSIDE].all() and not seen[texel_faces == INSIDE].any()
    np.testing.assert_allclose(texels.sums[decided, 0], u[decided], rtol=1e-9, atol=0)
    np.testing.assert_allclose(texels.sums[decided, 1], w[decided], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(channel.seen[decided], seen[decided])
    np.testing.assert_allclose(texels.visibility_sums[decided], sides[decided], rtol=1e-9,
                               atol=1e-12)
    assert (sides[:, 1] > 0).all() and (sides[:, 3] > 0).all()   # views on both sides
    # the open side is the face's: the ground's and the card's upper side, the box's outside
    normal_side = face_open_sides(vertices, faces, result)[texel_faces]
    chosen = np.where(normal_side[:, None], sides[:, :2], sides[:, 2:])
    expected = np.divide(chosen[:, 0], chosen[:, 1], out=np.zeros(len(u)),
                         where=chosen[:, 1] > 0)
    np.testing.assert_allclose(channel.visibility[decided], expected[decided], rtol=1e-9,
                               atol=1e-12)
    assert (channel.visibility[texel_faces == INSIDE] == 0).all()


def face_open_sides(vertices, faces, result) -> np.ndarray:
    """(F,) bool, True where the normal's side of the face is open (its sum of counts over
    the views on that side is at least the other side's), from the result's kept counts."""
    centroids = vertices[faces].mean(axis=1)
    toward = result.eyes[:, None, :] - centroids[None]
    if result.orthographic:
        toward = np.broadcast_to(result.viewpoints[:, None, :], toward.shape)
    facing = np.einsum("vfc,fc->vf", toward, unit_normals(vertices, faces))
    counts = result.counts().toarray()
    return (counts * (facing > 0)).sum(axis=0) >= (counts * (facing < 0)).sum(axis=0)


def test_the_pmi_sums_are_the_same_bits_whichever_measure_and_pmi_adds_no_visibility():
    """The kernel that adds formula (8)'s sums too leaves U and W as the PMI kernel makes
    them, bit for bit (so the reference test above covers both), and the PMI map's run
    computes no texel visibility."""
    vertices, faces = box_on_ground()
    texel_faces, barycentrics = random_texels(faces, 100)
    options = dict(viewpoints=42, resolution=(40, 32))
    _, pmi, plain = texel_run(vertices, faces, texel_faces, barycentrics, **options)
    _, visible, both = texel_run(vertices, faces, texel_faces, barycentrics, **options,
                                 measure="visibility")
    assert both.sums.tobytes() == plain.sums.tobytes()
    assert pmi.pmi.tobytes() == visible.pmi.tobytes()
    assert pmi.visibility is None and plain.visibility_sums is None
    assert visible.visibility.shape == (100,)


def test_the_exported_keys_equal_the_reference_keys_pixel_for_pixel():
    """The keys the rasteriser exports beside its counts (what the texel kernel reads) are the
    reference rasteriser's (depth, face) keys, background all ones, at a width of partial
    tiles, in both projections."""
    vertices, faces = box_on_ground()
    for orthographic in (False, True):
        centre, radius = bounding_sphere(vertices, faces)
        cameras = Cameras.around(centre, radius, viewpoint_directions(12)[:5], 3.0, (33, 21),
                                 orthographic)
        rasteriser = raster.Rasteriser(vertices, faces.astype(np.uint32), cameras)
        keys = np.concatenate([k for _, k in rasteriser.batches(with_keys=True)])
        for view in range(5):
            np.testing.assert_array_equal(
                keys[view], reference.rasterise(vertices, faces, cameras, view)[0])


def test_the_face_result_is_computes_bit_for_bit_and_the_views_are_drawn_once(monkeypatch):
    """With texels the face channel and map are compute's, bit for bit, and every view is
    rasterised once (the texels read the keys of the pass that counts)."""
    vertices, faces = shapes.icosphere(2)
    texel_faces, barycentrics = random_texels(faces, 50)
    options = dict(viewpoints=42, resolution=(64, 48), keep_counts=None)
    plain = compute(vertices, faces, **options)
    launched = []
    launch = raster.Rasteriser._launch

    def counting(self, buffers, table, rows, **kwargs):
        launched.append(len(table))
        return launch(self, buffers, table, rows, **kwargs)
    monkeypatch.setattr(raster.Rasteriser, "_launch", counting)
    options.pop("keep_counts")
    result, channel, _ = texel_run(vertices, faces, texel_faces, barycentrics, **options)
    assert sum(launched) == 42
    for name in ("pmi", "p_v", "a_v", "vmi", "pmi_v", "ao_face"):
        np.testing.assert_array_equal(getattr(result, name), getattr(plain, name))
    assert channel.seen.all()


def test_texel_sums_are_the_same_bits_however_the_views_are_batched_kept_or_streamed(
        monkeypatch):
    """Each texel adds its views in view order, batch after batch, under either measure; the
    texels read the first pass's keys, so streaming the counts changes nothing."""
    vertices, faces = box_on_ground()
    texel_faces, barycentrics = random_texels(faces, 100)
    options = dict(viewpoints=42, resolution=(40, 32), measure="visibility")
    _, whole_channel, whole = texel_run(vertices, faces, texel_faces, barycentrics, **options)
    monkeypatch.setattr(raster, "MAX_BATCH", 3)
    _, batched_channel, batched = texel_run(vertices, faces, texel_faces, barycentrics,
                                            **options)
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)   # streams after the first batch
    result, streamed_channel, streamed = texel_run(vertices, faces, texel_faces, barycentrics,
                                                   **options)
    assert result.pixel_counts is None
    for texels in (batched, streamed):
        np.testing.assert_array_equal(texels.sums, whole.sums)
        assert texels.visibility_sums.tobytes() == whole.visibility_sums.tobytes()
    for channel in (batched_channel, streamed_channel):
        assert channel.visibility.tobytes() == whole_channel.visibility.tobytes()


def test_texels_of_an_unoccluded_face_share_its_pmi_where_g_is_constant_over_it():
    """Orthographic views see every point of a convex box's side alike: g_v is the same over
    the side, so each texel's p(v|t) is the side's p(v|o) up to the side's pixel counting
    (a(v, o) = its area times g_v, to within its outline's pixels). Texel PMI equals the
    PMI of channel counts made from the side's area times g (exactly), and the faces' PMI to
    within 0.01 bits at 256 x 256. (Texels within a pixel's footprint of a crease also count
    the views that see the other side of it, as the tolerance says: these stay 0.03 units, five
    footprints, inside the sides.)"""
    vertices, faces = shapes.cube(1.0)
    texel_faces, barycentrics = random_texels(faces, 400)
    inner = barycentrics.min(axis=1) > 0.05
    texel_faces, barycentrics = texel_faces[inner], barycentrics[inner]
    result, channel, texels = texel_run(vertices, faces, texel_faces, barycentrics,
                                        viewpoints=42, resolution=(256, 256), orthographic=True)
    assert channel.seen.all()
    # every texel of a face has the same PMI, and it is close to the face's own
    spread = [np.ptp(channel.pmi[texel_faces == o]) for o in np.unique(texel_faces)]
    assert max(spread) < 1e-12
    np.testing.assert_allclose(channel.pmi, result.pmi[texel_faces], atol=0.01)
    # from the channel's counts made ideal: a(v, o) = area g_v where the side faces the view
    normals = unit_normals(vertices, faces)
    g = np.abs(result.viewpoints @ normals.T)                      # (V, F), s^2 cancels
    facing = result.counts().toarray() > 0
    ideal = g * facing
    q = result.p_v[:, None] * ideal / result.a_v[:, None]
    posterior = q / q.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(posterior > 0, posterior * np.log2(posterior / result.p_v[:, None]), 0)
    np.testing.assert_allclose(channel.pmi, terms.sum(axis=0)[texel_faces], rtol=1e-9)


def test_texels_inside_a_closed_box_are_unseen_and_those_in_the_open_are_seen():
    """Points on a card sealed inside the box are seen from no view (each is more than a
    pixel's footprint behind the box's walls); points on the open ground far from the box and
    on the box's top are seen."""
    vertices, faces = box_on_ground()
    rng = np.random.default_rng(5)
    hidden = rng.dirichlet([1.0, 1.0, 1.0], 30) @ vertices[faces[INSIDE]]
    far = np.c_[rng.uniform(-0.9, -0.5, 30), np.zeros(30), rng.uniform(-0.9, -0.5, 30)]
    top = np.c_[rng.uniform(0.0, 0.5, 30), np.full(30, 0.6), rng.uniform(-0.35, 0.15, 30)]
    points = np.concatenate([hidden, far, top])
    on = np.repeat(np.array([INSIDE, 0, 8], np.uint32), 30)   # sealed card, ground, box top
    texels = TexelPass(vertices, faces, points, on)
    _, channel = compute_with_texels(vertices, faces, texels, viewpoints=42,
                                     resolution=(96, 72))
    assert not channel.seen[:30].any() and channel.seen[30:].all()
    assert channel.unseen == 30 and np.isnan(channel.pmi[:30]).all()
