"""Gutters (SPEC §7): the texels outside every UV triangle, filled so that bilinear filtering
and mipmaps never read black or a foreign chart into the surface. Those within `padding`
texels of the surface take the value of the nearest covered texel (its chart is the nearest
chart); the rest are filled pull-push: a pyramid of 2 x 2 averages of the known texels,
then each unknown texel takes its parent's value, from the coarsest level down."""
from __future__ import annotations

import numpy as np
import scipy.ndimage


def filled(values: np.ndarray, covered: np.ndarray, padding: int) -> np.ndarray:
    """values (H, W) float64, meaningful where `covered` (H, W) bool, with every other texel
    filled: nearest covered texel's value within `padding` texels (Euclidean distance between
    texel centres), pull-push beyond. Some texel must be covered."""
    distance, (rows, columns) = scipy.ndimage.distance_transform_edt(~covered,
                                                                     return_indices=True)
    near = distance <= padding
    result = np.where(near, values[rows, columns], 0.0)
    return pull_push(result, near)


def pull_push(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """values (H, W) with the texels not `known` (H, W) bool filled by pull-push: level k + 1
    holds, per 2 x 2 block of level k (an odd row or column padded as unknown), the mean of its
    known texels, known where any is; going back down, an unknown texel takes the value of its
    block at the level above. Known texels keep their values exactly."""
    levels = [(np.where(known, values, 0.0), known.astype(np.float64))]
    while max(levels[-1][0].shape) > 1:
        total, weight = (_block_sums(array) for array in levels[-1])
        levels.append((total, weight))
    below = None
    for total, weight in reversed(levels):
        mean = np.divide(total, weight, out=np.zeros_like(total), where=weight > 0)
        if below is not None:
            parent = np.repeat(np.repeat(below, 2, axis=0), 2, axis=1)[:mean.shape[0],
                                                                       :mean.shape[1]]
            mean = np.where(weight > 0, mean, parent)
        below = mean
    return np.where(known, values, below)


def _block_sums(array: np.ndarray) -> np.ndarray:
    """Sums of the 2 x 2 blocks of (H, W), padded with zeros to even sides."""
    height, width = array.shape
    padded = np.pad(array, ((0, height % 2), (0, width % 2)))
    return padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2).sum(axis=(1, 3))
