"""The viewpoint information channel V -> O and its inverse (SPEC §4); all logs are base 2.

Everything is computed from the sparse pixel counts a(v, o) in one pass over their non-zeros,
using q(v, o) = p(v) p(o|v): p(o) = sum_v q(v, o) and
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


def information_channel(counts: scipy.sparse.csr_array,
                        importance: np.ndarray | None = None) -> Channel:
    """The channel of pixel counts a(v, o), a sparse (V, F) array, with optional importances (V,)."""
    counts = scipy.sparse.csr_array(counts)
    sums = _SparseSums(counts)
    a = counts.data.astype(np.float64)
    a_v = sums.by_view(a)
    if not a_v.any():
        raise ValueError("no face covers any pixel in any view: the mesh has zero area")
    p_v = view_probabilities(a_v, importance)

    with np.errstate(divide="ignore", invalid="ignore"):
        p_o_given_v = a / sums.spread(a_v)
        log_p_o_given_v = _log2(a) - sums.spread(_log2(a_v))
        q = sums.spread(p_v) * p_o_given_v
        p_o = sums.by_face(q)
        seen = p_o > 0
        log_p_o = _log2(p_o)
        pmi = np.where(seen, sums.by_face(q * log_p_o_given_v) / p_o - log_p_o, np.nan)
        # A view of zero importance may see faces that no weighted view sees: its VMI is infinite.
        vmi = sums.by_view(p_o_given_v * (log_p_o_given_v - log_p_o[counts.indices]))
        vmi[a_v == 0] = np.nan
        pmi_per_p_o = np.where(seen, pmi / p_o, 0.0)
        pmi_v = sums.by_view(q * pmi_per_p_o[counts.indices])
    mi = float(np.sum(p_v[p_v > 0] * vmi[p_v > 0]))
    return Channel(a_v, p_v, p_o, vmi, mi, pmi, pmi_v, seen)


def _log2(x: np.ndarray) -> np.ndarray:
    return np.log(x) * (1.0 / np.log(2.0))  # numpy's log is several times faster than log2


class _SparseSums:
    """Sums of values laid out like the non-zeros of a CSR (V, F) array, by view or by face."""

    def __init__(self, counts: scipy.sparse.csr_array):
        self.counts = counts
        self.lengths = np.diff(counts.indptr)
        self.starts = counts.indptr[:-1][self.lengths > 0]

    def by_view(self, values: np.ndarray) -> np.ndarray:
        sums = np.zeros(len(self.lengths))
        if len(self.starts):
            sums[self.lengths > 0] = np.add.reduceat(values, self.starts)
        return sums

    def by_face(self, values: np.ndarray) -> np.ndarray:
        matrix = scipy.sparse.csr_array((values, self.counts.indices, self.counts.indptr),
                                        shape=self.counts.shape)
        return np.ones(matrix.shape[0]) @ matrix

    def spread(self, per_view: np.ndarray) -> np.ndarray:
        """A value per view repeated over that view's non-zeros."""
        return np.repeat(per_view, self.lengths)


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
