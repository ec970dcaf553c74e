"""SPEC §4: the channel's measures equal formulas (4)-(11) of the paper, computed densely."""
import dataclasses
import threading
import warnings
import weakref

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
    np.testing.assert_allclose(got.pmi_v, want["pmi_v"], rtol=1e-12)
    np.testing.assert_allclose(got.vmi, want["vmi"], rtol=1e-12)
    assert got.pmi_v[0] > 0 and got.vmi[0] > 0
    joint = joint_matrix(scipy.sparse.csr_array(a), got).toarray()
    np.testing.assert_allclose(joint, got.p_v[:, None] * a / a.sum(axis=1)[:, None], rtol=1e-12)


def test_sub_pixel_counts_below_one_pixel_per_view_take_part_in_every_measure():
    """Sub-pixel counts are areas in pixels: a view that sees less than one pixel in all still
    has its p(v), VMI and PMI(v) by the formulas."""
    a = np.array([[0.25, 0.0, 0.5], [0.0, 3.0, 2.0], [4.0, 0.0, 5.0]])
    got = information_channel(scipy.sparse.csr_array(a))
    want = dense_channel(a)
    for name in ("p_v", "p_o", "vmi", "pmi", "pmi_v"):
        np.testing.assert_allclose(getattr(got, name), want[name], rtol=1e-12, err_msg=name)
    assert got.pmi_v[0] > 0


def test_a_view_of_zero_importance_that_alone_sees_a_face_gets_pmi_v_zero():
    """With importances a view of weight 0 may see faces no weighted view sees: those faces are
    unseen (p(o) = 0, PMI NaN), the view's p(v) and so its PMI(v) are 0, not NaN."""
    a = np.array([[2, 1, 0], [0, 3, 4], [1, 1, 0]])
    w = np.array([1.0, 0.0, 1.0])
    got = information_channel(scipy.sparse.csr_array(a), w)
    with np.errstate(invalid="ignore"):  # the reference's I(V, O) meets 0 x inf
        want = dense_channel(a, w)
    assert np.isnan(got.pmi[2]) and not got.seen[2]
    np.testing.assert_allclose(got.pmi_v, want["pmi_v"], rtol=1e-12, atol=1e-15)
    assert got.pmi_v[1] == 0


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


@pytest.mark.parametrize("block", [32, 5, 1, 4])
def test_any_number_of_views_per_block_gives_the_paper_formulas(monkeypatch, block):
    """information_channel sums its counts in blocks of consecutive views; every view lands in
    exactly one block, whatever their number."""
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


def _random_counts(views: int, faces: int, seed: int) -> scipy.sparse.csr_array:
    """Counts over seven orders of magnitude, so that a different order of additions shows in
    the last bits of the sums."""
    rng = np.random.default_rng(seed)
    return scipy.sparse.csr_array(rng.random((views, faces)) * (rng.random((views, faces)) < 0.7)
                                  * 10.0 ** rng.integers(-3, 4, (views, faces)))


def _assert_same_sums(got, want):
    for name in ("a_v", "sum_a_log_a", "faces"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


@pytest.mark.parametrize("weighted", [False, True], ids=["area", "weights"])
@pytest.mark.parametrize("sizes", [[5, 40, 1, 30, 64, 3], [32, 32, 79], [1] * 143, [143],
                                   [31, 1, 111], [7, 136]])
def test_batches_of_any_sizes_give_the_sums_of_the_stacked_counts_bit_for_bit(monkeypatch,
                                                                              sizes, weighted):
    """A streamed run's batches (any number of views each, across the runs' boundaries) add
    exactly as the kept counts' blocks do, each view with its own weight."""
    monkeypatch.setattr(channel_module, "RUN_VIEWS", 16)
    a = _random_counts(sum(sizes), 9, seed=3)
    weights = np.linspace(0.5, 2.0, sum(sizes)) if weighted else None
    edges = np.cumsum([0, *sizes])
    batches = [a[first:last] for first, last in zip(edges[:-1], edges[1:])]
    _assert_same_sums(channel_module.ordered_sum(iter(batches), weights),
                      channel_module.ordered_sum(channel_module.in_blocks(a), weights))


def test_ordered_sum_holds_two_batches_at_most():
    """A streamed run's memory: when the third batch is asked for, the first is gone (its sums
    done, nothing of it kept)."""
    alive = []

    def batches():
        for number in range(6):
            if number >= 2:
                assert alive[number - 2]() is None, f"batch {number - 2} alive at {number}"
            batch = scipy.sparse.csr_array(np.ones((3, 5)))
            alive.append(weakref.ref(batch.data))
            yield batch

    channel_module.ordered_sum(batches(), None)
    assert len(alive) == 6


def test_views_add_one_by_one_in_runs_of_run_views_then_the_runs_left_to_right(monkeypatch):
    """ordered_sum's order, as documented: view by view within each run of RUN_VIEWS views, then
    the runs' sums left to right; float sums depend on that order, so a different one shows in
    the last bits of the per-face sums."""
    monkeypatch.setattr(channel_module, "RUN_VIEWS", 8)
    a = _random_counts(5 * 8 + 3, 40, seed=11)
    runs = [channel_module.BlockSums.of(a[first:first + 8], None) for first in range(0, 43, 8)]
    want = runs[0]
    for run in runs[1:]:
        want = want + run
    _assert_same_sums(channel_module.ordered_sum((a[[v]] for v in range(43)), None), want)


def test_the_channel_sums_on_one_thread_made_once_per_process(counts):
    """Repeated channels start no new threads."""
    assert channel_module._summing_thread() is channel_module._summing_thread()
    for _ in range(3):
        information_channel(scipy.sparse.csr_array(counts))
    names = [thread.name for thread in threading.enumerate()]
    assert [name for name in names if name.startswith("vbao-channel")] == ["vbao-channel-sums_0"]


def test_blind_views_and_unseen_faces_raise_no_floating_point_warning(counts):
    """0 / 0 and log 0 are kept inside the channel: a caller sees NaN, never a RuntimeWarning."""
    sparse = scipy.sparse.csr_array(counts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for weights in (None, np.linspace(1, 3, len(counts))):
            got = information_channel(sparse, weights)
            joint_matrix(sparse, got)
            posterior_matrix(sparse, got)


def test_a_pair_split_over_duplicate_entries_counts_once_as_their_sum(counts):
    """scipy's meaning of duplicates: a(v, o) is the sum of its entries, so a log a is taken of
    the sum, not of each part."""
    sparse = scipy.sparse.csr_array(counts.astype(np.float64))
    halves = np.repeat(sparse.data, 2) * np.tile([0.25, 0.75], sparse.nnz)
    split = scipy.sparse.csr_array((halves, np.repeat(sparse.indices, 2), 2 * sparse.indptr),
                                   shape=counts.shape)
    assert not split.has_canonical_format
    got, want = information_channel(split), information_channel(scipy.sparse.csr_array(counts))
    for name in ("p_o", "pmi", "vmi", "pmi_v"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_faces_in_any_order_within_a_view_give_the_same_channel_bit_for_bit(counts):
    sparse = scipy.sparse.csr_array(counts)
    shuffled = sparse.copy()
    rng = np.random.default_rng(2)
    for view in range(shuffled.shape[0]):
        span = slice(shuffled.indptr[view], shuffled.indptr[view + 1])
        order = rng.permutation(span.stop - span.start)
        shuffled.indices[span] = shuffled.indices[span][order]
        shuffled.data[span] = shuffled.data[span][order]
    shuffled.has_sorted_indices = False
    got, want = information_channel(shuffled), information_channel(sparse)
    for name in ("p_o", "pmi", "vmi", "pmi_v"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_counts_naming_faces_beyond_their_shape_are_refused_not_summed(counts):
    """scipy builds such an array without a full check; summing it would write past the
    per-face sums."""
    sparse = scipy.sparse.csr_array(counts)
    sparse.indices[0] = 1000
    with pytest.raises(ValueError, match="^counts must be a valid sparse array: "):
        information_channel(sparse)


@pytest.mark.parametrize("shape", [(0, 5), (3, 0)], ids=["no view", "no face"])
def test_counts_without_views_or_faces_are_a_clear_error(shape):
    with pytest.raises(ValueError, match=r"^counts must hold at least one view and one face, "
                                         rf"got shape \({shape[0]}, {shape[1]}\)$"):
        information_channel(scipy.sparse.csr_array(shape))


@pytest.mark.parametrize("bad", [-1.0, np.nan, np.inf])
def test_counts_that_are_negative_or_not_finite_are_a_clear_error(counts, bad):
    """Pixel counts and areas are finite and non-negative; anything else would spread NaN
    through every measure."""
    sparse = scipy.sparse.csr_array(counts.astype(np.float64))
    sparse.data[3] = bad
    with pytest.raises(ValueError, match="^counts must be finite and non-negative$"):
        information_channel(sparse)


def test_sums_over_many_face_ranges_give_the_paper_formulas(counts, monkeypatch):
    """The channel's kernels split the faces into ranges (one work-item each); every face lands
    in exactly one range, whatever their number."""
    from vbao_mesh.engine import sums
    monkeypatch.setattr(sums, "FACE_RANGE", 3)            # 14 faces: five ranges
    w = np.linspace(1, 3, len(counts))
    got, want = information_channel(scipy.sparse.csr_array(counts), w), dense_channel(counts, w)
    for name in ("p_o", "pmi", "pmi_v"):
        np.testing.assert_allclose(getattr(got, name), want[name], rtol=1e-12, atol=1e-15,
                                   err_msg=name)
    np.testing.assert_allclose(got.vmi[got.a_v > 0], want["vmi"][got.a_v > 0], rtol=1e-12)


def test_counts_with_64_bit_face_indices_give_the_same_channel_bit_for_bit(counts):
    sparse = scipy.sparse.csr_array(counts)
    wide = scipy.sparse.csr_array((sparse.data, sparse.indices.astype(np.int64),
                                   sparse.indptr.astype(np.int64)), shape=sparse.shape)
    assert wide.indices.dtype == np.int64
    got, want = information_channel(wide), information_channel(sparse)
    for name in ("p_o", "pmi", "vmi", "pmi_v"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


def test_views_that_see_nothing_sum_to_zero():
    from vbao_mesh.engine import sums
    blind = scipy.sparse.csr_array((3, 5))
    np.testing.assert_array_equal(sums.weighted_view_sums(blind, np.ones((5, 2))),
                                  np.zeros((3, 2)))


def test_per_face_sums_in_the_wrong_layout_are_refused_not_summed():
    """The kernel reads a face's three sums side by side: a (3, F) array's memory would be
    summed as the wrong faces."""
    from vbao_mesh.engine import sums
    a = np.ones(2)
    with pytest.raises(ValueError, match=r"^the per-face sums must be \(F, 3\), face by face in "
                                         r"memory$"):
        sums.add_block_sums(a, a, np.array([0, 1]), np.array([0, 2]), np.ones(1), np.ones(1),
                            np.zeros((3, 2)).T)
