"""SPEC §4: the channel's measures equal formulas (4)-(11) of the paper, computed densely."""
import dataclasses

import numpy as np
import pytest
import scipy.sparse

from formulas import dense_channel
from vbao_mesh.engine import channel as channel_module
from vbao_mesh.engine.channel import information_channel, joint_matrix, posterior_matrix


@pytest.fixture
def counts():
    rng = np.random.default_rng(5)
    a = rng.poisson(3.0, (9, 14)) * (rng.random((9, 14)) < 0.6)
    a[:, 13] = 0   # a face nobody sees
    a[4] = 0       # a view that sees nothing
    return a


@pytest.mark.parametrize("weighted", [False, True])
def test_measures_equal_the_paper_formulas(counts, weighted):
    w = np.linspace(1, 3, len(counts)) if weighted else None
    got = information_channel(scipy.sparse.csr_array(counts), w)
    want = dense_channel(counts, w)
    for name in ("p_v", "p_o", "pmi", "pmi_v"):
        np.testing.assert_allclose(getattr(got, name), want[name], rtol=1e-12, atol=1e-15,
                                   err_msg=name)
    np.testing.assert_allclose(got.vmi[got.a_v > 0], want["vmi"][got.a_v > 0], rtol=1e-12)
    assert got.mi == pytest.approx(want["mi"], rel=1e-12)


def test_mutual_information_is_symmetric(counts):
    """I(V, O) = sum_v p(v) I(v, O) = sum_o p(o) I(o, V), formula (9)."""
    got = information_channel(scipy.sparse.csr_array(counts))
    assert got.mi == pytest.approx(np.nansum(got.p_o * got.pmi), rel=1e-12)
    assert got.mi > 0


def test_unseen_faces_and_blind_views_are_marked(counts):
    got = information_channel(scipy.sparse.csr_array(counts))
    assert np.isnan(got.pmi[13]) and not got.seen[13] and got.seen[:13].all()
    assert got.blind_views.tolist() == [4] and got.p_v[4] == 0 and np.isnan(got.vmi[4])
    assert got.p_v.sum() == pytest.approx(1) and got.p_o.sum() == pytest.approx(1)


def test_pmi_is_zero_when_every_view_sees_the_same_distribution():
    """Independent V and O: every face sees the sphere in a balanced way, nothing is learnt."""
    a = np.outer([1, 2, 3, 4], [5, 1, 7])
    got = information_channel(scipy.sparse.csr_array(a))
    np.testing.assert_allclose(got.pmi, 0, atol=1e-12)
    assert got.mi == pytest.approx(0, abs=1e-12)


def test_importances_are_validated(counts):
    sparse = scipy.sparse.csr_array(counts)
    with pytest.raises(ValueError, match="one value per viewpoint"):
        information_channel(sparse, np.ones(3))
    with pytest.raises(ValueError, match="non-negative"):
        information_channel(sparse, -np.ones(len(counts)))
    only_blind = np.zeros(len(counts))
    only_blind[4] = 1
    with pytest.raises(ValueError, match="no weight"):
        information_channel(sparse, only_blind)


def test_no_coverage_at_all_is_an_error():
    with pytest.raises(ValueError, match="zero area"):
        information_channel(scipy.sparse.csr_array(np.zeros((3, 4))))


def test_the_channel_is_immutable(counts):
    got = information_channel(scipy.sparse.csr_array(counts))
    with pytest.raises(dataclasses.FrozenInstanceError):
        got.pmi = np.zeros(14)


def test_a_view_that_sees_one_pixel_takes_part_with_its_weight():
    a = np.array([[1, 0, 0], [0, 3, 2], [4, 0, 5]])
    w = np.array([2.0, 1.0, 1.0])
    got = information_channel(scipy.sparse.csr_array(a), w)
    want = dense_channel(a, w)
    np.testing.assert_allclose(got.p_v, [0.5, 0.25, 0.25], rtol=1e-12)
    np.testing.assert_allclose(got.pmi, want["pmi"], rtol=1e-12)
    joint = joint_matrix(scipy.sparse.csr_array(a), got).toarray()
    np.testing.assert_allclose(joint, got.p_v[:, None] * a / a.sum(axis=1)[:, None], rtol=1e-12)


@pytest.mark.parametrize("weighted", [False, True])
def test_the_posterior_is_bayes_and_each_seen_face_sums_to_one(counts, weighted):
    """p(v|o) = p(v) p(o|v) / p(o); the columns of seen faces sum to 1, unseen ones are empty."""
    w = np.linspace(1, 3, len(counts)) if weighted else None
    sparse = scipy.sparse.csr_array(counts)
    got = information_channel(sparse, w)
    want = dense_channel(counts, w)
    p_o_v = counts / np.maximum(counts.sum(axis=1), 1)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        bayes = np.nan_to_num(want["p_v"][:, None] * p_o_v / want["p_o"])
    posterior = posterior_matrix(sparse, got).toarray()
    np.testing.assert_allclose(posterior, bayes, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(posterior.sum(axis=0)[got.seen], 1.0, rtol=1e-12)
    assert (posterior[:, ~got.seen] == 0).all()


def test_stored_zeros_count_as_nothing_and_the_callers_array_is_left_alone(counts):
    sparse = scipy.sparse.csr_array(counts)
    sparse.data[::4] = 0  # stored zeros, as a caller's arithmetic may leave them
    stored = sparse.nnz
    got = information_channel(sparse)
    want = dense_channel(sparse.toarray())
    np.testing.assert_allclose(got.vmi[got.a_v > 0], want["vmi"][got.a_v > 0], rtol=1e-12)
    np.testing.assert_allclose(got.pmi, want["pmi"], rtol=1e-12)
    assert sparse.nnz == stored and (sparse.data[::4] == 0).all()


@pytest.mark.parametrize("threads, block", [(1, 32), (3, 5), (7, 1), (2, 4)])
def test_any_number_of_threads_and_views_per_block_gives_the_paper_formulas(monkeypatch, threads,
                                                                            block):
    """Views are summed in blocks of consecutive views on a pool of threads; every view lands
    in exactly one block, whatever their numbers."""
    monkeypatch.setattr(channel_module, "THREADS", threads)
    monkeypatch.setattr(channel_module, "BLOCK_VIEWS", block)
    rng = np.random.default_rng(8)
    a = rng.poisson(2.0, (23, 17)) * (rng.random((23, 17)) < 0.5)
    got = information_channel(scipy.sparse.csr_array(a))
    want = dense_channel(a)
    np.testing.assert_allclose(got.p_o, want["p_o"], rtol=1e-12)
    np.testing.assert_allclose(got.pmi, want["pmi"], rtol=1e-12)
    np.testing.assert_allclose(got.pmi_v, want["pmi_v"], rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("importance, message", [
    (np.ones(3), r"importance must have one value per viewpoint \(9\), got shape \(3,\)"),
    (-np.ones(9), "importance values must be finite and non-negative"),
    (np.eye(9)[4], "importance gives no weight to any view that sees the mesh"),
])
def test_importance_errors_say_exactly_what_is_wrong(counts, importance, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        information_channel(scipy.sparse.csr_array(counts), importance)


def test_zero_area_is_said_exactly():
    with pytest.raises(ValueError, match="^no face covers any pixel in any view: the mesh has "
                                         "zero area$"):
        information_channel(scipy.sparse.csr_array(np.zeros((3, 4))))
