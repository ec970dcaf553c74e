"""The viewpoint information channel V -> O and its inverse (SPEC §4); all logs are base 2.

Everything is computed from the sparse pixel counts a(v, o), without a dense views x faces
matrix, using q(v, o) = p(v) p(o|v): p(o) = sum_v q(v, o) and
I(o, V) = [sum_v q(v, o) log(a(v, o) / a_v)] / p(o) - log p(o).
"""
from __future__ import annotations

import concurrent.futures
import functools
import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse


@dataclass(frozen=True)
class Channel:
    """Channel measures for V views and F faces; NaN marks what is undefined.

    a_v (V,) pixels each view sees; p_v (V,) view probabilities; p_o (F,) face probabilities;
    vmi (V,) viewpoint mutual information I(v, O) in bits (NaN for blind views); mi = I(V, O);
    pmi (F,) polygonal mutual information I(o, V) in bits (NaN where unseen); pmi_v (V,) the
    PMI each view sees, formula 11; seen (F,) faces with p(o) > 0.
    """

    a_v: np.ndarray
    p_v: np.ndarray
    p_o: np.ndarray
    vmi: np.ndarray
    mi: float
    pmi: np.ndarray
    pmi_v: np.ndarray
    seen: np.ndarray

    @property
    def blind_views(self) -> np.ndarray:
        """Indices of views that see no face at all."""
        return np.flatnonzero(self.a_v == 0)


def view_probabilities(a_v: np.ndarray, importance: np.ndarray | None) -> np.ndarray:
    """p(v): projected area a_v normalised, or the user's importances normalised to sum 1.

    Blind views (a_v = 0) always get p(v) = 0.
    """
    if importance is None:
        return a_v / a_v.sum()
    weights = np.asarray(importance, dtype=np.float64)
    if weights.shape != a_v.shape:
        raise ValueError(f"importance must have one value per viewpoint ({len(a_v)}), "
                         f"got shape {weights.shape}")
    if not np.isfinite(weights).all() or (weights < 0).any():
        raise ValueError("importance values must be finite and non-negative")
    weights = np.where(a_v > 0, weights, 0.0)
    if weights.sum() <= 0:
        raise ValueError("importance gives no weight to any view that sees the mesh")
    return weights / weights.sum()


def information_channel(counts: scipy.sparse.csr_array,
                        importance: np.ndarray | None = None) -> Channel:
    """The channel of pixel counts a(v, o), a sparse (V, F) array, with optional importances (V,).

    With s(v) = p(v) / a_v, so that q(v, o) = s(v) a(v, o), every sum over views or faces is
    a product of the sparse counts (or their a log a) with vectors, or a per-view sum of their
    non-zeros. Blocks of views go to one thread per core (numpy and scipy release the GIL), and
    their partial sums are added in block order, the same on every run.
    """
    counts = scipy.sparse.csr_array(counts)
    if not counts.data.all():  # a stored zero would meet log 0; the caller's array stays
        counts = counts.copy()
        counts.eliminate_zeros()
    blocks = list(_threads().map(lambda rows: _ViewBlock.of(counts, rows), _row_spans(counts)))
    a_v = np.concatenate([np.zeros(0), *(block.a_v for block in blocks)])
    sum_a_log_a = np.concatenate([np.zeros(0), *(block.sum_a_log_a for block in blocks)])
    if not a_v.any():
        raise ValueError("no face covers any pixel in any view: the mesh has zero area")
    p_v = view_probabilities(a_v, importance)
    with np.errstate(divide="ignore", invalid="ignore"):
        blind = a_v == 0
        log_a_v = np.where(blind, 0.0, _log2(a_v))
        s = np.where(blind, 0.0, p_v / a_v)
        # p(o) = sum_v q(v, o); I(o, V) p(o) = sum_v q(v, o) (log a(v, o) - log a_v)
        per_view = np.stack([s, s * log_a_v])
        p_o, q_log_a_v, q_log_a = sum(_threads().map(lambda block: block.face_sums(per_view),
                                                     blocks))
        seen = p_o > 0
        log_p_o = _log2(p_o)
        pmi = np.where(seen, (q_log_a - q_log_a_v) / p_o - log_p_o, np.nan)
        # I(v, O) = sum_o p(o|v) (log a(v, o) - log a_v - log p(o)); a view of zero importance
        # may see faces no weighted view sees: its VMI is infinite.
        per_face = np.stack([log_p_o, np.where(seen, pmi / p_o, 0.0)], axis=1)
        a_log_p_o, a_pmi_per_p_o = np.concatenate(list(_threads().map(
            lambda block: block.counts @ per_face, blocks))).T
        vmi = np.where(blind, np.nan, (sum_a_log_a - a_log_p_o) / a_v - log_a_v)
        pmi_v = s * a_pmi_per_p_o
    mi = float(np.sum(p_v[p_v > 0] * vmi[p_v > 0]))
    return Channel(a_v, p_v, p_o, vmi, mi, pmi, pmi_v, seen)


@dataclass(frozen=True)
class _ViewBlock:
    """Consecutive views `rows` of the counts: a(v, o) and a log a as float64 CSR, and their
    per-view sums a_v and sum_o a log a."""

    rows: slice
    counts: scipy.sparse.csr_array
    a_log_a: scipy.sparse.csr_array
    a_v: np.ndarray
    sum_a_log_a: np.ndarray

    @classmethod
    def of(cls, counts: scipy.sparse.csr_array, rows: slice) -> "_ViewBlock":
        span = slice(counts.indptr[rows.start], counts.indptr[rows.stop])
        indptr = counts.indptr[rows.start:rows.stop + 1] - counts.indptr[rows.start]
        shape = (rows.stop - rows.start, counts.shape[1])
        a = counts.data[span].astype(np.float64)
        block = scipy.sparse.csr_array((a, counts.indices[span], indptr), shape=shape)
        a_log_a = scipy.sparse.csr_array((a * _log2(a), block.indices, indptr), shape=shape)
        return cls(rows, block, a_log_a, _row_sums(block), _row_sums(a_log_a))

    def face_sums(self, per_view: np.ndarray) -> np.ndarray:
        """(3, F): sum_v of per_view[0] a, per_view[1] a and per_view[0] a log a over the block."""
        weights = per_view[:, self.rows]
        return np.vstack([weights @ self.counts, weights[0] @ self.a_log_a])


def _row_spans(counts: scipy.sparse.csr_array) -> list[slice]:
    """Blocks of whole views (rows), one per thread, of about equal numbers of non-zeros."""
    cuts = np.searchsorted(counts.indptr, np.linspace(0, counts.nnz, THREADS + 1)[1:-1])
    bounds = [0, *np.unique(np.clip(cuts, 0, counts.shape[0])), counts.shape[0]]
    return [slice(int(first), int(last)) for first, last in zip(bounds[:-1], bounds[1:])
            if last > first]


THREADS = os.cpu_count() or 1


def _threads() -> concurrent.futures.ThreadPoolExecutor:
    """This process's pool (a forked child has none of its parent's threads)."""
    return _pool(os.getpid())


@functools.cache
def _pool(pid: int) -> concurrent.futures.ThreadPoolExecutor:
    return concurrent.futures.ThreadPoolExecutor(THREADS, thread_name_prefix="vbao-channel")


def _row_sums(matrix: scipy.sparse.csr_array) -> np.ndarray:
    """Sum of each row's non-zeros (0 for an empty row)."""
    sums = np.zeros(matrix.shape[0])
    nonempty = np.diff(matrix.indptr) > 0
    sums[nonempty] = np.add.reduceat(matrix.data, matrix.indptr[:-1][nonempty])
    return sums


def _log2(x: np.ndarray) -> np.ndarray:
    return np.log(x) * (1.0 / np.log(2.0))  # numpy's log is several times faster than log2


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
