"""Putting pictures together: captions, rows and columns of panels, a cold-to-warm colour map and
its colour bar. Text uses Pillow's default font only (no font files)."""
from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .render import BACKGROUND, to_bytes

CAPTION_HEIGHT = 16  # pixels of the strip above a panel that holds its caption
GAP = 4              # pixels between panels
TEXT = (20, 20, 20)
FILL = tuple(int(c) for c in to_bytes(np.asarray(BACKGROUND)))
# Cold (low) to warm (high), after Moreland's diverging cool-warm map.
RAMP = np.array([[0.230, 0.299, 0.754], [0.552, 0.690, 0.996], [0.866, 0.866, 0.866],
                 [0.958, 0.603, 0.482], [0.706, 0.016, 0.150]])
BAR_WIDTH = 16       # pixels


@lru_cache(maxsize=1)
def font() -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """Pillow's built-in default font."""
    return ImageFont.load_default()


def captioned(image: Image.Image, caption: str) -> Image.Image:
    """`image` below a strip holding `caption`, left-aligned."""
    framed = Image.new("RGB", (image.width, image.height + CAPTION_HEIGHT), FILL)
    framed.paste(image, (0, CAPTION_HEIGHT))
    ImageDraw.Draw(framed).text((2, 2), caption, fill=TEXT, font=font())
    return framed


def row(images: Sequence[Image.Image]) -> Image.Image:
    """Images side by side, GAP apart, top-aligned."""
    width = sum(image.width for image in images) + GAP * (len(images) - 1)
    joined = Image.new("RGB", (width, max(image.height for image in images)), FILL)
    x = 0
    for image in images:
        joined.paste(image, (x, 0))
        x += image.width + GAP
    return joined


def column(images: Sequence[Image.Image]) -> Image.Image:
    """Images one below the other, GAP apart, left-aligned."""
    return row([image.transpose(Image.Transpose.TRANSPOSE) for image in images]).transpose(
        Image.Transpose.TRANSPOSE)


def colour_ramp(values: np.ndarray) -> np.ndarray:
    """Values (n,) in [0, 1] as RGB (n, 3): cold blue for 0, warm red for 1."""
    stops = np.linspace(0.0, 1.0, len(RAMP))
    values = np.clip(values, 0.0, 1.0)
    return np.stack([np.interp(values, stops, RAMP[:, c]) for c in range(3)], axis=1)


def colour_bar(height: int, low: float, high: float, label: str) -> Image.Image:
    """A vertical key for `colour_ramp`, warm at the top: `high` at the top, `low` at the bottom,
    `label` (a name and unit) above. height in pixels."""
    bar = Image.fromarray(to_bytes(colour_ramp(np.linspace(1.0, 0.0, height)))[:, None, :]
                          .repeat(BAR_WIDTH, axis=1), "RGB")
    top, bottom = f"{high:.3f}", f"{low:.3f}"
    width = max(_text_width(label) + 2,
                BAR_WIDTH + 4 + max(_text_width(top), _text_width(bottom)))
    key = Image.new("RGB", (width, height + CAPTION_HEIGHT), FILL)
    key.paste(bar, (0, CAPTION_HEIGHT))
    canvas = ImageDraw.Draw(key)
    canvas.text((0, 2), label, fill=TEXT, font=font())
    canvas.text((BAR_WIDTH + 4, CAPTION_HEIGHT), top, fill=TEXT, font=font())
    canvas.text((BAR_WIDTH + 4, CAPTION_HEIGHT + height - 12), bottom, fill=TEXT, font=font())
    return key


def _text_width(text: str) -> int:
    return int(np.ceil(font().getlength(text)))
