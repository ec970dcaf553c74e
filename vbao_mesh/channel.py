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


def information_channel(counts: scipy.sparse.csr_array,
                        importance: np.ndarray | None = None) -> Channel:
    """The channel of pixel counts a(v, o), a sparse (V, F) array, with optional importances (V,).

    With s(v) = p(v) / a_v, so that q(v, o) = s(v) a(v, o), every sum over views is a product
    of vectors with the sparse counts (or their a log a), and every sum over faces a per-view
    sum of the non-zeros.
    """
    counts = scipy.sparse.csr_array(counts, dtype=np.float64)
    if not counts.data.all():  # a stored zero would meet log 0; the caller's array stays
        counts = counts.copy()
        counts.eliminate_zeros()
    a_log_a = scipy.sparse.csr_array((counts.data * _log2(counts.data), counts.indices,
                                      counts.indptr), shape=counts.shape)
    a_v, sum_a_log_a = _row_sums(counts), _row_sums(a_log_a)
    if not a_v.any():
        raise ValueError("no face covers any pixel in any view: the mesh has zero area")
    p_v = view_probabilities(a_v, importance)
    with np.errstate(divide="ignore", invalid="ignore"):
        blind = a_v == 0
        log_a_v = np.where(blind, 0.0, _log2(a_v))
        s = np.where(blind, 0.0, p_v / a_v)
        # p(o) = sum_v q(v, o); I(o, V) p(o) = sum_v q(v, o) (log a(v, o) - log a_v)
        p_o, q_log_a_v = np.stack([s, s * log_a_v]) @ counts
        seen = p_o > 0
        log_p_o = _log2(p_o)
        pmi = np.where(seen, (s @ a_log_a - q_log_a_v) / p_o - log_p_o, np.nan)
        # I(v, O) = sum_o p(o|v) (log a(v, o) - log a_v - log p(o)); a view of zero importance
        # may see faces no weighted view sees: its VMI is infinite.
        a_log_p_o, a_pmi_per_p_o = (counts @ np.stack([log_p_o, np.where(seen, pmi / p_o, 0.0)],
                                                      axis=1)).T
        vmi = np.where(blind, np.nan, (sum_a_log_a - a_log_p_o) / a_v - log_a_v)
        pmi_v = s * a_pmi_per_p_o
    mi = float(np.sum(p_v[p_v > 0] * vmi[p_v > 0]))
    return Channel(a_v, p_v, p_o, vmi, mi, pmi, pmi_v, seen)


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
