"""Viewpoint importance (paper, Figure 7): the presets, the floor weight and weight files."""
import os
import re

import numpy as np
import pytest

from formulas import dense_channel
import shapes
import vbao_mesh
from vbao_mesh.applications import importance
from vbao_mesh.applications.importance import (FLOOR, check_importance, floored,
                                              importance_preset, read_weights)
from vbao_mesh.applications.views import best_views, representative_views

SMALL = dict(viewpoints=42, resolution=(160, 120))


@pytest.fixture(scope="module")
def soup():
    return vbao_mesh.compute(*shapes.triangle_soup(30, seed=3), **SMALL)


@pytest.fixture(scope="module")
def cube():
    """Orthographic views of a cube: the view along +x sees the +x side (faces 2, 3) alone."""
    return vbao_mesh.compute(*shapes.cube(), orthographic=True, **SMALL)


def test_equal_importance_on_all_views_is_the_papers_default_p_v(soup):
    """"all": p(v) = a_v / sum a_v from the counts, and the channel of the paper's formulas."""
    counts = soup.counts().toarray().astype(np.float64)
    want = dense_channel(counts)
    np.testing.assert_array_equal(importance_preset(soup, "all"), soup.p_v)   # bit for bit
    plain = soup.reweighted(importance_preset(soup, "all"))
    np.testing.assert_allclose(plain.p_v, counts.sum(axis=1) / counts.sum(), rtol=1e-12)
    np.testing.assert_allclose(plain.pmi, want["pmi"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(plain.ao_face, soup.ao_face, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_best_n_shares_all_but_the_floor_equally_over_the_greedy_set(soup, n):
    p_v = importance_preset(soup, f"best:{n}")
    chosen = representative_views(soup, n)[0]
    assert chosen[0] == np.argmin(soup.vmi)
    np.testing.assert_allclose(p_v[chosen], (1 - FLOOR) / n, rtol=1e-12)
    rest = np.setdiff1d(np.arange(42), chosen)
    np.testing.assert_allclose(p_v[rest], FLOOR / len(rest), rtol=1e-12)
    assert p_v.sum() == pytest.approx(1, rel=1e-12) and FLOOR == 0.01


def test_saliency_n_shares_the_importance_over_the_most_salient_views(soup):
    p_v = importance_preset(soup, "saliency:3", floor=0.05)
    salient = np.sort(best_views(soup, 3, "saliency"))
    np.testing.assert_array_equal(np.flatnonzero(p_v > 0.1), salient)
    np.testing.assert_allclose(np.sort(p_v)[-3:], 0.95 / 3, rtol=1e-12)


def plus_x_weights(result, path) -> str:
    """Write weight 1 on the view along +x and 0 elsewhere, as .npy or text by the suffix."""
    weights = np.zeros(len(result.viewpoints))
    weights[np.argmax(result.viewpoints[:, 0])] = 1.0
    (np.save if path.suffix == ".npy" else np.savetxt)(path, weights)
    return str(path)


def test_the_important_view_lights_the_side_it_sees(cube, tmp_path):
    """A one-hot weight file on the +x view: the +x side is white, the other sides nearly black
    under the linear tone. Under the equalised one they are mid-grey: their ten PMIs lie within
    0.01 bits, so each has the two lit faces and about half of the ten below it."""
    weights = importance_preset(cube, plus_x_weights(cube, tmp_path / "w.txt"))
    lit = cube.reweighted(weights, tone="linear")
    assert lit.ao_face[[2, 3]].min() > 0.999
    assert lit.ao_face[np.r_[0:2, 4:12]].max() < 0.01
    equalised = cube.reweighted(weights, tone="equalised").ao_face
    assert equalised[[2, 3]].min() > 0.999
    assert (np.abs(equalised[np.r_[0:2, 4:12]] - 0.5) < 0.1).all()


def test_the_floor_keeps_every_seen_face_defined(cube, tmp_path):
    """Without the floor, the faces the important view does not see would drop out as unseen:
    the view along +x sees the two triangles of the +x side and the other four sides edge-on,
    with no area, so 12 - 2 = 10 faces are unseen."""
    path = plus_x_weights(cube, tmp_path / "w.npy")
    floored = cube.reweighted(importance_preset(cube, path))
    bare = cube.reweighted(importance_preset(cube, path, floor=0.0))
    assert floored.unseen_faces == cube.unseen_faces == 0 and np.isfinite(floored.pmi).all()
    assert bare.unseen_faces == 10


@pytest.mark.parametrize("spec, message", [
    ("most", "unknown importance 'most'"),
    ("best:0", r"N must be an integer in 1\.\.42"),
    ("best:43", r"N must be an integer in 1\.\.42"),
    ("saliency:-1", r"N must be an integer in 1\.\.42"),
    ("best:two", r"N must be an integer in 1\.\.42"),
])
def test_bad_presets_raise_a_clear_value_error(soup, spec, message):
    with pytest.raises(ValueError, match=message):
        importance_preset(soup, spec)


@pytest.mark.parametrize("content, message", [
    ("1\n2\n3\n", "one value per viewpoint"),
    ("1\n" * 41 + "-1\n", "non-negative"),
    ("1\n" * 41 + "nan\n", "finite"),
    ("0\n" * 42, "no weight"),
    ("heavy\n" * 42, "not a weight file"),
])
def test_bad_weight_files_raise_a_clear_value_error(soup, tmp_path, content, message):
    path = tmp_path / "weights.txt"
    path.write_text(content)
    with pytest.raises(ValueError, match=message):
        importance_preset(soup, str(path))


@pytest.mark.parametrize("floor", [-0.1, 1.0, np.nan])
def test_a_floor_outside_zero_to_one_is_refused(soup, floor):
    with pytest.raises(ValueError, match=r"floor weight must lie in \[0, 1\)"):
        importance_preset(soup, "best:1", floor=floor)


def test_the_floor_goes_to_the_unweighted_views_that_see_the_mesh_and_none_to_blind_ones():
    a_v = np.array([5.0, 5.0, 0.0, 5.0, 2.0])
    p_v = floored(np.array([3.0, 0.0, 7.0, 0.0, 1.0]), a_v, 0.1)
    np.testing.assert_allclose(p_v, [0.9 * 0.75, 0.05, 0.0, 0.05, 0.9 * 0.25], rtol=1e-12)
    everyone = floored(np.array([1.0, 1.0, 1.0, 1.0, 2.0]), a_v, 0.1)  # nobody to floor
    np.testing.assert_allclose(everyone, [0.2, 0.2, 0.0, 0.2, 0.4], rtol=1e-12)


def test_a_sub_pixel_view_without_weight_shares_the_floor():
    """Sub-pixel counts: a view that sees 0.5 pixels sees the mesh, so it gets its floor share."""
    p_v = floored(np.array([1.0, 0.0, 0.0]), np.array([4.0, 0.5, 0.0]), 0.1)
    np.testing.assert_allclose(p_v, [0.9, 0.1, 0.0], rtol=1e-12)


def test_weight_files_up_to_one_mebibyte_are_read_and_larger_ones_refused(tmp_path):
    path = tmp_path / "weights.txt"
    path.write_text("1\n" * (1 << 19))  # exactly 1 MiB
    assert read_weights(path).shape == (1 << 19,)
    path.write_text("1\n" * (1 << 19) + " ")
    with pytest.raises(ValueError) as refused:
        read_weights(path)
    assert str(refused.value) == (f"{path}: 1,048,577 bytes, too large for a weight file (at "
                                  "most 1,048,576)")


def test_a_pickled_npy_file_is_never_loaded(tmp_path):
    """np.load with pickles would run code from the file: an object array is not weights."""
    path = tmp_path / "weights.npy"
    np.save(path, np.array([1.0] * 42, dtype=object), allow_pickle=True)
    with pytest.raises(ValueError) as refused:
        read_weights(path)
    assert str(refused.value) == (f"{path}: not a weight file (one number per line, or a .npy "
                                  "array of numbers)")


def test_n_may_be_every_view():
    check_importance("best:42", 42)
    check_importance("saliency:42", 42)


@pytest.mark.parametrize("spec, message", [
    ("most", "unknown importance 'most': expected all, best:N, saliency:N or a file of one "
             "weight per viewpoint (text or .npy)"),
    ("best:43", "importance 'best:43': N must be an integer in 1..42"),
])
def test_bad_presets_are_said_exactly(soup, spec, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        importance_preset(soup, spec)


def test_a_name_no_folder_can_hold_is_an_unknown_importance_not_an_error():
    spec = "x" * 300
    with pytest.raises(ValueError, match=f"^unknown importance '{spec}': expected all, "):
        check_importance(spec, 42)


def test_a_weight_file_that_is_a_folder_or_a_device_is_refused_as_such(tmp_path):
    device = "/dev/zero: not a regular file (a device, pipe or socket)"
    for spec, message in ((str(tmp_path), f"{tmp_path}: is a folder, not a file"),
                          ("/dev/zero", device)):
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            check_importance(spec, 42)


def test_a_weight_file_replaced_while_it_is_read_gives_the_weights_of_the_one_opened(
        tmp_path, monkeypatch):
    path, other = tmp_path / "w.txt", tmp_path / "other.txt"
    path.write_text("1\n2\n")
    other.write_text("7\n")
    loadtxt = np.loadtxt

    def replaced_first(source, **options):
        os.replace(other, path)
        return loadtxt(source, **options)

    monkeypatch.setattr(np, "loadtxt", replaced_first)
    np.testing.assert_array_equal(read_weights(path), [1.0, 2.0])


def test_a_weight_file_is_read_once_so_a_swap_after_its_check_cannot_slip_in(soup, tmp_path,
                                                                          monkeypatch):
    path = tmp_path / "w.txt"
    path.write_text("1\n" * 42)
    reads = []

    def swapped_after_the_first_read(file):
        reads.append(file)
        return np.ones(42 if len(reads) == 1 else 41)

    monkeypatch.setattr(importance, "read_weights", swapped_after_the_first_read)
    assert importance_preset(soup, str(path)).shape == (42,) and len(reads) == 1


def test_a_floor_or_weights_refused_are_said_exactly(soup, tmp_path):
    with pytest.raises(ValueError, match=r"^the floor weight must lie in \[0, 1\), got 1\.5$"):
        importance_preset(soup, "all", floor=1.5)
    path = tmp_path / "w.txt"
    path.write_text("0\n" * 42)
    message = f"importance '{path}': importance gives no weight to any view that sees the mesh"
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        importance_preset(soup, str(path))


def test_weights_whose_sum_overflows_are_refused_not_made_uniform(tmp_path):
    weights = tmp_path / "huge.txt"
    weights.write_text("1e308\n" * 42)
    with pytest.raises(ValueError, match="sum"):
        check_importance(str(weights), 42)


def test_a_complex_weight_file_is_refused_not_read_as_its_real_part(tmp_path):
    weights = tmp_path / "complex.npy"
    np.save(weights, np.ones(42) + 1j)
    with pytest.raises(ValueError, match="not a weight file"):
        check_importance(str(weights), 42)
