"""The viewpoint information channel V -> O and its inverse (SPEC §4); all logs are base 2.

Everything is computed from the sparse pixel counts a(v, o), without a dense views x faces
matrix, using q(v, o) = p(v) p(o|v): p(o) = sum_v q(v, o) and
I(o, V) = [sum_v q(v, o) log(a(v, o) / a_v)] / p(o) - log p(o). The counts come in batches of
consecutive views, kept or streamed: what a batch adds (`BlockSums`) is small, O(views +
faces), and it adds view by view in a fixed order, so kept, streamed and distributed runs agree
bit for bit, however their views are batched.
"""
from __future__ import annotations

import collections
import concurrent.futures
import functools
import os
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse

from .opencl import stop_waiting
from .sums import add_block_sums, weighted_view_sums

if TYPE_CHECKING:
    from .raster import Progress


@dataclass(frozen=True)
class Channel:
    """Channel measures for V views and F faces; NaN marks what is undefined.

    Arrays are float64 unless said: a_v (V,) pixels each view sees; p_v (V,) view
    probabilities; p_o (F,) face probabilities; pmi (F,) polygonal mutual information I(o, V)
    in bits (NaN where unseen); seen (F,) bool, faces with p(o) > 0; view_measures, the
    `ViewMeasures` of the views (vmi (V,) viewpoint mutual information I(v, O) in bits, NaN
    for blind views; mi = I(V, O) in bits, a float; pmi_v (V,) the PMI each view sees, formula
    11, in bits), also properties here: a streamed run makes them when first read.
    """

    a_v: np.ndarray
    p_v: np.ndarray
    p_o: np.ndarray
    pmi: np.ndarray
    seen: np.ndarray
    view_measures: "ViewMeasures"

    vmi = property(lambda self: self.view_measures.made()[0],
                   doc="VMI I(v, O) in bits, (V,) float64, NaN for blind views")
    mi = property(lambda self: self.view_measures.made()[1], doc="I(V, O) in bits, a float")
    pmi_v = property(lambda self: self.view_measures.made()[2],
                     doc="PMI(v) (formula 11) in bits, (V,) float64")

    @property
    def blind_views(self) -> np.ndarray:
        """Indices (int64) of the views that see no face at all, ascending."""
        return np.flatnonzero(self.a_v == 0)


_Made = tuple[np.ndarray, float, np.ndarray]  # vmi (V,), mi, pmi_v (V,)


class ViewMeasures:
    """VMI (V,), I(V, O) and PMI(v) (V,) of a channel's views (`Channel`), given or, for a
    streamed run, made by `make()` when first asked for: its second pass over the views. That
    pass runs once, one thread at a time (an interrupted one runs again when next asked for),
    reads none of the caller's arrays and then lets go of what it held (the rasteriser with
    the mesh on its device, about 33 bytes a face; 16 bytes a face of weights; the first
    pass's marks, a bit a face a view, at most 512 MiB). A pickle or a deep copy holds the
    values: the pass is made first."""

    def __init__(self, make: Callable[[Progress | None], _Made]):
        self._make: Callable[[Progress | None], _Made] | None = make
        self._made: _Made | None = None
        self._lock = threading.Lock()

    @classmethod
    def of(cls, vmi: np.ndarray, mi: float, pmi_v: np.ndarray) -> "ViewMeasures":
        """The measures, given: nothing left to make."""
        measures = cls(lambda progress: (vmi, mi, pmi_v))
        measures.made()
        return measures

    @property
    def pending(self) -> bool:
        """Whether the measures are still to be made (a second pass not yet run)."""
        return self._made is None

    def made(self, progress: Progress | None = None) -> _Made:
        """(vmi, mi, pmi_v), made now if still pending, telling progress(views_done,
        views_total) as the pass goes (views V..2V of 2V: the run's first pass counted V)."""
        with self._lock:
            if self._made is None:
                self._made = self._make(progress)
                self._make = None
        return self._made

    def __reduce__(self):
        return ViewMeasures.of, self.made()

    def __repr__(self) -> str:
        return ("ViewMeasures(pending)" if self.pending
                else f"ViewMeasures(mi={self._made[1]!r})")


BLOCK_VIEWS = 4  # views per block where `information_channel` cuts its counts
RUN_VIEWS = 256  # views whose sums add up from zero before the run's sums join the total
ZERO_AREA = "no face covers any pixel in any view: the mesh has zero area"


def checked_importance(importance: np.ndarray | None, n_views: int) -> np.ndarray | None:
    """The user's weights for p(V) as (V,) float64, finite and non-negative with a finite
    sum, or None. Complex weights are refused, not cut to their real part."""
    if importance is None:
        return None
    if np.iscomplexobj(importance):
        raise ValueError("importance values must be real numbers, not complex")
    weights = np.asarray(importance, dtype=np.float64)
    if weights.shape != (n_views,):
        raise ValueError(f"importance must have one value per viewpoint ({n_views}), "
                         f"got shape {weights.shape}")
    if not np.isfinite(weights).all() or (weights < 0).any():
        raise ValueError("importance values must be finite and non-negative")
    with np.errstate(over="ignore"):
        total = weights.sum()
    if not np.isfinite(total):
        raise ValueError("importance values must have a finite sum (scale them down)")
    return weights


def view_probabilities(a_v: np.ndarray, importance: np.ndarray | None) -> np.ndarray:
    """p(v): projected area a_v normalised, or the user's importances normalised to sum 1.

    Blind views (a_v = 0) always get p(v) = 0.
    """
    weights = _view_weights(a_v, checked_importance(importance, len(a_v)))
    return weights / weights.sum()


def _view_weights(a_v: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
    """Unnormalised p(v): a_v, or the importances with blind views at 0."""
    if weights is None:
        return a_v
    weights = np.where(a_v > 0, weights, 0.0)
    if weights.sum() <= 0:
        raise ValueError("importance gives no weight to any view that sees the mesh")
    return weights


@dataclass(frozen=True)
class BlockSums:
    """What a run of consecutive views adds to the channel, before p(o) is known: per view,
    a_v and sum_o a log a (B,); per face (3, F), sum_v t(v) a(v, o), sum_v t(v) a log a_v and
    sum_v t(v) a log a, with t(v) = 1 for p(v) by area, or w_v / a_v for importances (0 for
    blind views). Blocks add (`+`, or `+=` into sums that are spent) in view order, so that the
    same blocks added in the same order give the same sums, bit for bit, wherever they were
    computed."""

    a_v: np.ndarray
    sum_a_log_a: np.ndarray
    faces: np.ndarray

    @classmethod
    def of(cls, counts: scipy.sparse.csr_array, weights: np.ndarray | None,
           after: "BlockSums | None" = None) -> "BlockSums":
        """The sums of a (B, F) block of counts (positive, faces sorted in each view), with its
        views' weights; with `after`, whose sums are spent, `after + ` these, each view's terms
        added into `after`'s per-face sums (one pass, kernels/channel.cl)."""
        a = counts.data.astype(np.float64)
        a_log_a = _log2(a)
        a_log_a *= a
        a_v = _row_sums(counts, a)
        seeing = a_v > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = seeing * 1.0 if weights is None else np.where(seeing, weights / a_v, 0.0)
            t_log_a_v = np.where(seeing, t * _log2(a_v), 0.0)
        faces = _face_sums(counts.shape[1]) if after is None else after.faces
        sum_a_log_a = add_block_sums(a, a_log_a, counts.indices, counts.indptr, t, t_log_a_v,
                                     faces.T)
        sums = cls(a_v, sum_a_log_a, faces)
        return sums if after is None else after._followed_by(sums, faces)

    def __add__(self, later: "BlockSums") -> "BlockSums":
        faces = _face_sums(self.faces.shape[1])
        np.add(self.faces, later.faces, out=faces)
        return self._followed_by(later, faces)

    def __iadd__(self, later: "BlockSums") -> "BlockSums":
        """self + later, its per-face sums added into these (which are spent): the same values,
        without a third (3, F) array."""
        self.faces.__iadd__(later.faces)
        return self._followed_by(later, self.faces)

    def _followed_by(self, later: "BlockSums", faces: np.ndarray) -> "BlockSums":
        return BlockSums(np.concatenate([self.a_v, later.a_v]),
                         np.concatenate([self.sum_a_log_a, later.sum_a_log_a]), faces)


@dataclass(frozen=True)
class FaceMeasures:
    """The channel's first pass: p(v) and p(o), and PMI per face. The rest needs one more
    pass over the counts: `view_sums` of each block with `per_face`, then `channel`."""

    a_v: np.ndarray
    sum_a_log_a: np.ndarray  # (V,) sum_o a log a, for VMI
    p_v: np.ndarray
    s: np.ndarray           # (V,) p(v) / a_v, so that q(v, o) = s(v) a(v, o)
    p_o: np.ndarray
    pmi: np.ndarray

    @classmethod
    def of(cls, sums: BlockSums, weights: np.ndarray | None) -> "FaceMeasures":
        a_v = sums.a_v
        if not a_v.any():
            raise ValueError(ZERO_AREA)
        total = _view_weights(a_v, weights).sum()
        p_v = _view_weights(a_v, weights) / total
        with np.errstate(divide="ignore", invalid="ignore"):
            # q(v, o) = s(v) a(v, o) with s = t / total: p(o) = sum_v q(v, o) and
            # I(o, V) p(o) = sum_v q(v, o) (log a(v, o) - log a_v)
            s = np.where(a_v > 0, (1.0 if weights is None else weights / a_v) / total, 0.0)
            p_o = sums.faces[0] / total
            pmi = np.where(p_o > 0, (sums.faces[2] / total - sums.faces[1] / total) / p_o
                           - _log2(p_o), np.nan)
        return cls(a_v, sums.sum_a_log_a, p_v, s, p_o, pmi)  # the (3, F) sums are spent

    @property
    def per_face(self) -> np.ndarray:
        """(F, 2): log p(o) and PMI / p(o) (0 where unseen), for `view_sums`."""
        seen = self.p_o > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.stack([_log2(self.p_o), np.where(seen, self.pmi / self.p_o, 0.0)], axis=1)

    def channel(self, view_sums: np.ndarray | Callable[[np.ndarray, Progress | None],
                                                       np.ndarray]) -> Channel:
        """The channel, from every view's `view_sums` (V, 2), in view order, or with the
        `ViewMeasures` that the second pass `view_sums(per_face, progress)` makes when first
        needed."""
        if not callable(view_sums):
            measures = ViewMeasures.of(*_view_measures(self.a_v, self.sum_a_log_a, self.p_v,
                                                       self.s, view_sums))
        else:  # copies of what the caller may change before the pass: the channel's arrays
            views, per_face = (self.a_v.copy(), self.sum_a_log_a, self.p_v.copy(),
                               self.s), self.per_face
            measures = ViewMeasures(lambda progress: _view_measures(
                *views, view_sums(per_face, progress)))
        return Channel(self.a_v, self.p_v, self.p_o, self.pmi, self.p_o > 0, measures)


def _view_measures(a_v: np.ndarray, sum_a_log_a: np.ndarray, p_v: np.ndarray, s: np.ndarray,
                   view_sums: np.ndarray) -> _Made:
    """VMI, I(V, O) and PMI(v) from `FaceMeasures`' arrays of the views and their `view_sums`
    (V, 2)."""
    a_log_p_o, a_pmi_per_p_o = view_sums.T
    with np.errstate(divide="ignore", invalid="ignore"):
        blind = a_v == 0
        log_a_v = np.where(blind, 0.0, _log2(a_v))
        # I(v, O) = sum_o p(o|v) (log a(v, o) - log a_v - log p(o)); a view of zero
        # importance may see faces no weighted view sees: its VMI is infinite.
        vmi = np.where(blind, np.nan, (sum_a_log_a - a_log_p_o) / a_v - log_a_v)
    pmi_v = s * a_pmi_per_p_o
    mi = float(np.sum(p_v[p_v > 0] * vmi[p_v > 0]))
    return vmi, mi, pmi_v


def view_sums(counts: scipy.sparse.csr_array, per_face: np.ndarray) -> np.ndarray:
    """(B, 2) per view of a (B, F) block: sum_o a(v, o) log p(o), sum_o a(v, o) PMI / p(o),
    over its faces in order."""
    return weighted_view_sums(counts, per_face)


def stacked_view_sums(batches: Iterable[scipy.sparse.csr_array],
                      per_face: np.ndarray) -> np.ndarray:
    """(V, 2): the `view_sums` of batches of consecutive views, stacked in view order."""
    return np.concatenate([np.zeros((0, 2)), *(view_sums(batch, per_face) for batch in batches)])


def in_blocks(counts: scipy.sparse.csr_array) -> list[scipy.sparse.csr_array]:
    """The (V, F) counts as consecutive blocks of BLOCK_VIEWS views (rows)."""
    return [_rows(counts, first, min(first + BLOCK_VIEWS, counts.shape[0]))
            for first in range(0, counts.shape[0], BLOCK_VIEWS)]


def _rows(counts: scipy.sparse.csr_array, first: int, last: int) -> scipy.sparse.csr_array:
    """Rows first..last-1 of CSR counts, sharing their data."""
    span = slice(counts.indptr[first], counts.indptr[last])
    return scipy.sparse.csr_array((counts.data[span], counts.indices[span],
                                   counts.indptr[first:last + 1] - counts.indptr[first]),
                                  shape=(last - first, counts.shape[1]))


def ordered_sum(batches: Iterable[scipy.sparse.csr_array],
                weights: np.ndarray | None) -> BlockSums:
    """The sums of batches of consecutive views (any sizes, in view order), added in a fixed
    order: view by view within each run of RUN_VIEWS views (from view 0), then the runs' sums
    from left to right. So they are the same bits however the views are batched, and a run
    summed anywhere by this function adds into the whole as if summed here. The sums run on one
    background thread while the caller makes the next batch (the rasteriser's next views), so
    memory stays at two batches, two (3, F) sums (the run's and the total) and (F,)
    temporaries."""
    sums = OrderedSums(weights)
    sums.add(batches)
    return sums.total()


class OrderedSums:
    """`ordered_sum` fed a stretch of consecutive views at a time (the new views of each level
    of the sphere), and read between stretches: after views 0..N-1, `current()` is what
    `ordered_sum` gives for those N views, bit for bit, whatever stretches and batches they came
    in. weights: the views' importances (at least as many as will be added), or None."""

    def __init__(self, weights: np.ndarray | None):
        self.weights, self.views = weights, 0
        self._runs = _RunSums()

    def add(self, batches: Iterable[scipy.sparse.csr_array]) -> None:
        """Add batches of the next consecutive views, in view order."""
        pending: collections.deque = collections.deque()
        try:
            for batch in batches:
                views, first = batch.shape[0], self.views
                cuts = [0, *range(-first % RUN_VIEWS or RUN_VIEWS, views, RUN_VIEWS), views]
                for start, stop in zip(cuts[:-1], cuts[1:]):
                    while pending:
                        pending.popleft().result()
                    pending.append(_summing_thread().submit(
                        self._runs.add, _rows(batch, start, stop), first + start,
                        None if self.weights is None
                        else self.weights[first + start:first + stop]))
                self.views += views
            while pending:
                pending.popleft().result()
        except KeyboardInterrupt:   # the summing thread gives up its wait on a kernel too, so that
            stop_waiting()          # the process can end: nobody waits for its sums now
            raise

    def current(self) -> BlockSums:
        """The sums of the views added so far, in arrays of their own: more views may follow."""
        return self._runs.current()

    def total(self) -> BlockSums:
        """The sums of the views added so far, in the arrays that hold them: no view may
        follow."""
        return self._runs.total()


class _RunSums:
    """Sums of runs of RUN_VIEWS views, view by view, the runs' added left to right."""

    def __init__(self):
        self.done: BlockSums | None = None
        self.run: BlockSums | None = None

    def add(self, counts: scipy.sparse.csr_array, first_view: int,
            weights: np.ndarray | None) -> None:
        """Add views first_view.. of one run (`counts`, (B, F))."""
        if first_view % RUN_VIEWS == 0 and self.run is not None:
            self.done, self.run = _added(self.done, self.run), None
        self.run = BlockSums.of(counts, weights, after=self.run)

    def current(self) -> BlockSums:
        """done + run in new arrays: both go on as they are."""
        if self.done is not None and self.run is not None:
            return self.done + self.run
        sums = self.run if self.done is None else self.done
        return BlockSums(sums.a_v.copy(), sums.sum_a_log_a.copy(), sums.faces.copy(order="K"))

    def total(self) -> BlockSums:
        """done + run, the run added into done's arrays."""
        return self.done if self.run is None else _added(self.done, self.run)


def _added(total: BlockSums | None, run: BlockSums) -> BlockSums:
    if total is None:
        return run
    total += run
    return total


def information_channel(counts: scipy.sparse.csr_array,
                        importance: np.ndarray | None = None) -> Channel:
    """The channel of pixel counts a(v, o), a sparse (V, F) array, with optional importances (V,).

    Two passes over blocks of BLOCK_VIEWS views: their sums in a fixed order (`ordered_sum`)
    give p(v), p(o) and PMI; then each view's sums against per-face log p(o) and PMI / p(o)
    give VMI and PMI(v). The result is the same on every run, and the same as `compute`'s,
    kept or streamed.
    """
    counts = _canonical(counts)
    weights = checked_importance(importance, counts.shape[0])
    blocks = in_blocks(counts)
    measures = FaceMeasures.of(ordered_sum(blocks, weights), weights)
    per_face = measures.per_face
    return measures.channel(stacked_view_sums(blocks, per_face))


def _canonical(counts) -> scipy.sparse.csr_array:
    """`counts` as CSR with each view's faces sorted, duplicates summed and no stored zero (a
    zero would meet log 0); the caller's array stays as it is. ValueError where it has no view
    or no face, its faces or rows are out of range, or a count is negative or not finite."""
    counts = scipy.sparse.csr_array(counts)
    if 0 in counts.shape:
        raise ValueError(f"counts must hold at least one view and one face, got shape "
                         f"({counts.shape[0]}, {counts.shape[1]})")
    try:
        counts.check_format(full_check=True)
    except ValueError as error:
        raise ValueError(f"counts must be a valid sparse array: {error}") from None
    if not (np.isfinite(counts.data).all() and (counts.data >= 0).all()):
        raise ValueError("counts must be finite and non-negative")
    if not counts.has_canonical_format or not counts.data.all():
        counts = counts.copy()
        counts.sum_duplicates()
        counts.eliminate_zeros()
    return counts


@functools.cache
def _summing_pool(pid: int) -> concurrent.futures.ThreadPoolExecutor:
    return concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="vbao-channel-sums")


def _summing_thread() -> concurrent.futures.ThreadPoolExecutor:
    """This process's one thread for `ordered_sum` (a forked child has none of its parent's):
    it runs the sums in the order submitted."""
    return _summing_pool(os.getpid())


def _face_sums(n_faces: int) -> np.ndarray:
    """Zeroed (3, F) per-face sums, face by face in memory (a face's three sums share a cache
    line in add_block_sums)."""
    return np.zeros((n_faces, 3)).T


def pixels_per_view(counts: scipy.sparse.csr_array) -> np.ndarray:
    """a_v (B,) float64 of a block of counts (B, F), as the channel sums them."""
    return _row_sums(counts, counts.data.astype(np.float64))


def _row_sums(matrix: scipy.sparse.csr_array, data: np.ndarray) -> np.ndarray:
    """Sum of each row's non-zeros, given as `data` (0 for an empty row)."""
    sums = np.zeros(matrix.shape[0])
    nonempty = np.diff(matrix.indptr) > 0
    sums[nonempty] = np.add.reduceat(data, matrix.indptr[:-1][nonempty])
    return sums


def _log2(x: np.ndarray) -> np.ndarray:
    """log2 x in a new array (numpy's log is several times faster than its log2)."""
    logs = np.log(x)
    logs *= 1.0 / np.log(2.0)
    return logs


def joint_matrix(counts: scipy.sparse.csr_array, channel: Channel) -> scipy.sparse.csr_array:
    """q(v, o) = p(v) p(o|v) = p(o) p(v|o), a sparse (V, F) array; views with p(v) = 0 drop out."""
    scale = np.divide(channel.p_v, channel.a_v, out=np.zeros(len(channel.a_v)),
                      where=channel.a_v > 0)
    joint = scipy.sparse.csr_array(scipy.sparse.diags_array(scale) @ counts, dtype=np.float64)
    joint.eliminate_zeros()
    return joint


def posterior_matrix(counts: scipy.sparse.csr_array, channel: Channel) -> scipy.sparse.csr_array:
    """p(v|o) of the inverse channel O -> V, a sparse (V, F) array; unseen faces have no entries."""
    posterior = joint_matrix(counts, channel)
    posterior.data /= channel.p_o[posterior.indices]
    return posterior
