"""Bounds on the work a script's stock MeshLab step may ask for (docs/mlx.md).

A stock filter's parameters can ask for any amount of work: 2^31 - 1 levels of subdivision, a
voxel grid of 10^12 cells, a billion samples. pymeshlab then runs until memory runs out and
says only "Failed to apply filter". Every stock filter whose parameters set an amount of work
is listed in BOUNDS (by pymeshlab name), each such parameter with its kind of bound:

- passes over the mesh (iterations, smoothing steps, relaxations, renders): MAX_PASSES;
- a count for each vertex, face, edge or sample (rays, neighbours, particles, oversampling):
  MAX_EACH;
- threads: MAX_THREADS;
- elements made or visited in all, MAX_ELEMENTS: a count (samples, points, target faces,
  sides, bins), a side of a d-dimensional grid (side^d cells or texels), levels that each
  multiply the faces (base x factor^levels: the current mesh's faces for a subdivision, the
  primitive's for a generated sphere), or a cell, voxel or edge size s (cells over the grid's
  box, (extent / s) per axis; or faces and samples on the current mesh's surface, 2 area / s^2).

The current mesh is known only as the step begins: until then a subdivision counts from one
face, and a size on the mesh is not checked. Sizes of 0 or less are MeshLab's "unset".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MAX_PASSES = 1_000
MAX_EACH = 10_000
MAX_THREADS = 1_024
MAX_ELEMENTS = 100_000_000  # about 30 GB in MeshLab (300 bytes a face at a subdivision's peak)


@dataclass(frozen=True)
class Bound:
    """How one parameter sets an amount of work: kind "passes", "each", "threads", "count",
    "side" (of a grid of `dims` dimensions), "levels" (each multiplies the faces by `factor`,
    from `base` faces, None for the current mesh's) or "size" (of a cell: a grid of `dims`
    dimensions over the box the parameters `box` give, (min x, y, z, max x, y, z), or the
    current mesh's box for dims 3, its surface for dims 2)."""

    kind: str
    dims: int = 2
    base: int | None = None
    factor: int = 4
    box: tuple[str, ...] = ()


@dataclass(frozen=True)
class MeshSize:
    """The current mesh as a bound needs it: faces, surface area (0 where no bound of the
    step needs it) and the extent of its bounding box (3,), in mesh units."""

    faces: int
    area: float
    extent: tuple[float, float, float]


PASSES, EACH, THREADS, COUNT = Bound("passes"), Bound("each"), Bound("threads"), Bound("count")
SIDE_2, SIDE_3 = Bound("side", dims=2), Bound("side", dims=3)
SUBDIVISION = Bound("levels")
VOLUME_CELL, SURFACE_EDGE = Bound("size", dims=3), Bound("size", dims=2)

# pymeshlab filter -> {parameter: its bound}. Read off pymeshlab 2025.7's signatures and
# MeshLab's parameter labels; every integer parameter of every filter is here or sets no
# amount of work (tests/test_mlx_work.py holds the list and the reasons).
BOUNDS: dict[str, dict[str, Bound]] = {
    "apply_color_laplacian_smoothing_per_face": {"iteration": PASSES},
    "apply_color_laplacian_smoothing_per_vertex": {"iteration": PASSES},
    "apply_color_unsharp_mask_per_vertex": {"iterations": PASSES},
    "apply_coord_craters_from_point_cloud": {"smoothingsteps": PASSES},
    "apply_coord_depth_smoothing": {"stepsmoothnum": PASSES},
    "apply_coord_developability_of_mesh": {"maxfunevals": PASSES},
    "apply_coord_fractal_displacement": {"smoothingsteps": PASSES},
    "apply_coord_laplacian_smoothing": {"stepsmoothnum": PASSES},
    "apply_coord_laplacian_smoothing_scale_dependent": {"stepsmoothnum": PASSES},
    "apply_coord_laplacian_smoothing_surface_preserving": {"iterations": PASSES},
    "apply_coord_point_cloud_movement_over_mesh": {"steps": PASSES},
    "apply_coord_taubin_smoothing": {"stepsmoothnum": PASSES},
    "apply_coord_two_steps_smoothing": {"stepsmoothnum": PASSES, "stepnormalnum": PASSES,
                                        "stepfitnum": PASSES},
    "apply_coord_unsharp_mask": {"iterations": PASSES},
    "apply_normal_point_cloud_smoothing": {"k": EACH},
    "apply_normal_unsharp_mask_per_vertex": {"iterations": PASSES},
    "apply_scalar_unsharp_mask_per_vertex": {"iterations": PASSES},
    "compute_color_and_texture_from_active_rasters_projection": {"texsize": SIDE_2},
    "compute_curvature_and_color_apss_per_vertex": {"maxprojectioniters": PASSES},
    "compute_curvature_and_color_rimls_per_vertex": {"maxprojectioniters": PASSES,
                                                     "maxrefittingiters": PASSES},
    "compute_custom_radius_scalar_attribute_per_vertex": {"nbneighbors": EACH},
    "compute_iso_parametrization": {"targetabstractminfacenum": COUNT,
                                    "targetabstractmaxfacenum": COUNT,
                                    "convergencespeed": PASSES},
    "compute_matrix_by_icp_between_meshes": {"samplenum": COUNT, "maxiternum": PASSES},
    "compute_matrix_by_mesh_global_alignment": {"ogsize": COUNT, "samplenum": COUNT,
                                                "maxiternum": PASSES},
    "compute_mls_projection_apss": {"maxsubdivisions": SUBDIVISION,
                                    "maxprojectioniters": PASSES},
    "compute_mls_projection_rimls": {"maxsubdivisions": SUBDIVISION,
                                     "maxprojectioniters": PASSES, "maxrefittingiters": PASSES},
    "compute_normal_for_point_clouds": {"k": EACH, "smoothiter": PASSES},
    "compute_scalar_ambient_occlusion": {"rays": EACH},
    "compute_scalar_ambient_occlusion_gpu": {"reqviews": PASSES, "depthtexsize": SIDE_2},
    "compute_scalar_by_shape_diameter_function_per_vertex": {"rays": EACH},
    "compute_scalar_by_shape_diameter_function_per_vertex_gpu": {
        "numberrays": PASSES, "depthtexturesize": SIDE_2, "peelingiteration": PASSES},
    "compute_scalar_by_volumetric_obscurance": {"rays": EACH},
    "compute_scalar_by_volumetric_obscurance_gpu": {
        "numberrays": PASSES, "depthtexturesize": SIDE_2, "peelingiteration": PASSES},
    "compute_selection_by_small_disconnected_components_per_face": {"nbneighbors": EACH},
    "compute_selection_point_cloud_outliers": {"knearest": EACH},
    "compute_texcoord_parametrization_and_texture_from_registered_rasters": {
        "texturesize": SIDE_2, "colorcorrectionfiltersize": EACH},
    "compute_texcoord_parametrization_triangle_trivial_per_wedge": {"sidedim": SIDE_2,
                                                                    "textdim": SIDE_2},
    "compute_texmap_from_color": {"textw": SIDE_2, "texth": SIDE_2},
    "create_annulus": {"sides": COUNT},
    "create_cone": {"subdiv": COUNT},
    "create_fractal_terrain": {"steps": Bound("levels", base=2)},
    "create_grid": {"numvertx": SIDE_2, "numverty": SIDE_2},
    "create_implicit_surface": {"voxelsize": Bound("size", dims=3, box=(
        "minx", "miny", "minz", "maxx", "maxy", "maxz"))},
    "create_mesh_by_grammar": {"sphereres": Bound("levels", base=20)},
    "create_noisy_isosurface": {"resolution": SIDE_3},
    "create_sphere": {"subdiv": Bound("levels", base=20)},
    "create_sphere_cap": {"subdiv": Bound("levels", base=20)},
    "create_sphere_points": {"pointnum": COUNT},
    "create_torus": {"hsubdiv": SIDE_2, "vsubdiv": SIDE_2},
    "generate_alpha_wrap": {"alpha": SURFACE_EDGE},
    "generate_dust_accumulation_point_cloud": {"nparticles": EACH},
    "generate_iso_parametrization_remeshing": {"samplingrate": SIDE_2},
    "generate_marching_cubes_apss": {"maxprojectioniters": PASSES, "resolution": SIDE_3},
    "generate_marching_cubes_rimls": {"maxprojectioniters": PASSES, "maxrefittingiters": PASSES,
                                      "resolution": SIDE_3},
    "generate_plane_fitting_to_selection": {"subdiv": SIDE_2},
    "generate_resampled_uniform_mesh": {"cellsize": VOLUME_CELL},
    "generate_sampling_element": {"samplenum": COUNT},
    "generate_sampling_montecarlo": {"samplenum": COUNT},
    "generate_sampling_poisson_disk": {"samplenum": COUNT, "radius": SURFACE_EDGE,
                                       "montecarlorate": EACH, "bestsamplepool": EACH},
    "generate_sampling_regular_recursive": {"cellsize": SURFACE_EDGE},
    "generate_sampling_stratified_triangle": {"samplenum": COUNT},
    "generate_sampling_texel": {"texturew": SIDE_2, "textureh": SIDE_2},
    "generate_sampling_volumetric": {"samplevolnum": COUNT},
    "generate_sampling_voronoi": {"iternum": PASSES, "samplenum": COUNT, "refinefactor": EACH},
    "generate_simplified_point_cloud": {"samplenum": COUNT, "bestsamplepool": EACH},
    "generate_solid_wireframe": {"cylindersidenum": EACH},
    "generate_surface_reconstruction_screened_poisson": {
        # the octree's nodes near the surface grow 4 times a level, its full levels 8 times
        "depth": Bound("levels", base=1), "fulldepth": Bound("levels", base=1, factor=8),
        "cgdepth": Bound("levels", base=1), "iters": PASSES, "threads": THREADS},
    "generate_surface_reconstruction_vcg": {"voxsize": VOLUME_CELL, "subdiv": SIDE_3,
                                            "smoothnum": PASSES, "widenum": PASSES,
                                            "normalsmooth": PASSES},
    "generate_voronoi_atlas_parametrization": {"regionnum": COUNT},
    "generate_voronoi_scaffolding": {"samplevolnum": COUNT, "voxelres": SIDE_3,
                                     "smoothstep": PASSES, "relaxstep": PASSES},
    "get_depth_complexity": {"numberrays": PASSES, "depthtexturesize": SIDE_2,
                             "peelingiteration": PASSES},
    "get_hausdorff_distance": {"samplenum": COUNT},
    "get_overlapping_meshes_graph": {"ogsize": COUNT},
    "get_scalar_histogram_per_face": {"binnum": COUNT},
    "get_scalar_histogram_per_vertex": {"binnum": COUNT},
    "meshing_decimation_quadric_edge_collapse": {"targetfacenum": COUNT},
    "meshing_decimation_quadric_edge_collapse_with_texture": {"targetfacenum": COUNT},
    "meshing_edge_flip_by_planar_optimization": {"iterations": PASSES},
    "meshing_isotropic_explicit_remeshing": {"iterations": PASSES, "targetlen": SURFACE_EDGE},
    "meshing_re_orient_faces_by_geometry": {"rays": EACH},
    "meshing_surface_subdivision_butterfly": {"iterations": SUBDIVISION},
    "meshing_surface_subdivision_catmull_clark": {"iterations": SUBDIVISION},
    "meshing_surface_subdivision_doo_sabin": {"iterations": SUBDIVISION},
    "meshing_surface_subdivision_loop": {"iterations": SUBDIVISION},
    "meshing_surface_subdivision_ls3_loop": {"iterations": SUBDIVISION},
    "meshing_surface_subdivision_midpoint": {"iterations": SUBDIVISION},
    "raster_alignment_mutual_information": {"numofiterations": PASSES},
    "raster_global_refinement_mutual_information": {"max_number_of_refinement_steps": PASSES},
    "save_snapshot": {"imagewidth": SIDE_2, "imageheight": SIDE_2},
    "set_texture_per_mesh": {"dummy_img_size": SIDE_2},
    "transfer_attributes_to_texture_per_vertex": {"textw": SIDE_2, "texth": SIDE_2},
}

_SIMPLE = {"passes": (MAX_PASSES, "{:,} passes over the mesh", " passes"),
           "each": (MAX_EACH, "{:,} for each vertex, face, edge or sample", ""),
           "threads": (MAX_THREADS, "{:,} threads", " threads"),
           "count": (MAX_ELEMENTS, "{:,} elements", " elements")}


def excess(method: str, values: dict[str, float],
           mesh: MeshSize | None) -> tuple[str, str] | None:
    """The first parameter of BOUNDS[method] whose value in `values` (pymeshlab names ->
    numbers) asks for more work than its bound allows, and what it asks for ("asks for ...,
    beyond the bound of ..."); None where none does. `mesh` is the current mesh, None before
    the step begins."""
    for name, bound in BOUNDS.get(method, {}).items():
        if name in values:
            why = _beyond(bound, values[name], values, mesh)
            if why:
                return name, f"asks for {why}"
    return None


def needs_mesh(method: str) -> bool:
    """Whether a bound of `method` counts from the current mesh (a subdivision, a size)."""
    return any(bound.kind in ("levels", "size") and bound.base is None and not bound.box
               for bound in BOUNDS.get(method, {}).values())


def needs_area(method: str) -> bool:
    """Whether a bound of `method` counts from the current mesh's surface area."""
    return any(bound == SURFACE_EDGE for bound in BOUNDS.get(method, {}).values())


def _beyond(bound: Bound, value: float, values: dict[str, float],
            mesh: MeshSize | None) -> str | None:
    """What `value` asks for, with its bound, where it is past the bound."""
    if bound.kind in _SIMPLE:
        most, what, unit = _SIMPLE[bound.kind]
        return f"{what.format(int(value))}, beyond the bound of {most:,}{unit}" \
            if value > most else None
    asked = _elements(bound, value, values, mesh)
    if asked is None or asked[0] <= math.log10(MAX_ELEMENTS):
        return None
    return f"{asked[1]}, beyond the bound of {MAX_ELEMENTS:,} elements"


def _elements(bound: Bound, value: float, values: dict[str, float],
              mesh: MeshSize | None) -> tuple[float, str] | None:
    """log10 of the elements `value` asks for, and how they were reckoned; None where the
    current mesh is needed and not known, or a size is MeshLab's unset (0 or less)."""
    if bound.kind == "side":
        side = max(int(value), 1)
        return _power(1, side, bound.dims, f"a grid of {side}^{bound.dims} = ", " elements")
    if bound.kind == "levels":
        levels = max(int(value), 0)
        base = bound.base if bound.base is not None else (mesh.faces if mesh else 1)
        start = f"{base:,} x " if bound.base is not None or mesh else "at least "
        whence = ("" if bound.base is not None else
                  "from the current mesh's faces; " if mesh else "from one face; ")
        return _power(max(base, 1), bound.factor, levels, f"{start}{bound.factor}^{levels} = ",
                      f" faces ({whence}each level multiplies the faces by {bound.factor})")
    if value <= 0 or (mesh is None and not bound.box):
        return None
    if bound.box:
        corners = [values[name] for name in bound.box]
        extent, where = [b - a for a, b in zip(corners[:3], corners[3:])], ""
    else:
        extent, where = list(mesh.extent), " on the current mesh"
    if bound.dims == 3:
        logged = sum(math.log10(max(side / value, 1.0)) for side in extent)
    else:
        logged = math.log10(max(2.0 * mesh.area / value ** 2, 1.0))
    shown = f"{round(10 ** logged):,}" if logged < 15 else f"10^{math.floor(logged)}"
    return logged, f"a grid of about {shown} elements at that size{where}"


def _power(base: int, factor: int, exponent: int, before: str,
           after: str) -> tuple[float, str]:
    """log10 of base x factor^exponent, and `before` + it written out + `after`: in full below
    10^15 (reckoned in integers), else "about 10^N"."""
    logged = math.log10(base) + exponent * math.log10(factor)
    shown = (f"{base * factor ** exponent:,}" if logged < 15
             else f"about 10^{math.floor(logged)}")
    return logged, before + shown + after
