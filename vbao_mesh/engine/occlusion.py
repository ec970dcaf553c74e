"""The occlusion map (SPEC §5): PMI to AO per face through percentile clipping and a tone (the
linear map, or one that spreads the middle of the distribution; docs/tone.md), then MeshLab's
face-to-vertex transfer and vertex-quality smoothing, computed with the same weights as vcglib so
the results agree."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.special

from .mesh import border_edges, sides

DEFAULT_CLIP = (2.0, 98.0)  # percentiles of PMI over the seen faces, by face count (README)
TONES = ("linear", "equalised")
DEFAULT_TONE = "equalised"  # chosen by measurement on the real scans (docs/tone.md)
EQUALISED_WIDTH = 0.2  # bits: the standard deviation h of the Gaussian each PMI is spread into
LATTICE_STEPS = 16  # lattice points per h on which "equalised" counts the PMI
# PMI values closer than this (bits) are one value for every tone (conventions §5). PMI is
# differences of running sums over the views divided by p(o), minus log p(o) (channel.py): its
# rounding is at most 2^-53 per operation, times the terms in one running sum (runs of 256
# views, at most 41 runs at 10,242 views: under 2^9), times the bits of the terms (|log a| and
# log a_v at most 28 in images of at most 2^28 pixels with sub-pixel areas down to 2^-17,
# |log p(o)| at most 59: under 2^7 bits together), 2^-37 bits. The tolerance is 2^7 times
# that, and 2^23 times less than the hundredths of a bit by which real faces differ.
PMI_TOLERANCE = 2.0 ** -30


def checked_tone(tone: object) -> str:
    """The tone's name if it is one of TONES, else ValueError."""
    if not isinstance(tone, str) or tone not in TONES:
        raise ValueError(f"tone must be one of {', '.join(map(repr, TONES))}, got {tone!r}")
    return tone


def checked_clip(clip: object) -> tuple[float, float]:
    """(low, high) percentiles as floats with 0 <= low < high <= 100, or ValueError."""
    try:
        if isinstance(clip, (str, bytes)):
            raise TypeError
        low, high = (float(bound) for bound in clip)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ValueError(f"clip must be two percentiles (low, high), got {clip!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and 0.0 <= low < high <= 100.0):
        raise ValueError(f"clip must be percentiles with 0 <= low < high <= 100, got {clip!r}")
    return low, high


def occlusion_from_pmi(pmi: np.ndarray, clip: tuple[float, float] = DEFAULT_CLIP,
                       tone: str = DEFAULT_TONE) -> np.ndarray:
    """AO in [0, 1] per face (F,) from PMI in bits (F,); unseen (NaN) faces get 0.

    PMI is clipped at its `clip` = (low, high) percentiles over the seen faces; percentile p is
    the smallest seen PMI with at least p % of the seen faces at or below it (by face count, as
    MeshLab's histogram crop counts). tone "linear" normalises the clipped PMI to [0, 1] and
    inverts it (clip=(0, 100): the paper's literal min-max); "equalised" inverts the share of
    the seen faces between the low percentile and the face, each face's PMI spread over
    EQUALISED_WIDTH bits (`equalised_position`), but no more than the face's PMI above the low
    percentile has earned (`darkness_bound`). When the two percentiles coincide every seen
    face gets 1. The same as `fitted_tone(pmi, clip, tone).occlusion(pmi)`.

    Rounding is equality: PMI values closer than PMI_TOLERANCE (2^-30 bits, far above PMI's
    rounding, which grows with the views and the bits of its terms, and far below any real
    difference) are one value before the percentiles are taken, under every tone
    (`tied_within_tolerance`): they get the same AO, bit for bit, and a clip whose percentiles
    lie within it gives every seen face 1.
    """
    seen = np.isfinite(pmi)
    tied = tied_within_tolerance(pmi[seen])   # once, for the fit and the map alike
    return _fitted_on_tied(tied, clip, tone).occlusion_of_tied(seen, tied)


@dataclass(frozen=True)
class FittedTone:
    """The occlusion map fitted on the faces' PMI, to apply to any PMI values (the faces', or
    texels' that share the faces' scale): the tone's name, the clip's percentiles bottom and
    top in bits (NaN where no face is seen) and, for "equalised", its lattice of shares
    (`equalised_lattice`) over the M seen faces."""

    tone: str
    bottom: float
    top: float
    lattice: np.ndarray | None

    def occlusion(self, pmi: np.ndarray) -> np.ndarray:
        """AO in [0, 1], shape (n,), of PMI values in bits (n,) under this fit, values within
        PMI_TOLERANCE of each other tied first (`tied_within_tolerance`); NaN (unseen) gets 0,
        and so does every value of a fit on no seen face."""
        seen = np.isfinite(pmi)
        return self.occlusion_of_tied(seen, tied_within_tolerance(pmi[seen]))

    def occlusion_of_tied(self, seen: np.ndarray, values: np.ndarray) -> np.ndarray:
        """`occlusion` of PMI whose finite values, `seen` (n,) bool, are `values` (M,) tied
        already (`tied_within_tolerance` of them)."""
        ao = np.zeros(len(seen))
        if not len(values) or not np.isfinite(self.bottom):
            return ao
        bottom, top = self.bottom, self.top
        if top == bottom:
            ao[seen] = 1.0
        elif self.tone == "linear":
            ao[seen] = 1.0 - (np.clip(values, bottom, top) - bottom) / (top - bottom)
        else:
            excess = np.clip(values, bottom, top) - bottom
            ao[seen] = 1.0 - np.minimum(equalised_at(self.lattice, values, bottom, top),
                                        darkness_bound(excess))
        return ao


def fitted_tone(pmi: np.ndarray, clip: tuple[float, float] = DEFAULT_CLIP,
                tone: str = DEFAULT_TONE) -> FittedTone:
    """The clip's percentiles and the tone's parameters over the seen (finite) values of PMI
    (F,) in bits, tied within PMI_TOLERANCE, as `occlusion_from_pmi` computes them; ValueError
    for a bad clip or tone."""
    return _fitted_on_tied(tied_within_tolerance(pmi[np.isfinite(pmi)]), clip, tone)


def _fitted_on_tied(values: np.ndarray, clip: tuple[float, float], tone: str) -> FittedTone:
    """`fitted_tone` of PMI whose finite values, tied already, are `values` (M,)."""
    low, high = checked_clip(clip)
    tone = checked_tone(tone)
    if not len(values):
        return FittedTone(tone, math.nan, math.nan, None)
    bottom, top = np.percentile(values, [low, high], method="inverted_cdf")
    lattice = (equalised_lattice(values, bottom, top)
               if tone == "equalised" and top != bottom else None)
    return FittedTone(tone, float(bottom), float(top), lattice)


def tied_within_tolerance(values: np.ndarray) -> np.ndarray:
    """`values` (M,), finite bits, with rounding made equality: sorted, values each within
    PMI_TOLERANCE of the next form one group (equality is transitive, so a chain of them is one
    group), and every value of a group becomes the group's smallest. Monotone (a larger value
    never becomes smaller than a smaller one), and the same values in any order give the same
    values, bit for bit. PMI_TOLERANCE says why 2^-30 bits."""
    if not len(values):
        return values.copy()
    # equal values are one group in whatever order the sort leaves them: no need for a stable
    # sort, three times slower than numpy's default (vectorised) one
    order = np.argsort(values)
    ordered = values[order]
    starts = np.concatenate([[True], np.diff(ordered) > PMI_TOLERANCE])
    tied = np.empty_like(ordered)
    tied[order] = ordered[starts][np.cumsum(starts) - 1]
    return tied


def darkness_bound(excess: np.ndarray) -> np.ndarray:
    """The most "equalised" lets a face darken (F,), from its PMI's excess over the low
    percentile in bits (F,), >= 0: K(d) = s d^2 / (2 h) up to d = h, then s (d - h / 2), with
    h = EQUALISED_WIDTH and s = 1 / (h sqrt(2 pi)), the steepest the smoothed equalisation ever
    rises. Darkness is earned in bits: a face within h of the open faces is at most 0.2 dark
    (a tenth of a bit: 0.05), so a mesh whose PMI spans a few tenths of a bit stays light
    whatever its ranks, and K never rises faster than the equalisation may."""
    h = EQUALISED_WIDTH
    slope = 1.0 / (h * math.sqrt(2.0 * math.pi))
    return np.where(excess <= h, slope * excess * excess / (2.0 * h), slope * (excess - h / 2.0))


def equalised_position(values: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """T in [0, 1) for each of `values` (bits, shape (M,)) between `bottom` < `top`:
    T(x) = (S(x) - S(bottom)) / M with S(x) = sum over the values y of Phi((x - y) / h), the
    values' cumulative count once each is spread into a Gaussian of standard deviation
    h = EQUALISED_WIDTH bits, and x clipped to [bottom, top].

    Equalisation (T follows the values' ranks) where they are more than h apart, and never
    steeper than 0.4 per h bits, so differences far below h stay small whatever the
    distribution. Counted on the lattice bottom + k * h / LATTICE_STEPS: each value counts at
    its nearest lattice point (those more than 8 h outside [bottom, top] at 8 h), the Gaussian
    is cut at 8 h (Phi(-8) < 1e-15), and T between lattice points is interpolated linearly.
    Integer counts make it independent of the values' order; a running maximum keeps S
    non-decreasing where rounding might not, and capping each interpolated T at its interval's
    upper end keeps T non-decreasing across lattice points.
    """
    return equalised_at(equalised_lattice(values, bottom, top), values, bottom, top)


def equalised_lattice(values: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """T of `equalised_position` on its lattice bottom + k * h / LATTICE_STEPS, k = 0 ..
    ceil((top - bottom) / step), from the values (M,) it counts."""
    step = EQUALISED_WIDTH / LATTICE_STEPS
    margin = 8 * LATTICE_STEPS
    steps = math.ceil((top - bottom) / step)
    index = np.clip(np.rint((values - bottom) / step), -margin, steps + margin).astype(np.int64)
    counts = np.bincount(index + margin, minlength=steps + 2 * margin + 1).astype(np.float64)
    taps = scipy.special.ndtr(np.arange(-margin, margin + 1) / LATTICE_STEPS)
    near = np.convolve(counts, taps)[2 * margin:2 * margin + steps + 1]
    far_below = np.concatenate([[0.0], np.cumsum(counts)])[:steps + 1]
    below = np.maximum.accumulate(near + far_below)
    return (below - below[0]) / len(values)


def equalised_at(share: np.ndarray, x: np.ndarray, bottom: float, top: float) -> np.ndarray:
    """T at x (bits, shape (n,)), interpolated on the lattice `share` of `equalised_lattice`
    over [bottom, top], x clipped to it."""
    step = EQUALISED_WIDTH / LATTICE_STEPS
    steps = len(share) - 1
    place = (np.clip(x, bottom, top) - bottom) / step
    k = np.minimum(np.floor(place).astype(np.int64), steps - 1)
    return np.minimum(share[k] + (place - k) * (share[k + 1] - share[k]), share[k + 1])


def face_to_vertex(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                   seen: np.ndarray | None = None) -> np.ndarray:
    """Per-vertex average of the adjacent seen faces' values weighted by face area, shape (N,).

    vertices (N, 3), faces (F, 3), values (F,); seen (F,) bool marks the faces some view sees
    (None: every face, MeshLab's own transfer). An unseen face (a duplicate, a wall inside)
    takes no part, so it never darkens a vertex that is seen; a vertex with no seen face of
    positive area gets 0.
    """
    if seen is not None:
        faces, values = faces[seen], values[seen]
    area = doubled_areas(vertices, faces)
    flat = faces.ravel()
    weight = np.bincount(flat, np.repeat(area, 3), len(vertices))
    total = np.bincount(flat, np.repeat(area * values, 3), len(vertices))
    return np.divide(total, weight, out=np.zeros(len(vertices)), where=weight > 0)


def doubled_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """|(b - a) x (c - a)| of each face (a, b, c) (F,), twice its area in squared mesh units,
    with the roundings of np.linalg.norm(np.cross(...), axis=1) (each product and difference of
    the cross product, then (x^2 + y^2) + z^2), but a coordinate at a time: contiguous (F,)
    arrays, not (F, 3, 3) corners."""
    columns = np.asarray(vertices, dtype=np.float64).T
    corners = faces.T
    (ux, vx), (uy, vy), (uz, vz) = ((column[corners[1]] - column[corners[0]],
                                     column[corners[2]] - column[corners[0]])
                                    for column in columns)
    x, y, z = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return np.sqrt(x * x + y * y + z * z)


def smooth_vertex_values(faces: np.ndarray, values: np.ndarray, iterations: int,
                         seen: np.ndarray | None = None) -> np.ndarray:
    """`iterations` passes of vcglib's VertexQualityLaplacian, as MeshLab's vertex-quality
    smoothing runs it: an inner vertex takes the mean of its neighbours over face edges, a border
    vertex the mean of its neighbours along the border. values (N,), returns (N,).

    With seen (F,) bool, the passes run on the mesh of the seen faces alone, as if the unseen
    ones were not there: neighbours along the seen faces' edges, borders the edges of one seen
    face. A vertex no seen face uses neither takes nor gives a value (it keeps its own).
    """
    if iterations < 0:
        raise ValueError(f"smoothing iterations must be >= 0, got {iterations}")
    values = np.asarray(values, dtype=np.float64).copy()
    if iterations == 0:
        return values
    faces = np.asarray(faces)
    if seen is not None:
        faces = faces[seen]
    n = len(values)
    first, second = sides(faces)
    border = border_edges(faces)
    on_border = np.zeros(n, dtype=bool)
    on_border[border.ravel()] = True
    # (target, source) pairs, in this order: each side both ways, where its target is an inner
    # vertex (face edges feed inner vertices), then border edges both ways (they feed border
    # vertices)
    inner_first, inner_second = ~on_border[first], ~on_border[second]
    a = np.concatenate([first[inner_first], second[inner_second], border[:, 0], border[:, 1]])
    b = np.concatenate([second[inner_first], first[inner_second], border[:, 1], border[:, 0]])
    count = np.bincount(a, minlength=n)
    for _ in range(iterations):
        values = np.divide(np.bincount(a, values[b], n), count, out=values.copy(), where=count > 0)
    return values
