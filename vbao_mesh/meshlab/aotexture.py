"""AO textures as PNG images (SPEC §7): grey, stored linearly (byte = round(255 AO), or
round(65535 AO) at 16 bits), with no sRGB transfer and no gAMA, sRGB, iCCP or cHRM chunk that
would make a viewer decode the values as colours. Read back bounded, as a hostile file may be."""
from __future__ import annotations

import io
import warnings

import numpy as np
from PIL import Image

BITS = (8, 16)
MAX_TEXELS = 1 << 28   # 16384 x 16384: larger images are refused before they are decoded
COLOUR_CHUNKS = (b"gAMA", b"sRGB", b"iCCP", b"cHRM")


def check_bits(bits: int) -> int:
    """`bits` if a PNG texture may have it (8 or 16), else ValueError."""
    if bits not in BITS:
        raise ValueError(f"--bits must be 8 or 16, got {bits!r}")
    return bits


def png_bytes(texture: np.ndarray, bits: int = 8) -> bytes:
    """A grey PNG of texture (H, W), AO in [0, 1] with row 0 the image's top, at `bits` per
    texel, linear."""
    check_bits(bits)
    texture = np.asarray(texture, dtype=np.float64)
    if texture.ndim != 2 or not np.isfinite(texture).all():
        raise ValueError(f"an AO texture is a finite (H, W) array, got shape {texture.shape}")
    top = (1 << bits) - 1
    levels = np.round(np.clip(texture, 0.0, 1.0) * top)
    image = Image.fromarray(levels.astype(np.uint8 if bits == 8 else np.uint16))
    stream = io.BytesIO()
    image.save(stream, format="PNG", optimize=False)
    return stream.getvalue()


def png_levels(data: bytes, what: str) -> np.ndarray:
    """The first channel of the PNG or JPEG image `data` as float64 (H, W) in [0, 1]: the
    channel glTF's occlusion reads (image_colours says what is refused)."""
    return image_colours(data, what)[..., 0]


def image_colours(data: bytes, what: str) -> np.ndarray:
    """The PNG or JPEG image `data` as RGB float64 (H, W, 3) in [0, 1], row 0 the top (grey
    repeated, alpha dropped, 16 bits kept), or ValueError naming `what` for an image that is
    not one, is truncated or holds more than MAX_TEXELS texels (refused before decoding)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            image = Image.open(io.BytesIO(data))
            if image.width * image.height > MAX_TEXELS:
                raise ValueError(f"{what}: {image.width}x{image.height} texels, more than "
                                 f"{MAX_TEXELS:,}")
            if image.format not in ("PNG", "JPEG"):
                raise ValueError(f"{what}: a {image.format} image, not PNG or JPEG")
            image.load()
    except (OSError, SyntaxError, Image.DecompressionBombWarning,
            Image.DecompressionBombError) as error:
        raise ValueError(f"{what}: not a readable image ({error})") from None
    if image.mode in ("I;16", "I;16B", "I"):
        levels = np.asarray(image).astype(np.float64) / 65535.0
        return np.repeat(levels[..., None], 3, axis=2)
    return np.asarray(image.convert("RGB")).astype(np.float64) / 255.0
