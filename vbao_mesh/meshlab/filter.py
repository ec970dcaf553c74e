"""The pymeshlab filter: viewpoint-based ambient occlusion written into a MeshSet's current mesh.

After `import vbao_mesh`, every MeshSet has `compute_scalar_by_viewpoint_ambient_occlusion`.
What lands in the mesh follows SPEC §6; everything else of the mesh and of the other meshes in
the MeshSet stays as it was. Values move into the mesh through MeshLab's own filters (custom
attributes, then its per-face and per-vertex quality functions and vertex colour function), so
a `.mlx` script that runs this filter and then stock steps gives the same mesh as the filter.
The face-to-vertex transfer and the smoothing are `Result.ao_vertex`'s: over the faces some view
sees (SPEC §5), which MeshLab's own transfer and smoothing cannot restrict themselves to.
"""
from __future__ import annotations

import functools
import itertools
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pymeshlab

from ..applications.colour import (colour_ambient_occlusion, colours_from_image,
                                   open_colour_image, vertex_colours)
from ..applications.importance import check_importance, importance_preset
from ..applications.saliency import polygonal_saliency
from ..engine.api import Result, compute
from ..engine.cameras import bounding_sphere
from ..engine.levels import view_count
from ..engine.mesh import checked_mesh
from ..engine.raster import Progress
from ..engine.visibility import checked_measure
from .filter_options import (DEFAULT_SMOOTHING, MAX_SMOOTHING, check_smoothing, checked_options,
                             distance_factor, parameter_listing)
from .meshfile import mesh_arrays

if TYPE_CHECKING:
    import distributed

FILTER_METHOD = "compute_scalar_by_viewpoint_ambient_occlusion"
__all__ = ["DEFAULT_SMOOTHING", "FILTER_METHOD", "MAX_SMOOTHING", "apply", "check_options",
           "check_smoothing", "print_parameter_list", "register", "store_result", "summary"]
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


def most_occluded_pmi(result: Result) -> np.ndarray:
    """PMI per face (F,) with unseen faces at the largest seen PMI (0 when no face is seen):
    the most occluded value there is, so no map or selection reads them as open."""
    top = result.pmi[result.seen].max() if result.seen.any() else 0.0
    return np.where(result.seen, result.pmi, top)


def _vertex_colour_expressions(mesh: pymeshlab.Mesh, vertex_colour: str,
                               coloured: bool) -> dict[str, str] | None:
    """MeshLab colour-function expressions for vertex_colour, or None to leave colours alone."""
    if vertex_colour == "keep":
        return None
    factors = list(COLOUR_ATTRIBUTES) if coloured else ["q"] * 3
    if vertex_colour == "multiply" and mesh.has_vertex_color():
        return dict(zip("xyz", (f"{c}*{f}" for c, f in zip("rgb", factors))), a="a")
    return dict(zip("xyz", (f"{f}*255" for f in factors)), a="255")


def store_result(meshset: pymeshlab.MeshSet, result: Result, *, smoothing: int,
                 face_quality: str = "pmi", vertex_colour: str = "grey",
                 colour_ao: np.ndarray | None = None, face_saliency: np.ndarray | None = None,
                 unseen_colour: tuple[int, int, int, int] | None = None) -> None:
    """Write SPEC §6 into the current mesh.

    Face attributes `pmi` (bits; unseen faces at the largest seen PMI), `ao` (the result's
    measure, 0 where unseen), `visibility` (where the result has it) and `unseen` (1 for faces
    no view sees); face quality = `pmi` or `ao` (`face_quality`);
    vertex quality = AO after the area-weighted transfer and `smoothing` passes over the seen
    faces (`Result.ao_vertex`, through the vertex attribute `ao`); vertex colour
    by `vertex_colour`: "grey" floor(AO x 255) or the colour AO (F, 3) given (through vertex
    attributes `ao_red`, `ao_green`, `ao_blue`), "multiply" the mesh's colours times that,
    "keep" untouched. `face_saliency` (F,) lands in the face attribute `saliency`;
    `unseen_colour` (RGBA 0-255), when given, becomes the face colour of the unseen faces (the
    others keep theirs, white where the mesh had none).
    """
    mesh = meshset.current_mesh()
    set_attribute(meshset, "face", "pmi", most_occluded_pmi(result))
    set_attribute(meshset, "face", "ao", result.ao_face)
    if result.visibility is not None:
        set_attribute(meshset, "face", "visibility", result.visibility)
    set_attribute(meshset, "face", "unseen", (~result.seen).astype(np.float64))
    if face_saliency is not None:
        set_attribute(meshset, "face", "saliency", face_saliency)
    set_attribute(meshset, "vertex", "ao", result.ao_vertex(smoothing))
    meshset.compute_scalar_by_function_per_vertex(q="ao")
    if colour_ao is not None and vertex_colour != "keep":
        rgb = vertex_colours(result, colour_ao, smooth=smoothing)
        for channel, values in zip(COLOUR_ATTRIBUTES, rgb.T):
            set_attribute(meshset, "vertex", channel, values)
    expressions = _vertex_colour_expressions(mesh, vertex_colour, colour_ao is not None)
    if expressions is not None:
        meshset.compute_color_by_function_per_vertex(**expressions)
    if unseen_colour is not None:
        meshset.compute_color_by_function_per_face(
            **{channel: f"unseen > 0 ? {value} : f{channel}"
               for channel, value in zip("rgba", unseen_colour)})
    meshset.compute_scalar_by_function_per_face(q=face_quality)


def check_options(viewpoints: int | None, smoothing: int, importance: str | np.ndarray | None,
                  colour: str | Path | np.ndarray | None, measure: str = "pmi",
                  quality: float | None = None) -> None:
    """The checks that need no mesh, run before any is read or computed, as the filter takes
    them: viewpoints (level or count, or None), smoothing passes (int, 0 to 100), the importance
    preset or weight file (or (V,) weights), the colour image's header (or (V, 3) colours in
    [0, 1]), and that colour AO comes with the "pmi" measure; with a quality target, which
    leaves the view count open, no importance and no colours per view. Returns None;
    ValueError saying what is wrong."""
    check_smoothing(smoothing)
    views = view_count(viewpoints, quality)
    if colour is not None and checked_measure(measure) != "pmi":
        raise ValueError(f"colour AO is the paper's formula (12), coloured PMI: it has no "
                         f"measure={measure!r}; leave the measure at 'pmi' for colour")
    if quality is not None and importance is not None:
        raise ValueError("importance needs a fixed number of views: give viewpoints without "
                         "quality")
    if quality is not None and isinstance(colour, np.ndarray):
        raise ValueError("colours per view need a fixed number of views: give viewpoints "
                         "without quality, or a colour image")
    if isinstance(importance, str):
        check_importance(importance, views)
    if isinstance(colour, (str, Path)):
        open_colour_image(colour)


def summary(result: Result) -> dict:
    """What the filter reports, like pymeshlab's measuring filters: a dict of plain values
    (floats in bits, ints, lists) from a `Result`."""
    return {
        "mutual_information": result.mi,
        "best_viewpoint": result.best_view,
        "best_viewpoint_direction": result.viewpoints[result.best_view].tolist(),
        "unseen_faces": result.unseen_faces,
        "blind_views": result.blind_views.tolist(),
        "faces": len(result.faces),
        "viewpoints": len(result.viewpoints),
        "resolution": list(result.resolution),
        "level": result.level,
        "quality": result.quality,
        "estimated_error": (None if result.estimated_error is None
                            else list(result.estimated_error)),
        "seconds": result.seconds,
    }


def apply(meshset: pymeshlab.MeshSet, **options: Any) -> dict:
    """Viewpoint-based ambient occlusion of the current mesh of `meshset`, in place.

    Options (`print_parameter_list()` lists them with types and defaults; the paper's settings
    are `**vbao_mesh.PAPER`): viewpoints, sphere level 0-5 or count 12..10242 (None:
    engine.levels.DEFAULT_VIEWPOINTS, 642, or with quality the most it may go up to, 2562);
    quality, a target mean |dAO| that chooses the view count (`compute`); resolution (W, H)
    pixels; distance, a float in bounding-sphere radii (> 1), pymeshlab.PureValue in mesh units
    or PercentageValue of the bounding-box diagonal; orthographic; smoothing, vertex-quality
    passes; clip, the (low, high) PMI percentiles where the map saturates; tone, 'linear' or
    'equalised' (the default; how clipped PMI becomes AO, docs/tone.md); measure, 'pmi' (the
    default, the PMI map) or 'visibility' (formula (8) from the same counts, also in the face
    attribute `visibility`); subpixel, whether a face under 4 pixels counts its visible
    projected area (False: pixel centres only); importance, weights (V,) for p(V) or a preset
    'all', 'best:N', 'saliency:N' or a weight file; face_quality 'pmi' or 'ao'; vertex_colour
    'grey', 'keep' or 'multiply'; colour, light colours (V, 3) in [0, 1] or an equirectangular
    image for colour AO; mark_unseen with unseen_colour (pymeshlab.Color), a face colour on the
    faces no view sees; saliency, store the face attribute `saliency`; select_unseen, select
    the faces no view sees; device; progress(views_done, views_total); client, a Dask client
    whose workers rasterise spans of the views (`compute`). Wrong types or values raise
    ValueError before anything changes. Returns I(V, O), best viewpoint, unseen faces, the
    sphere level reached and its estimated error, seconds and the like (for I(V, O) and the
    best viewpoint a streamed run makes its second pass over the views, with its progress).
    """
    progress: Progress | None = options.pop("progress", None)
    client: distributed.Client | None = options.pop("client", None)
    value = checked_options(options)
    if meshset.mesh_number() == 0:
        raise ValueError("the MeshSet has no mesh")
    check_options(value["viewpoints"], value["smoothing"], value["importance"], value["colour"],
                  value["measure"], value["quality"])
    mesh = meshset.current_mesh()
    vertices, faces = mesh_arrays(mesh)
    importance = value["importance"]
    weights = None if isinstance(importance, str) else importance
    needs_counts = (isinstance(importance, str) or value["colour"] is not None
                    or value["saliency"])
    result = compute(vertices, faces, viewpoints=value["viewpoints"],
                     resolution=value["resolution"],
                     distance=_distance_in_radii(value["distance"], mesh, vertices, faces),
                     orthographic=value["orthographic"], importance=weights, clip=value["clip"],
                     tone=value["tone"], measure=value["measure"], subpixel=value["subpixel"],
                     quality=value["quality"], device=value["device"], progress=progress,
                     keep_counts=needs_counts or None, client=client)
    # the report's I(V, O) and best view: a streamed run's second pass, made now with its
    # progress (views V..2V of 2V) and counted in the report's seconds
    started = time.perf_counter()
    result.channel.view_measures.made(progress)
    second_pass = time.perf_counter() - started
    if isinstance(importance, str):
        result = result.reweighted(importance_preset(result, importance))
    colour = value["colour"]
    lights = None
    if colour is not None:
        lights = (colour if isinstance(colour, np.ndarray)
                  else colours_from_image(colour, result.viewpoints))
    store_result(meshset, result, smoothing=value["smoothing"],
                 face_quality=value["face_quality"], vertex_colour=value["vertex_colour"],
                 colour_ao=None if lights is None else colour_ambient_occlusion(result, lights),
                 face_saliency=polygonal_saliency(result) if value["saliency"] else None,
                 unseen_colour=value["unseen_colour"] if value["mark_unseen"] else None)
    if value["select_unseen"]:
        meshset.compute_selection_by_condition_per_face(condselect="unseen > 0")
    return summary(result) | {"seconds": result.seconds + second_pass}


def _distance_in_radii(distance: Any, mesh: pymeshlab.Mesh, vertices: np.ndarray,
                       faces: np.ndarray) -> float:
    """A float distance as it is; a PureValue or PercentageValue over the bounding radius."""
    if not isinstance(distance, (pymeshlab.PureValue, pymeshlab.PercentageValue)):
        return float(distance)
    radius = bounding_sphere(*checked_mesh(vertices, faces))[1]
    if not radius > 0:
        raise ValueError("the mesh has zero extent: all its vertices coincide")
    return distance_factor(distance, radius, mesh.bounding_box().diagonal())


def print_parameter_list() -> None:
    """Print the filter's parameters like `pymeshlab.print_filter_parameter_list` does for a
    stock filter (which cannot list ours: pymeshlab's filter list is fixed in its C++ core)."""
    print(parameter_listing(FILTER_METHOD))


def register() -> None:
    """Make the filter a method of every `pymeshlab.MeshSet`, named FILTER_METHOD like
    pymeshlab's own `compute_scalar_...` (`import vbao_mesh` does it). Returns None."""
    @functools.wraps(apply)
    def method(self: pymeshlab.MeshSet, **options: Any) -> dict:
        return apply(self, **options)
    method.__name__ = FILTER_METHOD
    method.__doc__ = f"{apply.__doc__}\n{parameter_listing(FILTER_METHOD)}\n"
    setattr(pymeshlab.MeshSet, FILTER_METHOD, method)
