"""SPEC §1: the viewpoint sphere is the subdivided icosahedron, nested level by level."""
import numpy as np
import pytest

from vbao_mesh.engine.cameras import Cameras
from vbao_mesh.engine.sphere import COUNTS, level_of, viewpoint_directions


def test_level_l_has_10_times_4_to_the_l_plus_2_points():
    assert COUNTS == (12, 42, 162, 642, 2562, 10242)
    for level, count in enumerate(COUNTS):
        assert viewpoint_directions(level).shape == (count, 3)


def test_a_level_and_its_count_give_the_same_sphere():
    for level, count in enumerate(COUNTS):
        assert level_of(count) == level
        np.testing.assert_array_equal(viewpoint_directions(level), viewpoint_directions(count))


def test_levels_nest_in_order():
    for level in range(len(COUNTS) - 1):
        coarse, fine = viewpoint_directions(level), viewpoint_directions(level + 1)
        np.testing.assert_array_equal(fine[:len(coarse)], coarse)


@pytest.mark.parametrize("count", COUNTS)
def test_directions_are_unit_and_eyes_at_the_distance_asked_at_every_level(count):
    """Every direction has length 1 to 1e-15 and every eye of `Cameras.around` lies at k R from
    the centre, at all six levels: a direction of length 4 would put an eye 4 times as far."""
    directions = viewpoint_directions(count)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, rtol=0, atol=1e-15)
    centre, radius, k = np.array([1.0, -2.0, 0.5]), 3.0, 2.5
    cameras = Cameras.around(centre, radius, directions, k, (64, 48))
    np.testing.assert_allclose(np.linalg.norm(cameras.eyes - centre, axis=1), k * radius,
                               rtol=1e-14)


def test_directions_are_unit_distinct_and_evenly_spread():
    points = viewpoint_directions(162)
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 1.0, rtol=0, atol=1e-15)
    cosines = points @ points.T
    np.fill_diagonal(cosines, -1)
    nearest = np.arccos(np.clip(cosines.max(axis=1), -1, 1))
    assert nearest.min() > 0.7 * nearest.max()  # no clumps, no holes
    np.testing.assert_allclose(points.mean(axis=0), 0.0, atol=1e-12)


def test_directions_are_the_symmetric_icosahedron_at_level_0():
    points = viewpoint_directions(0)
    golden = (1 + 5 ** 0.5) / 2
    assert np.allclose(np.sort(np.abs(points), axis=1) * np.sqrt(1 + golden**2),
                       [0.0, 1.0, golden])


@pytest.mark.parametrize("bad", [100, 6, -1, 13, 163, 2.5, "162", True])
def test_other_counts_are_refused_with_the_valid_ones_listed(bad):
    with pytest.raises(ValueError, match="12, 42, 162, 642, 2562, 10242"):
        level_of(bad)
