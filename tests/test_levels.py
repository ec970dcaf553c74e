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
from vbao_mesh.engine.levels import (DEFAULT_VIEWPOINTS, FIRST_FALL, LEAST_MOVE_RATIO, P99_FACTOR,
                                     QUALITY_VIEWPOINTS, SLOWEST_FALL, estimated_error,
                                     map_change, settled)
from vbao_mesh.engine.mesh import used_vertices
from vbao_mesh.engine.occlusion import face_to_vertex
from vbao_mesh.engine.sphere import COUNTS
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays

SIZE = (64, 48)
CONSERVATIVE = 1.7  # the most a quality run's estimated error may exceed the true error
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
    first, second = estimated_error(moves[:1]), estimated_error(moves[:2])
    # the target the estimate of level 2 just reaches; that of level 1 must not
    quality = max(second[0], second[1] / P99_FACTOR)
    assert not settled(first, quality), (first, second)
    nested = vbao_mesh.compute(*torus, resolution=SIZE, quality=quality)
    assert nested.level == 2 and nested.quality == quality
    assert nested.estimated_error == pytest.approx(second, rel=1e-12)
    assert_same_bits(nested, direct[2])


@pytest.mark.parametrize("moves, factor", [
    ([(0.08, 0.3)], 1.0),                          # level 1: the fall assumed, FIRST_FALL
    ([(9.0, 9.0), (0.1, 0.4), (0.05, 0.2)], 1.0),  # halving: the tail is one more move
    ([(0.1, 0.4), (0.07, 0.2)], 0.7 / 0.3),        # slow: 0.7 a level
    ([(0.1, 0.4), (0.02, 0.1)], LEAST_MOVE_RATIO),  # fast: 0.25 / 0.75 < the floor
    ([(0.05, 0.2), (0.1, 0.3)], 3.0),              # growing: read as SLOWEST_FALL
    ([(0.0, 0.0), (0.01, 0.02)], 3.0),             # from a map that did not move
    ([(0.0, 0.0), (0.0, 0.0)], 3.0),
], ids=["first", "halving", "slow", "fast", "growing", "from-still", "still"])
def test_the_estimated_error_is_the_geometric_tail_of_the_moves_within_its_bounds(moves, factor):
    """The last move m times r / (1 - r), r its mean over the one before's, r at most
    SLOWEST_FALL, FIRST_FALL at level 1, and at least LEAST_MOVE_RATIO x m."""
    assert (FIRST_FALL, SLOWEST_FALL) == (0.5, 0.75) and 0 < LEAST_MOVE_RATIO < 1
    assert estimated_error(moves) == pytest.approx(tuple(factor * m for m in moves[-1]))


# docs/benchmarks.md, "The stopping rule": per scan and size, the moves of levels 1-4 from the
# level below (mean, p99, unsmoothed), then the errors of levels 1-4 against 10,242 views
RECORDED = {
    "beast 320x240": ((.0967, .318, .0484, .163, .0192, .066, .0055, .024),
                      (.0636, .197, .0220, .075, .0061, .027, .0023, .012)),
    "beast 640x480": ((.0987, .330, .0516, .172, .0233, .147, .0078, .028),
                      (.0743, .216, .0293, .147, .0083, .032, .0020, .013)),
    "beast 1280x960": ((.0979, .334, .0499, .169, .0255, .162, .0119, .038),
                       (.0789, .223, .0367, .166, .0133, .045, .0026, .019)),
    "bunny 320x240": ((.1470, .403, .0600, .226, .0191, .086, .0054, .026),
                      (.0690, .251, .0204, .091, .0058, .028, .0018, .009)),
    "bunny 640x480": ((.1495, .406, .0626, .230, .0195, .086, .0056, .027),
                      (.0719, .260, .0211, .094, .0059, .028, .0017, .007)),
    "bunny 1280x960": ((.1495, .409, .0645, .238, .0207, .091, .0052, .026),
                       (.0748, .267, .0216, .096, .0055, .027, .0015, .007)),
    "dragon 320x240": ((.0806, .261, .0270, .098, .0090, .034, .0030, .011),
                       (.0291, .106, .0097, .035, .0033, .013, .0012, .005)),
    "dragon 640x480": ((.0820, .263, .0269, .099, .0082, .033, .0024, .009),
                       (.0288, .105, .0087, .033, .0025, .010, .0008, .003)),
    "dragon 1280x960": ((.0816, .270, .0266, .098, .0081, .031, .0021, .008),
                        (.0285, .103, .0085, .032, .0023, .009, .0006, .002)),
    "lucy 320x240": ((.0777, .260, .0279, .104, .0106, .045, .0048, .023),
                     (.0313, .122, .0125, .055, .0056, .028, .0025, .015)),
    "lucy 640x480": ((.0800, .265, .0263, .100, .0085, .035, .0031, .013),
                     (.0280, .107, .0093, .038, .0034, .015, .0013, .007)),
    "lucy 1280x960": ((.0824, .273, .0268, .101, .0080, .033, .0025, .010),
                      (.0281, .108, .0085, .035, .0026, .011, .0009, .004)),
    "nefertiti 320x240": ((.1568, .467, .0363, .175, .0112, .059, .0041, .026),
                          (.0391, .192, .0123, .067, .0046, .030, .0018, .013)),
    "nefertiti 640x480": ((.1618, .475, .0353, .171, .0103, .053, .0036, .022),
                          (.0380, .186, .0115, .060, .0040, .024, .0015, .010)),
    "nefertiti 1280x960": ((.1677, .485, .0355, .174, .0101, .052, .0031, .018),
                           (.0385, .187, .0110, .056, .0034, .019, .0011, .007)),
}


@pytest.mark.parametrize("case", RECORDED)
def test_on_every_recorded_scan_the_estimate_is_at_least_the_true_error_and_no_target_is_missed(
        case):
    """Levels 1-4 of beast, the bunny, the dragon, lucy and nefertiti at 320x240, 640x480 and
    1280x960 (the error of level 4 reads low: it holds a quarter of 10,242's views); and a run
    that stops at the first settled estimate for 0.04, 0.03, 0.02 or 0.01 stops at a level
    whose true error reaches the target (or at 2562 views, the cap)."""
    moves, errors = (np.reshape(values, (-1, 2)) for values in RECORDED[case])
    estimates = [estimated_error([tuple(m) for m in moves[:level]]) for level in range(1, 5)]
    assert np.all(np.asarray(estimates) >= errors), (estimates, errors)
    for quality in (0.04, 0.03, 0.02, 0.01):
        stop = next((level for level in range(3) if settled(estimates[level], quality)), 3)
        assert stop == 3 or settled(errors[stop], quality), (quality, stop + 1)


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
    conservative (here 1.64x on the mean and 1.52x at p99: the dragon's moves fall 0.34-fold,
    whose tail, 0.51 x the move, is under the floor, LEAST_MOVE_RATIO x it; a fixed 0.6 x the
    move gave 1.51x, and the move itself, the estimate before any rule, 2.5x)."""
    dragon, (first, second, reference) = dragon_maps
    below, truth = map_change(first, reference), map_change(second, reference)
    quality = CONSERVATIVE * max(truth[0], truth[1] / P99_FACTOR)
    assert not settled(below, quality), (below, truth)
    result = vbao_mesh.compute(*dragon, viewpoints=642, resolution=DRAGON_SIZE, quality=quality)
    assert result.level == 2, (truth, result.estimated_error)
    for estimate, true in zip(result.estimated_error, truth):
        assert true <= estimate <= CONSERVATIVE * true, (result.estimated_error, truth)


@pytest.fixture(scope="module")
def pitted():
    """A block whose top, a 40 x 40 grid, has one vertex in ten (seeded) sunk 0.9 deep: narrow
    pits that views see into only from near their axis, so that their AO settles slowly as
    views are added (at SIZE the mean move falls 0.61-fold from 42 to 162 views, beast's at
    1280x960 0.51-fold, the dragon's 0.33-fold)."""
    heights = np.where(np.random.default_rng(3).random((41, 41)) < 0.1, -0.9, 0.0)
    return shapes.heightfield(heights)


def test_where_the_map_settles_slowly_the_estimated_error_still_bounds_the_true_error(pitted):
    """Capped at 42 and at 162 views with a target it cannot reach, a run reports the estimate
    of its cap's level; on the pits that is at least the level's true error against 2562 views,
    mean and p99 (true errors 0.65 and 0.57 x the mean move, 0.89 and 0.64 x the p99 move:
    a fixed 0.8 x and 0.6 x the move fell short; the geometric tail gives 1.0 x and 1.5 x)."""
    reference = vertex_map(vbao_mesh.compute(*pitted, viewpoints=2562, resolution=SIZE))
    for cap in (42, 162):
        result = vbao_mesh.compute(*pitted, viewpoints=cap, resolution=SIZE, quality=1e-9)
        truth = map_change(vertex_map(result), reference)
        (mean, p99), (true_mean, true_p99) = result.estimated_error, truth
        assert len(result.viewpoints) == cap
        assert mean >= true_mean and p99 >= true_p99, (cap, result.estimated_error, truth)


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
