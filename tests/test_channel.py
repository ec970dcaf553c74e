"""SPEC §4: the channel's measures equal formulas (4)-(11) of the paper, computed densely."""
import numpy as np
import pytest
import scipy.sparse

from vbao_mesh.engine.channel import information_channel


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
