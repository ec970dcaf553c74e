"""Nested levels of the viewpoint sphere (SPEC §1) for a run that chooses its own view count: it
goes up the levels, rendering only each level's new views, until the error it estimates for the
level's map (from how far the map moved between levels) reaches a target."""
from __future__ import annotations

import numbers

import numpy as np

from .sphere import COUNTS, level_of

# Views of a run with neither viewpoints nor quality: the fewest that reach mean |dAO| <= 0.02
# and p99 <= 0.08 against the converged map on every real scan measured at 1280x960 (162 views
# miss on beast and beast subdivided to 1 M and 4 M faces; docs/benchmarks.md, "Time to a
# converged map"), and rank with ray-traced AO at 0.9 or more (162: nefertiti 0.886, bunny 0.890).
DEFAULT_VIEWPOINTS = 642
QUALITY_VIEWPOINTS = 2562  # the most views a quality run goes up to, unless viewpoints says
P99_FACTOR = 4.0  # a level has settled when its p99 error is at most this x quality
# The error of level L (its map against the converged one) from the moves of its map from level
# L-1's, m, and of L-1's from L-2's: if each move is r x the one before, the moves still to come
# sum to m r / (1 - r), a geometric tail with r read from the last two moves. Measured on five
# scans at 320x240, 640x480 and 1280x960 against 10,242 views (docs/benchmarks.md, "The stopping
# rule"), the error is up to 0.81 x m at level 1 (beast at 1280x960; 0.89 x at p99 on the pits of
# tests/test_levels.py), and from level 2 up 0.73 x m (p99 0.98 x) at 162 views on beast at
# 1280x960, whose moves fall only 0.51-fold a level, 0.22 to 0.63 x m elsewhere. The floor covers
# levels whose last two moves fall faster than their error (nefertiti's 162 views: r 0.21, error
# 0.34 x m; lucy's 642 at 320x240: r 0.38, error 0.62 x m at p99).
FIRST_FALL = 0.5          # r at level 1, which has one move: an error that halves a level
SLOWEST_FALL = 0.75       # r at most (3 x m), also where the map moved more than before
LEAST_MOVE_RATIO = 0.65   # the estimate is at least this x m


def checked_quality(quality: float | None) -> float | None:
    """The target mean |dAO| as a float in (0, 1), or None; ValueError otherwise (strings and
    bools too)."""
    if quality is None:
        return None
    if isinstance(quality, (bool, np.bool_)) or not isinstance(quality, numbers.Real):
        raise ValueError(f"quality must be a target mean |dAO| between 0 and 1, got {quality!r}")
    if not 0.0 < quality < 1.0:
        raise ValueError(f"quality must be a target mean |dAO| strictly between 0 and 1, "
                         f"got {quality}")
    return float(quality)


def levels(viewpoints: int | None, quality: float | None) -> range:
    """The sphere levels a run goes through: only the level of `viewpoints` (default
    DEFAULT_VIEWPOINTS) without quality; with it, from level 0 up to that of `viewpoints`
    (default QUALITY_VIEWPOINTS)."""
    if viewpoints is None:
        viewpoints = DEFAULT_VIEWPOINTS if quality is None else QUALITY_VIEWPOINTS
    last = level_of(viewpoints)
    return range(last if quality is None else 0, last + 1)


def view_count(viewpoints: int | None, quality: float | None) -> int:
    """The most views a run of these options renders."""
    return COUNTS[levels(viewpoints, quality)[-1]]


def map_change(before: np.ndarray, after: np.ndarray) -> tuple[float, float]:
    """Mean and 99th percentile of |after - before|, two maps (N,) of one mesh."""
    moved = np.abs(after - before)
    return float(moved.mean()), float(np.percentile(moved, 99))


def estimated_error(moves: list[tuple[float, float]]) -> tuple[float, float]:
    """The error (mean, p99 of |dAO| against the converged map) of the vertex map of level
    len(moves), from `moves`, the `map_change` to each level's map from the level below's,
    levels 1 up to it: the sum of the moves still to come if each is r x the one before, the
    last move m x r / (1 - r) (mean and p99 alike), with r the mean move over the one before at
    most SLOWEST_FALL (FIRST_FALL at level 1), and at least LEAST_MOVE_RATIO x m."""
    last = moves[-1]
    if len(moves) == 1:
        fall = FIRST_FALL
    elif last[0] >= SLOWEST_FALL * moves[-2][0]:
        fall = SLOWEST_FALL
    else:
        fall = last[0] / moves[-2][0]
    ratio = max(LEAST_MOVE_RATIO, fall / (1 - fall))
    return ratio * last[0], ratio * last[1]


def settled(error: tuple[float, float], quality: float) -> bool:
    """Whether a map of error `error` (mean, p99) has reached the target `quality`: mean at most
    quality and p99 at most P99_FACTOR x quality."""
    mean, p99 = error
    return mean <= quality and p99 <= P99_FACTOR * quality
