"""Visible-surface selection: find the faces that no viewpoint ever sees (removing them from a
MeshSet is `vbao_mesh.meshlab.clean.remove_hidden_faces`).

A face that covers no pixel in any view (p(o) = 0) is hidden from every direction of the sphere:
internal walls, inner shells, the insides of merged parts. The answer needs no threshold. A face
too small to win a pixel centre still counts its projected area wherever the sub-pixel test
sees it (docs/conventions.md §3), so small faces are not taken for hidden ones; a second run at
twice the resolution (on by default) only rules out the few whose test missed them, and the
removed faces whose projection is smaller than one pixel in every view are counted apart.
"""
from __future__ import annotations

import numpy as np

from ..engine.api import Result


def pixels_per_face(result: Result) -> np.ndarray:
    """Pixels each face covers over all views, sub-pixel areas included, (F,) float64."""
    return np.asarray(result.counts().sum(axis=0, dtype=np.float64)).ravel()


def seen_too_little(result: Result, min_pixels: int) -> np.ndarray:
    """Mask (F,) of the faces seen in fewer than `min_pixels` pixels over all views, where a
    face seen at all counts as at least one pixel (min_pixels = 1: the unseen faces)."""
    pixels = pixels_per_face(result)
    return np.where(pixels > 0, np.maximum(pixels, 1.0), 0.0) < min_pixels


def largest_projected_area(result: Result, which: np.ndarray) -> np.ndarray:
    """Largest area, over all views, of the projections of faces `which` (K,), in pixels^2."""
    cameras = result.cameras()
    corners = result.vertices[result.faces[which]]               # (K, 3, 3)
    largest = np.zeros(len(which))
    for eye, right, up, forward, scale in zip(cameras.eyes, *cameras.frames(), cameras.scales()):
        relative = corners - eye
        depth = relative @ forward if not cameras.orthographic else np.ones(corners.shape[:2])
        x, y = scale * (relative @ right) / depth, scale * (relative @ up) / depth
        area = 0.5 * np.abs((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0])
                            - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0]))
        np.maximum(largest, area, out=largest)
    return largest


def checked_min_pixels(min_pixels: int) -> None:
    """ValueError unless at least one pixel is asked for."""
    if min_pixels < 1:
        raise ValueError(f"min-pixels must be at least 1, got {min_pixels}")


def faces_to_remove(result: Result, min_pixels: int = 1, keep_subpixel: bool = False,
                    verification: Result | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Masks (F,) of the faces to remove and of the hidden faces smaller than one pixel in
    every view of `result`. Hidden: seen in fewer than `min_pixels` pixels over all views of
    `result` (`seen_too_little`), and of `verification` (the same views at a higher
    resolution) when given. Sub-pixel hidden faces are kept instead when `keep_subpixel`."""
    checked_min_pixels(min_pixels)
    hidden = seen_too_little(result, min_pixels)
    if verification is not None:
        hidden &= seen_too_little(verification, min_pixels)
    subpixel = np.zeros_like(hidden)
    subpixel[hidden] = largest_projected_area(result, np.flatnonzero(hidden)) < 1.0
    return (hidden & ~subpixel if keep_subpixel else hidden), subpixel
