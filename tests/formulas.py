"""The paper's channel formulas (4)-(11), term by term on dense arrays, for the tests to compare
against: slow and plain, sharing no code with vbao_mesh.engine.channel."""
import numpy as np


def dense_channel(a: np.ndarray, w: np.ndarray | None = None) -> dict:
    """The paper's formulas, term by term, on a dense (V, F) count matrix."""
    a_v = a.sum(axis=1)
    p_v = a_v / a_v.sum() if w is None else np.where(a_v > 0, w, 0) / np.where(a_v > 0, w, 0).sum()
    p_o_v = np.divide(a, a_v[:, None], out=np.zeros_like(a, dtype=float), where=a_v[:, None] > 0)
    p_o = (p_v[:, None] * p_o_v).sum(axis=0)                                        # (4)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(p_o_v > 0, np.log2(p_o_v / p_o), 0.0)
        vmi = (p_o_v * ratio).sum(axis=1)                                          # (6)
        p_v_o = p_v[:, None] * p_o_v / p_o                                          # Bayes
        pmi = np.where(p_v_o > 0, p_v_o * np.log2(p_v_o / p_v[:, None]), 0.0).sum(axis=0)  # (10)
    pmi[p_o == 0] = np.nan
    pmi_v = np.nansum(np.nan_to_num(p_v_o) * np.where(p_o > 0, pmi, 0), axis=1)     # (11)
    return dict(p_v=p_v, p_o=p_o, vmi=vmi, mi=(p_v * vmi).sum(), pmi=pmi, pmi_v=pmi_v)  # (5)
