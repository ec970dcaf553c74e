"""Polygonal and viewpoint saliency (the paper's ref. 9, Feixas, Sbert and González 2008).

A face is salient when the views it sees differ from the views its neighbours see: S(o) is the
mean, over the faces o' sharing an edge with o, of the Jensen-Shannon divergence between p(V|o)
and p(V|o') with weights p(o) / (p(o) + p(o')) and p(o') / (p(o) + p(o')). Logs are base 2.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse
from scipy.special import xlogy

from ..engine.channel import joint_matrix, posterior_matrix
from ..engine.mesh import undirected_edges

if TYPE_CHECKING:
    from ..engine.api import Result

LN2 = np.log(2.0)


def edge_adjacent_pairs(faces: np.ndarray) -> np.ndarray:
    """Pairs (K, 2) of face indices, first < second, in lexicographic order, of the faces that share
    at least one edge.

    faces (F, 3). Edges are undirected; an edge shared by k faces makes all k (k - 1) / 2 pairs,
    and the collapsed edges of degenerate faces join nothing.
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges, edge_id, _ = undirected_edges(faces)
    owner = np.repeat(np.arange(len(faces)), 3)
    proper = edges[edge_id, 0] != edges[edge_id, 1]
    incidence = scipy.sparse.csr_array(
        (np.ones(int(proper.sum())), (owner[proper], edge_id[proper])),
        shape=(len(faces), len(edges)))
    shared = scipy.sparse.triu(incidence @ incidence.T, k=1, format="csr")
    shared.sort_indices()
    shared = shared.tocoo()
    return np.stack([shared.row, shared.col], axis=1).astype(np.int64)


def entropy_by_column(matrix: scipy.sparse.csr_array, totals: np.ndarray) -> np.ndarray:
    """Entropy in bits of each column (K,) of a non-negative sparse (V, K) array over its totals."""
    share = matrix.data / totals[matrix.indices]
    return -np.bincount(matrix.indices, xlogy(share, share), matrix.shape[1]) / LN2


def polygonal_saliency(result: "Result") -> np.ndarray:
    """S(o) in bits, shape (F,).

    Pairs with an unseen face cannot be compared; a face with no comparable neighbour (unseen,
    or isolated by open edges) takes the minimum over the faces that have one (0 if none has).
    """
    p_o = result.p_o
    faces = len(p_o)
    pairs = edge_adjacent_pairs(result.faces)
    pairs = pairs[result.seen[pairs].all(axis=1)]
    first, second = pairs[:, 0], pairs[:, 1]
    joint = joint_matrix(result.counts(), result.channel)
    conditional = entropy_by_column(joint, p_o)  # H(V|o)
    # column k of joint @ select is p(o) p(V|o) + p(o') p(V|o') for the k-th pair (o, o')
    select = scipy.sparse.csr_array(
        (np.ones(2 * len(pairs)), (pairs.T.ravel(), np.tile(np.arange(len(pairs)), 2))),
        shape=(faces, len(pairs)))
    weight = p_o[first] + p_o[second]
    mixture = entropy_by_column(scipy.sparse.csr_array(joint @ select), weight)
    divergence = mixture - (p_o[first] * conditional[first]
                            + p_o[second] * conditional[second]) / weight
    divergence = np.maximum(divergence, 0.0)  # JS >= 0; rounding can leave -1e-16
    total = np.bincount(pairs.ravel(), np.repeat(divergence, 2), faces)
    neighbours = np.bincount(pairs.ravel(), minlength=faces)
    compared = neighbours > 0
    saliency = np.divide(total, neighbours, out=np.zeros(faces), where=compared)
    saliency[~compared] = saliency[compared].min() if compared.any() else 0.0
    return saliency


def viewpoint_saliency(result: "Result", saliency: np.ndarray | None = None) -> np.ndarray:
    """Saliency each view sees, sum_o p(v|o) S(o), shape (V,); S(o) computed when not given."""
    if saliency is None:
        saliency = polygonal_saliency(result)
    return posterior_matrix(result.counts(), result.channel) @ saliency
