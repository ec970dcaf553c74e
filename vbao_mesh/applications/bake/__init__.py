"""`bake`: the occlusion map evaluated at every texel of a UV texture (SPEC §7), from the
same views as the face map and on its scale (or, under measure="visibility", formula (8) at
each texel, SPEC §5); UVs kept or made by xatlas, gutters filled."""
from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...engine.api import Result, checked_distance, compute, compute_with_texels
from ...engine.channel import checked_importance
from ...engine.levels import view_count
from ...engine.mesh import checked_mesh
from ...engine.occlusion import checked_clip, checked_tone, fitted_tone
from ...engine.raster import checked_flag, checked_resolution
from ...engine.texels import TexelPass
from ...engine.visibility import checked_measure
from .gutters import filled
from .unwrap import StepProgress, new_uvs
from .uv import TexelMap, checked_padding, checked_size, checked_uvs

UV_MODES = ("keep", "new")
CHART_GAP = 2  # texels of gutter at least between the charts xatlas packs, at the bake's size
# (wider gaps cost much of a small texture: dragon's 365 charts cover 34 % of 256 x 256 with 2)
_COMPUTE = inspect.signature(compute).parameters  # the view and tone defaults are compute's


@dataclass(frozen=True)
class Baked:
    """A bake of an H x W texture over F faces.

    texture (H, W) float64 AO in [0, 1] (1 open), row 0 the image's top row (v near 1), as a
    PNG stores it, gutters filled: PMI(t) through the faces' clip and tone, or under measure
    "visibility" (result.measure) AO_vis(t) itself; uvs (F, 3, 2) float64 wedge UVs used (u
    right, v up, OBJ's convention); covered (H, W) bool, the texels whose centre lies in some
    UV triangle (the rest is gutter); pmi (H, W) float64 PMI(t) in bits of the covered texels,
    NaN for gutter and unseen texels, whichever the measure; result, the face `Result` of the
    same run (its ao_face and ao_vertex(smooth) share the texture's scale and measure);
    unseen_texels, the covered texels no view sees (AO 0), an int; overlap_share, the share of
    covered texels that two or more UV triangles hold (the lowest face index wins them), a
    float.
    """

    texture: np.ndarray
    uvs: np.ndarray
    covered: np.ndarray
    pmi: np.ndarray
    result: Result
    unseen_texels: int
    overlap_share: float


def bake(vertices: np.ndarray, faces: np.ndarray, *, uvs: np.ndarray | None = None,
         size: int | tuple[int, int] = 1024, padding: int = 8, uv: str = "keep",
         strict: bool = False, viewpoints: int | None = _COMPUTE["viewpoints"].default,
         resolution: tuple[int, int] = _COMPUTE["resolution"].default,
         distance: float = _COMPUTE["distance"].default,
         orthographic: bool = _COMPUTE["orthographic"].default,
         importance: np.ndarray | None = None, clip: tuple[float, float] = _COMPUTE["clip"].default,
         tone: str = _COMPUTE["tone"].default, measure: str = _COMPUTE["measure"].default,
         subpixel: bool = _COMPUTE["subpixel"].default, device: str | None = None,
         progress: StepProgress | None = None) -> Baked:
    """Bake the viewpoint-based AO of a triangle mesh into a W x H texture.

    vertices (N, 3), faces (F, 3) as for `compute`; uvs: wedge UVs (F, 3, 2) or vertex UVs
    (N, 2), u right and v up in [0, 1] ((0, 0) the image's lower-left corner, as in OBJ), or
    None. uv: "keep" bakes over `uvs` exactly (a mesh without UVs is unwrapped as with "new");
    "new" unwraps the mesh with xatlas (in a child process, bounded by $VBAO_UNWRAP_SECONDS,
    default 600 s), charts at least 2 texels apart. size: texels a side, an int
    (W = H) or (W, H), 1..16384; padding: gutter texels (0..max(W, H)) that take their
    nearest covered texel's value (the rest are filled pull-push). Overlapping or mirrored
    UVs (a texel centre in two UV triangles) warn with their share of the covered texels, or
    with strict=True raise ValueError; the lowest face index wins such a texel.
    viewpoints, resolution, distance, orthographic, importance, clip, tone, measure, subpixel,
    device: as for `compute`, whose views are rendered once for the faces and the texels;
    under measure "pmi" the texels go through the faces' clip and tone, under "visibility" each
    texel's AO is formula (8) at its point, AO_vis(t) = sum_v w vis_v(t) / sum_v w with
    w = max(0, n_t . e_v), n_t turned to its face's open side (no clip, no tone).
    progress(step, done, total): ("unwrapping", seconds,
    the bound in seconds) while xatlas runs, ("views", views done, views) while they are
    rasterised. Bad input raises ValueError with one line.
    """
    vertices, faces = checked_mesh(vertices, faces)
    size = checked_size(size)
    padding = checked_padding(padding, size)
    strict = checked_flag("strict", strict)
    if not isinstance(uv, str) or uv not in UV_MODES:
        raise ValueError(f"uv must be one of {', '.join(map(repr, UV_MODES))}, got {uv!r}")
    # compute checks these again; here they fail before a long unwrap
    checked_importance(importance, view_count(viewpoints, None))
    checked_resolution(resolution)
    checked_distance(distance)
    checked_clip(clip)
    checked_tone(tone)
    checked_measure(measure)
    for name, flag in (("orthographic", orthographic), ("subpixel", subpixel)):
        checked_flag(name, flag)
    unwrapped = uv == "new" or uvs is None
    if unwrapped:
        wedges, texels = new_uvs(vertices, faces, size, CHART_GAP, progress)
    else:
        wedges = checked_uvs(uvs, faces, len(vertices))
        texels = TexelMap.of(wedges, size)
    if not texels.covered.any():
        raise ValueError(f"the UVs hold no texel centre of a {size[0]}x{size[1]} texture: "
                         f"nothing to bake (a larger size, or UVs of some area)")
    overlap = texels.overlap_share
    if overlap > 0:
        held = int((texels.claims > 1).sum())
        triangles = ("of xatlas's UV triangles (its charts overlap there)" if unwrapped else
                     "UV triangles (overlapping or mirrored UVs)")
        message = (f"{held} texels, {100 * overlap:.3g} % of the covered ones, lie in two or "
                   f"more {triangles}: each bakes the lowest face's point")
        if strict:
            raise ValueError(message + "; strict refuses them")
        warnings.warn(message, stacklevel=2)
    points, on = texels.surface_points(vertices, faces, wedges)
    result, channel = compute_with_texels(
        vertices, faces, TexelPass(vertices, faces, points, on), viewpoints=viewpoints,
        resolution=resolution, distance=distance, orthographic=orthographic,
        importance=importance, clip=clip, tone=tone, measure=measure, subpixel=subpixel,
        device=device, progress=None if progress is None else _views(progress))
    covered = texels.covered
    ao = np.zeros(covered.shape)
    if channel.visibility is not None:
        ao[covered] = channel.visibility
    else:
        ao[covered] = fitted_tone(result.pmi, result.clip, result.tone).occlusion(channel.pmi)
    pmi = np.full(covered.shape, np.nan)
    pmi[covered] = channel.pmi
    texture = filled(ao, covered, padding)
    return Baked(texture[::-1].copy(), wedges, covered[::-1].copy(), pmi[::-1].copy(), result,
                 channel.unseen, overlap)


def _views(progress: StepProgress) -> Callable[[int, int], None]:
    return lambda done, total: progress("views", done, total)

