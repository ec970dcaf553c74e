"""Viewpoint importance (paper, Figure 7): input distributions p(V) that light the mesh from chosen
views. PMI recomputed with such a p(V) (`Result.reweighted`) is low, hence bright, on the faces the
important views see.

Views outside the chosen ones keep a floor: together they share `floor` of p(V) (default 1 %),
split evenly among those that see the mesh, and the chosen views share the rest. Without it a
face that only unimportant views see would have p(o) = 0, an undefined PMI, and turn black as if
no view saw it; with it that face gets a high but defined PMI and stays comparable.
"""
from __future__ import annotations

import io
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..engine.channel import checked_importance, view_probabilities
from ..files import read_at_most
from .views import best_views, representative_views

if TYPE_CHECKING:
    from ..engine.api import Result

FLOOR = 0.01
MAX_WEIGHT_FILE_BYTES = 1 << 20  # 10,242 views (the finest sphere) need a few kB
PRESETS = "all, best:N, saliency:N or a file of one weight per viewpoint (text or .npy)"


def floored(weights: np.ndarray | None, a_v: np.ndarray, floor: float) -> np.ndarray:
    """p(V) (V,) from non-negative weights (V,), None for projected areas: views that see the
    mesh with weight 0 share `floor`, the weighted ones share 1 - floor in proportion to their
    weights, blind views get 0."""
    p_v = view_probabilities(a_v, weights)
    rest = (a_v > 0) & (p_v == 0)
    if rest.any():
        p_v = p_v * (1.0 - floor)
        p_v[rest] = floor / rest.sum()
    return p_v


def read_weights(path: Path) -> np.ndarray:
    """Weights from a .npy file or a text file with one number per line (at most
    MAX_WEIGHT_FILE_BYTES, read once). An error never quotes the file: it may be anything."""
    data = read_at_most(path, MAX_WEIGHT_FILE_BYTES, "a weight file")
    try:
        weights = (np.load(io.BytesIO(data), allow_pickle=False) if path.suffix == ".npy"
                   else np.loadtxt(io.StringIO(data.decode()), ndmin=1))
        if np.asarray(weights).dtype.kind not in "biuf":   # complex, strings, records
            raise TypeError
        return np.asarray(weights, dtype=np.float64)
    except (OSError, ValueError, TypeError, EOFError):
        raise ValueError(f"{path}: not a weight file (one number per line, or a .npy array "
                         "of numbers)") from None


def check_importance(spec: str, views: int) -> np.ndarray | None:
    """ValueError unless `spec` is a preset or a readable file of `views` weights; cheap, so
    it runs before any mesh is read. Returns the file's weights (V,), None for a preset."""
    preset = re.fullmatch(r"(best|saliency):(.*)", spec)
    if spec == "all":
        return None
    if preset:
        if not re.fullmatch(r"\d+", preset.group(2)) or not 1 <= int(preset.group(2)) <= views:
            raise ValueError(f"importance {spec!r}: N must be an integer in 1..{views}")
        return None
    if not os.path.exists(spec):   # False, too, for a name no folder can hold
        raise ValueError(f"unknown importance {spec!r}: expected {PRESETS}")
    weights = read_weights(Path(spec))   # a folder or a device says so
    if weights.shape != (views,):
        raise ValueError(f"{spec}: {weights.size} weights for {views} viewpoints (one value "
                         "per viewpoint)")
    try:
        return checked_importance(weights, views)
    except ValueError as error:
        raise ValueError(f"{spec}: {error}") from None


def importance_preset(result: "Result", spec: str, *, floor: float = FLOOR) -> np.ndarray:
    """p(V) (V,) summing to 1 for an importance spec, to give `Result.reweighted` or `compute`.

    "all": the plain p(V), projected areas normalised (the paper's equal importance on every
    view), so the map is exactly the plain one. "best:N": equal importance on the greedy
    representative set of N views (`representative_views`; "best:1" is the minimum-VMI view).
    "saliency:N": equal importance on the N views of most viewpoint saliency. Anything else is a
    path to V weights (text, one per line, or .npy). Views outside the chosen ones keep `floor`
    of p(V) in total (see the module docstring); for "all" the floor has nothing to do.
    """
    if not (np.isfinite(floor) and 0.0 <= floor < 1.0):
        raise ValueError(f"the floor weight must lie in [0, 1), got {floor}")
    views = len(result.viewpoints)
    # a file's weights, read once and checked; None for "all": p(V) by projected area
    weights = check_importance(spec, views)
    preset = re.fullmatch(r"(best|saliency):(\d+)", spec)
    if preset:
        kind, count = preset.group(1), int(preset.group(2))
        chosen = (representative_views(result, count)[0] if kind == "best"
                  else best_views(result, count, by="saliency"))
        weights = np.zeros(views)
        weights[chosen] = 1.0
    try:
        return floored(weights, result.a_v, floor)
    except ValueError as error:
        raise ValueError(f"importance {spec!r}: {error}") from None
