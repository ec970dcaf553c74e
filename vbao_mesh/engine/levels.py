"""Nested levels of the viewpoint sphere (SPEC §1) for a run that chooses its own view count: it
goes up the levels, rendering only each level's new views, until its map moves less than a
target between two levels."""
from __future__ import annotations

import numbers

import numpy as np

from .sphere import COUNTS, level_of

DEFAULT_VIEWPOINTS = 162  # views of a run with neither viewpoints nor quality
QUALITY_VIEWPOINTS = 2562  # the most views a quality run goes up to, unless viewpoints says
P99_FACTOR = 4.0  # a level has settled when the 99th percentile moved at most this x quality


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


def settled(change: tuple[float, float], quality: float) -> bool:
    """Whether a map that moved by `change` (mean, p99) has reached the target `quality`: mean
    at most quality and p99 at most P99_FACTOR x quality."""
    mean, p99 = change
    return mean <= quality and p99 <= P99_FACTOR * quality
