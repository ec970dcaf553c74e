"""MeshLab and pymeshlab: the filter and the bake on a MeshSet, `.mlx` filter scripts, reading
meshes and writing them through a staging folder."""
from .bakefilter import BAKE_METHOD, bake_meshset, register_bake
from .filter import (DEFAULT_SMOOTHING, FILTER_METHOD, apply, check_options, print_parameter_list,
                     register, summary)

__all__ = ["BAKE_METHOD", "DEFAULT_SMOOTHING", "FILTER_METHOD", "apply", "bake_meshset",
           "check_options", "print_parameter_list", "register", "register_bake", "summary"]

register()  # MeshSet.compute_scalar_by_viewpoint_ambient_occlusion (`import vbao_mesh` leads here)
register_bake()  # MeshSet.compute_texmap_by_viewpoint_ambient_occlusion
