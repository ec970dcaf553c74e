"""Textures seen in a picture: each covered pixel's UV from its face's wedge UVs, the texture
sampled there bilinearly, as a viewer's GL_LINEAR sampler does (no mipmaps), and pictures of
a mesh drawn through its texture (a baked asset)."""
from __future__ import annotations

import numpy as np
from PIL import Image

from .figures import LUMINANCE, Shade
from .npr import npr_image, palette_edges
from .render import Fragments


def pixel_uvs(fragments: Fragments, uvs: np.ndarray) -> np.ndarray:
    """UVs (P, 2) of the covered pixels: the wedge UVs (F, 3, 2) of each pixel's face weighted
    by its barycentric weights."""
    return np.einsum("pk,pkc->pc", fragments.weights, uvs[fragments.face[fragments.covered]])


def sample_bilinear(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """texture (H, W) or (H, W, C), row 0 the image's top, at UVs (P, 2) in the OBJ convention
    (u right, v up, texel centres at (i + 1/2) / W): (P,) or (P, C), clamped to the edge."""
    texture = np.asarray(texture, dtype=np.float64)
    height, width = texture.shape[:2]
    x = np.clip(uv[:, 0] * width - 0.5, 0.0, width - 1.0)
    y = np.clip((1.0 - uv[:, 1]) * height - 0.5, 0.0, height - 1.0)
    left, top = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    right, bottom = np.minimum(left + 1, width - 1), np.minimum(top + 1, height - 1)
    fx, fy = x - left, y - top
    if texture.ndim == 3:
        fx, fy = fx[:, None], fy[:, None]
    upper = texture[top, left] * (1.0 - fx) + texture[top, right] * fx
    lower = texture[bottom, left] * (1.0 - fx) + texture[bottom, right] * fx
    return upper * (1.0 - fy) + lower * fy


def textured(fragments: Fragments, uvs: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """The texture (H, W[, C]) seen at the covered pixels through wedge UVs (F, 3, 2)."""
    return sample_bilinear(texture, pixel_uvs(fragments, uvs))


def textured_picture(fragments: Fragments, faces: np.ndarray, uvs: np.ndarray,
                     texture: np.ndarray, shade: Shade = "ao",
                     palette: np.ndarray | None = None) -> Image.Image:
    """One view of a mesh drawn through its texture (H, W, 3) and wedge UVs (F, 3, 2): the
    texture as it is ('ao'), times the Lambert term ('ao+lambert'), each face flat in the mean
    of its pixels ('faces'), or with a palette (K, 3) the NPR relighting of its luminance."""
    colours = textured(fragments, uvs, texture)
    if palette is not None:
        levels = colours @ LUMINANCE
        return npr_image(fragments, levels, palette, palette_edges(levels, len(palette)))
    if shade == "faces":
        seen = fragments.face[fragments.covered]
        count = np.bincount(seen, minlength=len(faces))
        means = np.stack([np.bincount(seen, colours[:, c], len(faces)) for c in range(3)],
                         axis=1) / np.maximum(count, 1)[:, None]
        return fragments.image(means[seen])
    if shade == "ao+lambert":
        colours = colours * fragments.lambert()[:, None]
    return fragments.image(colours)
