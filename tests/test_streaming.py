"""Counts streamed through the channel instead of kept (issue 13, item 4): the same result, bit
for bit, in memory that does not grow with views x faces."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse

import shapes
import vbao_mesh
from vbao_mesh.engine import api, channel, raster
from vbao_mesh.engine.mesh import spatial_order

OPTIONS = dict(viewpoints=162, resolution=(96, 72))  # 162 views: several blocks of views
FIELDS = ("a_v", "p_v", "p_o", "vmi", "pmi", "pmi_v", "seen")


@pytest.fixture(scope="module")
def soup():
    return shapes.triangle_soup(60, seed=4)


def assert_same_channel(got, want):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.mi == want.mi
    np.testing.assert_array_equal(got.ao_face, want.ao_face)


@pytest.mark.parametrize("importance", [None, np.linspace(0.5, 2.0, 162)], ids=["area", "weights"])
def test_streamed_counts_give_the_kept_result_bit_for_bit(soup, importance, monkeypatch):
    kept = vbao_mesh.compute(*soup, importance=importance, keep_counts=True, **OPTIONS)
    streamed = vbao_mesh.compute(*soup, importance=importance, keep_counts=False, **OPTIONS)
    assert_same_channel(streamed, kept)
    monkeypatch.setattr(raster, "MAX_BATCH", 5)  # batches that straddle the channel's blocks
    assert_same_channel(vbao_mesh.compute(*soup, importance=importance, keep_counts=False,
                                          **OPTIONS), kept)


def test_float64_counts_of_images_over_2_24_pixels_stream_to_the_kept_result_bit_for_bit(soup):
    """Above 2^24 pixels per image, sub-pixel counts are float64 (float32 would round pixel
    counts): the second pass sums them as the kept counts hold them."""
    big = dict(viewpoints=12, resolution=(4100, 4100))
    kept = vbao_mesh.compute(*soup, keep_counts=True, **big)
    assert kept.counts().dtype == np.float64
    assert_same_channel(vbao_mesh.compute(*soup, keep_counts=False, **big), kept)


def test_the_channel_of_kept_counts_is_the_computed_one(soup):
    kept = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS)
    assert_same_channel(kept.reweighted(None), kept)
    assert kept.counts().shape == (162, len(soup[1]))


def test_counts_that_were_not_kept_are_a_clear_error(soup):
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    for method in (streamed.counts, lambda: streamed.reweighted(None)):
        with pytest.raises(ValueError, match="keep_counts=True"):
            method()


def kept_batches_seen(monkeypatch, seen) -> list:
    """What `seen(kept, batch)` says of each batch as a run's `api._Kept` passes it on, in
    order (the list fills as the run goes)."""
    said = []

    class Spy(api._Kept):
        def passing(self, batches):
            for batch in super().passing(batches):
                said.append(seen(self, batch))
                yield batch

    monkeypatch.setattr(api, "_Kept", Spy)
    return said


def test_by_default_counts_are_kept_within_the_memory_budget_and_streamed_beyond(soup,
                                                                                 monkeypatch):
    assert vbao_mesh.compute(*soup, **OPTIONS).counts().nnz > 0
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 1000)
    streamed = vbao_mesh.compute(*soup, **OPTIONS)
    with pytest.raises(ValueError, match="keep_counts=True"):
        streamed.counts()
    assert_same_channel(streamed, vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS))


def test_counts_that_will_not_fit_are_streamed_from_the_first_batch(soup, monkeypatch):
    """keep_counts=None extrapolates the first batches' size to all the views: when that is over
    the budget the run streams at once, instead of holding the budget's worth of counts first
    (the peak memory of a 4 M-face run)."""
    total = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS).counts()
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", (total.data.nbytes + total.indices.nbytes) // 2)
    held = kept_batches_seen(monkeypatch, lambda kept, batch: 0 if kept.batches is None
                             else len(kept.batches))
    streamed = vbao_mesh.compute(*soup, **OPTIONS)
    assert len(held) > 2 and held == [0] * len(held)
    with pytest.raises(ValueError, match="keep_counts=True"):
        streamed.counts()


def test_a_run_that_streams_reads_its_counts_into_arrays_of_their_own(soup, monkeypatch):
    """Once a run streams, no batch is read into the host arrays kept counts fill (where it
    would hold them until its last batch went): only the batch that decided it lies there."""
    total = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS).counts()
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", (total.data.nbytes + total.indices.nbytes) // 2)
    reserved = kept_batches_seen(monkeypatch,
                                 lambda kept, batch: raster._reserve_of(batch.data) is not None)
    vbao_mesh.compute(*soup, **OPTIONS)
    assert len(reserved) > 2 and reserved == [True] + [False] * (len(reserved) - 1)


def kept_batches(soup, monkeypatch, **options):
    """The batches that compute(soup, keep_counts=True) kept, 8 views a batch, and its result."""
    monkeypatch.setattr(raster, "MAX_BATCH", 8)       # two blocks of views per batch
    kept = []

    class Spy(api._Kept):
        def passing(self, batches):
            yield from super().passing(batches)
            kept.extend(self.batches)

    monkeypatch.setattr(api, "_Kept", Spy)
    result = vbao_mesh.compute(*soup, keep_counts=True, **{**OPTIONS, **options})
    assert len(kept) > 2
    return kept, result


def test_kept_counts_hold_their_own_non_zeros_not_views_of_larger_arrays(soup, monkeypatch):
    """A kept view of a larger array keeps all of it alive: a block of views cut from its batch
    held the whole batch beside the copies scipy makes of smaller views, 1.5 x the counts at the
    peak of a 1 M-face run. Whole batches are kept, as the rasteriser made them: each array a
    window of its own size, and the windows of the host arrays they were read into lie one after
    another from their start (the rest of those arrays is never written, so holds no memory)."""
    kept, _ = kept_batches(soup, monkeypatch)
    for batch in kept:
        for array in (batch.data, batch.indices):
            assert array.base is None or array.base.nbytes == array.nbytes
    for part in ("data", "indices"):
        arrays = [getattr(batch, part) for batch in kept]
        reserve = raster._reserve_of(arrays[0])
        assert np.shares_memory(reserve[:1], arrays[0])
        assert all(raster._reserve_of(array) is reserve for array in arrays)
        assert np.shares_memory(raster._joined(arrays), reserve)


@pytest.mark.parametrize("subpixel", [True, False])
def test_kept_counts_are_stacked_without_a_second_copy_of_their_non_zeros(soup, monkeypatch,
                                                                          subpixel):
    """Stacking the kept batches into one array copied every non-zero (fresh pages: 5 to 21 %
    of a 4 M-face run); now the stacked counts are the batches' own memory, and equal to
    scipy's stack of them, dtypes and all."""
    kept, result = kept_batches(soup, monkeypatch, subpixel=subpixel)
    want = scipy.sparse.vstack(kept, format="csr")
    counts = result.counts()
    for part in ("data", "indices", "indptr"):
        assert getattr(counts, part).dtype == getattr(want, part).dtype, part
        np.testing.assert_array_equal(getattr(counts, part), getattr(want, part), err_msg=part)
    assert counts.dtype == (np.float32 if subpixel else np.uint32)
    assert np.shares_memory(counts.data, kept[0].data)
    assert np.shares_memory(counts.indices, kept[-1].indices)


def test_the_rasterisers_counts_are_its_batches_stacked(soup):
    cameras = vbao_mesh.compute(*soup, viewpoints=42, resolution=(96, 72)).cameras()
    rasteriser = raster.Rasteriser(*soup, cameras)
    counts = rasteriser.counts()
    want = scipy.sparse.vstack(list(rasteriser.count_batches()), format="csr")
    for part in ("data", "indices", "indptr"):
        assert getattr(counts, part).dtype == getattr(want, part).dtype, part
        np.testing.assert_array_equal(getattr(counts, part), getattr(want, part), err_msg=part)
    assert raster._reserve_of(counts.data) is not None


def host_batches(host, rows):
    """Batches of `rows` (per batch, per view: its (face, count) pairs) read into `host` as the
    rasteriser reads them, float32 counts."""
    batches = []
    for batch in rows:
        indptr = np.cumsum([0, *(len(view) for view in batch)])
        faces, words = host.take(int(indptr[-1]), len(batch))
        pairs = [pair for view in batch for pair in view]
        faces[:] = [face for face, _ in pairs]
        words.view(np.float32)[:] = [count for _, count in pairs]
        batches.append(scipy.sparse.csr_array(
            (words.view(np.float32), faces.view(np.int32), indptr.astype(np.int32)),
            shape=(len(batch), 5)))
    return batches


def test_stacked_counts_are_scipys_stack_wherever_the_batches_lie():
    """Joined without a copy when one reserve holds them in order, copied by scipy otherwise
    (a batch that outgrew the reserve, batches of arrays of their own, or out of order): the
    same sparse array, dtypes and all, with empty views and empty batches too."""
    rows = [[[(0, 1.0), (3, 2.5)], []], [], [[(4, 0.25)]], [[(1, 7.0), (2, 1.0), (4, 3.0)]]]
    own = [scipy.sparse.csr_array((np.array([c for _, c in sum(b, [])], np.float32),
                                   np.array([f for f, _ in sum(b, [])], np.int32),
                                   np.cumsum([0, *map(len, b)]).astype(np.int32)),
                                  shape=(len(b), 5)) for b in rows]
    want = scipy.sparse.vstack(own, format="csr")
    joined = host_batches(raster.HostCounts(len(sum(rows, [])), 5), rows)
    outgrown = host_batches(raster.HostCounts(2, 5), rows)    # reserves for 2 views only
    assert raster._joined([batch.data for batch in joined]) is not None
    assert raster._joined([batch.data for batch in outgrown]) is None
    for batches in (joined, outgrown, own, joined[:1] + own[1:]):
        got = raster.stacked_counts(batches)
        for part in ("data", "indices", "indptr"):
            assert getattr(got, part).dtype == getattr(want, part).dtype, part
            np.testing.assert_array_equal(getattr(got, part), getattr(want, part), err_msg=part)
    swapped = [joined[3], joined[0], joined[1], joined[2]]
    assert raster._joined([batch.data for batch in swapped]) is None
    np.testing.assert_array_equal(raster.stacked_counts(swapped).toarray(),
                                  scipy.sparse.vstack(swapped).toarray())


def reserve_ends(batches):
    """Per reserve the batches were read into, in order: where it ends and where the batch
    that made it ends, in non-zeros taken in all."""
    ends, taken, last = [], 0, None
    for batch in batches:
        reserve = raster._reserve_of(batch.data)
        if reserve is not None and reserve is not last:
            ends.append((taken + len(reserve), taken + batch.nnz))
            last = reserve
        taken += batch.nnz
    return ends


def test_host_arrays_with_a_budget_never_reserve_past_it():
    """A run that may stream keeps no more than its budget of non-zeros, so it reserves no
    more either (at 4 M faces and 642 views the reserve asked for ~6 GB of address space per
    array): no reserve ends past the budget, save by the batch that has to fit."""
    rows = [[[(0, 1.0), (3, 2.5)], [(1, 1.0)]], [[(4, 0.25)]], [[(1, 7.0), (2, 1.0), (4, 3.0)]],
            [[(0, 2.0), (2, 1.0)]]]
    views = 40
    unbudgeted = reserve_ends(host_batches(raster.HostCounts(views, 5), rows))
    assert unbudgeted[0][0] > 6    # without a budget the first reserve is for all 40 views
    for budget in (2, 4, 6):
        ends = reserve_ends(host_batches(raster.HostCounts(views, 5, budget=budget), rows))
        assert ends and all(end <= max(budget, batch) for end, batch in ends), (budget, ends)


def test_a_run_that_may_stream_reserves_no_more_than_its_budget(soup, monkeypatch):
    """keep_counts=None keeps at most KEEP_COUNTS_BYTES of non-zeros (8 bytes each), so its host
    arrays reserve no more than that, where keep_counts=True, which keeps them all, reserves
    for all the views; the counts it keeps are those of keep_counts=True, bit for bit."""
    reserved = []

    class Spy(raster.HostCounts):
        def _reserve(self, nonzeros, later_views):
            super()._reserve(nonzeros, later_views)
            reserved.append(self.taken - nonzeros + len(self.faces))

    monkeypatch.setattr(api, "HostCounts", Spy)
    total = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS).counts()
    assert max(reserved) > total.nnz         # it reserves past the counts it keeps
    budget = (max(reserved) + total.nnz) // 2   # non-zeros: all the counts fit, with room
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 8 * budget)
    reserved.clear()
    kept = vbao_mesh.compute(*soup, **OPTIONS).counts()
    assert reserved and max(reserved) <= budget
    for part in ("data", "indices", "indptr"):
        np.testing.assert_array_equal(getattr(kept, part), getattr(total, part), err_msg=part)


def test_a_results_counts_stay_as_they_are_when_other_runs_follow(soup):
    """The host arrays a run reads its counts into are its own: no later run, of the same mesh
    or another, on the same device, writes into a Result's counts."""
    first = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS)
    counts = first.counts()
    before = {part: getattr(counts, part).copy() for part in ("data", "indices", "indptr")}
    other = shapes.triangle_soup(80, seed=5)
    for mesh, views in ((soup, 162), (other, 162), (soup, 42)):
        vbao_mesh.compute(*mesh, keep_counts=True, viewpoints=views,
                          resolution=(96, 72)).counts()
        cameras = first.cameras()
        raster.Rasteriser(*soup, cameras).counts()
    for part, values in before.items():
        np.testing.assert_array_equal(getattr(first.counts(), part), values, err_msg=part)


def test_keep_counts_must_be_a_bool_or_none(soup):
    with pytest.raises(ValueError, match="keep_counts"):
        vbao_mesh.compute(*soup, keep_counts="yes", **OPTIONS)
    with pytest.raises(ValueError, match="keep_counts"):
        vbao_mesh.compute(*soup, keep_counts=1, **OPTIONS)


def test_runs_of_views_summed_apart_add_into_the_whole_bit_for_bit(soup):
    """A distributed run may sum each run of RUN_VIEWS views on its own: adding those sums in
    order must give what one process gives."""
    counts = vbao_mesh.compute(*soup, viewpoints=642, resolution=(48, 36)).counts()
    whole = channel.ordered_sum(channel.in_blocks(counts), None)
    step = channel.RUN_VIEWS
    assert counts.shape[0] > step  # 642 views: more than one run
    parts = [channel.ordered_sum([counts[first:first + step]], None)
             for first in range(0, counts.shape[0], step)]
    total = parts[0]
    for part in parts[1:]:
        total = total + part
    for name in ("a_v", "sum_a_log_a", "faces"):
        np.testing.assert_array_equal(getattr(total, name), getattr(whole, name), err_msg=name)


def _rasteriser(mesh, orthographic: bool, subpixel: bool) -> raster.Rasteriser:
    from vbao_mesh.engine.cameras import Cameras, bounding_sphere
    from vbao_mesh.engine.sphere import viewpoint_directions
    centre, radius = bounding_sphere(*mesh)
    cameras = Cameras.around(centre, radius, viewpoint_directions(42).copy(), 3.0, (64, 48),
                             orthographic)
    return raster.Rasteriser(*mesh, cameras, None, subpixel)


MESHES = {"soup": lambda: shapes.triangle_soup(300, seed=9), "nested cubes": shapes.nested_cubes,
          "subdivided sphere": lambda: shapes.icosphere(4)}


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("subpixel", [True, False], ids=["sub-pixel", "centres"])
@pytest.mark.parametrize("mesh", MESHES)
def test_the_second_pass_sees_only_the_faces_the_first_counted_and_sums_the_same_bits(
        mesh, orthographic, subpixel, monkeypatch):
    """The first pass marks, per view, the faces with a non-zero count; the second rasterises
    only those (a face of count zero is nearest at no pixel, and a kept face's test reads only
    the final keys), and its sums equal those of every face, bit for bit."""
    monkeypatch.setattr(raster, "MAX_BATCH", 4)      # several batches in each pass
    rasteriser = _rasteriser(MESHES[mesh](), orthographic, subpixel)
    visible = rasteriser.visibility_masks(42)
    counts = scipy.sparse.vstack(list(rasteriser.count_batches(visible=visible)), format="csr")
    walk_of_face = np.empty(rasteriser.n_faces, np.int64)
    walk_of_face[spatial_order(*MESHES[mesh]())] = np.arange(rasteriser.n_faces)
    bits = np.unpackbits(visible.view(np.uint8), axis=1, bitorder="little")
    np.testing.assert_array_equal(bits[:, walk_of_face], counts.toarray() != 0)
    assert bits[:, rasteriser.n_faces:].sum() == 0
    per_face = np.random.default_rng(1).random((rasteriser.n_faces, 2))
    every_face = rasteriser.view_sums(per_face)
    np.testing.assert_array_equal(rasteriser.view_sums(per_face, visible=visible), every_face)
    np.testing.assert_array_equal(channel.view_sums(counts, per_face), every_face)
    seen = walk_of_face[counts.indices[0]]           # a face view 0 counts, unmarked there
    visible[0, seen // 32] &= ~np.uint32(1 << (seen % 32))
    assert rasteriser.view_sums(per_face, visible=visible)[0, 0] != every_face[0, 0]


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_the_second_pass_does_not_test_the_marked_sub_pixel_faces_again(orthographic):
    """A sub-pixel face that holds no pixel centre and is marked passed the cell test in the
    first pass, on the same final keys (SPEC §3): the second pass counts its area untested. So
    only the first pass's own marks give the sums of every face: marking every face of a view
    counts the sub-pixel faces the test hides there, and only those (the test still decides
    without marks)."""
    mesh = shapes.icosphere(4)              # its far side: sub-pixel faces the cell test hides
    rasteriser = _rasteriser(mesh, orthographic, subpixel=True)
    visible = rasteriser.visibility_masks(42)
    counts = scipy.sparse.vstack(list(rasteriser.count_batches(visible=visible)), format="csr")
    per_face = np.random.default_rng(2).random((rasteriser.n_faces, 2))
    every_face = rasteriser.view_sums(per_face)
    np.testing.assert_array_equal(channel.view_sums(counts, per_face), every_face)
    np.testing.assert_array_equal(rasteriser.view_sums(per_face, visible=visible), every_face)
    visible[0] = ~np.uint32(0)                       # view 0: every face marked
    marked = rasteriser.view_sums(per_face, visible=visible)
    np.testing.assert_array_equal(marked[1:], every_face[1:])
    assert marked[0, 0] > every_face[0, 0] and marked[0, 1] > every_face[0, 1]


def test_kept_batches_are_stacked_once_when_the_counts_are_first_asked_for(soup, monkeypatch):
    """compute holds the kept counts once (its batches): stacking them into one array, which
    holds them a second time, waits for `counts()`, and happens once."""
    stacked = []
    stack = api.stacked_counts
    monkeypatch.setattr(api, "stacked_counts", lambda *a, **k: stacked.append(1) or
                        stack(*a, **k))
    kept = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS)
    assert stacked == []
    counts = kept.counts()
    assert kept.counts() is counts and stacked == [1]
    assert counts.shape == (162, len(soup[1])) and counts.has_canonical_format
