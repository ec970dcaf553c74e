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
# The error of level L (its map against the converged one) from the move of its map from level
# L-1's: Richardson's error(L) = move / (r - 1) for an error falling r-fold a level, with r the
# slowest fall measured from level 2 up (beast, 2.7) and these ratios the largest measured error /
# move on five meshes at 640x480 and 1280x960 (0.51 and 0.71) with a margin (docs/benchmarks.md,
# "The stopping rule"): the estimate was at least the true error on every one of them. Since
# SPEC §3's cell test beast's 162-view map at 1280x960 is 0.71 x its move (an estimate 0.85 x
# its error): the fit is due again (docs/benchmarks.md says what it needs).
MOVE_RATIO = 0.6         # levels 2 and up (162 views and more)
FIRST_MOVE_RATIO = 0.8   # level 1 (42 views), from the move from 12 views' map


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


def estimated_error(moved: tuple[float, float], level: int) -> tuple[float, float]:
    """The error (mean, p99 of |dAO| against the converged map) of level `level`'s vertex map,
    from `moved`, the `map_change` to it from level `level` - 1's: MOVE_RATIO x moved
    (FIRST_MOVE_RATIO x moved at level 1)."""
    ratio = FIRST_MOVE_RATIO if level == 1 else MOVE_RATIO
    return ratio * moved[0], ratio * moved[1]


def settled(error: tuple[float, float], quality: float) -> bool:
    """Whether a map of error `error` (mean, p99) has reached the target `quality`: mean at most
    quality and p99 at most P99_FACTOR x quality."""
    mean, p99 = error
    return mean <= quality and p99 <= P99_FACTOR * quality
