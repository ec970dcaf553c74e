"""The pictures `vbao` draws: one view of a mesh, the PMI(v) sphere (Figure 6), viewpoint-based
beside classic AO (Figure 3) and the resolutions x viewpoints grid (Figure 5)."""
from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Literal

import numpy as np
from PIL import Image

from ..engine.api import Result, compute
from ..engine.cameras import Cameras
from .layout import captioned, colour_bar, colour_ramp, column, row
from ..engine.mesh import used_vertices
from ..engine.occlusion import DEFAULT_CLIP, DEFAULT_TONE
from .npr import npr_image, palette_edges
from ..engine.opencl import DeviceError
from ..engine.probe import runtime
from ..engine.visibility import DEFAULT_MEASURE
from .render import Fragments, grey, rasterise
from ..engine.sphere import icosphere, level_of
from ..applications.views import (PICTURE_DISTANCE, View, check_index, direction_from_angles,
                                  picture_camera, view_direction)

Shade = Literal["ao", "ao+lambert", "faces"]
SHADES: tuple[Shade, ...] = ("ao", "ao+lambert", "faces")
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 weights of linear R, G, B
SPHERE_SIDES = ((0.0, "+Z"), (180.0, "-Z"))    # azimuths of Figure 6's two projections


def mesh_picture(fragments: Fragments, faces: np.ndarray, vertex_colours: np.ndarray,
                 shade: Shade = "ao", palette: np.ndarray | None = None,
                 face_colours: np.ndarray | None = None) -> Image.Image:
    """One view of a mesh with faces (F, 3): vertex colours (N, 3) interpolated ('ao'), times the
    Lambert term ('ao+lambert'), or face colours (F, 3) flat ('faces'; by default the mean of
    each face's vertex colours). Colours in [0, 1].

    With a palette (K, 3) the picture is the NPR relighting instead, its AO level the luminance
    of the vertex colours (the AO itself for grey AO), over the vertices that faces use.
    """
    if palette is not None:
        levels = vertex_colours @ LUMINANCE
        edges = palette_edges(levels[used_vertices(faces, len(levels))], len(palette))
        return npr_image(fragments, fragments.smooth(levels[:, None])[:, 0], palette, edges)
    if shade == "faces":
        if face_colours is None:
            face_colours = vertex_colours[faces].mean(axis=1)
        return fragments.image(fragments.flat(face_colours))
    colours = fragments.smooth(vertex_colours)
    if shade == "ao+lambert":
        colours = colours * fragments.lambert()[:, None]
    return fragments.image(colours)


def sphere_picture(viewpoints: np.ndarray, pmi_v: np.ndarray,
                   size: tuple[int, int]) -> Image.Image:
    """The viewpoint sphere coloured by PMI(v), min-max normalised, warm high and cold low, seen
    from +Z and from -Z, with a colour bar in bits. viewpoints (V, 3) must be the sphere's own
    points (SPEC §1); the colour is interpolated across its triangles. size (W, H) per view."""
    triangles = icosphere(level_of(len(viewpoints)))[1]
    low, high = float(np.min(pmi_v)), float(np.max(pmi_v))
    colours = colour_ramp((pmi_v - low) / (high - low) if high > low else np.full(len(pmi_v), 0.5))
    directions = np.stack([direction_from_angles(azimuth, 0.0) for azimuth, _ in SPHERE_SIDES])
    cameras = Cameras.around(np.zeros(3), 1.0, directions, PICTURE_DISTANCE, size)
    panels = [captioned(view.image(view.smooth(colours) * view.lambert()[:, None]),
                        f"viewpoints towards {side}")
              for view, (_, side) in zip(rasterise(viewpoints, triangles, cameras), SPHERE_SIDES)]
    return row([*panels, colour_bar(size[1], low, high, "PMI(v), bits")])


def compare_picture(vertices: np.ndarray, faces: np.ndarray, panels: Sequence[np.ndarray],
                    captions: Sequence[str], direction: np.ndarray,
                    size: tuple[int, int]) -> Image.Image:
    """Vertex AO maps (N,) side by side from one camera, each min-max normalised over the
    vertices that faces use to [0, 1] grey (black occluded, white open). size (W, H) per panel."""
    view = rasterise(vertices, faces, picture_camera(vertices, faces, direction, size))[0]
    used = used_vertices(faces, len(vertices))
    return row([captioned(view.image(view.smooth(grey(normalised(values, used)))), caption)
                for values, caption in zip(panels, captions)])


def normalised(values: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Values rescaled linearly so that those under the mask `used` span [0, 1]; all 1 (open)
    when they are all equal."""
    low, high = values[used].min(), values[used].max()
    return (values - low) / (high - low) if high > low else np.ones_like(values, dtype=float)


def grid_picture(vertices: np.ndarray, faces: np.ndarray, resolutions: Sequence[tuple[int, int]],
                 viewpoint_counts: Sequence[int], view: View, size: tuple[int, int], *,
                 smooth: int = 0, distance: float = 3.0, orthographic: bool = True,
                 clip: tuple[float, float] = DEFAULT_CLIP, tone: str = DEFAULT_TONE,
                 measure: str = DEFAULT_MEASURE, subpixel: bool = True,
                 device: str | None = None) -> Image.Image:
    """Figure 5: a row per resolution (W, H), a column per viewpoint count, each tile the vertex
    AO (the `measure`, PMI mapped with `clip` and `tone`) after `smooth` passes, labelled with
    the seconds `compute`
    took. The view is resolved against the last (finest) cell; size (W, H) per tile. Times are
    measured, so unlike every other picture the labels differ from run to run."""
    check_index(view, viewpoint_counts[-1])
    with contextlib.suppress(DeviceError):  # where they cannot be, compute names a bad input
        runtime(device)  # build the kernels before anything is timed
    results: list[list[Result]] = [
        [compute(vertices, faces, viewpoints=count, resolution=resolution, distance=distance,
                 orthographic=orthographic, clip=clip, tone=tone, measure=measure,
                 subpixel=subpixel, device=device)
         for count in viewpoint_counts]
        for resolution in resolutions]
    finest = results[-1][-1]
    direction = view_direction(view, finest.viewpoints, finest)
    tile = rasterise(vertices, faces, picture_camera(vertices, faces, direction, size))[0]
    return column([row([captioned(tile.image(tile.smooth(grey(result.ao_vertex(smooth)))),
                                  f"{result.resolution[0]}x{result.resolution[1]}, "
                                  f"{len(result.viewpoints)} views: {result.seconds:.2f} s")
                        for result in cells]) for cells in results])
