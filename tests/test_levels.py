"""Nested levels (issue 34, item 3): a run with `quality` goes up the sphere's levels rendering
only each level's new views, and its channel is, bit for bit, that of the level it reached
rendered at once, kept or streamed; it stops at the first level whose estimated error (from how far
its vertex map moved between levels) reaches the target, and reports that estimate, which bounds
the level's true error within a stated factor."""
from __future__ import annotations

import json

import numpy as np
import pymeshlab
import pytest

import shapes
import vbao_mesh
from vbao_mesh.cli.main import main
from vbao_mesh.engine import api, channel
from vbao_mesh.engine.levels import (DEFAULT_VIEWPOINTS, FIRST_MOVE_RATIO, MOVE_RATIO, P99_FACTOR,
                                     QUALITY_VIEWPOINTS, estimated_error, map_change, settled)
from vbao_mesh.engine.mesh import used_vertices
from vbao_mesh.engine.occlusion import face_to_vertex
from vbao_mesh.engine.sphere import COUNTS
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays

SIZE = (64, 48)
CONSERVATIVE = 1.6  # the most a quality run's estimated error may exceed the true error
DRAGON_SIZE = (160, 120)  # the dragon's: at 64x48 its error falls slower than at 640x480 up
FIELDS = ("viewpoints", "eyes", "a_v", "p_v", "p_o", "vmi", "pmi", "pmi_v", "seen", "ao_face")


@pytest.fixture(scope="module")
def torus():
    return shapes.torus(n=24)


@pytest.fixture(scope="module")
def counts_of_level_4(torus):
    return vbao_mesh.compute(*torus, viewpoints=2562, resolution=(32, 24),
                             keep_counts=True).counts()


def assert_same_bits(got, want):
    for name in FIELDS:
        assert getattr(got, name).tobytes() == getattr(want, name).tobytes(), name
    assert got.mi == want.mi


def batches_of(counts, first: int, last: int, size: int):
    """Rows first..last-1 of CSR counts in batches of `size` rows."""
    return [counts[start:min(start + size, last)] for start in range(first, last, size)]


@pytest.mark.parametrize("weighted", [False, True], ids=["area", "weights"])
def test_sums_continued_level_by_level_are_the_sums_of_each_level_summed_at_once(
        counts_of_level_4, weighted):
    """Levels 3 and 4 cross runs of RUN_VIEWS: the sums read after each level (and the views
    of later levels added to them) are the bits `ordered_sum` gives for that level's views
    alone."""
    counts = counts_of_level_4
    weights = np.linspace(0.5, 2.0, 2562) if weighted else None
    assert COUNTS[3] > 2 * channel.RUN_VIEWS
    sums = channel.OrderedSums(weights)
    for level in range(5):
        first = COUNTS[level - 1] if level else 0
        sums.add(batches_of(counts, first, COUNTS[level], 7))   # batches across the runs' cuts
        direct = channel.ordered_sum(channel.in_blocks(counts[:COUNTS[level]]),
                                     None if weights is None else weights[:COUNTS[level]])
        now = sums.current()
        for name in ("a_v", "sum_a_log_a", "faces"):
            assert getattr(now, name).tobytes() == getattr(direct, name).tobytes(), (level, name)
    total = sums.total()
    assert total.faces.tobytes() == direct.faces.tobytes()


@pytest.mark.parametrize("keep_counts", [True, False, None], ids=["kept", "streamed", "budget"])
def test_a_quality_run_is_the_level_it_reached_rendered_at_once_bit_for_bit(
        torus, keep_counts, monkeypatch):
    """An unreachable target goes up to 642 views (past a run of RUN_VIEWS); kept, streamed,
    and kept until the budget (of 0 bytes) says stream."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)
    nested = vbao_mesh.compute(*torus, viewpoints=642, resolution=SIZE, quality=1e-9,
                               keep_counts=keep_counts)
    direct = vbao_mesh.compute(*torus, viewpoints=642, resolution=SIZE, keep_counts=True)
    assert nested.level == 3 and len(nested.viewpoints) == 642
    assert_same_bits(nested, direct)
    if keep_counts:
        for part in ("data", "indices", "indptr"):
            np.testing.assert_array_equal(getattr(nested.counts(), part),
                                          getattr(direct.counts(), part))
    else:
        assert nested.pixel_counts is None


@pytest.mark.parametrize("keep_counts", [True, False], ids=["kept", "streamed"])
def test_a_quality_run_of_the_visibility_measure_is_its_level_rendered_at_once(torus, keep_counts):
    """The visibility's running sums continue from level to level like the channel's."""
    nested = vbao_mesh.compute(*torus, viewpoints=642, resolution=SIZE, quality=1e-9,
                               measure="visibility", keep_counts=keep_counts)
    direct = vbao_mesh.compute(*torus, viewpoints=642, resolution=SIZE, measure="visibility")
    assert nested.level == 3
    assert_same_bits(nested, direct)
    assert nested.visibility.tobytes() == direct.visibility.tobytes()


def vertex_map(result) -> np.ndarray:
    used = used_vertices(result.faces, len(result.vertices))
    return face_to_vertex(result.vertices, result.faces, result.ao_face, result.seen)[used]


def test_a_quality_run_stops_at_the_first_level_whose_estimated_error_reaches_the_target(torus):
    """The error of a level is estimated from the move of its map from the level below's
    (`estimated_error`, of maps each level rendered at once); the run reports the estimate of
    the level it stopped at."""
    direct = [vbao_mesh.compute(*torus, viewpoints=level, resolution=SIZE) for level in range(4)]
    moves = [(np.abs(after - before).mean(), np.percentile(np.abs(after - before), 99))
             for before, after in zip(map(vertex_map, direct), map(vertex_map, direct[1:]))]
    first, second = estimated_error(moves[0], 1), estimated_error(moves[1], 2)
    # the target the estimate of level 2 just reaches; that of level 1 must not
    quality = max(second[0], second[1] / P99_FACTOR)
    assert not settled(first, quality), (first, second)
    nested = vbao_mesh.compute(*torus, resolution=SIZE, quality=quality)
    assert nested.level == 2 and nested.quality == quality
    assert nested.estimated_error == pytest.approx(second, rel=1e-12)
    assert_same_bits(nested, direct[2])


@pytest.mark.parametrize("level, ratio", [(1, FIRST_MOVE_RATIO), (2, MOVE_RATIO),
                                          (5, MOVE_RATIO)])
def test_the_estimated_error_is_the_move_from_the_level_below_times_a_measured_ratio(level, ratio):
    assert estimated_error((0.05, 0.2), level) == pytest.approx((0.05 * ratio, 0.2 * ratio))
    assert 0 < MOVE_RATIO < FIRST_MOVE_RATIO < 1


@pytest.fixture(scope="module")
def dragon_maps():
    """The bundled dragon at DRAGON_SIZE and the unsmoothed vertex maps of levels 1, 2 and 4,
    each level rendered at once."""
    dragon = read_arrays(default_mesh_path())
    return dragon, [vertex_map(vbao_mesh.compute(*dragon, viewpoints=count,
                                                 resolution=DRAGON_SIZE))
                    for count in (42, 162, 2562)]


def test_the_error_a_quality_run_estimates_bounds_its_true_error_within_a_factor(dragon_maps):
    """The true error of level 2 (162 views) is its vertex map's |dAO| against 2562 views'
    (mean, p99; the views are nested, and the error of a level nearer 2562 would read low).
    Asked for CONSERVATIVE x that (mean, and P99_FACTOR x at p99), which level 1 does not
    reach, a run stops at level 2, not later, and the error it estimates there is at least the
    true error and at most CONSERVATIVE x it: the estimate is safe and at most that
    conservative (here 1.51x since SPEC §3's cell test sharpened the 162-view map, 1.43x
    before; the move from level 1 alone, the estimate before the rule, is 2.5x the true
    error)."""
    dragon, (first, second, reference) = dragon_maps
    below, truth = map_change(first, reference), map_change(second, reference)
    quality = CONSERVATIVE * max(truth[0], truth[1] / P99_FACTOR)
    assert not settled(below, quality), (below, truth)
    result = vbao_mesh.compute(*dragon, viewpoints=642, resolution=DRAGON_SIZE, quality=quality)
    assert result.level == 2, (truth, result.estimated_error)
    for estimate, true in zip(result.estimated_error, truth):
        assert true <= estimate <= CONSERVATIVE * true, (result.estimated_error, truth)


def test_a_quality_run_that_reaches_its_cap_reports_the_last_move(torus):
    result = vbao_mesh.compute(*torus, viewpoints=42, resolution=SIZE, quality=1e-9)
    assert result.level == 1 and len(result.viewpoints) == 42
    assert result.estimated_error[0] > 1e-9
    only = vbao_mesh.compute(*torus, viewpoints=12, resolution=SIZE, quality=0.5)
    assert only.level == 0 and only.estimated_error is None


def test_without_quality_the_views_are_fixed_and_nothing_is_estimated(torus):
    result = vbao_mesh.compute(*torus, resolution=SIZE)
    assert (result.level, len(result.viewpoints)) == (3, DEFAULT_VIEWPOINTS)
    assert result.quality is None and result.estimated_error is None


def test_a_quality_run_goes_up_to_the_default_cap_and_reports_progress_per_level(torus):
    calls = []
    vbao_mesh.compute(*torus, resolution=(16, 12), quality=1e-9, keep_counts=True,
                      progress=lambda *call: calls.append(call))
    totals = sorted({total for _, total in calls})
    assert totals == [count for count in COUNTS if count <= QUALITY_VIEWPOINTS]
    assert calls[-1] == (QUALITY_VIEWPOINTS, QUALITY_VIEWPOINTS)
    assert all(done <= total for done, total in calls)


@pytest.mark.parametrize("quality", [0, 1, -0.1, 1.5, float("nan"), "0.02", True, [0.1]])
def test_a_target_outside_0_to_1_or_not_a_number_is_refused(torus, quality):
    with pytest.raises(ValueError, match="quality"):
        vbao_mesh.compute(*torus, resolution=SIZE, quality=quality)


def test_importance_with_a_quality_target_is_refused(torus):
    with pytest.raises(ValueError, match="importance needs a fixed number of views"):
        vbao_mesh.compute(*torus, resolution=SIZE, quality=0.1, importance=np.ones(162))


def test_the_filter_reports_the_level_reached_and_how_far_its_map_moved():
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.torus(n=24)))
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(quality=0.2, resolution=SIZE)
    result = vbao_mesh.compute(*shapes.torus(n=24), quality=0.2, resolution=SIZE)
    assert (report["level"], report["viewpoints"], report["quality"]) == (
        result.level, len(result.viewpoints), 0.2)
    assert report["estimated_error"] == list(result.estimated_error)
    fixed = meshset.compute_scalar_by_viewpoint_ambient_occlusion(resolution=SIZE)
    assert (fixed["level"], fixed["viewpoints"], fixed["estimated_error"]) == (
        3, DEFAULT_VIEWPOINTS, None)


def test_vbao_ao_with_quality_says_the_level_and_the_move_and_the_json_holds_them(
        tmp_path, capsys):
    source = tmp_path / "torus.ply"
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.torus(n=24)))
    meshset.save_current_mesh(str(source))
    result = vbao_mesh.compute(*read_arrays(source), quality=0.2, resolution=SIZE)
    words = ["--quality", "0.2", "--resolution", "64x48"]
    assert main(["ao", str(source), str(tmp_path / "a.ply"), *words]) == 0
    mean, p99 = result.estimated_error
    assert (f"quality 0.2: level {result.level} ({len(result.viewpoints)} views), estimated "
            f"error {mean:.4f} on average, {p99:.4f} at the 99th percentile") in \
        capsys.readouterr().out
    assert main(["ao", str(source), str(tmp_path / "b.ply"), *words, "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert (record["level"], record["estimated_error"]) == (result.level, [mean, p99])
    assert main(["ao", str(source), str(tmp_path / "c.ply"), "--quality", "1e-6",
                 "--viewpoints", "42", "--resolution", "64x48"]) == 0
    assert "the target is not reached within the views allowed (--viewpoints)" in \
        capsys.readouterr().out


def test_a_script_step_reads_quality_and_leaves_the_views_open_unless_it_names_them():
    def options(params: str) -> dict:
        step = mlx.parse_script("<!DOCTYPE FilterScript>\n<FilterScript>"
                                f'<filter name="{mlx.FILTER_NAME}">{params}</filter>'
                                "</FilterScript>")[0]
        return mlx._our_options(step)

    def param(name, kind, value):
        return f'<Param name="{name}" type="{kind}" value="{value}"/>'

    assert options("")["quality"] is None and options("")["viewpoints"] == DEFAULT_VIEWPOINTS
    open_views = options(param("quality", "RichFloat", "0.03"))
    assert (open_views["quality"], open_views["viewpoints"]) == (0.03, None)
    capped = options(param("quality", "RichFloat", "0.03") + param("viewpoints", "RichInt", "642"))
    assert (capped["quality"], capped["viewpoints"]) == (0.03, 642)
    with pytest.raises(ValueError, match="step 1 .*quality"):
        options(param("quality", "RichFloat", "2"))
    with pytest.raises(ValueError, match="step 1 .*importance needs a fixed number of views"):
        options(param("quality", "RichFloat", "0.03") + param("importance", "RichString", "all"))
