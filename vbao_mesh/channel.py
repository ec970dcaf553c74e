"""The viewpoint information channel V -> O and its inverse (SPEC §4); all logs are base 2.

Everything is computed from the sparse pixel counts a(v, o), without a dense views x faces
matrix, using q(v, o) = p(v) p(o|v): p(o) = sum_v q(v, o) and
I(o, V) = [sum_v q(v, o) log(a(v, o) / a_v)] / p(o) - log p(o).
"""
from __future__ import annotations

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


CHUNK = 1 << 20  # non-zeros per pass: temporaries stay small, in cache, and their memory reused


def information_channel(counts: scipy.sparse.csr_array,
                        importance: np.ndarray | None = None) -> Channel:
    """The channel of pixel counts a(v, o), a sparse (V, F) array, with optional importances (V,).

    Two passes over the non-zeros, a chunk of views at a time: the first sums p(o) and the PMI
    numerator per face, the second VMI and PMI(v) per view.
    """
    counts = scipy.sparse.csr_array(counts)
    views, faces = counts.shape
    a_v = np.zeros(views)
    nonempty = np.diff(counts.indptr) > 0
    if nonempty.any():
        a_v[nonempty] = np.add.reduceat(counts.data, counts.indptr[:-1][nonempty],
                                        dtype=np.float64)
    if not a_v.any():
        raise ValueError("no face covers any pixel in any view: the mesh has zero area")
    p_v = view_probabilities(a_v, importance)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_a_v = np.where(a_v > 0, _log2(a_v), 0.0)
        q_per_pixel = np.where(a_v > 0, p_v / a_v, 0.0)  # q(v, o) = a(v, o) p(v) / a_v

        p_o, numerator = np.zeros(faces), np.zeros(faces)
        for chunk in _chunks(counts):
            q = chunk.a * chunk.spread(q_per_pixel)
            p_o += chunk.face_sums(q)
            numerator += chunk.face_sums(q * (_log2(chunk.a) - chunk.spread(log_a_v)))
        seen = p_o > 0
        log_p_o = _log2(p_o)
        pmi = np.where(seen, numerator / p_o - log_p_o, np.nan)
        pmi_per_p_o = np.where(seen, pmi / p_o, 0.0)

        vmi, pmi_v = np.zeros(views), np.zeros(views)
        for chunk in _chunks(counts):
            log_p_o_given_v = _log2(chunk.a) - chunk.spread(log_a_v)
            # A view of zero importance may see faces no weighted view sees: its VMI is infinite.
            vmi[chunk.views] = chunk.view_sums(chunk.a / chunk.spread(a_v)
                                               * (log_p_o_given_v - log_p_o[chunk.faces]))
            pmi_v[chunk.views] = chunk.view_sums(chunk.a * chunk.spread(q_per_pixel)
                                                 * pmi_per_p_o[chunk.faces])
        vmi[a_v == 0] = np.nan
    mi = float(np.sum(p_v[p_v > 0] * vmi[p_v > 0]))
    return Channel(a_v, p_v, p_o, vmi, mi, pmi, pmi_v, seen)


def _log2(x: np.ndarray) -> np.ndarray:
    return np.log(x) * (1.0 / np.log(2.0))  # numpy's log is several times faster than log2


@dataclass(frozen=True)
class _Chunk:
    """The non-zeros of views first..last - 1: pixel counts a (n,) as float64, their faces (n,),
    and the CSR row pointer of these rows."""

    views: slice
    a: np.ndarray
    faces: np.ndarray
    indptr: np.ndarray
    n_faces: int

    def spread(self, per_view: np.ndarray) -> np.ndarray:
        """A value per view (V,) repeated over each of this chunk's views' non-zeros."""
        return np.repeat(per_view[self.views], np.diff(self.indptr))

    def view_sums(self, values: np.ndarray) -> np.ndarray:
        """Sums of values (n,) per view of the chunk (0 for a view without non-zeros)."""
        sums = np.zeros(len(self.indptr) - 1)
        nonempty = np.diff(self.indptr) > 0
        sums[nonempty] = np.add.reduceat(values, self.indptr[:-1][nonempty])
        return sums

    def face_sums(self, values: np.ndarray) -> np.ndarray:
        """Sums of values (n,) per face (F,), through a sparse product."""
        matrix = scipy.sparse.csr_array((values, self.faces, self.indptr),
                                        shape=(len(self.indptr) - 1, self.n_faces))
        return np.ones(matrix.shape[0]) @ matrix


def _chunks(counts: scipy.sparse.csr_array):
    """Runs of whole views (rows) holding about CHUNK non-zeros each."""
    indptr = counts.indptr
    bounds = np.searchsorted(indptr, np.arange(0, indptr[-1], CHUNK), side="right") - 1
    bounds = [*np.unique(np.maximum(bounds, 0)), len(indptr) - 1]
    for first, last in zip(bounds[:-1], bounds[1:]):
        span = slice(indptr[first], indptr[last])
        yield _Chunk(slice(first, last), counts.data[span].astype(np.float64),
                     counts.indices[span], indptr[first:last + 1] - indptr[first],
                     counts.shape[1])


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
