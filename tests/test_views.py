"""Viewpoint selection: rankings by PMI(v), VMI and saliency, the greedy representative set, the
cameras handed out, and `vbao views`."""
import json
import types
import warnings

import numpy as np
import scipy.sparse
import pytest

import shapes
import vbao_mesh
from vbao_mesh.cli import main
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays
from vbao_mesh.applications.saliency import viewpoint_saliency
from vbao_mesh.applications.views import (best_views, check_index, parse_view, picture_camera,
                                          ranked_views, representative_views, view_camera,
                                          view_direction, view_scores, worst_views)
from vbao_mesh.engine.channel import information_channel

SMALL = dict(viewpoints=42, resolution=(160, 120))
SMALL_ARGS = ["--viewpoints", "42", "--resolution", "160x120"]


@pytest.fixture(scope="module")
def dragon():
    """Pixel-centre counts: the greedy set's merged VMI need not fall at every step in general
    (KL divergence is not monotone under mixing); on these counts it does."""
    return vbao_mesh.compute(*read_arrays(default_mesh_path()), subpixel=False, **SMALL)


@pytest.fixture(scope="module")
def flat_grid():
    """A flat grid in z = 0: the eight viewpoints with z = 0 see it edge-on and are blind."""
    return vbao_mesh.compute(*shapes.planar_grid(4), **SMALL)


def merged_vmi(result, views) -> float:
    """I(v^, O) of the merged view, densely from its definition."""
    counts = result.counts().toarray()[views].astype(float)
    p_v = result.p_v[views]
    p_o_given_merged = (p_v[:, None] * counts / result.a_v[views, None]).sum(axis=0) / p_v.sum()
    seen = p_o_given_merged > 0
    ratio = p_o_given_merged[seen] / result.p_o[seen]
    return float((p_o_given_merged[seen] * np.log2(ratio)).sum())


def test_a_view_that_sees_the_high_pmi_faces_ranks_above_one_that_does_not():
    """In a box open at the top, a plate above the floor is seen only through the opening: it has
    the highest PMI, the view from straight above sees it and ranks first, the one from below
    does not see it and ranks in the lower half."""
    r = vbao_mesh.compute(*shapes.box_with_hidden_plate(), **SMALL)
    plate = [10, 11]
    assert set(np.argsort(r.pmi)[-2:]) == set(plate)
    above, below = int(np.argmax(r.viewpoints[:, 1])), int(np.argmin(r.viewpoints[:, 1]))
    counts = r.counts().toarray()
    assert counts[above, plate].all() and not counts[below, plate].any()
    ranking = ranked_views(r, "pmi").tolist()
    assert ranking[0] == above and ranking.index(below) >= 21
    assert best_views(r, 1).tolist() == [above] == [r.best_view]


@pytest.mark.parametrize("by", ["pmi", "vmi", "saliency"])
def test_rankings_sort_their_score_and_put_blind_views_last(flat_grid, by):
    r = flat_grid
    blind = r.blind_views.tolist()
    assert blind == np.flatnonzero(r.viewpoints[:, 2] == 0).tolist() and len(blind) == 8
    score = dict(pmi=r.pmi_v, vmi=-r.vmi, saliency=viewpoint_saliency(r))[by]
    ranking = ranked_views(r, by)
    assert sorted(ranking.tolist()) == list(range(42)) and set(ranking[-8:]) == set(blind)
    assert (np.diff(score[ranking[:-8]]) <= 0).all()
    np.testing.assert_array_equal(best_views(r, 5, by), ranking[:5])
    np.testing.assert_array_equal(worst_views(r, 3, by), ranking[:-8][::-1][:3])
    assert len(worst_views(r, 42, by)) == 34  # only views that see the mesh can be worst


def test_greedy_set_starts_at_minimum_vmi_and_its_merged_vmi_falls_with_every_view(dragon):
    """Merging all the views gives p(O) itself, whose VMI is 0."""
    views, vmi = representative_views(dragon, 42)
    assert views[0] == np.argmin(dragon.vmi) and vmi[0] == pytest.approx(dragon.vmi.min())
    assert sorted(views.tolist()) == list(range(42))
    assert (np.diff(vmi) < 0).all()
    assert vmi[-1] == pytest.approx(0.0, abs=1e-12)
    for k in (2, 5, 17):
        assert vmi[k - 1] == pytest.approx(merged_vmi(dragon, views[:k]), rel=1e-9)


def test_each_greedy_step_picks_the_view_whose_merge_has_the_least_vmi(dragon):
    views, vmi = representative_views(dragon, 3)
    others = [v for v in range(42) if v not in views[:2]]
    candidates = [merged_vmi(dragon, [*views[:2], v]) for v in others]
    assert views[2] == others[int(np.argmin(candidates))]
    assert vmi[2] == pytest.approx(min(candidates), rel=1e-9)


def test_greedy_set_stops_once_the_merged_to_total_ratio_falls_below_the_threshold(dragon):
    views, vmi = representative_views(dragon, 42, ratio=0.2)
    ratios = vmi / dragon.mi
    assert 1 < len(views) < 42
    assert ratios[-1] < 0.2 and (ratios[:-1] >= 0.2).all()
    np.testing.assert_array_equal(views, representative_views(dragon, 42)[0][:len(views)])


def test_greedy_set_skips_views_without_weight(flat_grid):
    views, _ = representative_views(flat_grid, 42)
    assert len(views) == 34 and not set(views) & set(flat_grid.blind_views)


@pytest.mark.parametrize("orthographic", [True, False], ids=["default", "perspective"])
def test_a_views_camera_renders_exactly_what_the_channel_counted(dragon, orthographic):
    r = dragon if orthographic else vbao_mesh.compute(
        *read_arrays(default_mesh_path()), subpixel=False, orthographic=False, **SMALL)
    view = int(best_views(r, 1)[0])
    camera = view_camera(r, view)
    eye, target, up, forward = (np.array(camera[k]) for k in ("eye", "target", "up", "forward"))
    np.testing.assert_allclose(forward, (target - eye) / np.linalg.norm(target - eye))
    assert np.linalg.norm(up) == pytest.approx(1) and up @ forward == pytest.approx(0, abs=1e-12)
    assert camera["fovy_deg"] == pytest.approx(np.degrees(camera["fovy_rad"]))
    assert (camera["width"], camera["height"], camera["orthographic"]) == (160, 120, orthographic)
    assert camera["half_height"] == (r.radius if orthographic else None)
    counts = vbao_mesh.coverage(r.vertices, r.faces, eye[None], target, camera["fovy_rad"],
                                (camera["width"], camera["height"]), orthographic=orthographic,
                                subpixel=False)
    np.testing.assert_array_equal(counts.toarray()[0], r.counts().toarray()[view])
    json.dumps(camera)  # plain Python types only


@pytest.mark.parametrize("call, message", [
    (lambda r: ranked_views(r, "beauty"), "views are ranked by one of pmi, vmi, saliency; got "
                                          "'beauty'"),
    (lambda r: best_views(r, 0), "the number of views must be an integer in 1..42, got 0"),
    (lambda r: best_views(r, 43), "the number of views must be an integer in 1..42, got 43"),
    (lambda r: best_views(r, True), "the number of views must be an integer in 1..42, got True"),
    (lambda r: worst_views(r, 2.5), "the number of views must be an integer in 1..42, got 2.5"),
    (lambda r: representative_views(r, 3, ratio=1.5),
     "the stopping ratio I(v^, O) / I(V, O) must lie in [0, 1], got 1.5"),
    (lambda r: representative_views(r, 3, ratio=np.nan),
     "the stopping ratio I(v^, O) / I(V, O) must lie in [0, 1], got nan"),
    (lambda r: view_camera(r, 42), "view index must be an integer in 0..41, got 42"),
    (lambda r: view_camera(r, -1), "view index must be an integer in 0..41, got -1"),
])
def test_bad_view_requests_raise_a_clear_value_error(flat_grid, call, message):
    with pytest.raises(ValueError) as error:
        call(flat_grid)
    assert str(error.value) == message


def test_views_are_scored_by_the_pmi_they_see_unless_told_otherwise(flat_grid):
    r = flat_grid
    np.testing.assert_array_equal(view_scores(r), np.where(r.a_v > 0, r.pmi_v, -np.inf))
    np.testing.assert_array_equal(view_scores(r, "vmi"), np.where(r.a_v > 0, -r.vmi, -np.inf))


def test_an_orthographic_views_camera_has_the_half_height_r():
    r = vbao_mesh.compute(*shapes.cube(), viewpoints=12, resolution=(32, 24), orthographic=True)
    camera = view_camera(r, 3)
    assert camera["orthographic"] is True and camera["half_height"] == pytest.approx(r.radius)
    assert r.radius == pytest.approx(3 ** 0.5 / 2)


def test_a_pictures_camera_sits_three_radii_out_with_the_sphere_filling_the_height():
    vertices, faces = shapes.cube(2.0)
    camera = picture_camera(vertices + [1.0, 2.0, 3.0], faces, np.array([0.0, 0.6, 0.8]),
                            (64, 48))
    np.testing.assert_allclose(camera.eyes[0], [1.0, 2.0 + 3 * 0.6 * 3 ** 0.5,
                                                3.0 + 3 * 0.8 * 3 ** 0.5])
    np.testing.assert_allclose(camera.target, [1.0, 2.0, 3.0])
    assert camera.fovy == pytest.approx(2 * np.arcsin(1 / 3)) and camera.resolution == (64, 48)
    assert camera.orthographic is False


def test_vbao_views_json_lists_the_ranked_views_with_cameras(capsys):
    assert main(["views", str(default_mesh_path()), "--n", "3", "--by", "vmi", "--json",
                 *SMALL_ARGS]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["faces"], report["viewpoints"], report["by"]) == (10000, 42, "vmi")
    views = report["views"]
    assert [v["rank"] for v in views] == [1, 2, 3]
    assert views[0]["vmi"] <= views[1]["vmi"] <= views[2]["vmi"]
    assert set(views[0]["camera"]) == {"eye", "target", "up", "forward", "fovy_deg", "fovy_rad",
                                       "width", "height", "orthographic", "half_height"}
    assert views[0]["camera"]["width"] == 160


def test_vbao_views_prints_a_table_and_refuses_a_bad_count(capsys):
    assert main(["views", str(default_mesh_path()), *SMALL_ARGS]) == 0
    out = capsys.readouterr().out
    assert "views ranked by pmi (most PMI seen first)" in out
    assert ", orthographic, half-height 89.0859, image 160x120 px" in out
    assert len([line for line in out.splitlines() if line[:4].strip().isdigit()]) == 4
    assert main(["views", str(default_mesh_path()), "--projection", "perspective",
                 *SMALL_ARGS]) == 0
    assert "vertical fov 38.9424 deg" in capsys.readouterr().out
    assert main(["views", str(default_mesh_path()), "--n", "0", *SMALL_ARGS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1..42" in err


def test_by_default_one_view_is_ranked_by_pmi(flat_grid):
    r = flat_grid
    np.testing.assert_array_equal(ranked_views(r), ranked_views(r, "pmi"))
    assert best_views(r).tolist() == ranked_views(r, "pmi")[:1].tolist()
    assert worst_views(r).tolist() == worst_views(r, 1, "pmi").tolist()
    assert len(worst_views(r)) == 1


def test_a_view_that_sees_less_than_a_pixel_is_ranked_not_blind():
    """Sub-pixel counts: a view whose faces cover 0.5 pixels in all still sees the mesh."""
    result = types.SimpleNamespace(a_v=np.array([0.5, 3.0, 0.0]), pmi_v=np.array([2.0, 1.0, 0.0]),
                                   viewpoints=np.zeros((3, 3)))
    np.testing.assert_array_equal(view_scores(result), [2.0, 1.0, -np.inf])
    assert ranked_views(result).tolist() == [0, 1, 2]
    assert worst_views(result, 3).tolist() == [1, 0]


def test_a_stopping_ratio_is_a_strict_bound_and_may_be_one(flat_grid):
    """The set stops at the first view whose merged-to-total ratio is below `ratio` (I(V, O)
    here is below 1 bit); a ratio equal to a step's does not stop there; ratio 1 is allowed."""
    r = flat_grid
    assert r.mi < 1
    views, vmi = representative_views(r, 42)
    ratios = vmi / r.mi
    # a step whose ratio is below every earlier one's, and a later step's below that
    k = next(k for k in range(1, len(ratios)) if ratios[:k].min() > ratios[k] > ratios[k:].min())
    stopped, _ = representative_views(r, 42, ratio=ratios[k])
    assert len(stopped) == 1 + int(np.argmax(ratios < ratios[k])) > k + 1
    below, _ = representative_views(r, 42, ratio=float(np.nextafter(ratios[k], 1)))
    assert len(below) == k + 1
    assert len(representative_views(r, 42, ratio=1.0)[0]) == 1 + int(np.argmax(ratios < 1))


def test_no_warning_where_the_channel_carries_no_information():
    """I(V, O) = 0 (one face, every view sees only it): no ratio to compare, every view kept."""
    counts = scipy.sparse.csr_array(np.array([[3.0], [5.0], [2.0]]))
    channel = information_channel(counts)
    result = types.SimpleNamespace(viewpoints=np.zeros((3, 3)), counts=lambda: counts,
                                   channel=channel, p_o=channel.p_o, p_v=channel.p_v, mi=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        views, _ = representative_views(result, 3, ratio=0.5)
    assert sorted(views.tolist()) == [0, 1, 2]


def test_the_first_view_and_the_poles_are_views_too(flat_grid):
    assert view_camera(flat_grid, 0)["eye"] == flat_grid.cameras().eyes[0].tolist()
    np.testing.assert_array_equal(view_direction(0, flat_grid.viewpoints),
                                  flat_grid.viewpoints[0])
    assert parse_view("0,90") == (0.0, 90.0) and parse_view("10,-90") == (10.0, -90.0)


@pytest.mark.parametrize("call, message", [
    (lambda: parse_view("0,-90.5"), "view must be best, worst, a viewpoint index or AZ,EL in "
                                    "degrees (elevation -90..90), got '0,-90.5'"),
    (lambda: view_direction("worst", np.zeros((12, 3))),
     "the worst view needs PMI(v), which was not computed"),
    (lambda: view_direction(12, np.zeros((12, 3))),
     "viewpoint index 12 is out of range 0..11"),
])
def test_bad_picture_views_are_said_exactly(call, message):
    with pytest.raises(ValueError) as refused:
        call()
    assert str(refused.value) == message


def test_a_view_index_is_checked_against_the_sphere_its_viewpoints_name_and_nothing_else():
    """An index past the sphere --viewpoints names (a level or a count) is view_direction's
    error before any work; the last index passes; best, worst and angles need no sphere, and
    a --viewpoints that names no sphere is left for compute to name."""
    with pytest.raises(ValueError, match=r"^viewpoint index 42 is out of range 0\.\.41$"):
        check_index(42, 42)
    with pytest.raises(ValueError, match=r"^viewpoint index 12 is out of range 0\.\.11$"):
        check_index(12, 0)
    for view, viewpoints in [(41, 1), (11, 12), ("best", 42), ("worst", 1), ((30.0, 10.0), 42),
                             (0, 13), (50, 13)]:
        assert check_index(view, viewpoints) is None
