"""Colour ambient occlusion (paper, formula 12): coloured lights at the viewpoints.

I_a(o, V) = sum_v I(o, v) (1 - c_a(v)) per channel a, with the matrix element
I(o, v) = p(v|o) log2(p(v|o) / p(v)). The three channels are clipped and normalised together
(the result's clip percentiles and tone over all channels and seen faces, in bits of the grey
map: divided by the lights' mean darkness) and inverted like the grey map, so a uniform colour
gives the grey map and a face that sees red views comes out red.
"""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import PIL.Image
import scipy.sparse

from ..engine.channel import posterior_matrix
from ..engine.occlusion import face_to_vertex, occlusion_from_pmi, smooth_vertex_values
from ..files import existing_file

if TYPE_CHECKING:
    from ..engine.api import Result


def checked_colours(colours: np.ndarray, views: int) -> np.ndarray:
    """Colours (V, 3) as float64 in [0, 1], or ValueError."""
    colours = np.asarray(colours, dtype=np.float64)
    if colours.shape != (views, 3):
        raise ValueError(f"colours must be one RGB triple per viewpoint, shape ({views}, 3), "
                         f"got {colours.shape}")
    if not (np.isfinite(colours).all() and (colours >= 0).all() and (colours <= 1).all()):
        raise ValueError("colours must be finite values in [0, 1]")
    return colours


MAX_IMAGE_PIXELS = 1 << 24  # 16.8 Mpx, 8192 x 2048 and more than a 642-view sphere can tell


def open_colour_image(image: str | Path | PIL.Image.Image) -> PIL.Image.Image:
    """The image, opened lazily (only its header read), or ValueError for a file that is no
    image or holds more than MAX_IMAGE_PIXELS pixels (decompression bombs included)."""
    if isinstance(image, PIL.Image.Image):
        opened = image
    else:
        path = existing_file(image)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", PIL.Image.DecompressionBombWarning)
                opened = PIL.Image.open(path)
        except (PIL.Image.DecompressionBombWarning, PIL.Image.DecompressionBombError):
            raise ValueError(f"{image}: image too large (a decompression bomb?)") from None
        except (OSError, ValueError) as error:
            raise ValueError(f"{image}: cannot read image ({type(error).__name__})") from None
    if opened.width * opened.height > MAX_IMAGE_PIXELS:
        raise ValueError(f"{image}: {opened.width}x{opened.height} = "
                         f"{opened.width * opened.height:,} pixels, more than a light image "
                         f"needs (at most {MAX_IMAGE_PIXELS:,})")
    return opened


def colours_from_image(image: str | Path | PIL.Image.Image, directions: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] (V, 3) of an equirectangular image at unit directions (V, 3).

    Direction (x, y, z) has longitude lon = atan2(x, z) in [-pi, pi] and latitude measured from
    +Y, theta = acos(y) in [0, pi]. It takes the nearest pixel of the W x H image: column
    floor(W (lon + pi) / (2 pi)) mod W, row min(floor(H theta / pi), H - 1), rows from the top.
    So the top row is +Y, the bottom row -Y, the centre column +Z, column W/4 is -X, 3W/4 is +X
    and the left and right edges are -Z. An image of more than MAX_IMAGE_PIXELS is refused.
    """
    opened = open_colour_image(image)
    try:
        rgb = opened.convert("RGB")
    except (OSError, ValueError) as error:
        raise ValueError(f"{image}: cannot read image ({type(error).__name__})") from None
    pixels = np.asarray(rgb, dtype=np.float64) / 255.0
    height, width = pixels.shape[:2]
    x, y, z = np.asarray(directions, dtype=np.float64).T
    longitude = np.arctan2(x, z)
    theta = np.arccos(np.clip(y, -1.0, 1.0))
    column = np.floor(width * (longitude + np.pi) / (2.0 * np.pi)).astype(np.int64) % width
    row = np.minimum(np.floor(height * theta / np.pi).astype(np.int64), height - 1)
    return pixels[row, column]


def information_matrix(result: "Result") -> scipy.sparse.csr_array:
    """I(o, v) = p(v|o) log2(p(v|o) / p(v)) as a sparse (V, F) array; its columns sum to PMI."""
    element = posterior_matrix(result.counts(), result.channel)
    element.data *= np.log2(element.data / result.p_v[element.tocoo().row])
    return element


def colour_ambient_occlusion(result: "Result", colours: np.ndarray) -> np.ndarray:
    """Colour AO per face (F, 3) in [0, 1] for light colours (V, 3) in [0, 1]; unseen faces 0."""
    colours = checked_colours(colours, len(result.viewpoints))
    channels = information_matrix(result).T @ (1.0 - colours)  # I_a(o, V), (F, 3)
    channels[~result.seen] = np.nan
    # in bits of the grey map: over the mean darkness of the lights, weighted by p(V), so that a
    # tone with a width in bits (equalised) sees a uniform colour's channels as PMI itself
    darkness = float(result.p_v @ (1.0 - colours).mean(axis=1))
    if darkness > 0:
        channels /= darkness
    # occlusion_from_pmi clips and normalises over everything finite it is given: all channels
    return occlusion_from_pmi(channels.ravel(), result.clip, result.tone).reshape(-1, 3)


def vertex_colours(result: "Result", face_colours: np.ndarray, smooth: int = 0) -> np.ndarray:
    """Face colours (F, 3) moved to the vertices (N, 3) like the grey map: area-weighted
    face-to-vertex transfer per channel over the seen faces, then `smooth` vertex smoothing
    passes on the seen faces' mesh (`Result.ao_vertex`)."""
    seen = result.seen
    transferred = (face_to_vertex(result.vertices, result.faces, channel, seen)
                   for channel in np.asarray(face_colours, dtype=np.float64).T)
    return np.stack([smooth_vertex_values(result.faces, values, smooth, seen)
                     for values in transferred], axis=1)
