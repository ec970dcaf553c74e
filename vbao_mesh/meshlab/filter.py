"""The pymeshlab filter: viewpoint-based ambient occlusion written into a MeshSet's current mesh.

After `import vbao_mesh`, every MeshSet has `compute_scalar_by_viewpoint_ambient_occlusion`.
What lands in the mesh follows SPEC §6; everything else of the mesh and of the other meshes in
the MeshSet stays as it was. Values move through MeshLab's own filters (custom attributes, then
per-face quality function, face-to-vertex transfer, vertex quality smoothing, vertex colour
function), so this filter and a `.mlx` script of the same steps give the same mesh.
"""
from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pymeshlab

from ..engine.api import Result, compute
from ..applications.colour import (colour_ambient_occlusion, colours_from_image,
                                   open_colour_image, vertex_colours)
from ..applications.importance import check_importance, importance_preset
from .meshfile import mesh_arrays
from ..engine.raster import Progress
from ..engine.sphere import viewpoint_directions
from ..applications.saliency import polygonal_saliency

if TYPE_CHECKING:
    import distributed

FILTER_METHOD = "compute_scalar_by_viewpoint_ambient_occlusion"
DEFAULT_SMOOTHING = 2  # vertex quality smoothing passes after the face-to-vertex transfer
MAX_SMOOTHING = 100  # more passes flatten any map (and take 5 s on 50k vertices)
COLOUR_ATTRIBUTES = ("ao_red", "ao_green", "ao_blue")  # vertex attributes of colour AO
_staging = itertools.count()


def set_attribute(meshset: pymeshlab.MeshSet, element: str, name: str,
                  values: np.ndarray) -> None:
    """Custom scalar attribute `name` of every 'face' or 'vertex' = values, created or
    overwritten.

    pymeshlab cannot delete or rewrite an attribute's array, so an existing one is overwritten
    through MeshLab's attribute function from a staging attribute, which stays on the mesh.
    """
    mesh = meshset.current_mesh()
    values = np.ascontiguousarray(values, dtype=np.float64)
    add = getattr(mesh, f"add_{element}_custom_scalar_attribute")
    try:
        getattr(mesh, f"{element}_custom_scalar_attribute_array")(name)
    except Exception:  # noqa: BLE001 - pymeshlab raises a bare exception for a missing attribute
        add(values, name)
        return
    staging = f"vbao_staging_{name}_{next(_staging)}"
    add(values, staging)
    getattr(meshset, f"compute_new_custom_scalar_attribute_per_{element}")(name=name, expr=staging)


def store_result(meshset: pymeshlab.MeshSet, result: Result, *, smoothing: int,
                 colorize: bool, colour_ao: np.ndarray | None = None,
                 face_saliency: np.ndarray | None = None) -> None:
    """Write SPEC §6 into the current mesh: face quality = PMI (0 where unseen), attributes
    `pmi`, `ao`, `unseen` (1 for faces no view sees), vertex quality = AO after the area-weighted
    transfer and `smoothing` passes, and when `colorize` vertex colour floor(AO x 255) in grey,
    or the colour AO (F, 3) given, through vertex attributes `ao_red`, `ao_green`, `ao_blue`.
    `face_saliency` (F,) lands in the face attribute `saliency`."""
    set_attribute(meshset, "face", "pmi", np.nan_to_num(result.pmi, nan=0.0))
    set_attribute(meshset, "face", "ao", result.ao_face)
    set_attribute(meshset, "face", "unseen", (~result.seen).astype(np.float64))
    if face_saliency is not None:
        set_attribute(meshset, "face", "saliency", face_saliency)
    meshset.compute_scalar_by_function_per_face(q="ao")
    meshset.compute_scalar_transfer_face_to_vertex(areaweight=True)
    for _ in range(smoothing):
        meshset.apply_scalar_smoothing_per_vertex()
    if colorize and colour_ao is None:
        meshset.compute_color_by_function_per_vertex(x="q*255", y="q*255", z="q*255", a="255")
    elif colorize:
        rgb = vertex_colours(result, colour_ao, smooth=smoothing)
        for channel, values in zip(COLOUR_ATTRIBUTES, rgb.T):
            set_attribute(meshset, "vertex", channel, values)
        meshset.compute_color_by_function_per_vertex(
            **{axis: f"{name}*255" for axis, name in zip("xyz", COLOUR_ATTRIBUTES)}, a="255")
    meshset.compute_scalar_by_function_per_face(q="pmi")


def check_smoothing(passes: int) -> int:
    """`passes` if it is a whole number of smoothing passes in 0..MAX_SMOOTHING, else
    ValueError."""
    if isinstance(passes, bool) or not isinstance(passes, (int, np.integer)) or \
            not 0 <= passes <= MAX_SMOOTHING:
        raise ValueError(f"smoothing must be 0 to {MAX_SMOOTHING} passes, got {passes!r}")
    return int(passes)


def check_options(viewpoints: int, smoothing: int, importance: str | np.ndarray | None,
                  colour: str | Path | np.ndarray | None) -> None:
    """The checks that need no mesh, run before any is read or computed: smoothing passes,
    the importance preset or weight file, the colour image's header."""
    check_smoothing(smoothing)
    if isinstance(importance, str):
        check_importance(importance, len(viewpoint_directions(viewpoints)))
    if isinstance(colour, (str, Path)):
        open_colour_image(colour)


def summary(result: Result) -> dict:
    """What the filter reports, like pymeshlab's measuring filters: a dict of plain values."""
    return {
        "mutual_information": result.mi,
        "best_viewpoint": result.best_view,
        "best_viewpoint_direction": result.viewpoints[result.best_view].tolist(),
        "unseen_faces": result.unseen_faces,
        "blind_views": result.blind_views.tolist(),
        "faces": len(result.faces),
        "viewpoints": len(result.viewpoints),
        "resolution": list(result.resolution),
        "seconds": result.seconds,
    }


def apply(meshset: pymeshlab.MeshSet, viewpoints: int = 162,
          resolution: Sequence[int] = (1280, 960), distance: float = 3.0,
          orthographic: bool = False, smoothing: int = DEFAULT_SMOOTHING,
          importance: str | np.ndarray | None = None, colorize: bool = True,
          colour: str | Path | np.ndarray | None = None, saliency: bool = True,
          select_unseen: bool = False, device: str | None = None,
          progress: Progress | None = None, client: distributed.Client | None = None) -> dict:
    """Viewpoint-based ambient occlusion of the current mesh of `meshset`, in place.

    viewpoints: sphere level 0-5 or count 12..10242; resolution (W, H) pixels; distance in
    bounding-sphere radii (> 1); smoothing: vertex-quality passes; importance: weights (V,) for
    p(V) or a preset 'all', 'best:N', 'saliency:N' or a weight file (`importance_preset`);
    colorize: vertex colour from AO, grey, or coloured by `colour`, light colours (V, 3) in
    [0, 1] or an equirectangular image (`colours_from_image`); saliency: store the face
    attribute `saliency`; select_unseen: set the face selection to the faces no view sees;
    client: a Dask client whose workers rasterise the views (`compute`).
    Returns I(V, O), best viewpoint, unseen faces, seconds and the like.
    """
    if meshset.mesh_number() == 0:
        raise ValueError("the MeshSet has no mesh")
    check_options(viewpoints, smoothing, importance, colour)
    vertices, faces = mesh_arrays(meshset.current_mesh())
    weights = None if isinstance(importance, str) else importance
    result = compute(vertices, faces, viewpoints=viewpoints, resolution=tuple(resolution),
                     distance=distance, orthographic=orthographic, importance=weights,
                     device=device, progress=progress, client=client)
    if isinstance(importance, str):
        result = result.reweighted(importance_preset(result, importance))
    lights = None
    if colour is not None:
        lights = (colour if isinstance(colour, np.ndarray)
                  else colours_from_image(colour, result.viewpoints))
    store_result(meshset, result, smoothing=smoothing, colorize=colorize,
                 colour_ao=None if lights is None else colour_ambient_occlusion(result, lights),
                 face_saliency=polygonal_saliency(result) if saliency else None)
    if select_unseen:
        meshset.compute_selection_by_condition_per_face(condselect="unseen > 0")
    return summary(result)


def register() -> None:
    """Make the filter a MeshSet method, named like pymeshlab's own `compute_scalar_...`."""
    @functools.wraps(apply)
    def method(self: pymeshlab.MeshSet, *args, **options) -> dict:
        return apply(self, *args, **options)
    method.__name__ = FILTER_METHOD
    setattr(pymeshlab.MeshSet, FILTER_METHOD, method)
