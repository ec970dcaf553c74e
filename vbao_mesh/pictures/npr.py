"""Non-photorealistic relighting (the paper's Figure 9): AO through a palette, cel shading and
silhouette lines.

- Palette: K colours ordered from the most occluded to the most open. The AO levels of the
  mesh's vertices are split at their quantiles into K groups of equal size, so every colour
  covers an equal share of the vertices and lower AO always takes an earlier colour; a pixel
  takes the colour of its interpolated level.
- Cel shading: the headlight term |n . ray| cut at CEL_EDGES into bands of constant CEL_SHADES,
  which multiply the palette colour.
- Lines: a covered pixel is drawn in LINE_COLOUR when one of its four neighbours is background
  (the outline), lies farther along its ray by more than DEPTH_JUMP of this pixel's depth (an
  occluding contour, drawn on the near side), or has a shading normal more than CREASE_DEGREES
  away (a crease; both normals turned to face the camera first).
"""
from __future__ import annotations

import re

import numpy as np
from PIL import Image

from .render import Fragments

# Inspired by Coloroid's harmonic colour sets, not the licensed Coloroid system itself.
PALETTES = {
    "coloroid-warm": ("#3b1d2b", "#7d3232", "#c0643a", "#e9a64e", "#f8dc9c"),
    "coloroid-cool": ("#13203c", "#1f4e79", "#3a7ca5", "#84c1d6", "#daf0f2"),
}
CEL_EDGES = (0.5, 0.85)
CEL_SHADES = (0.55, 0.8, 1.0)
LINE_COLOUR = (0.08, 0.08, 0.08)
DEPTH_JUMP = 0.02
CREASE_DEGREES = 60.0
HEX_COLOUR = re.compile(r"#?([0-9a-f]{6})")


def parse_palette(text: str) -> np.ndarray:
    """A built-in palette name or a comma-separated list of at least two '#rrggbb' colours, as
    (K, 3) RGB in [0, 1]; ValueError otherwise."""
    entries = PALETTES.get(text.strip().lower()) or [part.strip() for part in text.split(",")]
    matches = [HEX_COLOUR.fullmatch(entry.lower()) for entry in entries]
    if len(entries) < 2 or not all(matches):
        raise ValueError(f"palette must be one of {', '.join(PALETTES)} or at least two colours "
                         f"like '#1b1b3a,#693668,#f84aa7', got {text!r}")
    return np.array([[int(m.group(1)[i:i + 2], 16) / 255.0 for i in (0, 2, 4)] for m in matches])


def palette_edges(vertex_levels: np.ndarray, count: int) -> np.ndarray:
    """The count - 1 quantiles (ascending) that split vertex levels (n,) into equal groups."""
    return np.quantile(vertex_levels, np.arange(1, count) / count)


def quantised(levels: np.ndarray, palette: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Palette colours (P, 3) for levels (P,): colour i between edges i - 1 and i."""
    return palette[np.searchsorted(edges, levels, side="right")]


def cel(fragments: Fragments) -> np.ndarray:
    """Quantised headlight shading (P,): CEL_SHADES by the band of |n . ray| between CEL_EDGES."""
    return np.asarray(CEL_SHADES)[np.searchsorted(CEL_EDGES, fragments.facing(), side="right")]


def lines(fragments: Fragments) -> np.ndarray:
    """Mask (P,) of the covered pixels that carry a silhouette or crease line."""
    depth = fragments.on_grid(fragments.depth, np.inf)
    facing = np.sign(np.einsum("pc,pc->p", fragments.normals, fragments.rays))[:, None]
    normals = fragments.on_grid(-facing * fragments.normals, 0.0)
    crease = np.cos(np.radians(CREASE_DEGREES))
    marked = np.zeros(depth.shape, dtype=bool)
    for shift, axis in ((1, 0), (-1, 0), (1, 1), (-1, 1)):
        # off the image the neighbour is NaN: the frame itself draws no line
        near_depth = _neighbour(depth, shift, axis, np.nan)
        near_normal = _neighbour(normals, shift, axis, np.nan)
        with np.errstate(invalid="ignore"):
            marked |= np.isinf(near_depth)
            marked |= near_depth - depth > DEPTH_JUMP * depth
            marked |= np.einsum("hwc,hwc->hw", normals, near_normal) < crease
    return marked[fragments.covered]


def _neighbour(grid: np.ndarray, shift: int, axis: int, fill: float) -> np.ndarray:
    """grid's neighbour value at each pixel, one pixel `shift` along `axis`; `fill` off-image."""
    moved = np.full_like(grid, fill)
    source = [slice(None)] * grid.ndim
    target = [slice(None)] * grid.ndim
    source[axis] = slice(max(shift, 0), grid.shape[axis] + min(shift, 0))
    target[axis] = slice(max(-shift, 0), grid.shape[axis] + min(-shift, 0))
    moved[tuple(target)] = grid[tuple(source)]
    return moved


def npr_image(fragments: Fragments, levels: np.ndarray, palette: np.ndarray,
              edges: np.ndarray) -> Image.Image:
    """The NPR picture: pixel AO levels (P,) through palette (K, 3) split at edges (K - 1,),
    cel shaded, with lines."""
    colours = quantised(levels, palette, edges) * cel(fragments)[:, None]
    colours[lines(fragments)] = LINE_COLOUR
    return fragments.image(colours)
