"""vbao_mesh.compute: the occlusion map's properties and the errors it raises."""
import numpy as np
import pytest

from formulas import dense_channel
import shapes
import vbao_mesh
from vbao_mesh.engine.occlusion import (DEFAULT_CLIP, DEFAULT_TONE, occlusion_from_pmi,
                                        tied_within_tolerance)

SMALL = dict(viewpoints=42, resolution=(160, 120))


@pytest.fixture(scope="module")
def cube_result():
    return vbao_mesh.compute(*shapes.cube(), viewpoints=162, resolution=(200, 150),
                             orthographic=True)


def test_a_cubes_six_sides_get_equal_pmi(cube_result):
    """The viewpoint sphere shares the cube's axis permutations and reflections."""
    sides = np.kron(np.eye(6), np.ones((2, 1)))  # faces 2s, 2s+1 make side s
    side_channel = vbao_mesh.information_channel(cube_result.counts() @ sides)
    np.testing.assert_allclose(side_channel.pmi, side_channel.pmi.mean(), rtol=2e-3)
    assert side_channel.seen.all()


def test_the_result_has_every_public_array_with_its_shape(cube_result):
    r, faces, views = cube_result, 12, 162
    assert r.viewpoints.shape == r.eyes.shape == (views, 3) and r.target.shape == (3,)
    for name in ("p_v", "vmi", "pmi_v", "a_v"):
        assert getattr(r, name).shape == (views,), name
    for name in ("p_o", "pmi", "seen", "ao_face"):
        assert getattr(r, name).shape == (faces,), name
    assert r.counts().shape == (views, faces) and r.ao_vertex(2).shape == (8,)
    assert r.fovy == pytest.approx(2 * np.arcsin(1 / 3)) and r.mi > 0
    np.testing.assert_allclose(np.linalg.norm(r.eyes - r.target, axis=1), 3 * r.radius)


def two_balls(radius: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """Two equal small icospheres, centred at (0, 0, 1) and (0, 0, -1): from any direction each
    shows the same outline, so only the distance to the eye can tell their counts apart."""
    vertices, faces = shapes.icosphere(2)
    return (np.vstack([vertices * radius + [0, 0, 1], vertices * radius - [0, 0, 1]]),
            np.vstack([faces, faces + len(vertices)]))


def near_and_far_counts(result) -> tuple[np.ndarray, np.ndarray]:
    """Per view from above (0.2 < u_z < 0.9, where the upper ball is the nearer one and the two
    are seen apart), the pixels of the upper ball and of the lower one."""
    above = (result.viewpoints[:, 2] > 0.2) & (result.viewpoints[:, 2] < 0.9)
    counts = result.counts().toarray()[above]
    half = counts.shape[1] // 2
    return counts[:, :half].sum(axis=1), counts[:, half:].sum(axis=1)


@pytest.mark.parametrize("projection", [{}, dict(orthographic=True)])
def test_the_default_views_count_a_face_the_same_at_any_distance_from_the_eye(projection):
    """SPEC §2: the AO map's default views are orthographic (conventions §2), so the nearer of
    two equal balls counts what the farther one does in every view, as the parallel rays of
    AO's integral see them."""
    result = vbao_mesh.compute(*two_balls(), viewpoints=162, resolution=(320, 240), **projection)
    assert result.orthographic
    near, far = near_and_far_counts(result)
    assert far.min() > 500
    np.testing.assert_allclose(near, far, rtol=0.03)


def test_the_papers_perspective_views_are_one_option_away_and_favour_near_faces():
    """orthographic=False: the paper's pinhole eyes at k R (SPEC §2), which see the nearer ball
    larger by the square of the distances' ratio: from 1.24 at u_z = 0.2 to 2.9 at 0.9."""
    result = vbao_mesh.compute(*two_balls(), viewpoints=162, resolution=(320, 240),
                               orthographic=False)
    assert not result.orthographic
    np.testing.assert_allclose(np.linalg.norm(result.eyes - result.target, axis=1),
                               3 * result.radius)
    near, far = near_and_far_counts(result)
    assert (near / far).min() > 1.15 and (near / far).max() > 2.5


def test_pmi_is_invariant_under_translation_and_uniform_scale():
    vertices, faces = shapes.triangle_soup(30, seed=2)
    base = vbao_mesh.compute(vertices, faces, **SMALL)
    exact = vbao_mesh.compute(vertices * 4.0, faces, **SMALL)  # powers of two scale exactly
    np.testing.assert_array_equal(exact.counts().toarray(), base.counts().toarray())
    moved = vbao_mesh.compute(vertices * 3.7 + [120.0, -45.0, 7.5], faces, **SMALL)
    np.testing.assert_allclose(moved.pmi, base.pmi, rtol=2e-3)
    np.testing.assert_allclose(moved.target, base.target * 3.7 + [120.0, -45.0, 7.5])


def test_occlusion_is_pmi_normalised_and_inverted_with_unseen_faces_black():
    """A cube hidden inside a box is seen by no view: its faces get NaN PMI and AO 0."""
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    r = vbao_mesh.compute(np.vstack([outer, inner]), np.vstack([faces, faces + 8]), **SMALL,
                          clip=(0, 100), tone="linear")
    assert r.seen[:12].all() and not r.seen[12:].any() and r.unseen_faces == 12
    assert np.isnan(r.pmi[12:]).all() and (r.ao_face[12:] == 0).all()
    pmi = tied_within_tolerance(r.pmi[:12])  # opposite faces: the same PMI but for rounding
    np.testing.assert_array_equal(r.ao_face[:12], 1 - (pmi - pmi.min()) / (pmi.max() - pmi.min()))


def test_the_result_remembers_its_clip_and_tone_and_reweighting_keeps_or_replaces_them():
    vertices, faces = shapes.triangle_soup(20)
    r = vbao_mesh.compute(vertices, faces, **SMALL, clip=(10, 90), tone="linear")
    assert r.clip == (10.0, 90.0) and r.tone == "linear"
    np.testing.assert_array_equal(r.ao_face, occlusion_from_pmi(r.pmi, (10, 90), "linear"))
    assert r.reweighted(None).clip == (10.0, 90.0) and r.reweighted(None).tone == "linear"
    literal = r.reweighted(None, clip=(0, 100))
    assert literal.clip == (0.0, 100.0) and literal.tone == "linear"
    np.testing.assert_array_equal(literal.ao_face, occlusion_from_pmi(r.pmi, (0, 100), "linear"))
    equalised = r.reweighted(None, tone="equalised")
    assert equalised.clip == (10.0, 90.0) and equalised.tone == "equalised"
    np.testing.assert_array_equal(equalised.ao_face,
                                  occlusion_from_pmi(r.pmi, (10, 90), "equalised"))
    default = vbao_mesh.compute(vertices, faces, **SMALL)
    assert default.clip == DEFAULT_CLIP and default.tone == DEFAULT_TONE
    with pytest.raises(ValueError, match="^tone must be one of 'linear', 'equalised', got 'rank'$"):
        r.reweighted(None, tone="rank")
    with pytest.raises(ValueError, match="tone must be one of"):
        vbao_mesh.compute(vertices, faces, **SMALL, tone=None)


def test_a_concave_corner_is_darker_than_an_open_face():
    """Inside an open box, the floor's corners see fewer views than the rim does."""
    vertices, faces = shapes.cube(2.0)
    open_box = faces[np.r_[0:6, 8:12]]  # drop the +y side
    r = vbao_mesh.compute(vertices, open_box, **SMALL)
    floor = [4, 5]  # the -y side
    walls = [0, 1, 2, 3, 6, 7, 8, 9]
    assert r.pmi[floor].mean() > r.pmi[walls].mean()


def test_degenerate_faces_are_unseen_and_harmless():
    vertices, faces = shapes.cube()
    with_degenerate = np.vstack([faces, [[0, 0, 0], [1, 2, 2]]])
    plain = vbao_mesh.compute(vertices, faces, **SMALL)
    r = vbao_mesh.compute(vertices, with_degenerate, **SMALL)
    np.testing.assert_array_equal(r.pmi[:12], plain.pmi)
    assert not r.seen[12:].any()


@pytest.mark.parametrize("weights", ["equal", "ramp"])
def test_importances_set_p_v_and_the_channel_follows_the_paper_formulas(weights):
    """compute(importance=w) and Result.reweighted(w) both equal formulas (4)-(11) with
    p(v) = w_v / sum w (the formulas computed densely from the counts, see formulas.py)."""
    vertices, faces = shapes.triangle_soup(20)
    w = np.ones(42) if weights == "equal" else np.linspace(0.5, 3.0, 42)
    given = vbao_mesh.compute(vertices, faces, importance=w, **SMALL)
    plain = vbao_mesh.compute(vertices, faces, **SMALL)
    want = dense_channel(plain.counts().toarray().astype(np.float64), w)
    assert (plain.a_v > 0).all()
    np.testing.assert_allclose(want["p_v"], w / w.sum(), rtol=1e-12)
    for result in (given, plain.reweighted(w)):
        np.testing.assert_allclose(result.p_v, want["p_v"], rtol=1e-12)
        np.testing.assert_allclose(result.pmi, want["pmi"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(result.vmi, want["vmi"], rtol=1e-9, atol=1e-12)
    assert np.abs(given.pmi - plain.pmi).max() > 1e-3  # equal weights are not area weights


@pytest.mark.parametrize("vertices, faces, message", [
    (np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "NaN or infinite"),
    (np.array([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "NaN or infinite"),
    (np.eye(3), [[0, 1, 3]], "indices must lie in"),
    (np.eye(3), [[0, -1, 2]], "indices must lie in"),
    (np.eye(3), np.zeros((0, 3), int), "no faces"),
    (np.ones((3, 3)), [[0, 1, 2]], "zero extent"),
    (np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]), [[0, 1, 2]], "zero area"),
    (np.eye(4)[:, :2], [[0, 1, 2]], r"shape \(N, 3\)"),
])
def test_bad_meshes_raise_a_clear_value_error(vertices, faces, message):
    with pytest.raises(ValueError, match=message):
        vbao_mesh.compute(vertices, np.asarray(faces), **SMALL)


@pytest.mark.parametrize("options, message", [
    (dict(viewpoints=100), "one of the counts"),
    (dict(distance=1.0), "distance"),
    (dict(distance=np.nan), "distance"),
    (dict(resolution=(0, 0)), "resolution"),
    (dict(importance=np.ones(5)), "one value per viewpoint"),
    (dict(device="no such device"), "no OpenCL device"),
    (dict(clip=(98, 2)), "clip"),
])
def test_absurd_options_raise_a_clear_value_error(options, message):
    with pytest.raises(ValueError, match=message):
        vbao_mesh.compute(*shapes.cube(), **{**SMALL, **options})


@pytest.mark.parametrize("options, message", [
    (dict(distance="3"), "distance must be a real number"),
    (dict(distance=True), "distance must be a real number"),
    (dict(distance=3 + 0j), "distance must be a real number"),
    (dict(orthographic="no"), "orthographic must be True or False"),
    (dict(orthographic=0), "orthographic must be True or False"),
    (dict(resolution=(160.5, 120)), "whole numbers"),
    (dict(resolution=(True, 120)), "whole numbers"),
    (dict(resolution=("160", 120)), "whole numbers"),
    (dict(viewpoints=True), "viewpoints must be"),
    (dict(viewpoints=42.0), "viewpoints must be"),
    (dict(viewpoints="42"), "viewpoints must be"),
])
def test_options_of_the_wrong_type_raise_a_value_error_naming_them(options, message):
    """docs/api.md promises a ValueError for absurd options; a wrong type is never coerced."""
    with pytest.raises(ValueError, match=message):
        vbao_mesh.compute(*shapes.cube(), **{**SMALL, **options})


def test_numpy_scalars_of_the_right_kind_are_accepted():
    plain = vbao_mesh.compute(*shapes.cube(), **SMALL)
    numpy = vbao_mesh.compute(*shapes.cube(), viewpoints=np.int64(42),
                              resolution=(np.int32(160), np.uint16(120)),
                              distance=np.float32(3.0), orthographic=np.bool_(True))
    np.testing.assert_array_equal(numpy.counts().toarray(), plain.counts().toarray())


def test_complex_vertices_are_refused_not_cast_to_their_real_part():
    vertices, faces = shapes.cube()
    with pytest.raises(ValueError, match="real numbers"):
        vbao_mesh.compute(vertices + 1j, faces, **SMALL)
