"""SPEC §5: face values move to vertices exactly as MeshLab's own filters move them."""
import dataclasses
import warnings

import numpy as np
import pymeshlab
import pytest

import shapes
from vbao_mesh.engine.occlusion import (DEFAULT_CLIP, PMI_TOLERANCE, face_to_vertex,
                                        fitted_tone, occlusion_from_pmi, smooth_vertex_values,
                                        tied_within_tolerance)
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays


@pytest.fixture(scope="module")
def dragon():
    return read_arrays(default_mesh_path())


def meshlab_vertex_quality(vertices, faces, face_values, passes):
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces, f_scalar_array=face_values))
    meshset.compute_scalar_transfer_face_to_vertex(areaweight=True)
    for _ in range(passes):
        meshset.apply_scalar_smoothing_per_vertex()
    return meshset.current_mesh().vertex_scalar_array()


@pytest.mark.parametrize("passes", [0, 1, 3])
def test_transfer_and_smoothing_match_meshlab(dragon, passes):
    vertices, faces = dragon
    values = np.random.default_rng(0).random(len(faces))
    ours = smooth_vertex_values(faces, face_to_vertex(vertices, faces, values), passes)
    np.testing.assert_allclose(ours, meshlab_vertex_quality(vertices, faces, values, passes),
                               rtol=1e-5, atol=1e-6)


def test_smoothing_matches_meshlab_on_an_open_mesh_with_borders():
    vertices, faces = shapes.planar_grid(5)
    values = np.random.default_rng(1).random(len(faces))
    ours = smooth_vertex_values(faces, face_to_vertex(vertices, faces, values), 2)
    np.testing.assert_allclose(ours, meshlab_vertex_quality(vertices, faces, values, 2),
                               rtol=1e-5, atol=1e-6)


def test_smoothing_keeps_constants_and_shrinks_the_range(dragon):
    vertices, faces = dragon
    np.testing.assert_allclose(smooth_vertex_values(faces, np.full(len(vertices), 0.25), 4), 0.25)
    noisy = np.random.default_rng(2).random(len(vertices))
    smoothed = smooth_vertex_values(faces, noisy, 4)
    assert smoothed.std() < 0.5 * noisy.std()
    with pytest.raises(ValueError):
        smooth_vertex_values(faces, noisy, -1)


@pytest.mark.parametrize("tone", ["linear", "equalised"])
def test_every_tone_is_white_where_all_pmi_agree(tone):
    np.testing.assert_array_equal(occlusion_from_pmi(np.array([0.7, 0.7, np.nan]), tone=tone),
                                  [1, 1, 0])


def test_clip_0_100_is_the_papers_literal_min_max():
    ao = occlusion_from_pmi(np.array([2.0, 1.0, np.nan, 3.0]), clip=(0, 100), tone="linear")
    np.testing.assert_array_equal(ao, [0.5, 1.0, 0.0, 0.0])
    pmi = np.random.default_rng(3).gamma(2.0, size=5000)
    pmi[::7] = np.nan
    seen = pmi[np.isfinite(pmi)]
    literal = np.where(np.isfinite(pmi), 1 - (pmi - seen.min()) / (seen.max() - seen.min()), 0)
    np.testing.assert_array_equal(occlusion_from_pmi(pmi, clip=(0, 100), tone="linear"), literal)


def test_a_few_nearly_hidden_faces_do_not_wash_out_the_map():
    """Ten faces of huge PMI among 2,000 ordinary ones: min-max leaves the ordinary faces within
    a few percent of white, the default clip spreads them over most of the grey range."""
    pmi = np.concatenate([np.linspace(1.0, 2.0, 2000), np.full(10, 40.0)])
    literal = occlusion_from_pmi(pmi, clip=(0, 100), tone="linear")[:2000]
    clipped = occlusion_from_pmi(pmi, tone="linear")[:2000]
    assert np.ptp(literal) < 0.03
    assert np.ptp(clipped) > 0.9 and occlusion_from_pmi(pmi, tone="linear")[2000:].max() == 0.0


def test_clipping_saturates_outside_the_percentiles_of_the_seen_faces_only():
    pmi = np.concatenate([np.arange(101.0), np.full(50, np.nan)])  # percentile p is PMI p
    ao = occlusion_from_pmi(pmi, clip=(10, 60), tone="linear")
    np.testing.assert_array_equal(ao[:11], 1.0)
    np.testing.assert_array_equal(ao[60:101], 0.0)
    np.testing.assert_allclose(ao[10:61], 1 - (np.arange(10, 61) - 10) / 50)
    np.testing.assert_array_equal(ao[101:], 0.0)
    assert DEFAULT_CLIP == (2.0, 98.0)


@pytest.mark.parametrize("clip", [(5, 5), (50, 10), (-1, 90), (10, 101), (np.nan, 90),
                                  (0, np.inf), "2,98", (1, 2, 3), 5, None])
def test_a_clip_that_is_not_two_ordered_percentiles_is_refused(clip):
    with pytest.raises(ValueError, match="clip"):
        occlusion_from_pmi(np.arange(5.0), clip=clip)


@pytest.mark.parametrize("clip, message", [
    ("2,98", "clip must be two percentiles (low, high), got '2,98'"),
    ((1, 2, 3), "clip must be two percentiles (low, high), got (1, 2, 3)"),
    ((50, 50), "clip must be percentiles with 0 <= low < high <= 100, got (50, 50)"),
    ((-1, 50), "clip must be percentiles with 0 <= low < high <= 100, got (-1, 50)"),
])
def test_a_bad_clip_is_refused_saying_exactly_what_is_wrong(clip, message):
    with pytest.raises(ValueError) as error:
        occlusion_from_pmi(np.array([1.0, 2.0]), clip)
    assert str(error.value) == message


def test_a_vertex_no_face_uses_gets_zero_and_negative_smoothing_is_refused_in_full():
    vertices = np.vstack([np.eye(3), [[5.0, 5.0, 5.0]]])
    np.testing.assert_array_equal(face_to_vertex(vertices, np.array([[0, 1, 2]]), np.array([0.5])),
                                  [0.5, 0.5, 0.5, 0.0])
    with pytest.raises(ValueError) as error:
        smooth_vertex_values(np.array([[0, 1, 2]]), np.zeros(3), -2)
    assert str(error.value) == "smoothing iterations must be >= 0, got -2"


def test_smoothing_leaves_a_vertex_no_face_uses_as_it_was():
    """A vertex with no neighbours has no mean to take: it keeps its value (not 0 / 0 = NaN)."""
    faces = np.array([[0, 1, 2]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        smoothed = smooth_vertex_values(faces, np.array([1.0, 2.0, 3.0, 7.0]), 2)
    assert smoothed[3] == 7.0 and np.isfinite(smoothed).all()


def test_a_border_vertex_on_one_border_edge_takes_its_one_border_neighbour():
    """Non-manifold: edge 0-1 bounds three faces, so vertex 0's only border edge is 0-4 (its
    other edges are used twice or three times); one pass gives vertex 0 the value of vertex 4,
    its one neighbour along the border, as vcglib's border rule does."""
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 2, 3]])
    smoothed = smooth_vertex_values(faces, np.arange(5, dtype=np.float64), 1)
    assert smoothed[0] == 4.0


@pytest.mark.parametrize("tone", ["linear", "equalised"])
def test_a_tone_fitted_on_the_faces_maps_other_pmi_values_on_the_faces_scale(tone):
    """fitted_tone + occlusion is occlusion_from_pmi bit for bit on the faces it was fitted on;
    other values (texels) get the same monotone map: a value equal to a face's PMI gets that
    face's AO, values between two faces' PMI lie between their AOs, NaN gets 0, and a fit on no
    seen face maps everything to 0."""
    rng = np.random.default_rng(3)
    pmi = np.concatenate([rng.gamma(2.0, 0.3, 500), [np.nan] * 5])
    fit = fitted_tone(pmi, DEFAULT_CLIP, tone)
    np.testing.assert_array_equal(fit.occlusion(pmi), occlusion_from_pmi(pmi, DEFAULT_CLIP, tone))
    faces_ao = occlusion_from_pmi(pmi, DEFAULT_CLIP, tone)
    some = rng.choice(500, 50, replace=False)
    np.testing.assert_array_equal(fit.occlusion(pmi[some]), faces_ao[some])
    grid = np.linspace(np.nanmin(pmi) - 1, np.nanmax(pmi) + 1, 2001)
    ao = fit.occlusion(grid)
    assert (np.diff(ao) <= 0).all() and ao[0] == 1.0 and 0.0 <= ao[-1] < 1.0
    np.testing.assert_array_equal(fit.occlusion(np.array([np.nan, 1.0])),   # value by value
                                  [0.0, fit.occlusion(np.array([1.0]))[0]])
    np.testing.assert_array_equal(fitted_tone(np.full(3, np.nan), DEFAULT_CLIP, tone)
                                  .occlusion(np.array([0.5, np.nan])), [0.0, 0.0])


def test_values_exactly_the_tolerance_apart_are_one_group_and_a_chain_of_them_too():
    """'Within PMI_TOLERANCE' includes the tolerance itself: 1 and 1 + 2^-30 (exact in
    float64, their difference exactly the tolerance) tie, and so does a chain of such steps,
    while a step just past it starts a new group."""
    chain = 1.0 + PMI_TOLERANCE * np.arange(4.0)
    np.testing.assert_array_equal(tied_within_tolerance(chain[::-1]), np.ones(4))
    past = np.array([1.0, 1.0 + 2 * PMI_TOLERANCE])
    np.testing.assert_array_equal(tied_within_tolerance(past), past)


def test_only_the_equalised_tone_carries_a_lattice():
    """FittedTone's lattice is the equalised tone's (shares from 0, rising, at most 1); the
    linear tone has none."""
    pmi = np.random.default_rng(5).gamma(2.0, 0.3, 300)
    assert fitted_tone(pmi, DEFAULT_CLIP, "linear").lattice is None
    lattice = fitted_tone(pmi, DEFAULT_CLIP, "equalised").lattice
    assert lattice[0] == 0.0 and (np.diff(lattice) >= 0).all() and lattice[-1] <= 1.0


def test_a_fitted_tone_cannot_be_changed_after_the_fit():
    """A fit is applied to the faces and to texels alike: its fields are frozen."""
    fit = fitted_tone(np.array([0.1, 0.5, 0.9]), DEFAULT_CLIP, "linear")
    with pytest.raises(dataclasses.FrozenInstanceError):
        fit.bottom = 0.0
